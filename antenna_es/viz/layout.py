"""The Foxglove layout of a run (``config/foxglove/antenna_es.json``), built with foxglove-sdk's layout types.

One layout for the live server and for a recorded bag: the 3D panel shows
``/antenna_es/scene`` (live SceneUpdate) and ``/antenna_es/markers`` (the bag's
MarkerArray), whichever the source has; the plots use topics both have
(power, pointing error, torques, joint angles) on receive time.  Regenerate the
file with ``python -m antenna_es.viz.layout > config/foxglove/antenna_es.json``
(a test keeps the two equal).
"""
from __future__ import annotations

import json
import sys

import foxglove.layouts as fl

from antenna_es.viz.scene import FRAME

__all__ = ['PLOTTED', 'SCENE_TOPICS', 'layout', 'layout_json', 'topics_used']

#: the 3D panel's topics: the live server's SceneUpdate, the bag's MarkerArray
SCENE_TOPICS = ('/antenna_es/scene', '/antenna_es/markers')
#: (panel title, [(message path, label), ...])
PLOTTED = (
    ('Received power', [('/received_power.data', 'p (power unit)')]),
    ('Pointing error', [('/antenna_es/pointing_error.vector.y', 'error, deg')]),
    ('Torques', [('/effort_controller/commands.data[0]', 'τ1 tilt, N·m'),
                 ('/effort_controller/commands.data[1]', 'τ2 azimuth, N·m')]),
    ('Joint angles', [('/joint_states.position[0]', 'θ1 tilt, rad'), ('/joint_states.position[1]', 'θ2 azimuth, rad')]),
)
MODE_TOPIC = '/es_controller/mode'
DIAGNOSTICS_TOPIC = '/diagnostics'


def _plot(title: str, series: list[tuple[str, str]]) -> fl.PlotPanel:
    return fl.PlotPanel(title=title, config=fl.PlotConfig(paths=[
        fl.PlotSeries(value=path, label=label, timestamp_method='receiveTime', enabled=True)
        for path, label in series]))


def layout() -> fl.Layout:
    scene = fl.ThreeDeePanel(title='Dish, beam cone and source', config=fl.ThreeDeeConfig(
        follow_tf=FRAME,
        topics={SCENE_TOPICS[0]: fl.BaseRendererSceneUpdateTopicSettings(visible=True),
                SCENE_TOPICS[1]: fl.BaseRendererRosMarkerTopicSettings(visible=True)}))
    side = fl.SplitContainer(direction='column', items=[
        fl.SplitItem(proportion=3, content=scene),
        fl.SplitItem(proportion=1, content=fl.RawMessagesPanel(
            title='Controller mode', config=fl.RawMessagesConfig(topic_path=f'{MODE_TOPIC}.data'))),
        fl.SplitItem(proportion=2, content=fl.ParametersPanel(title='es_controller parameters (live)')),
        fl.SplitItem(proportion=2, content=fl.DiagnosticsSummaryPanel(
            title='Diagnostics', config=fl.DiagnosticsSummaryConfig(topic_to_render=DIAGNOSTICS_TOPIC))),
    ])
    plots = fl.SplitContainer(direction='column', items=[fl.SplitItem(content=_plot(title, series))
                                                         for title, series in PLOTTED])
    return fl.Layout(content=fl.SplitContainer(direction='row', items=[
        fl.SplitItem(proportion=1, content=side), fl.SplitItem(proportion=1, content=plots)]))


def layout_json() -> str:
    """The layout as the file holds it (indented, a newline at the end)."""
    return json.dumps(json.loads(layout().to_json()), indent=2, ensure_ascii=False) + '\n'


def topics_used() -> set[str]:
    """Every topic a panel of the layout reads."""
    plotted = {path.split('.')[0] for _title, series in PLOTTED for path, _label in series}
    return plotted | set(SCENE_TOPICS) | {MODE_TOPIC, DIAGNOSTICS_TOPIC}


if __name__ == '__main__':
    sys.stdout.write(layout_json())

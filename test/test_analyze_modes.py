"""antenna-es analyze: the mode timeline from /es_controller/mode (std_msgs/msg/String, on change)."""
from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose
from test_analyze import PNG, T0, write_sim_bag

from antenna_es.analysis.bag_adapter import load_run
from antenna_es.analysis.metrics import AnalysisError, mode_timeline
from antenna_es.analysis.report import FIGURES, format_report, run_metrics
from antenna_es.cli import main as cli_main

MODE_TOPIC = '/es_controller/mode'
#: (sim time s, mode) as es_controller publishes them: on change (one repeat, as after a restart)
SWITCHES = [(0.0, 'PEAKING'), (1.0, 'PROGRAM'), (1.6, 'PROGRAM'), (2.2, 'PEAKING'), (2.5, 'HOLD')]


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    """3 s of the paper run as a bag, and the same bag with the mode topic added."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    from antenna_es.bag import BagWriter
    from antenna_es.bag.reader import BagReader
    from antenna_es.core.loop import simulate
    from antenna_es.core.scenario import load_scenario
    scn = load_scenario('paper')
    res = simulate(scn, scn.posture('red'), duration=3.0)
    root = tmp_path_factory.mktemp('modes')
    plain, with_modes = root / 'plain', root / 'with_modes'
    write_sim_bag(plain, res, 0, scn.source.direction_at(0.0))
    with BagReader(plain) as src, BagWriter(with_modes, custom_data=src.custom_data) as dst:
        for topic, info in src.topics.items():
            dst.add_topic(topic, info.msgtype)
        dst.add_topic(MODE_TOPIC, 'std_msgs/msg/String', offered_qos_profiles=[
            {'reliability': 'reliable', 'durability': 'transient_local', 'history': 'keep_last', 'depth': 1}])
        pending = list(SWITCHES)
        for raw in src.messages():
            # each mode a control period's logic after the joint state of its time (2 ms at 500 Hz)
            while pending and raw.log_time >= T0 + int(round(pending[0][0] * 1e9)) + 50_000:
                dst.write(MODE_TOPIC, serialize_message(String(data=pending.pop(0)[1])),
                          T0 + int(round(SWITCHES[len(SWITCHES) - len(pending) - 1][0] * 1e9)) + 50_000)
            dst.write(raw.topic, raw.data, raw.log_time, raw.publish_time)
    return res, plain, with_modes


def test_time_per_mode_and_switches_from_the_bag(bags):
    res, _, with_modes = bags
    m, al = run_metrics(load_run(with_modes))
    md = m['modes']
    assert md['topic'] == MODE_TOPIC
    end = float(res.t[-1])
    assert [(iv['mode'], iv['start_s']) for iv in md['intervals']] == [
        ('PEAKING', 0.0), ('PROGRAM', pytest.approx(1.0)), ('PEAKING', pytest.approx(2.2)),
        ('HOLD', pytest.approx(2.5))]
    assert md['intervals'][-1]['end_s'] == pytest.approx(end)
    assert_allclose([md['time_in_mode_s'][k] for k in ('PEAKING', 'PROGRAM', 'HOLD')],
                    [1.0 + 0.3, 1.2, end - 2.5], atol=1e-9)
    assert sum(md['time_in_mode_s'].values()) == pytest.approx(end)
    assert md['switch_count'] == 3
    assert [(s['from'], s['to']) for s in md['switches']] == [('PEAKING', 'PROGRAM'), ('PROGRAM', 'PEAKING'),
                                                              ('PEAKING', 'HOLD')]
    text = format_report({'bags': [m], 'decode': {}})
    assert 'with_modes: modes (/es_controller/mode): PEAKING 1.3 s, PROGRAM 1.2 s, HOLD 0.498 s; 3 switch(es)' \
        in text and '2.2 s PROGRAM→PEAKING' in text


def test_cli_json_and_shaded_figure_and_a_bag_without_the_topic_unchanged(bags, tmp_path):
    _, plain, with_modes = bags
    outs = {}
    for name, bag in (('plain', plain), ('with', with_modes)):
        outs[name] = tmp_path / name
        assert cli_main(['analyze', str(bag), '--out', str(outs[name])]) == 0
    doc = {k: json.loads((v / 'analysis.json').read_text()) for k, v in outs.items()}
    assert 'modes' not in doc['plain']['bags'][0]
    assert doc['with']['bags'][0]['modes']['switch_count'] == 3
    # apart from the mode timeline (and the names, paths and timings) the two analyses are the same
    keep = {k: v for k, v in doc['with']['bags'][0].items() if k != 'modes'}
    plain_row = doc['plain']['bags'][0]
    for key in ('convergence_time_s', 'rms_error_rad', 'torque_rms_Nm', 'controller_rate_hz'):
        assert keep[key] == plain_row[key], key
    assert set(keep) == set(plain_row)
    assert keep['topics'][MODE_TOPIC]['count'] == len(SWITCHES) and keep['topics'][MODE_TOPIC]['gaps'] is None
    assert [k for k in keep['topics'] if k != MODE_TOPIC] == list(plain_row['topics'])
    figs = {k: {p.split('/')[-1] for p in d['figures']} for k, d in doc.items()}
    assert figs['plain'] == figs['with'] and 'power_and_torque.png' in figs['plain']
    shaded, bare = ((outs[k] / FIGURES[2]).read_bytes() for k in ('with', 'plain'))
    assert shaded[:8] == PNG and shaded != bare                     # the mode spans are drawn


def test_figure_shades_each_mode_interval(tmp_path):
    import matplotlib.image as mpimg

    from antenna_es.analysis.figures import power_and_torque
    t = np.linspace(0.0, 10.0, 501)
    series = {'run': {'t': t, 'power': np.zeros_like(t), 'tau': np.zeros((t.size, 2))}}
    intervals = [{'mode': 'PEAKING', 'start_s': 0.0, 'end_s': 5.0}, {'mode': 'LOST', 'start_s': 5.0, 'end_s': 10.0}]
    img = mpimg.imread(power_and_torque(series, tmp_path / 'a.png', modes={'run': intervals}))
    bare = mpimg.imread(power_and_torque(series, tmp_path / 'b.png'))
    row = img[int(img.shape[0] * 0.15), :, :3]                     # a line across the power panel
    left, right = row[int(row.shape[0] * 0.3)], row[int(row.shape[0] * 0.8)]
    assert left[1] > left[0] and right[0] > right[1]                # green (PEAKING), then red (LOST)
    assert np.allclose(bare[int(bare.shape[0] * 0.15), int(row.shape[0] * 0.3), :3], 1.0)   # white without


def test_mode_timeline_checks_its_input():
    got = mode_timeline([0.5, 2.0, 2.0, 3.0], ['SEARCH', 'PEAKING', 'PEAKING', 'LOST'], t_end=4.0)
    assert got['time_in_mode_s'] == {'SEARCH': 1.5, 'PEAKING': 1.0, 'LOST': 1.0}      # unknown before 0.5 s
    with pytest.raises(AnalysisError, match='modes has 1 names for 2 switch times'):
        mode_timeline([0.0, 1.0], ['SEARCH'], t_end=2.0)
    with pytest.raises(AnalysisError, match='non-decreasing'):
        mode_timeline([1.0, 0.0], ['SEARCH', 'LOST'], t_end=2.0)


def test_a_mode_topic_of_another_type_is_left_out_with_a_note(bags, tmp_path):
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64

    from antenna_es.bag import BagWriter
    from antenna_es.bag.reader import BagReader
    _, plain, _ = bags
    odd = tmp_path / 'odd'
    with BagReader(plain) as src, BagWriter(odd) as dst:
        for topic, info in src.topics.items():
            dst.add_topic(topic, info.msgtype)
        dst.add_topic(MODE_TOPIC, 'std_msgs/msg/Float64')
        dst.write(MODE_TOPIC, serialize_message(Float64(data=1.0)), T0)
        for raw in src.messages():
            dst.write(raw.topic, raw.data, raw.log_time, raw.publish_time)
    m, _ = run_metrics(load_run(odd, given=None))
    assert 'modes' not in m
    assert any(n.startswith(f'{MODE_TOPIC} left out: it is std_msgs/msg/Float64, a mode topic is '
                            'std_msgs/msg/String') for n in m['notes'])

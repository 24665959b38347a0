"""Foxglove messages of the live server (foxglove-sdk), without rclpy: the SceneUpdate of a
:class:`~antenna_es.viz.scene.Scene`, and ROS parameter values as Foxglove parameters."""
from __future__ import annotations

from typing import Any

from foxglove import Parameter, ParameterType
from foxglove.messages import (
    ArrowPrimitive,
    Color,
    CylinderPrimitive,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    Timestamp,
    Vector3,
)

from antenna_es.viz.scene import FRAME, Part, Scene

__all__ = ['from_foxglove', 'scene_update', 'to_foxglove']



def _pose(part: Part) -> Pose:
    x, y, z, w = part.orientation
    return Pose(position=Vector3(x=part.position[0], y=part.position[1], z=part.position[2]),
                orientation=Quaternion(x=x, y=y, z=z, w=w))


def _color(part: Part) -> Color:
    r, g, b, a = part.color
    return Color(r=r, g=g, b=b, a=a)


def _arrow(part: Part) -> ArrowPrimitive:
    length, width = part.size[0], part.size[1]
    return ArrowPrimitive(pose=_pose(part), shaft_length=0.85 * length, shaft_diameter=width,
                          head_length=0.15 * length, head_diameter=3 * width, color=_color(part))


def scene_update(s: Scene, sec: int, nsec: int) -> SceneUpdate:
    """One SceneUpdate stamped ``sec``, ``nsec``, an entity per part (ids ``dish``, ``boresight``,
    ``beam_cone``, ``source``)."""
    stamp = Timestamp(sec=sec, nsec=nsec)
    entities = []
    for part in s.parts:
        kw: dict[str, Any] = {}
        if part.axis == 'x':
            kw['arrows'] = [_arrow(part)]
        else:
            size = Vector3(x=part.size[0], y=part.size[1], z=part.size[2])
            cone = part.name == 'beam_cone'          # apex at the dish: bottom scale 0
            kw['cylinders'] = [CylinderPrimitive(pose=_pose(part), size=size, bottom_scale=0.0 if cone else 1.0,
                                                 top_scale=1.0, color=_color(part))]
        entities.append(SceneEntity(timestamp=stamp, frame_id=FRAME, id=part.name, frame_locked=False, **kw))
    return SceneUpdate(entities=entities)


def to_foxglove(name: str, value: Any) -> Parameter:
    """A ROS parameter value (bool, int, float, str or a list of one of them) as a Foxglove Parameter;
    floats keep their type on the wire (1.0 is not sent as the integer 1)."""
    if isinstance(value, float):
        return Parameter(name, value=value, type=ParameterType.Float64)
    if isinstance(value, (list, tuple)):
        value = list(value)
        if value and all(isinstance(v, float) for v in value):
            return Parameter(name, value=value, type=ParameterType.Float64Array)
    return Parameter(name, value=value)


def from_foxglove(param: Parameter) -> Any:
    """A Foxglove Parameter's value as a native Python value (None: unset)."""
    return param.get_value()

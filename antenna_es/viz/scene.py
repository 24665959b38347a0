"""The 3D scene of a run (dish, boresight, beam cone of θ3dB, source direction), without rclpy.

Poses are in the base frame ``base`` (I, J, K; K up), lengths in metres of the
picture (not of the gimbal).  Both the live Foxglove SceneUpdate
(:mod:`antenna_es.viz.foxglove_scene`) and the recorded MarkerArray
(``antenna_es.nodes.scene_markers``) are built from :func:`scene`, so live and
bag show the same picture.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from antenna_es.core.geometry import angle_between, boresight, normalize

__all__ = ['FRAME', 'Part', 'Scene', 'SceneStyle', 'cone_triangles', 'error_fields', 'pointing_error', 'quat_from_to',
           'scene']

#: frame_id of every pose (the base frame of DESIGN.md's conventions)
FRAME = 'base'
_X = np.array([1.0, 0.0, 0.0])
_Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class SceneStyle:
    """Sizes of the picture, m, and the colours (r, g, b, a in [0, 1])."""

    dish_diameter: float = 1.0
    dish_depth: float = 0.08
    boresight_length: float = 2.0
    cone_length: float = 1.6
    source_length: float = 2.5
    dish_color: tuple[float, float, float, float] = (0.75, 0.75, 0.8, 1.0)
    boresight_color: tuple[float, float, float, float] = (0.1, 0.5, 1.0, 1.0)
    cone_color: tuple[float, float, float, float] = (0.1, 0.5, 1.0, 0.25)
    source_color: tuple[float, float, float, float] = (1.0, 0.6, 0.0, 1.0)


@dataclass(frozen=True)
class Part:
    """One object of the scene: its pose (position, quaternion x, y, z, w), size and colour.

    ``axis`` says which local axis the pose turns onto the object's direction: ``x`` for the
    arrows (Foxglove and RViz arrows point along +x), ``z`` for the dish and the cone (a
    cylinder's axis); ``size`` is (x, y, z) extent in the local frame, m."""

    name: str
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]
    size: tuple[float, float, float]
    color: tuple[float, float, float, float]
    axis: str


@dataclass(frozen=True)
class Scene:
    """The scene at one instant: its parts, the pointing error and the cone's half angle, rad."""

    dish: Part
    boresight: Part
    cone: Part
    source: Part | None
    pointing_error: float
    cone_half_angle: float

    @property
    def parts(self) -> list[Part]:
        return [p for p in (self.dish, self.boresight, self.cone, self.source) if p is not None]


def quat_from_to(a: np.ndarray, b: np.ndarray) -> tuple[float, float, float, float]:
    """The shortest rotation taking unit vector ``a`` onto unit vector ``b``, as (x, y, z, w)."""
    a = normalize(a)
    b = normalize(b)
    d = float(np.dot(a, b))
    if d < -1.0 + 1e-12:                       # opposite: half a turn about any axis normal to a
        axis = np.cross(a, _X if abs(a[0]) < 0.9 else _Z)
        axis = axis / np.linalg.norm(axis)
        return float(axis[0]), float(axis[1]), float(axis[2]), 0.0
    c = np.cross(a, b)
    q = np.array([c[0], c[1], c[2], 1.0 + d])
    q /= np.linalg.norm(q)
    return float(q[0]), float(q[1]), float(q[2]), float(q[3])


def pointing_error(theta: np.ndarray, source: np.ndarray) -> float:
    """Angle between the boresight b(θ) and the source direction, rad."""
    return float(angle_between(boresight(np.asarray(theta, dtype=float)), normalize(source)))


def error_fields(error: float, beamwidth: float) -> tuple[float, float, float]:
    """The pointing error as ``/antenna_es/pointing_error`` carries it (geometry_msgs/Vector3Stamped,
    as ``/signal_source/angles`` carries angles): x rad, y degrees, z in beamwidths θ3dB."""
    return error, math.degrees(error), error / beamwidth


def _part(name: str, direction: np.ndarray, axis: str, offset: float, size: tuple[float, float, float],
          color: tuple[float, float, float, float]) -> Part:
    q = quat_from_to(_X if axis == 'x' else _Z, direction)
    pos = direction * offset
    return Part(name, (float(pos[0]), float(pos[1]), float(pos[2])), q, size, color, axis)


def scene(theta: np.ndarray, source: np.ndarray | None, beamwidth: float,
          style: SceneStyle = SceneStyle()) -> Scene:
    """The scene for joint angles ``theta`` (θ1, θ2) rad, source direction ``source`` (any non-zero
    vector in the base frame, or None when not known yet) and half-power beamwidth ``beamwidth`` rad."""
    if not (math.isfinite(beamwidth) and 0.0 < beamwidth < math.pi):
        raise ValueError(f'beamwidth must be in (0, π) rad, got {beamwidth!r}')
    b = boresight(np.asarray(theta, dtype=float))
    half = 0.5 * beamwidth
    radius = style.cone_length * math.tan(half)
    dish = _part('dish', b, 'z', 0.0, (style.dish_diameter, style.dish_diameter, style.dish_depth),
                 style.dish_color)
    shaft = _part('boresight', b, 'x', 0.0, (style.boresight_length, 0.03, 0.03), style.boresight_color)
    # a cylinder centred half way out, its bottom (apex) at the dish: Foxglove's bottom_scale 0
    cone = _part('beam_cone', b, 'z', 0.5 * style.cone_length, (2 * radius, 2 * radius, style.cone_length),
                 style.cone_color)
    src = None
    error = math.nan
    if source is not None:
        s = normalize(np.asarray(source, dtype=float))
        src = _part('source', s, 'x', 0.0, (style.source_length, 0.03, 0.03), style.source_color)
        error = float(angle_between(b, s))
    return Scene(dish, shaft, cone, src, error, half)


def cone_triangles(half_angle: float, length: float, segments: int = 24) -> list[tuple[float, float, float]]:
    """Triangles (3 points each) of a cone with its apex at the origin and its axis +z, the base
    disc at z = ``length`` included: the beam cone as a TRIANGLE_LIST in the cone's own frame,
    centred like :func:`scene`'s cone part (so shifted by −length/2 along z)."""
    r = length * math.tan(half_angle)
    z0, z1 = -0.5 * length, 0.5 * length
    rim = [(r * math.cos(2 * math.pi * k / segments), r * math.sin(2 * math.pi * k / segments))
           for k in range(segments + 1)]
    out: list[tuple[float, float, float]] = []
    for (x0, y0), (x1, y1) in zip(rim[:-1], rim[1:]):
        out += [(0.0, 0.0, z0), (x0, y0, z1), (x1, y1, z1)]          # side
        out += [(0.0, 0.0, z1), (x1, y1, z1), (x0, y0, z1)]          # base disc
    return out

"""The 3D scene's geometry (antenna_es.viz.scene): poses that point where the angles say."""
import math

import numpy as np
import pytest

from antenna_es.core.geometry import boresight
from antenna_es.viz.scene import cone_triangles, pointing_error, quat_from_to, scene


def rotate(q, v):
    """Rotate ``v`` by the unit quaternion ``q`` = (x, y, z, w)."""
    x, y, z, w = q
    u = np.array([x, y, z])
    v = np.asarray(v, dtype=float)
    return 2 * np.dot(u, v) * u + (w * w - np.dot(u, u)) * v + 2 * w * np.cross(u, v)


@pytest.mark.parametrize('a, b', [((1, 0, 0), (0, 1, 0)), ((0, 0, 1), (0.3, -0.2, 0.9)), ((1, 0, 0), (-1, 0, 0)),
                                  ((0, 0, 1), (0, 0, -1)), ((0, 0, 1), (0, 0, 1))])
def test_quat_from_to_takes_a_onto_b(a, b):
    q = quat_from_to(np.array(a, float), np.array(b, float))
    assert math.isclose(np.linalg.norm(q), 1.0, rel_tol=1e-12)
    np.testing.assert_allclose(rotate(q, np.array(a, float)), np.array(b) / np.linalg.norm(b), atol=1e-12)


def test_scene_parts_point_along_boresight_and_source():
    theta = np.array([0.7, -2.1])
    source = np.array([0.2, 0.5, 0.8])
    s = scene(theta, source, beamwidth=0.1)
    b = boresight(theta)
    np.testing.assert_allclose(rotate(s.dish.orientation, [0, 0, 1]), b, atol=1e-12)        # dish normal
    np.testing.assert_allclose(rotate(s.boresight.orientation, [1, 0, 0]), b, atol=1e-12)    # arrow +x
    np.testing.assert_allclose(rotate(s.source.orientation, [1, 0, 0]), source / np.linalg.norm(source),
                               atol=1e-12)
    # the cone: apex at the dish, axis b, half angle θ3dB/2
    np.testing.assert_allclose(np.array(s.cone.position) - 0.5 * s.cone.size[2] * b, 0.0, atol=1e-12)
    assert math.isclose(math.atan(0.5 * s.cone.size[0] / s.cone.size[2]), 0.05, rel_tol=1e-12)
    assert math.isclose(s.pointing_error, pointing_error(theta, source), rel_tol=1e-12)
    assert math.isclose(s.pointing_error, math.acos(np.dot(b, source / np.linalg.norm(source))), rel_tol=1e-9)


def test_scene_without_a_source_has_no_source_part_and_no_error():
    s = scene(np.array([0.1, 0.2]), None, beamwidth=0.02)
    assert [p.name for p in s.parts] == ['dish', 'boresight', 'beam_cone'] and math.isnan(s.pointing_error)


@pytest.mark.parametrize('bw', [0.0, -0.1, math.pi, math.nan])
def test_scene_refuses_a_beamwidth_outside_0_pi(bw):
    with pytest.raises(ValueError, match='beamwidth'):
        scene(np.array([0.1, 0.2]), None, beamwidth=bw)


def test_cone_triangles_have_apex_on_the_axis_and_rim_at_the_half_angle():
    half, length = 0.2, 1.5
    pts = np.array(cone_triangles(half, length, segments=12))
    assert pts.shape == (12 * 6, 3)
    apex = pts[0::6]
    np.testing.assert_allclose(apex, [[0, 0, -0.75]] * 12, atol=1e-12)       # centred like scene()'s cone
    rim = pts[1::6]
    np.testing.assert_allclose(np.hypot(rim[:, 0], rim[:, 1]), length * math.tan(half), rtol=1e-12)
    np.testing.assert_allclose(rim[:, 2], 0.75, atol=1e-12)


def test_viz_loads_no_rclpy():
    import subprocess
    import sys
    code = ('import sys, antenna_es.viz.scene, antenna_es.viz.foxglove_scene; '
            'print(any(m.split(".")[0] in ("rclpy", "rcl_interfaces") for m in sys.modules))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == 'False'

"""core.joint_track: the computed-torque feed-forward plus PD follows a target on the plant."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from antenna_es.core.joint_track import JointTracker, JointTrackParams, inverse_dynamics, joint_acceleration
from antenna_es.core.plant import PlantParams, derivative, initial_state, joint_positions, joint_velocities, rk4_step
from antenna_es.errors import ConfigError

RATE_HZ, SUBSTEPS = 500.0, 2


def target(t):
    """A smooth target sweeping both joints: (θd, θ̇d, θ̈d)."""
    th = np.array([1.0 + 0.2 * np.sin(0.5 * t), 2.0 + 0.3 * t + 0.1 * np.sin(0.7 * t)])
    rate = np.array([0.1 * np.cos(0.5 * t), 0.3 + 0.07 * np.cos(0.7 * t)])
    acc = np.array([-0.05 * np.sin(0.5 * t), -0.049 * np.sin(0.7 * t)])
    return th, rate, acc


def run(plant, tracker, theta0, duration, use_target_motion=True):
    """Headless: the tracker's torque held over each control period of the RK4 plant; returns t, error."""
    th0, rate0, _ = target(0.0)
    x = initial_state(plant, theta0, rate0)
    ts, errs = [], []
    for k in range(int(duration * RATE_HZ)):
        t = k / RATE_HZ
        th, rate, acc = target(t)
        if not use_target_motion:
            rate, acc = np.zeros(2), np.zeros(2)
        tau = tracker.torque(joint_positions(plant, x), joint_velocities(plant, x), th, rate, acc)
        ts.append(t)
        errs.append(joint_positions(plant, x) - target(t)[0])
        x = rk4_step(plant, x, tau, 1.0 / (RATE_HZ * SUBSTEPS), SUBSTEPS)
    return np.array(ts), np.array(errs)


@pytest.mark.parametrize('model', ['paper', 'rigid'])
def test_acceleration_is_affine_and_diagonal_in_the_torque(model):
    plant = PlantParams(model=model)
    theta, rate = np.array([0.9, 2.0]), np.array([0.2, -0.4])
    a, b = inverse_dynamics(plant, theta, rate)
    x = initial_state(plant, theta, rate)
    tau = np.array([0.37, -0.81])
    assert_allclose(joint_acceleration(plant, x, tau), a + b * tau, rtol=1e-12)
    # against a finite difference of the joint rates along the model's own derivative
    h = 1e-6
    xdot = derivative(plant, x, tau)
    fd = (joint_velocities(plant, x + h * xdot) - joint_velocities(plant, x - h * xdot)) / (2 * h)
    assert_allclose(a + b * tau, fd, rtol=1e-6, atol=1e-9)
    assert np.all(b > 0)


def test_feedforward_alone_keeps_the_rigid_gimbal_on_the_target():
    plant = PlantParams(model='rigid')
    # a bandwidth so low that the PD does next to nothing within 4 s: the feed-forward carries it
    tracker = JointTracker(plant, JointTrackParams(bandwidth=0.01))
    _, err = run(plant, tracker, target(0.0)[0], 4.0)
    _, err_none = run(plant, tracker, target(0.0)[0], 4.0, use_target_motion=False)
    assert np.max(np.abs(err)) < 1e-3                               # (the torque is held over each period)
    assert np.max(np.abs(err_none)) > 100 * np.max(np.abs(err))


@pytest.mark.parametrize('model', ['paper', 'rigid'])
def test_feedforward_and_pd_follow_a_moving_target(model):
    plant = PlantParams(model=model)
    tracker = JointTracker(plant, JointTrackParams(bandwidth=5.0))
    _, err = run(plant, tracker, target(0.0)[0], 4.0)
    _, err_pd = run(plant, tracker, target(0.0)[0], 4.0, use_target_motion=False)
    # paper: the third body rate, which the joints neither see nor drive, is a disturbance the PD takes
    assert np.max(np.abs(err)) < 1e-3
    assert np.max(np.abs(err_pd)) > 100 * np.max(np.abs(err))     # without the feed-forward: far behind


@pytest.mark.parametrize('model', ['paper', 'rigid'])
def test_pd_removes_a_start_error_at_its_bandwidth(model):
    plant = PlantParams(model=model)
    prm = JointTrackParams(bandwidth=5.0, damping_ratio=1.0)
    t, err = run(plant, JointTracker(plant, prm), target(0.0)[0] + np.array([0.05, -0.05]), 3.0)
    # critically damped: e(t) = e0 (1 + ω t) exp(−ω t) < 1e-3 e0... from ~2 s on
    late = t >= 2.0
    assert np.max(np.abs(err[late])) < 0.05 * 5e-3
    assert np.all(np.abs(err) <= 0.05 + 1e-6)                      # no overshoot beyond the start error
    assert np.max(np.abs(err[t >= 0.2])) > 0.01                    # but not instant either


def test_torque_limit_and_shapes():
    plant = PlantParams()
    tracker = JointTracker(plant, JointTrackParams(max_torque=(0.5, 0.2)))
    th, rate, acc = target(1.0)
    far = np.stack([th + 1.0, th - 1.0])                           # a batch of two, far off
    tau = tracker.torque(far, np.zeros((2, 2)), th, rate, acc)
    assert tau.shape == (2, 2)
    assert_allclose(np.abs(tau), [[0.5, 0.2], [0.5, 0.2]])
    assert np.all(np.sign(tau[0]) == -1) and np.all(np.sign(tau[1]) == 1)
    assert_allclose(tracker.stiffness(th), 25.0 / inverse_dynamics(plant, th, np.zeros(2))[1])


@pytest.mark.parametrize('kwargs, match', [
    ({'bandwidth': 0.0}, 'bandwidth must be a finite number > 0'),
    ({'damping_ratio': float('nan')}, 'damping_ratio must be'),
    ({'max_torque': (1.0, -1.0)}, 'max_torque must be > 0'),
])
def test_bad_params(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        JointTrackParams(**kwargs)

"""Plant models: kinematics, energy, RK4 order, batch consistency."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from antenna_es.core import plant as pl
from antenna_es.core.geometry import boresight
from antenna_es.errors import ConfigError

PAPER = pl.PlantParams('paper')
RIGID = pl.PlantParams('rigid')
angles = st.floats(-np.pi, np.pi, allow_nan=False)


@given(angles, angles)
def test_jacobian_has_orthonormal_rows(t1, t2):
    j = pl.jacobian(np.array([t1, t2]))
    assert_allclose(j @ j.T, np.eye(2), atol=1e-12)


@given(angles, angles, st.floats(-3, 3), st.floats(-3, 3))
def test_body_rates_from_joint_rates_are_consistent(t1, t2, r1, r2):
    x = pl.initial_state(PAPER, [t1, t2], [r1, r2])
    assert_allclose(pl.joint_velocities(PAPER, x), [r1, r2], atol=1e-12)
    omega = x[2:5]
    assert_allclose(omega, pl.jacobian(np.array([t1, t2])).T @ np.array([r1, r2]), atol=1e-12)
    # and θ̇ = J ω as the model integrates it
    assert_allclose(pl.derivative(PAPER, x, [0.0, 0.0])[0:2], [r1, r2], atol=1e-12)


def test_coriolis_matrix_is_skew_and_matches_closed_form():
    rng = np.random.default_rng(1)
    w = rng.normal(size=(20, 3))
    c = pl.coriolis_matrix(PAPER, w)
    assert_allclose(c, -np.swapaxes(c, -1, -2), atol=0)
    assert_allclose(np.einsum('...ij,...j->...i', c, w), pl.coriolis_force(PAPER, w), atol=1e-14)


def test_paper_model_is_eq_EL_term_by_term():
    rng = np.random.default_rng(2)
    x = rng.normal(size=5)
    tau = rng.normal(size=2)
    th, w = x[:2], x[2:]
    inertia = np.diag(PAPER.inertia)
    d = np.diag([PAPER.damping[1], PAPER.damping[0], PAPER.damping[1]])
    jac = pl.jacobian(th)
    wdot = np.linalg.solve(inertia, jac.T @ tau - pl.coriolis_matrix(PAPER, w) @ w - d @ w)
    assert_allclose(pl.derivative(PAPER, x, tau), np.concatenate([jac @ w, wdot]), atol=1e-12)


@pytest.mark.parametrize('params', [PAPER, RIGID], ids=['paper', 'rigid'])
def test_kinetic_energy_never_increases_without_torque(params):
    rng = np.random.default_rng(3)
    x = pl.initial_state(params, rng.uniform(-3, 3, size=(50, 2)), rng.uniform(-4, 4, size=(50, 2)))
    energy = [pl.kinetic_energy(params, x)]
    for _ in range(2000):
        x = pl.rk4_step(params, x, np.zeros(2), 1e-3)
        energy.append(pl.kinetic_energy(params, x))
    energy = np.array(energy)
    assert np.all(np.diff(energy, axis=0) <= 1e-12)
    assert np.all(energy[-1] < energy[0])          # damping dissipates


def test_rigid_model_without_damping_conserves_energy():
    params = pl.PlantParams('rigid', damping=(0.0, 0.0))
    x = pl.initial_state(params, [0.7, 0.1], [1.3, -2.1])
    e0 = pl.kinetic_energy(params, x)
    for _ in range(5000):
        x = pl.rk4_step(params, x, np.zeros(2), 1e-3)
    assert_allclose(pl.kinetic_energy(params, x), e0, rtol=1e-9)


def test_rigid_mass_matrix():
    th = np.array([0.3, 1.0])
    ix, iy, iz = RIGID.inertia
    assert_allclose(pl.mass_matrix(RIGID, th), np.diag([iy, ix * np.sin(0.3) ** 2 + iz * np.cos(0.3) ** 2]))


@pytest.mark.parametrize('params', [PAPER, RIGID], ids=['paper', 'rigid'])
def test_rk4_is_fourth_order(params):
    x0 = pl.initial_state(params, [0.4, -0.2], [0.8, 1.1])
    tau = np.array([0.05, -0.03])

    def run(n):
        x = x0
        for _ in range(n):
            x = pl.rk4_step(params, x, tau, 1.0 / n)
        return x

    ref = run(2048)
    errors = [np.linalg.norm(run(n) - ref) for n in (16, 32, 64)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 3.7) and np.all(orders < 4.3), orders


def test_batch_step_equals_single_steps():
    rng = np.random.default_rng(4)
    x = pl.initial_state(PAPER, rng.uniform(-2, 2, (7, 2)))
    tau = rng.normal(size=(7, 2))
    batch = pl.rk4_step(PAPER, x, tau, 1e-3)
    single = np.stack([pl.rk4_step(PAPER, x[i], tau[i], 1e-3) for i in range(7)])
    assert_allclose(batch, single, rtol=0, atol=1e-15)


@pytest.mark.parametrize('params', [PAPER, RIGID], ids=['paper', 'rigid'])
def test_compiled_kernel_matches_the_numpy_oracle(params):
    """The numba kernel (FMA contraction, reciprocal inertias) against plain numpy RK4 over
    derivative_cm: equal to rounding, over random states far from and near the small-angle path."""
    rng = np.random.default_rng(11)
    x = pl.initial_state(params, rng.uniform(-3, 3, (300, 2)), rng.normal(0, 3, (300, 2))).T.copy()
    tau = rng.normal(0, 2, (2, 300))
    got = pl.rk4_step_cm(params, x, tau, 1e-3, 1)
    want = pl.rk4_step_reference_cm(params, x, tau, 1e-3)
    assert_allclose(got, want, rtol=1e-13, atol=1e-13)
    big = pl.rk4_step_cm(params, x, tau * 50, 0.05, 1)          # large steps: the libm branch
    assert_allclose(big, pl.rk4_step_reference_cm(params, x, tau * 50, 0.05), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize('params', [PAPER, RIGID], ids=['paper', 'rigid'])
def test_parallel_batch_equals_each_trajectory_alone(params):
    """A batch large enough for the parallel kernel gives each trajectory bit for bit what the serial
    kernel gives it alone: a study's result does not depend on the batch it ran in."""
    from antenna_es.core._rk4 import PARALLEL_MIN_BATCH
    n = PARALLEL_MIN_BATCH + 88
    rng = np.random.default_rng(12)
    x = pl.initial_state(params, rng.uniform(-3, 3, (n, 2)), rng.normal(0, 1, (n, 2))).T.copy()
    tau = rng.normal(0, 2, (2, n))
    batch = pl.rk4_step_cm(params, x, tau, 1e-3, 5)
    for i in range(0, n, 37):
        alone = pl.rk4_step_cm(params, x[:, i:i + 1], tau[:, i:i + 1], 1e-3, 5)
        np.testing.assert_array_equal(batch[:, i:i + 1], alone)


def test_boresight_matches_paper_kinematics():
    """k·K = cos θ1 (K = −sinθ1 i + cosθ1 k) and |ḃ|² = ωx² + ωy² for ω = Jᵀθ̇."""
    rng = np.random.default_rng(5)
    for _ in range(20):
        th = rng.uniform(-3, 3, 2)
        thdot = rng.normal(size=2)
        b = boresight(th)
        assert_allclose(b[2], np.cos(th[0]), atol=1e-15)
        h = 1e-6
        bdot = (boresight(th + h * thdot) - boresight(th - h * thdot)) / (2 * h)
        omega = pl.jacobian(th).T @ thdot
        assert_allclose(bdot @ bdot, omega[0] ** 2 + omega[1] ** 2, rtol=1e-6)
    assert_allclose(boresight(np.array([0.0, 1.0])), [0, 0, 1], atol=1e-15)     # θ1 = 0: zenith
    assert_allclose(boresight(np.array([np.pi / 2, 0.0])), [1, 0, 0], atol=1e-15)


@pytest.mark.parametrize('kwargs, match', [
    (dict(model='flexible'), 'unknown; allowed: paper, rigid'),
    (dict(inertia=(1.0, -1.0, 1.0)), 'inertia'),
    (dict(inertia=(1.0, np.nan, 1.0)), 'inertia'),
    (dict(damping=(0.1, -0.2)), 'damping'),
])
def test_bad_plant_params_are_rejected(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        pl.PlantParams(**kwargs)


@settings(max_examples=25)
@given(st.floats(-1.5, 1.5), st.floats(-3, 3))
def test_initial_state_rigid_layout(t1, t2):
    x = pl.initial_state(RIGID, [t1, t2], [0.5, -0.5])
    assert_allclose(x, [t1, t2, 0.5, -0.5])

"""Averaged systems of the closed loop: the paper's eq. (averaged) and a corrected one.

Paper model (state θ̄, ω̄ ∈ R³).  The paper's averaged system is

    I ω̄̇ + C(ω̄)ω̄ + Dω̄ = −(I/4) Σi ⟨Yi:Yi⟩(θ̄) = Jᵀ Λ(θ̄1) (−½ ∂h/∂θᵀ h)

with Y1 = (0, k1 h/Iy, 0), Y2 = k2 h (−sinθ1/Ix, 0, cosθ1/Iz).  In the
closed loop ω = ω̃ + Σ Ui(t/ε) Yi(θ) carries an O(1) oscillation (U the
zero-mean antiderivatives of the dither).  C(ω)ω is quadratic in ω, so its
average over one dither period is

    avg C(ω)ω = C(ω̃)ω̃ + Σij avg(Ui Uj) C(Yi)Yj = C(ω̃)ω̃ + ½ Σi C(Yi)Yi

by the orthogonality condition avg(Ui Uj) = ½ δij.  The paper's symmetric
product keeps only the ∂Y/∂θ J Y part and drops ½ Σ C(Yi)Yi.  Here
C(Y1)Y1 = 0 and C(Y2)Y2 = (0, (Iz − Ix) k2² h² sinθ1 cosθ1 /(Ix Iz), 0), so the
corrected averaged system has the extra generalized force on θ1

    −¼ (Iz − Ix) k2² h² sin2θ1 / (Ix Iz),

whose balance against −½ (k1²/Iy) h ∂h/∂θ1 gives a steady offset

    ∂h/∂θ1 = −(Iy/2) (k2/k1)² (Iz − Ix) h sin2θ1 / (Ix Iz):

independent of ε and ∝ (k2/k1)².  With the paper's numbers θ1 − θ1d ≈ −0.041 rad.

Rigid model (M = diag(Iy, m22(θ1))): the oscillation is θ̇osc = Σ Ui M⁻¹ ei ki h,
the averaged force is −½ diag(k1²/Iy, k2²/m22) h ∇h, and the centrifugal term
½ m22' θ̇2² averages to the extra force ¼ m22'(θ1) (k2 h / m22)² on θ1.
Derivation: docs/averaging.md.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy import integrate, optimize

from antenna_es.core.es_law import ESParams
from antenna_es.core.plant import PlantParams, coriolis_force, gimbal_inertia, jacobian

CostFn = Callable[[np.ndarray], np.ndarray]


def cost_gradient(cost: CostFn, theta: np.ndarray, step: float = 1e-6) -> np.ndarray:
    """Central-difference ∂h/∂θ, shape ``(..., 2)``."""
    theta = np.asarray(theta, dtype=float)
    grad = np.empty_like(theta)
    for i in range(2):
        e = np.zeros(2)
        e[i] = step
        grad[..., i] = (cost(theta + e) - cost(theta - e)) / (2 * step)
    return grad


# --- the vector fields Y_i and their symmetric products (paper, Section 3.2) ---
def input_fields(plant: PlantParams, es: ESParams, cost: CostFn, theta: np.ndarray) -> np.ndarray:
    """``Y1(θ), Y2(θ)`` of the paper, shape ``(..., 2, 3)``."""
    ix, iy, iz = plant.inertia
    theta = np.asarray(theta, dtype=float)
    h = cost(theta)
    s1, c1 = np.sin(theta[..., 0]), np.cos(theta[..., 0])
    y = np.zeros(theta.shape[:-1] + (2, 3))
    y[..., 0, 1] = es.k1 * h / iy
    y[..., 1, 0] = -es.k2 * h * s1 / ix
    y[..., 1, 2] = es.k2 * h * c1 / iz
    return y


def symmetric_product_fd(field: Callable[[np.ndarray], np.ndarray], theta: np.ndarray,
                         step: float = 1e-6) -> np.ndarray:
    """⟨Y:Y⟩(θ) = 2 (∂Y/∂θ) J(θ) Y(θ) by central differences (``field``: θ ↦ Y ∈ R³)."""
    theta = np.asarray(theta, dtype=float)
    dy = np.stack([(field(theta + step * e) - field(theta - step * e)) / (2 * step)
                   for e in np.eye(2)], axis=-1)          # (3, 2)
    return 2.0 * dy @ (jacobian(theta) @ field(theta))


def symmetric_products(plant: PlantParams, es: ESParams, cost: CostFn, theta: np.ndarray) -> np.ndarray:
    """eqs. (Y1), (Y2): ⟨Y1:Y1⟩ and ⟨Y2:Y2⟩ in closed form, shape ``(..., 2, 3)``."""
    ix, iy, iz = plant.inertia
    theta = np.asarray(theta, dtype=float)
    h = cost(theta)
    g = cost_gradient(cost, theta)
    s1, c1 = np.sin(theta[..., 0]), np.cos(theta[..., 0])
    r = s1 ** 2 / ix + c1 ** 2 / iz
    out = np.zeros(theta.shape[:-1] + (2, 3))
    out[..., 0, 1] = 2 * es.k1 ** 2 / iy ** 2 * g[..., 0] * h
    a = 2 * es.k2 ** 2 * r * g[..., 1] * h
    out[..., 1, 0] = -a * s1 / ix
    out[..., 1, 2] = a * c1 / iz
    return out


# --- averaged generalized forces --------------------------------------------
@dataclass(frozen=True)
class DitherCorrelation:
    """How the loop sees the dither's oscillation: what the averaged system averages over.

    Components k are the body rates (ωx, ωy, ωz) for the paper model and the joint rates for
    the rigid one; Ũik is Ui as it reaches component k (through its damped inertia and the
    torque hold), W̃ik its second antiderivative as the measured cost sees it (also through
    the receiver).
    ``gradient`` (n, 2, 2): Γ⁽ᵏ⁾im = −2 avg[ui · W̃mk]; ``velocity`` (2, 2, n, n): avg[Ũik Ũjl].
    :meth:`ideal` (Γ = identity, avg = ½ δij) is the paper's averaging;
    :func:`antenna_es.core.latency.dither_correlation` builds the delayed, held one.
    """

    gradient: np.ndarray
    velocity: np.ndarray

    @classmethod
    def ideal(cls, components: int) -> 'DitherCorrelation':
        grad = np.broadcast_to(np.eye(2), (components, 2, 2)).copy()
        vel = 0.5 * np.eye(2)[:, :, None, None] * np.ones((1, 1, components, components))
        return cls(grad, vel)


def _correlated_force(plant: PlantParams, es: ESParams, h: np.ndarray, g: np.ndarray, theta: np.ndarray,
                      corrected: bool, corr: DitherCorrelation) -> np.ndarray:
    """:func:`averaged_force` with the dither seen through ``corr`` (docs/averaging.md,
    "Measurement delay and hold"): gradient torques −½ ki Σm,k Γ⁽ᵏ⁾im (∇h·J ek) Ymk and the
    C(ω)ω term from the oscillating velocity's covariance Σij Yi Yjᵀ avg[Ũi Ũj]."""
    ix, iy, iz = plant.inertia
    grad, vel = np.asarray(corr.gradient), np.asarray(corr.velocity)
    if plant.model == 'paper':
        y = input_fields(plant, es, cost=lambda _th: h, theta=theta)              # (..., 2, 3)
        jac = jacobian(theta)
        seen = np.einsum('...j,...jk->...k', g, jac)                             # ∇h · J ek
        gen = -0.5 * es.gains * np.einsum('kim,...k,...mk->...i', grad, seen, y)
        force = np.einsum('...ij,...i->...j', jac, gen)
        if corrected:
            q = np.einsum('...ik,...jl,ijkl->...kl', y, y, vel)                   # avg ωosc ωoscᵀ
            force = force - np.stack([(iz - iy) * q[..., 1, 2], (ix - iz) * q[..., 0, 2],
                                      (iy - ix) * q[..., 0, 1]], axis=-1)
        return force
    m22 = gimbal_inertia(plant, theta[..., 0])
    amp = np.stack([es.k1 * h / iy, es.k2 * h / m22], axis=-1)                    # θ̇osc amplitude per joint
    diag = np.stack([grad[0, :, 0], grad[1, :, 1]], axis=0)                      # dither m moves joint m only
    force = -0.5 * es.gains * np.einsum('im,...m,...m->...i', diag.T, amp, g)
    if corrected:
        dm22 = (ix - iz) * np.sin(2 * theta[..., 0])
        force = force + np.stack([0.5 * dm22 * amp[..., 1] ** 2 * vel[1, 1, 1, 1],
                                  -dm22 * amp[..., 0] * amp[..., 1] * vel[0, 1, 0, 1]], axis=-1)
    return force


def averaged_force(plant: PlantParams, es: ESParams, cost: CostFn, theta: np.ndarray,
                   corrected: bool, correlation: DitherCorrelation | None = None) -> np.ndarray:
    """Right-hand side of the averaged momentum equation at ``θ̄``.

    paper model: a body-frame moment (..., 3) (eq. (averaged-b) right side,
    plus −½ Σ C(Yi)Yi when ``corrected``); rigid model: joint torques (..., 2).
    ``correlation``: the dither as a delayed, held or filtered measurement and the
    damped plant see it (:func:`antenna_es.core.latency.dither_correlation`); None for
    the paper's averaging.
    """
    theta = np.asarray(theta, dtype=float)
    h = cost(theta)
    g = cost_gradient(cost, theta)
    if correlation is not None:
        return _correlated_force(plant, es, h, g, theta, corrected, correlation)
    ix, iy, iz = plant.inertia
    if plant.model == 'paper':
        s1, c1 = np.sin(theta[..., 0]), np.cos(theta[..., 0])
        lam1 = es.k1 ** 2 / iy
        lam2 = es.k2 ** 2 * (s1 ** 2 / ix + c1 ** 2 / iz)
        gen = np.stack([lam1 * (-0.5 * g[..., 0] * h), lam2 * (-0.5 * g[..., 1] * h)], axis=-1)
        force = np.einsum('...ij,...i->...j', jacobian(theta), gen)
        if corrected:
            y = input_fields(plant, es, cost, theta)
            force = force - 0.5 * (coriolis_force(plant, y[..., 0, :]) + coriolis_force(plant, y[..., 1, :]))
        return force
    m22 = gimbal_inertia(plant, theta[..., 0])
    force = np.stack([-0.5 * es.k1 ** 2 / iy * h * g[..., 0], -0.5 * es.k2 ** 2 / m22 * h * g[..., 1]], axis=-1)
    if corrected:
        dm22 = (ix - iz) * np.sin(2 * theta[..., 0])
        force = force + np.stack([0.25 * dm22 * (es.k2 * h / m22) ** 2, np.zeros_like(h)], axis=-1)
    return force


def averaged_derivative(plant: PlantParams, es: ESParams, cost: CostFn, x: np.ndarray,
                        corrected: bool, correlation: DitherCorrelation | None = None) -> np.ndarray:
    """``ẋ`` of the averaged system; ``x`` is a plant state (layout of core.plant)."""
    from antenna_es.core.plant import derivative  # the unforced plant plus the averaged force
    x = np.asarray(x, dtype=float)
    theta = x[..., 0:2]
    base = derivative(plant, x, np.zeros(x.shape[:-1] + (2,)))
    force = averaged_force(plant, es, cost, theta, corrected, correlation)
    ix, iy, iz = plant.inertia
    if plant.model == 'paper':
        base[..., 2:5] += force / np.array([ix, iy, iz])
    else:
        base[..., 2] += force[..., 0] / iy
        base[..., 3] += force[..., 1] / gimbal_inertia(plant, theta[..., 0])
    return base


def oscillation_fields(plant: PlantParams, es: ESParams, cost: CostFn, theta: np.ndarray) -> np.ndarray:
    """The dither's fast velocity per unit Ui, in the plant's velocity coordinates, shape ``(..., 2, m)``.

    The closed loop moves with ``Σ Ui(φ) Vi(θ)`` on top of the averaged velocity: ``Vi = Yi`` (body
    rates, paper model) or ``Vi = ki h M⁻¹ ei`` (joint rates, rigid).
    """
    theta = np.asarray(theta, dtype=float)
    if plant.model == 'paper':
        return input_fields(plant, es, cost, theta)
    h = cost(theta)
    out = np.zeros(theta.shape[:-1] + (2, 2))
    out[..., 0, 0] = es.k1 * h / plant.inertia[1]
    out[..., 1, 1] = es.k2 * h / gimbal_inertia(plant, theta[..., 0])
    return out


def averaged_initial_state(plant: PlantParams, es: ESParams, cost: CostFn, x0: np.ndarray,
                           phase0: float = 0.0) -> np.ndarray:
    """Averaged-system state matching closed-loop state ``x0`` at dither phase ``phase0``.

    The averaging variables of eq. (variable) remove the oscillation:
    ω̃ = ω − Σ Ui(φ) Yi(θ) (paper model), θ̇̃ = θ̇ − Σ Ui(φ) ki h M⁻¹ ei (rigid).
    Starting the averaged system at ω̄(0) = ω(0) would miss the O(1) mean
    velocity the dither gives a loop that starts at rest.
    """
    from antenna_es.core.es_law import DITHERS, dither_antiderivative
    x0 = np.array(x0, dtype=float)
    big_u = dither_antiderivative(DITHERS[es.dither], phase0)
    v = oscillation_fields(plant, es, cost, x0[..., 0:2])
    x0[..., 2:] -= big_u[0] * v[..., 0, :] + big_u[1] * v[..., 1, :]
    return x0


@dataclass(frozen=True)
class AveragedResult:
    t: np.ndarray          # (T,)
    theta: np.ndarray      # (T, 2), or (T, B, 2) for a batch


def simulate_averaged(plant: PlantParams, es: ESParams, cost: CostFn, x0: np.ndarray,
                      duration: float, corrected: bool, n_out: int = 1001,
                      correlation: DitherCorrelation | None = None, rtol: float = 1e-8,
                      atol: float = 1e-10) -> AveragedResult:
    """Integrate the averaged system from averaged state ``x0`` (see
    :func:`averaged_initial_state`; ``(n,)`` or a batch ``(B, n)``) with scipy ``solve_ivp`` (RK45;
    tight tolerances by default); ``correlation`` as for :func:`averaged_force`."""
    x0 = np.asarray(x0, dtype=float)
    shape = x0.shape
    t_eval = np.linspace(0.0, duration, n_out)
    sol = integrate.solve_ivp(
        lambda _t, x: averaged_derivative(plant, es, cost, x.reshape(shape), corrected, correlation).ravel(),
        (0.0, duration), x0.ravel(), t_eval=t_eval, rtol=rtol, atol=atol)
    y = sol.y.T.reshape((len(sol.t),) + shape)
    return AveragedResult(sol.t, y[..., 0:2])


def steady_offset(plant: PlantParams, es: ESParams, cost: CostFn, theta_star: np.ndarray,
                  corrected: bool, correlation: DitherCorrelation | None = None) -> np.ndarray:
    """Equilibrium ``θ̄ − θ*`` of the averaged system near the cost minimum ``θ*``.

    An equilibrium has ω̄ = 0 and zero averaged force; the paper's system has
    it exactly at θ* (zero offset).  Solved with scipy's ``fsolve`` on the
    joint-space force balance.
    """
    theta_star = np.asarray(theta_star, dtype=float)

    def balance(theta):
        f = averaged_force(plant, es, cost, theta, corrected, correlation)
        if plant.model == 'paper':           # joint-space components: J(θ) f
            return jacobian(theta) @ f
        return f

    # epsfcn: fsolve's own difference step (≈1e-4 rad) stays well above the
    # noise of the central-difference cost gradient.
    root, info, ier, msg = optimize.fsolve(balance, theta_star, full_output=True, xtol=1e-9, epsfcn=1e-8)
    # "not making good progress" at a residual that is rounding noise is a root, too
    at_noise = np.max(np.abs(balance(root))) <= 1e-8 * max(np.max(np.abs(balance(theta_star))), 1e-300)
    if ier != 1 and not at_noise:
        raise RuntimeError(f'averaged equilibrium not found near {theta_star}: {msg}')
    return root - theta_star

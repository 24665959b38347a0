"""Antenna plant models and the fixed-step RK4 integrator.

Two models, selected by name (``PlantParams.model``):

``paper``
    Exactly eq. (EL) of the paper: ``θ̇ = J(θ) ω``,
    ``I ω̇ + C(ω) ω + D ω = J(θ)ᵀ τ`` with ``I = diag(Ix, Iy, Iz)``,
    ``D = diag(d2, d1, d2)`` and ``J``, ``C`` as printed.  State
    ``x = (θ1, θ2, ωx, ωy, ωz)``.
``rigid``
    The same panel as a constrained rigid body on an az-el gimbal: the
    2-DOF Lagrangian with ``M(θ) = diag(Iy, Ix sin²θ1 + Iz cos²θ1)``, its
    Coriolis/centrifugal terms and viscous damping ``diag(d1, d2)``.  State
    ``x = (θ1, θ2, θ̇1, θ̇2)``.

SI units: rad, rad/s, N·m, kg·m², N·m·s/rad.  Every public function takes
arrays with a leading batch axis (``x`` of shape ``(..., n)``); the ``_cm``
variants take component-major arrays (``(n, ...)``) and are what the batch
loop uses.  Both run the very same arithmetic.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from antenna_es.errors import ConfigError

MODELS = ('paper', 'rigid')
STATE_SIZE = {'paper': 5, 'rigid': 4}


@dataclass(frozen=True)
class PlantParams:
    """Physical parameters of the antenna (paper Section 4 by default).

    ``inertia``: principal moments (Ix, Iy, Iz), kg·m².
    ``damping``: (d1, d2): viscous damping about j (θ1) and K (θ2), N·m·s/rad.
    """

    model: str = 'paper'
    inertia: tuple[float, float, float] = (0.0833, 0.3083, 0.15)
    damping: tuple[float, float] = (0.1, 0.1)

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ConfigError(f'plant model {self.model!r} is unknown; allowed: {", ".join(MODELS)}')
        inertia = tuple(float(v) for v in self.inertia)
        damping = tuple(float(v) for v in self.damping)
        if len(inertia) != 3 or not all(np.isfinite(v) and v > 0 for v in inertia):
            raise ConfigError(f'inertia must be three finite numbers > 0 (Ix, Iy, Iz), got {self.inertia!r}')
        if len(damping) != 2 or not all(np.isfinite(v) and v >= 0 for v in damping):
            raise ConfigError(f'damping must be two finite numbers >= 0 (d1, d2), got {self.damping!r}')
        object.__setattr__(self, 'inertia', inertia)
        object.__setattr__(self, 'damping', damping)

    @property
    def state_size(self) -> int:
        return STATE_SIZE[self.model]


# --------------------------------------------------------------------------
# Kinematics (paper Section 2.1)
# --------------------------------------------------------------------------
def jacobian(theta: np.ndarray) -> np.ndarray:
    """``J(θ)`` of eq. (EL-a), shape ``(..., 2, 3)``: θ̇ = J(θ) ω."""
    theta = np.asarray(theta, dtype=float)
    s1, c1 = np.sin(theta[..., 0]), np.cos(theta[..., 0])
    out = np.zeros(theta.shape[:-1] + (2, 3))
    out[..., 0, 1] = 1.0
    out[..., 1, 0] = -s1
    out[..., 1, 2] = c1
    return out


def coriolis_matrix(params: PlantParams, omega: np.ndarray) -> np.ndarray:
    """``C(ω)`` of eq. (EL-b), shape ``(..., 3, 3)`` (skew-symmetric)."""
    ix, iy, iz = params.inertia
    omega = np.asarray(omega, dtype=float)
    wx, wy, wz = omega[..., 0], omega[..., 1], omega[..., 2]
    out = np.zeros(omega.shape[:-1] + (3, 3))
    out[..., 0, 1] = iz * wz
    out[..., 0, 2] = -iy * wy
    out[..., 1, 0] = -iz * wz
    out[..., 1, 2] = ix * wx
    out[..., 2, 0] = iy * wy
    out[..., 2, 1] = -ix * wx
    return out


def coriolis_force(params: PlantParams, omega: np.ndarray) -> np.ndarray:
    """``C(ω) ω`` in closed form, shape ``(..., 3)``."""
    ix, iy, iz = params.inertia
    omega = np.asarray(omega, dtype=float)
    wx, wy, wz = omega[..., 0], omega[..., 1], omega[..., 2]
    return np.stack([(iz - iy) * wy * wz, (ix - iz) * wx * wz, (iy - ix) * wx * wy], axis=-1)


def gimbal_inertia(params: PlantParams, theta1: np.ndarray) -> np.ndarray:
    """``M22(θ1) = Ix sin²θ1 + Iz cos²θ1``: inertia about the vertical axis K."""
    ix, _, iz = params.inertia
    s1, c1 = np.sin(theta1), np.cos(theta1)
    return ix * s1 * s1 + iz * c1 * c1


def mass_matrix(params: PlantParams, theta: np.ndarray) -> np.ndarray:
    """Rigid-model ``M(θ) = diag(Iy, Ix sin²θ1 + Iz cos²θ1)``, shape ``(..., 2, 2)``."""
    theta = np.asarray(theta, dtype=float)
    out = np.zeros(theta.shape[:-1] + (2, 2))
    out[..., 0, 0] = params.inertia[1]
    out[..., 1, 1] = gimbal_inertia(params, theta[..., 0])
    return out


# --------------------------------------------------------------------------
# State helpers
# --------------------------------------------------------------------------
def initial_state(params: PlantParams, theta0, theta_dot0=None) -> np.ndarray:
    """State ``(..., n)`` at joint angles ``theta0`` and joint rates ``theta_dot0``.

    For ``paper`` the body rates are ``ω = J(θ)ᵀ θ̇`` (consistent with
    ``θ̇ = J ω`` because ``J Jᵀ = I₂``).
    """
    theta0 = np.asarray(theta0, dtype=float)
    if theta0.shape[-1:] != (2,):
        raise ConfigError(f'initial posture must have 2 angles (θ1, θ2), got shape {theta0.shape}')
    theta_dot0 = np.zeros_like(theta0) if theta_dot0 is None else np.broadcast_to(
        np.asarray(theta_dot0, dtype=float), theta0.shape)
    if not (np.all(np.isfinite(theta0)) and np.all(np.isfinite(theta_dot0))):
        raise ConfigError('initial posture and rates must be finite')
    if params.model == 'paper':
        omega = np.einsum('...ij,...i->...j', jacobian(theta0), theta_dot0)
        return np.concatenate([theta0, omega], axis=-1)
    return np.concatenate([theta0, theta_dot0], axis=-1)


def joint_positions(params: PlantParams, x: np.ndarray) -> np.ndarray:
    """Joint angles ``(θ1, θ2)`` of state ``x``, shape ``(..., 2)``."""
    return np.asarray(x)[..., 0:2]


def joint_velocities(params: PlantParams, x: np.ndarray) -> np.ndarray:
    """Joint rates ``(θ̇1, θ̇2)`` of state ``x``, shape ``(..., 2)``."""
    x = np.asarray(x, dtype=float)
    if params.model == 'paper':
        s1, c1 = np.sin(x[..., 0]), np.cos(x[..., 0])
        return np.stack([x[..., 3], -s1 * x[..., 2] + c1 * x[..., 4]], axis=-1)
    return x[..., 2:4]


def kinetic_energy(params: PlantParams, x: np.ndarray) -> np.ndarray:
    """``½ ωᵀ I ω`` (paper) or ``½ θ̇ᵀ M(θ) θ̇`` (rigid), J."""
    x = np.asarray(x, dtype=float)
    ix, iy, iz = params.inertia
    if params.model == 'paper':
        return 0.5 * (ix * x[..., 2] ** 2 + iy * x[..., 3] ** 2 + iz * x[..., 4] ** 2)
    return 0.5 * (iy * x[..., 2] ** 2 + gimbal_inertia(params, x[..., 0]) * x[..., 3] ** 2)


# --------------------------------------------------------------------------
# Dynamics, component-major: x[i] is one state component over the batch
# --------------------------------------------------------------------------
def derivative_cm(params: PlantParams, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """``ẋ`` for component-major ``x`` (``(n, ...)``) and ``tau`` (``(2, ...)``)."""
    ix, iy, iz = params.inertia
    d1, d2 = params.damping
    th1 = x[0]
    s1 = np.sin(th1)
    c1 = np.cos(th1)
    out = np.empty_like(x)
    if params.model == 'paper':
        wx, wy, wz = x[2], x[3], x[4]
        out[0] = wy
        out[1] = c1 * wz - s1 * wx
        # I ω̇ = Jᵀτ − C(ω)ω − Dω, with C(ω)ω = ((Iz−Iy)ωyωz, (Ix−Iz)ωxωz, (Iy−Ix)ωxωy)
        out[2] = (-s1 * tau[1] - (iz - iy) * wy * wz - d2 * wx) / ix
        out[3] = (tau[0] - (ix - iz) * wx * wz - d1 * wy) / iy
        out[4] = (c1 * tau[1] - (iy - ix) * wx * wy - d2 * wz) / iz
        return out
    v1, v2 = x[2], x[3]
    # Lagrangian with M = diag(Iy, m22(θ1)), m22' = (Ix − Iz) sin 2θ1:
    #   Iy θ̈1 − ½ m22' θ̇2² = τ1 − d1 θ̇1 ;  m22 θ̈2 + m22' θ̇1 θ̇2 = τ2 − d2 θ̇2
    m22 = ix * s1 * s1 + iz * c1 * c1
    dm22 = 2.0 * (ix - iz) * s1 * c1
    out[0] = v1
    out[1] = v2
    out[2] = (tau[0] - d1 * v1 + 0.5 * dm22 * v2 * v2) / iy
    out[3] = (tau[1] - d2 * v2 - dm22 * v1 * v2) / m22
    return out


def rk4_step_cm(params: PlantParams, x: np.ndarray, tau: np.ndarray, dt: float, steps: int = 1) -> np.ndarray:
    """``steps`` classical RK4 steps of ``dt`` s with ``tau`` held (zero-order hold).

    Component-major ``x`` (``(n, B)``) and ``tau`` (``(2, B)``).  Runs the
    compiled kernel of :mod:`antenna_es.core._rk4` (one code path for the
    node's single trajectory and the study's batch of 10 000).
    """
    from antenna_es.core import _rk4
    x = np.ascontiguousarray(x, dtype=float)
    batch_shape = x.shape[1:]
    x2 = x.reshape(x.shape[0], -1).copy()
    tau2 = np.ascontiguousarray(np.broadcast_to(np.asarray(tau, dtype=float).reshape(2, -1), (2, x2.shape[1])))
    ix, iy, iz = params.inertia
    d1, d2 = params.damping
    _rk4.integrate(MODELS.index(params.model), ix, iy, iz, d1, d2, x2, tau2, float(dt), int(steps))
    return x2.reshape((x.shape[0],) + batch_shape)


def rk4_step_reference_cm(params: PlantParams, x: np.ndarray, tau: np.ndarray, dt: float) -> np.ndarray:
    """One RK4 step in plain numpy over :func:`derivative_cm` (the kernel's test oracle)."""
    k1 = derivative_cm(params, x, tau)
    k2 = derivative_cm(params, x + (0.5 * dt) * k1, tau)
    k3 = derivative_cm(params, x + (0.5 * dt) * k2, tau)
    k4 = derivative_cm(params, x + dt * k3, tau)
    return x + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)


def derivative(params: PlantParams, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """``ẋ = f(x, τ)`` with a leading batch axis: ``x (..., n)``, ``tau (..., 2)``."""
    x = np.asarray(x, dtype=float)
    tau = np.broadcast_to(np.asarray(tau, dtype=float), x.shape[:-1] + (2,))
    return np.moveaxis(derivative_cm(params, np.moveaxis(x, -1, 0), np.moveaxis(tau, -1, 0)), 0, -1)


def rk4_step(params: PlantParams, x: np.ndarray, tau: np.ndarray, dt: float, steps: int = 1) -> np.ndarray:
    """``steps`` RK4 steps of ``dt`` s, torque held, leading batch axis."""
    x = np.asarray(x, dtype=float)
    tau = np.broadcast_to(np.asarray(tau, dtype=float), x.shape[:-1] + (2,))
    x_cm = np.ascontiguousarray(np.moveaxis(x, -1, 0))
    tau_cm = np.ascontiguousarray(np.moveaxis(tau, -1, 0))
    return np.moveaxis(rk4_step_cm(params, x_cm, tau_cm, dt, steps), 0, -1).copy()


class Trajectory:
    """One trajectory stepped in place: the plant node's per-period hot path.

    :func:`rk4_step_cm` copies and reshapes its arrays on every call, which
    for one trajectory costs more than the RK4 steps themselves.  This holds
    the component-major state ``x`` (``(n, 1)``) and the held torque ``tau``
    (``(2, 1)``) and calls the same compiled kernel on them directly, so the
    numbers are those of :func:`rk4_step_cm` exactly (a test checks it).
    """

    def __init__(self, params: PlantParams, x0: np.ndarray) -> None:
        from antenna_es.core import _rk4
        self._kernel = _rk4.kernel(1)       # integrate()'s choice for one trajectory, bound once
        self.params = params
        self.x = np.ascontiguousarray(np.asarray(x0, dtype=float).reshape(-1, 1)).copy()
        self._flat = self.x[:, 0]            # a view: x is stepped in place
        self.tau = np.zeros((2, 1))
        self._args = (MODELS.index(params.model), *map(float, params.inertia), *map(float, params.damping))

    def step(self, dt: float, steps: int = 1) -> None:
        """``steps`` RK4 steps of ``dt`` s with ``tau`` held."""
        self._kernel(*self._args, self.x, self.tau, dt, steps)

    def positions(self) -> tuple[float, float]:
        return float(self.x[0, 0]), float(self.x[1, 0])

    def velocities(self) -> tuple[float, float]:
        """Joint rates, as :func:`joint_velocities`."""
        x = self.x
        if self.params.model == 'paper':
            th1 = float(x[0, 0])
            return float(x[3, 0]), -math.sin(th1) * float(x[2, 0]) + math.cos(th1) * float(x[4, 0])
        return float(x[2, 0]), float(x[3, 0])

    def finite(self) -> bool:
        """Whether the state is finite (a NaN or inf propagates into the sum; the sum of finite values
        overflows only for a state near 1e308, diverged as well)."""
        return math.isfinite(sum(self._flat.tolist()))

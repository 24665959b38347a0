"""Joint tracking torque for a target trajectory, from the encoders (program track's servo).

    τ = B(θd, θ̇d)⁻¹ (θ̈d − a(θd, θ̇d) + kd (θ̇d − θ̇) + kp (θd − θ)),  |τi| ≤ max_torque[i]

``a`` and ``B`` are the plant model's joint acceleration at zero torque and its
(diagonal) torque-to-acceleration gain, both evaluated on the *target's* state, so
``B⁻¹ (θ̈d − a)`` is the computed-torque feed-forward of the target's motion (the
torque that makes the model follow it exactly) and the PD, scaled by the model's
joint inertia ``B⁻¹``, corrects what the model and the start leave: per joint a
critically damped (``damping_ratio`` 1) second-order error with natural frequency
``bandwidth``, kp = ω², kd = 2ζω (in acceleration units).  ``a`` and ``B`` come from
:func:`antenna_es.core.plant.derivative_cm`, the one model (no second copy of the
dynamics).  For ``paper`` the target's body rates are ``ω = J(θ)ᵀ θ̇`` (the rate about
the third body axis, which the joints neither measure nor drive, taken as 0; the
plant's own drifts, a disturbance that the PD takes).

Keep ``bandwidth`` well below the dither frequency 1/ε of an ES law run on top
(100 rad/s for ε = 0.01): there the dish must still answer the dither as a free
inertia for the law's averaged gradient force (docs/scenarios.md, leo_tle).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from antenna_es.core.plant import PlantParams, derivative_cm, initial_state
from antenna_es.errors import ConfigError


@dataclass(frozen=True)
class JointTrackParams:
    """PD of the tracking servo: ``bandwidth`` ω (rad/s), ``damping_ratio`` ζ; torque limits (N·m)."""

    bandwidth: float = 5.0
    damping_ratio: float = 1.0
    max_torque: tuple[float, float] = (np.inf, np.inf)

    def __post_init__(self) -> None:
        for name in ('bandwidth', 'damping_ratio'):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) \
                    or not np.isfinite(v) or v <= 0:
                raise ConfigError(f'{name} must be a finite number > 0, got {v!r}')
            object.__setattr__(self, name, float(v))
        mt = tuple(float(v) for v in np.broadcast_to(np.asarray(self.max_torque, dtype=float), (2,)))
        if not all(v > 0 and not np.isnan(v) for v in mt):
            raise ConfigError(f'max_torque must be > 0 (inf for none), got {self.max_torque!r}')
        object.__setattr__(self, 'max_torque', mt)

    @property
    def kp(self) -> float:
        """Position gain, rad/s² per rad."""
        return self.bandwidth ** 2

    @property
    def kd(self) -> float:
        """Rate gain, rad/s² per rad/s."""
        return 2.0 * self.damping_ratio * self.bandwidth


def joint_acceleration(plant: PlantParams, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """``θ̈`` of the plant at state ``x`` (``(..., n)``) under torque ``tau`` (``(..., 2)``, broadcast)."""
    xc = np.moveaxis(np.asarray(x, dtype=float), -1, 0)
    xd = derivative_cm(plant, xc, np.moveaxis(np.asarray(tau, dtype=float), -1, 0))
    if plant.model == 'rigid':
        return np.stack([xd[2], xd[3]], axis=-1)
    # paper: θ̇1 = ωy, θ̇2 = cosθ1 ωz − sinθ1 ωx, differentiated
    s1, c1 = np.sin(xc[0]), np.cos(xc[0])
    return np.stack([xd[3], -xc[3] * (s1 * xc[4] + c1 * xc[2]) + c1 * xd[4] - s1 * xd[2]], axis=-1)


def inverse_dynamics(plant: PlantParams, theta, theta_dot) -> tuple[np.ndarray, np.ndarray]:
    """``(a, b)``: θ̈ = a + b τ per joint at joint state (θ, θ̇) (the model is affine and diagonal in τ)."""
    x = initial_state(plant, np.asarray(theta, dtype=float), np.asarray(theta_dot, dtype=float))
    probes = _PROBES.reshape((3,) + (1,) * (x.ndim - 1) + (2,))
    acc = joint_acceleration(plant, np.broadcast_to(x, (3,) + x.shape), probes)
    a = acc[0]
    return a, np.stack([acc[1, ..., 0], acc[2, ..., 1]], axis=-1) - a


_PROBES = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])     # zero torque, then a unit torque on each joint


class JointTracker:
    """``torque(θ, θ̇, target, rate, acc) -> τ``: computed-torque feed-forward plus PD (module docstring).

    ``theta``, ``theta_dot``: encoder angles and rates, (2,) or (B, 2); ``target``, ``rate``,
    ``acc``: the target's θd, θ̇d, θ̈d, (2,) (shared by a batch) or (B, 2).
    """

    def __init__(self, plant: PlantParams, params: JointTrackParams | None = None) -> None:
        self.plant = plant
        self.params = params or JointTrackParams()
        self._limit = np.asarray(self.params.max_torque)

    def feedforward(self, target, rate, acc) -> np.ndarray:
        """The torque that makes the model follow the target exactly, N·m."""
        a, b = inverse_dynamics(self.plant, target, rate)
        return (np.asarray(acc, dtype=float) - a) / b

    def torque(self, theta, theta_dot, target, rate, acc) -> np.ndarray:
        prm = self.params
        target = np.asarray(target, dtype=float)
        rate = np.asarray(rate, dtype=float)
        a, b = inverse_dynamics(self.plant, target, rate)
        cmd = (np.asarray(acc, dtype=float) - a + prm.kp * (target - np.asarray(theta, dtype=float))
               + prm.kd * (rate - np.asarray(theta_dot, dtype=float)))
        return np.clip(cmd / b, -self._limit, self._limit)

    def stiffness(self, target) -> np.ndarray:
        """The PD's position gain in N·m/rad per joint at ``target`` (kp times the model's inertia)."""
        _, b = inverse_dynamics(self.plant, target, np.zeros(2))
        return self.params.kp / b

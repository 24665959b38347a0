"""One simulated antenna and its receiver, sample by sample: the plant node's model, without ROS.

The same pieces as :func:`antenna_es.core.loop.simulate`, for one trajectory:
the compiled RK4 kernel (:class:`~antenna_es.core.plant.Trajectory`), the
received-power model and receiver chain (:class:`~antenna_es.core.power.PowerMeter`),
the measurement-noise generator seeded as the loop seeds it, and the held
torque.  Sample k is at ``t_k = k / rate_hz``; :meth:`PlantSimulation.step`
integrates one control period with the held torque, :meth:`PlantSimulation.step_held`
with the torque each command was in force for (realtime, :mod:`antenna_es.core.hold`).
"""
from __future__ import annotations

import math

import numpy as np

from antenna_es.core.beacon import DROPOUT_DB
from antenna_es.core.hold import HeldTorque
from antenna_es.core.plant import PlantParams, Trajectory, initial_state
from antenna_es.core.power import PowerMeter, PowerParams
from antenna_es.core.receiver import Receiver, ReceiverParams
from antenna_es.core.timing import sample_time
from antenna_es.errors import AntennaEsError, ConfigError


class Diverged(AntennaEsError):
    """The plant state is no longer finite."""


class PlantSimulation:
    """The antenna, its held torque and its receiver for one trajectory (see the module text)."""

    def __init__(self, plant: PlantParams, power: PowerParams, rate_hz: float, physics_rate_hz: float,
                 theta0, theta_dot0, seed: int, receiver: ReceiverParams | None = None) -> None:
        ratio = physics_rate_hz / rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ConfigError(f'physics_rate_hz ({physics_rate_hz:g}) must be a whole multiple of the sample '
                              f'rate ({rate_hz:g})')
        self.plant, self.rate_hz = plant, float(rate_hz)
        self.substeps = int(round(ratio))
        self.dt = 1.0 / physics_rate_hz
        x0 = initial_state(plant, np.atleast_2d(np.asarray(theta0, dtype=float)),
                           np.atleast_2d(np.asarray(theta_dot0, dtype=float)))
        self.traj = Trajectory(plant, x0[0])
        self.meter = PowerMeter(power)
        self.rng = np.random.default_rng(int(seed))
        receiver = receiver or ReceiverParams()
        self.receiver = None if receiver.ideal else Receiver(receiver, self.rate_hz, int(seed))
        self.fresh = False            # the last measure() delivered a new report (ideal: every sample)
        Trajectory(plant, x0[0]).step(self.dt, 1)       # load the compiled kernel now, not mid-run
        self.k = 0
        self.beacon_db = 0.0          # dB offset of the beacon (-inf: no signal)
        self.has_source = False

    @property
    def power(self) -> PowerParams:
        return self.meter.params

    @power.setter
    def power(self, params: PowerParams) -> None:
        self.meter.params = params

    @property
    def t(self) -> float:
        """Time of the current sample k, s."""
        return sample_time(self.k, self.rate_hz)

    @property
    def torque(self) -> tuple[float, float]:
        tau = self.traj.tau
        return float(tau[0, 0]), float(tau[1, 0])

    def hold(self, tau1: float, tau2: float) -> bool:
        """Hold ``(τ1, τ2)`` from now on; False (nothing changed) unless both are finite."""
        if not (math.isfinite(tau1) and math.isfinite(tau2)):
            return False
        self.traj.tau[0, 0] = tau1
        self.traj.tau[1, 0] = tau2
        return True

    def step(self) -> None:
        """One control period with the held torque: k → k + 1 (:class:`Diverged` if the state blew up)."""
        self.traj.step(self.dt, self.substeps)
        self.k += 1
        if not self.traj.finite():
            raise Diverged(f'the plant state diverged (non-finite) at t = {self.t:.3f} s with torque '
                           f'{list(self.torque)!r}; stopping')

    def step_held(self, held: HeldTorque) -> None:
        """One control period with the torque each command of ``held`` was really in force over it
        (realtime): an RK4 step is split where a command took effect.  A substep without a change of
        torque is the same RK4 step as :meth:`step`'s."""
        t0, t1 = self.t, sample_time(self.k + 1, self.rate_hz)
        tau = self.traj.tau
        if held.quiet(t1):                   # one torque for the whole period
            held.pieces(t0, t1)
            tau[0, 0], tau[1, 0] = held.torque
            self.traj.step(self.dt, self.substeps)
        else:
            for j in range(self.substeps):
                a = t0 + j * self.dt
                parts = held.pieces(a, t1 if j == self.substeps - 1 else a + self.dt)
                for duration, torque in parts:
                    tau[0, 0], tau[1, 0] = torque
                    self.traj.step(self.dt if len(parts) == 1 else duration, 1)
        self.k += 1
        if not self.traj.finite():
            raise Diverged(f'the plant state diverged (non-finite) at t = {self.t:.3f} s with torque '
                           f'{list(self.torque)!r}; stopping')

    def measure(self) -> float | None:
        """The received power of sample k, once per sample: the receiver's held output (:attr:`fresh`
        when a new report came with it); None before the source direction is known."""
        if not self.has_source:
            return None
        th1, th2 = self.traj.positions()
        rx = self.receiver
        if rx is None:
            self.fresh = True
            return self.meter.measure(th1, th2, self.rng, self.beacon_db)
        self.fresh = rx.sample(self.k, self.meter.detected(th1, th2, self.beacon_db),
                               lambda y: self.meter.read(y, self.rng))
        return float(rx.value)

    @property
    def measured_at(self) -> float:
        """When the power of the last :meth:`measure` was measured, s (its own sample, ideally)."""
        return self.t if self.receiver is None else self.receiver.stamp

    def set_source(self, direction) -> tuple[bool, str | None]:
        """The source's direction (base frame, normalised here): ``(taken, warning text or None)``; a
        vector that is not finite or is zero is refused (the last direction stays)."""
        d = np.asarray(direction, dtype=float)
        norm = float(np.linalg.norm(d))
        if not (d.shape == (3,) and np.all(np.isfinite(d)) and norm > 1e-12):
            return False, f'{d.tolist()!r} is not a direction; keeping the last one'
        note = None
        if abs(norm - 1.0) > 1e-6:
            note = f'|direction| = {norm:.6g}, not a unit vector; normalised'
            d = d / norm
        self.meter.set_source(d)
        self.has_source = True
        return True, note

    def set_level(self, level_db: float) -> tuple[bool, str | None]:
        """The beacon's level (dB; <= DROPOUT_DB: no signal): ``(a level at all, warning text or None)``;
        a level the power model cannot take (paper) is ignored with a warning."""
        if math.isnan(level_db) or level_db == math.inf:
            return False, f'{level_db!r} is not a beacon level (dB); keeping {self.beacon_db:g} dB'
        db = -math.inf if level_db <= DROPOUT_DB else float(level_db)
        if self.power.model == 'paper' and db != 0.0:
            return True, (f'beacon level {level_db:g} dB ignored: fading and dropouts apply to the dB patterns '
                          f'(power.model gaussian or airy), not paper')
        self.beacon_db = db
        return True, None

"""Headless closed loop: the reference the SIL node graph must reproduce.

Built only from the functions the nodes call, in the order they call them.
Per control period k (t_k = k / rate_hz):

1. the plant measures ``p_k = received_power(θ(t_k), source(t_k), beacon(t_k))``
   (plant_simulator publishes it); with a non-ideal ``receiver:`` section, p_k is
   the receiver's held output instead (:class:`antenna_es.core.receiver.Receiver`),
2. the controller answers ``τ_k = ESController.step(t_k, p_k)``
   (es_controller publishes it),
3. the plant integrates ``substeps`` RK4 steps of ``1/physics_rate_hz`` with
   ``τ_k`` held (zero-order hold).

Vectorised over a batch of initial postures (state kept component-major,
``(n, B)``, so every array operation runs over contiguous memory).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from antenna_es.core.beacon import Beacon
from antenna_es.core.es_law import ESController
from antenna_es.core.geometry import direction_to_angles
from antenna_es.core.plant import MODELS, initial_state, joint_velocities
from antenna_es.core.power import detect, ideal_power, read, received_power
from antenna_es.core.receiver import Receiver
from antenna_es.core.scenario import Scenario
from antenna_es.core.timing import sample_time

__all__ = ['LoopResult', 'sample_time', 'simulate']


@dataclass(frozen=True)
class LoopResult:
    """Recorded closed loop, every ``record_every``-th control sample.

    ``t`` (T,) s; ``theta``, ``theta_dot``, ``tau`` (T, B, 2) rad, rad/s, N·m;
    ``power`` (T, B) in the power model's unit; ``source_theta`` (T, 2).  With the scenario's
    ``modes:`` on (core.pointing): ``mode`` (T, B) int8, each sample's mode as an index into
    :data:`antenna_es.core.modes.MODES` (:meth:`mode_names`), and ``mode_events``, per trajectory the
    list of ``(t, mode, why)`` switches; else None and ().
    """

    t: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    tau: np.ndarray
    power: np.ndarray
    source_theta: np.ndarray
    steps: int                  # plant RK4 steps per trajectory
    mode: np.ndarray | None = None
    mode_events: tuple = ()

    def error(self) -> np.ndarray:
        """θ − θd over time, (T, B, 2)."""
        return self.theta - self.source_theta[:, None, :]

    def mode_names(self) -> np.ndarray:
        """``mode`` as names, (T, B) str."""
        from antenna_es.core.modes import MODES
        return np.asarray(MODES)[self.mode]


def simulate(scn: Scenario, theta0=None, theta_dot0=None, duration: float | None = None,
             record_every: int = 1, progress: Callable[[float], None] | None = None,
             controller=None) -> LoopResult:
    """Run the closed loop of ``scn`` from a batch of initial postures.

    ``theta0``: (2,) or (B, 2) rad (default: the scenario's initial position).
    ``controller``: any object with ``step(t, p[, theta, theta_dot]) -> τ``
    (default: the scenario's ES law, under its pointing modes when ``modes.enabled``:
    :class:`antenna_es.core.pointing.ModeController`); one with ``needs_angles`` gets
    the encoder angles and rates too (the baselines of ``core.baselines``).
    """
    from antenna_es.core import _rk4  # numba: here, not at import
    theta0 = np.asarray(scn.initial_position if theta0 is None else theta0, dtype=float)
    theta0 = np.atleast_2d(theta0)
    if theta_dot0 is None:
        theta_dot0 = np.broadcast_to(np.asarray(scn.initial_velocity, dtype=float), theta0.shape)
    x = np.array(initial_state(scn.plant, theta0, theta_dot0).T, order="C")     # (n, B), stepped in place
    if controller is None and scn.modes.enabled:
        from antenna_es.core.pointing import ModeController
        controller = ModeController(scn, theta0.shape[0])
    es = ESController(scn.es) if controller is None else controller
    needs_angles = getattr(es, 'needs_angles', False)
    modes = getattr(es, 'mode_index', None)
    rng = np.random.default_rng(scn.seed)
    beacon = Beacon(scn.beacon, scn.seed) if scn.beacon.active else None
    rx = None if scn.receiver.ideal else Receiver(scn.receiver, scn.rate_hz, scn.seed)
    duration = scn.duration if duration is None else duration
    n_ctrl = int(round(duration * scn.rate_hz))
    n_sub = scn.substeps
    dt = 1.0 / scn.physics_rate_hz
    n_rec = (n_ctrl + record_every - 1) // record_every
    batch = theta0.shape[0]
    rec_t = np.empty(n_rec)
    rec_theta = np.empty((n_rec, batch, 2))
    rec_thdot = np.empty((n_rec, batch, 2))
    rec_tau = np.empty((n_rec, batch, 2))
    rec_p = np.empty((n_rec, batch))
    rec_src = np.empty((n_rec, 2))
    rec_mode = None if modes is None else np.empty((n_rec, batch), dtype=np.int8)
    report_every = max(1, n_ctrl // 100)
    static = scn.source.is_static
    src = scn.source.direction_at(0.0)
    paper = scn.power.model == 'paper'           # the only model that needs the source's angles
    src_angles = direction_to_angles(src) if paper else None   # as the plant node computes them
    src_theta = scn.source.angles_at(0.0)
    kernel_args = (MODELS.index(scn.plant.model), *map(float, scn.plant.inertia), *map(float, scn.plant.damping))
    for k in range(n_ctrl):
        t = sample_time(k, scn.rate_hz)
        if not static:
            src = scn.source.direction_at(t)
            src_angles = direction_to_angles(src) if paper else None
            src_theta = scn.source.angles_at(t)
        theta = x[0:2].T                         # a (B, 2) view: each joint's column is a row of x
        level = beacon.level_db(t) if beacon else 0.0
        if rx is None:
            p = received_power(scn.power, theta, src, rng, level, src_angles)
        else:
            rx.sample(k, detect(scn.power, ideal_power(scn.power, theta, src, src_angles), level),
                      lambda y: read(scn.power, y, rng))
            p = rx.value
        if needs_angles:                         # x is stepped in place: the controller gets its own
            tau = es.step(t, p, theta.copy(), np.array(joint_velocities(scn.plant, x.T)))
        else:
            tau = es.step(t, p)
        if k % record_every == 0:
            i = k // record_every
            rec_t[i] = t
            rec_theta[i] = theta
            rec_thdot[i] = joint_velocities(scn.plant, x.T)
            rec_tau[i] = tau
            rec_p[i] = p
            rec_src[i] = src_theta
            if rec_mode is not None:
                rec_mode[i] = es.mode_index
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (batch, 2):              # a controller's (2,) for the whole batch, say
            tau = np.broadcast_to(tau, (batch, 2)).copy()
        tau_cm = np.ascontiguousarray(tau.T)        # (a view of ESController's (2, B) result: no copy)
        _rk4.integrate(*kernel_args, x, tau_cm, dt, n_sub)    # rk4_step_cm's kernel, on x in place
        if progress is not None and k % report_every == 0:
            progress((k + 1) / n_ctrl)
    events = () if rec_mode is None else tuple(list(e) for e in es.events)
    return LoopResult(rec_t, rec_theta, rec_thdot, rec_tau, rec_p, rec_src, n_ctrl * n_sub, rec_mode, events)

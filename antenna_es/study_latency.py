"""The ``latency`` study: closed-loop convergence over (ε, receiver latency) and (ε, reporting rate),
next to what the delayed averaged system (:mod:`antenna_es.core.latency`) predicts.

Each grid cell is one headless run of a batch of postures: two *near* ones, θd ± (a, −a),
started with the dither's own oscillation velocity so that the averaged state starts at
rest (no O(1) start-up kick), which probe the local stability the theory predicts, and the
scenario's named postures (the paper's blue, red, yellow, from rest), which show how far the
local result carries.  The parts framework of :mod:`antenna_es.studies` runs, resumes and
merges the cells; two more parts hold the theory's maps.
"""
from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

#: parts per map kind: one closed-loop run per cell
KINDS = ('delay', 'rate')


@dataclasses.dataclass(frozen=True)
class LatencySpec:
    epsilons: tuple = (0.005, 0.0075, 0.01, 0.015, 0.02, 0.025)
    latencies: tuple = tuple(round(0.002 * i, 3) for i in range(21))      # s: 0 … 40 ms, the 500 Hz grid
    rates: tuple = (10.0, 15.0, 20.0, 30.0, 50.0, 75.0, 100.0, 150.0, 250.0)   # receiver reports/s
    duration: float = 150.0          # s per run
    near: float = 0.05               # rad: the near postures θd ± (near, −near)
    scenario: str = 'paper'

    def items(self) -> list[tuple[str, float, float]]:
        return ([('delay', e, d) for e in self.epsilons for d in self.latencies]
                + [('rate', e, r) for e in self.epsilons for r in self.rates])

    def part_name(self, kind: str, eps: float, value: float) -> str:
        return f'delay_eps_{eps:g}_lat_{value * 1e3:g}ms' if kind == 'delay' else f'rate_eps_{eps:g}_{value:g}Hz'


def scenario_for(spec: LatencySpec, eps: float, latency_s: float = 0.0, rate_hz: float = 0.0):
    """The study's scenario at one cell: ε, and the receiver's latency or reporting rate."""
    from antenna_es.core.receiver import ReceiverParams
    from antenna_es.core.scenario import load_scenario
    base = load_scenario(spec.scenario)
    return dataclasses.replace(base, es=dataclasses.replace(base.es, epsilon=eps),
                               receiver=ReceiverParams(rate_hz=rate_hz, latency_s=latency_s))


def rest_start_rates(scn, theta0) -> np.ndarray:
    """Joint rates (B, 2) at which a closed loop starting at ``theta0`` has its averaged state at rest.

    The dither's oscillation velocity at phase 0, Σ Ui(0) Yi (docs/averaging.md, "Initial
    conditions"): a loop started from rest instead gets an O(1) averaged velocity kick.
    """
    from antenna_es.core import averaged as av
    from antenna_es.core.plant import initial_state, joint_velocities
    from antenna_es.core.power import cost
    theta0 = np.atleast_2d(np.asarray(theta0, dtype=float))
    src = scn.source.direction_at(0.0)
    x = initial_state(scn.plant, theta0)
    xbar = av.averaged_initial_state(scn.plant, scn.es, lambda th: cost(scn.power, th, src, scn.es.p0), x)
    return joint_velocities(scn.plant, x) - joint_velocities(scn.plant, xbar)


def settled(t: np.ndarray, err: np.ndarray, period: float, duration: float,
            floor: float = 1e-3, far: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Which runs converge to a steady point, and that point (θ − θd), per run.

    ``err`` (T, B, 2) is θ − θd; each run is first averaged over one dither ``period`` (s),
    which removes the O(ε) dither motion.  A run converges when it stays finite, its swing
    about its mean over the last quarter of ``duration`` is below ``floor`` rad or has
    shrunk since the second quarter (a growing oscillation or a limit cycle has not), and
    that mean is within ``far`` rad of θd.  Returns (converged (B,), mean (B, 2)).
    """
    finite = np.all(np.isfinite(err), axis=(0, 2))
    e = np.where(np.isfinite(err), err, 1e3)
    step = float(t[1] - t[0])
    n = max(1, int(round(period / step)))
    c = np.cumsum(np.concatenate([np.zeros((1,) + e.shape[1:]), e]), axis=0)
    smooth = (c[n:] - c[:-n]) / n
    ts = t[n - 1:] - 0.5 * (n - 1) * step
    late = ts >= 0.75 * duration
    mid = (ts >= 0.25 * duration) & (ts < 0.5 * duration)
    mean = smooth[late].mean(axis=0)
    swing = np.linalg.norm(smooth - mean, axis=-1)
    late_swing, mid_swing = swing[late].max(axis=0), swing[mid].max(axis=0)
    ok = finite & ((late_swing < floor) | (late_swing < 0.8 * mid_swing)) & (np.linalg.norm(mean, axis=-1) < far)
    return ok, np.where(finite[:, None], mean, np.nan)


def cell(spec: LatencySpec, kind: str, eps: float, value: float) -> dict[str, Any]:
    """One closed-loop run of the near and named postures at one cell, with the prediction."""
    from antenna_es.core import latency as lat
    from antenna_es.core.es_law import DITHERS
    from antenna_es.core.loop import simulate
    scn = scenario_for(spec, eps, latency_s=value if kind == 'delay' else 0.0,
                       rate_hz=value if kind == 'rate' else 0.0)
    theta_d = scn.source.angles_at(0.0)
    near = theta_d + spec.near * np.array([[1.0, -1.0], [-1.0, 1.0]])
    named = np.array(list(scn.postures.values()), dtype=float).reshape(-1, 2)
    theta0 = np.vstack([near, named])
    rates0 = np.vstack([rest_start_rates(scn, near), np.zeros_like(named)])
    with np.errstate(all='ignore'):                        # a diverging run overflows on its way to NaN
        res = simulate(scn, theta0, rates0, duration=spec.duration, record_every=5)
        ok, mean = settled(res.t, res.error(), DITHERS[scn.es.dither].period * eps, spec.duration)
    pred = lat.predict(scn.plant, scn.es, scn.power, scn.receiver, scn.rate_hz, theta_d)
    return {'kind': kind, 'epsilon': eps, 'latency_s': value if kind == 'delay' else 0.0,
            'receiver_rate_hz': value if kind == 'rate' else 0.0,
            'near_converged': bool(ok[:2].all()), 'named_converged': int(ok[2:].sum()), 'named': len(named),
            'offset_near': np.nanmean(mean[:2], axis=0).tolist() if ok[:2].all() else None,
            'predicted': pred.as_dict()}


def theory_delay(spec: LatencySpec, n_eps: int = 24, n_lat: int = 81) -> dict[str, Any]:
    """The predicted decay rate over a fine (ε, latency) grid (latency added continuously to
    the ideal receiver) and each ε's first delay limit."""
    from antenna_es.core import latency as lat
    from antenna_es.core.receiver import ReceiverParams
    eps_axis = np.geomspace(min(spec.epsilons) / 1.15, max(spec.epsilons) * 1.15, n_eps)
    lat_axis = np.linspace(0.0, max(spec.latencies) * 1.05, n_lat)
    decay = np.empty((n_eps, n_lat))
    limit = np.empty(n_eps)
    for i, eps in enumerate(eps_axis):
        scn = scenario_for(spec, float(eps))
        theta_d = scn.source.angles_at(0.0)
        for j, extra in enumerate(lat_axis):
            decay[i, j] = lat.stability(scn.plant, scn.es, scn.power, ReceiverParams(), scn.rate_hz, theta_d,
                                        extra_delay=float(extra))[1]
        limit[i] = lat.predict(scn.plant, scn.es, scn.power, ReceiverParams(), scn.rate_hz,
                               theta_d).latency_limit_s
    return {'epsilon': eps_axis.tolist(), 'latency_s': lat_axis.tolist(), 'decay_rate': decay.tolist(),
            'latency_limit_s': limit.tolist()}


def theory_rate(spec: LatencySpec, n_eps: int = 16, n_rate: int = 25) -> dict[str, Any]:
    """The predicted decay rate over a fine (ε, reporting rate) grid."""
    from antenna_es.core import latency as lat
    from antenna_es.core.receiver import ReceiverParams
    eps_axis = np.geomspace(min(spec.epsilons) / 1.15, max(spec.epsilons) * 1.15, n_eps)
    rate_axis = np.geomspace(min(spec.rates) / 1.2, max(spec.rates) * 1.2, n_rate)
    decay = np.empty((n_eps, n_rate))
    for i, eps in enumerate(eps_axis):
        scn = scenario_for(spec, float(eps))
        theta_d = scn.source.angles_at(0.0)
        for j, rate in enumerate(rate_axis):
            rx = ReceiverParams(rate_hz=float(min(rate, scn.rate_hz)))
            decay[i, j] = lat.stability(scn.plant, scn.es, scn.power, rx, scn.rate_hz, theta_d)[1]
    return {'epsilon': eps_axis.tolist(), 'receiver_rate_hz': rate_axis.tolist(), 'decay_rate': decay.tolist()}


def parts(spec: LatencySpec) -> list[tuple[str, Any]]:
    """(name, thunk) for every part: the two theory maps, then one cell each."""
    out: list[tuple[str, Any]] = [('theory_delay', lambda: theory_delay(spec)),
                                  ('theory_rate', lambda: theory_rate(spec))]
    out += [(spec.part_name(k, e, v), lambda k=k, e=e, v=v: cell(spec, k, e, v)) for k, e, v in spec.items()]
    return out

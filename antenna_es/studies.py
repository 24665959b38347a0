"""Headless batch studies (issue 7): basin of attraction, gains, controller comparison, leo_tle and
(issue 15) convergence against receiver latency and reporting rate (:mod:`antenna_es.study_latency`).

Every study is a list of independent *work items* (a chunk of a posture
grid, one gain pair, one controller × scenario) whose results are saved as
one file each under ``OUT/<study>/parts/``.  A study can therefore be
resumed (existing parts are skipped) and spread over machines without code
changes: run ``antenna-es study basin --chunk i/N`` as N jobs (a job array,
Dask or Ray tasks calling :func:`run_part`), then ``--merge`` (or any plain
run, which only computes missing parts) gathers them.
"""
from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from antenna_es.errors import ConfigError
from antenna_es.study_latency import LatencySpec

TOL = 0.05          # rad: the convergence band of the paper scenario
Progress = Callable[[str], None]


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# --------------------------------------------------------------------------
# basin of attraction
# --------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class BasinSpec:
    n: int = 100                 # grid points per axis
    duration: float = 100.0      # s, the paper's T
    chunks: int = 20
    span: float = np.pi          # θ1, θ2 ∈ [−span, span]

    def grid(self) -> np.ndarray:
        axis = np.linspace(-self.span, self.span, self.n)
        g1, g2 = np.meshgrid(axis, axis, indexing='ij')
        return np.stack([g1.ravel(), g2.ravel()], axis=-1)

    def chunk_indices(self, i: int) -> np.ndarray:
        return np.array_split(np.arange(self.n * self.n), self.chunks)[i]


def basin_chunk(spec: BasinSpec, i: int) -> dict[str, np.ndarray]:
    """Run chunk ``i``: converged flag and convergence time per posture of the chunk."""
    from antenna_es.analysis.metrics import convergence_time
    from antenna_es.core.loop import simulate
    from antenna_es.core.scenario import load_scenario
    scn = load_scenario('paper')
    idx = spec.chunk_indices(i)
    theta0 = spec.grid()[idx]
    res = simulate(scn, theta0, duration=spec.duration, record_every=50)        # 0.1 s records
    err = np.linalg.norm(res.error(), axis=-1)                                  # (T, B)
    t_conv = np.array([np.nan if (tc := convergence_time(res.t, err[:, b], tol=TOL)) is None else tc
                       for b in range(len(idx))])
    return {'index': idx, 'theta0': theta0, 't_converge': t_conv, 'converged': np.isfinite(t_conv),
            'final_error': err[-1]}


# --------------------------------------------------------------------------
# gains: steady θ1 offset and convergence time vs ε and k2/k1
# --------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class GainsSpec:
    epsilons: tuple = (0.005, 0.01, 0.02, 0.04)
    ratios: tuple = (0.25, 0.35, 0.42, 0.5, 0.7, 1.0)
    k1: float = 0.2
    duration: float = 100.0
    samples_per_period: float = 2 * np.pi * 0.01 * 500.0    # the paper's 31.4 samples per dither period

    def items(self) -> list[tuple[float, float]]:
        return [(e, r) for e in self.epsilons for r in self.ratios]


def gains_item(spec: GainsSpec, eps: float, ratio: float) -> dict[str, Any]:
    from antenna_es.analysis.metrics import convergence_time
    from antenna_es.core import averaged as av
    from antenna_es.core.loop import simulate
    from antenna_es.core.power import cost
    from antenna_es.core.scenario import load_scenario
    base = load_scenario('paper')
    rate = max(500.0, round(spec.samples_per_period / (2 * np.pi * eps) / 100) * 100)
    scn = dataclasses.replace(base, rate_hz=rate, physics_rate_hz=2 * rate,
                              es=dataclasses.replace(base.es, k1=spec.k1, k2=ratio * spec.k1, epsilon=eps))
    res = simulate(scn, scn.postures['red'], duration=spec.duration, record_every=max(1, int(rate / 50)))
    err = res.error()[:, 0, :]
    late = res.t >= spec.duration - 10.0
    src = scn.source.direction_at(0.0)
    theta_d = scn.source.angles_at(0.0)
    h = lambda th: cost(scn.power, th, src, scn.es.p0)           # noqa: E731
    tc = convergence_time(res.t, np.linalg.norm(err, axis=-1), tol=TOL)
    return {'epsilon': eps, 'ratio': ratio, 'k1': spec.k1, 'k2': ratio * spec.k1, 'rate_hz': rate,
            'offset': err[late].mean(axis=0).tolist(), 't_converge': tc,
            'paper_averaged': av.steady_offset(scn.plant, scn.es, h, theta_d, False).tolist(),
            'corrected_averaged': av.steady_offset(scn.plant, scn.es, h, theta_d, True).tolist()}


# --------------------------------------------------------------------------
# compare: controllers x scenarios
# --------------------------------------------------------------------------
CONTROLLERS = ('es', 'classical_es', 'step_track', 'cernml_es')
COMPARE_SCENARIOS = ('paper', 'depoint', 'leo_pass')


def make_controller(name: str, scn, tuning: dict | None = None):
    """A controller for scenario ``scn``; baselines scaled to its pattern (core.baselines.make_baseline);
    ``tuning``: a baseline's parameter fields over that (antenna_es.baseline_tuning's grids)."""
    from antenna_es.core.baselines import cernml_for_scenario, make_baseline
    from antenna_es.core.es_law import ESController
    if name == 'es':
        return ESController(scn.es)
    if name == 'cernml_es':
        return make_baseline(name, scn.power.model, scn.power.beamwidth, {**cernml_for_scenario(scn), **(tuning or {})})
    ctrl = make_baseline(name, scn.power.model, scn.power.beamwidth)
    if tuning:
        ctrl.params = dataclasses.replace(ctrl.params, **tuning)
    return ctrl


def _compare_scenario(name: str):
    from antenna_es.core.scenario import load_scenario
    if name == 'leo_pass':
        # 100 s around the zenith pass (the keyhole), starting on the source
        scn = load_scenario('leo_pass', {'source.pass_peak_time': 50.0})
        th0 = scn.source.angles_at(0.0)
        return dataclasses.replace(scn, duration=100.0, initial_position=tuple(th0))
    return load_scenario(name)


def compare_item(controller: str, scenario: str, tuning: dict | None = None) -> dict[str, Any]:
    from antenna_es.analysis.metrics import convergence_time, torque_stats
    from antenna_es.analysis.tracking import pointing_loss_series, repeak_report, tracking_summary
    from antenna_es.core.loop import simulate
    scn = _compare_scenario(scenario)
    ctrl = make_controller(controller, scn, tuning)
    theta0 = scn.posture('red') if scenario == 'paper' else np.asarray(scn.initial_position)
    res = simulate(scn, theta0, record_every=5, controller=ctrl)
    out: dict[str, Any] = {'controller': controller, 'scenario': scenario,
                           'needs_angles': bool(getattr(ctrl, 'needs_angles', False)),
                           'torque_rms_Nm': torque_stats(res.tau[:, 0])['rms']}
    if scn.power.model == 'paper':
        err = np.linalg.norm(res.error()[:, 0], axis=-1)
        out['t_converge'] = convergence_time(res.t, err, tol=TOL)
        out['steady_error_rad'] = float(np.mean(err[res.t >= res.t[-1] - 10.0]))
    else:
        dirs = np.stack([scn.source.direction_at(t) for t in res.t])
        alpha, loss = pointing_loss_series(res.theta[:, 0], dirs, scn.power.beamwidth)
        out.update(tracking_summary(res.t, alpha, loss, scn.power.beamwidth))
        if scn.source.motion == 'step':
            rows = repeak_report(res.t, loss, [s[0] for s in scn.source.steps])
            out['repeak_s'] = [r['repeak_s'] for r in rows]
            out['steady_rms_loss_db'] = [r['steady_rms_loss_db'] for r in rows]
        out['_series'] = {'t': res.t, 'loss_db': loss}
    return out


# --------------------------------------------------------------------------
# leo_tle: program track alone, program track + ES, ES alone (issue 16)
# --------------------------------------------------------------------------
LEO_TLE_CONTROLLERS = ('program', 'program_es', 'es')
#: the pass (leo_tle) and the pass with a 30 s beacon loss (leo_tle_loss): the same study on each
LEO_TLE_STUDIES = ('leo_tle', 'leo_tle_loss')
#: a controller has recovered from a beacon loss once its loss stays below this, dB
RECOVERED_DB = 0.1


def leo_tle_scenario(overrides: dict[str, Any] | None = None, duration: float | None = None,
                     name: str = 'leo_tle'):
    """Scenario ``name`` (leo_tle, leo_tle_loss) started where the controller's (aged) ephemeris points at
    t = 0, at its rate: the hand-over every controller of the comparison starts from."""
    from antenna_es.core.program_track import controller_ephemeris
    from antenna_es.core.scenario import load_scenario
    scn = load_scenario(name, overrides)
    th0, rate0, _ = controller_ephemeris(scn).track(0.0)
    return dataclasses.replace(scn, initial_position=tuple(th0.tolist()), initial_velocity=tuple(rate0.tolist()),
                               duration=scn.duration if duration is None else float(duration))


def outage_report(t: np.ndarray, loss_db: np.ndarray, dropouts) -> list[dict[str, Any]]:
    """Per beacon loss ``[a, b]``: RMS and max loss during it, and ``recovered_s``: the time after b
    from which the loss stays below :data:`RECOVERED_DB` to the end (None: it never does)."""
    rows = []
    for a, b in dropouts:
        during = (t >= a) & (t < b)
        after = t >= b
        above = np.flatnonzero(after & (loss_db >= RECOVERED_DB))
        if not after.any():
            rec = None
        elif above.size == 0:
            rec = 0.0
        else:
            rec = float(t[above[-1] + 1] - b) if above[-1] + 1 < t.size else None
        rows.append({'start_s': float(a), 'end_s': float(b),
                     'rms_loss_db': float(np.sqrt(np.mean(loss_db[during] ** 2))) if during.any() else None,
                     'max_loss_db': float(loss_db[during].max()) if during.any() else None,
                     'recovered_s': rec})
    return rows


def leo_tle_item(controller: str, overrides: dict[str, Any] | None = None,
                 duration: float | None = None, scenario: str = 'leo_tle') -> dict[str, Any]:
    """One controller over the pass of ``scenario``: the pointing loss against the true satellite (50 Hz),
    and with beacon losses, the loss during each and the recovery after it."""
    from antenna_es.analysis.metrics import torque_stats
    from antenna_es.analysis.tracking import pointing_loss_series, tracking_summary
    from antenna_es.core.es_law import ESController
    from antenna_es.core.loop import simulate
    from antenna_es.core.program_track import make_program_controller
    if controller not in LEO_TLE_CONTROLLERS:
        raise ConfigError(f'controller {controller!r} is unknown; allowed: {", ".join(LEO_TLE_CONTROLLERS)}')
    scn = leo_tle_scenario(overrides, duration, scenario)
    ctrl = ESController(scn.es) if controller == 'es' else make_program_controller(controller, scn)
    res = simulate(scn, record_every=max(1, int(round(scn.rate_hz / 50))), controller=ctrl)
    dirs = np.stack([scn.source.direction_at(t) for t in res.t])
    alpha, loss = pointing_loss_series(res.theta[:, 0], dirs, scn.power.beamwidth)
    elevation = np.pi / 2 - np.array([scn.source.angles_at(t)[0] for t in res.t])
    out = {'controller': controller, 'scenario': scenario, 'duration_s': scn.duration,
           'along_track_s': scn.program.along_track_s, 'torque_rms_Nm': torque_stats(res.tau[:, 0])['rms'],
           **tracking_summary(res.t, alpha, loss, scn.power.beamwidth),
           '_series': {'t': res.t, 'loss_db': loss, 'elevation': elevation}}
    if scn.beacon.dropouts:
        out['dropouts'] = outage_report(res.t, loss, scn.beacon.dropouts)
    return out


# --------------------------------------------------------------------------
# parts, resume, merge
# --------------------------------------------------------------------------
def _parts(study: str, basin: BasinSpec, gains: GainsSpec,
           latency: LatencySpec | None = None) -> list[tuple[str, Callable[[], Any]]]:
    if study == 'basin':
        return [(f'chunk_{i:03d}_of_{basin.chunks:03d}', lambda i=i: basin_chunk(basin, i))
                for i in range(basin.chunks)]
    if study == 'gains':
        return [(f'eps_{e:g}_ratio_{r:g}', lambda e=e, r=r: gains_item(gains, e, r)) for e, r in gains.items()]
    if study == 'compare':
        return [(f'{c}__{s}', lambda c=c, s=s: compare_item(c, s)) for s in COMPARE_SCENARIOS for c in CONTROLLERS]
    if study == 'latency':
        from antenna_es.study_latency import parts
        return parts(latency or LatencySpec())
    if study in LEO_TLE_STUDIES:
        return [(c, lambda c=c: leo_tle_item(c, scenario=study)) for c in LEO_TLE_CONTROLLERS]
    raise ConfigError(f'study {study!r} is unknown; allowed: basin, gains, compare, latency, leo_tle, '
                      f'leo_tle_loss, all')


def part_names(study: str, basin: BasinSpec = BasinSpec(), gains: GainsSpec = GainsSpec(),
               latency: LatencySpec | None = None) -> list[str]:
    """The names of a study's parts, in order (what ``run_part`` takes)."""
    return [name for name, _ in _parts(study, basin, gains, latency)]


def _save(path: Path, value: Any) -> None:
    tmp = path.with_suffix('.tmp')
    with open(tmp, 'wb') as fh:
        if isinstance(value, dict) and all(isinstance(v, np.ndarray) for v in value.values()):
            np.savez(fh, **value)
        else:
            np.savez(fh, json=np.array(json.dumps(value, default=_json_default)),
                     **{f'series_{k}': v for k, v in (value.get('_series') or {}).items()})
    tmp.replace(path)                 # atomic: a killed job never leaves a half part


def _json_default(o):
    if isinstance(o, np.ndarray):
        return None                   # series are stored beside the JSON
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(type(o))


def _load(path: Path) -> Any:
    with np.load(path) as z:
        if 'json' in z.files:
            value = json.loads(str(z['json']))
            series = {k[len('series_'):]: z[k] for k in z.files if k.startswith('series_')}
            if series:
                value['_series'] = series
            return value
        return {k: z[k] for k in z.files}


def compute_part(study: str, name: str, basin: BasinSpec = BasinSpec(), gains: GainsSpec = GainsSpec(),
                 latency: LatencySpec | None = None) -> Any:
    """One part's value (not saved): what a Dask worker runs.  A failure raises PartError naming it."""
    from antenna_es.study_dask import PartError
    parts = dict(_parts(study, basin, gains, latency))
    if name not in parts:
        raise ConfigError(f'part {name!r} is not in study {study!r}')
    try:
        return parts[name]()
    except Exception as exc:
        raise PartError(f'study {study}: part {name} failed: {type(exc).__name__}: {exc}') from exc


def part_path(study: str, name: str, out: Path) -> Path:
    return out / study / 'parts' / f'{name}.npz'


def save_part(study: str, name: str, out: Path, value: Any) -> Path:
    path = part_path(study, name, out)
    path.parent.mkdir(parents=True, exist_ok=True)
    _save(path, value)
    return path


def run_part(study: str, name: str, out: Path, basin: BasinSpec = BasinSpec(),
             gains: GainsSpec = GainsSpec(), latency: LatencySpec | None = None) -> Path:
    """Compute one part (a no-op if its file exists); the unit a job array or Ray task runs."""
    path = part_path(study, name, out)
    if not path.exists():
        save_part(study, name, out, compute_part(study, name, basin, gains, latency))
    return path


def run_study(study: str, out: Path, basin: BasinSpec = BasinSpec(), gains: GainsSpec = GainsSpec(),
              chunk: tuple[int, int] | None = None, progress: Progress = _stderr,
              latency: LatencySpec | None = None, scheduler: Any = 'serial') -> list[Path]:
    """Compute the missing parts (all, or every N-th starting at i for ``chunk=(i, N)``).

    ``scheduler``: 'serial' (in this process), 'local' (a Dask LocalCluster), a Dask scheduler
    address, or a ``distributed.Client`` (:mod:`antenna_es.study_dask`).  Each part is saved as
    it completes, whichever runs it.
    """
    from antenna_es import study_dask
    parts = _parts(study, basin, gains, latency)
    chosen = parts if chunk is None else parts[chunk[0]::chunk[1]]
    paths = [part_path(study, name, out) for name, _ in chosen]
    todo = [name for (name, _), path in zip(chosen, paths) if not path.exists()]
    cached = len(chosen) - len(todo)
    t0 = time.perf_counter()
    if not todo:
        progress(f'[study {study}] {len(chosen)}/{len(chosen)} parts cached in {out / study / "parts"}')
        return paths
    with study_dask.client_for(scheduler) as client:
        where = 'in this process' if client is None else f'on {study_dask.describe(client)}'
        progress(f'[study {study}] {len(chosen)} parts: {cached} cached, {len(todo)} to run {where}')
        if client is not None:
            study_dask.run_parts(client, f'study {study}', todo, compute_part,
                                 [(study, n, basin, gains, latency) for n in todo],
                                 lambda n, v: save_part(study, n, out, v), progress,
                                 total=len(chosen), cached=cached)
            return paths
        for k, name in enumerate(todo):
            run_part(study, name, out, basin, gains, latency)
            progress(f'[study {study}] {cached + k + 1}/{len(chosen)} done: {name} '
                     f'({time.perf_counter() - t0:.0f} s elapsed)')
    return paths


def merge(study: str, out: Path, basin: BasinSpec = BasinSpec(), gains: GainsSpec = GainsSpec(),
          latency: LatencySpec | None = None) -> Any:
    """Gather every part; raise naming the missing ones if any."""
    parts = _parts(study, basin, gains, latency)
    missing = [n for n, _ in parts if not (out / study / 'parts' / f'{n}.npz').exists()]
    if missing:
        raise ConfigError(f'study {study}: {len(missing)} part(s) missing, e.g. {missing[0]}; '
                          f'run them first (antenna-es study {study} --out {out})')
    loaded = [_load(out / study / 'parts' / f'{n}.npz') for n, _ in parts]
    if study == 'latency':              # the two theory maps come first (study_latency.parts)
        return {'theory_delay': loaded[0], 'theory_rate': loaded[1], 'cells': loaded[2:]}
    if study != 'basin':
        return loaded
    n = basin.n * basin.n
    merged = {'t_converge': np.full(n, np.nan), 'converged': np.zeros(n, bool), 'final_error': np.full(n, np.nan)}
    for part in loaded:
        for key in merged:
            merged[key][part['index']] = part[key]
    merged['theta0'] = basin.grid()
    return merged

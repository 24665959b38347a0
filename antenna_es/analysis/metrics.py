"""Run metrics as pure functions on numpy arrays (no rclpy, no bag reading).

Everything here takes plain arrays in SI units (time in s, angles in rad,
torque in N·m, power in the power model's unit) so that both the headless
loop (``core.loop.LoopResult``) and a bag adapter can call it.

Conventions:

* ``err`` is the joint-angle error ``θ − θd`` (raw angles, as in the paper's
  Fig. 3 and its cost ``h = ½|θ − θd|² + c``); it is *not* wrapped.
* the pointing error ``α`` is the angle between the boresight ``b(θ)`` and the
  source direction (``core.geometry``), wrap-free and the physically relevant
  one for a beam; the gaussian-pattern loss is ``12 (α/θ3dB)²`` dB.
* time-weighted quantities (:func:`fraction_within`) hold each sample until the
  next one (zero-order hold), so irregular bag timing does not bias them.

Bad input (mismatched shapes, non-finite or decreasing time) raises
:class:`AnalysisError`, a ``ValueError`` whose message names the argument.
"""
from __future__ import annotations

import math
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from antenna_es.core.geometry import angle_between, angles_to_direction, boresight
from antenna_es.core.timing import TimingError
from antenna_es.core.timing import rate_stats as _core_rate_stats
from antenna_es.errors import AntennaEsError

__all__ = [
    'AnalysisError',
    'convergence_time',
    'final_error',
    'rms_error',
    'pointing_error',
    'pointing_loss_db',
    'fraction_within',
    'torque_stats',
    'rate_stats',
    'topic_stats',
    'latency_stats',
    'mode_timeline',
    'is_db_unit',
    'power_loss_stats',
    'POWER_LOSS_KEYS',
    'SOURCE_KEYS',
    'summarize',
    'summarize_result',
    'format_table',
]


class AnalysisError(AntennaEsError, ValueError):
    """Input to an analysis function is not usable; the message names the argument."""


# --------------------------------------------------------------------------
# input checks
# --------------------------------------------------------------------------
def _array(name: str, value: Any, ndim: Sequence[int] | None = None, last: int | None = None,
           finite: bool = True) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise AnalysisError(f'{name} must be an array of numbers, got {type(value).__name__}') from None
    if ndim is not None and arr.ndim not in ndim:
        allowed = ' or '.join(f'{n}-D' for n in ndim)
        raise AnalysisError(f'{name} must be {allowed}, got shape {arr.shape}')
    if last is not None and (arr.ndim == 0 or arr.shape[-1] != last):
        raise AnalysisError(f'{name} must have {last} components on its last axis, got shape {arr.shape}')
    if finite and not np.all(np.isfinite(arr)):
        bad = int(np.count_nonzero(~np.isfinite(arr)))
        raise AnalysisError(f'{name} has {bad} non-finite value(s) (NaN or inf); all values must be finite')
    return arr


def _time(name: str, t: Any, min_len: int = 1) -> np.ndarray:
    arr = _array(name, t, ndim=(1,))
    if arr.size < min_len:
        raise AnalysisError(f'{name} needs at least {min_len} sample(s), got {arr.size}')
    if arr.size > 1 and np.any(np.diff(arr) < 0):
        k = int(np.argmax(np.diff(arr) < 0))
        raise AnalysisError(f'{name} must be non-decreasing; {name}[{k + 1}] = {arr[k + 1]!r} '
                            f'< {name}[{k}] = {arr[k]!r}')
    return arr


def _same_length(t_name: str, t: np.ndarray, name: str, arr: np.ndarray) -> None:
    if arr.ndim == 0 or arr.shape[0] != t.shape[0]:
        raise AnalysisError(f'{name} must have one row per sample of {t_name} ({t.shape[0]}), '
                            f'got shape {arr.shape}')


def _positive(name: str, value: Any, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise AnalysisError(f'{name} must be a number, got {value!r}') from None
    ok = math.isfinite(v) and (v >= 0 if allow_zero else v > 0)
    if not ok:
        raise AnalysisError(f'{name} must be a finite number {">=" if allow_zero else ">"} 0, got {value!r}')
    return v


def _window_mask(t: np.ndarray, window: float | None) -> np.ndarray:
    if window is None:
        return np.ones(t.shape, dtype=bool)
    return t >= t[-1] - _positive('window', window)


def _out(value: np.ndarray) -> float | np.ndarray:
    return float(value) if np.ndim(value) == 0 else value


# --------------------------------------------------------------------------
# error metrics
# --------------------------------------------------------------------------
def convergence_time(t: Any, err_norm: Any, tol: float = 0.05, min_hold: float = 0.0) -> float | None:
    """First time after which ``|err_norm| <= tol`` holds up to the end, s.

    ``t`` (T,) s, ``err_norm`` (T,): a scalar error (e.g. ``|θ − θd|`` or the
    pointing error α).  The crossing is interpolated linearly between the last
    sample outside the band and the first one inside.  ``None`` if the last
    sample is outside the band (never settles) or the settled stretch is
    shorter than ``min_hold`` s.  NaN samples count as outside the band.
    """
    t = _time('t', t)
    e = _array('err_norm', err_norm, ndim=(1,), finite=False)
    _same_length('t', t, 'err_norm', e)
    tol = _positive('tol', tol)
    min_hold = _positive('min_hold', min_hold, allow_zero=True)
    outside = ~(np.abs(e) <= tol)
    if outside[-1]:
        return None
    if not outside.any():
        t_settle = float(t[0])
    else:
        k = int(np.flatnonzero(outside)[-1]) + 1      # first sample of the final settled stretch
        a, b = abs(e[k - 1]), abs(e[k])
        if np.isfinite(a) and a > b and t[k] > t[k - 1]:
            t_settle = float(t[k - 1] + (a - tol) / (a - b) * (t[k] - t[k - 1]))
        else:
            t_settle = float(t[k])
    if t[-1] - t_settle < min_hold:
        return None
    return t_settle


def final_error(t: Any, err: Any, window: float = 10.0) -> float | np.ndarray:
    """Mean of the signed error over the last ``window`` s (all samples if the run is shorter).

    ``err`` (T,) or (T, ...) → a float or an array of the trailing shape.
    """
    t = _time('t', t)
    e = _array('err', err)
    _same_length('t', t, 'err', e)
    return _out(e[_window_mask(t, window)].mean(axis=0))


def rms_error(t: Any, err: Any, window: float | None = None) -> float | np.ndarray:
    """Root mean square of the error per component, over the last ``window`` s (``None``: all)."""
    t = _time('t', t)
    e = _array('err', err)
    _same_length('t', t, 'err', e)
    sel = e[_window_mask(t, window)]
    return _out(np.sqrt(np.mean(sel * sel, axis=0)))


def pointing_error(theta: Any, source_dir: Any) -> np.ndarray:
    """Angle α between the boresight ``b(θ)`` and the source direction, rad.

    ``theta`` (..., 2) rad; ``source_dir`` (..., 3) unit vectors (base frame),
    broadcast against ``theta``'s leading shape (e.g. (T, 2) with (T, 3) or (3,)).
    Use ``core.geometry.angles_to_direction`` for a source given as angles.
    """
    theta = _array('theta', theta, last=2)
    d = _array('source_dir', source_dir, last=3)
    norm = np.linalg.norm(d, axis=-1, keepdims=True)
    if np.any(norm == 0):
        raise AnalysisError('source_dir contains a zero vector; a direction is required')
    b = boresight(theta)
    try:
        np.broadcast_shapes(b.shape, d.shape)
    except ValueError:
        raise AnalysisError(f'source_dir shape {d.shape} does not broadcast against theta shape '
                            f'{theta.shape} (need (..., 3) matching theta (..., 2))') from None
    return angle_between(b, d / norm)


def pointing_loss_db(alpha: Any, beamwidth: float) -> float | np.ndarray:
    """Gaussian-pattern pointing loss ``12 (α/θ3dB)²``, dB (3 dB at α = θ3dB/2).

    ``alpha`` rad, ``beamwidth`` θ3dB (full half-power width) rad.
    """
    a = _array('alpha', alpha)
    bw = _positive('beamwidth', beamwidth)
    return _out(12.0 * (a / bw) ** 2)


def fraction_within(t: Any, value: Any, tol: float) -> float:
    """Fraction of the time span with ``|value| <= tol`` (each sample held until the next).

    ``t`` (T,) s, ``value`` (T,).  With a single sample: 1.0 or 0.0.
    """
    t = _time('t', t)
    v = _array('value', value, ndim=(1,), finite=False)
    _same_length('t', t, 'value', v)
    tol = _positive('tol', tol)
    inside = np.abs(v) <= tol
    if t.size == 1 or t[-1] == t[0]:
        return float(inside.mean())
    dt = np.diff(t)
    return float(np.sum(dt * inside[:-1]) / (t[-1] - t[0]))


def torque_stats(tau: Any) -> dict[str, list[float]]:
    """RMS and peak ``|τ|`` per joint, N·m: ``{'rms': [τ1, τ2], 'peak': [τ1, τ2]}``.

    ``tau`` (T, J): one column per joint.
    """
    tau = _array('tau', tau, ndim=(2,))
    if tau.shape[0] == 0:
        raise AnalysisError('tau has no samples')
    return {'rms': np.sqrt(np.mean(tau * tau, axis=0)).tolist(),
            'peak': np.max(np.abs(tau), axis=0).tolist()}


def is_db_unit(unit: str) -> bool:
    """Whether power in ``unit`` is logarithmic (dB, dBm, dBW), so that a loss is a difference."""
    return str(unit).startswith('dB')


def power_loss_stats(t: Any, power: Any, peak: float | None = None, window: float = 10.0) -> dict[str, Any]:
    """Loss below the beam peak, ``peak − p`` dB, for power ``p`` (T,) in a dB unit (e.g. dBm).

    ``peak``: the peak's power in the same unit; None takes the observed maximum (which receiver
    noise biases high, so the loss reads high by about the noise's upper tail).  Returns the
    reference (``power_peak``, ``power_peak_from``), the loss ``final`` (mean over the last
    ``window`` s), ``mean``, ``min`` and ``max``, dB, and the time fractions within 1 and 3 dB of
    the peak (each sample held until the next).  No source direction is needed.
    """
    t = _time('t', t)
    p = _array('power', power, ndim=(1,))
    _same_length('t', t, 'power', p)
    if peak is None:
        ref, ref_from = float(p.max()), 'observed maximum'
    else:
        try:
            ref = float(peak)
        except (TypeError, ValueError):
            raise AnalysisError(f'peak must be a number, got {peak!r}') from None
        if not math.isfinite(ref):
            raise AnalysisError(f'peak must be finite, got {peak!r}')
        ref_from = 'given'
    loss = ref - p
    mask = _window_mask(t, window)
    return {'power_peak': ref, 'power_peak_from': ref_from,
            'power_loss_final_db': float(loss[mask].mean()), 'power_loss_mean_db': float(loss.mean()),
            'power_loss_min_db': float(loss.min()), 'power_loss_max_db': float(loss.max()),
            'time_within_1db_of_peak': fraction_within(t, loss, 1.0),
            'time_within_3db_of_peak': fraction_within(t, loss, 3.0)}


# --------------------------------------------------------------------------
# timing metrics (message streams)
# --------------------------------------------------------------------------
def rate_stats(times: Any, nominal_rate_hz: float | None = None, gap_factor: float = 1.5) -> dict[str, Any]:
    """:func:`antenna_es.core.timing.rate_stats` (achieved rate, period jitter, gaps of message times, s),
    raising :class:`AnalysisError` on bad input."""
    try:
        return _core_rate_stats(times, nominal_rate_hz, gap_factor)
    except TimingError as exc:
        raise AnalysisError(str(exc)) from None


def topic_stats(topic_times: Mapping[str, Any],
                nominal_rates_hz: Mapping[str, float] | None = None) -> dict[str, dict[str, Any]]:
    """Per-topic message counts, span, rate and gaps: ``{topic: {...}}``.

    ``topic_times``: topic name → message times (s).  Topics with fewer than 2
    messages get ``count``, ``first``, ``last`` and ``None`` for the rest.
    """
    nominal_rates_hz = dict(nominal_rates_hz or {})
    unknown = set(nominal_rates_hz) - set(topic_times)
    if unknown:
        raise AnalysisError(f'nominal_rates_hz names topic(s) not in topic_times: {", ".join(sorted(unknown))}')
    out: dict[str, dict[str, Any]] = {}
    for topic, times in topic_times.items():
        ts = _array(f'topic_times[{topic!r}]', times, ndim=(1,))
        row: dict[str, Any] = {'count': int(ts.size),
                               'first': float(ts.min()) if ts.size else None,
                               'last': float(ts.max()) if ts.size else None}
        if ts.size >= 2 and ts.max() > ts.min():
            try:
                stats = rate_stats(ts, nominal_rates_hz.get(topic))
            except AnalysisError as exc:
                raise AnalysisError(f'topic {topic}: {exc}') from None
            row.update({k: stats[k] for k in ('mean_rate_hz', 'max_gap', 'jitter_std', 'gaps',
                                              'missing_estimate', 'out_of_order')})
        else:
            row.update(dict.fromkeys(('mean_rate_hz', 'max_gap', 'jitter_std', 'gaps',
                                      'missing_estimate', 'out_of_order')))
        out[topic] = row
    return out


def latency_stats(sent: Any, received: Any) -> dict[str, float | int]:
    """Latency ``received − sent`` of paired timestamps (s): count, mean, min, p50, p99, max.

    ``sent`` and ``received`` (N,) s, paired element by element (e.g. a
    message's header stamp and its receive time).  Negative latencies (clock
    offsets) are kept and show up in ``min``.
    """
    s = _array('sent', sent, ndim=(1,))
    r = _array('received', received, ndim=(1,))
    if s.shape != r.shape:
        raise AnalysisError(f'sent and received must pair up: shapes {s.shape} and {r.shape}')
    if s.size == 0:
        raise AnalysisError('sent has no samples')
    lat = r - s
    return {'count': int(lat.size), 'mean': float(lat.mean()), 'min': float(lat.min()),
            'p50': float(np.percentile(lat, 50)), 'p99': float(np.percentile(lat, 99)),
            'max': float(lat.max())}


def mode_timeline(t_switch: Any, modes: Sequence[str], t_end: float, t_start: float = 0.0) -> dict[str, Any]:
    """Intervals, time per mode and switches of a mode published on change.

    ``t_switch`` (N,) s, non-decreasing: when each of ``modes`` (N names) began; the run spans
    ``[t_start, t_end]``.  A repeated name is no switch.  Before the first message the mode is
    unknown (not counted).  Returns ``intervals`` ([{mode, start_s, end_s}]), ``time_in_mode_s``
    ({mode: s}, in order of first appearance), ``switches`` ([{t_s, from, to}], the first mode's
    start not counted) and ``switch_count``.
    """
    t = _array('t_switch', t_switch, ndim=(1,))
    if len(modes) != t.size:
        raise AnalysisError(f'modes has {len(modes)} names for {t.size} switch times')
    if t.size > 1 and np.any(np.diff(t) < 0):
        raise AnalysisError('t_switch must be non-decreasing')
    intervals: list[dict[str, Any]] = []
    for ti, mode in zip(t.tolist(), modes):
        ti = min(max(ti, t_start), t_end)
        if intervals and intervals[-1]['mode'] == mode:
            continue
        if intervals:
            intervals[-1]['end_s'] = ti
        intervals.append({'mode': str(mode), 'start_s': ti, 'end_s': float(t_end)})
    time_in: dict[str, float] = {}
    for iv in intervals:
        time_in[iv['mode']] = time_in.get(iv['mode'], 0.0) + iv['end_s'] - iv['start_s']
    switches = [{'t_s': b['start_s'], 'from': a['mode'], 'to': b['mode']} for a, b in zip(intervals, intervals[1:])]
    return {'intervals': intervals, 'time_in_mode_s': time_in, 'switches': switches, 'switch_count': len(switches)}


# --------------------------------------------------------------------------
# one run → one dict
# --------------------------------------------------------------------------
#: Keys of :func:`summarize` that need the source direction (None without one); the last three
#: only for dB patterns (with a beamwidth).
_BW_KEYS = ('pointing_loss_rms_db', 'time_within_bw_over_10', 'time_within_bw_over_2')
SOURCE_KEYS = ('convergence_time_s', 'final_error_rad', 'final_error_norm_rad', 'rms_error_rad',
               'time_within_tol', 'pointing_convergence_time_s', 'pointing_error_final_rad',
               'pointing_error_max_rad', 'time_within_pointing_tol', 'pointing_loss_final_db') + _BW_KEYS
#: Keys of :func:`summarize` from :func:`power_loss_stats` (None unless the power is in dB).
POWER_LOSS_KEYS = ('power_peak', 'power_peak_from', 'power_loss_final_db', 'power_loss_mean_db',
                   'power_loss_min_db', 'power_loss_max_db', 'time_within_1db_of_peak',
                   'time_within_3db_of_peak')


def summarize(t: Any, theta: Any, source_theta: Any, tau: Any, power: Any = None, unit: str = 'paper',
              beamwidth: float | None = None, tol: float = 0.05, window: float = 10.0,
              pointing_tol: float | None = None, name: str | None = None,
              power_peak: float | None = None) -> dict[str, Any]:
    """Metrics of one run as a flat JSON-serializable dict (plain floats, lists, None).

    ``t`` (T,) s; ``theta`` (T, 2) rad; ``source_theta`` (T, 2) or (2,) rad, the
    source's (θ1, θ2), or None when the source is unknown (a real gimbal's bag): then
    every key of :data:`SOURCE_KEYS` is None; ``tau`` (T, 2) N·m; ``power`` (T,) in
    ``unit`` or None.  For a dB unit the loss below the peak (:func:`power_loss_stats`,
    the peak ``power_peak`` or the observed maximum) fills :data:`POWER_LOSS_KEYS`.
    ``tol`` rad: band of ``|θ − θd|`` for the convergence time and time-in-band;
    ``pointing_tol`` rad: band of α (default ``beamwidth/2``, the −3 dB point,
    or ``tol`` without a beamwidth).  Steady-state values average the last
    ``window`` s (``window_s`` reports the window actually used).
    Keys carry their unit: ``*_s``, ``*_rad``, ``*_Nm``, ``*_db``, ``power_*``.
    """
    t = _time('t', t)
    theta = _array('theta', theta, ndim=(2,), last=2)
    _same_length('t', t, 'theta', theta)
    src = None
    if source_theta is not None:
        src = _array('source_theta', source_theta, last=2)
        if src.ndim == 1:
            src = np.broadcast_to(src, theta.shape)
        elif src.ndim != 2:
            raise AnalysisError(f'source_theta must be (2,) or (T, 2), got shape {src.shape}')
        _same_length('t', t, 'source_theta', src)
    tau = _array('tau', tau, ndim=(2,), last=2)
    _same_length('t', t, 'tau', tau)
    if power is not None:
        power = _array('power', power, ndim=(1,))
        _same_length('t', t, 'power', power)
    tol = _positive('tol', tol)
    window = _positive('window', window)
    if beamwidth is not None:
        beamwidth = _positive('beamwidth', beamwidth)
    if pointing_tol is None:
        pointing_tol = 0.5 * beamwidth if beamwidth is not None else tol
    pointing_tol = _positive('pointing_tol', pointing_tol)

    mask = _window_mask(t, window)
    torque = torque_stats(tau)
    out: dict[str, Any] = {
        'name': name,
        'samples': int(t.size),
        'duration_s': float(t[-1] - t[0]),
        'window_s': float(min(window, t[-1] - t[0])),
        'tol_rad': tol,
        'pointing_tol_rad': pointing_tol,
        'beamwidth_rad': beamwidth,
        **dict.fromkeys(k for k in SOURCE_KEYS if beamwidth is not None or k not in _BW_KEYS),
        'torque_rms_Nm': torque['rms'],
        'torque_peak_Nm': torque['peak'],
        'torque_rms_final_Nm': np.sqrt(np.mean(tau[mask] ** 2, axis=0)).tolist(),
        'power_unit': unit,
        'power_final': None,
        'power_max': None,
        'power_min': None,
        'power_mean': None,
        **dict.fromkeys(POWER_LOSS_KEYS),
    }
    if src is not None:
        err = theta - src
        err_norm = np.linalg.norm(err, axis=-1)
        alpha = pointing_error(theta, angles_to_direction(src))
        out.update({
            'convergence_time_s': convergence_time(t, err_norm, tol),
            'final_error_rad': np.asarray(final_error(t, err, window)).tolist(),
            'final_error_norm_rad': float(np.linalg.norm(final_error(t, err, window))),
            'rms_error_rad': np.asarray(rms_error(t, err, window)).tolist(),
            'time_within_tol': fraction_within(t, err_norm, tol),
            'pointing_convergence_time_s': convergence_time(t, alpha, pointing_tol),
            'pointing_error_final_rad': float(alpha[mask].mean()),
            'pointing_error_max_rad': float(alpha.max()),
            'time_within_pointing_tol': fraction_within(t, alpha, pointing_tol),
        })
        if beamwidth is not None:
            out['pointing_loss_final_db'] = float(np.mean(pointing_loss_db(alpha[mask], beamwidth)))
            loss = pointing_loss_db(alpha, beamwidth)
            out['pointing_loss_rms_db'] = float(np.sqrt(np.mean(loss ** 2)))
            # the step-track figures of merit: within θ3dB/10 (≈ 0.12 dB loss) and θ3dB/2 (3 dB)
            out['time_within_bw_over_10'] = fraction_within(t, alpha, beamwidth / 10)
            out['time_within_bw_over_2'] = fraction_within(t, alpha, beamwidth / 2)
    if power is not None:
        out.update(power_final=float(power[mask].mean()), power_max=float(power.max()),
                   power_min=float(power.min()), power_mean=float(power.mean()))
        if is_db_unit(unit):
            out.update(power_loss_stats(t, power, power_peak, window))
    return out


def summarize_result(result: Any, names: Sequence[str] | None = None, unit: str = 'paper',
                     beamwidth: float | None = None, **kwargs: Any) -> list[dict[str, Any]]:
    """:func:`summarize` every trajectory of a ``core.loop.LoopResult`` (one dict per batch member).

    ``names``: one per trajectory (default ``run0``, ``run1``, ...); other
    keyword arguments go to :func:`summarize`.
    """
    theta = np.asarray(result.theta)
    if theta.ndim != 3:
        raise AnalysisError(f'result.theta must be (T, B, 2), got shape {theta.shape}')
    batch = theta.shape[1]
    names = [f'run{i}' for i in range(batch)] if names is None else list(names)
    if len(names) != batch:
        raise AnalysisError(f'names has {len(names)} entries for {batch} trajectories')
    return [summarize(result.t, theta[:, i], result.source_theta, result.tau[:, i], result.power[:, i],
                      unit=unit, beamwidth=beamwidth, name=n, **kwargs)
            for i, n in enumerate(names)]


# --------------------------------------------------------------------------
# plain-text table
# --------------------------------------------------------------------------
def _cell(value: Any, fmt: str) -> str:
    if value is None:
        return '-'
    if isinstance(value, (bool, np.bool_)):
        return str(bool(value))
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return fmt.format(float(value))
    if isinstance(value, (list, tuple, np.ndarray)):
        return ' / '.join(_cell(v, fmt) for v in value)
    return str(value)


def format_table(rows: Sequence[Mapping[str, Any]], columns: Iterable[Any], fmt: str = '{:.4g}') -> str:
    """A short aligned plain-text table, one line per row dict.

    ``columns``: keys, or ``(key, header)`` pairs, or ``(key, header, fmt)``.
    Missing keys and ``None`` print as ``-``; lists (per-joint values) as
    ``a / b``; floats with ``fmt``.  Text columns are left-aligned, numbers right.
    """
    spec = []
    for col in columns:
        if isinstance(col, str):
            spec.append((col, col, fmt))
        elif isinstance(col, (tuple, list)) and 2 <= len(col) <= 3 and all(isinstance(c, str) for c in col):
            spec.append((col[0], col[1], col[2] if len(col) == 3 else fmt))
        else:
            raise AnalysisError(f'columns entries must be a key or (key, header[, fmt]), got {col!r}')
    if not spec:
        raise AnalysisError('columns is empty; name at least one key')
    cells = [[_cell(row.get(key), f) for key, _, f in spec] for row in rows]
    numeric = [all(isinstance(row.get(key), (int, float, np.number, list, tuple, type(None))) and
                   not isinstance(row.get(key), bool) for row in rows) for key, _, _ in spec]
    widths = [max([len(h)] + [len(r[i]) for r in cells]) for i, (_, h, _) in enumerate(spec)]

    def line(values: Sequence[str]) -> str:
        return '  '.join(v.rjust(w) if num else v.ljust(w)
                         for v, w, num in zip(values, widths, numeric)).rstrip()

    out = [line([h for _, h, _ in spec]), '  '.join('-' * w for w in widths)]
    out.extend(line(r) for r in cells)
    return '\n'.join(out)

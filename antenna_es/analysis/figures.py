"""The paper's figures and comparison plots, as PNG files (matplotlib, Agg, headless).

Every function takes plain arrays (SI units: s, rad, N·m; power in its
model's unit), overlays several runs in one figure, writes one PNG and returns
its path.  Figures are built on :class:`matplotlib.figure.Figure` directly
(no pyplot state, no display, safe in worker threads).

Runs named ``blue``, ``red`` and ``yellow`` (the paper's three initial
postures, Section 4) get those colours; other names get the default cycle.
Bad input raises :class:`~antenna_es.analysis.metrics.AnalysisError` (a
``ValueError``) naming the argument.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

from antenna_es.analysis.metrics import AnalysisError
from antenna_es.core.geometry import boresight

__all__ = ['sphere_paths', 'error_trajectories', 'averaged_overlay', 'power_and_torque', 'power_loss',
           'run_color', 'running_rms']

PAPER_COLORS = {'blue': '#1f5fbf', 'red': '#cc1a29', 'yellow': '#e6b400'}
_CYCLE = ['#2ca02c', '#9467bd', '#8c564b', '#e377c2', '#17becf', '#7f7f7f', '#bcbd22', '#ff7f0e']
DPI = 130


# --------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------
def run_color(name: str, index: int) -> str:
    """Colour of run ``name`` (the ``index``-th run): the paper's for its postures."""
    key = str(name).lower()
    for posture, color in PAPER_COLORS.items():
        if key == posture or key.startswith(posture + ' ') or key.startswith(posture + '_'):
            return color
    return _CYCLE[index % len(_CYCLE)]


def _unit_label(unit: str) -> str:
    return 'paper units' if unit == 'paper' else unit


def _out_path(out: Any) -> Path:
    path = Path(out)
    if path.suffix.lower() != '.png':
        raise AnalysisError(f'out must be a .png file path, got {str(out)!r}')
    if path.exists() and path.is_dir():
        raise AnalysisError(f'out {str(out)!r} is a directory; give a .png file path')
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, format='png', dpi=DPI)
    return path


def _nonempty(name: str, mapping: Any) -> Mapping:
    if not isinstance(mapping, Mapping) or not mapping:
        raise AnalysisError(f'{name} must be a non-empty dict of run name -> data, got {mapping!r:.60}')
    return mapping


def _arr(name: str, value: Any, shape: tuple) -> np.ndarray:
    """``value`` as float array of ``shape`` (None: any length on that axis), finite."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise AnalysisError(f'{name} must be an array of numbers, got {type(value).__name__}') from None
    ok = arr.ndim == len(shape) and all(s is None or s == n for s, n in zip(shape, arr.shape))
    if not ok:
        want = '(' + ', '.join('T' if s is None else str(s) for s in shape) + (',)' if len(shape) == 1 else ')')
        raise AnalysisError(f'{name} must have shape {want}, got {arr.shape}')
    if arr.size == 0:
        raise AnalysisError(f'{name} is empty')
    if not np.all(np.isfinite(arr)):
        raise AnalysisError(f'{name} has {int(np.count_nonzero(~np.isfinite(arr)))} non-finite value(s)')
    return arr


def _series(name: str, t: Any, y: Any, y_shape: tuple) -> tuple[np.ndarray, np.ndarray]:
    """A time vector and a matching (T, ...) array ``y_shape = (label, *trailing)``; names both."""
    t = _arr(f'{name} t', t, (None,))
    y = _arr(f'{name} {y_shape[0]}', y, (None,) + y_shape[1:])
    if y.shape[0] != t.size:
        raise AnalysisError(f'{name} {y_shape[0]} has {y.shape[0]} samples but its t has {t.size}; '
                            f'they must pair up')
    return t, y


# --------------------------------------------------------------------------
# Fig. 2: attitude paths on the sphere
# --------------------------------------------------------------------------
def sphere_paths(paths: Mapping[str, Any], target_theta: Any, out: Any,
                 title: str = 'Attitude paths b(θ(t)) on S²') -> Path:
    """The paper's Fig. 2: boresight paths ``b(θ(t))`` on the unit sphere.

    ``paths``: run name → θ (T, 2) rad; ``target_theta``: the source's (θ1, θ2),
    (2,) or (T, 2) for a moving source (its path dashed, its end a red dot), or None
    when the source is unknown (no target drawn).  Start markers are circles, end
    markers crosses.
    """
    paths = _nonempty('paths', paths)
    tgt = None
    if target_theta is not None:
        tgt = np.asarray(target_theta, dtype=float)
        tgt = _arr('target_theta', tgt, (2,)) if tgt.ndim == 1 else _arr('target_theta', tgt, (None, 2))
    thetas = {name: _arr(f'paths[{name!r}]', th, (None, 2)) for name, th in paths.items()}
    path = _out_path(out)

    fig = Figure(figsize=(6.4, 6.0))
    ax = fig.add_subplot(projection='3d')
    u, v = np.mgrid[0:np.pi:19j, 0:2 * np.pi:37j]
    ax.plot_wireframe(np.sin(u) * np.cos(v), np.sin(u) * np.sin(v), np.cos(u),
                      color='0.6', linewidth=0.3, alpha=0.5)
    for i, (name, th) in enumerate(thetas.items()):
        b = boresight(th)
        color = run_color(name, i)
        ax.plot(b[:, 0], b[:, 1], b[:, 2], color=color, linewidth=1.6, label=str(name))
        ax.scatter(*b[0], color=color, marker='o', s=36, edgecolors='k', linewidths=0.6, depthshade=False)
        ax.scatter(*b[-1], color=color, marker='x', s=36, depthshade=False)
    if tgt is not None and tgt.ndim == 2 and np.all(tgt == tgt[0]):      # a static source recorded per sample
        tgt = tgt[0]
    if tgt is not None:
        bt = boresight(tgt)
        if bt.ndim == 2:
            ax.plot(bt[:, 0], bt[:, 1], bt[:, 2], color='red', linestyle='--', linewidth=1.0, label='target path')
            bt = bt[-1]
        ax.scatter(*bt, color='red', s=70, edgecolors='k', linewidths=0.8, depthshade=False,
                   label='target θd', zorder=10)
    ax.scatter([], [], [], color='0.3', marker='o', s=25, label='start')
    ax.scatter([], [], [], color='0.3', marker='x', s=25, label='end')
    ax.set_xlabel('e1')
    ax.set_ylabel('e2')
    ax.set_zlabel('e3')
    ax.set_xlim(-1, 1)
    ax.set_ylim(-1, 1)
    ax.set_zlim(-1, 1)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=20, azim=35)
    ax.set_title(title)
    ax.legend(loc='upper left', fontsize='small')
    fig.tight_layout()
    return _save(fig, path)


# --------------------------------------------------------------------------
# Fig. 3: error trajectories
# --------------------------------------------------------------------------
def error_trajectories(series: Mapping[str, Any], out: Any,
                       title: str = 'Pointing error trajectories θe = θ − θd') -> Path:
    """The paper's Fig. 3: θ1e and θ2e vs time, two stacked panels, one line per run.

    ``series``: run name → ``(t (T,) s, err (T, 2) rad)``.
    """
    series = _nonempty('series', series)
    data = {}
    for name, item in series.items():
        if not isinstance(item, (tuple, list)) or len(item) != 2:
            raise AnalysisError(f'series[{name!r}] must be a pair (t, err), got {type(item).__name__}')
        data[name] = _series(f'series[{name!r}]', item[0], item[1], ('err', 2))
    path = _out_path(out)

    fig = Figure(figsize=(7.0, 5.2))
    axes = fig.subplots(2, 1, sharex=True)
    for i, (name, (t, err)) in enumerate(data.items()):
        for j, ax in enumerate(axes):
            ax.plot(t, err[:, j], color=run_color(name, i), linewidth=1.2, label=str(name))
    for j, ax in enumerate(axes):
        ax.axhline(0.0, color='k', linewidth=0.6)
        ax.set_ylabel(f'θ{j + 1}e (rad)')
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc='upper right', fontsize='small')
    axes[-1].set_xlabel('time (s)')
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


# --------------------------------------------------------------------------
# closed loop vs averaged systems
# --------------------------------------------------------------------------
def averaged_overlay(t: Any, closed_loop_theta_err: Any, averaged: Mapping[str, Any], out: Any,
                     zoom_start: float | None = None,
                     title: str = 'Closed loop vs averaged-system predictions') -> Path:
    """Closed-loop θ1e, θ2e next to averaged-system predictions, with a steady-state zoom.

    ``t`` (T,) s, ``closed_loop_theta_err`` (T, 2) rad; ``averaged``: label
    (e.g. ``'paper eq. (averaged)'``, ``'corrected'``) → ``(t (Ta,), err (Ta, 2))``.
    Top row: the whole run; bottom row: ``t >= zoom_start`` (default: the last
    40 % of the run) with y limits fitted to that window, so a steady offset of
    a few hundredths of a radian is visible; the closed loop's mean there is
    drawn and quoted in the legend.
    """
    t, err = _series('closed loop', t, closed_loop_theta_err, ('closed_loop_theta_err', 2))
    averaged = _nonempty('averaged', averaged)
    avg = {}
    for label, item in averaged.items():
        if not isinstance(item, (tuple, list)) or len(item) != 2:
            raise AnalysisError(f'averaged[{label!r}] must be a pair (t, err), got {type(item).__name__}')
        avg[label] = _series(f'averaged[{label!r}]', item[0], item[1], ('err', 2))
    if zoom_start is None:
        zoom_start = t[0] + 0.6 * (t[-1] - t[0])
    zoom_start = float(zoom_start)
    if not (np.isfinite(zoom_start) and t[0] <= zoom_start < t[-1]):
        raise AnalysisError(f'zoom_start must lie in [{t[0]:g}, {t[-1]:g}) s, got {zoom_start!r}')
    path = _out_path(out)

    styles = ['--', '-.', ':', (0, (5, 1, 1, 1))]
    colors = ['#ff7f0e', '#2ca02c', '#9467bd', '#8c564b']
    fig = Figure(figsize=(10.0, 6.4))
    axes = fig.subplots(2, 2)
    cl_mask = t >= zoom_start
    for j in range(2):
        for row, ax in enumerate(axes[:, j]):
            zoom = row == 1
            m = cl_mask if zoom else slice(None)
            ax.plot(t[m], err[m, j], color='#1f5fbf', linewidth=0.8, alpha=0.8, label='closed loop')
            lo, hi = [err[m, j].min()], [err[m, j].max()]
            for k, (label, (ta, ea)) in enumerate(avg.items()):
                ma = ta >= zoom_start if zoom else slice(None)
                ax.plot(ta[ma], ea[ma, j], color=colors[k % len(colors)], linestyle=styles[k % len(styles)],
                        linewidth=1.8, label=str(label))
                if np.size(ea[ma, j]):
                    lo.append(ea[ma, j].min())
                    hi.append(ea[ma, j].max())
            ax.axhline(0.0, color='k', linewidth=0.6)
            if zoom:
                mean = float(err[cl_mask, j].mean())
                ax.axhline(mean, color='#1f5fbf', linewidth=1.0, linestyle=':',
                           label=f'closed-loop mean {mean:+.3f} rad')
                lo.append(min(mean, 0.0))
                hi.append(max(mean, 0.0))
                low, high = min(lo), max(hi)
                pad = 0.15 * (high - low) or 0.01
                ax.set_ylim(low - pad, high + pad)
                ax.set_xlim(zoom_start, t[-1])
                ax.set_title(f'θ{j + 1}e, steady state (t ≥ {zoom_start:.3g} s)', fontsize='medium')
                ax.legend(loc='best', fontsize='x-small')
            else:
                ax.set_title(f'θ{j + 1}e, whole run', fontsize='medium')
            ax.set_ylabel(f'θ{j + 1}e (rad)')
            ax.set_xlabel('time (s)')
            ax.grid(True, alpha=0.3)
    axes[0, 0].legend(loc='upper right', fontsize='x-small')
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


# --------------------------------------------------------------------------
# received power and torques
# --------------------------------------------------------------------------
def running_rms(t: np.ndarray, y: np.ndarray, window: float) -> np.ndarray:
    """RMS of ``y`` over the trailing ``window`` s at each sample (time-weighted by samples)."""
    csum = np.concatenate([[0.0], np.cumsum(y * y)])
    start = np.searchsorted(t, t - window, side='left')
    idx = np.arange(t.size)
    return np.sqrt((csum[idx + 1] - csum[start]) / (idx + 1 - start))


#: Shading of the pointing modes on the power panel (es_controller's /es_controller/mode).
MODE_COLORS = {'SEARCH': 'tab:orange', 'PEAKING': 'tab:green', 'HOLD': 'tab:gray', 'PROGRAM': 'tab:blue',
               'LOST': 'tab:red'}


def power_and_torque(series: Mapping[str, Mapping[str, Any]], out: Any, unit: str = 'paper',
                     rms_window: float | None = None,
                     title: str = 'Received power and joint torques',
                     modes: Mapping[str, Sequence[Mapping[str, Any]]] | None = None) -> Path:
    """Received power, τ1 and τ2 vs time (three stacked panels), several runs overlaid.

    ``series``: run name → ``{'t': (T,) s, 'power': (T,) in unit, 'tau': (T, 2) N·m}``;
    ``unit``: the power model's unit (``'paper'`` or ``'dBm'``).  The ES torque
    oscillates at the dither frequency, so raw torques are drawn faint and each
    run's running RMS over ``rms_window`` s (default: 2 % of the longest run)
    bold, which keeps overlaid runs comparable.  ``modes``: run name → mode intervals
    (``[{'mode', 'start_s', 'end_s'}]``, :func:`antenna_es.analysis.metrics.mode_timeline`),
    shaded on the power panel (:data:`MODE_COLORS`; several runs: one band each).
    """
    series = _nonempty('series', series)
    data = {}
    for name, item in series.items():
        if not isinstance(item, Mapping) or not {'t', 'power', 'tau'} <= set(item):
            raise AnalysisError(f"series[{name!r}] must be a dict with keys 't', 'power', 'tau'")
        t, power = _series(f'series[{name!r}]', item['t'], item['power'], ('power',))
        _, tau = _series(f'series[{name!r}]', t, item['tau'], ('tau', 2))
        if t.size > 1 and np.any(np.diff(t) < 0):
            raise AnalysisError(f'series[{name!r}] t must be non-decreasing')
        data[name] = (t, power, tau)
    if rms_window is None:
        rms_window = 0.02 * max(float(t[-1] - t[0]) for t, _, _ in data.values()) or 1.0
    elif not (np.isfinite(rms_window) and rms_window > 0):
        raise AnalysisError(f'rms_window must be a finite number > 0 s, got {rms_window!r}')
    path = _out_path(out)

    fig = Figure(figsize=(7.5, 7.0))
    axes = fig.subplots(3, 1, sharex=True)
    for i, (name, (t, power, tau)) in enumerate(data.items()):
        color = run_color(name, i)
        axes[0].plot(t, power, color=color, linewidth=1.2, label=str(name))
        for j in range(2):
            ax = axes[1 + j]
            ax.plot(t, tau[:, j], color=color, linewidth=0.4, alpha=0.25)
            ax.plot(t, running_rms(t, tau[:, j], rms_window), color=color, linewidth=1.6,
                    label=f'{name} (RMS over {rms_window:.3g} s)')
    if modes:
        _shade_modes(axes[0], modes)
    axes[0].set_ylabel(f'received power ({_unit_label(unit)})')
    axes[1].set_ylabel('τ1 (N·m)')
    axes[2].set_ylabel('τ2 (N·m)')
    axes[2].set_xlabel('time (s)')
    for ax in axes:
        ax.axhline(0.0, color='k', linewidth=0.5)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc='lower right', fontsize='small')
    axes[1].legend(loc='upper right', fontsize='x-small', title='faint: raw torque', title_fontsize='x-small')
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def _shade_modes(ax: Any, modes: Mapping[str, Sequence[Mapping[str, Any]]]) -> None:
    """Mode intervals as shaded spans (one horizontal band per run when there are several)."""
    n = len(modes)
    seen: set[str] = set()
    for i, (name, intervals) in enumerate(modes.items()):
        lo, hi = (i / n, (i + 1) / n) if n > 1 else (0.0, 1.0)
        for iv in intervals:
            mode = str(iv['mode'])
            label = None if mode in seen else mode
            seen.add(mode)
            ax.axvspan(float(iv['start_s']), float(iv['end_s']), ymin=lo, ymax=hi, alpha=0.15, linewidth=0,
                       color=MODE_COLORS.get(mode, 'tab:purple'), label=label)
        if n > 1:
            ax.text(0.005, (lo + hi) / 2, str(name), transform=ax.transAxes, fontsize='xx-small', va='center')


# --------------------------------------------------------------------------
# loss below the power peak (needs no source direction)
# --------------------------------------------------------------------------
def power_loss(series: Mapping[str, Any], out: Any,
               title: str = 'Received power below its peak') -> Path:
    """Loss below the beam peak, ``peak − p`` dB, vs time, one line per run, with the 1 and 3 dB lines.

    ``series``: run name → ``(t (T,) s, loss (T,) dB)``.  The loss axis points down, as the
    power does when it falls off the peak.
    """
    series = _nonempty('series', series)
    data = {}
    for name, item in series.items():
        if not isinstance(item, (tuple, list)) or len(item) != 2:
            raise AnalysisError(f'series[{name!r}] must be a pair (t, loss), got {type(item).__name__}')
        data[name] = _series(f'series[{name!r}]', item[0], item[1], ('loss',))
    path = _out_path(out)

    fig = Figure(figsize=(7.0, 3.6))
    ax = fig.add_subplot()
    for i, (name, (t, loss)) in enumerate(data.items()):
        ax.plot(t, loss, color=run_color(name, i), linewidth=1.0, label=str(name))
    for level, style in ((1.0, ':'), (3.0, '--')):
        ax.axhline(level, color='0.3', linestyle=style, linewidth=0.8, label=f'{level:g} dB below the peak')
    ax.axhline(0.0, color='k', linewidth=0.6)
    ax.invert_yaxis()
    ax.set_xlabel('time (s)')
    ax.set_ylabel('loss below the peak (dB)')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize='small')
    ax.set_title(title)
    fig.tight_layout()
    return _save(fig, path)

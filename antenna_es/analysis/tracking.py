"""Tracking metrics for moving sources and dB patterns: pointing loss, re-peak times.

Pure numpy; used by ``antenna-es simulate`` for scenarios with a dB pattern
and by the tests of the depoint (step-track acceptance) scenario.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from antenna_es.analysis.metrics import fraction_within, pointing_error


def pointing_loss_series(theta: np.ndarray, source_dirs: np.ndarray, beamwidth: float) -> tuple[np.ndarray, np.ndarray]:
    """(α (T,) rad, gaussian-pattern pointing loss 12 (α/θ3dB)² (T,) dB)."""
    alpha = np.asarray(pointing_error(theta, source_dirs))
    return alpha, 12.0 * (alpha / beamwidth) ** 2


def tracking_summary(t: np.ndarray, alpha: np.ndarray, loss_db: np.ndarray, beamwidth: float) -> dict[str, Any]:
    """Fractions of time within θ3dB/10 (≈0.1 dB) and θ3dB/2 (3 dB), RMS and max loss, where track is lost."""
    lost = np.nonzero(alpha > beamwidth / 2)[0]
    return {
        'fraction_within_bw_over_10': fraction_within(t, alpha, beamwidth / 10),
        'fraction_within_bw_over_2': fraction_within(t, alpha, beamwidth / 2),
        'rms_loss_db': float(np.sqrt(np.mean(loss_db ** 2))),
        'max_loss_db': float(np.max(loss_db)),
        'max_error_rad': float(np.max(alpha)),
        'track_lost_at_s': None if len(lost) == 0 else float(t[lost[0]]),
    }


def repeak_report(t: np.ndarray, loss_db: np.ndarray, step_times: list[float], threshold_db: float = 0.1,
                  settle: float = 5.0) -> list[dict[str, Any]]:
    """Per source step: time from the step until the loss stays below ``threshold_db``,
    the peak loss after it, and the RMS loss over the last ``settle`` s before the next step."""
    edges = list(step_times) + [float(t[-1]) + 1e-9]
    rows = []
    for i, t_step in enumerate(step_times):
        seg = (t >= t_step) & (t < edges[i + 1])
        ts, ls = t[seg], loss_db[seg]
        above = np.nonzero(ls > threshold_db)[0]
        if len(above) == 0:
            repeak = 0.0
        elif above[-1] == len(ls) - 1:
            repeak = None                       # never re-peaked before the next step
        else:
            repeak = float(ts[above[-1] + 1] - t_step)
        steady = ts >= edges[i + 1] - settle
        rows.append({'t_step': float(t_step), 'repeak_s': repeak, 'max_loss_db': float(ls.max()),
                     'steady_rms_loss_db': float(np.sqrt(np.mean(ls[steady] ** 2))) if steady.any() else None})
    return rows

"""Compiled RK4 kernel for both plant models (numba).

Same equations as :func:`antenna_es.core.plant.derivative_cm` (which the tests
use as the oracle), written per trajectory with scalars so one call is cheap
for a single trajectory (the plant node) and runs the batch in parallel over
trajectories (headless studies).  ``x`` is component-major ``(n, B)`` and
is updated in place.
"""
from __future__ import annotations

import math

import numba
import numpy as np

# numba's OpenMP layer spin-waits and slows a batch badly on a busy host; workqueue degrades
# gracefully (docs/studies.md).  Set before the first parallel call; the environment's choice wins.
if 'NUMBA_THREADING_LAYER' not in __import__('os').environ:
    numba.config.THREADING_LAYER = 'workqueue'

PARALLEL_MIN_BATCH = 512
# Only FMA contraction (and reciprocal inertias) for speed: results stay identical across kernels and
# batch sizes (tested); no reassociation or finite-math, so a diverged state still comes out inf/nan.
# Timings: docs/studies.md.
_FAST = {'contract'}
SMALL_ANGLE = 0.05   # |δ| below this: Taylor to δ⁹ (remainder < δ¹¹/11! ≈ 1e-22)


@numba.njit(cache=True, inline='always', fastmath=_FAST)
def _sincos_shift(s0, c0, d):
    """sin and cos of (a + d) from s0 = sin a, c0 = cos a: one libm call saved per stage.

    For |d| < SMALL_ANGLE the Taylor series of sin d and cos d are exact to
    double precision; otherwise libm is called on the sum.
    """
    if abs(d) < SMALL_ANGLE:
        d2 = d * d
        sd = d * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0 * (1.0 - d2 / 72.0))))
        cd = 1.0 - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0 * (1.0 - d2 / 56.0 * (1.0 - d2 / 90.0))))
        return s0 * cd + c0 * sd, c0 * cd - s0 * sd
    a = math.atan2(s0, c0) + d
    return math.sin(a), math.cos(a)


@numba.njit(cache=True, inline='always', fastmath=_FAST)
def _paper_rhs(ix, iy, iz, d1, d2, s1, c1, wx, wy, wz, t1, t2):
    return (wy,
            c1 * wz - s1 * wx,
            (-s1 * t2 - (iz - iy) * wy * wz - d2 * wx) * (1.0 / ix),
            (t1 - (ix - iz) * wx * wz - d1 * wy) * (1.0 / iy),
            (c1 * t2 - (iy - ix) * wx * wy - d2 * wz) * (1.0 / iz))


@numba.njit(cache=True, inline='always', fastmath=_FAST)
def _rigid_rhs(ix, iy, iz, d1, d2, s1, c1, v1, v2, t1, t2):
    m22 = ix * s1 * s1 + iz * c1 * c1
    dm22 = 2.0 * (ix - iz) * s1 * c1
    return (v1, v2, (t1 - d1 * v1 + 0.5 * dm22 * v2 * v2) * (1.0 / iy), (t2 - d2 * v2 - dm22 * v1 * v2) / m22)


@numba.njit(cache=True, inline='always', fastmath=_FAST)
def _one_paper(ix, iy, iz, d1, d2, x, t1, t2, dt, steps, b):
    a0, a1, a2, a3, a4 = x[0, b], x[1, b], x[2, b], x[3, b], x[4, b]
    h = 0.5 * dt
    for _ in range(steps):
        s0 = math.sin(a0)
        c0 = math.cos(a0)
        k10, k11, k12, k13, k14 = _paper_rhs(ix, iy, iz, d1, d2, s0, c0, a2, a3, a4, t1, t2)
        s, c = _sincos_shift(s0, c0, h * k10)
        k20, k21, k22, k23, k24 = _paper_rhs(ix, iy, iz, d1, d2, s, c, a2 + h * k12,
                                             a3 + h * k13, a4 + h * k14, t1, t2)
        s, c = _sincos_shift(s0, c0, h * k20)
        k30, k31, k32, k33, k34 = _paper_rhs(ix, iy, iz, d1, d2, s, c, a2 + h * k22,
                                             a3 + h * k23, a4 + h * k24, t1, t2)
        s, c = _sincos_shift(s0, c0, dt * k30)
        k40, k41, k42, k43, k44 = _paper_rhs(ix, iy, iz, d1, d2, s, c, a2 + dt * k32,
                                             a3 + dt * k33, a4 + dt * k34, t1, t2)
        w = dt / 6.0
        a0 = a0 + w * (k10 + 2.0 * (k20 + k30) + k40)
        a1 = a1 + w * (k11 + 2.0 * (k21 + k31) + k41)
        a2 = a2 + w * (k12 + 2.0 * (k22 + k32) + k42)
        a3 = a3 + w * (k13 + 2.0 * (k23 + k33) + k43)
        a4 = a4 + w * (k14 + 2.0 * (k24 + k34) + k44)
    x[0, b], x[1, b], x[2, b], x[3, b], x[4, b] = a0, a1, a2, a3, a4


@numba.njit(cache=True, inline='always', fastmath=_FAST)
def _one_rigid(ix, iy, iz, d1, d2, x, t1, t2, dt, steps, b):
    a0, a1, a2, a3 = x[0, b], x[1, b], x[2, b], x[3, b]
    h = 0.5 * dt
    for _ in range(steps):
        s0 = math.sin(a0)
        c0 = math.cos(a0)
        k10, k11, k12, k13 = _rigid_rhs(ix, iy, iz, d1, d2, s0, c0, a2, a3, t1, t2)
        s, c = _sincos_shift(s0, c0, h * k10)
        k20, k21, k22, k23 = _rigid_rhs(ix, iy, iz, d1, d2, s, c, a2 + h * k12, a3 + h * k13, t1, t2)
        s, c = _sincos_shift(s0, c0, h * k20)
        k30, k31, k32, k33 = _rigid_rhs(ix, iy, iz, d1, d2, s, c, a2 + h * k22, a3 + h * k23, t1, t2)
        s, c = _sincos_shift(s0, c0, dt * k30)
        k40, k41, k42, k43 = _rigid_rhs(ix, iy, iz, d1, d2, s, c, a2 + dt * k32, a3 + dt * k33, t1, t2)
        w = dt / 6.0
        a0 = a0 + w * (k10 + 2.0 * (k20 + k30) + k40)
        a1 = a1 + w * (k11 + 2.0 * (k21 + k31) + k41)
        a2 = a2 + w * (k12 + 2.0 * (k22 + k32) + k42)
        a3 = a3 + w * (k13 + 2.0 * (k23 + k33) + k43)
    x[0, b], x[1, b], x[2, b], x[3, b] = a0, a1, a2, a3


@numba.njit(cache=True, fastmath=_FAST)
def _serial(model, ix, iy, iz, d1, d2, x, tau, dt, steps):
    for b in range(x.shape[1]):
        if model == 0:
            _one_paper(ix, iy, iz, d1, d2, x, tau[0, b], tau[1, b], dt, steps, b)
        else:
            _one_rigid(ix, iy, iz, d1, d2, x, tau[0, b], tau[1, b], dt, steps, b)


@numba.njit(cache=True, parallel=True, fastmath=_FAST)
def _parallel(model, ix, iy, iz, d1, d2, x, tau, dt, steps):
    for b in numba.prange(x.shape[1]):
        if model == 0:
            _one_paper(ix, iy, iz, d1, d2, x, tau[0, b], tau[1, b], dt, steps, b)
        else:
            _one_rigid(ix, iy, iz, d1, d2, x, tau[0, b], tau[1, b], dt, steps, b)


def integrate(model: int, ix: float, iy: float, iz: float, d1: float, d2: float,
              x: np.ndarray, tau: np.ndarray, dt: float, steps: int) -> None:
    """Advance every trajectory of ``x`` (in place) by ``steps`` RK4 steps of ``dt``.

    Each trajectory is computed by the same scalar code whichever kernel runs
    it, so a trajectory's result does not depend on the batch it is in.
    """
    kernel(x.shape[1])(model, ix, iy, iz, d1, d2, x, tau, dt, steps)


def kernel(batch: int):
    """The compiled kernel :func:`integrate` runs for ``batch`` trajectories (same arguments)."""
    return _parallel if batch >= PARALLEL_MIN_BATCH else _serial

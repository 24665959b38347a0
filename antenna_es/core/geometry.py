"""Pointing geometry in the base frame (I, J, K), K vertical.

Convention (DESIGN.md, checked against the paper's kinematics in
``test/test_geometry.py``): θ1 rotates about the frame axis j, θ2 about the
vertical K.  The paper gives ``K = −sinθ1 i + cosθ1 k``, so ``k·K = cosθ1``:
θ1 is the zenith angle of the body axis k.  Taking k as the boresight,

    b(θ) = (sinθ1 cosθ2, sinθ1 sinθ2, cosθ1).

Its rate satisfies ``|ḃ|² = ωx² + ωy²`` (the part of ω normal to k) for
``ω = J(θ)ᵀ θ̇``, i.e. ``θ̇1² + sin²θ1 θ̇2²``: the metric of the sphere in
zenith/azimuth coordinates.
"""
from __future__ import annotations

import numpy as np


def boresight(theta: np.ndarray) -> np.ndarray:
    """Unit boresight ``b(θ)`` in the base frame, shape ``(..., 3)``."""
    theta = np.asarray(theta, dtype=float)
    out = np.empty(theta.shape[:-1] + (3,))
    s1 = np.sin(theta[..., 0])
    out[..., 0] = s1 * np.cos(theta[..., 1])
    out[..., 1] = s1 * np.sin(theta[..., 1])
    out[..., 2] = np.cos(theta[..., 0])
    return out


def angles_to_direction(theta: np.ndarray) -> np.ndarray:
    """Unit vector pointed at by joint angles ``(θ1, θ2)`` (same map as :func:`boresight`)."""
    return boresight(theta)


def direction_to_angles(direction: np.ndarray) -> np.ndarray:
    """``(θ1, θ2)`` of a direction: θ1 = zenith angle in [0, π], θ2 = azimuth in (−π, π]."""
    d = np.asarray(direction, dtype=float)
    norm = np.linalg.norm(d, axis=-1)
    z = np.clip(d[..., 2] / norm, -1.0, 1.0)
    return np.stack([np.arccos(z), np.arctan2(d[..., 1], d[..., 0])], axis=-1)


def normalize(direction: np.ndarray) -> np.ndarray:
    """``direction / |direction|``."""
    d = np.asarray(direction, dtype=float)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between unit vectors (rad), accurate near 0 (atan2 of |a×b| and a·b)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    cx, cy, cz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    return np.arctan2(np.sqrt(cx * cx + cy * cy + cz * cz), ax * bx + ay * by + az * bz)

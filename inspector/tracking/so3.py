"""Small, fast rotation helpers for the filter's inner loop.

``inspector.geometry.transforms`` (``R_from_rotvec``, ``rotvec_from_R``, ``skew``) is the
project's general, validated rotation algebra, built on scipy; it costs tens of microseconds per
call, which is most of a frame's budget here. These are the same maps written for one vector or
a short batch, without validation: ``exp_so3(w) == R_from_rotvec(w)`` and ``log_so3(R) ==
rotvec_from_R(R)`` to rounding (tests/tracking/test_so3.py checks them against geometry).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from inspector.geometry.transforms import rotvec_from_R

__all__ = ["exp_so3", "exp_so3_batch", "hat", "log_so3", "orthonormalize"]

FloatArray = NDArray[np.float64]

_I3 = np.eye(3)


def hat(w: FloatArray) -> FloatArray:
    """(3,) vector to its (3, 3) cross-product matrix: ``hat(a) @ b == cross(a, b)``."""
    x, y, z = float(w[0]), float(w[1]), float(w[2])
    return np.array(((0.0, -z, y), (z, 0.0, -x), (-y, x, 0.0)))


def exp_so3(w: FloatArray) -> FloatArray:
    """(3,) rotation vector (rad) to a (3, 3) rotation (Rodrigues)."""
    x, y, z = float(w[0]), float(w[1]), float(w[2])
    t2 = x * x + y * y + z * z
    if t2 < 1e-16:
        a, b = 1.0 - t2 / 6.0, 0.5 - t2 / 24.0
    else:
        t = math.sqrt(t2)
        a, b = math.sin(t) / t, (1.0 - math.cos(t)) / t2
    K = np.array(((0.0, -z, y), (z, 0.0, -x), (-y, x, 0.0)))
    return _I3 + a * K + b * (K @ K)


def exp_so3_batch(w: FloatArray) -> FloatArray:
    """(N, 3) rotation vectors (rad) to (N, 3, 3) rotations."""
    t2 = np.einsum("ij,ij->i", w, w)
    t = np.sqrt(t2)
    small = t2 < 1e-16
    ts = np.where(small, 1.0, t)
    a = np.where(small, 1.0 - t2 / 6.0, np.sin(ts) / ts)
    b = np.where(small, 0.5 - t2 / 24.0, (1.0 - np.cos(ts)) / np.where(small, 1.0, t2))
    K = np.zeros((len(w), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    return _I3 + a[:, None, None] * K + b[:, None, None] * (K @ K)


def log_so3(R: FloatArray) -> FloatArray:
    """(3, 3) rotation to its (3,) rotation vector, angle in [0, pi]."""
    c = (R[0, 0] + R[1, 1] + R[2, 2] - 1.0) * 0.5
    ax = np.array((R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]))
    s = 0.5 * math.sqrt(float(ax @ ax))
    theta = math.atan2(s, c)
    if theta < 1e-6:
        return 0.5 * ax
    if math.pi - theta < 1e-3:  # near pi the axis is lost in the antisymmetric part
        return rotvec_from_R(R)
    return (theta / (2.0 * math.sin(theta))) * ax


def orthonormalize(R: FloatArray) -> FloatArray:
    """The rotation nearest to an almost-orthonormal ``R`` (one Newton step of the polar
    decomposition: enough for the rounding a product of rotations accumulates)."""
    return R @ (1.5 * _I3 - 0.5 * (R.T @ R))

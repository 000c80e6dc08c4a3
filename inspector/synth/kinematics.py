"""Smooth signals and limb kinematics: minimum-jerk blends, band-limited noise, two-bone IK.

Everything is vectorised over a leading time axis so that a motion can be evaluated at camera,
Vicon and IMU sample times alike. Positions are metres, angles radians.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def min_jerk(s: FloatArray) -> FloatArray:
    """Minimum-jerk ramp 10s³ - 15s⁴ + 6s⁵ of s clipped to [0, 1] (zero velocity and
    acceleration at both ends)."""
    s = np.clip(s, 0.0, 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


def smooth_window(t: FloatArray, start: float, end: float, ramp: float) -> FloatArray:
    """1 inside [start + ramp, end - ramp], 0 outside [start, end], min-jerk ramps between."""
    up = min_jerk((t - start) / ramp)
    down = 1.0 - min_jerk((t - (end - ramp)) / ramp)
    return up * down


def waypoints(t: FloatArray, times: FloatArray, values: FloatArray) -> FloatArray:
    """Minimum-jerk interpolation through waypoints held at rest at each waypoint time.

    Args:
        t: (N,) query times, s.
        times: (K,) increasing waypoint times, s.
        values: (K, D) waypoint values.

    Returns:
        (N, D) values; constant before the first and after the last waypoint.
    """
    idx = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    t0, t1 = times[idx], times[idx + 1]
    s = min_jerk((t - t0) / np.maximum(t1 - t0, 1e-9))
    return values[idx] + s[:, None] * (values[idx + 1] - values[idx])


class SmoothNoise:
    """Band-limited random signal: a sum of sinusoids with random frequency, phase and amplitude.

    Smooth (infinitely differentiable) and evaluable at any time, so the same motion can be
    sampled at 30, 200 and 500 Hz. Standard deviation per component is about ``amplitude``.
    """

    def __init__(
        self,
        rng: np.random.Generator,
        dims: int,
        *,
        f_lo: float,
        f_hi: float,
        amplitude: ArrayLike,
        components: int = 5,
    ) -> None:
        self.freq = rng.uniform(f_lo, f_hi, size=(components, dims))
        self.phase = rng.uniform(0.0, 2.0 * np.pi, size=(components, dims))
        w = rng.uniform(0.5, 1.0, size=(components, dims))
        # Normalise so the summed signal has the requested RMS.
        self.amp = w / np.sqrt((w**2).sum(axis=0) / 2.0) * np.asarray(amplitude, dtype=np.float64)

    def __call__(self, t: FloatArray) -> FloatArray:
        """(N,) times, s -> (N, dims) values."""
        arg = 2.0 * np.pi * t[:, None, None] * self.freq[None] + self.phase[None]
        return (self.amp[None] * np.sin(arg)).sum(axis=1)


def soft_clamp(x: FloatArray, lo: float, hi: float, knee: float) -> FloatArray:
    """Smoothly saturates x into [lo, hi]: identity inside [lo + knee, hi - knee], tanh knees."""
    out = np.array(x, dtype=np.float64, copy=True)
    a, b = lo + knee, hi - knee
    above, below = out > b, out < a
    out[above] = b + knee * np.tanh((out[above] - b) / knee)
    out[below] = a - knee * np.tanh((a - out[below]) / knee)
    return out


def normalize(v: FloatArray) -> FloatArray:
    """Unit vectors along the last axis (zero vectors stay zero)."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-12)


def rotation_about(axis: FloatArray, angle: ArrayLike) -> FloatArray:
    """(N, 3) unit axes and (N,) angles (rad) to (N, 3, 3) rotations (Rodrigues)."""
    x, y, z = axis[:, 0], axis[:, 1], axis[:, 2]
    a = np.asarray(angle, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    C = 1.0 - c
    R = np.empty((len(a), 3, 3))
    R[:, 0, 0] = c + x * x * C
    R[:, 0, 1] = x * y * C - z * s
    R[:, 0, 2] = x * z * C + y * s
    R[:, 1, 0] = y * x * C + z * s
    R[:, 1, 1] = c + y * y * C
    R[:, 1, 2] = y * z * C - x * s
    R[:, 2, 0] = z * x * C - y * s
    R[:, 2, 1] = z * y * C + x * s
    R[:, 2, 2] = c + z * z * C
    return R


def frame_from_forward_up(forward: FloatArray, up: FloatArray) -> FloatArray:
    """Rotations whose -z axis is ``forward`` and whose y axis is ``up`` made orthogonal to it.

    This is the controller tip frame's convention (x right, y up, z backward; see controller.py).

    Args:
        forward: (N, 3) pointing directions; up: (N, 3) approximate up vectors (same frame).

    Returns:
        (N, 3, 3) rotations R_parent_tip (columns are the tip axes in the parent frame).
    """
    z = -normalize(forward)
    y = normalize(up - (up * z).sum(-1, keepdims=True) * z)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=-1)


def two_bone_ik(
    shoulder: FloatArray,
    wrist: FloatArray,
    upper: float,
    fore: float,
    pole: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Elbow position of a two-bone arm reaching for a wrist target (law of cosines).

    The reach is softly clamped to 97 % of the arm's length (and to at least 35 % of it, the
    elbow's flexion limit), so the returned wrist may differ from the target. The elbow lies on
    the side of ``pole`` (e.g. down and outward), in the plane through shoulder and wrist.

    Args:
        shoulder, wrist: (N, 3) positions, metres.
        upper, fore: upper-arm and forearm lengths, metres.
        pole: (N, 3) or (3,) preferred elbow direction.

    Returns:
        (elbow, wrist): (N, 3) each, metres.
    """
    L = upper + fore
    d_vec = wrist - shoulder
    d = np.linalg.norm(d_vec, axis=-1)
    n = d_vec / np.maximum(d, 1e-9)[:, None]
    d_c = soft_clamp(d, 0.35 * L, 0.97 * L, 0.08 * L)
    wrist_c = shoulder + n * d_c[:, None]
    a = (upper**2 - fore**2 + d_c**2) / (2.0 * d_c)
    h = np.sqrt(np.maximum(upper**2 - a**2, 0.0))
    p = np.broadcast_to(pole, d_vec.shape)
    u = p - (p * n).sum(-1, keepdims=True) * n
    u = normalize(u)
    elbow = shoulder + n * a[:, None] + u * h[:, None]
    return elbow, wrist_c


def limit_cone(
    R: FloatArray, axis_local: FloatArray, target: FloatArray, max_angle: float, knee: float
) -> FloatArray:
    """Rotates each R minimally so that ``R @ axis_local`` lies within ``max_angle`` of ``target``.

    A joint limit (e.g. the wrist's flexion and deviation relative to the forearm), softly: angles
    below ``max_angle - knee`` are untouched.

    Args:
        R: (N, 3, 3) rotations parent <- child; axis_local: (3,) unit axis in the child frame;
        target: (N, 3) unit directions in the parent frame.

    Returns:
        (N, 3, 3) limited rotations.
    """
    cur = R @ axis_local
    cosang = np.clip((cur * target).sum(-1), -1.0, 1.0)
    ang = np.arccos(cosang)
    lim = soft_clamp(ang, -1.0, max_angle, knee)
    excess = ang - lim
    axis = np.cross(cur, target)
    ok = (excess > 1e-9) & (np.linalg.norm(axis, axis=-1) > 1e-9)
    if not np.any(ok):
        return R
    out = R.copy()
    out[ok] = rotation_about(normalize(axis[ok]), excess[ok]) @ R[ok]
    return out

"""A constructed capture for the tracker's tests: known motion, exact IMU readings.

Headset and controller move along smooth closed-form paths in a world frame with gravity along
-z. The IMU readings are computed from those paths by central differences over 0.1 ms (errors
around 1e-7 of the signal: exact for the tests' purpose), at 200 Hz on the camera clock; the
detections are the true tip in cam0 plus Gaussian noise drawn in the ray frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from inspector.geometry.transforms import R_from_rotvec, rotvec_from_R
from inspector.tracking.inputs import Candidate, ImuSeries, TrackInputs

FloatArray = NDArray[np.float64]

GRAVITY = np.array([0.0, 0.0, -9.80665])
FPS = 30.0
IMU_HZ = 200.0
FOCAL_PX = 250.0
_H = 1e-4
#: World from cam0 at rest: cam0 looks along world +y (z forward), y down = world -z.
_R_W_C0 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def _cam_pose(t: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(N, 3, 3) R_world_cam0 and (N, 3) its position: a head turning and swaying gently."""
    t = np.asarray(t, np.float64)
    rv = np.stack(
        [0.15 * np.sin(0.7 * t), 0.05 * np.sin(0.45 * t + 1.0), 0.25 * np.sin(0.5 * t)], axis=1
    )
    R = R_from_rotvec(rv) @ _R_W_C0
    pos = np.stack(
        [0.05 * np.sin(0.6 * t), 0.04 * np.sin(0.4 * t), 1.6 + 0.02 * np.sin(0.8 * t)], axis=1
    )
    return R, pos


def _tip_pose(t: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(N, 3, 3) R_world_tip and (N, 3) position: a hand drawing loops 0.45 m ahead."""
    t = np.asarray(t, np.float64)
    pos = np.stack(
        [
            0.20 * np.sin(2.5 * t),
            0.45 + 0.08 * np.sin(1.7 * t + 0.4),
            1.45 + 0.12 * np.sin(3.0 * t + 1.0),
        ],
        axis=1,
    )
    # Controller pointing forward (tip -z along world +y), tipping and rolling as it moves.
    base = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    rv = np.stack(
        [0.4 * np.sin(1.1 * t), 0.3 * np.sin(0.9 * t + 0.5), 0.5 * np.sin(1.5 * t + 2.0)], axis=1
    )
    return R_from_rotvec(rv) @ base, pos


def _imu(pose, t: FloatArray) -> tuple[FloatArray, FloatArray]:
    Rm, pm = pose(t - _H)
    R0, p0 = pose(t)
    Rp, pp = pose(t + _H)
    gyro = rotvec_from_R(np.swapaxes(Rm, 1, 2) @ Rp) / (2 * _H)
    acc = (pp - 2 * p0 + pm) / (_H * _H)
    accel = np.einsum("nji,nj->ni", R0, acc - GRAVITY)
    return gyro, accel


@dataclass(frozen=True)
class Constructed:
    """The constructed capture.

    Attributes:
        inputs: what the tracker reads.
        T_cam0_tip: (N, 4, 4) the true tip pose in cam0 at each frame.
    """

    inputs: TrackInputs
    T_cam0_tip: FloatArray


def ray_noise(p: FloatArray, rng: np.random.Generator, lat_px: float, depth_m: float) -> FloatArray:
    """(3,) noise for a detection at ``p``: ``lat_px / FOCAL_PX * range`` across, ``depth_m``
    along the line of sight."""
    b = p / np.linalg.norm(p)
    e1 = np.cross(b, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(b, e1)
    lat = lat_px / FOCAL_PX * np.linalg.norm(p)
    n = rng.standard_normal(3)
    return lat * (n[0] * e1 + n[1] * e2) + depth_m * n[2] * b


def construct(
    *,
    seconds: float = 8.0,
    seed: int = 0,
    lat_px: float = 2.0,
    depth_m: float = 0.02,
    imu: bool = True,
    miss: tuple[float, float] | None = None,
    outliers: dict[int, FloatArray] | None = None,
    with_orientation: bool = False,
) -> Constructed:
    """A capture of ``seconds`` with noisy detections every frame.

    Args:
        miss: a (start_s, end_s) stretch without detections.
        outliers: frame index -> offset (3,) added to that frame's detection, metres.
        with_orientation: detections also carry the true orientation (an orientation variant).
        imu: write both IMUs (False: a capture without IMU).
    """
    rng = np.random.default_rng(seed)
    t0_ns = 1_000_000_000
    n = int(seconds * FPS)
    t_ns = t0_ns + np.rint(np.arange(n) * 1e9 / FPS).astype(np.int64)
    t_s = (t_ns - t0_ns) * 1e-9
    Rc, pc = _cam_pose(t_s)
    Rt, pt = _tip_pose(t_s)
    R_c_t = np.swapaxes(Rc, 1, 2) @ Rt
    p_c_t = np.einsum("nji,nj->ni", Rc, pt - pc)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3], T[:, :3, 3] = R_c_t, p_c_t
    cands = []
    for k in range(n):
        if miss is not None and miss[0] <= t_s[k] < miss[1]:
            cands.append(())
            continue
        z = p_c_t[k] + ray_noise(p_c_t[k], rng, lat_px, depth_m)
        if outliers and k in outliers:
            z = z + outliers[k]
        R = R_c_t[k] if with_orientation else None
        cands.append((Candidate(0, 0.9, z, R),))
    imu_tip = imu_cam = None
    if imu:
        ti_ns = np.arange(t0_ns - 200_000_000, t_ns[-1] + 200_000_000, int(1e9 / IMU_HZ))
        ti = (ti_ns - t0_ns) * 1e-9
        g, a = _imu(_tip_pose, ti)
        imu_tip = ImuSeries(ti_ns, g, a, "tip")
        g, a = _imu(_cam_pose, ti)
        imu_cam = ImuSeries(ti_ns, g, a, "cam0")
    inputs = TrackInputs(np.arange(n), t_ns, cands, imu_tip, imu_cam)
    return Constructed(inputs, T)

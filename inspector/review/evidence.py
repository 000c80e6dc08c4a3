"""Per-frame evidence that a label is wrong, each source on its own. Pure functions on arrays.

Every function returns one value per kept frame (float64, NaN where the source cannot say
anything: no IMU sample, no neighbour close in time, no prediction). The values are measured
quantities in their own units, stored as they are in the review database (``frame_evidence``);
:mod:`inspector.review.calibration` turns them into a label-error probability.

Sources:

- **controller IMU consistency** (:func:`imu_consistency`): the angular velocity and the
  specific force that the label track implies (``T_vicon_tip`` at the frames' camera-clock
  times, i.e. after the labeller's clock alignment) against what ``/imu/controller`` measured in
  the tip frame over the same interval. A marker swap rotates the labelled tip frame by tens of
  degrees: gravity then points the wrong way in it (the accelerometer sees that on every frame of
  the glitch, not only at its ends) and the body rates come out rotated. Bias-robust: the median
  residual of the sequence (a constant sensor bias, or a small mounting error) is removed first.
- **temporal consistency** (:func:`temporal_residual_mm`): the distance of each labelled tip (in
  the Vicon frame, so head motion does not count) from a robust local quadratic fit of the track
  through the frames on both sides of it (the frame itself left out; Tukey-biweight iterations, so
  a glitch of several frames does not drag the fit).
- **model disagreement** (:func:`model_disagreement`): the predicted minus the labelled tip in
  cam0, split into its part along the viewing ray (depth, the stereo model's weak axis) and
  across it, each divided by the model's own standard deviation on that axis for that frame
  (:func:`stereo_sigmas_m` where the model gives none): a Mahalanobis distance.

The existing queue rules (:mod:`inspector.review.rules`: label jump, stereo, tip error) are
further evidence, stored with these.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from inspector.tracking.inputs import ImuSeries

__all__ = [
    "GRAVITY_VICON_M_S2",
    "ImuConsistency",
    "imu_consistency",
    "imu_orientation_deg",
    "imu_position_mm",
    "model_disagreement",
    "stereo_sigmas_m",
    "TrackFit",
    "robust_track_fit",
    "temporal_residual_mm",
]

FloatArray = NDArray[np.float64]

#: Gravity in the Vicon (world) frame, m/s²: the Vicon frame's z axis points up.
GRAVITY_VICON_M_S2 = np.array([0.0, 0.0, -9.80665])
#: Frames further apart than this are not differentiated against each other (s).
MAX_DT_S = 0.1


@dataclass(frozen=True, eq=False)
class ImuConsistency:
    """IMU-vs-label residuals per frame (bias removed), and what was compared.

    Attributes:
        gyro_rad_s: (N,) float64, norm of the gyro residual: the smaller of the residuals of the
            two intervals around the frame (a frame is blamed when both its intervals disagree),
            rad/s; NaN without a usable interval.
        accel_m_s2: (N,) float64, norm of the specific-force residual at the frame, m/s².
        omega_label_rad_s: (N,) float64, |angular velocity| the label implies around the frame.
        omega_imu_rad_s: (N,) float64, |angular velocity| the gyro measured there (bias
            removed), what the review page plots against ``omega_label_rad_s``.
        motion_rad_s: (N,) float64, the gyro's |rate| (a covariate: residuals are noisier on
            fast motion, and the calibration knows it).
        orient_deg: (N,) float64, the frame's orientation error against its neighbours'
            orientations carried to it by the integrated gyro (:func:`imu_orientation_deg`),
            degrees: the size of a wrong orientation, not its rate of change.
        position_mm: (N,) float64, the frame's position error against its neighbours' positions
            carried to it by the integrated accelerometer (:func:`imu_position_mm`), mm.
    """

    gyro_rad_s: FloatArray
    accel_m_s2: FloatArray
    omega_label_rad_s: FloatArray
    omega_imu_rad_s: FloatArray
    motion_rad_s: FloatArray
    orient_deg: FloatArray
    position_mm: FloatArray

    @classmethod
    def missing(cls, n: int) -> ImuConsistency:
        nan = np.full(n, np.nan)
        return cls(*(nan.copy() for _ in range(7)))


def _rotvec_batch(R: FloatArray) -> FloatArray:
    """(N, 3, 3) rotations -> (N, 3) rotation vectors (angle in [0, pi]), NaN rows kept."""
    from inspector.geometry.transforms import rotvec_from_R

    out = np.full((len(R), 3), np.nan)
    ok = np.isfinite(R).all(axis=(1, 2))
    if ok.any():
        out[ok] = np.asarray(rotvec_from_R(R[ok]), np.float64).reshape(-1, 3)
    return out


def _imu_mean(imu: ImuSeries, t0_ns: NDArray[np.int64], t1_ns: NDArray[np.int64], which: str):
    """(M, 3) mean of the IMU's samples in each [t0, t1] (NaN where none), by cumulative sums."""
    v = imu.gyro_rad_s if which == "gyro" else imu.accel_m_s2
    c = np.vstack([np.zeros((1, 3)), np.cumsum(v, axis=0)])
    lo = np.searchsorted(imu.t_ns, t0_ns, "left")
    hi = np.searchsorted(imu.t_ns, t1_ns, "right")
    cnt = (hi - lo).astype(np.float64)
    out = np.full((len(t0_ns), 3), np.nan)
    ok = cnt > 0
    out[ok] = (c[hi[ok]] - c[lo[ok]]) / cnt[ok, None]
    return out


def imu_consistency(
    timestamps_ns: ArrayLike,
    T_vicon_tip: ArrayLike,
    imu: ImuSeries | None,
    *,
    accel_vicon_m_s2: ArrayLike | None = None,
    max_dt_s: float = MAX_DT_S,
) -> ImuConsistency:
    """How far the label track's motion is from what the controller's IMU felt.

    Args:
        timestamps_ns: (N,) int64 increasing frame times, camera clock (the IMU's clock).
        T_vicon_tip: (N, 4, 4) float64 labelled tip poses in the Vicon frame (NaN rows: none).
        imu: ``/imu/controller`` (tip frame, camera clock), or None: every value is NaN.
        accel_vicon_m_s2: (N, 3) float64 the track's acceleration at each frame in the Vicon
            frame (:func:`robust_track_fit`'s, which a jump beside a frame does not spoil);
            None: the second difference of the labelled positions.
        max_dt_s: frames further apart are not compared.

    Returns:
        :class:`ImuConsistency`. Gyro: for each interval between consecutive frames, the mean
        gyro over it against ``log(R_k^T R_k+1) / dt``. Accel: at each frame with both
        neighbours close, the mean accelerometer over the frame's half-intervals against
        ``R_k^T (a_k - g)``, ``a_k`` the second difference of the labelled positions. The
        sequence's median residual vector (bias) is subtracted before the norms are taken.
    """
    t = np.asarray(timestamps_ns, np.int64)
    T = np.asarray(T_vicon_tip, np.float64).reshape(-1, 4, 4)
    n = len(t)
    if imu is None or len(imu) < 2 or n < 2:
        return ImuConsistency.missing(n)
    R, p = T[:, :3, :3], T[:, :3, 3]
    fin = np.asarray(np.isfinite(T).all(axis=(1, 2)), dtype=bool)
    dt = np.diff(t).astype(np.float64) * 1e-9
    pair_ok = fin[1:] & fin[:-1] & (dt > 0) & (dt <= max_dt_s)
    # Gyro over each interval (body frame of the earlier frame; the difference is second order).
    rel = np.einsum("nji,njk->nik", R[:-1], R[1:])
    w_label = _rotvec_batch(np.where(pair_ok[:, None, None], rel, np.nan)) / dt[:, None]
    w_imu = _imu_mean(imu, t[:-1], t[1:], "gyro")
    r_pair = w_imu - w_label
    good = np.isfinite(r_pair).all(1)
    if good.sum() >= 3:
        r_pair = r_pair - np.median(r_pair[good], axis=0)
        w_imu_b = w_imu - np.median((w_imu - w_label)[good], axis=0)
    else:
        w_imu_b = w_imu
    e_pair = np.linalg.norm(r_pair, axis=1)
    left = np.r_[np.nan, e_pair]
    right = np.r_[e_pair, np.nan]
    gyro = np.where(np.isnan(left), right, np.where(np.isnan(right), left, np.fmin(left, right)))

    def around(x: FloatArray) -> FloatArray:  # interval values -> the mean of a frame's two
        a, b = np.r_[np.nan, x], np.r_[x, np.nan]
        return np.where(np.isnan(a), b, np.where(np.isnan(b), a, 0.5 * (a + b)))

    omega_label = around(np.linalg.norm(w_label, axis=1))
    omega_imu = around(np.linalg.norm(w_imu_b, axis=1))
    motion = around(np.linalg.norm(w_imu, axis=1))
    # Specific force at each inner frame.
    accel = np.full(n, np.nan)
    accel_bias = np.zeros(3)
    if n >= 3:
        ok3 = pair_ok[:-1] & pair_ok[1:]
        d0, d1 = dt[:-1], dt[1:]
        v0 = (p[1:-1] - p[:-2]) / d0[:, None]
        v1 = (p[2:] - p[1:-1]) / d1[:, None]
        a = (v1 - v0) / (0.5 * (d0 + d1))[:, None]
        if accel_vicon_m_s2 is not None:
            a = np.asarray(accel_vicon_m_s2, np.float64).reshape(n, 3)[1:-1]
        f_label = np.einsum("nji,nj->ni", R[1:-1], a - GRAVITY_VICON_M_S2)
        mid0 = t[1:-1] - (t[1:-1] - t[:-2]) // 2
        mid1 = t[1:-1] + (t[2:] - t[1:-1]) // 2
        f_imu = _imu_mean(imu, mid0, mid1, "accel")
        r = np.where(ok3[:, None], f_imu - f_label, np.nan)
        good3 = np.isfinite(r).all(1)
        if good3.sum() >= 3:
            accel_bias = np.median(r[good3], axis=0)
            r = r - accel_bias
        accel[1:-1] = np.linalg.norm(r, axis=1)
    bias = np.median((w_imu - w_label)[good], axis=0) if good.sum() >= 3 else np.zeros(3)
    orient = imu_orientation_deg(t, T, imu, gyro_bias_rad_s=bias)
    position = imu_position_mm(t, T, imu, gyro_bias_rad_s=bias, accel_bias_m_s2=accel_bias)
    return ImuConsistency(gyro, accel, omega_label, omega_imu, motion, orient, position)


def imu_orientation_deg(
    timestamps_ns: ArrayLike,
    T_vicon_tip: ArrayLike,
    imu: ImuSeries,
    *,
    gyro_bias_rad_s: ArrayLike = (0.0, 0.0, 0.0),
    half_window_s: float = 0.5,
) -> FloatArray:
    """(N,) each frame's orientation error against its neighbours, through the gyro, degrees.

    The gyro (bias removed) is integrated over the whole sequence into ``R_imu(t)``; a track
    that agrees with it has a constant ``A_k = R_k R_imu(t_k)^T`` (the gyro's starting
    orientation in the Vicon frame). For frame k the value is the median, over the frames
    within ``half_window_s`` on both sides, of the angle between ``A_k`` and ``A_j``: a label
    rotated by a glitch (or by a re-initialisation error decaying over many frames) stands out
    by its own error, whatever its rate of change, as long as most of its neighbours are right.
    Gyro bias drift over the window (mrad) is far below a glitch's degrees.
    """
    t = np.asarray(timestamps_ns, np.int64)
    T = np.asarray(T_vicon_tip, np.float64).reshape(-1, 4, 4)
    n = len(t)
    out = np.full(n, np.nan)
    if n < 3 or len(imu.t_ns) < 2:
        return out
    R_imu, _ = _gyro_orientation(imu, gyro_bias_rad_s)
    R_f, covered = _at_frames(imu, R_imu, t, gyro_bias_rad_s)
    fin = np.isfinite(T).all(axis=(1, 2)) & covered
    A = np.einsum("nij,nkj->nik", T[:, :3, :3], R_f)  # R_k R_imu_k^T
    ts = (t - t[0]).astype(np.float64) * 1e-9
    for k, idx in _neighbours(ts, fin, half_window_s):
        if len(idx) < 4:
            continue
        tr = np.einsum("ij,nij->n", A[k], A[idx])  # trace(A_k^T A_j)
        ang = np.degrees(np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0)))
        out[k] = float(np.median(ang))
    return out


@dataclass(frozen=True, eq=False)
class TrackFit:
    """A robust local fit of the label track at each frame (:func:`robust_track_fit`).

    Attributes:
        residual_mm: (N,) float64, ``|p_k - fit_k(t_k)|`` in mm (NaN: too few neighbours).
        accel_vicon_m_s2: (N, 3) float64, the fit's acceleration at ``t_k`` in the Vicon frame.
    """

    residual_mm: FloatArray
    accel_vicon_m_s2: FloatArray


def _lts_fit(A: FloatArray, y: FloatArray, h: int, starts: list[NDArray[np.bool_]]) -> FloatArray:
    """Least trimmed squares by concentration steps from several starting subsets: the fit of
    the ``h`` points it explains best (a glitch of fewer than ``len(y) - h`` frames is ignored)."""
    best, best_cost = None, np.inf
    for s0 in starts:
        if s0.sum() < A.shape[1] + 1:
            continue
        sel = s0
        for _ in range(6):
            coef = np.linalg.lstsq(A[sel], y[sel], rcond=None)[0]
            res = np.einsum("ij,ij->i", y - A @ coef, y - A @ coef)
            order = np.argsort(res)
            new = np.zeros(len(y), bool)
            new[order[:h]] = True
            if np.array_equal(new, sel):
                break
            sel = new
        cost = float(np.sort(res)[:h].sum())
        if cost < best_cost:
            best, best_cost = coef, cost
    assert best is not None
    return np.asarray(best, np.float64)


def _neighbours(
    ts: FloatArray, fin: NDArray[np.bool_], half_window_s: float
) -> Iterator[tuple[int, NDArray[np.intp]]]:
    """For each frame k with a value (``fin``), the other frames with one within the window.

    Args:
        ts: (N,) float64 seconds, increasing.
        fin: (N,) bool, the frames with a value.
        half_window_s: seconds on each side of ``ts[k]``.

    Yields:
        (k, idx): idx (M,) increasing indices, k left out.
    """
    lo = np.searchsorted(ts, ts - half_window_s, "left")
    hi = np.searchsorted(ts, ts + half_window_s, "right")
    for k in np.flatnonzero(fin):
        idx = np.arange(lo[k], hi[k])
        yield int(k), idx[(idx != k) & fin[idx]]


def _local_poly_lts(
    ts: FloatArray, y: FloatArray, k: int, idx: NDArray[np.intp], degree: int, h: int
) -> FloatArray:
    """(degree + 1, D) coefficients of a polynomial in ``t - ts[k]`` fitted to ``y[idx]`` by
    :func:`_lts_fit` (the best ``h`` of them), started from the left half, the right half, all
    of them and the two outer thirds; coef[0] is the fit's value at ``ts[k]``."""
    x = ts[idx] - ts[k]
    A = np.stack([x**j for j in range(degree + 1)], axis=1)
    m = len(idx)
    third = m // 3
    pos = np.arange(m)
    starts = [idx < k, idx > k, np.ones(m, bool), (pos < third) | (pos >= m - third)]
    return _lts_fit(A, y[idx], h, starts)


def robust_track_fit(
    timestamps_ns: ArrayLike,
    T_vicon_tip: ArrayLike,
    *,
    half_window_s: float = 0.4,
    keep: float = 0.6,
    degree: int = 3,
) -> TrackFit:
    """Each labelled tip against a robust fit of the frames on both sides of it.

    For frame k, the tips of the frames within ``half_window_s`` on both sides (k left out) are
    fitted with a polynomial of ``degree`` in time by least trimmed squares (the best
    ``keep`` share of them; started from the left half, the right half, all of them and the two
    outer thirds), so a glitch of up to ``1 - keep`` of the window (a 0.3 s marker swap in a
    0.8 s window) neither drags the fit nor makes its good neighbours look wrong.

    Args:
        timestamps_ns: (N,) int64 increasing, camera clock.
        T_vicon_tip: (N, 4, 4) float64 labelled tip poses in the Vicon frame (NaN rows: none).

    Returns:
        :class:`TrackFit`; NaN where the frame has no pose, fewer than 3 neighbours on a side
        or fewer than ``degree + 4`` in all.
    """
    t = np.asarray(timestamps_ns, np.int64)
    p = np.asarray(T_vicon_tip, np.float64).reshape(-1, 4, 4)[:, :3, 3]
    n = len(t)
    out = np.full(n, np.nan)
    acc = np.full((n, 3), np.nan)
    fin = np.asarray(np.isfinite(p).all(1), dtype=bool)
    ts = (t - (t[0] if n else 0)).astype(np.float64) * 1e-9
    for k, idx in _neighbours(ts, fin, half_window_s):
        if len(idx) < degree + 4 or (idx < k).sum() < 3 or (idx > k).sum() < 3:
            continue
        h = max(int(np.ceil(keep * len(idx))), degree + 2)
        coef = _local_poly_lts(ts, p, k, idx, degree, h)
        out[k] = float(np.linalg.norm(p[k] - coef[0])) * 1000.0
        acc[k] = 2.0 * coef[2]
    return TrackFit(out, acc)


def temporal_residual_mm(timestamps_ns: ArrayLike, T_vicon_tip: ArrayLike) -> FloatArray:
    """(N,) float64 mm: :func:`robust_track_fit`'s residual of each labelled tip."""
    return robust_track_fit(timestamps_ns, T_vicon_tip).residual_mm


def stereo_sigmas_m(
    tip_cam0_m: ArrayLike,
    *,
    focal_px: float,
    baseline_m: float,
    sigma_px: float,
) -> tuple[FloatArray, FloatArray]:
    """Per-frame standard deviations of a stereo tip along and across cam0's viewing ray.

    A tip triangulated from two pixel measurements with error ``sigma_px`` each has a lateral
    error ``r sigma_px / f`` and a range error ``r² sqrt(2) sigma_px / (f b)`` (disparity error of
    two independent pixels): depth is the weak axis, and more so far away.

    Args:
        tip_cam0_m: (N, 3) float64 predicted tips in cam0, metres.
        focal_px: the cameras' focal length, pixels (of the image ``sigma_px`` is measured in).
        baseline_m: the rig's baseline, metres.
        sigma_px: the model's tip pixel error (one standard deviation).

    Returns:
        (sigma_along_m (N,), sigma_across_m (N,)) float64 metres; NaN rows stay NaN.
    """
    r = np.linalg.norm(np.asarray(tip_cam0_m, np.float64).reshape(-1, 3), axis=1)
    across = r * sigma_px / focal_px
    along = r * r * np.sqrt(2.0) * sigma_px / (focal_px * baseline_m)
    return along, across


def model_disagreement(
    tip_label_m: ArrayLike,
    tip_pred_m: ArrayLike,
    sigma_along_m: ArrayLike,
    sigma_across_m: ArrayLike,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The prediction's distance from the label in units of the model's own uncertainty.

    Args:
        tip_label_m: (N, 3) float64 labelled tips in cam0, metres.
        tip_pred_m: (N, 3) float64 predicted tips in cam0, metres (NaN rows: no prediction).
        sigma_along_m, sigma_across_m: (N,) float64 the model's standard deviation along the
            viewing ray through the predicted tip and across it (per axis), metres.

    Returns:
        (mahalanobis (N,), along_mm (N,), across_mm (N,)): ``sqrt((d_along/s_along)² +
        |d_across|²/s_across²)`` (unitless), and the two parts of the disagreement in mm
        (along signed: positive when the label is farther than the prediction). NaN rows where
        there is no prediction.
    """
    a = np.asarray(tip_label_m, np.float64).reshape(-1, 3)
    b = np.asarray(tip_pred_m, np.float64).reshape(-1, 3)
    d = a - b
    ray = b / np.linalg.norm(b, axis=1, keepdims=True)
    along = np.einsum("ni,ni->n", d, ray)
    across = np.linalg.norm(d - along[:, None] * ray, axis=1)
    sa = np.asarray(sigma_along_m, np.float64).reshape(-1)
    sc = np.asarray(sigma_across_m, np.float64).reshape(-1)
    maha = np.sqrt((along / sa) ** 2 + (across / sc) ** 2)
    return maha, along * 1000.0, across * 1000.0


def _gyro_orientation(imu: ImuSeries, gyro_bias_rad_s: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """(M, 3, 3) the integrated gyro's orientation at each sample (the first is identity), and
    the bias-free rates (M, 3)."""
    from inspector.geometry.transforms import R_from_rotvec

    w = imu.gyro_rad_s - np.asarray(gyro_bias_rad_s, np.float64)[None]
    dt = np.diff(imu.t_ns).astype(np.float64) * 1e-9
    steps = R_from_rotvec(w[:-1] * dt[:, None]).reshape(-1, 3, 3)
    R_imu = np.empty((len(imu.t_ns), 3, 3))
    R_imu[0] = np.eye(3)
    for i in range(len(steps)):
        R_imu[i + 1] = R_imu[i] @ steps[i]
    return R_imu, w


def _at_frames(
    imu: ImuSeries, R_imu: FloatArray, t: NDArray[np.int64], gyro_bias_rad_s: ArrayLike
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """R_imu at the frame times (the sample before, advanced by its rate), and which frames the
    IMU covers."""
    from inspector.geometry.transforms import R_from_rotvec

    ti = imu.t_ns
    w = imu.gyro_rad_s - np.asarray(gyro_bias_rad_s, np.float64)[None]
    k_idx = np.clip(np.searchsorted(ti, t, "right") - 1, 0, len(ti) - 1)
    rem = (t - ti[k_idx]).astype(np.float64) * 1e-9
    covered = (t >= ti[0]) & (t <= ti[-1]) & (rem <= 0.05)
    R_f = R_imu[k_idx] @ R_from_rotvec(w[k_idx] * rem[:, None]).reshape(-1, 3, 3)
    return R_f, covered


def imu_position_mm(
    timestamps_ns: ArrayLike,
    T_vicon_tip: ArrayLike,
    imu: ImuSeries,
    *,
    gyro_bias_rad_s: ArrayLike = (0.0, 0.0, 0.0),
    accel_bias_m_s2: ArrayLike = (0.0, 0.0, 0.0),
    half_window_s: float = 1.0,
    keep: float = 0.6,
) -> FloatArray:
    """(N,) each labelled tip's distance from where the accelerometer says it should be, mm.

    The accelerometer (bias removed) is turned into the Vicon frame with the gyro's orientation
    aligned to the track by the medoid of ``A_k = R_k R_imu(t_k)^T`` (the alignment most frames
    agree on), gravity added back, and integrated twice into ``D(t)``. A track the IMU agrees
    with has ``p_k - D(t_k)`` linear in time (initial position and velocity); for frame k that
    line is fitted by least trimmed squares to the frames within ``half_window_s`` on both sides
    (k left out, the best ``keep`` share), and the value is frame k's distance from it. A label
    offset by a glitch, or by a re-initialisation error decaying over many frames, stands out by
    the size of its offset, on fast motion too (no polynomial has to follow the hand).
    """
    t = np.asarray(timestamps_ns, np.int64)
    T = np.asarray(T_vicon_tip, np.float64).reshape(-1, 4, 4)
    n = len(t)
    out = np.full(n, np.nan)
    ti = imu.t_ns
    if n < 8 or len(ti) < 2:
        return out
    R_imu, _ = _gyro_orientation(imu, gyro_bias_rad_s)
    R_f, covered = _at_frames(imu, R_imu, t, gyro_bias_rad_s)
    fin = np.isfinite(T).all(axis=(1, 2)) & covered
    if fin.sum() < 8:
        return out
    A = np.einsum("nij,nkj->nik", T[:, :3, :3], R_f)[fin]
    tr = np.einsum("aij,bij->ab", A, A)
    ang = np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0))
    A0 = A[int(np.argmin(np.median(ang, axis=1)))]
    f = imu.accel_m_s2 - np.asarray(accel_bias_m_s2, np.float64)[None]
    a = np.einsum("ij,njk,nk->ni", A0, R_imu, f) + GRAVITY_VICON_M_S2
    dt = np.diff(ti).astype(np.float64) * 1e-9
    v = np.vstack([np.zeros((1, 3)), np.cumsum(0.5 * (a[1:] + a[:-1]) * dt[:, None], axis=0)])
    D = np.vstack([np.zeros((1, 3)), np.cumsum(0.5 * (v[1:] + v[:-1]) * dt[:, None], axis=0)])
    ts_i = (ti - ti[0]).astype(np.float64) * 1e-9
    ts = (t - ti[0]).astype(np.float64) * 1e-9
    Df = np.stack([np.interp(ts, ts_i, D[:, c]) for c in range(3)], axis=1)
    P = T[:, :3, 3] - Df
    for k, idx in _neighbours(ts, fin, half_window_s):
        if len(idx) < 8 or (idx < k).sum() < 2 or (idx > k).sum() < 2:
            continue
        coef = _local_poly_lts(ts, P, k, idx, 2, max(int(np.ceil(keep * len(idx))), 4))
        out[k] = float(np.linalg.norm(P[k] - coef[0])) * 1000.0
    return out

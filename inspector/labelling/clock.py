"""Vicon ↔ camera clock alignment from angular velocity (offset and linear drift).

The headset's rotation is seen twice: by Vicon (``T_vicon_headset`` at 500 Hz, Vicon clock) and
by the headset's own gyroscope (``/imu/headset``, camera clock). Cam0 and the IMU are rigid on the
headset, so the *magnitude* of the angular velocity is the same signal in both streams whatever
the hand-eye rotation; only time differs. The model is

    vicon_ns = camera_ns + offset_ns + drift_ppm * 1e-6 * (camera_ns - ref_ns)

Estimation:

1. Vicon rotation rate by finite differences over a ``baseline_s`` (20 ms) baseline, which keeps
   marker noise from dominating (0.05 deg of noise over 2 ms would read as 0.4 rad/s); the gyro
   magnitude is box-filtered over the same baseline so both signals see the same low-pass.
2. Coarse offset: the Pearson correlation of the two magnitudes on a 2 ms lag grid within
   ``±max_offset_ms`` (signals on a 1 kHz grid).
3. Sub-sample refinement: the Pearson correlation between the gyro samples and the Vicon signal
   evaluated (linear interpolation) at ``t + tau`` is searched on a 0.1 ms grid around the coarse
   peak and refined by a parabola through the best three points.
4. Drift: the refinement is repeated in windows of ``window_s`` seconds with enough motion; a line
   fitted to (window centre, window offset), with outlier windows removed, gives offset and drift,
   then both are refined jointly on the whole capture (Nelder-Mead on the correlation). When the
   slope is not significant (under twice its standard error, e.g. a capture of a few seconds),
   the drift is taken as 0 and the single offset holds at the capture's centre.

Robustness: Vicon samples in the 0.7 s after each dropout (re-initialisation, wrong poses) are
left out, and so are rates beyond 1.5x the gyroscope's largest plus 1 rad/s (a marker swap's
pose jump). When the headset alone correlates below ``POOL_BELOW_CORRELATION`` (0.99; a still
head, e.g. wrist twists) and the controller's gyroscope and Vicon poses are given, both pairs are
pooled into one correlation and the estimate with the higher peak is kept (``channels`` in the
summary says which).

Clock error budget: at a head rate of 1 rad/s an offset error of 1 ms moves cam0 by 1 mrad
(≈0.06 deg), i.e. ≈0.5 mm at 0.5 m; the target is an offset error under 1 ms.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from inspector.errors import CalibrationError
from inspector.geometry.transforms import rotvec_from_R

from .correlate import Aligner, Joint, box, grid_signal, kabsch

__all__ = [
    "ClockEstimate",
    "ClockModel",
    "estimate_clock",
    "gyro_speed",
    "vicon_rates",
    "vicon_speed",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Vicon samples left out after each dropout (re-initialisation), ns.
REINIT_MASK_NS = 700_000_000
#: Below this peak correlation of the headset alone, the controller's gyroscope is pooled in.
POOL_BELOW_CORRELATION = 0.99


@dataclass(frozen=True)
class ClockModel:
    """Affine map from the camera clock to the Vicon clock.

    Attributes:
        offset_ns: Vicon minus camera time at ``ref_ns``, ns (float: sub-ns is kept for fits).
        drift_ppm: rate difference, parts per million (Vicon runs fast when positive).
        ref_ns: camera-clock time at which ``offset_ns`` holds, ns.
    """

    offset_ns: float = 0.0
    drift_ppm: float = 0.0
    ref_ns: int = 0

    def vicon_from_camera(self, camera_ns: ArrayLike) -> IntArray:
        """(...,) int camera-clock times to int64 Vicon-clock times, ns (rounded)."""
        t = np.asarray(camera_ns, dtype=np.int64)
        corr = self.offset_ns + self.drift_ppm * 1e-6 * (t - self.ref_ns).astype(np.float64)
        return t + np.rint(corr).astype(np.int64)

    def camera_from_vicon(self, vicon_ns: ArrayLike) -> IntArray:
        """Inverse of ``vicon_from_camera`` (exact to rounding), ns."""
        v = np.asarray(vicon_ns, dtype=np.int64)
        k = self.drift_ppm * 1e-6
        dt = (v - self.ref_ns).astype(np.float64) - self.offset_ns
        return self.ref_ns + np.rint(dt / (1.0 + k)).astype(np.int64)

    def to_dict(self) -> dict[str, float | int]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> ClockModel:
        return cls(float(d["offset_ns"]), float(d["drift_ppm"]), int(d["ref_ns"]))


@dataclass
class ClockEstimate:
    """Outcome of ``estimate_clock``.

    Attributes:
        model: the fitted clock model.
        R_cam0_headset: (3, 3) rotation from the headset's body frame to the gyroscope's frame
            (cam0) found by aligning the angular velocities: a cross-check of the hand-eye
            rotation that needs no target.
        global_offset_ns: single-offset estimate over the whole capture, ns.
        peak_correlation: Pearson correlation at the global offset (1 = identical signals).
        window_center_ns: (K,) camera-clock centres of the windows used for the drift fit.
        window_offset_ns: (K,) offsets found in those windows, ns.
        window_inlier: (K,) bool, windows kept by the line fit.
    """

    model: ClockModel
    R_cam0_headset: FloatArray
    global_offset_ns: float
    peak_correlation: float
    window_center_ns: IntArray
    window_offset_ns: FloatArray
    window_inlier: NDArray[np.bool_]
    channels: str = "headset"

    def summary(self) -> dict:
        return {
            "channels": self.channels,
            **self.model.to_dict(),
            "global_offset_ns": self.global_offset_ns,
            "peak_correlation": self.peak_correlation,
            "windows": int(self.window_center_ns.size),
            "windows_inlier": int(self.window_inlier.sum()),
        }


def vicon_rates(
    t_ns: IntArray, R: FloatArray, *, baseline_s: float = 0.02
) -> tuple[IntArray, FloatArray]:
    """Body-frame angular velocity of a Vicon rotation stream over a fixed baseline.

    Args:
        t_ns: (N,) int64 ascending sample times, ns (gaps allowed).
        R: (N, 3, 3) rotations ``R_vicon_body``.
        baseline_s: time between the two samples differenced, seconds.

    Returns:
        ((M,) int64 midpoints, (M, 3) float64 rad/s in the body frame); pairs spanning a gap are
        left out.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    if t.size < 3:
        return np.zeros(0, np.int64), np.zeros((0, 3))
    period = float(np.median(np.diff(t)))
    k = max(1, int(round(baseline_s * 1e9 / period)))
    if t.size <= k:
        return np.zeros(0, np.int64), np.zeros((0, 3))
    span = t[k:] - t[:-k]
    ok = span <= 1.5 * k * period
    dR = np.swapaxes(R[:-k][ok], -1, -2) @ R[k:][ok]
    w = rotvec_from_R(dR) / (span[ok] * 1e-9)[:, None]
    # Consecutive differences have independent endpoint noise; a second box over the baseline
    # smooths it (``estimate_clock`` filters the gyroscope with the same two boxes).
    w = np.stack([box(w[:, j], k | 1) for j in range(3)], axis=1)
    return t[:-k][ok] + span[ok] // 2, w


def vicon_speed(
    t_ns: IntArray, R: FloatArray, *, baseline_s: float = 0.02
) -> tuple[IntArray, FloatArray]:
    """(M,) midpoints and (M,) angular speed |omega|, rad/s (see ``vicon_rates``)."""
    t, w = vicon_rates(t_ns, R, baseline_s=baseline_s)
    return t, np.linalg.norm(w, axis=1)


def gyro_speed(t_ns: IntArray, gyro: FloatArray) -> tuple[IntArray, FloatArray]:
    """(N,) int64 times and (N,) |gyro| rad/s from (N, 3) gyroscope samples."""
    return np.asarray(t_ns, dtype=np.int64), np.linalg.norm(np.asarray(gyro, np.float64), axis=1)


def _pair(
    grid: IntArray,
    t_vicon_ns: IntArray,
    R_vicon_body: FloatArray,
    t_imu_ns: IntArray,
    gyro_rad_s: FloatArray,
    *,
    baseline_s: float,
    grid_hz: float,
) -> tuple[Aligner, Aligner] | None:
    """(speed aligner, vector aligner) of one Vicon subject and its gyroscope, or None when too
    few samples overlap."""
    t_raw = np.asarray(t_vicon_ns, dtype=np.int64)
    R_raw = np.asarray(R_vicon_body, dtype=np.float64)
    if t_raw.size > 2:
        # After a dropout Vicon re-initialises for about 0.6 s with wrong poses (the cleaning
        # rule "reinit"): leave those samples out; the gap they leave is masked.
        period = float(np.median(np.diff(t_raw)))
        resume = t_raw[1:][np.diff(t_raw) > 2.5 * period]
        bad = np.zeros(t_raw.size, dtype=bool)
        for r in resume:
            bad |= (t_raw >= r) & (t_raw < r + REINIT_MASK_NS)
        t_raw, R_raw = t_raw[~bad], R_raw[~bad]
    tv, v3 = vicon_rates(t_raw, R_raw, baseline_s=baseline_s)
    ti = np.asarray(t_imu_ns, dtype=np.int64)
    gyro = np.asarray(gyro_rad_s, dtype=np.float64).reshape(-1, 3)
    if tv.size < 100 or ti.size < 100:
        return None
    # A Vicon glitch (a marker swap jumps the pose by tens of degrees) reads as a rotation rate
    # far beyond anything the gyroscope saw; such samples would dominate every correlation, so
    # they are dropped (the gap they leave is masked like a dropout).
    bound = 1.5 * float(np.percentile(np.linalg.norm(gyro, axis=1), 99.9)) + 1.0
    keep = np.linalg.norm(v3, axis=1) <= bound
    tv, v3 = tv[keep], v3[keep]
    if tv.size < 100:
        return None
    imu_period = float(np.median(np.diff(ti)))
    # An odd width keeps the box centred on each grid time (an even one shifts by half a step).
    n_box = 2 * int(round(baseline_s * grid_hz / 2)) + 1
    g3 = np.empty((grid.size, 3))
    g_ok = np.ones(grid.size, dtype=bool)
    for j in range(3):
        gj, ok = grid_signal(ti, gyro[:, j], grid, max_gap_ns=int(5 * imu_period))
        g3[:, j] = box(box(gj, n_box), n_box)
        g_ok &= ok
    vicon_gap = int(max(3 * float(np.median(np.diff(tv))), 0.01e9))
    speed = Aligner(
        grid, np.linalg.norm(g3, axis=1), g_ok, tv, np.linalg.norm(v3, axis=1), vicon_gap
    )
    return speed, Aligner(grid, g3, g_ok.copy(), tv, v3, vicon_gap)


def estimate_clock(
    t_vicon_ns: IntArray,
    R_vicon_headset: FloatArray,
    t_imu_ns: IntArray,
    gyro_rad_s: FloatArray,
    *,
    controller: tuple[IntArray, FloatArray, IntArray, FloatArray] | None = None,
    max_offset_ms: float = 250.0,
    window_s: float | None = None,
    baseline_s: float = 0.02,
    grid_hz: float = 1000.0,
    source: str = "capture",
) -> ClockEstimate:
    """Estimates the camera → Vicon clock model from the headset's rotation rate.

    Args:
        t_vicon_ns: (N,) int64 Vicon-clock times of ``/vicon/headset``, ascending.
        R_vicon_headset: (N, 3, 3) headset rotations.
        t_imu_ns: (M,) int64 camera-clock times of ``/imu/headset``, ascending.
        gyro_rad_s: (M, 3) gyroscope, rad/s (any frame rigid on the headset).
        controller: optional ``(t_vicon_ns, R_vicon_cb, t_imu_ns, gyro_rad_s)`` of the
            controller (``/vicon/controller`` and ``/imu/controller``): a second, pooled
            channel that carries the motion when the head is still (e.g. wrist twists).
        max_offset_ms: search range of the offset, ms.
        window_s: window length of the drift fit, seconds; default a fifth of the capture,
            clipped to [4, 10] s.
        baseline_s: finite-difference baseline, seconds.
        grid_hz: rate of the common grid, Hz.
        source: file name for error messages.

    Raises:
        CalibrationError: too little data or motion to correlate.
    """
    ti = np.asarray(t_imu_ns, dtype=np.int64)
    if ti.size < 100:
        raise CalibrationError(
            f"clock alignment needs at least 100 headset IMU samples, found {ti.size}",
            path=source,
            topic="/imu/headset",
        )
    step = int(round(1e9 / grid_hz))
    grid = np.arange(ti[0], ti[-1], step, dtype=np.int64)
    streams = [("headset", t_vicon_ns, R_vicon_headset, ti, gyro_rad_s)]
    if controller is not None:
        streams.append(("controller", *controller))

    def build(names: tuple[str, ...]) -> tuple[list[Aligner], list[Aligner]]:
        speeds: list[Aligner] = []
        vectors: list[Aligner] = []
        for name, tv_in, R_in, ti_in, gyro_in in streams:
            if name not in names:
                continue
            pair = _pair(grid, tv_in, R_in, ti_in, gyro_in, baseline_s=baseline_s, grid_hz=grid_hz)
            if pair is None:
                if name == "headset":
                    raise CalibrationError(
                        "clock alignment needs at least 100 headset Vicon rate samples "
                        "overlapping the IMU",
                        path=source,
                        topic="/vicon/headset",
                    )
                continue
            speeds.append(pair[0])
            vectors.append(pair[1])
        return speeds, vectors

    speeds, vectors = build(("headset",))
    still = np.std(speeds[0].g[speeds[0].g_ok, 0]) < 1e-3
    est = None
    if not still:
        est = _solve(
            grid, ti, speeds, vectors, max_offset_ms=max_offset_ms, window_s=window_s, source=source
        )
        est.channels = "headset"
    # The controller's gyroscope joins when the head alone correlates poorly (a still head, e.g.
    # wrist twists): the estimate with the higher peak correlation is kept.
    if controller is not None and (est is None or est.peak_correlation < POOL_BELOW_CORRELATION):
        speeds2, vectors2 = build(("headset", "controller"))
        if len(speeds2) > 1 and any(np.std(sp.g[sp.g_ok, 0]) >= 1e-3 for sp in speeds2):
            est2 = _solve(
                grid,
                ti,
                speeds2,
                vectors2,
                max_offset_ms=max_offset_ms,
                window_s=window_s,
                source=source,
            )
            est2.channels = "headset+controller"
            if est is None or est2.peak_correlation > est.peak_correlation:
                est = est2
    if est is None:
        raise CalibrationError(
            "clock alignment needs rotation; the headset gyroscope is still"
            + (" and so is the controller's" if controller is not None else ""),
            path=source,
            topic="/imu/headset",
        )
    return est


def _solve(
    grid: IntArray,
    ti: IntArray,
    speeds: list[Aligner],
    vectors: list[Aligner],
    *,
    max_offset_ms: float,
    window_s: float | None,
    source: str,
) -> ClockEstimate:
    """Coarse search, vector refinement, windows and the drift fit over the given pairs."""
    speed = Joint(speeds)

    # Coarse: speeds (independent of the unknown rotation between the two frames) on a 2 ms lag
    # grid over the whole range, on every 8th grid point; a direct Pearson score per lag (an FFT
    # cross-correlation cannot normalise each lag by the variance of the overlapped part).
    sub = np.zeros(grid.size, dtype=bool)
    sub[::8] = True
    lags = np.arange(-max_offset_ms * 1e6, max_offset_ms * 1e6 + 1, 2e6)
    coarse = np.array([speed.score(float(t), sub) for t in lags])
    if not np.any(np.isfinite(coarse)):
        raise CalibrationError(
            "clock alignment failed: Vicon and IMU headset streams do not overlap in time",
            path=source,
        )
    tau_coarse = float(lags[int(np.nanargmax(coarse))])
    everything = np.ones(grid.size, dtype=bool)
    tau_s, _ = speed.refine(tau_coarse, 3e6, everything)
    # Vicon glitches (a marker swap, a re-initialisation) read as rotation-rate spikes that the
    # gyroscope never saw: leave out the grid times where the two speeds disagree grossly.
    for sp, vec in zip(speeds, vectors, strict=True):
        y, ok = sp.sample(tau_s, everything)
        r = np.abs(y[:, 0] - sp.g[:, 0])
        thr = 5.0 * 1.4826 * float(np.median(r[ok])) + 0.2 if ok.any() else np.inf
        vec.restrict(r <= thr)

    # Fine: angular velocity vectors. The rotation from each Vicon body frame to its gyro's
    # frame (Kabsch on the paired vectors) makes the comparison linear in the noise, where the
    # speeds' |omega + noise| is biased upwards at low rates and pulls the peak on slow motion.
    align = Joint(vectors)
    tau_g, peak = tau_s, float("nan")
    for _ in range(2):
        for vec in vectors:
            y, ok = vec.sample(tau_g, everything)
            if ok.sum() >= 3:
                vec.R = kabsch(vec.g[ok], y[ok] if vec.R is None else y[ok] @ vec.R)
        tau_g, peak = align.refine(tau_g, 3e6, everything)
    if not np.isfinite(tau_g):
        raise CalibrationError(
            "clock alignment failed: Vicon and IMU headset streams do not overlap in time",
            path=source,
        )
    R = vectors[0].R if vectors[0].R is not None else np.eye(3)

    # Drift: windows with motion.
    centers, offsets = [], []
    if window_s is None:
        window_s = float(np.clip((grid[-1] - grid[0]) * 1e-9 / 5.0, 4.0, 10.0))
    win = int(window_s * 1e9)
    for start in range(int(grid[0]), int(grid[-1]) - win // 2, win):
        sel = (grid >= start) & (grid < start + win)
        moving = [
            np.std(sp.g[sel & sp.g_ok, 0]) >= 0.05
            for sp in speeds
            if (sel & sp.g_ok).sum() >= 0.5 * sel.sum()
        ]
        if not any(moving):
            continue
        tau_w, peak_w = align.refine(tau_g, 5e6, sel)
        if np.isfinite(tau_w) and peak_w > 0.5:
            centers.append(int(np.mean(grid[sel])))
            offsets.append(tau_w)
    centers_a = np.asarray(centers, dtype=np.int64)
    offsets_a = np.asarray(offsets, dtype=np.float64)
    inlier = np.ones(centers_a.size, dtype=bool)
    ref = int((ti[0] + ti[-1]) // 2)
    significant = False
    if centers_a.size >= 3:
        x = (centers_a - ref).astype(np.float64) * 1e-9
        for _ in range(3):
            A = np.stack([np.ones(inlier.sum()), x[inlier]], axis=1)
            coef, *_ = np.linalg.lstsq(A, offsets_a[inlier], rcond=None)
            res = np.abs(offsets_a - (coef[0] + coef[1] * x))
            thr = max(3 * 1.4826 * float(np.median(res[inlier])), 200_000.0)
            new = res <= thr
            if new.sum() < 3 or np.array_equal(new, inlier):
                break
            inlier = new
        offset, drift_ppm = float(coef[0]), float(coef[1]) * 1e-3  # ns/s -> ppm
        xi = x[inlier]
        dof = max(int(inlier.sum()) - 2, 1)
        resid = offsets_a[inlier] - (coef[0] + coef[1] * xi)
        se_slope = np.sqrt(np.sum(resid**2) / dof / max(np.sum((xi - xi.mean()) ** 2), 1e-12))
        significant = abs(coef[1]) > 2.0 * se_slope
    if centers_a.size >= 3 and significant:
        # Joint refinement of (offset, drift) on the whole capture, from the line fit: every
        # sample then informs both parameters, not only the windows' centres.
        def cost(p: FloatArray) -> float:
            r = align.score(
                offset + p[0] * 1e5, everything, drift=(drift_ppm + p[1]) * 1e-6, ref_ns=ref
            )
            return 1.0 - r if np.isfinite(r) else 2.0

        # Imported here: scipy.optimize takes seconds to import, and every view imports this
        # package (for the hand cube) without ever estimating a clock.
        from scipy.optimize import minimize

        opt = minimize(
            cost,
            np.zeros(2),
            method="Nelder-Mead",
            options={
                "xatol": 1e-3,
                "fatol": 1e-9,
                "maxfev": 80,
                "initial_simplex": [[0, 0], [2, 0], [0, 5]],
            },
        )
        if opt.fun <= cost(np.zeros(2)):
            offset += float(opt.x[0]) * 1e5
            drift_ppm += float(opt.x[1])
    else:
        # Too short or too little motion to see the drift: a single offset, valid at the centre.
        offset, drift_ppm = tau_g, 0.0
    return ClockEstimate(
        model=ClockModel(offset_ns=offset, drift_ppm=drift_ppm, ref_ns=ref),
        R_cam0_headset=R,
        global_offset_ns=tau_g,
        peak_correlation=peak,
        window_center_ns=centers_a,
        window_offset_ns=offsets_a,
        window_inlier=inlier,
    )

"""Motion models: how the state moves from one camera frame to the next.

``ImuMotion`` integrates both IMUs between two frame times. The tip is tracked **relative to the
moving camera**, so no world frame (and no headset pose from the Vicon, which does not exist at
inference time) is needed. With ``omega_t, f_t`` the controller's gyro and specific force (tip
frame), ``omega_c, f_c`` the headset's (cam0 frame), ``R = R_cam0_tip``, ``p`` the tip in cam0
and ``v`` its velocity relative to cam0 (inertial derivative, cam0 axes)::

    dR/dt = -[omega_c]x R + R [omega_t]x
    dp/dt = v - omega_c x p
    dv/dt = -omega_c x v + R f_t - f_c

Gravity cancels in ``R f_t - f_c`` (both accelerometers feel it), which is also what ties the
orientation to the positions: a wrong ``R`` turns the controller's share of gravity into a
spurious acceleration that the detections' positions over time contradict. Samples are
linearly interpolated at the middle of each sub-interval between controller samples, and the
interval is integrated in cam0's frame at its start (rotations exactly, translation with the
accelerations at each sub-interval's middle), then moved into cam0's frame at its end.

The error-state transition ``Phi`` and noise ``Q`` are first order in the interval (33 ms at
30 fps), with the IMUs' white noise as densities (``noise**2 * sample period``), the biases as
random walks and a small white acceleration and rate (``motion_accel``, ``motion_gyro``) for
what the model leaves out.

``ConstantVelocityMotion`` is the fallback without IMU: ``p += v dt``, orientation held, white
acceleration ``cv_accel`` and rate ``cv_gyro``.

Both carry the detector's persistent error ``e`` (``state``) as a first-order Gauss-Markov
process: ``e' = a e + w`` with ``a = exp(-dt / corr_tau_s)`` and ``w`` of covariance
``(1 - a²) Sigma_e``, ``Sigma_e`` the stationary covariance in the ray frame (``corr_lateral_rad``
across, ``corr_along_m`` along). SSD-AF's depth errors are strongly correlated from frame to
frame (bench/RESULTS.md, ``bench/track.py --errors``: autocorrelation 0.7 along the ray at one
frame, 0.5 at three, gone after about ten): without this state a filter takes a slowly drifting
error for motion.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .inputs import ImuSeries
from .measurement import ray_covariance
from .params import TrackerParams
from .so3 import exp_so3, exp_so3_batch, hat, orthonormalize
from .state import DIM, SL_BAC, SL_BAT, SL_BGC, SL_BGT, SL_E, SL_P, SL_THETA, SL_V, NominalState

__all__ = [
    "MOTION_CV",
    "MOTION_IMU",
    "ConstantVelocityMotion",
    "ImuMotion",
    "Preintegrated",
    "Propagation",
]

FloatArray = NDArray[np.float64]

MOTION_IMU = "imu"
MOTION_CV = "constant_velocity"

_I3 = np.eye(3)


class Propagation(NamedTuple):
    """The state after one interval and the error state's linear model over it.

    Attributes:
        x: the propagated nominal state.
        Phi: (21, 21) float64 error-state transition.
        Q: (21, 21) float64 process noise covariance.
        model: ``imu`` or ``constant_velocity`` (the model that drove this interval).
    """

    x: NominalState
    Phi: FloatArray
    Q: FloatArray
    model: str


class _ErrorProcess:
    """The Gauss-Markov process of the detector's persistent error (module docstring)."""

    def __init__(self, params: TrackerParams) -> None:
        self.tau = params.corr_tau_s
        self.lat = params.corr_lateral_rad
        self.along = params.corr_along_m

    def apply(self, x1: NominalState, T: float, Phi: FloatArray, Q: FloatArray) -> NominalState:
        """Moves ``e`` over ``T`` seconds and fills its blocks of ``Phi`` and ``Q``."""
        a = float(np.exp(-T / self.tau)) if self.tau > 0 else 0.0
        Phi[SL_E, SL_E] = a * _I3
        rng = float(np.sqrt(x1.p @ x1.p))
        Q[SL_E, SL_E] = (1.0 - a * a) * ray_covariance(x1.p, self.lat * rng, self.along)
        return x1.replace(e=a * x1.e)


class ConstantVelocityMotion:
    """Constant relative velocity, orientation held (no IMU).

    Args:
        params: ``cv_accel``, ``cv_gyro``.
    """

    name = MOTION_CV

    def __init__(self, params: TrackerParams) -> None:
        self.qa = params.cv_accel**2
        self.qg = params.cv_gyro**2
        self.error = _ErrorProcess(params)

    def propagate(self, x: NominalState, t0_ns: int, t1_ns: int) -> Propagation:
        T = (int(t1_ns) - int(t0_ns)) * 1e-9
        Phi = np.eye(DIM)
        Phi[SL_P, SL_V] = T * _I3
        Q = np.zeros((DIM, DIM))
        Q[SL_THETA, SL_THETA] = self.qg * T * _I3
        Q[SL_P, SL_P] = self.qa * T**3 / 3.0 * _I3
        Q[SL_P, SL_V] = Q[SL_V, SL_P] = self.qa * T**2 / 2.0 * _I3
        Q[SL_V, SL_V] = self.qa * T * _I3
        x1 = self.error.apply(x.replace(p=x.p + x.v * T), T, Phi, Q)
        return Propagation(x1, Phi, Q, MOTION_CV)


class _Signal:
    """The IMUs' samples for interpolation (seconds from a reference time).

    Both IMUs in one table when they share their sample times (the usual case: one
    interpolation per interval), otherwise one table each.
    """

    def __init__(self, imu: ImuSeries, t_ref_ns: int) -> None:
        self.t = (np.asarray(imu.t_ns, np.int64) - t_ref_ns) * 1e-9
        self.values = np.concatenate([imu.gyro_rad_s, imu.accel_m_s2], axis=1)  # (N, 6)
        self.period = imu.period_s

    def at(self, s: FloatArray, max_gap: float) -> FloatArray | None:
        """(n, k) the samples linearly interpolated at times ``s``; None when a time is
        outside the samples or between two samples more than ``max_gap`` apart."""
        t = self.t
        k = np.searchsorted(t, s, "right")
        if k[0] < 1 or k[-1] >= len(t):
            return None
        t0, t1 = t[k - 1], t[k]
        if np.max(t1 - t0) > max_gap:
            return None
        w = ((s - t0) / (t1 - t0))[:, None]
        return (1.0 - w) * self.values[k - 1] + w * self.values[k]


class Preintegrated(NamedTuple):
    """The IMUs integrated over one interval with zero biases (``ImuMotion.preintegrate``).

    With sub-intervals ``j`` of length ``h_j`` starting ``s_j`` after ``t0``, the tip's and the
    camera's rotations at their middles relative to ``t0`` (``T_j``, ``C_j``) and the weight
    ``w_j = h_j (T - s_j - h_j / 2)`` of an acceleration held over ``j`` in the position at
    ``t1``: ``alpha_* = sum w_j X_j f_j``, ``beta_* = sum h_j X_j f_j``, ``W_* = sum w_j X_j``,
    ``H_* = sum h_j X_j`` (X = T for the tip, C for the camera).

    Attributes:
        T: interval, seconds.
        D: (3, 3) ``R_{cam(t0), cam(t1)}``; E: (3, 3) ``R_{tip(t0), tip(t1)}``.
        alpha_t, beta_t, alpha_c, beta_c: (3,) as above, m and m/s.
        W_t, H_t, W_c, H_c: (3, 3) as above (bias Jacobians).
    """

    T: float
    D: FloatArray
    E: FloatArray
    alpha_t: FloatArray
    beta_t: FloatArray
    alpha_c: FloatArray
    beta_c: FloatArray
    W_t: FloatArray
    H_t: FloatArray
    W_c: FloatArray
    H_c: FloatArray


class ImuMotion:
    """The inertial model of the module docstring, from the two IMUs.

    Args:
        imu_tip: the controller IMU (tip frame).
        imu_cam: the headset IMU (cam0 frame).
        params: IMU noise, bias walks, the extra motion noise, ``max_imu_gap_s``.

    An interval's samples are integrated once with zero biases (``preintegrate``, as an online
    tracker does while the samples arrive) and each state applies its own biases to first
    order, as in IMU preintegration (Forster et al., RSS 2015): several filters running side by
    side share one integration. An interval the IMUs do not cover (a gap longer than
    ``max_imu_gap_s``) is propagated by the constant-velocity model instead
    (``Propagation.model`` says which).
    """

    name = MOTION_IMU

    def __init__(self, imu_tip: ImuSeries, imu_cam: ImuSeries, params: TrackerParams) -> None:
        self.t_ref_ns = int(min(imu_tip.t_ns[0], imu_cam.t_ns[0]))
        same = len(imu_tip) == len(imu_cam) and np.array_equal(imu_tip.t_ns, imu_cam.t_ns)
        self.tip = _Signal(imu_tip, self.t_ref_ns)
        self.cam = None if same else _Signal(imu_cam, self.t_ref_ns)
        if same:  # one table (N, 12): tip gyro, tip accel, cam gyro, cam accel
            self.tip.values = np.concatenate(
                [self.tip.values, imu_cam.gyro_rad_s, imu_cam.accel_m_s2], axis=1
            )
        cam_period = imu_cam.period_s
        self.max_gap = float(params.max_imu_gap_s)
        g2, a2 = params.gyro_noise**2, params.accel_noise**2
        self.n_gyro_cam = g2 * cam_period
        self.q_theta = g2 * (self.tip.period + cam_period) + params.motion_gyro**2
        self.q_accel = a2 * (self.tip.period + cam_period) + params.motion_accel**2
        self.q_bg = params.gyro_bias_walk**2
        self.q_ba = params.accel_bias_walk**2
        self.cv = ConstantVelocityMotion(params)
        self.error = self.cv.error
        self._cache: tuple[tuple[int, int], Preintegrated | None] | None = None

    def _samples(self, mids: FloatArray) -> FloatArray | None:
        tip = self.tip.at(mids, self.max_gap)
        if tip is None or self.cam is None:
            return tip
        cam = self.cam.at(mids, self.max_gap)
        return None if cam is None else np.concatenate([tip, cam], axis=1)

    def preintegrate(self, t0_ns: int, t1_ns: int) -> Preintegrated | None:
        """The interval's samples integrated with zero biases, or None where the IMUs have a
        gap. The last interval is cached (filters side by side ask for the same one)."""
        key = (int(t0_ns), int(t1_ns))
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        pre = self._preintegrate(*key)
        self._cache = (key, pre)
        return pre

    def _preintegrate(self, t0_ns: int, t1_ns: int) -> Preintegrated | None:
        T = (t1_ns - t0_ns) * 1e-9
        s0 = (t0_ns - self.t_ref_ns) * 1e-9
        s1 = s0 + T
        tt = self.tip.t
        i0 = int(np.searchsorted(tt, s0, "right"))
        i1 = int(np.searchsorted(tt, s1, "left"))
        b = np.concatenate(((s0,), tt[i0:i1], (s1,)))
        h = np.diff(b)
        keep = h > 1e-12
        b0, h = b[:-1][keep], h[keep]
        imu = self._samples(b0 + 0.5 * h)
        if imu is None:
            return None
        n = len(h)
        hh = h[:, None]
        step = exp_so3_batch(np.concatenate((imu[:, 0:3] * hh, imu[:, 6:9] * hh)))
        Tc = np.empty((n + 1, 3, 3))  # R_{tip(t0), tip(s_j)}
        Cc = np.empty((n + 1, 3, 3))  # R_{cam(t0), cam(s_j)}
        Tc[0] = Cc[0] = _I3
        for j in range(n):
            Tc[j + 1] = Tc[j] @ step[j]
            Cc[j + 1] = Cc[j] @ step[n + j]
        T_mid = 0.5 * (Tc[:-1] + Tc[1:])
        C_mid = 0.5 * (Cc[:-1] + Cc[1:])
        w = h * (T - (b0 - s0) - 0.5 * h)
        wh = np.stack((w, h))  # (2, n)
        Tf = np.einsum("jab,jb->ja", T_mid, imu[:, 3:6])
        Cf = np.einsum("jab,jb->ja", C_mid, imu[:, 9:12])
        at, bt = wh @ Tf
        ac, bc = wh @ Cf
        Wt, Ht = (wh @ T_mid.reshape(n, 9)).reshape(2, 3, 3)
        Wc, Hc = (wh @ C_mid.reshape(n, 9)).reshape(2, 3, 3)
        return Preintegrated(T, Cc[n], Tc[n], at, bt, ac, bc, Wt, Ht, Wc, Hc)

    def propagate(self, x: NominalState, t0_ns: int, t1_ns: int) -> Propagation:
        T = (int(t1_ns) - int(t0_ns)) * 1e-9
        if T <= 0.0:
            return Propagation(x, np.eye(DIM), np.zeros((DIM, DIM)), MOTION_IMU)
        pre = self.preintegrate(t0_ns, t1_ns)
        if pre is None:
            return self.cv.propagate(x, t0_ns, t1_ns)
        # First-order bias corrections of the zero-bias integration.
        Dt = (pre.D @ exp_so3(-T * x.b_gyro_cam)).T
        Em = pre.E @ exp_so3(-T * x.b_gyro_tip)
        alpha_t = pre.alpha_t - pre.W_t @ x.b_accel_tip
        beta_t = pre.beta_t - pre.H_t @ x.b_accel_tip
        alpha_c = pre.alpha_c - pre.W_c @ x.b_accel_cam
        beta_c = pre.beta_c - pre.H_c @ x.b_accel_cam
        R = x.R
        Ra, Rb = R @ alpha_t, R @ beta_t
        p1 = Dt @ (x.p + x.v * T + Ra - alpha_c)
        v1 = Dt @ (x.v + Rb - beta_c)
        R1 = orthonormalize(Dt @ R @ Em)
        x1 = x.replace(R=R1, p=p1, v=v1)

        Phi = np.eye(DIM)
        Phi[SL_THETA, SL_THETA] = Dt
        Phi[SL_THETA, SL_BGT] = -T * R1
        Phi[SL_THETA, SL_BGC] = T * _I3
        Phi[SL_P, SL_THETA] = -Dt @ hat(Ra)
        Phi[SL_P, SL_P] = Dt
        Phi[SL_P, SL_V] = T * Dt
        DtR = Dt @ R
        Phi[SL_P, SL_BAT] = -DtR @ pre.W_t
        hp = hat(p1)
        Phi[SL_P, SL_BGC] = -T * hp
        Phi[SL_P, SL_BAC] = Dt @ pre.W_c
        Phi[SL_V, SL_THETA] = -Dt @ hat(Rb)
        Phi[SL_V, SL_V] = Dt
        Phi[SL_V, SL_BAT] = -DtR @ pre.H_t
        hv = hat(v1)
        Phi[SL_V, SL_BGC] = -T * hv
        Phi[SL_V, SL_BAC] = Dt @ pre.H_c

        Q = np.zeros((DIM, DIM))
        qa = self.q_accel
        ng = self.n_gyro_cam * T
        Q[SL_THETA, SL_THETA] = self.q_theta * T * _I3
        Q[SL_P, SL_P] = qa * T**3 / 3.0 * _I3 + ng * (hp @ hp.T)
        Q[SL_P, SL_V] = Q[SL_V, SL_P] = qa * T**2 / 2.0 * _I3
        Q[SL_V, SL_V] = qa * T * _I3 + ng * (hv @ hv.T)
        Q[SL_BGT, SL_BGT] = Q[SL_BGC, SL_BGC] = self.q_bg * T * _I3
        Q[SL_BAT, SL_BAT] = Q[SL_BAC, SL_BAC] = self.q_ba * T * _I3
        x1 = self.error.apply(x1, T, Phi, Q)
        return Propagation(x1, Phi, Q, MOTION_IMU)

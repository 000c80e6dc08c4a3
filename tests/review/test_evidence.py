"""Each evidence source on constructed tracks: a swapped frame fires, agreeing or biased IMUs do
not, missing inputs give NaN; the model's disagreement counts depth less than across."""

from __future__ import annotations

import numpy as np

from inspector.geometry.transforms import R_from_rotvec
from inspector.review.evidence import (
    GRAVITY_VICON_M_S2,
    imu_consistency,
    model_disagreement,
    robust_track_fit,
    stereo_sigmas_m,
)
from inspector.review.evidence_set import compute_evidence
from inspector.tracking.inputs import ImuSeries

FRAME_NS = 33_333_333
AXIS = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
RATE = 2.0  # rad/s about AXIS (body frame)
V = np.array([0.4, -0.2, 0.1])  # m/s


def pose(t_s: float) -> np.ndarray:
    """Constant velocity, constant body rate: T_vicon_tip at time t (s)."""
    T = np.eye(4)
    T[:3, :3] = R_from_rotvec(AXIS * RATE * t_s)
    T[:3, 3] = np.array([0.1, 0.2, 1.3]) + V * t_s
    return T


def track(n: int = 60) -> tuple[np.ndarray, np.ndarray]:
    t = 1_000_000_000 + FRAME_NS * np.arange(n, dtype=np.int64)
    T = np.stack([pose((ti - t[0]) * 1e-9) for ti in t])
    return t, T


def imu_for(t_frames: np.ndarray, *, gyro_bias=(0, 0, 0), accel_bias=(0, 0, 0), seed: int = 3):
    """What a 200 Hz IMU on the tip feels on the constant-velocity track (plus noise, bias)."""
    rng = np.random.default_rng(seed)
    t = np.arange(t_frames[0] - 50_000_000, t_frames[-1] + 50_000_000, 5_000_000, dtype=np.int64)
    n = len(t)
    gyro = np.tile(AXIS * RATE, (n, 1)) + np.asarray(gyro_bias) + rng.normal(0, 0.004, (n, 3))
    R = np.stack([pose((ti - t_frames[0]) * 1e-9)[:3, :3] for ti in t])
    f = np.einsum("nji,j->ni", R, -GRAVITY_VICON_M_S2)  # acceleration 0: f = R^T (0 - g)
    accel = f + np.asarray(accel_bias) + rng.normal(0, 0.04, (n, 3))
    return ImuSeries(t, gyro, accel, "tip")


def swapped(T: np.ndarray, k: int) -> np.ndarray:
    """Frame k's label replaced by a marker-swap pose: 60° off and 8 cm away."""
    out = T.copy()
    err = np.eye(4)
    err[:3, :3] = R_from_rotvec(np.array([1.0, 0.0, 0.0]) * np.radians(60))
    err[:3, 3] = [0.08, 0.0, 0.0]
    out[k] = T[k] @ err
    return out


def test_temporal_fit_flags_only_the_swapped_frame() -> None:
    t, T = track()
    fit = robust_track_fit(t, swapped(T, 30))
    r = fit.residual_mm
    assert r[30] > 60.0
    others = np.delete(r, 30)
    assert np.nanmax(others) < 0.5  # the swapped frame does not drag its neighbours' fits
    # A straight constant-velocity track: the fit's acceleration is zero.
    assert np.nanmax(np.abs(fit.accel_vicon_m_s2)) < 0.05


def test_temporal_fit_ignores_a_glitch_of_several_frames() -> None:
    t, T = track(90)
    bad = T.copy()
    for k in range(40, 46):  # 6 frames (0.2 s) held 10 cm off
        bad[k, :3, 3] += [0.0, 0.1, 0.0]
    r = robust_track_fit(t, bad).residual_mm
    assert np.all(r[40:46] > 80.0)
    assert np.nanmax(np.r_[r[:40], r[46:]]) < 1.0


def test_imu_that_agrees_does_not_fire() -> None:
    t, T = track()
    ic = imu_consistency(t, T, imu_for(t))
    assert np.nanmax(ic.gyro_rad_s) < 0.02
    assert np.nanmax(ic.accel_m_s2) < 0.2
    assert np.allclose(np.nanmedian(ic.omega_imu_rad_s), RATE, atol=0.01)
    assert np.allclose(np.nanmedian(ic.omega_label_rad_s), RATE, atol=0.01)


def test_imu_with_bias_only_does_not_fire() -> None:
    t, T = track()
    imu = imu_for(t, gyro_bias=(0.3, -0.2, 0.25), accel_bias=(0.8, 0.5, -0.6))
    fit = robust_track_fit(t, T)
    ic = imu_consistency(t, T, imu, accel_vicon_m_s2=fit.accel_vicon_m_s2)
    assert np.nanmax(ic.gyro_rad_s) < 0.02
    assert np.nanmax(ic.accel_m_s2) < 0.2


def test_imu_fires_on_the_swapped_frame() -> None:
    t, T = track()
    bad = swapped(T, 30)
    fit = robust_track_fit(t, bad)
    ic = imu_consistency(t, bad, imu_for(t), accel_vicon_m_s2=fit.accel_vicon_m_s2)
    # Both intervals around frame 30 rotate by 60° the IMU never felt.
    assert ic.gyro_rad_s[30] > 10.0
    assert np.nanmax(np.delete(ic.gyro_rad_s, 30)) < 0.05
    # Gravity turns by up to 60° in the swapped tip frame (at most 2 g sin(30°) = 9.8 m/s²,
    # less by the sine of gravity's angle to the swap's axis).
    g_body = (T[30, :3, :3].T @ -GRAVITY_VICON_M_S2) / 9.80665
    expected = 9.80665 * np.sqrt(1 - g_body[0] ** 2)  # |2 g sin(30°)| times that sine
    assert abs(ic.accel_m_s2[30] - expected) < 0.5
    assert np.nanmax(np.delete(ic.accel_m_s2, 30)) < 0.3


def test_missing_imu_is_missing_not_zero() -> None:
    t, T = track()
    ic = imu_consistency(t, T, None)
    assert np.isnan(ic.gyro_rad_s).all() and np.isnan(ic.accel_m_s2).all()
    ev = compute_evidence(np.arange(len(t)), t, tip_cam0_m=T[:, :3, 3], T_vicon_tip=T, imu=None)
    assert not ev.has_imu and not ev.has_model
    assert np.isfinite(ev.temporal_mm[5:-5]).all()


def test_model_disagreement_counts_depth_less_than_across() -> None:
    pred = np.array([[0.0, 0.0, 0.5], [0.0, 0.0, 0.5]])
    label = pred + np.array([[0.0, 0.0, 0.03], [0.03, 0.0, 0.0]])  # 3 cm along / across
    s_along, s_across = stereo_sigmas_m(pred, focal_px=200.0, baseline_m=0.1, sigma_px=1.5)
    assert np.all(s_along > 3 * s_across)  # depth is the weak axis at half a metre
    maha, along, across = model_disagreement(label, pred, s_along, s_across)
    assert np.allclose(along, [30.0, 0.0]) and np.allclose(across, [0.0, 30.0])
    assert maha[1] > 3 * maha[0]
    no_pred = model_disagreement(label, np.full((2, 3), np.nan), s_along, s_across)[0]
    assert np.isnan(no_pred).all()


def test_orientation_through_the_gyro_gives_the_size_of_a_rotation_error() -> None:
    t, T = track(90)
    imu = imu_for(t, gyro_bias=(0.01, -0.01, 0.005))
    clean = imu_consistency(t, T, imu)
    assert np.nanmax(clean.orient_deg) < 0.5
    # A re-initialisation error of 10° decaying to 0 over 18 frames: the gyro residual sees its
    # rate of change, the orientation check its size.
    bad = T.copy()
    for j, k in enumerate(range(40, 58)):
        g = 1.0 - j / 18.0
        err = np.eye(4)
        err[:3, :3] = R_from_rotvec(np.array([0.0, 1.0, 0.0]) * np.radians(10.0) * g)
        bad[k] = T[k] @ err
    ic = imu_consistency(t, bad, imu)
    assert ic.orient_deg[40] > 6.0 and ic.orient_deg[44] > 5.0
    assert np.nanmax(np.r_[ic.orient_deg[:38], ic.orient_deg[60:]]) < 0.5


def test_position_through_the_accelerometer_gives_the_size_of_an_offset() -> None:
    t, T = track(90)
    imu = imu_for(t, accel_bias=(0.3, -0.2, 0.4))
    clean = imu_consistency(t, T, imu)
    assert np.nanmax(clean.position_mm) < 2.0
    bad = T.copy()
    for j, k in enumerate(range(40, 58)):  # 5 cm decaying to 0 over 18 frames, no rotation
        bad[k, :3, 3] += np.array([0.05, 0.0, 0.0]) * (1.0 - j / 18.0)
    ic = imu_consistency(t, bad, imu)
    assert ic.position_mm[40] > 35.0 and ic.position_mm[46] > 25.0
    assert np.nanmax(np.r_[ic.position_mm[:38], ic.position_mm[60:]]) < 3.0

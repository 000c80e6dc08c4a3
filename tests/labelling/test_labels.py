"""Eq. 2 and per-frame labels against an independent composition of a known truth."""

from __future__ import annotations

import numpy as np

from inspector.geometry import default_rig
from inspector.geometry.transforms import R_from_rotvec, se3
from inspector.labelling.cleaning import tracking_timeline
from inspector.labelling.clock import ClockModel
from inspector.labelling.cube import HAND_CUBE_TIP
from inspector.labelling.labels import Calibrations, compute_labels, eq2

from .conftest import random_pose


def _headset(t_s):
    t = np.asarray(t_s)[:, None]
    R = R_from_rotvec(np.concatenate([0.3 * np.sin(t), 0.2 * np.sin(0.7 * t), 0.1 * np.cos(t)], 1))
    p = np.concatenate([0.1 * np.sin(t), 1.6 + 0.02 * t, 0.05 * np.cos(t)], 1)
    return se3(R, p)


def _cb(t_s, X, T_cb_tip):
    """Controller held 0.45 m in front of cam0, wobbling."""
    t = np.asarray(t_s)
    T_cam0_tip = se3(
        R_from_rotvec(np.stack([0.4 * np.sin(2 * t), 0.3 * np.cos(t), 0.2 * np.sin(t)], 1)),
        np.stack([0.05 * np.sin(t), 0.1 + 0.02 * np.cos(t), 0.45 + 0.05 * np.sin(3 * t)], 1),
    )
    return _headset(t) @ X @ T_cam0_tip @ np.linalg.inv(T_cb_tip), T_cam0_tip


def test_eq2_matches_independent_composition():
    rng = np.random.default_rng(0)
    X, T_cb_tip = random_pose(rng), random_pose(rng, scale=0.1)
    T_vh = np.stack([random_pose(rng) for _ in range(10)])
    T_vcb = np.stack([random_pose(rng) for _ in range(10)])
    want = np.linalg.inv(T_vh @ X) @ (T_vcb @ T_cb_tip)  # cam0 <- vicon <- tip
    assert np.allclose(eq2(X, T_vh, T_vcb, T_cb_tip), want, atol=1e-12)


def test_compute_labels_interpolates_at_clock_mapped_times():
    rng = np.random.default_rng(1)
    rig = default_rig()
    X, T_cb_tip = random_pose(rng, scale=0.1), random_pose(rng, scale=0.05)
    clock = ClockModel(offset_ns=41_234_567.0, drift_ppm=30.0, ref_ns=0)
    frames_ns = np.arange(1, 151, dtype=np.int64) * 33_333_333
    # Vicon samples on the Vicon clock; the pose at Vicon time v is the truth at camera time c(v).
    vicon_ns = np.arange(
        0, clock.vicon_from_camera(frames_ns[-1]) + 10**8, 2_000_000, dtype=np.int64
    )
    cam_s = clock.camera_from_vicon(vicon_ns) * 1e-9
    T_vh = _headset(cam_s)
    T_vcb, _ = _cb(cam_s, X, T_cb_tip)
    tl = tracking_timeline(vicon_ns)
    labels = compute_labels(
        np.arange(frames_ns.size),
        frames_ns,
        rig,
        Calibrations(X, T_cb_tip, clock),
        (vicon_ns, T_vh),
        (vicon_ns, T_vcb),
        [tl, tl],
    )
    _, truth = _cb(frames_ns * 1e-9, X, T_cb_tip)
    err_mm = np.linalg.norm(labels.T_cam0_tip[:, :3, 3] - truth[:, :3, 3], axis=1) * 1e3
    assert err_mm.max() < 0.05  # slerp between 2 ms samples of a smooth motion
    assert np.allclose(labels.T_vicon_cam0, _headset(frames_ns * 1e-9) @ X, atol=1e-5)
    assert labels.cleaning.kept.all()
    # Box of cam0 and cam1 from the truth's own projection.
    uv0, _ = rig.cam0.project(
        (truth[:, None, :3, :3] @ HAND_CUBE_TIP[..., None])[..., 0] + truth[:, None, :3, 3]
    )
    assert np.allclose(
        labels.cams[0].boxes.xyxy_unclipped[:, 0], uv0[..., 0].min(axis=1), atol=0.05
    )
    rec = labels.record(10).to_json()
    assert rec["frame_index"] == 10 and rec["timestamp_ns"] == int(frames_ns[10])
    assert rec["kept"] and rec["reasons"] == []
    assert len(rec["cams"]) == 2 and len(rec["cams"][1]["cube_uv"]) == 8
    assert len(rec["cams"][0]["keypoints_uvz"]) == 4
    assert np.isclose(rec["cams"][0]["tip_z"], truth[10, 2, 3], atol=1e-4)
    assert np.allclose(np.reshape(rec["T_cam0_tip"], (4, 4)), labels.T_cam0_tip[10])
    q = np.array(rec["q_cam0_tip_xyzw"])
    assert np.isclose(np.linalg.norm(q), 1.0)

"""The tracker on constructed captures: exact IMU readings, noisy detections with known noise.

Settings match the construction: detections with 8 mrad across and 20 mm along the line of
sight, independent from frame to frame (no persistent error), an exact IMU (no biases), no rig
(so no stereo depth and no boxes: orientation comes from the IMU and the positions only).
"""

from __future__ import annotations

import numpy as np
import pytest

from inspector.geometry.transforms import rotation_angle
from inspector.tracking import TrackerParams, run_causal, smooth

from .construct import construct

#: Matches construct(): lateral 2 px at f = 250 px, depth 20 mm, white; exact IMU.
PARAMS = TrackerParams(
    lateral_rad=0.008,
    depth_m=0.02,
    corr_tau_s=0.0,
    corr_along_m=1e-4,
    corr_lateral_rad=1e-5,
    gyro_bias0=1e-4,
    accel_bias0=1e-3,
    motion_gyro=1e-4,
    motion_accel=0.01,
)
SETTLED = 90  # frames (3 s) after which the bounds hold


def _errors(result, T):
    e = np.linalg.norm(result.positions() - T[:, :3, 3], axis=1) * 1000
    a = rotation_angle(result.rotations(), T[:, :3, :3])
    return e, a


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_converges_to_the_truth(seed: int) -> None:
    c = construct(seconds=8.0, seed=seed)
    det = np.array([cs[0].tip_cam0 for cs in c.inputs.candidates])
    det_err = np.linalg.norm(det - c.T_cam0_tip[:, :3, 3], axis=1) * 1000
    run = run_causal(c.inputs, PARAMS)
    causal, a_causal = _errors(run.result, c.T_cam0_tip)
    smoothed, a_smooth = _errors(smooth(run), c.T_cam0_tip)
    s = slice(SETTLED, None)
    # Stated bounds (seen over seeds 0-3: causal 0.30-0.45 of the detections' error, smoothed
    # 0.15-0.27; orientation causal <= 0.05 rad, smoothed <= 0.01 rad).
    assert causal[s].mean() < 0.6 * det_err[s].mean()
    assert smoothed[s].mean() < 0.8 * causal[s].mean()
    assert a_causal[s].max() < 0.15
    assert a_smooth[s].mean() < 0.05
    counts = run.result.status_counts()
    # Gaussian detections exceed the p = 0.999 gate about once in 1000 frames: allow a few.
    assert counts["gated"] <= 3 and counts["reinit"] == counts["lost"] == 0
    assert run.result.motion_model == "imu"


def test_a_run_of_missed_detections_is_bridged_and_the_covariance_grows() -> None:
    c = construct(seconds=8.0, seed=1, miss=(4.0, 5.0))
    run = run_causal(c.inputs, PARAMS)
    est = run.result.estimates
    gap = [k for k, e in enumerate(est) if e.status == "missed"]
    assert len(gap) == 30 and gap[0] == 120
    sigma = np.array([np.trace(est[k].tip_cov_cam0) for k in gap])
    assert np.all(np.diff(sigma) > 0)  # grows every bridged frame
    assert sigma[-1] > 4 * np.trace(est[gap[0] - 1].tip_cov_cam0)
    e, _ = _errors(run.result, c.T_cam0_tip)
    # The IMU bridges 1 s within 30 mm (seen: under 10 mm); the track then carries on.
    assert e[gap].max() < 30.0
    assert est[gap[-1] + 1].status == "updated"
    assert est[gap[-1]].since_update_s == pytest.approx(1.0, abs=0.04)
    assert est[gap[-1]].score < est[gap[0] - 1].score / 2  # confidence decays while bridging
    # The smoother fills the gap from both sides: better than the causal bridge.
    es, _ = _errors(smooth(run), c.T_cam0_tip)
    assert es[gap].mean() < e[gap].mean()


def test_an_outlier_detection_is_gated() -> None:
    k = 150
    c = construct(seconds=8.0, seed=2, outliers={k: np.array([0.0, 0.0, 0.25])})
    run = run_causal(c.inputs, PARAMS)
    est = run.result.estimates
    assert est[k].status == "gated"
    assert est[k].detection_index == 0 and est[k].d2 > PARAMS.gate_d2
    assert est[k - 1].status == est[k + 1].status == "updated"
    e, _ = _errors(run.result, c.T_cam0_tip)
    assert e[k] < 20.0  # not pulled towards the 250 mm outlier


def test_the_nearest_candidate_is_associated() -> None:
    from inspector.tracking import Candidate, TrackInputs

    c = construct(seconds=6.0, seed=3)
    decoy = []
    for k, cs in enumerate(c.inputs.candidates):
        good = cs[0]
        far = Candidate(0, 0.99, good.tip_cam0 + np.array([0.2, -0.1, 0.0]))
        # From 3 s on, a higher-scored wrong detection comes first.
        decoy.append((far, Candidate(1, 0.9, good.tip_cam0)) if k >= 90 else cs)
    inp = TrackInputs(
        c.inputs.frame_index, c.inputs.t_ns, decoy, c.inputs.imu_tip, c.inputs.imu_cam
    )
    run = run_causal(inp, PARAMS)
    late = run.result.estimates[95:]
    assert all(e.status == "updated" and e.detection_index == 1 for e in late)


def test_without_imu_a_constant_velocity_model_runs_and_says_so() -> None:
    c = construct(seconds=5.0, seed=0, imu=False)
    run = run_causal(c.inputs, PARAMS.replace(cv_accel=3.0))
    r = run.result
    assert r.motion_model == "constant_velocity"
    assert r.notes == (
        "no controller and headset IMU: constant-velocity motion model, no orientation "
        "(the variant predicts none)",
    )
    assert all(e.motion == "constant_velocity" for e in r.estimates[1:])
    assert all(e.R_cam0_tip is None and e.rot_cov_cam0 is None for e in r.estimates)
    det = np.array([cs[0].tip_cam0 for cs in c.inputs.candidates])
    d = np.linalg.norm(det - c.T_cam0_tip[:, :3, 3], axis=1)[30:].mean()
    e, _ = _errors(r, c.T_cam0_tip)
    assert e[30:].mean() / 1000 < d  # still better than the raw detections


def test_a_variant_with_orientation_seeds_and_updates_it() -> None:
    params = PARAMS.replace(orientation_rad=0.01)  # construct() gives the exact orientation
    c = construct(seconds=4.0, seed=0, with_orientation=True)
    run = run_causal(c.inputs, params)
    _, a = _errors(run.result, c.T_cam0_tip)
    assert a[0] < 1e-9 and a.max() < 0.02  # no heading search: the detections carry it
    c = construct(seconds=4.0, seed=0, with_orientation=True, imu=False)
    run = run_causal(c.inputs, params)
    assert run.result.notes == (
        "no controller and headset IMU: constant-velocity motion model, orientation from the "
        "detections only",
    )
    _, a = _errors(run.result, c.T_cam0_tip)
    assert np.nanmax(a) < 0.2

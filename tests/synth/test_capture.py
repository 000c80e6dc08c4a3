"""The written raw capture: topics, metadata, truth against the measured streams."""

from __future__ import annotations

import numpy as np
import pytest

from inspector.geometry import angular_velocity, se3_inverse
from inspector.synth.render import OBJ_CONTROLLER, OBJ_HAND, OBJ_MARKER

RAW_TOPICS = {
    "/cam0/image",
    "/cam1/image",
    "/cam0/calibration",
    "/cam1/calibration",
    "/tf_static",
    "/vicon/headset",
    "/vicon/controller",
    "/vicon/status",
    "/imu/headset",
    "/imu/controller",
    "/calib/handeye/cam0/image",
    "/calib/handeye/vicon/headset",
    "/calib/tip/vicon/controller",
    "/calib/tip/vicon/tip",
    "/truth/frame",
}


def _truth(capture):
    return [obj for _, obj in capture.reader.json_messages("/truth/frame")]


def _T(values) -> np.ndarray:
    return np.asarray(values, dtype=np.float64).reshape(4, 4)


def test_topics_metadata_and_rig(capture) -> None:
    r = capture.reader
    assert RAW_TOPICS <= set(r.topics())
    assert r.num_frames == 84
    assert (r.rig.cam0.width, r.rig.cam0.height) == (320, 240)
    meta = r.metadata
    assert meta["hmd_inspector"]["kind"] == "raw"
    assert meta["session"]["pattern"] == "tracing_square" and meta["session"]["user"] == 4
    assert len(meta["controller"]["markers_cb"]) == 4
    assert meta["handeye_target"]["inner_corners"] == [8, 5]
    assert r.topics()["/calib/handeye/cam0/image"].count == 20
    truth = meta["truth"]
    assert 15e6 <= abs(truth["clock_offset_ns"]) <= 90e6
    assert 10 <= abs(truth["clock_drift_ppm"]) <= 60
    # Calibration captures come before the sequence.
    assert truth["handeye_image_ns"][-1] < r.timestamps_ns[0]


def test_truth_tip_follows_eq2(capture) -> None:
    """T_cam0_tip = inv(T_headset_cam0) inv(T_vicon_headset) T_vicon_cb T_cb_tip with true poses."""
    meta = capture.reader.metadata["truth"]
    T_h_c = _T(meta["T_headset_cam0"])
    sim = capture.sim
    for fr in _truth(capture)[::10]:
        i = fr["frame_index"]
        T_vicon_cb = sim._frames.T_vicon_tip[i] @ sim.T_tip_cb
        eq2 = se3_inverse(T_h_c) @ se3_inverse(_T(fr["T_vicon_headset"])) @ T_vicon_cb
        eq2 = eq2 @ _T(meta["T_cb_tip"])
        np.testing.assert_allclose(eq2, _T(fr["T_cam0_tip"]), atol=1e-9)
        assert 0.15 < np.linalg.norm(eq2[:3, 3]) < 1.0
        # The controller metadata's markers, placed with the truth, land on the truth's uv.
        markers_cb = np.asarray(capture.reader.metadata["controller"]["markers_cb"])
        T_cam0_cb = eq2 @ se3_inverse(_T(meta["T_cb_tip"]))
        uv, _ = sim.rig.cam0.project(markers_cb @ T_cam0_cb[:3, :3].T + T_cam0_cb[:3, 3])
        np.testing.assert_allclose(uv, [m["uv0"] for m in fr["markers"]], atol=0.01)


def test_projected_tip_lies_in_the_hand_region(capture) -> None:
    sim, cam = capture.sim, capture.sim.rig.cam0
    checked = inside = 0
    for i in range(0, 84, 7):
        fr = sim.render_frame(i, with_mask=True)
        if not fr.truth["hand_in_view0"]:
            continue
        uv, ok = cam.project(_T(fr.truth["T_cam0_tip"])[:3, 3][None])
        if not (ok[0] and cam.in_image(uv)[0]):
            continue
        u, v = np.rint(uv[0]).astype(int)
        u, v = np.clip(u, 0, cam.width - 1), np.clip(v, 0, cam.height - 1)
        win = fr.mask0[max(v - 3, 0) : v + 4, max(u - 3, 0) : u + 4]
        checked += 1
        inside += bool(np.isin(win, [OBJ_HAND, OBJ_CONTROLLER, OBJ_MARKER]).any())
    assert checked >= 6
    assert inside >= checked - 1


def test_markers_are_bright_where_truth_says_visible(capture) -> None:
    # This capture hides its markers most of the time (as the paper's did): the same frames
    # with every marker drawn (--markers always) show them, bright, where the truth says.
    sim = capture.sim
    bright = checked = 0
    for i in range(0, 84, 6):
        fr = sim.render_frame(i, with_mask=True, markers="always")
        img = fr.image0.astype(np.int32)
        for m in fr.truth["markers"]:
            if not m["visible0"]:
                continue
            x, y = (int(round(c)) for c in m["uv0"])
            if not (6 <= x < 314 and 6 <= y < 234):
                continue
            checked += 1
            peak = img[y - 1 : y + 2, x - 1 : x + 2].max()
            ring = np.median(img[y - 6 : y + 7, x - 6 : x + 7])
            bright += peak > ring + 40
            # And the renderer's mask agrees with the truth.
            assert (fr.mask0[y - 1 : y + 2, x - 1 : x + 2] == OBJ_MARKER).any()
    assert checked >= 10
    assert bright >= 0.9 * checked
    # As captured, a marker the truth calls visible is drawn: some of its light is there.
    truth = _truth(capture)
    images = [img for _, img in capture.reader.images("/cam0/image")]
    never = {}
    lit = shown = 0
    for fr in truth:
        for m in fr["markers"]:
            if m["visible0"] and m["visible_fraction0"] >= 0.25:
                i = fr["frame_index"]
                if i not in never:
                    never[i] = sim.render_frame(i, markers="never").image0.astype(np.int32)
                x, y = (int(round(c)) for c in m["uv0"])
                win = (slice(max(y - 2, 0), y + 3), slice(max(x - 2, 0), x + 3))
                shown += 1
                lit += (images[i][win].astype(np.int32) - never[i][win]).max() > 10
    assert lit == shown


def test_dropouts_and_status_where_truth_says(capture) -> None:
    r = capture.reader
    events = r.metadata["truth"]["vicon_events"]
    drops = [e for e in events if e["kind"] == "dropout" and e["subject"] == "controller"]
    assert drops, "sequences of 1.5 s or more have a controller dropout"
    t, _ = r.poses("/vicon/controller")
    status = [(ts, m) for ts, m in r.json_messages("/vicon/status") if m["subject"] == "controller"]
    assert status[0][1]["tracked"] is True
    for e in drops:
        inside = (t >= e["start_vicon_ns"]) & (t < e["end_vicon_ns"])
        assert not inside.any()
        assert ((t >= e["start_vicon_ns"] - 4_000_000) & (t < e["start_vicon_ns"])).any()
        assert ((t >= e["end_vicon_ns"]) & (t < e["end_vicon_ns"] + 4_000_000)).any()
        lost = [ts for ts, m in status if not m["tracked"]]
        back = [ts for ts, m in status if m["tracked"] and ts >= e["end_vicon_ns"]]
        assert any(0 <= ts - e["start_vicon_ns"] < 2_000_000 for ts in lost)
        assert back and back[0] - e["end_vicon_ns"] < 2_000_000
    # Frames marked lost have no controller sample within 1 ms of their Vicon time.
    truth = _truth(capture)
    lost_frames = [fr for fr in truth if fr["vicon_state_controller"] == "lost"]
    assert lost_frames
    for fr in lost_frames:
        assert np.min(np.abs(t - fr["t_vicon_ns"])) > 1_000_000


def test_reinit_and_gross_poses_are_wrong_ok_poses_right(capture) -> None:
    r, sim = capture.reader, capture.sim
    t, T = r.poses("/vicon/controller")
    errs: dict[str, list[float]] = {"ok": [], "reinit": [], "gross": []}
    for fr in _truth(capture):
        state = fr["vicon_state_controller"]
        if state == "lost":
            continue
        k = int(np.argmin(np.abs(t - fr["t_vicon_ns"])))
        assert abs(int(t[k]) - fr["t_vicon_ns"]) <= 1_000_000
        true_cb = sim._frames.T_vicon_tip[fr["frame_index"]] @ sim.T_tip_cb
        errs[state].append(float(np.linalg.norm(T[k, :3, 3] - true_cb[:3, 3])))
    assert max(errs["ok"]) < 0.006
    assert errs["gross"] and min(errs["gross"]) > 0.03
    assert errs["reinit"] and max(errs["reinit"]) > 0.015


def test_clock_offset_recovered_from_the_streams(capture) -> None:
    """|omega| of the headset from Vicon (Vicon clock) vs the headset gyro (camera clock)."""
    r = capture.reader
    truth = r.metadata["truth"]
    tv, Tv = r.poses("/vicon/headset")
    tv, Tv = tv[::8], Tv[::8]  # 16 ms steps: finite differences above the noise
    tm, w = angular_velocity(tv, Tv[:, :3, :3])
    wv = np.linalg.norm(w, axis=1)
    imu = list(r.json_messages("/imu/headset"))
    ti = np.array([ts for ts, _ in imu])
    wi = np.linalg.norm([m["gyro_rad_s"] for _, m in imu], axis=1)
    grid = np.arange(ti[0] + 200_000_000, ti[-1] - 200_000_000, 2_000_000)
    a = np.interp(grid, ti, wi)
    lags = np.arange(-150, 151) * 1_000_000
    cost = [np.mean((a - np.interp(grid + lag, tm, wv)) ** 2) for lag in lags]
    best = lags[int(np.argmin(cost))]
    assert abs(best - truth["clock_offset_ns"]) <= 6_000_000


def test_tip_capture_gives_T_cb_tip(capture) -> None:
    r = capture.reader
    t1, Tcb = r.poses("/calib/tip/vicon/controller")
    t2, Ttip = r.poses("/calib/tip/vicon/tip")
    np.testing.assert_array_equal(t1, t2)
    est = se3_inverse(Tcb) @ Ttip
    true = _T(r.metadata["truth"]["T_cb_tip"])
    assert np.linalg.norm(est[:, :3, 3].mean(0) - true[:3, 3]) < 0.0005
    assert np.abs(est[:, :3, :3].mean(0) - true[:3, :3]).max() < 0.003


def test_handeye_images_show_a_detectable_chessboard(capture) -> None:
    cv2 = pytest.importorskip("cv2")
    imgs = [img for _, img in capture.reader.images("/calib/handeye/cam0/image")]
    cols, rows = capture.reader.metadata["handeye_target"]["inner_corners"]
    found = sum(bool(cv2.findChessboardCornersSB(img, (cols, rows))[0]) for img in imgs[:6])
    assert found >= 4

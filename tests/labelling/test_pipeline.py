"""`inspector label` end to end on a fake raw capture with known truth (real MCAP files)."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from inspector.cli import main
from inspector.errors import CalibrationError, InputError, RecordingError
from inspector.geometry import default_rig
from inspector.labelling.handeye import pose_error
from inspector.labelling.pipeline import LABELLING_META, label_capture
from inspector.recording.reader import SequenceReader

from .fake_capture import write_fake_capture


@pytest.fixture(scope="module")
def fake(tmp_path_factory):
    d = tmp_path_factory.mktemp("fake")
    raw = d / "raw.mcap"
    truth = write_fake_capture(raw)
    out = d / "labelled.mcap"
    digest = hashlib.sha256(raw.read_bytes()).hexdigest()
    report = label_capture(raw, out)
    return raw, out, truth, report, digest


@pytest.fixture(scope="module")
def short_no_handeye(tmp_path_factory):
    p = tmp_path_factory.mktemp("short") / "raw.mcap"
    write_fake_capture(p, seconds=3.0, dropouts=(), handeye=False)
    return p


def test_raw_images_stay_raw_when_labelled(tmp_path):
    raw = tmp_path / "raw.mcap"
    write_fake_capture(raw, seconds=3.0, dropouts=(), image_format="raw")
    out = tmp_path / "labelled.mcap"
    label_capture(raw, out)
    with SequenceReader(raw) as r, SequenceReader(out) as lab:
        assert lab.image_storage() == r.image_storage() == "raw"
        assert lab.metadata["hmd_inspector"]["format_version"] == "1.1"
        np.testing.assert_array_equal(lab.frame(5).image1, r.frame(5).image1)
        assert lab.topics()["/labels"].count == r.num_frames


def test_labelled_file_holds_raw_streams_and_labels(fake):
    raw, out, truth, report, digest = fake
    assert hashlib.sha256(raw.read_bytes()).hexdigest() == digest  # input untouched
    with SequenceReader(raw) as r, SequenceReader(out) as lab:
        assert lab.kind == "labelled" and lab.sequence_id == r.sequence_id
        rt, lt = r.topics(), lab.topics()
        for topic, info in rt.items():
            assert lt[topic].count == info.count, topic
        n = r.num_frames
        for topic in ("/labels", "/cam0/annotations", "/cam1/annotations", "/tf"):
            assert lt[topic].count == n
        meta = lab.metadata[LABELLING_META]
        assert meta["counts"]["total"] == n
        assert "truth" in lab.metadata and "session" in lab.metadata
        labels = [m for _, m in lab.json_messages("/labels")]
        ann = [a for _, a in lab.image_annotations("/cam0/annotations")]
        tf = [t for _, t in lab.transforms("/tf")]
    assert [m["frame_index"] for m in labels] == list(range(n))
    assert [m["timestamp_ns"] for m in labels] == truth.frame_ns.tolist()
    kept = np.array([m["kept"] for m in labels])
    T = np.array([np.reshape(m["T_cam0_tip"], (4, 4)) for m in labels])
    err = np.linalg.norm(T[:, :3, 3] - truth.T_cam0_tip[:, :3, 3], axis=1) * 1e3
    assert err[kept].mean() < 5.0 and np.percentile(err[kept], 95) < 8.0
    # Annotations: 12 cube edges (or more pieces), the box and the tip circle.
    i = int(np.flatnonzero(kept)[0])
    assert len(ann[i].polylines) >= 13 and len(ann[i].circles) == 1
    assert tf[i][0][:2] == ("vicon", "cam0") and tf[i][1][:2] == ("cam0", "tip")
    assert np.allclose(tf[i][1][2], T[i], atol=1e-6)
    rec = labels[i]
    assert set(rec) >= {
        "frame_index",
        "timestamp_ns",
        "kept",
        "reasons",
        "T_cam0_tip",
        "T_vicon_cam0",
        "q_cam0_tip_xyzw",
        "ypr_cam0_tip_rad",
        "cams",
    }
    cam = rec["cams"][0]
    assert len(cam["keypoints_uvz"]) == 4 and len(cam["markers_uv"]) == 4
    assert cam["box_valid"] and len(cam["box_xyxy"]) == 4


def test_calibrations_close_to_truth(fake):
    _, _, truth, report, _ = fake
    rot, tr = pose_error(report.handeye.result.T_headset_cam0, truth.T_headset_cam0)
    assert rot < 0.5 and tr < 5.0
    rot, tr = pose_error(report.tip.T_cb_tip, truth.T_cb_tip)
    assert rot < 0.05 and tr < 0.2
    q = truth.frame_ns
    err = np.abs(report.clock.model.vicon_from_camera(q) - truth.clock.vicon_from_camera(q)).max()
    assert err < 1_000_000  # under 1 ms


def test_planted_dropouts_drop_exactly_their_frames(fake):
    _, _, _, report, _ = fake
    c = report.labels.cleaning
    # controller lost 4.01-4.31 s (frames 121..129), headset 8.02-8.21 s (frames 241..246).
    assert np.flatnonzero(c.masks["vicon_lost"]).tolist() == [*range(121, 130), *range(241, 247)]
    assert np.flatnonzero(c.masks["reinit"]).tolist() == [*range(130, 150), *range(247, 267)]
    assert not c.masks["out_of_range"].any()
    assert report.counts["dropped"] == 15 + 40


def test_cli_label_with_separate_handeye_and_stats(fake, short_no_handeye, tmp_path, capsys):
    raw, labelled = fake[0], fake[1]
    out = tmp_path / "l.mcap"
    args = ["label", str(short_no_handeye), "-o", str(out), "--handeye", str(raw)]
    assert main([*args, "--json", str(tmp_path / "r.json")]) == 0
    text = capsys.readouterr().out
    assert "headset T_H^Cam" in text and "controller T_CB^CT" in text and "err rot (deg)" in text
    assert "Clock: vicon = camera" in text and "Frames: 90 total, 90 kept" in text
    assert "8 views of 8 images" in text
    data = json.loads((tmp_path / "r.json").read_text())
    # 3 s of slow head motion: a looser clock than the 10 s capture's (< 1 ms, tested above).
    assert data["truth_errors"]["clock_max_ms"] < 5.0
    assert data["labelling"]["handeye"]["views_used"] == 8
    st, rrd = tmp_path / "st", tmp_path / "s.rrd"
    assert main(["stats", str(labelled), str(out), "--out", str(st), "--rerun", str(rrd)]) == 0
    stats = json.loads((st / "stats.json").read_text())
    assert stats["counts"]["kept"] == 245 + 90 and stats["counts"]["vicon_lost"] == 15
    assert len(stats["sequences"]) == 2
    assert (st / "heatmap.png").is_file() and rrd.is_file()


# ---------------------------------------------------------------------------------------------
# Bad input


def _calib(tmp_path, name, **kw):
    """A short file used only for its hand-eye capture (via --handeye)."""
    p = tmp_path / name
    write_fake_capture(p, seconds=0.5, dropouts=(), tip=False, imu=False, **kw)
    return p


def test_no_calibration_frames(short_no_handeye, tmp_path, capsys):
    raw = short_no_handeye
    with pytest.raises(CalibrationError, match=r"no hand-eye calibration frames.*--handeye"):
        label_capture(raw, tmp_path / "out.mcap")
    assert not (tmp_path / "out.mcap").exists()
    assert main(["label", str(raw), "-o", str(tmp_path / "out.mcap")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "raw.mcap" in err[0] and "/calib/handeye/cam0/image" in err[0]
    assert list(tmp_path.iterdir()) == []  # no temporary file left behind


def test_too_few_views_and_degenerate_views(short_no_handeye, tmp_path):
    few = _calib(tmp_path, "few.mcap", views=2)
    with pytest.raises(CalibrationError, match=r"found 2 usable views, needs at least 3"):
        label_capture(short_no_handeye, tmp_path / "out.mcap", handeye_path=few)
    deg = _calib(tmp_path, "deg.mcap", views=6, degenerate_views=True)
    with pytest.raises(CalibrationError, match=r"degenerate: 6 views"):
        label_capture(short_no_handeye, tmp_path / "out.mcap", handeye_path=deg)


def test_mismatched_cameras(short_no_handeye, tmp_path):
    rig = default_rig()
    cam = type(rig.cam0)(640, 480, 250.0, 250.0, 320.0, 240.0, rig.cam0.k, rig.cam0.theta_max)
    bad = _calib(tmp_path, "other.mcap", rig=type(rig)(cam, rig.cam1, rig.T_cam0_cam1))
    with pytest.raises(CalibrationError, match=r"different cameras: cam0.fx"):
        label_capture(short_no_handeye, tmp_path / "out2.mcap", handeye_path=bad)
    small = _calib(tmp_path, "small.mcap", handeye_image_size=(320, 240))
    with pytest.raises(CalibrationError, match=r"320x240.*640x480: mismatched cameras"):
        label_capture(short_no_handeye, tmp_path / "out3.mcap", handeye_path=small)


def test_repeated_vicon_timestamp_and_output_over_input(tmp_path):
    raw = tmp_path / "dup.mcap"
    write_fake_capture(
        raw, seconds=1.0, dropouts=(), handeye=False, tip=False, duplicate_vicon_ts=True
    )
    with pytest.raises(RecordingError, match=r"/vicon/headset.*not strictly increasing"):
        label_capture(raw, tmp_path / "out.mcap")
    with pytest.raises(InputError, match="overwrite the input"):
        label_capture(raw, raw)
    with pytest.raises(InputError, match="not found"):
        label_capture(tmp_path / "missing.mcap", tmp_path / "x.mcap")

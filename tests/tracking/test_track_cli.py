"""``inspector track``: real files written and read back, as the views read them."""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path

import numpy as np
import pytest

from inspector.cli import main
from inspector.geometry.transforms import R_from_q_xyzw, rotation_angle
from inspector.recording import SequenceReader
from inspector.views.scene import build_frame_scene
from inspector.views.source import SequenceSource

from .conftest import TrackFiles, write_track_files


def _tips(path: Path) -> tuple[np.ndarray, list]:
    with SequenceReader(path) as r:
        recs = list(r.predictions())
    tips = np.array([p.best.tip_cam0_xyz if p.best is not None else [np.nan] * 3 for p in recs])
    return tips, recs


def _err_mm(tips: np.ndarray, truth: np.ndarray) -> np.ndarray:
    return np.linalg.norm(tips - truth[:, :3, 3], axis=1) * 1000


def test_causal_and_smoothed_tracks(
    track_files: TrackFiles, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = track_files
    out = tmp_path / "capture.track-fake.mcap"
    assert main(["track", str(f.sequence), "--pred", str(f.pred), "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "wrote the causal track of 120 frames" in printed
    assert "imu motion model" in printed and "causal filter latency per frame" in printed
    with SequenceReader(out) as r:
        assert r.kind == "predictions" and r.sequence_id == f.sequence_id
        meta = r.metadata["prediction"]
    assert meta["model"] == "track-fake" and meta["variant"] == "stereo3d"
    assert meta["tracker"]["mode"] == "causal" and meta["tracker"]["motion_model"] == "imu"
    assert meta["tracker"]["source_predictions"] == f.pred.name
    assert set(meta["tracker"]["latency_ms"]) == {"mean", "p50", "p95", "max"}
    tips, recs = _tips(out)
    per_frame, _ = _tips(f.pred)
    assert len(recs) == 120
    assert all(p.track is not None and p.track.mode == "causal" for p in recs)
    assert recs[0].track.status == "initialised"
    assert sum(p.track.status == "updated" for p in recs) >= 115
    det = recs[60].best
    assert det.tip_cov_cam0.shape == (3, 3) and det.rot_cov_cam0.shape == (3, 3)
    assert np.all(np.linalg.eigvalsh(det.tip_cov_cam0) > 0)
    assert det.box_xyxy is not None and det.anchor_index == 7
    assert set(det.tip_uv) == {0, 1}
    late = slice(60, None)
    e_track, e_frame = _err_mm(tips, f.truth), _err_mm(per_frame, f.truth)
    assert e_track[late].mean() < 0.7 * e_frame[late].mean()
    R = np.stack([R_from_q_xyzw(p.best.q_cam0_tip_xyzw) for p in recs])
    assert rotation_angle(R[late], f.truth[late, :3, :3]).max() < 0.1  # from IMU + boxes

    assert main(["track", str(f.sequence), "--pred", str(f.pred), "--mode", "smoothed"]) == 0
    smoothed = f.sequence.with_name("capture.track-fake-smoothed.mcap")
    tips_s, recs_s = _tips(smoothed)
    assert all(p.track.mode == "smoothed" for p in recs_s)
    assert [p.track.status for p in recs_s] == [p.track.status for p in recs]
    assert _err_mm(tips_s, f.truth)[late].mean() < e_track[late].mean()


def test_views_read_a_track_like_any_model(track_files: TrackFiles, tmp_path: Path) -> None:
    f = track_files
    out = tmp_path / "t.mcap"
    assert main(["track", str(f.sequence), "--pred", str(f.pred), "-o", str(out)]) == 0
    with (
        SequenceReader(f.sequence) as seq,
        SequenceReader(f.pred) as pred,
        SequenceReader(out) as track,
    ):
        src = SequenceSource(seq, [pred, track])
        assert [s.name for s in src.sources] == ["fake", "track-fake"]
        scene = build_frame_scene(src.frame(80), src.rig, src.sources)
    frame_pred, tracked = scene.predictions
    assert frame_pred.uncertainty is None and frame_pred.R_cam0_tip is None
    u = tracked.uncertainty
    assert u is not None and tracked.R_cam0_tip is not None
    assert tracked.track.status == "updated"
    assert 0.5 < tracked.metrics.track_sigma_mm < 30.0
    assert all(e is not None and e.shape == (33, 2) for e in u.ellipses_uv)
    # The image ellipse surrounds the projected tip.
    assert np.allclose(u.ellipses_uv[0].mean(axis=0), tracked.overlays[0].tip_uv, atol=1.0)


def test_a_prediction_file_of_another_recording_is_refused(
    track_files: TrackFiles, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    other = write_track_files(tmp_path, seed=9)
    code = main(["track", str(track_files.sequence), "--pred", str(other.pred)])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        f"inspector track: error: {other.pred}, field 'prediction.sequence_id': predictions are "
        f"for sequence {other.sequence_id}, but capture.mcap is sequence "
        f"{track_files.sequence_id}: pass the prediction file made for this sequence"
    )
    assert len(err.splitlines()) == 1


def test_a_capture_without_the_controller_imu_falls_back_and_says_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    f = write_track_files(tmp_path, imu_tip=False)
    out = tmp_path / "cv.mcap"
    with caplog.at_level(logging.WARNING):
        assert main(["track", str(f.sequence), "--pred", str(f.pred), "-o", str(out)]) == 0
    said = [r.getMessage() for r in caplog.records]
    assert f"{f.sequence} has no /imu/controller" in said
    assert (
        "no controller IMU: constant-velocity motion model, no orientation (the variant "
        "predicts none)" in said
    )
    assert "constant_velocity motion model" in capsys.readouterr().out
    tips, recs = _tips(out)
    assert all(p.track.motion == "constant_velocity" for p in recs[1:])
    assert all(p.best.q_cam0_tip_xyzw is None for p in recs)
    with SequenceReader(out) as r:
        assert r.metadata["prediction"]["tracker"]["notes"] == [said[-1]]
    # Boxes follow the tip when there is no orientation to project the hand cube with.
    assert all(p.best.box_xyxy is not None for p in recs)


@pytest.mark.parametrize("case", ["output_is_input", "hard_link", "track_of_track", "missing"])
def test_bad_outputs_and_inputs_are_refused(
    case: str, track_files: TrackFiles, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = track_files
    args = ["track", str(f.sequence), "--pred", str(f.pred)]
    if case == "output_is_input":
        args += ["-o", str(f.pred)]
        expect = f"{f.pred}: the output would overwrite the input {f.pred}: choose another"
    elif case == "hard_link":
        link = tmp_path / "link.mcap"
        os.link(f.sequence, link)
        args += ["-o", str(link)]
        expect = (
            f"{link}: the output would overwrite the input {f.sequence} (a hard link or another"
        )
    elif case == "track_of_track":
        out = tmp_path / "t.mcap"
        assert main([*args, "-o", str(out)]) == 0
        capsys.readouterr()
        args = ["track", str(f.sequence), "--pred", str(out), "-o", str(tmp_path / "tt.mcap")]
        expect = f"{out}, field 'prediction.tracker': is already a track (made by inspector track)"
    else:
        args = ["track", str(f.sequence), "--pred", str(tmp_path / "nope.mcap")]
        expect = f"{tmp_path / 'nope.mcap'}: no such file"
    before = sorted(p.name for p in f.sequence.parent.iterdir())
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"inspector track: error: {expect}"), err
    assert sorted(p.name for p in f.sequence.parent.iterdir()) == before


def test_bad_parameters_are_refused(
    track_files: TrackFiles, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = track_files
    bad = tmp_path / "p.json"
    bad.write_text(json.dumps({"gate_d2": 16.0, "gate": 3}))
    assert main(["track", str(f.sequence), "--pred", str(f.pred), "--params", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"inspector track: error: {bad}, field 'gate': unknown tracker param")
    bad.write_text(json.dumps({"depth_m": -1}))
    assert main(["track", str(f.sequence), "--pred", str(f.pred), "--params", str(bad)]) == 2
    assert "field 'depth_m': expected a value >= 0, got -1" in capsys.readouterr().err
    good = tmp_path / "g.json"
    good.write_text(json.dumps({"gate_d2": 11.34}))
    out = tmp_path / "g.mcap"
    args = ["track", str(f.sequence), "--pred", str(f.pred), "--params", str(good), "-o", str(out)]
    assert main(args) == 0
    with SequenceReader(out) as r:
        assert r.metadata["prediction"]["tracker"]["params"]["gate_d2"] == 11.34


def test_a_full_disk_gives_one_line_and_keeps_the_old_output(
    track_files: TrackFiles,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import errno

    import inspector.outputs as outputs

    def full(path: Path) -> None:  # the fault injected: a full disk at the commit's fsync
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    out = tmp_path / "t.mcap"
    out.write_bytes(b"old")
    monkeypatch.setattr(outputs, "_fsync_file", full)
    f = track_files
    assert main(["track", str(f.sequence), "--pred", str(f.pred), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"inspector track: error: {out}: disk full") and err.count("\n") == 1
    assert out.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["t.mcap"]  # no temporary left behind


def test_the_committed_sample_track_is_the_samples() -> None:
    """recordings/sample.track-ssdaf-stereo3d.mcap: the sample's predictions, tracked."""
    root = Path(__file__).resolve().parents[2] / "recordings"
    with (
        SequenceReader(root / "sample.mcap") as seq,
        SequenceReader(root / "sample.track-ssdaf-stereo3d.mcap") as track,
    ):
        src = SequenceSource(seq, [track])
        meta = track.metadata["prediction"]
        recs = list(track.predictions())
    assert src.sources[0].name == "track-ssdaf-stereo3d"
    assert meta["tracker"]["source_predictions"] == "sample.pred-ssdaf-stereo3d.mcap"
    assert meta["tracker"]["motion_model"] == "imu" and len(recs) == 60
    assert all(p.best is not None and p.best.q_cam0_tip_xyzw is not None for p in recs)

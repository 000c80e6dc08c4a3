"""``inspector eval --pred`` reads a track file as it reads a model's predictions."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from inspector.cli import main
from inspector.recording import SequenceReader

from .conftest import TrackFiles, write_track_files


def _eval(args: list[str], js: Path) -> dict:
    assert main(["eval", *args, "--json", str(js)]) == 0
    return json.loads(js.read_text())


def test_eval_scores_a_track_like_a_model(
    track_files: TrackFiles, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = track_files
    track = tmp_path / "capture.track-fake.mcap"
    assert main(["track", str(f.sequence), "--pred", str(f.pred), "-o", str(track)]) == 0
    capsys.readouterr()
    res_t = _eval(["--data", str(f.sequence), "--pred", str(track)], tmp_path / "t.json")
    text = capsys.readouterr().out
    assert "stored predictions (causal track of fake, 1 file): a prediction on 120 of 120" in text
    assert "3D error (mean / median / p95 distance)" in text and "xyz MAE (per axis)" in text
    assert "yaw / pitch / roll MAE" in text  # the track's orientation, though the model has none
    assert "every figure below covers users [1]: all users in --data" in text
    res_f = _eval(["--data", str(f.sequence), "--pred", str(f.pred)], tmp_path / "f.json")
    assert res_t["tracker"] == {"mode": "causal", "motion_model": "imu", "source_model": "fake"}
    assert res_t["users"] == [1] and res_t["predictions"] == [str(track)]
    ft, ff = res_t["fields"], res_f["fields"]
    assert ft["true_positives"] >= 110 and ff["true_positives"] == 120
    assert "ypr_rad" in ft and "ypr_rad" not in ff
    # The table's figures are those of the file's tips against the labels, on the TPs.
    with SequenceReader(track) as r:
        tips = np.array([p.best.tip_cam0_xyz for p in r.predictions()])
    err = np.linalg.norm(tips - f.truth[:, :3, 3], axis=1)
    e3 = ft["error_3d_m"]
    assert e3["n"] == ft["true_positives"] and e3["flagged_total"] == 0
    assert err.min() - 1e-9 <= e3["median"] <= err.max() + 1e-9
    assert res_f["fields"]["error_3d_m"]["mean"] == pytest.approx(
        np.linalg.norm(_tips(f.pred) - f.truth[:, :3, 3], axis=1).mean(), rel=1e-6
    )
    # The filter halves the fake detector's 3D error over the frames both cover.
    assert e3["mean"] < 0.6 * ff["error_3d_m"]["mean"]
    assert ft["xyz_m"]["z_mae"] < ff["xyz_m"]["z_mae"]
    assert max(ft["ypr_rad"][k] for k in ("yaw_mae", "pitch_mae", "roll_mae")) < 0.15


def _tips(path: Path) -> np.ndarray:
    with SequenceReader(path) as r:
        return np.array([p.best.tip_cam0_xyz for p in r.predictions()])


def test_eval_refuses_a_track_of_another_recording(
    track_files: TrackFiles, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = track_files
    other = write_track_files(tmp_path, seed=9)
    js = tmp_path / "e.json"
    argv = ["eval", "--data", str(f.sequence), "--pred", str(other.pred), "--json", str(js)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    line = [x for x in err.splitlines() if "error" in x]
    assert len(line) == 1 and "Traceback" not in err
    assert str(other.pred) in line[0] and f"sequence {other.sequence_id}" in line[0]
    assert "not among the --data recordings" in line[0]
    assert not js.exists()
    # Two files of different models: one model at a time.
    argv = ["eval", "--data", str(f.sequence), str(other.sequence), "--pred", str(f.pred)]
    track = tmp_path / "other.track.mcap"
    assert main(["track", str(other.sequence), "--pred", str(other.pred), "-o", str(track)]) == 0
    capsys.readouterr()
    assert main([*argv, str(track)]) == 2
    assert "score one model at a time" not in (err := capsys.readouterr().err)
    assert "evaluate one model at a time" in err and "prediction.model" in err
    # A labelled recording where a predictions file is expected.
    assert main(["eval", "--data", str(f.sequence), "--pred", str(f.sequence)]) == 2
    assert "not a predictions file" in capsys.readouterr().err


def test_predictions_files_are_indexed_one_per_sequence_one_model(
    track_files: TrackFiles, tmp_path: Path
) -> None:
    """The index behind ``score --pred`` and ``eval --pred``: refusals name the file."""
    from inspector.errors import InputError
    from inspector.recording.pairing import predictions_by_sequence
    from inspector.review.stored import StoredPredictions

    f = track_files
    track = tmp_path / "t.mcap"
    assert main(["track", str(f.sequence), "--pred", str(f.pred), "-o", str(track)]) == 0
    index = predictions_by_sequence([f.pred])
    assert list(index) == [f.sequence_id] and index[f.sequence_id].model == "fake"
    with pytest.raises(InputError, match="a second predictions file for sequence") as exc:
        predictions_by_sequence([f.pred, track])
    assert str(track) in str(exc.value)
    other = write_track_files(tmp_path, seed=3)
    other_track = tmp_path / "o.mcap"
    assert (
        main(["track", str(other.sequence), "--pred", str(other.pred), "-o", str(other_track)]) == 0
    )
    with pytest.raises(InputError, match="score one model at a time"):
        StoredPredictions([f.pred, other_track])
    with pytest.raises(InputError, match="no such file"):
        predictions_by_sequence([tmp_path / "missing.mcap"])
    assert StoredPredictions([track, other_track]).name == "track-fake"

"""``inspector score --pred``: a track is queued for review like any model (real SQLite)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from inspector.cli import main
from inspector.recording import SequenceReader
from inspector.review.store import ReviewStore

from .conftest import TrackFiles, write_track_files


def test_score_reads_a_track_file(
    track_files: TrackFiles, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = track_files
    track = tmp_path / "capture.track-fake.mcap"
    assert main(["track", str(f.sequence), "--pred", str(f.pred), "-o", str(track)]) == 0
    db = tmp_path / "review.sqlite"
    assert main(["score", str(f.sequence), "--pred", str(track), "--db", str(db)]) == 0
    assert "120 kept frames (120 predicted, 0 already scored)" in capsys.readouterr().out
    assert main(["score", str(f.sequence), "--pred", str(f.pred), "--db", str(db)]) == 0
    with SequenceReader(track) as r:
        recs = {p.frame_index: p for p in r.predictions()}
    with ReviewStore(db) as store:
        (rec,) = store.recordings()
        names = {store.model(m)[0]: m for m in (1, 2)}
        assert set(names) == {"track-fake", "fake"}
        scores = store.scores(rec.id, names["track-fake"])
        assert len(scores) == 120
        for frame, err, xyz in scores[::20]:
            np.testing.assert_allclose(xyz, recs[frame].best.tip_cam0_xyz)
            truth = f.truth[frame, :3, 3]
            assert err == pytest.approx(np.linalg.norm(np.asarray(xyz) - truth) * 1000, abs=1e-6)
        detail = store.score_detail(rec.id, names["track-fake"], 60)
        assert detail.q_cam0_tip_wxyz is not None  # the review page draws its cube
        assert detail.box_xyxy[0] is not None and detail.box_xyxy[1] is not None
        # The per-frame model has no orientation.
        assert store.score_detail(rec.id, names["fake"], 60).q_cam0_tip_wxyz is None
        err_track = np.mean([e for _, e, _ in scores])
        err_frame = np.mean([e for _, e, _ in store.scores(rec.id, names["fake"])])
    assert err_track < err_frame


def test_score_refuses_predictions_of_another_sequence(
    track_files: TrackFiles, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    other = write_track_files(tmp_path, seed=9)
    db = tmp_path / "r.sqlite"
    code = main(["score", str(track_files.sequence), "--pred", str(other.pred), "--db", str(db)])
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith(
        f"inspector score: error: {track_files.sequence}: no --pred file for sequence "
        f"{track_files.sequence_id}; pass the predictions file made for this recording"
    )

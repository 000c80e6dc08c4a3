"""`inspector score` / `export` end to end: real recording, real (untrained) checkpoint."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from inspector.cli import main
from inspector.review.predictor import CheckpointPredictor
from inspector.review.sources import RecordingSource
from inspector.review.store import ReviewStore

from .recordings import write_labelled


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory: pytest.TempPathFactory) -> Path:
    import torch

    from model.checkpoint import save_checkpoint
    from model.variants import build

    torch.manual_seed(0)

    p = tmp_path_factory.mktemp("ckpt") / "stereo3d.pt"
    save_checkpoint(p, build("stereo3d"))
    return p


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("rec") / "seq.mcap"
    write_labelled(p, 8)
    return p


def test_score_then_export_cli(
    ckpt: Path, recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    db = tmp_path / "review.sqlite"
    argv = ["score", str(recording), "--ckpt", str(ckpt), "--db", str(db), "--batch-size", "4"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "8 kept frames (8 predicted, 0 already scored)" in out
    pred = CheckpointPredictor(ckpt)  # the predictor the command used: 3D tips in cam0
    src = RecordingSource(recording)
    out3 = pred.bind(src.rig)(src.images([0, 1, 2]))
    src.close()
    tips = out3.tip_cam0_m
    assert tips.shape == (3, 3) and tips.dtype == np.float64
    assert out3.box_xyxy.shape == (3, 2, 4) and out3.score.shape == (3,)
    # stereo3d predicts position only: no orientation; boxes are in the recording's pixels
    assert np.isnan(out3.q_cam0_tip_wxyz).all()
    found = np.isfinite(out3.score)
    assert found.any()
    b0 = out3.box_xyxy[found, 0]
    assert (b0[:, 2] > b0[:, 0]).all() and (b0[:, 0] >= -0.5).all() and (b0[:, 2] <= 639.5).all()
    assert len(pred.checkpoint_sha256) == 64 and pred.name == "stereo3d"
    assert main(argv) == 0  # resumable: nothing predicted again
    assert "(0 predicted, 8 already scored)" in capsys.readouterr().out
    with ReviewStore(db) as s:
        rec = s.recordings()[0]
        (mid,) = {m for (m,) in s._read("SELECT id FROM models")}
        assert len(s.scores(rec.id, mid)) == 8  # every kept frame scored once
        # ...with what the review page draws: the predicted box and score (schema 2)
        detail = s.score_detail(rec.id, mid, 0)
        if found[0]:
            assert detail.score == pytest.approx(out3.score[0], rel=1e-6)
            assert np.allclose(detail.box_xyxy[0], out3.box_xyxy[0, 0])
        assert detail.q_cam0_tip_wxyz is None
        items = s.items(status="open")
        for it in items:  # whatever the untrained model flagged: call it valid...
            s.decide(it.id, "alice", "valid")
        # ...and judge a reviewer-made stretch of two frames invalid
        ts = dict(s.frames(rec.id))
        s.sync_items(
            rec.id,
            [
                dict(
                    frame_start=2,
                    frame_end=3,
                    ts_start_ns=ts[2],
                    ts_end_ns=ts[3],
                    rules=["tip_error"],
                    primary_rule="tip_error",
                    error_mm=99.0,
                    priority=9.0,
                )
            ],
            model_id=None,
        )
        it = s.claim_next("alice", "t")
        assert (it.frame_start, it.frame_end) == (2, 3)
        s.decide(it.id, "alice", "invalid", token="t")
        bad = {2, 3}
    assert main(["export", "--db", str(db), "-o", str(tmp_path / "cleaned")]) == 0
    manifest = json.loads((tmp_path / "cleaned" / "manifest.json").read_text())
    assert {e["frame_index"] for e in manifest["exclude"]} == bad
    # the model package's loader reads the same file
    from model.data import load_manifest as model_load_manifest

    m = model_load_manifest(tmp_path / "cleaned" / "manifest.json")
    assert len(m.exclude) == len(bad) and m.recordings == [recording.resolve()]
    # and the training data loader (what `inspector train --manifest` uses) drops exactly those
    from model.data import load_frames

    frames = load_frames([recording], manifest=m)
    assert set(frames.frame_index.tolist()) == set(range(8)) - bad


def test_bad_input_is_one_line(tmp_path: Path, recording: Path) -> None:
    def run(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "inspector.cli", *args],
            capture_output=True,
            text=True,
            timeout=60,
        )

    r = run("export", "--db", str(tmp_path / "missing.sqlite"), "-o", str(tmp_path / "o"))
    assert r.returncode == 2 and "no review database" in r.stderr and "Traceback" not in r.stderr
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    r = run(
        "score",
        str(recording),
        "--ckpt",
        str(tmp_path / "bad.pt"),
        "--db",
        str(tmp_path / "r.sqlite"),
    )
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "bad.pt" in r.stderr


def test_the_predictor_leaves_torch_threads_as_it_found_them(ckpt: Path, recording: Path) -> None:
    import torch

    before = torch.get_num_threads()
    want = 1 if before != 1 else 2
    pred = CheckpointPredictor(ckpt, threads=want)
    assert torch.get_num_threads() == before  # constructing changes nothing
    src = RecordingSource(recording)
    try:
        seen = []
        real = pred.model.forward

        def spy(x):  # the count the network runs with
            seen.append(torch.get_num_threads())
            return real(x)

        pred.model.forward = spy
        pred.bind(src.rig)(src.images([0, 1]))
    finally:
        src.close()
    assert seen == [want] and torch.get_num_threads() == before
    assert pred.parts.postprocess.detections_per_img == 5  # the shared post-processor untouched


def test_score_without_a_model_or_an_imu_says_what_is_missing(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    db = tmp_path / "review.sqlite"
    assert main(["score", str(recording), "--no-model", "--db", str(db)]) == 0
    out = capsys.readouterr().out
    assert "evidence none; missing evidence: no /imu/controller, no model (--no-model)" in out
    with ReviewStore(db) as s:
        rec = s.recordings()[0]
        stored = s.evidence(rec.id)
        assert stored is not None and len(stored) == 8
        assert set(stored.subset) == {"none"} and stored.model_id is None
        assert np.isnan(stored.evidence.imu_gyro_rad_s).all()  # missing, stored as NULL
        assert np.isnan(stored.evidence.model_mahalanobis).all()
        assert ((stored.probability >= 0) & (stored.probability <= 1)).all()
        assert s.scores(rec.id, -1) == []  # no model ran


def test_min_probability_orders_and_limits_the_queue(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = tmp_path / "faulty.mcap"
    write_labelled(rec, 30, label_offsets_m={12: 0.08, 20: 0.12, 21: 0.12})
    db = tmp_path / "review.sqlite"
    assert main(["score", str(rec), "--no-model", "--db", str(db), "--min-probability", "0"]) == 0
    with ReviewStore(db) as s:
        items = s.items(status="open")
        stored = s.evidence(s.recordings()[0].id)
    assert stored is not None
    # Probability 0 queues every frame, as one stretch per run of kept frames.
    assert sum(i.num_frames for i in items) == 30
    db2 = tmp_path / "review2.sqlite"
    assert main(["score", str(rec), "--no-model", "--db", str(db2), "--min-probability", "1"]) == 0
    with ReviewStore(db2) as s:
        assert s.items(status="open") == []
    p12 = stored.probability[12]
    assert p12 > np.median(stored.probability)  # the planted fault is more likely wrong
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "inspector.cli",
            "score",
            str(rec),
            "--no-model",
            "--db",
            str(db2),
            "--min-probability",
            "1.5",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert "--min-probability must be between 0 and 1, got 1.5" in r.stderr


def test_score_calibrate_refuses_a_capture_without_truth(recording: Path, tmp_path: Path) -> None:
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "inspector.cli",
            "score-calibrate",
            str(recording),
            "--no-model",
            "--db",
            str(tmp_path / "w.sqlite"),
            "-o",
            str(tmp_path / "cal.json"),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert "topic /truth/frame: no simulator truth" in r.stderr
    assert not (tmp_path / "cal.json").exists()

"""The model commands end to end on tiny labelled recordings (upscaled to the 320x240 input)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from inspector.cli import main
from inspector.recording.reader import SequenceReader

from .conftest import tiny_frames, write_labelled


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    (d / "data").mkdir()
    for u in range(3):
        write_labelled(d / "data" / f"u{u}.mcap", tiny_frames(4, seed=u, negatives=1), user=u)
    out = d / "run"
    rc = main(
        [
            "train",
            "--variant",
            "stereo3d",
            "--data",
            str(d / "data"),
            "--out",
            str(out),
            "--steps",
            "2",
            "--batch-size",
            "2",
            "--holdout",
            "1",
            "--threads",
            "1",
            "--checkpoint-every",
            "1",
            "--rerun",
            str(d / "train.rrd"),
        ]
    )
    assert rc == 0
    return d, out


def test_train_writes_checkpoints_and_the_run_description(run):
    d, out = run
    info = json.loads((out / "run.json").read_text())
    assert info["test_users"] == [2] and info["train_users"] == [0, 1]
    assert (out / "last.pt").exists() and (out / "step_000002.pt").exists()
    assert (d / "train.rrd").stat().st_size > 0


def test_eval_prints_the_tables_and_writes_json(run, capsys):
    d, out = run
    js = d / "eval.json"
    assert (
        main(
            [
                "eval",
                "--ckpt",
                str(out / "last.pt"),
                "--data",
                str(d / "data"),
                "--json",
                str(js),
                "--threads",
                "1",
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "paper mAP" in text and "IoU>0.05" in text
    assert "every figure below covers users [2]: held out in training" in text
    res = json.loads(js.read_text())
    assert res["users"] == [2]  # the checkpoint's held-out user
    assert res["users_role"] == "held out in training"
    assert res["frames"] == 4 and set(res["detection"]) == {"0.05", "0.25", "0.5"}
    d5 = res["detection"]["0.05"]
    assert d5["tp"] + d5["fp"] + d5["tn"] + d5["fn"] == 4


def test_eval_refuses_data_without_the_held_out_users(run, tmp_path, capsys):
    d, out = run
    js = tmp_path / "eval.json"
    training_only = [str(d / "data" / "u0.mcap"), str(d / "data" / "u1.mcap")]
    argv = ["eval", "--ckpt", str(out / "last.pt"), "--data", *training_only, "--json", str(js)]
    assert main([*argv, "--threads", "1"]) == 2
    text = capsys.readouterr().err
    err = [line for line in text.splitlines() if "error" in line]
    assert len(err) == 1 and "Traceback" not in text  # after the loading's progress lines
    assert "none of the checkpoint's held-out users [2] is in --data" in err[0]
    assert "(users there: [0, 1])" in err[0]
    assert not js.exists()
    # Naming training users explicitly works, and the figures say what they are.
    assert main([*argv, "--threads", "1", "--users", "0"]) == 0
    text = capsys.readouterr().out
    assert "every figure below covers users [0]: chosen with --users" in text
    assert json.loads(js.read_text())["users"] == [0]


@pytest.mark.parametrize("runtime", ["torch", "onnx"])
def test_predict_writes_a_predictions_file_keyed_by_frame_timestamps(run, runtime):
    d, out = run
    src = d / "data" / "u0.mcap"
    before = src.read_bytes()
    pred = d / f"u0.pred-{runtime}.mcap"
    assert (
        main(
            [
                "predict",
                str(src),
                "--ckpt",
                str(out / "last.pt"),
                "-o",
                str(pred),
                "--runtime",
                runtime,
                "--top-k",
                "3",
                "--threads",
                "1",
            ]
        )
        == 0
    )
    assert src.read_bytes() == before
    with SequenceReader(src) as s, SequenceReader(pred) as p:
        assert p.kind == "predictions" and p.sequence_id == s.sequence_id
        meta = p.metadata["prediction"]
        assert meta["variant"] == "stereo3d" and meta["runtime"] == runtime
        assert len(meta["checkpoint_sha256"]) == 64
        recs = list(p.json_messages("/pred/frame"))
        assert [t for t, _ in recs] == [int(t) for t in s.timestamps_ns]
    r = recs[0][1]
    assert r["frame_index"] == 0 and len(r["detections"]) == 3
    assert r["score"] == r["detections"][0]["score"]
    assert set(r["detections"][0]["fields"]) >= {"tip_uv0", "tip_z0", "tip_uv1", "tip_z1"}
    assert len(r["tip_cam0_xyz"]) == 3 and r["q_cam0_tip_xyzw"] is None
    box = np.array(r["box_xyxy"])
    assert np.all(box >= -0.5) and box[2] <= 127.5 and box[3] <= 95.5  # recording pixels


def test_bad_checkpoints_and_inputs_exit_2_with_one_line(run, tmp_path, capsys):
    d, out = run
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    assert main(["export-onnx", "--ckpt", str(bad), "-o", str(tmp_path / "m.onnx")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.pt: not a readable checkpoint" in err[0]
    src = d / "data" / "u0.mcap"
    assert main(["predict", str(src), "--ckpt", str(out / "last.pt"), "-o", str(src)]) == 2
    assert "would overwrite its sequence" in capsys.readouterr().err
    assert (
        main(["export-onnx", "--ckpt", str(out / "last.pt"), "-o", str(tmp_path / "m.onnx")]) == 0
    )
    assert (tmp_path / "m.onnx").stat().st_size > 100_000


def _close(a, b, path="") -> None:
    """Two JSON results equal, floats to 1e-5 relative (stored predictions are float32)."""
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            _close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, float) or isinstance(b, float):
        assert a == pytest.approx(b, rel=1e-5, abs=1e-6, nan_ok=True), path
    else:
        assert a == b, path


def test_eval_of_stored_predictions_matches_eval_of_the_checkpoint(run, tmp_path, capsys):
    d, out = run
    src = d / "data" / "u2.mcap"  # the checkpoint's held-out user
    pred = tmp_path / "u2.pred-last.mcap"
    ckpt = str(out / "last.pt")
    assert main(["predict", str(src), "--ckpt", ckpt, "-o", str(pred), "--threads", "1"]) == 0
    a, b = tmp_path / "ckpt.json", tmp_path / "pred.json"
    assert main(["eval", "--ckpt", ckpt, "--data", str(src), "--json", str(a)]) == 0
    capsys.readouterr()
    # The held-out user's frames need its file; the other users' are left out unasked...
    data = ["--data", str(d / "data")]
    assert main(["eval", "--pred", str(pred), *data, "--users", "0,2"]) == 2
    err = capsys.readouterr().err
    assert "no --pred file for sequence" in err and "u0.mcap" in err and "Traceback" not in err
    # ... as the checkpoint the file names is at hand: its held-out user is chosen.
    assert main(["eval", "--pred", str(pred), *data, "--json", str(b)]) == 0
    text = capsys.readouterr().out
    assert "stored predictions (1 file): a prediction on 4 of 4 frames" in text
    assert "every figure below covers users [2]: held out in training" in text
    ra, rb = json.loads(a.read_text()), json.loads(b.read_text())
    assert rb["predictions"] == [str(pred)] and rb["checkpoint_sha256"] == ra["checkpoint_sha256"]
    _close(ra["detection"], rb["detection"])
    for key in ("true_positives", "uv0_px", "uv1_px", "xyz_m", "error_3d_m"):
        assert (key in ra["fields"]) == (key in rb["fields"]), key
        if key in ra["fields"]:
            _close(ra["fields"][key], rb["fields"][key], key)
    assert (ra["users"], ra["users_role"]) == (rb["users"], rb["users_role"])
    # A checkpoint's options make no sense with stored predictions: one line, exit 2.
    assert main(["eval", "--pred", str(pred), "--data", str(src), "--ckpt", ckpt]) == 2
    err = capsys.readouterr().err
    assert "--pred scores predictions already made: drop --ckpt" in err

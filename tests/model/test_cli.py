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

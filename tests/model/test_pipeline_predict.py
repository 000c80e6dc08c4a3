"""Warm starts across variants, and prediction files of the stereo-tip variant read back typed."""

from __future__ import annotations

import numpy as np
import pytest

from inspector.errors import ModelError
from inspector.recording.reader import SequenceReader
from model.checkpoint import load_parts, save_checkpoint
from model.pipeline import run_training, warm_start
from model.predict import predict_recording
from model.train import TrainConfig
from model.variants import ModelConfig, build

from .conftest import TINY_SIZE, tiny_config, tiny_frames, write_labelled


def test_warm_start_from_another_variant_takes_the_shared_tensors(tmp_path):
    src = build(tiny_config("stereo3d"))
    save_checkpoint(tmp_path / "s3.pt", src, extra={"test_users": [2]})
    dst = build(tiny_config("stereo-tri-raybinned"))
    info = warm_start(dst, tmp_path / "s3.pt")
    own = dst.model.state_dict()
    theirs = src.model.state_dict()
    for k in ("backbone.stages.0.0.0.weight", "bbox_head.layers.0.3.weight"):
        np.testing.assert_array_equal(own[k].numpy(), theirs[k].numpy())
    # Only the field head's last layers (sized by the fields) stay fresh.
    assert info["tensors_fresh"] and all(
        k.startswith("field_head.") and k.split(".")[-2] == "3" for k in info["tensors_fresh"]
    )
    assert info["variant"] == "stereo3d" and info["test_users"] == [2]
    with pytest.raises(ModelError, match="sees 2 channel"):
        warm_start(build(tiny_config("2d")), tmp_path / "s3.pt")


def test_a_warm_start_that_saw_the_test_users_is_refused(tmp_path):
    # run_training builds the variant at the frames' size with the default boxes.
    s3 = build(ModelConfig("stereo3d", image_size=TINY_SIZE))
    save_checkpoint(tmp_path / "s3.pt", s3, extra={"test_users": [1]})
    frames = tiny_frames(12, users=3)
    with pytest.raises(ModelError, match="not trained with the test users \\[2\\] held out"):
        run_training(
            "stereo-tri",
            frames,
            tmp_path / "run",
            config=TrainConfig(steps=1, batch_size=2),
            test_users=[2],
            init=tmp_path / "s3.pt",
            progress=False,
        )


def test_stereo_tri_prediction_files_read_back_as_typed_records(tmp_path):
    frames = tiny_frames(5, seed=3, negatives=1)
    src = tmp_path / "seq.mcap"
    write_labelled(src, frames)
    parts = build(tiny_config("stereo-tri-raybinned"))
    save_checkpoint(tmp_path / "m.pt", parts)
    parts, _ = load_parts(tmp_path / "m.pt")
    out = tmp_path / "seq.pred-tri.mcap"
    n = predict_recording(parts, src, out, model_name="tri", top_k=2)
    assert n == 5
    with SequenceReader(out) as r:
        preds = list(r.predictions())
        raw = [o for _, o in r.json_messages("/pred/frame")]
    assert len(preds) == 5 and all(len(p.detections) == 2 for p in preds)
    for p, o in zip(preds, raw, strict=True):
        best = p.best
        assert best.tip_flag in ("", "non_finite", "outside_fov", "behind_camera", "too_far")
        assert o["tip_flag"] == best.tip_flag  # the top level repeats the best detection
        assert set(best.tip_uv) == {0, 1}
        assert best.other_fields["depth_source"] in ("fused", "triangulated", "regressed")
        assert best.q_cam0_tip_xyzw is not None and best.ypr_cam0_tip is not None
        assert {"yaw_bin", "pitch_bin", "roll_bin"} <= set(best.other_fields)
        if best.tip_cam0_xyz is not None and best.tip_flag == "":
            # tip_z0 is the z of the lifted tip, and its range the depth the model used.
            assert best.tip_z[0] == pytest.approx(best.tip_cam0_xyz[2], abs=1e-9)
            rng = best.other_fields["tip_range_m"]
            assert np.linalg.norm(best.tip_cam0_xyz) == pytest.approx(rng, rel=1e-9)

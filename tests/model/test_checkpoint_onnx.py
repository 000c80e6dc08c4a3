from __future__ import annotations

import numpy as np
import pytest
import torch

from inspector.errors import ModelError
from model.checkpoint import load_parts, save_checkpoint
from model.onnx_export import OnnxRuntime, export_onnx
from model.variants import VARIANTS, build

from .conftest import tiny_config


def test_checkpoint_round_trip_and_bad_checkpoints(tmp_path):
    parts = build(tiny_config("stereo3d"))
    path = tmp_path / "m.pt"
    save_checkpoint(path, parts)
    back, payload = load_parts(path, expected_variant="stereo3d")
    assert payload["format"] == "hmd-ssdaf" and payload["version"] == 1
    x = torch.rand(1, 2, 48, 64)
    parts.model.eval()
    torch.testing.assert_close(back.model(x).field_regression, parts.model(x).field_regression)
    with pytest.raises(ModelError, match="of variant 'stereo3d', expected '2d'"):
        load_parts(path, expected_variant="2d")
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(path.read_bytes()[:2000])
    with pytest.raises(ModelError, match="corrupt.pt: not a readable checkpoint"):
        load_parts(corrupt)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    with pytest.raises(ModelError, match="not an hmd-ssdaf checkpoint"):
        load_parts(other)
    with pytest.raises(ModelError, match="checkpoint not found"):
        load_parts(tmp_path / "absent.pt")
    # A checkpoint whose weights belong to another variant than it claims.
    d = torch.load(path, weights_only=True)
    d["variant"] = d["config"]["variant"] = "2d"
    torch.save(d, other)
    with pytest.raises(ModelError, match="weights do not fit variant '2d'"):
        load_parts(other)


@pytest.mark.parametrize("variant", ["stereo3d", "3d-binned27"])
def test_onnx_runtime_matches_torch(tmp_path, variant):
    parts = build(tiny_config(variant))
    parts.model.eval()
    path = export_onnx(parts, tmp_path / "m.onnx")
    rt = OnnxRuntime(path)
    assert rt.config["variant"] == variant
    x = torch.rand(3, parts.model.in_channels, 48, 64)
    with torch.no_grad():
        ref = parts.model(x)
    got = rt(x)
    for a, b in zip(ref, got, strict=True):
        np.testing.assert_allclose(b.numpy(), a.numpy(), rtol=1e-4, atol=1e-4)
    da = parts.postprocess(ref, parts.model.anchors)
    db = parts.postprocess(got, parts.model.anchors)
    assert da[0].anchor_idxs.tolist() == db[0].anchor_idxs.tolist()


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_every_variant_trains_a_few_steps_and_round_trips_through_onnx(tmp_path, variant, frames):
    """Train 3 steps, save, reload, export: onnxruntime gives the torch outputs, the same
    detections and the same lifted tips and orientations."""
    from inspector.geometry.rig import StereoRig
    from model.inference import lift_detection
    from model.train import TrainConfig, train

    parts = build(tiny_config(variant))
    cfg = TrainConfig(steps=3, batch_size=4, checkpoint_every=3, log_every=1, augment=False)
    res = train(parts, frames, tmp_path / "run", config=cfg, progress=False)
    assert res.step == 3 and all(np.isfinite(h["loss"]) for h in res.history if "loss" in h)
    back, _ = load_parts(tmp_path / "run" / "last.pt", expected_variant=variant)
    path = export_onnx(back, tmp_path / "m.onnx")
    rt = OnnxRuntime(path)
    x, _ = frames.batch([0, 1], stereo=back.stereo)
    with torch.no_grad():
        ref = back.model(x)
    got = rt(x)
    for a, b in zip(ref, got, strict=True):
        np.testing.assert_allclose(b.numpy(), a.numpy(), rtol=1e-4, atol=1e-4)
    rig = StereoRig.from_dict(frames.sequences[0].rig)
    da = back.postprocess(ref, back.model.anchors, top_k=2)[0]
    db = back.postprocess(got, back.model.anchors, top_k=2)[0]
    assert da.anchor_idxs.tolist() == db.anchor_idxs.tolist()
    la, lb = lift_detection(back, da, 0, rig), lift_detection(back, db, 0, rig)
    assert la.tip_flag == lb.tip_flag and la.tip_uv.keys() == lb.tip_uv.keys()
    for c in la.tip_uv:
        np.testing.assert_allclose(la.tip_uv[c], lb.tip_uv[c], atol=1e-3)
    if la.tip_cam0_xyz is not None and la.tip_valid:
        np.testing.assert_allclose(la.tip_cam0_xyz, lb.tip_cam0_xyz, atol=1e-3)
    assert (la.R_cam0_tip is None) == (lb.R_cam0_tip is None)
    if not back.has_orientation:
        assert la.R_cam0_tip is None
    elif la.R_cam0_tip is not None:
        np.testing.assert_allclose(la.R_cam0_tip, lb.R_cam0_tip, atol=1e-3)


def test_a_sub_variant_derived_from_a_trained_one_gives_the_same_tips():
    from inspector.geometry.rig import StereoRig
    from model.checkpoint import derive_parts
    from model.inference import lift_detection

    from .conftest import tiny_frames

    frames = tiny_frames(4)
    src = build(tiny_config("stereo-tri-raybinned"))
    torch.manual_seed(0)
    for p in src.model.field_head.parameters():  # not the zero-ish initial outputs
        p.data.normal_(0, 0.1)
    src.model.eval()
    dst = derive_parts(src, "stereo-tri")
    assert dst.field_coder.num_fields == 8 and not dst.has_orientation
    x, _ = frames.batch([0, 1], stereo=True)
    with torch.no_grad():
        a, b = src.model(x), dst.model(x)
    torch.testing.assert_close(b.field_regression, a.field_regression[..., :8])
    torch.testing.assert_close(b.cls_logits, a.cls_logits)
    rig = StereoRig.from_dict(frames.sequences[0].rig)
    da = src.postprocess(a, src.anchors, top_k=1)[0]
    db = dst.postprocess(b, dst.anchors, top_k=1)[0]
    la, lb = lift_detection(src, da, 0, rig), lift_detection(dst, db, 0, rig)
    np.testing.assert_array_equal(la.tip_uv[1], lb.tip_uv[1])
    assert la.R_cam0_tip is not None and lb.R_cam0_tip is None
    with pytest.raises(ModelError, match="lacks"):
        derive_parts(dst, "stereo-tri-raybinned")

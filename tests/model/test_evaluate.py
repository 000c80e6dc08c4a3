from __future__ import annotations

import numpy as np
import torch

from inspector.geometry.rig import StereoRig
from model.evaluate import evaluate_detections
from model.postprocess import Detections
from model.triangulation import triangulate_detections
from model.variants import build

from .conftest import tiny_config, tiny_frames


def _consistent_frames():
    """Tiny frames whose tips are the projections of their 3D tips (tip_uv, tip_z, T agree)."""
    frames = tiny_frames(8, seed=5, negatives=2)
    rig = StereoRig.from_dict(frames.sequences[0].rig)
    rng = np.random.default_rng(0)
    for i in range(len(frames)):
        p = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(0.3, 0.8)])
        frames.T_cam0_tip[i, :3, 3] = p
        proj = rig.project_both(p[None])
        frames.tip_uv[i, 0], frames.tip_uv[i, 1] = proj.uv0[0], proj.uv1[0]
        frames.tip_z[i, 0] = p[2]
        frames.tip_z[i, 1] = (rig.T_cam1_cam0[:3, :3] @ p + rig.T_cam1_cam0[:3, 3])[2]
    return frames


def _detections(frames, *, cam: int, score: float, shift_px: float = 0.0):
    dets = []
    for i in range(len(frames)):
        box = frames.box_xyxy[i, 0] if frames.has_box[i, 0] else np.array([1.0, 1, 9, 9])
        s = score if frames.has_box[i, 0] else 1e-6
        fields = {
            "tip_uv0": torch.tensor(frames.tip_uv[i, cam][None] + shift_px),
            "tip_z0": torch.tensor([frames.tip_z[i, 0]]),
            "tip_uv1": torch.tensor(frames.tip_uv[i, 1][None]),
            "tip_z1": torch.tensor([frames.tip_z[i, 1]]),
        }
        dets.append(
            Detections(
                torch.tensor(box[None], dtype=torch.float32),
                torch.tensor([s]),
                torch.tensor([0]),
                fields,
            )
        )
    return dets


def test_perfect_detections_give_perfect_tables():
    frames = _consistent_frames()
    parts = build(tiny_config("stereo3d"))
    res = evaluate_detections(parts, frames, _detections(frames, cam=0, score=0.9))
    for t in ("0.05", "0.25", "0.5"):
        d = res["detection"][t]
        assert (d["tp"], d["fp"], d["tn"], d["fn"]) == (6, 0, 2, 0)
        assert d["paper_map"] == 1.0 and d["ap"] == 1.0
    f = res["fields"]
    assert f["true_positives"] == 6
    assert f["uv0_px"]["mae"] < 1e-6 and f["uv1_px"]["mae"] < 1e-6
    assert f["xyz_m"]["mae"] < 1e-6


def test_uv_errors_are_reported_in_pixels_of_the_640x480_image():
    frames = _consistent_frames()
    parts = build(tiny_config("stereo3d"))
    res = evaluate_detections(parts, frames, _detections(frames, cam=0, score=0.9, shift_px=1.0))
    # 1 px at the 64 px wide tiny input is 10 px of a 640 px wide image.
    assert abs(res["fields"]["uv0_px"]["mae"] - 10.0) < 1e-6


def test_triangulating_exact_tips_recovers_the_3d_tip():
    frames = _consistent_frames()
    d0 = _detections(frames, cam=0, score=0.9)
    d1 = _detections(frames, cam=1, score=0.9)
    xyz = triangulate_detections(frames, d0, d1)
    np.testing.assert_allclose(xyz, frames.T_cam0_tip[:, :3, 3], atol=1e-6)
    parts = build(tiny_config("2d"))
    res = evaluate_detections(parts, frames, d0, xyz_override=xyz)
    assert res["fields"]["xyz_m"]["mae"] < 1e-6


def test_run_evaluation_of_the_triangulation_baseline(tmp_path):
    from model.checkpoint import save_checkpoint
    from model.pipeline import run_evaluation

    frames = _consistent_frames()
    parts = build(tiny_config("2d"))
    save_checkpoint(tmp_path / "2d.pt", parts, extra={"test_users": [1]})
    res = run_evaluation(tmp_path / "2d.pt", frames, triangulate=True, batch_size=4)
    assert res["model"] == "SSD-AF-2D x2 + triangulation"
    assert res["users"] == [1] and res["frames"] == int((frames.users == 1).sum())
    assert len(res["checkpoint_sha256"]) == 64
    assert set(res["detection"]) == {"0.05", "0.25", "0.5"}


def test_frames_where_nothing_triangulates_are_counted_as_misses_not_dropped():
    frames = _consistent_frames()
    d0 = _detections(frames, cam=0, score=0.9)
    res = evaluate_detections(
        build(tiny_config("2d")), frames, d0, xyz_override=np.full((len(frames), 3), np.nan)
    )
    assert res["fields"]["xyz_m"]["n"] == 0 and np.isnan(res["fields"]["xyz_m"]["mae"])
    e = res["fields"]["error_3d_m"]
    assert e["n"] == 6 and e["valid"] == 0 and e["flagged"] == {"non_finite": 6}
    assert np.isnan(e["mean"]) and e["median"] == np.inf and e["p95"] == np.inf
    assert e["over_30mm"] == 6 and e["over_30mm_share"] == 1.0

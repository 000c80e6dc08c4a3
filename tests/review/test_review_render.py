"""The review page's pictures: GT and predicted cube, box and tip on both fisheye images."""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np
import pytest

from inspector.geometry.rig import default_rig
from inspector.recording.records import FrameLabel
from inspector.review import render
from inspector.review.scoring import score_recording
from inspector.review.sources import RecordingSource
from inspector.review.store import ReviewStore

from .recordings import BlobModel, cam_label, tip_pose, write_labelled


def _near(img: np.ndarray, colour, pts: np.ndarray, *, r: int = 1, tol: int = 50) -> float:
    """Fraction of the points ``pts`` (N, 2) with a pixel of ``colour`` within ``r`` pixels."""
    h, w = img.shape[:2]
    hits = 0
    for u, v in np.round(pts).astype(int):
        patch = img[max(v - r, 0) : min(v + r + 1, h), max(u - r, 0) : min(u + r + 1, w)]
        d = np.abs(patch.astype(int) - np.asarray(colour)).max(axis=-1)
        hits += bool((d < tol).any())
    return hits / len(pts)


def _edge_points(box, n: int = 40) -> np.ndarray:
    """Points along the four edges of a box (x0, y0, x1, y1)."""
    x0, y0, x1, y1 = box
    t = np.linspace(0.1, 0.9, n // 4)
    return np.concatenate(
        [
            np.stack([x0 + t * (x1 - x0), np.full_like(t, y0)], 1),
            np.stack([x0 + t * (x1 - x0), np.full_like(t, y1)], 1),
            np.stack([np.full_like(t, x0), y0 + t * (y1 - y0)], 1),
            np.stack([np.full_like(t, x1), y0 + t * (y1 - y0)], 1),
        ]
    )


def _label(rig, i: int = 3) -> FrameLabel:
    T = tip_pose(i)
    return FrameLabel.from_json(
        {
            "frame_index": i,
            "timestamp_ns": 0,
            "kept": True,
            "reasons": [],
            "T_cam0_tip": T.ravel().tolist(),
            "cams": [cam_label(rig, T, 0), cam_label(rig, T, 1)],
        }
    )


@pytest.mark.parametrize("cam", [0, 1])
def test_predicted_box_cube_and_tip_are_drawn(cam: int) -> None:
    rig = default_rig()
    label = _label(rig)
    img = np.full((rig.cam0.height, rig.cam0.width), 30, np.uint8)
    pred = label.tip_cam0 + [0.06, 0.0, 0.0]
    gt_box = label.cams[cam].box_xyxy
    box = (gt_box[0] + 150.0, gt_box[1] + 20.0, gt_box[2] + 150.0, gt_box[3] + 20.0)
    args = dict(label=label, pred_tip_cam0_m=pred, rig=rig)
    with_box = render.draw_overlays(img, cam, pred_box_xyxy=box, **args)
    without = render.draw_overlays(img, cam, **args)
    assert _near(with_box, render.PRED, _edge_points(box)) > 0.9
    assert _near(without, render.PRED, _edge_points(box)) < 0.3
    # the GT box stays green (where the predicted cube does not cross it), and the predicted
    # cube (GT orientation, predicted position) is drawn in the prediction colour
    assert _near(with_box, render.GT, _edge_points(gt_box)) > 0.6
    no_pred = render.draw_overlays(img, cam, label=label, pred_tip_cam0_m=None, rig=rig)
    pred_px = (np.abs(without.astype(int) - render.PRED).max(-1) < 50).sum()
    assert pred_px > 200 and (np.abs(no_pred.astype(int) - render.PRED).max(-1) < 50).sum() == 0
    T, source = render.pred_T_cam0_tip(pred, None, label)
    assert source == "ground truth"
    assert np.allclose(T[:3, :3], label.T_cam0_tip[:3, :3])
    assert np.allclose(T[:3, 3], pred)


def test_predicted_orientation_is_used_when_the_variant_has_one() -> None:
    rig = default_rig()
    label = _label(rig)
    pred = label.tip_cam0
    q = (np.cos(np.pi / 8), 0.0, 0.0, np.sin(np.pi / 8))  # 45 degrees about z
    T, source = render.pred_T_cam0_tip(pred, q, label)
    assert source == "predicted"
    assert np.allclose(T[:3, :3] @ [1, 0, 0], [np.sqrt(0.5), np.sqrt(0.5), 0])
    img = np.full((rig.cam0.height, rig.cam0.width), 30, np.uint8)
    a = render.draw_overlays(img, 0, label=label, pred_tip_cam0_m=pred, rig=rig)
    b = render.draw_overlays(
        img, 0, label=label, pred_tip_cam0_m=pred, rig=rig, pred_q_cam0_tip_wxyz=q
    )
    assert not np.array_equal(a, b)  # the rotated cube is drawn elsewhere
    legend = render.frame_legend(
        orientation_source=source, score=0.9, has_box=[True, True], model="m"
    )
    assert "predicted position and orientation" in legend and "score 0.90" in legend


def test_stored_prediction_is_drawn_on_both_images(tmp_path: Path) -> None:
    rec = tmp_path / "seq.mcap"
    write_labelled(rec, 10, label_offsets_m={4: 0.06})
    src = RecordingSource(rec)
    try:
        with ReviewStore(tmp_path / "review.sqlite", create=True) as store:
            score_recording(store, src, BlobModel(src.rig), batch_size=4, min_probability=0.0)
            (item,) = [i for i in store.items(status="open") if i.frame_start <= 4 <= i.frame_end]
            detail = store.score_detail(item.recording_id, item.model_id, 4)
            # the box the detector found in each camera is stored, in the recording's pixels
            for cam in (0, 1):
                x0, y0, x1, y1 = detail.box_xyxy[cam]
                u, v = cam_label(src.rig, tip_pose(4), cam)["tip_uv"]  # the image's true tip
                assert x0 < u < x1 and y0 < v < y1 and 8 <= x1 - x0 <= 14
            assert detail.score == pytest.approx(1.0) and detail.q_cam0_tip_wxyz is None
            over0, over1, legend = render.frame_overlays(store, src, item, 4)
            plain0, plain1 = (
                render.draw_overlays(
                    src.pair(4)[c], c, label=src.label(4), pred_tip_cam0_m=None, rig=src.rig
                )
                for c in (0, 1)
            )
    finally:
        src.close()
    for over, plain, box in zip((over0, over1), (plain0, plain1), detail.box_xyxy, strict=True):
        assert over.shape == (src.rig.cam0.height, src.rig.cam0.width, 3)
        # the predicted box is outlined in the prediction colour (the error segment and the
        # tip cross cross it here and there); without the prediction nothing there is orange
        assert _near(over, render.PRED, _edge_points(box)) >= 0.75
        assert _near(plain, render.PRED, _edge_points(box)) == 0.0
    # the model's name comes from the database: escaped (shown as "blob-detector")
    assert "ground-truth orientation" in legend and "blob&#45;detector" in legend
    assert "blob-detector" in html.unescape(legend)
    assert "detection score 1.00" in legend and "no predicted box" not in legend
    no_box = render.frame_legend(
        orientation_source="", score=None, has_box=[True, False], model="m"
    )
    assert "no predicted box for cam1" in no_box and "orientation" not in no_box

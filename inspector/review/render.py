"""Pictures of one review item: fisheye images with overlays, hand crop, filmstrip. Pure numpy/cv2
(:func:`frame_overlays` reads the stored prediction from the review database).

Overlay geometry comes from :mod:`inspector.views.overlays` (fisheye-correct cube edges); this
module only rasterises it onto the images for the review page. Colours follow
:mod:`inspector.views.style`: ground truth green, the prediction orange, the error vector red
(cube, box and tip for both).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
from numpy.typing import NDArray

from inspector.geometry.rig import StereoRig
from inspector.geometry.transforms import R_from_q_wxyz, se3_apply
from inspector.recording.records import FrameLabel
from inspector.views.draw import draw_overlay, draw_segment
from inspector.views.overlays import (
    HAND_CUBE_CORNERS_TIP,
    cube_edge_indices,
    hand_cube_overlay,
)
from inspector.views.scene import Overlay2D
from inspector.views.style import (
    ERROR_COLOR,
    GT_STYLE,
    LegendRow,
    legend_markdown,
    prediction_style,
)

if TYPE_CHECKING:
    from .store import Item, ReviewStore

GT = GT_STYLE.color
PRED_STYLE = prediction_style(0, "model")
PRED = PRED_STYLE.color
ERR = ERROR_COLOR


def _bgr_safe(image: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """(H, W) mono8 or (H, W, 3) -> a writable (H, W, 3) RGB copy."""
    img = np.asarray(image)
    if img.ndim == 2:
        return np.repeat(img[:, :, None], 3, axis=2).copy()
    return np.ascontiguousarray(img[:, :, :3]).copy()


def pred_T_cam0_tip(
    pred_tip_cam0_m: Sequence[float] | NDArray[np.float64] | None,
    pred_q_cam0_tip_wxyz: Sequence[float] | NDArray[np.float64] | None,
    label: FrameLabel | None,
) -> tuple[NDArray[np.float64] | None, str]:
    """(4, 4) pose to draw the predicted hand cube at, and where its orientation comes from.

    The position is the predicted tip; the orientation is the prediction's where the variant
    predicts one (``"predicted"``), else the label's (``"ground truth"``: position-only
    variants). Returns (None, "") when there is no predicted tip, or no orientation at all.
    """
    if pred_tip_cam0_m is None or not np.isfinite(np.asarray(pred_tip_cam0_m, float)).all():
        return None, ""
    T = np.eye(4)
    T[:3, 3] = np.asarray(pred_tip_cam0_m, dtype=np.float64)
    if pred_q_cam0_tip_wxyz is not None and np.isfinite(pred_q_cam0_tip_wxyz).all():
        T[:3, :3] = R_from_q_wxyz(np.asarray(pred_q_cam0_tip_wxyz, dtype=np.float64))
        return T, "predicted"
    if label is not None:
        T[:3, :3] = label.T_cam0_tip[:3, :3]
        return T, "ground truth"
    return None, ""


def cube_segments(
    T_cam0_tip: NDArray[np.floating], corners_tip: NDArray[np.floating] = HAND_CUBE_CORNERS_TIP
) -> NDArray[np.float32]:
    """(12, 2, 3) float32, metres, in cam0: the hand cube's edges at pose ``T_cam0_tip`` (4, 4).

    The 3D scene's counterpart of the image overlay (the same cube: ``corners_tip``, (8, 3)
    metres in the tip frame, the recording's ``RecordingSource.hand_cube_tip``).
    """
    T = np.asarray(T_cam0_tip, dtype=np.float64).reshape(4, 4)
    c = np.asarray(corners_tip, dtype=np.float64)
    corners = c @ T[:3, :3].T + T[:3, 3]
    return corners[cube_edge_indices(c)].astype(np.float32)


def draw_overlays(
    image: NDArray[np.uint8],
    cam: int,
    *,
    label: FrameLabel | None,
    pred_tip_cam0_m: Sequence[float] | NDArray[np.float64] | None,
    rig: StereoRig | None,
    pred_box_xyxy: Sequence[float] | NDArray[np.float64] | None = None,
    pred_q_cam0_tip_wxyz: Sequence[float] | NDArray[np.float64] | None = None,
    thickness: int = 1,
    corners_tip: NDArray[np.floating] = HAND_CUBE_CORNERS_TIP,
) -> NDArray[np.uint8]:
    """One fisheye image (H, W) uint8 with the GT and the predicted cube, box and tip drawn.

    Ground truth in green (``GT_STYLE``), the prediction in the first prediction colour
    (``prediction_style(0, ...)``), the error segment GT tip -> predicted tip in red. Both
    cubes are projected with the fisheye model (``overlays.hand_cube_overlay``);
    the predicted cube sits at the predicted tip with the predicted orientation, or the label's
    when ``pred_q_cam0_tip_wxyz`` is None (see :func:`pred_T_cam0_tip`).

    Args:
        cam: 0 or 1, which camera ``image`` is.
        label: the frame's label (None: no ground truth drawn).
        pred_tip_cam0_m: (3,) predicted tip in cam0, metres.
        pred_box_xyxy: (4,) predicted box in this camera, recording pixels.
        pred_q_cam0_tip_wxyz: (4,) predicted orientation in cam0, or None.
        corners_tip: (8, 3) the cube, metres, tip frame (the recording's hand cube).

    Returns:
        (H, W, 3) uint8 RGB.
    """
    out = _bgr_safe(image)
    camera = None if rig is None else (rig.cam0 if cam == 0 else rig.cam1)
    gt = pred = None
    if label is not None:
        c = label.cam(cam)
        cube = gt_uv = None
        if camera is not None and rig is not None:
            T_cam_tip = label.T_cam_tip(cam, rig.T_cam1_cam0)
            cube = hand_cube_overlay(camera, T_cam_tip, corners_tip=corners_tip)
        if c is not None and c.tip_in_image and c.has_tip:
            gt_uv = np.asarray(c.tip_uv, np.float64)
        if gt_uv is None and camera is not None and rig is not None:
            uv, ok = camera.project(label.T_cam_tip(cam, rig.T_cam1_cam0)[:3, 3][None])
            gt_uv = uv[0] if ok[0] else None
        box = None if c is None or c.box_xyxy is None else np.asarray(c.box_xyxy, np.float64)
        gt = Overlay2D(GT_STYLE, cube=cube, box_xyxy=box, tip_uv=gt_uv)
    cube = pred_uv = None
    T_pred, _ = pred_T_cam0_tip(pred_tip_cam0_m, pred_q_cam0_tip_wxyz, label)
    if T_pred is not None and camera is not None and rig is not None:
        T_pred_cam = T_pred if cam == 0 else rig.T_cam1_cam0 @ T_pred
        cube = hand_cube_overlay(camera, T_pred_cam, corners_tip=corners_tip)
    if (
        pred_tip_cam0_m is not None
        and camera is not None
        and rig is not None
        and np.isfinite(pred_tip_cam0_m).all()
    ):
        p = np.asarray(pred_tip_cam0_m, dtype=np.float64)
        if cam == 1:
            p = se3_apply(rig.T_cam1_cam0, p[None])[0]
        uv, ok = camera.project(p[None])
        pred_uv = uv[0] if ok[0] else None
    box = None
    if pred_box_xyxy is not None and np.isfinite(np.asarray(pred_box_xyxy, float)).all():
        box = np.asarray(pred_box_xyxy, np.float64)
    if cube is not None or box is not None or pred_uv is not None:
        pred = Overlay2D(PRED_STYLE, cube=cube, box_xyxy=box, tip_uv=pred_uv)
    lines = {"thickness": thickness, "caption": False, "tip": False}
    for ov in (gt, pred):
        if ov is not None:
            draw_overlay(out, ov, **lines)
    if gt is not None and pred is not None and gt.tip_uv is not None and pred.tip_uv is not None:
        draw_segment(out, gt.tip_uv, pred.tip_uv, ERR, thickness)
    if gt is not None:
        draw_overlay(out, gt, cube=False, box=False, tip_marker="dot")
    if pred is not None:
        draw_overlay(out, pred, cube=False, box=False, tip_marker="cross")
    return out


def frame_legend(
    *,
    orientation_source: str,
    score: float | None,
    has_box: Sequence[bool],
    model: str = "model",
) -> str:
    """The legend under the fisheye images: which colour is what, where the cube pose comes from.

    Args:
        orientation_source: ``"predicted"``, ``"ground truth"`` or ``""`` (no predicted cube).
        score: the top detection's class probability, or None when not stored.
        has_box: (cam0, cam1) whether a predicted box is stored for that camera.
        model: the model's name (from the database: the legend escapes it).

    Returns:
        Markdown (:func:`inspector.views.style.legend_markdown`'s table and this frame's notes).
    """
    rows = [
        LegendRow("ground truth", GT, "cube, box, tip (dot)"),
        LegendRow(f"prediction ({model})", PRED, "cube, box, tip (cross)"),
        LegendRow(
            "3D error", ERR, "GT tip to predicted tip (their distance is the item's 3D error)"
        ),
    ]
    notes = []
    if orientation_source == "ground truth":
        notes.append(
            "predicted cube: predicted position with the **ground-truth orientation** (this "
            "variant predicts position only)"
        )
    elif orientation_source == "predicted":
        notes.append("predicted cube: predicted position and orientation")
    if not any(has_box):
        notes.append("no predicted box stored for this frame")
    else:
        notes += [f"no predicted box for cam{c}" for c, ok in enumerate(has_box) if not ok]
    if score is not None:
        notes.append(f"detection score {score:.2f}")
    return legend_markdown(rows, notes=notes)


def crop_box(
    label: FrameLabel | None,
    cam: int,
    shape: tuple[int, int],
    *,
    margin: float = 0.6,
    min_size: int = 64,
) -> tuple[int, int, int, int]:
    """Square crop (x0, y0, x1, y1) around the labelled hand box (or tip), inside the image."""
    h, w = shape
    cx, cy, size = w / 2, h / 2, float(min(h, w)) / 2
    c = None if label is None else label.cam(cam)
    if c is not None and c.box_xyxy is not None:
        x0, y0, x1, y1 = (float(v) for v in c.box_xyxy)
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        size = max(x1 - x0, y1 - y0) * (1 + margin)
    elif c is not None and c.has_tip:
        cx, cy = (float(v) for v in c.tip_uv)
        size = 160.0
    size = int(np.clip(size, min_size, min(h, w)))
    x0 = int(np.clip(round(cx - size / 2), 0, w - size))
    y0 = int(np.clip(round(cy - size / 2), 0, h - size))
    return x0, y0, x0 + size, y0 + size


def hand_crop(
    overlaid: NDArray[np.uint8], box: tuple[int, int, int, int], *, out_size: int = 240
) -> NDArray[np.uint8]:
    """The crop of an overlaid image, scaled to ``out_size`` square (nearest: pixels visible)."""
    x0, y0, x1, y1 = box
    crop = overlaid[y0:y1, x0:x1]
    out = cv2.resize(crop, (out_size, out_size), interpolation=cv2.INTER_NEAREST)
    return np.asarray(out, np.uint8)


def filmstrip(
    thumbs: Sequence[NDArray[np.uint8]],
    *,
    current: int,
    flagged: Sequence[bool],
    height: int = 72,
) -> NDArray[np.uint8]:
    """Neighbouring frames side by side; the current one framed white, flagged ones underlined."""
    tiles = []
    for k, t in enumerate(thumbs):
        img = _bgr_safe(t)
        w = int(round(img.shape[1] * height / img.shape[0]))
        img = cv2.resize(img, (w, height), interpolation=cv2.INTER_AREA)
        if flagged[k]:
            img[-5:] = ERR
        if k == current:
            cv2.rectangle(img, (0, 0), (w - 1, height - 1), (255, 255, 255), 3)
        tiles.append(img)
        tiles.append(np.zeros((height, 3, 3), np.uint8))
    return np.concatenate(tiles[:-1], axis=1) if tiles else np.zeros((height, 1, 3), np.uint8)


def heatmap_overlay(
    image: NDArray[np.uint8], heat: NDArray[np.floating], *, alpha: float = 0.5
) -> NDArray[np.uint8]:
    """An attribution map (h, w) >= 0 blended over the image as a colour map (any size heat)."""
    base = _bgr_safe(image)
    h = np.nan_to_num(np.asarray(heat, dtype=np.float64))
    h = cv2.resize(h, (base.shape[1], base.shape[0]), interpolation=cv2.INTER_LINEAR)
    top = np.percentile(h, 99.5) if h.size else 0.0
    norm = np.clip(h / top, 0, 1) if top > 0 else np.zeros_like(h)
    colour = cv2.applyColorMap((norm * 255).astype(np.uint8), cv2.COLORMAP_INFERNO)[:, :, ::-1]
    return (base * (1 - alpha) + colour * alpha).astype(np.uint8)


def frame_overlays(
    store: ReviewStore, src: Any, item: Item, frame: int
) -> tuple[NDArray[np.uint8], NDArray[np.uint8], str]:
    """Both fisheye images of ``frame`` with the GT and the stored prediction drawn, and the legend.

    The prediction is what ``inspector score`` stored for the item's model: the 3D tip, the box
    of each camera and the orientation (:class:`~inspector.review.records.ScoreDetail`); the
    predicted cube takes the label's orientation when the variant predicts none, and the legend
    says so.

    Args:
        store: the review database.
        src: the item's recording (``label(frame)``, ``pair(frame)``, ``rig``, and
            ``hand_cube_tip`` when it has one).

    Returns:
        (cam0, cam1) (H, W, 3) uint8 RGB images and the legend's Markdown.
    """
    label = src.label(frame)
    pred = detail = None
    model = "model"
    if item.model_id is not None:
        rows = store.scores(item.recording_id, item.model_id, frame, frame)
        if rows and rows[0][2] is not None:
            pred = np.asarray(rows[0][2], dtype=np.float64)
        detail = store.score_detail(item.recording_id, item.model_id, frame)
        model = store.model(item.model_id)[0]
    boxes = detail.box_xyxy if detail is not None else (None, None)
    q = detail.q_cam0_tip_wxyz if detail is not None else None
    images = src.pair(frame)
    over = [
        draw_overlays(
            images[c],
            c,
            label=label,
            pred_tip_cam0_m=pred,
            rig=src.rig,
            pred_box_xyxy=boxes[c] if c < len(boxes) else None,
            pred_q_cam0_tip_wxyz=q,
            corners_tip=getattr(src, "hand_cube_tip", HAND_CUBE_CORNERS_TIP),
        )
        for c in (0, 1)
    ]
    _T, source = pred_T_cam0_tip(pred, q, label)
    legend = frame_legend(
        orientation_source=source,
        score=None if detail is None else detail.score,
        has_box=[b is not None for b in boxes],
        model=model,
    )
    return over[0], over[1], legend

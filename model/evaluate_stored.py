"""The paper's tables for predictions already made (``inspector eval --pred``).

A predictions file of ``inspector predict`` or a track of ``inspector track`` is scored like the
model that made it, on the labelled frames of its recording: the same detection table (the
paper's precision and AP from each frame's stored detections, scores and cam0 boxes) and the
same field tables over the true positives (uv, xyz MAE (per axis), 3D error (mean / median /
p95 distance), yaw / pitch / roll MAE), with the metric names of ``model.evaluate``. The stored
values are used as they are: the tip ``tip_cam0_xyz`` with its ``tip_flag`` (the lifting rule
applied here when a file has none, as tracks have), ``fields.tip_uv<c>``, ``ypr_cam0_tip``. A
frame the file has no record for counts as a frame without a detection.

Stored boxes and pixels are in the recording's pixels; they are rescaled to the frames'
(``scale_pixels``). A variant's own component figures (bin mAP, keypoints) need the network's
raw fields and are left out.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from inspector.errors import InputError
from inspector.geometry.lift import MAX_RANGE_M, scale_pixels
from inspector.recording import SequenceReader
from inspector.recording.pairing import PredictionFileInfo, check_predictions_for
from inspector.recording.records import PredictionFrame

from .evaluate import IOU_THRESHOLDS, TipErrors, _gate_point, detection_table
from .frames import FrameSet
from .metrics import T_C, classify_samples

__all__ = ["evaluate_stored", "stored_frames"]


def stored_frames(
    frames: FrameSet, files: Mapping[str, PredictionFileInfo]
) -> list[PredictionFrame | None]:
    """Each frame's stored prediction (None where its file has no record of the frame).

    Args:
        frames: the labelled frames.
        files: the predictions files by sequence id (``predictions_by_sequence``).

    Raises:
        InputError: a sequence of ``frames`` has no file, or its file is of another sequence
            or its timestamps are not the sequence's frames (``check_predictions_for``).
    """
    by_seq: dict[int, dict[int, PredictionFrame]] = {}
    for k in sorted({int(s) for s in frames.seq_index}):
        seq = frames.sequences[k]
        info = files.get(seq.sequence_id)
        if info is None:
            raise InputError(
                f"no --pred file for sequence {seq.sequence_id}; pass the predictions file "
                "made for this recording, or leave the recording out of --data",
                path=seq.path,
            )
        with SequenceReader(seq.path) as r, SequenceReader(info.path) as p:
            check_predictions_for(p, r, r.timestamps_ns)
            by_seq[k] = {int(f.timestamp_ns): f for f in p.predictions()}
    return [
        by_seq[int(s)].get(int(t))
        for s, t in zip(frames.seq_index, frames.timestamp_ns, strict=True)
    ]


def _iou(boxes: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """(K,) IoU of (K, 4) xyxy boxes (NaN rows: none) with one (4,) box."""
    x0 = np.maximum(boxes[:, 0], gt[0])
    y0 = np.maximum(boxes[:, 1], gt[1])
    x1 = np.minimum(boxes[:, 2], gt[2])
    y1 = np.minimum(boxes[:, 3], gt[3])
    inter = np.clip(x1 - x0, 0.0, None) * np.clip(y1 - y0, 0.0, None)
    area = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    union = area + (gt[2] - gt[0]) * (gt[3] - gt[1]) - inter
    with np.errstate(invalid="ignore", divide="ignore"):
        v = inter / union
    return np.where(np.isfinite(v), v, 0.0)


def evaluate_stored(
    frames: FrameSet,
    stored: list[PredictionFrame | None],
    *,
    title: str,
    max_range_m: float = MAX_RANGE_M,
) -> dict[str, Any]:
    """The tables of ``model.evaluate.evaluate_detections`` for stored predictions.

    Args:
        frames: the labelled frames (network-input pixels).
        stored: one entry per frame (``stored_frames``).
        title: the model's name in the tables.
        max_range_m: the lifting rule's range limit, for tips stored without a flag.

    Returns:
        The ``evaluate_detections`` JSON object (``model``, ``frames``, ``detection``,
        ``fields``) plus ``frames_with_prediction``.
    """
    n = len(frames)
    h_in, w_in = frames.input_size
    has_gt = frames.has_box[:, 0].astype(bool)
    scale = np.array([w_in / s.width for s in frames.sequences])
    scores: list[np.ndarray] = []
    ious: list[np.ndarray] = []
    for i, pf in enumerate(stored):
        dets = pf.detections if pf is not None else ()
        scores.append(np.array([d.score for d in dets], np.float64))
        if has_gt[i] and dets:
            s = scale[int(frames.seq_index[i])]
            boxes = np.array(
                [
                    scale_pixels(d.box_xyxy.reshape(2, 2), s).reshape(4)
                    if d.box_xyxy is not None
                    else np.full(4, np.nan)
                    for d in dets
                ]
            )
            ious.append(_iou(boxes, frames.box_xyxy[i, 0]))
        else:
            ious.append(np.zeros(len(dets)))
    top_score = np.array([float(v[0]) if len(v) else 0.0 for v in scores])
    top_iou = np.array([float(v[0]) if len(v) else 0.0 for v in ious])
    tp = classify_samples(has_gt, top_score, top_iou, t_iou=IOU_THRESHOLDS[0]) == "TP"
    errors = TipErrors()
    has_3d = any(
        d.tip_cam0_xyz is not None for pf in stored if pf is not None for d in pf.detections
    )
    for i in np.flatnonzero(tp):
        pf = stored[int(i)]
        assert pf is not None and pf.best is not None
        d = pf.best
        s = scale[int(frames.seq_index[i])]
        uv = {c: scale_pixels(v, s) for c, v in d.tip_uv.items() if c in (0, 1)}
        xyz = d.tip_cam0_xyz
        flag = d.tip_flag
        if xyz is not None and flag is None:
            flag = _gate_point(xyz, max_range_m)
        errors.add(frames, int(i), uv, xyz, flag, d.ypr_cam0_tip)
    return {
        "model": title,
        "frames": n,
        "frames_with_box": int(has_gt.sum()),
        "frames_with_prediction": int(sum(1 for v in scores if len(v))),
        "t_c": T_C,
        "detection": detection_table(has_gt, scores, ious),
        "fields": errors.tables(frames, true_positives=int(tp.sum()), has_3d=has_3d),
    }

"""``/pred/frame`` records (dicts from ``SequenceReader.json_messages``) to ``Prediction``.

The layout is the model package's (``model/predict.py``, recordings/README.md "Predictions"):
one record per frame, its top-k detections by decreasing score in ``detections``, each with
``score``, ``box_xyxy`` (cam0), ``anchor_index``, ``anchor_xyxy``, the decoded ``fields``
named as ``model.coders`` names them (``tip_uv0``, ``tip_z0``, ``tip_uv1``, ``tip_z1``,
``keypoints_uvz0``, ``q_xyzw0``, ...), and the lifted ``tip_cam0_xyz`` and
``q_cam0_tip_xyzw``; every pixel is in the recording's images.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .inputs import Detection, Prediction

__all__ = ["prediction_from_record"]


def _vec(value: Any, n: int, what: str) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64).reshape(-1)
    if a.shape != (n,):
        raise ValueError(f"{what}: expected {n} numbers, got {value!r}")
    return a


def _per_cam(det: Mapping[str, Any], fields: Mapping[str, Any], name: str) -> dict[int, Any]:
    """``name0`` / ``name1`` (or a 2-list under ``name``) to {camera index: value}."""
    out: dict[int, Any] = {}
    for cam in (0, 1):
        for src in (fields, det):
            if f"{name}{cam}" in src and src[f"{name}{cam}"] is not None:
                out[cam] = src[f"{name}{cam}"]
                break
    return out


def _detection(det: Mapping[str, Any], i: int) -> Detection:
    if "score" not in det:
        raise KeyError(f"detection {i} has no 'score'")
    fields = det.get("fields") or {}
    boxes: dict[int, np.ndarray] = {}
    if det.get("boxes_xyxy") is not None:
        for cam, b in enumerate(det["boxes_xyxy"]):
            if b is not None:
                boxes[cam] = _vec(b, 4, f"detection {i} boxes_xyxy[{cam}]")
    elif det.get("box_xyxy") is not None:
        boxes[0] = _vec(det["box_xyxy"], 4, f"detection {i} box_xyxy")
    for cam, b in _per_cam(det, fields, "box_xyxy").items():
        boxes[cam] = _vec(b, 4, f"detection {i} box_xyxy{cam}")
    tip_uv = {
        c: _vec(v, 2, f"detection {i} tip_uv{c}")
        for c, v in _per_cam(det, fields, "tip_uv").items()
    }
    tip_z = {c: float(v) for c, v in _per_cam(det, fields, "tip_z").items()}
    q = det.get("q_cam0_tip_xyzw")
    if q is None:
        q = fields.get("q_xyzw", det.get("q_xyzw"))
    if q is None:
        q = _per_cam(det, fields, "q_xyzw").get(0)
    # A tip that failed the model's lifting rule is not to be trusted: no 3D tip (a miss).
    xyz = det.get("tip_cam0_xyz") if det.get("tip_flag") in (None, "") else None
    kps = {
        c: np.asarray(v, dtype=np.float64).reshape(-1, 3)
        for c, v in _per_cam(det, fields, "keypoints_uvz").items()
    }
    anchors: dict[int, np.ndarray] = {}
    if det.get("anchor_xyxy") is not None:
        anchors[0] = _vec(det["anchor_xyxy"], 4, f"detection {i} anchor_xyxy")
    return Detection(
        score=float(det["score"]),
        boxes_xyxy=boxes,
        tip_uv=tip_uv,
        tip_z=tip_z,
        q_xyzw=None if q is None else _vec(q, 4, f"detection {i} q_xyzw"),
        keypoints_uvz=kps,
        anchor_xyxy=anchors,
        anchor_index=None if det.get("anchor_index") is None else int(det["anchor_index"]),
        tip_cam0_xyz=None if xyz is None else _vec(xyz, 3, f"detection {i} tip_cam0_xyz"),
    )


def prediction_from_record(record: Mapping[str, Any], *, timestamp_ns: int) -> Prediction:
    """One ``/pred/frame`` record to a ``Prediction``.

    Args:
        record: the JSON object.
        timestamp_ns: the message's log time (the frame's timestamp), ns.

    Raises:
        KeyError, ValueError, TypeError: the record does not follow the layout (the caller
            re-raises with the file, topic and frame).
    """
    dets = record.get("detections")
    if dets is None:
        raise KeyError("no 'detections' list")
    detections = tuple(
        sorted((_detection(d, i) for i, d in enumerate(dets)), key=lambda d: -d.score)
    )
    matched: dict[int, np.ndarray] = {}
    m = record.get("matched_anchors_xyxy")
    if m is not None:
        if isinstance(m, Mapping):
            matched = {int(k): np.asarray(v, np.float64).reshape(-1, 4) for k, v in m.items()}
        else:
            matched[0] = np.asarray(m, dtype=np.float64).reshape(-1, 4)
    return Prediction(
        frame_index=int(record.get("frame_index", -1)),
        timestamp_ns=int(record.get("timestamp_ns", timestamp_ns)),
        detections=detections,
        matched_anchors_xyxy=matched,
    )

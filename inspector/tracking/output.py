"""A track as a predictions file's records, so every reader of predictions reads it.

Each frame becomes one ``PredictionFrame`` (``/pred/frame``) with at most one detection, the
track, and the frame's ``TrackInfo`` (status, mode, motion model, association). The detection
holds what a model's detection holds, computed from the tracked pose:

- ``tip_cam0_xyz``, ``q_cam0_tip_xyzw``, ``ypr_cam0_tip``: the filtered pose;
- ``fields.tip_uv<c>`` / ``tip_z<c>``: the tracked tip projected into cam0 and cam1 with the
  rig's fisheye models (so uv errors and the stereo consistency are computed as for a model);
- ``box_xyxy``: the hand cube (paper §3.3) projected with the tracked 6-DoF pose into cam0,
  boxed as the labeller boxes it; without an orientation, the associated (or last associated)
  detection's box moved with the tip;
- ``anchor_index`` / ``anchor_xyxy``: those of the fused detection on frames that fused one;
- ``tip_cov_cam0`` (m²) and ``rot_cov_cam0`` (rad²): the filter's covariances;
- ``score``: the last fused detection's score, halved every ``score_half_life_s`` of bridging.

Frames without a pose (``waiting``, ``lost``) have no detection (score 0), as a model's frame
without a detection. Pure: no file is opened.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from inspector.geometry.rig import StereoRig
from inspector.geometry.transforms import q_xyzw_from_R, se3, se3_apply, ypr_from_R
from inspector.labelling.cube import HAND_CUBE_TIP, boxes_from_corners, project_points
from inspector.recording.records import Detection, PredictionFrame, TrackInfo

from .params import TrackerParams
from .result import TrackEstimate, TrackResult

__all__ = ["track_metadata", "track_name", "track_records"]

FloatArray = NDArray[np.float64]

_FUSED = ("initialised", "updated", "reinit")


def track_name(source_model: str, mode: str) -> str:
    """The model name of a track of ``source_model`` (file names, view legends)."""
    return f"track-{source_model}" + ("-smoothed" if mode == "smoothed" else "")


def _cube_box(rig: StereoRig, R: FloatArray, p: FloatArray) -> FloatArray | None:
    proj = project_points(rig.cam0, se3(R, p)[None], HAND_CUBE_TIP)
    boxes = boxes_from_corners(rig.cam0, proj)
    return boxes.xyxy[0].copy() if bool(boxes.valid[0]) else None


class _BoxCarrier:
    """The last fused detection's box and tip pixel, to move with the track (no orientation)."""

    def __init__(self) -> None:
        self.box: FloatArray | None = None
        self.uv: FloatArray | None = None

    def box_for(
        self, e: TrackEstimate, src: PredictionFrame | None, uv0: FloatArray | None
    ) -> FloatArray | None:
        if e.status in _FUSED and src is not None and e.detection_index is not None:
            d = src.detections[e.detection_index]
            if d.box_xyxy is not None and 0 in d.tip_uv:
                self.box, self.uv = d.box_xyxy, d.tip_uv[0]
        if self.box is None or self.uv is None or uv0 is None:
            return None
        du = uv0 - self.uv
        return self.box + np.array([du[0], du[1], du[0], du[1]])


def _detection(
    e: TrackEstimate,
    rig: StereoRig,
    src: PredictionFrame | None,
    carrier: _BoxCarrier,
) -> Detection:
    assert e.tip_cam0 is not None
    p = e.tip_cam0
    tip_uv: dict[int, FloatArray] = {}
    tip_z: dict[int, float] = {}
    pts = (p, se3_apply(rig.T_cam1_cam0, p[None])[0])
    for c, (cam, pc) in enumerate(zip((rig.cam0, rig.cam1), pts, strict=True)):
        uv, ok = cam.project(pc[None])
        if bool(ok[0]):
            tip_uv[c] = uv[0]
            tip_z[c] = float(pc[2])
    R = e.R_cam0_tip
    if R is not None:
        box = _cube_box(rig, R, p)
    else:
        box = carrier.box_for(e, src, tip_uv.get(0))
    anchor_index = anchor_xyxy = None
    if e.status in _FUSED and src is not None and e.detection_index is not None:
        d = src.detections[e.detection_index]
        anchor_index, anchor_xyxy = d.anchor_index, d.anchor_xyxy
    return Detection(
        score=float(np.clip(e.score, 0.0, 1.0)),
        box_xyxy=box,
        anchor_index=anchor_index,
        anchor_xyxy=anchor_xyxy,
        tip_uv=tip_uv,
        tip_z=tip_z,
        tip_cam0_xyz=p.copy(),
        q_cam0_tip_xyzw=None if R is None else q_xyzw_from_R(R),
        ypr_cam0_tip=None if R is None else np.array([float(a) for a in ypr_from_R(R)]),
        tip_cov_cam0=e.tip_cov_cam0,
        rot_cov_cam0=e.rot_cov_cam0,
    )


def track_records(
    result: TrackResult,
    rig: StereoRig,
    source: Mapping[int, PredictionFrame] | None = None,
) -> Iterator[PredictionFrame]:
    """The ``/pred/frame`` records of a track, one per frame (module docstring).

    Args:
        result: the track.
        rig: the sequence's rig (pixels of its images).
        source: the per-frame predictions the track fused, by timestamp (for anchors and, without
            orientation, boxes); None to leave those out.
    """
    carrier = _BoxCarrier()
    for e in result.estimates:
        info = TrackInfo(
            status=e.status,
            mode=result.mode,
            motion=e.motion or result.motion_model,
            detection_index=e.detection_index,
            mahalanobis_d2=e.d2,
            since_update_s=e.since_update_s,
        )
        dets: tuple[Detection, ...] = ()
        if e.has_pose:
            src = source.get(e.t_ns) if source is not None else None
            dets = (_detection(e, rig, src, carrier),)
        yield PredictionFrame(e.frame_index, e.t_ns, dets, info)


def _latency_ms(latency_s: FloatArray) -> dict[str, float]:
    if len(latency_s) == 0:
        return {}
    ms = np.asarray(latency_s) * 1e3
    return {
        "mean": float(ms.mean()),
        "p50": float(np.percentile(ms, 50)),
        "p95": float(np.percentile(ms, 95)),
        "max": float(ms.max()),
    }


def track_metadata(
    result: TrackResult,
    params: TrackerParams,
    source_meta: Mapping[str, Any],
    *,
    sequence_id: str,
    sequence_name: str,
    predictions_name: str,
) -> dict[str, Any]:
    """The ``prediction`` metadata record of a track file.

    The source's model fields are kept (``variant``, ``checkpoint_sha256``, ``anchors``, ...) so
    readers treat the track as that model's output; ``model`` and ``title`` name the track, and
    ``tracker`` says how it was made.
    """
    src_model = str(source_meta.get("model") or "model")
    src_title = str(source_meta.get("title") or src_model)
    how = "IMU" if result.motion_model == "imu" else "constant-velocity"
    mode = "smoothed, RTS" if result.mode == "smoothed" else "causal"
    meta = dict(source_meta)
    meta.update(
        {
            "sequence_id": sequence_id,
            "source": sequence_name,
            "model": track_name(src_model, result.mode),
            "title": f"{src_title} + {how} track ({mode})",
            "top_k": 1,
            "tracker": {
                "mode": result.mode,
                "motion_model": result.motion_model,
                "source_predictions": predictions_name,
                "source_model": src_model,
                "params": params.to_json(),
                "notes": list(result.notes),
                "status_counts": result.status_counts(),
                "latency_ms": _latency_ms(result.latency_s),
            },
        }
    )
    return meta

"""What one frame shows, computed once for every view (Rerun and viser draw the same thing).

``build_frame_scene`` turns a ``FrameInput`` (images, label record, predictions) into overlays
in the pixels of each fisheye camera (through ``overlays``), 3D poses in cam0 and the Vicon
frame, and the per-frame metrics (uv, xyz and orientation errors, score, stereo consistency,
cleaning state). Pure numpy: no viewer, no file.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from inspector.geometry.rig import StereoRig
from inspector.geometry.transforms import (
    R_from_q_xyzw,
    rotation_angle,
    se3,
    se3_apply,
    ypr_from_R,
)
from inspector.recording.records import Detection, FrameLabel, PredictionFrame, TrackInfo

from .inputs import FrameInput, PredictionSource
from .overlays import HAND_CUBE_CORNERS_TIP, CubeOverlay, hand_cube_overlay, unproject_uvz
from .style import GT_STYLE, LayerStyle, prediction_style
from .uncertainty import TipUncertainty, tip_uncertainty

__all__ = [
    "FLAG_THRESHOLD_MM",
    "LABEL_STATES",
    "FrameScene",
    "Overlay2D",
    "PredictionMetrics",
    "PredictionScene",
    "build_frame_scene",
    "label_state",
    "predicted_tip",
]

FloatArray = NDArray[np.float64]

#: Paper §3.2 step 3: frames whose prediction error exceeds 3 cm go to review.
FLAG_THRESHOLD_MM = 30.0

#: States of the cleaning lane, in priority order (a frame with several reasons shows the first).
LABEL_STATES = ("vicon_lost", "reinit", "out_of_range", "kept", "unlabelled")

_NAN = float("nan")


@dataclass(frozen=True)
class Overlay2D:
    """One layer (ground truth or one prediction) in one fisheye image, pixels.

    Attributes:
        style: colour and name of the layer.
        cube: the projected hand cube (ground truth only), or None.
        box_xyxy: (4,) box, or None.
        tip_uv: (2,) tip keypoint, or None.
        keypoints_uv: (K, 2) extra keypoints, or None.
        score: detection score (predictions only), or None.
    """

    style: LayerStyle
    cube: CubeOverlay | None = None
    box_xyxy: FloatArray | None = None
    tip_uv: FloatArray | None = None
    keypoints_uv: FloatArray | None = None
    score: float | None = None

    @property
    def caption(self) -> str:
        """Short text drawn by the box: the layer name, with the score for predictions."""
        name = "GT" if self.style.key == GT_STYLE.key else self.style.label.split(": ", 1)[-1]
        return name if self.score is None else f"{name} {self.score:.2f}"


@dataclass(frozen=True)
class DebugOverlay2D:
    """The model-debugging layer of one prediction in one image, pixels.

    Attributes:
        candidates_xyxy: (C, 4) top-k candidate boxes, best first.
        candidate_scores: (C,) their scores.
        candidate_tips_uv: (C, 2) each candidate's decoded tip (NaN rows where absent).
        matched_anchors_xyxy: (M, 4) default boxes the matcher assigns to the ground truth.
    """

    candidates_xyxy: FloatArray
    candidate_scores: FloatArray
    candidate_tips_uv: FloatArray
    matched_anchors_xyxy: FloatArray


@dataclass(frozen=True)
class PredictionMetrics:
    """Per-frame errors of one prediction against the label (NaN where not computable).

    Attributes:
        score: top detection's score (NaN when no detection).
        uv_err_px: (2,) tip pixel error in cam0 and cam1.
        error_3d_mm: the 3D error: distance between the predicted and the labelled tip in
            cam0, millimetres (the model's tables call its mean / median / p95 "3D error").
        orient_err_deg: geodesic orientation error, degrees.
        ypr_err_rad: (yaw, pitch, roll) errors of the predicted orientation (wrapped to
            (-pi, pi], ``ypr_from_R`` of R_cam0_tip), radians: the axes of the tables' MAE.
        z_pred_m: predicted cam0 depth, metres.
        z_stereo_m: cam0 depth from triangulating the predicted (u, v) of both images, metres.
        stereo_disagreement_mm: ``(z_stereo_m - z_pred_m)`` in millimetres.
        flagged: 3D error above ``FLAG_THRESHOLD_MM`` (would go to review).
        track_sigma_mm: a track's tip standard deviation along its least certain axis,
            millimetres (NaN for a model's per-frame predictions).
    """

    score: float = _NAN
    uv_err_px: tuple[float, float] = (_NAN, _NAN)
    error_3d_mm: float = _NAN
    orient_err_deg: float = _NAN
    ypr_err_rad: tuple[float, float, float] = (_NAN, _NAN, _NAN)
    z_pred_m: float = _NAN
    z_stereo_m: float = _NAN
    stereo_disagreement_mm: float = _NAN
    flagged: bool = False
    track_sigma_mm: float = _NAN

    @property
    def state(self) -> str:
        """The prediction's lane state: ``no_detection``, ``flagged_gt_3cm`` or ``ok``."""
        if not np.isfinite(self.score):
            return "no_detection"
        return "flagged_gt_3cm" if self.flagged else "ok"


@dataclass(frozen=True)
class PredictionScene:
    """One prediction source in one frame.

    Attributes:
        source: the prediction file.
        style: its layer style.
        overlays: (cam0, cam1) overlays of the top detection.
        debug: (cam0, cam1) debugging layer.
        tip_cam0: (3,) predicted tip in cam0, metres, or None.
        R_cam0_tip: (3, 3) predicted orientation, or None.
        metrics: errors against the label.
        uncertainty: a track's tip covariance as drawn (``inspector track`` files), or None.
        track: a track's account of the frame (status, association), or None.
    """

    source: PredictionSource
    style: LayerStyle
    overlays: tuple[Overlay2D, Overlay2D]
    debug: tuple[DebugOverlay2D, DebugOverlay2D]
    tip_cam0: FloatArray | None
    R_cam0_tip: FloatArray | None
    metrics: PredictionMetrics
    uncertainty: TipUncertainty | None = None
    track: TrackInfo | None = None


@dataclass(frozen=True)
class FrameScene:
    """Everything drawn for one frame.

    Attributes:
        index, timestamp_ns: the frame.
        state: cleaning state of the label (one of ``LABEL_STATES``).
        gt: (cam0, cam1) ground-truth overlays, or None when unlabelled.
        T_cam0_tip: (4, 4) labelled tip pose in cam0, or None.
        T_vicon_cam0: (4, 4) labelled camera pose in the Vicon frame, or None.
        predictions: one per prediction source present in this frame.
    """

    index: int
    timestamp_ns: int
    state: str
    gt: tuple[Overlay2D, Overlay2D] | None
    T_cam0_tip: FloatArray | None
    T_vicon_cam0: FloatArray | None
    predictions: tuple[PredictionScene, ...]

    @property
    def gt_tip_cam0(self) -> FloatArray | None:
        """(3,) labelled tip position in cam0, metres, or None."""
        return None if self.T_cam0_tip is None else self.T_cam0_tip[:3, 3].copy()


def label_state(label: FrameLabel | None) -> str:
    """The cleaning state of a label (``LABEL_STATES``; the first reason wins)."""
    if label is None:
        return "unlabelled"
    if label.kept:
        return "kept"
    reasons = set(label.reasons)
    for state in LABEL_STATES[:3]:
        if state in reasons:
            return state
    return "out_of_range" if not reasons else sorted(reasons)[0]


def _finite(a: FloatArray | None) -> FloatArray | None:
    return a if a is not None and np.all(np.isfinite(a)) else None


def _gt_overlays(
    label: FrameLabel,
    rig: StereoRig,
    cube: bool,
    samples: int,
    corners_tip: FloatArray,
) -> tuple[Overlay2D, Overlay2D]:
    out = []
    for i, camera in enumerate((rig.cam0, rig.cam1)):
        c = label.cams[i]
        overlay = None
        if cube:
            T_cam_tip = label.T_cam_tip(i, rig.T_cam1_cam0)
            overlay = hand_cube_overlay(
                camera, T_cam_tip, samples_per_edge=samples, corners_tip=corners_tip
            )
        kp = c.keypoints_uvz
        # A keypoint the camera cannot project is stored as null (NaN here): leave it out.
        kp_uv = kp[np.all(np.isfinite(kp[:, :2]), axis=1), :2] if len(kp) else None
        out.append(
            Overlay2D(
                GT_STYLE,
                cube=overlay,
                box_xyxy=c.box_xyxy,
                tip_uv=_finite(c.tip_uv),
                keypoints_uv=kp_uv,
            )
        )
    return out[0], out[1]


def _empty_debug() -> DebugOverlay2D:
    return DebugOverlay2D(np.zeros((0, 4)), np.zeros(0), np.zeros((0, 2)), np.zeros((0, 4)))


def _box(d: Detection, cam: int) -> FloatArray | None:
    """The detection's box in camera ``cam`` (the model regresses boxes in cam0 only)."""
    return d.box_xyxy if cam == 0 else None


def _debug(pred: PredictionFrame, cam: int, matched: FloatArray | None) -> DebugOverlay2D:
    boxes, scores, tips = [], [], []
    for d in pred.detections:
        box = _box(d, cam)
        if box is None:
            continue
        boxes.append(box)
        scores.append(d.score)
        tips.append(d.tip_uv.get(cam, np.full(2, np.nan)))
    anchors = matched if cam == 0 else None
    return DebugOverlay2D(
        np.asarray(boxes, dtype=np.float64).reshape(-1, 4),
        np.asarray(scores, dtype=np.float64),
        np.asarray(tips, dtype=np.float64).reshape(-1, 2),
        np.zeros((0, 4)) if anchors is None else np.asarray(anchors, np.float64).reshape(-1, 4),
    )


def _pred_overlay(d: Detection | None, style: LayerStyle, cam: int) -> Overlay2D:
    if d is None:
        return Overlay2D(style)
    kp = d.keypoints_uvz.get(cam)
    return Overlay2D(
        style,
        box_xyxy=_box(d, cam),
        tip_uv=d.tip_uv.get(cam),
        keypoints_uv=None if kp is None else np.asarray(kp)[:, :2],
        score=d.score,
    )


def predicted_tip(d: Detection, rig: StereoRig) -> FloatArray | None:
    """The predicted tip in cam0: the file's ``tip_cam0_xyz`` when it gives one, else (u, v, z)
    of cam0 (or of cam1, moved into cam0) unprojected with the camera model. A tip the model's
    lifting rule flagged (``tip_flag``) is no tip (a miss), as in the model's figures."""
    if d.tip_flag:
        return None
    if d.tip_cam0_xyz is not None and np.all(np.isfinite(d.tip_cam0_xyz)):
        return np.asarray(d.tip_cam0_xyz, dtype=np.float64)
    for cam, camera in ((0, rig.cam0), (1, rig.cam1)):
        if cam in d.tip_uv and cam in d.tip_z:
            p, ok = unproject_uvz(camera, d.tip_uv[cam], d.tip_z[cam])
            if ok:
                return p if cam == 0 else se3_apply(rig.T_cam0_cam1, p[None])[0]
    return None


def _metrics(
    d: Detection | None,
    tip_cam0: FloatArray | None,
    R_pred: FloatArray | None,
    label: FrameLabel | None,
    T_cam0_tip: FloatArray | None,
    rig: StereoRig,
) -> PredictionMetrics:
    if d is None:
        return PredictionMetrics()
    uv_err = []
    for cam in (0, 1):
        gt_uv = _finite(label.cams[cam].tip_uv) if label is not None else None
        pred_uv = d.tip_uv.get(cam)
        uv_err.append(
            float(np.linalg.norm(pred_uv - gt_uv))
            if gt_uv is not None and pred_uv is not None
            else _NAN
        )
    err_3d = _NAN
    orient_err = _NAN
    ypr_err = (_NAN, _NAN, _NAN)
    if T_cam0_tip is not None and tip_cam0 is not None:
        err_3d = float(np.linalg.norm(tip_cam0 - T_cam0_tip[:3, 3]) * 1000.0)
    if T_cam0_tip is not None and R_pred is not None:
        orient_err = float(np.degrees(rotation_angle(T_cam0_tip[:3, :3], R_pred)))
        d_ypr = np.array(ypr_from_R(R_pred)) - np.array(ypr_from_R(T_cam0_tip[:3, :3]))
        w = np.pi - np.mod(np.pi - d_ypr, 2 * np.pi)
        ypr_err = (float(w[0]), float(w[1]), float(w[2]))
    z_pred = float(d.tip_z[0]) if 0 in d.tip_z else _NAN
    z_stereo = _NAN
    if 0 in d.tip_uv and 1 in d.tip_uv:
        tri = rig.triangulate(d.tip_uv[0][None], d.tip_uv[1][None])
        if tri.valid[0]:
            z_stereo = float(tri.points[0, 2])
    return PredictionMetrics(
        score=float(d.score),
        uv_err_px=(uv_err[0], uv_err[1]),
        error_3d_mm=err_3d,
        orient_err_deg=orient_err,
        ypr_err_rad=ypr_err,
        z_pred_m=z_pred,
        z_stereo_m=z_stereo,
        stereo_disagreement_mm=(z_stereo - z_pred) * 1000.0,
        flagged=bool(np.isfinite(err_3d) and err_3d > FLAG_THRESHOLD_MM),
    )


def build_frame_scene(
    frame: FrameInput,
    rig: StereoRig,
    sources: Sequence[PredictionSource] = (),
    *,
    samples_per_edge: int = 32,
    cube: bool = True,
    corners_tip: FloatArray = HAND_CUBE_CORNERS_TIP,
) -> FrameScene:
    """Computes the overlays, poses and metrics of one frame.

    Args:
        frame: the frame's data; ``frame.predictions`` is aligned with ``sources``.
        rig: the sequence's calibrated stereo rig (pixels at the images' resolution).
        sources: the prediction files.
        samples_per_edge: hand-cube edge resolution.
        cube: project the hand cube (False when only poses and metrics are wanted).
        corners_tip: (8, 3) the cube's corners in the tip frame, metres (the sequence's
            ``SequenceInfo.hand_cube_tip``).

    Returns:
        The frame's scene.
    """
    label = frame.label
    T_cam0_tip = label.T_cam0_tip if label is not None else None
    T_vicon_cam0 = label.T_vicon_cam0 if label is not None else None
    gt = (
        _gt_overlays(label, rig, cube, samples_per_edge, corners_tip) if label is not None else None
    )
    preds = []
    matched = list(frame.matched_anchors_xyxy)
    for i, (source, pred) in enumerate(zip(sources, frame.predictions, strict=False)):
        style = prediction_style(i, source.name)
        if pred is None:
            continue
        d = pred.best
        tip = predicted_tip(d, rig) if d is not None else None
        R_pred = None
        if d is not None and d.q_cam0_tip_xyzw is not None:
            R_pred = R_from_q_xyzw(d.q_cam0_tip_xyzw)
        anchors = matched[i] if i < len(matched) else None
        unc = None
        if d is not None and tip is not None and d.tip_cov_cam0 is not None:
            unc = tip_uncertainty(tip, d.tip_cov_cam0, rig)
        metrics = _metrics(d, tip, R_pred, label, T_cam0_tip, rig)
        if unc is not None:
            metrics = dataclasses.replace(metrics, track_sigma_mm=unc.sigma_mm)
        preds.append(
            PredictionScene(
                source=source,
                style=style,
                overlays=(_pred_overlay(d, style, 0), _pred_overlay(d, style, 1)),
                debug=(
                    (_debug(pred, 0, anchors), _debug(pred, 1, anchors))
                    if d
                    else (_empty_debug(), _empty_debug())
                ),
                tip_cam0=tip,
                R_cam0_tip=R_pred,
                metrics=metrics,
                uncertainty=unc,
                track=pred.track,
            )
        )
    return FrameScene(
        index=frame.index,
        timestamp_ns=frame.timestamp_ns,
        state=label_state(label),
        gt=gt,
        T_cam0_tip=T_cam0_tip,
        T_vicon_cam0=T_vicon_cam0,
        predictions=tuple(preds),
    )


def T_cam0_predtip(pred: PredictionScene) -> FloatArray | None:
    """(4, 4) predicted tip pose in cam0 (identity rotation when the model gives none)."""
    if pred.tip_cam0 is None:
        return None
    return se3(np.eye(3) if pred.R_cam0_tip is None else pred.R_cam0_tip, pred.tip_cam0)

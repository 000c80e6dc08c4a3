"""The paper's tables for a model on a set of frames (``inspector eval``).

uv errors are reported in pixels of the 640x480 image (the network sees 320x240: errors are
scaled by 640 / input width), positions in metres in cam0, angles in radians. Field errors are
over the paper's true positives at t_IOU = 0.05. See ``model.metrics`` for the two detection
figures. Metric names, the same in every table, card, view and review page:

- **xyz MAE (per axis)** / **xyz RMSE (per axis)**: the paper's figures, the mean over x, y
  and z of the absolute (squared) coordinate errors (JSON ``fields.xyz_m``);
- **3D error (mean / median / p95 distance)**: the Euclidean distance between the predicted and
  the labelled tip (JSON ``fields.error_3d_m``); the review queue's 30 mm rule uses it;
- **yaw / pitch / roll MAE**: absolute wrapped angle errors of ``ypr_from_R`` (``fields.ypr_rad``).

A true positive whose 3D tip fails the lifting rule (``inspector.geometry.lift``: non-finite,
outside the valid field of view, behind the camera, too far) is never dropped: it is counted
per reason in ``error_3d_m.flagged``, as a miss (an infinite distance) in the median, p95 and
the share over 30 mm, and left out of the means (which say over how many frames they are).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from inspector.geometry.lift import LIFT_FLAGS, MAX_RANGE_M
from inspector.geometry.rig import StereoRig
from inspector.geometry.transforms import ypr_from_R

from .fields import LiftContext
from .frames import FrameSet
from .inference import detection_fields, lift_detection, run_frames
from .metrics import (
    T_C,
    average_precision,
    classify_samples,
    error_stats,
    paper_precision,
    wrap_angle,
)
from .ops import box_iou
from .postprocess import Detections
from .variants import SSDAFParts

__all__ = [
    "FAR_MM",
    "IOU_THRESHOLDS",
    "TipErrors",
    "detection_table",
    "error_3d_summary",
    "evaluate",
    "evaluate_detections",
    "format_tables",
    "input_rigs",
]

IOU_THRESHOLDS = (0.05, 0.25, 0.5)
REPORT_WIDTH = 640
#: The review queue's rule (paper §3.2): a 3D error above this many mm.
FAR_MM = 30.0


def input_rigs(frames: FrameSet) -> list[StereoRig]:
    """Each sequence's rig scaled to the network input."""
    h, w = frames.input_size
    return [StereoRig.from_dict(s.rig).scaled(w, h) for s in frames.sequences]


def _ious(frames: FrameSet, dets: list[Detections]) -> tuple[np.ndarray, list[np.ndarray]]:
    import torch

    top, per = [], []
    for i, d in enumerate(dets):
        if frames.has_box[i, 0] and len(d):
            gt = torch.as_tensor(frames.box_xyxy[i, 0][None], dtype=torch.float32)
            v = box_iou(d.boxes, gt)[:, 0].numpy().astype(np.float64)
        else:
            v = np.zeros(len(d))
        per.append(v)
        top.append(v[0] if len(v) else 0.0)
    return np.asarray(top), per


def _gate_point(xyz: np.ndarray, max_range_m: float) -> str:
    """The lifting rule's flag for a point from elsewhere (the triangulation baseline)."""
    if not np.all(np.isfinite(xyz)):
        return "non_finite"
    if float(np.linalg.norm(xyz)) > max_range_m:
        return "too_far"
    return "behind_camera" if xyz[2] <= 0.0 else ""


def error_3d_summary(dist_m: np.ndarray, flags: list[str]) -> dict[str, Any]:
    """The 3D error figures of true positives (module docstring).

    Args:
        dist_m: (N,) distances, metres, of the TPs whose tip passed the lifting rule.
        flags: the flag of every other TP (one entry each).

    Returns:
        {"mean", "median", "p95" (metres), "over_30mm" (count), "over_30mm_share",
        "n" (TPs with a 3D tip), "valid", "flagged" {flag: count}, "flagged_total"}.
    """
    d = np.asarray(dist_m, np.float64)
    n_flag = len(flags)
    every = np.concatenate([d, np.full(n_flag, np.inf)])
    n = len(every)
    counts = {f: flags.count(f) for f in LIFT_FLAGS[1:] if f in flags}
    over = int(np.sum(d > FAR_MM / 1000.0)) + n_flag
    return {
        "mean": float(d.mean()) if len(d) else float("nan"),
        "median": float(np.quantile(every, 0.5, method="inverted_cdf")) if n else float("nan"),
        "p95": float(np.quantile(every, 0.95, method="inverted_cdf")) if n else float("nan"),
        "over_30mm": over,
        "over_30mm_share": over / n if n else float("nan"),
        "n": n,
        "valid": int(len(d)),
        "flagged": counts,
        "flagged_total": n_flag,
    }


def evaluate_detections(
    parts: SSDAFParts,
    frames: FrameSet,
    dets: list[Detections],
    *,
    xyz_override: np.ndarray | None = None,
    depth_mode: str = "fused",
    max_range_m: float = MAX_RANGE_M,
) -> dict[str, Any]:
    """Metrics of precomputed detections (one per frame, cam0 / stereo input).

    Args:
        xyz_override: (N, 3) tip in cam0 from elsewhere (the triangulation baseline), checked
            by the same rule (non-finite, too far, behind).
        depth_mode: stereo-tip components' depth ("fused", "triangulated", "regressed").
        max_range_m: the lifting rule's range limit.
    """
    n = len(frames)
    has_gt = frames.has_box[:, 0].astype(bool)
    score = np.array([float(d.scores[0]) if len(d) else 0.0 for d in dets])
    iou, per_iou = _ious(frames, dets)
    res: dict[str, Any] = {
        "model": parts.title,
        "variant": parts.config.variant,
        "frames": n,
        "frames_with_box": int(has_gt.sum()),
        "t_c": T_C,
    }
    res["detection"] = detection_table(has_gt, [d.scores.numpy() for d in dets], per_iou)
    tp = classify_samples(has_gt, score, iou, t_iou=IOU_THRESHOLDS[0]) == "TP"
    tp_idx = np.flatnonzero(tp)
    rigs = input_rigs(frames)
    errors = TipErrors()
    tp_fields = []
    has_3d = xyz_override is not None or parts.has_z
    for i in tp_idx:
        rig = rigs[int(frames.seq_index[i])]
        ctx = LiftContext(rig, max_range_m=max_range_m, depth_mode=depth_mode)
        lifted = lift_detection(parts, dets[i], 0, ctx)
        tp_fields.append(detection_fields(dets[i], 0))
        if xyz_override is not None:
            xyz = np.asarray(xyz_override[i], np.float64)
            flag: str | None = _gate_point(xyz, max_range_m)
        else:
            xyz, flag = lifted.tip_cam0_xyz, lifted.tip_flag
        errors.add(frames, int(i), lifted.tip_uv, xyz if has_3d else None, flag, lifted.ypr)
    fields = errors.tables(frames, true_positives=int(tp.sum()), has_3d=has_3d)
    for comp in parts.components:
        fields.update(comp.metrics(tp_fields, frames, tp_idx))
    res["fields"] = fields
    return res


def detection_table(
    has_gt: np.ndarray, scores: list[np.ndarray], ious: list[np.ndarray]
) -> dict[str, Any]:
    """The detection figures at each of ``IOU_THRESHOLDS``.

    Args:
        has_gt: (N,) bool, the frame has a labelled cam0 box.
        scores: per frame, (K_i,) float the detections' scores, best first.
        ious: per frame, (K_i,) float each detection's IoU with the labelled box (0 without).

    Returns:
        {"<t>": {"paper_map", "tp", "fp", "tn", "fn", "ap"}}.
    """
    n = len(has_gt)
    top_score = np.array([float(s[0]) if len(s) else 0.0 for s in scores])
    top_iou = np.array([float(v[0]) if len(v) else 0.0 for v in ious])
    ds = (
        np.concatenate([np.full(len(s), i, np.int64) for i, s in enumerate(scores)])
        if n
        else np.zeros(0, np.int64)
    )
    dsc = np.concatenate([np.asarray(s, np.float64) for s in scores]) if n else np.zeros(0)
    di = np.concatenate([np.asarray(v, np.float64) for v in ious]) if n else np.zeros(0)
    det: dict[str, Any] = {}
    for t in IOU_THRESHOLDS:
        o = paper_precision(has_gt, top_score, top_iou, t_iou=t)
        ap = average_precision(ds, dsc, di, int(has_gt.sum()), t_iou=t)
        det[f"{t:g}"] = {
            "paper_map": o.precision,
            "tp": o.tp,
            "fp": o.fp,
            "tn": o.tn,
            "fn": o.fn,
            "ap": ap,
        }
    return det


class TipErrors:
    """The field errors of true positives, collected one frame at a time, and their tables.

    ``add`` takes a TP's predicted fields in pixels of the network input (``frames``'), its 3D
    tip in cam0 (metres) with the lifting rule's flag, and its yaw / pitch / roll in cam0
    (rad); ``tables`` gives the ``fields`` figures of the module docstring.
    """

    def __init__(self) -> None:
        self.uv: dict[int, list[np.ndarray]] = {0: [], 1: []}
        self.xyz: list[np.ndarray] = []
        self.flags: list[str] = []
        self.ypr: list[np.ndarray] = []

    def add(
        self,
        frames: FrameSet,
        i: int,
        tip_uv: Mapping[int, np.ndarray],
        xyz: np.ndarray | None,
        flag: str | None,
        ypr: np.ndarray | None,
    ) -> None:
        """Frame ``i``'s errors; ``flag`` "" (or None) for a tip that passed the lifting rule."""
        s_px = REPORT_WIDTH / frames.input_size[1]
        for c, uv in tip_uv.items():
            self.uv[c].append((np.asarray(uv, np.float64) - frames.tip_uv[i, c]) * s_px)
        if xyz is not None:
            if not flag:
                self.xyz.append(np.asarray(xyz, np.float64) - frames.T_cam0_tip[i, :3, 3])
            else:
                self.flags.append(str(flag))
        if ypr is not None:
            gt = np.array(ypr_from_R(frames.T_cam0_tip[i, :3, :3]))
            self.ypr.append(wrap_angle(np.asarray(ypr, np.float64) - gt))

    def tables(self, frames: FrameSet, *, true_positives: int, has_3d: bool) -> dict[str, Any]:
        """The ``fields`` object (``has_3d``: the model gives 3D tips, so the xyz tables are
        there even when no TP has one)."""
        fields: dict[str, Any] = {"true_positives": true_positives}
        for c in (0, 1):
            if self.uv[c]:
                e = np.array(self.uv[c])
                st = error_stats(e)
                fields[f"uv{c}_px"] = {
                    "mae": st["mae"],
                    "rmse": st["rmse"],
                    "u_mae": st["mae_0"],
                    "v_mae": st["mae_1"],
                    "distance_mean": float(np.mean(np.linalg.norm(e, axis=1))),
                    "n": st["n"],
                }
        if has_3d:
            e = np.array(self.xyz).reshape(-1, 3)
            st = error_stats(e)
            fields["xyz_m"] = {
                "mae": st["mae"],
                "rmse": st["rmse"],
                "x_mae": st["mae_0"],
                "y_mae": st["mae_1"],
                "z_mae": st["mae_2"],
                "n": st["n"],
            }
            fields["error_3d_m"] = error_3d_summary(np.linalg.norm(e, axis=1), self.flags)
        if self.ypr:
            st = error_stats(np.array(self.ypr))
            fields["ypr_rad"] = {
                "yaw_mae": st["mae_0"],
                "pitch_mae": st["mae_1"],
                "roll_mae": st["mae_2"],
                "n": st["n"],
            }
        return fields


def evaluate(
    parts: SSDAFParts,
    frames: FrameSet,
    *,
    runtime: Any = None,
    batch_size: int = 16,
    depth_mode: str = "fused",
) -> dict[str, Any]:
    """Runs the model over ``frames`` and computes the paper's tables."""
    dets = run_frames(parts, frames, runtime=runtime, batch_size=batch_size)
    return evaluate_detections(parts, frames, dets, depth_mode=depth_mode)


def _f(v: Any, nd: int = 4) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    return f"{v:.{nd}f}"


def _mm(v: Any) -> str:
    if v is None or not math.isfinite(v):
        return "–" if v is None or math.isnan(v) else "inf"
    return f"{1000 * v:.1f}"


def format_tables(res: dict[str, Any]) -> str:
    """The tables as text, in the paper's columns and the project's metric names."""
    lines = [f"{res['model']} on {res['frames']} frames ({res['frames_with_box']} with a box)"]
    if "predictions" in res:
        n = len(res["predictions"])
        tr = res.get("tracker")
        what = f"{tr['mode']} track of {tr['source_model']}, " if tr else ""
        lines.append(
            f"stored predictions ({what}{n} file{'s' if n != 1 else ''}): a prediction on "
            f"{res['frames_with_prediction']} of {res['frames']} frames"
        )
    if "users" in res:
        role = f": {res['users_role']}" if res.get("users_role") else ""
        lines.append(f"every figure below covers users {res['users']}{role}")
    lines.append("detection   paper mAP (precision at t_c=0.0001)   AP (over scores)   TP/FP/TN/FN")
    for t, d in res["detection"].items():
        lines.append(
            f"  IoU>{t:<5}  {_f(d['paper_map']):>10}                            {_f(d['ap']):>8}"
            f"        {d['tp']}/{d['fp']}/{d['tn']}/{d['fn']}"
        )
    f = res["fields"]
    lines.append(f"fields over {f['true_positives']} true positives (IoU>0.05)")
    for c in (0, 1):
        if f"uv{c}_px" in f:
            u = f[f"uv{c}_px"]
            lines.append(
                f"  cam{c} uv MAE {_f(u['mae'], 2)} px  RMSE {_f(u['rmse'], 2)} px"
                f"  (640x480 pixels; mean distance {_f(u['distance_mean'], 2)} px)"
            )
    if "xyz_m" in f:
        x = f["xyz_m"]
        lines.append(
            f"  xyz MAE (per axis) {_f(x['mae'])} m  xyz RMSE (per axis) {_f(x['rmse'])} m"
            f"  (x {_f(x['x_mae'])}, y {_f(x['y_mae'])}, z {_f(x['z_mae'])}; n {x['n']})"
        )
    if "error_3d_m" in f:
        e = f["error_3d_m"]
        flagged = ", ".join(f"{k} {v}" for k, v in e["flagged"].items()) or "none"
        lines.append(
            f"  3D error (mean / median / p95 distance) {_mm(e['mean'])} / {_mm(e['median'])} /"
            f" {_mm(e['p95'])} mm; over {FAR_MM:.0f} mm: {e['over_30mm']} of {e['n']}"
            f" ({_f(100 * e['over_30mm_share'], 1)} %); flagged tips (misses): {flagged}"
        )
    if "ypr_rad" in f:
        y = f["ypr_rad"]
        lines.append(
            f"  yaw / pitch / roll MAE {_f(y['yaw_mae'])} / {_f(y['pitch_mae'])} / "
            f"{_f(y['roll_mae'])} rad"
        )
    for k in ("bin_map", "yaw_bin_map", "pitch_bin_map", "roll_bin_map"):
        if k in f:
            lines.append(f"  {k.replace('_', ' ')} {_f(f[k])}")
    return "\n".join(lines)

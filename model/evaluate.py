"""The paper's tables for a model on a set of frames (``inspector eval``).

uv errors are reported in pixels of the 640x480 image (the network sees 320x240: errors are
scaled by 640 / input width), xyz in metres in cam0, angles in radians. Field errors are over
the paper's true positives at t_IOU = 0.05. See ``model.metrics`` for the two detection figures.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from inspector.geometry.rig import StereoRig
from inspector.geometry.transforms import ypr_from_R

from .frames import FrameSet
from .inference import lift_detection, run_frames
from .metrics import (
    T_C,
    average_precision,
    bin_map,
    classify_samples,
    error_stats,
    paper_precision,
    wrap_angle,
)
from .ops import box_iou
from .postprocess import Detections
from .variants import SSDAFParts

__all__ = ["IOU_THRESHOLDS", "evaluate", "evaluate_detections", "format_tables", "input_rigs"]

IOU_THRESHOLDS = (0.05, 0.25, 0.5)
REPORT_WIDTH = 640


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


def evaluate_detections(
    parts: SSDAFParts,
    frames: FrameSet,
    dets: list[Detections],
    *,
    xyz_override: np.ndarray | None = None,
) -> dict[str, Any]:
    """Metrics of precomputed detections (one per frame, cam0 / stereo input).

    Args:
        xyz_override: (N, 3) tip in cam0 from elsewhere (the triangulation baseline).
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
    det: dict[str, Any] = {}
    for t in IOU_THRESHOLDS:
        o = paper_precision(has_gt, score, iou, t_iou=t)
        ds = np.concatenate([np.full(len(d), i) for i, d in enumerate(dets)]) if n else np.zeros(0)
        dsc = np.concatenate([d.scores.numpy() for d in dets]) if n else np.zeros(0)
        di = np.concatenate(per_iou) if n else np.zeros(0)
        ap = average_precision(ds, dsc, di, int(has_gt.sum()), t_iou=t)
        det[f"{t:g}"] = {
            "paper_map": o.precision,
            "tp": o.tp,
            "fp": o.fp,
            "tn": o.tn,
            "fn": o.fn,
            "ap": ap,
        }
    res["detection"] = det
    tp = classify_samples(has_gt, score, iou, t_iou=IOU_THRESHOLDS[0]) == "TP"
    rigs = input_rigs(frames)
    s_px = REPORT_WIDTH / frames.input_size[1]
    uv_err: dict[int, list] = {0: [], 1: []}
    xyz_err, ang_err = [], []
    bins_p, bins_gt = [], []
    axis_p: dict[str, list] = {"yaw": [], "pitch": [], "roll": []}
    axis_gt: dict[str, list] = {"yaw": [], "pitch": [], "roll": []}
    for i in np.flatnonzero(tp):
        rig = rigs[int(frames.seq_index[i])]
        lifted = lift_detection(parts, dets[i], 0, [rig.cam0, rig.cam1])
        for c, uv in lifted["tip_uv"].items():
            uv_err[c].append((uv - frames.tip_uv[i, c]) * s_px)
        xyz = xyz_override[i] if xyz_override is not None else lifted["tip_cam0_xyz"]
        if xyz is not None:
            xyz_err.append(np.asarray(xyz) - frames.T_cam0_tip[i, :3, 3])
        if lifted["ypr"] is not None:
            gt = np.array(ypr_from_R(frames.T_cam0_tip[i, :3, :3]))
            ang_err.append(wrap_angle(lifted["ypr"] - gt))
        if parts.orientation == "bins":
            b = parts.field_coder.components[-1].bins_per_axis  # type: ignore[attr-defined]
            from .coders import _bin_of

            y = frames.ypr[i, 0]
            g = (
                int(_bin_of(_t(y[0]), "yaw", b)) * b + int(_bin_of(_t(y[1]), "pitch", b))
            ) * b + int(_bin_of(_t(y[2]), "roll", b))
            bins_p.append(dets[i].fields["bin_probs"][0].numpy())
            bins_gt.append(g)
        if parts.orientation == "axis_bins":
            from .coders import _bin_of

            for j, a in enumerate(("yaw", "pitch", "roll")):
                if f"{a}_bin_probs" in dets[i].fields:
                    axis_p[a].append(dets[i].fields[f"{a}_bin_probs"][0].numpy())
                    axis_gt[a].append(int(_bin_of(_t(frames.ypr[i, 0, j]), a, 20)))
    fields: dict[str, Any] = {"true_positives": int(tp.sum())}
    for c in (0, 1):
        if uv_err[c]:
            st = error_stats(np.array(uv_err[c]))
            e = np.array(uv_err[c])
            fields[f"uv{c}_px"] = {
                "mae": st["mae"],
                "rmse": st["rmse"],
                "u_mae": st["mae_0"],
                "v_mae": st["mae_1"],
                "l2_mean": float(np.mean(np.linalg.norm(e, axis=1))),
                "n": st["n"],
            }
    if xyz_err:
        st = error_stats(np.array(xyz_err))
        e = np.array(xyz_err)
        fields["xyz_m"] = {
            "mae": st["mae"],
            "rmse": st["rmse"],
            "x_mae": st["mae_0"],
            "y_mae": st["mae_1"],
            "z_mae": st["mae_2"],
            "l2_mean": _finite_mean(np.linalg.norm(e, axis=1)),
            "n": st["n"],
        }
    if ang_err:
        st = error_stats(np.array(ang_err))
        fields["ypr_rad"] = {
            "yaw_mae": st["mae_0"],
            "pitch_mae": st["mae_1"],
            "roll_mae": st["mae_2"],
            "n": st["n"],
        }
    if bins_gt:
        fields["bin_map"] = bin_map(np.array(bins_p), np.array(bins_gt))
    for a in axis_p:
        if axis_gt[a]:
            fields[f"{a}_bin_map"] = bin_map(np.array(axis_p[a]), np.array(axis_gt[a]))
    res["fields"] = fields
    return res


def _finite_mean(v: np.ndarray) -> float:
    v = v[np.isfinite(v)]
    return float(v.mean()) if len(v) else float("nan")


def _t(v: float):  # noqa: ANN202 - a scalar tensor for the coders' helpers
    import torch

    return torch.tensor(float(v))


def evaluate(
    parts: SSDAFParts, frames: FrameSet, *, runtime=None, batch_size: int = 16
) -> dict[str, Any]:  # noqa: ANN001
    """Runs the model over ``frames`` and computes the paper's tables."""
    dets = run_frames(parts, frames, runtime=runtime, batch_size=batch_size)
    return evaluate_detections(parts, frames, dets)


def _f(v: Any, nd: int = 4) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    return f"{v:.{nd}f}"


def format_tables(res: dict[str, Any]) -> str:
    """The tables as text, in the paper's columns."""
    lines = [f"{res['model']} on {res['frames']} frames ({res['frames_with_box']} with a box)"]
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
                f"  (640x480 pixels; mean distance {_f(u['l2_mean'], 2)} px)"
            )
    if "xyz_m" in f:
        x = f["xyz_m"]
        lines.append(
            f"  xyz MAE {_f(x['mae'])} m  RMSE {_f(x['rmse'])} m  (x {_f(x['x_mae'])},"
            f" y {_f(x['y_mae'])}, z {_f(x['z_mae'])}; mean distance {_f(x['l2_mean'])})"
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

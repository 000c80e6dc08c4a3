"""Model choices on the validation users: checkpoints (training steps) and the depth mode.

Every choice behind a bundled checkpoint is made here, on validation users only (the cards name
them; the test users give the final figure only): which saved step to bundle, and how the
stereo-tip variant sets its depth ("fused", "triangulated", "regressed"; ``LiftContext``), and
the box-voting IoU of post-processing (``ModelConfig.vote_iou``). The network runs once per
checkpoint; each setting is only a different post-processing of the same outputs. Prints one
line per (checkpoint, vote, mode) with the figures the issue names.

Usage: ``.venv/bin/python bench/model_val.py --data data/val --manifest data/val-truth-clean.json
--ckpt runs/tri/step_*.pt [--json out.json]``
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

_BENCH = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _BENCH]
sys.path.insert(0, str(_BENCH.parent))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from model.checkpoint import load_parts  # noqa: E402
from model.evaluate import evaluate_detections  # noqa: E402
from model.pipeline import prepare_frames  # noqa: E402
from model.postprocess import PostProcessor  # noqa: E402
from model.stereo_tip import StereoTipCoder  # noqa: E402
from model.triangulation import triangulate_frames  # noqa: E402

MODES = ("fused", "triangulated", "regressed")


def mm(v: float | None) -> str:
    return f"{1000 * v:6.1f}" if v is not None and np.isfinite(v) else "   inf"


def _line(name: str, res: dict) -> str:
    d, f = res["detection"]["0.05"], res["fields"]
    e, x = f.get("error_3d_m", {}), f.get("xyz_m", {})
    y = f.get("ypr_rad", {})
    uv = f.get("uv0_px", {}).get("mae", np.nan)
    share = 100 * e.get("over_30mm_share", np.nan)
    return (
        f"{name:48s} mAP@0.05 {d['paper_map']:.4f}  uv MAE {uv:5.2f} px"
        f"  xyz MAE {mm(x.get('mae'))} RMSE {mm(x.get('rmse'))} mm  3D error mean/median/p95"
        f" {mm(e.get('mean'))} {mm(e.get('median'))} {mm(e.get('p95'))} mm"
        f"  >30 mm {share:5.1f} %  flagged {e.get('flagged_total', 0)}"
        + (
            f"  yaw/pitch/roll {y['yaw_mae']:.3f}/{y['pitch_mae']:.3f}/{y['roll_mae']:.3f} rad"
            if y
            else ""
        )
    )


def _detections_per_vote(parts, frames, votes: list[float]) -> dict[float, list]:
    """Top-5 detections of every frame for each box-voting IoU, the network run once."""
    pps = {
        v: PostProcessor(
            parts.box_coder, parts.field_coder, image_size=parts.config.image_size, vote_iou=v
        )
        for v in votes
    }
    dets: dict[float, list] = {v: [] for v in votes}
    model = parts.model.eval()
    for start in range(0, len(frames), 16):
        idx = np.arange(start, min(len(frames), start + 16))
        x, _ = frames.batch(idx, stereo=parts.stereo)
        with torch.inference_mode():
            out = model(x)
        for v, pp in pps.items():
            dets[v].extend(pp(out, parts.model.anchors, top_k=5))
    return dets


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", nargs="+", required=True)
    ap.add_argument("--manifest", type=Path, default=None)
    ap.add_argument("--ckpt", nargs="+", type=Path, required=True)
    ap.add_argument("--users", default="7,14", help="validation users")
    ap.add_argument("--triangulate", action="store_true", help="mono checkpoints: 2D x2 + rig")
    ap.add_argument("--vote", default="0", help="box-voting IoUs to try, comma-separated (0: off)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    args.vote = [float(v) for v in args.vote.split(",")]
    torch.set_num_threads(1)
    frames = prepare_frames(args.data, manifest=args.manifest)
    users = [int(u) for u in args.users.split(",")]
    frames = frames.subset(np.isin(frames.users, users))
    print(
        f"validation users {users}: {len(frames)} frames, {int(frames.has_box[:, 0].sum())} boxes"
    )
    out = {}
    for ckpt in args.ckpt:
        parts, _ = load_parts(ckpt)
        if args.triangulate:
            d0, _, xyz = triangulate_frames(parts, frames)
            res = evaluate_detections(parts, frames, d0, xyz_override=xyz)
            out[f"{ckpt}:triangulate"] = res
            print(_line(f"{ckpt.name} x2 + triangulation", res))
            continue
        per_vote = _detections_per_vote(parts, frames, args.vote)
        stereo_tip = any(isinstance(c, StereoTipCoder) for c in parts.components)
        modes = MODES if stereo_tip else ("fused",)
        for vote, dets in per_vote.items():
            for mode in modes:
                res = evaluate_detections(parts, frames, dets, depth_mode=mode)
                out[f"{ckpt}:vote{vote:g}:{mode}"] = res
                print(_line(f"{ckpt.name} vote {vote:g} {mode}", res), flush=True)
    if args.json is not None:
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()

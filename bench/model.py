"""SSD-AF figures: latency against the triangulation baseline, training throughput, and the
accuracy of the bundled checkpoints against issue 15's targets.

Run: ``.venv/bin/python bench/model.py [--quick] [--eval-json JSON...]`` (the eval JSONs of
``inspector eval --json``, e.g. ``model/weights/*.eval.json``).

Latency (one torch / onnxruntime thread, 320x240 input, ms per stereo pair): the stereo model
on its stacked pair, end to end (network + post-processing + lifting: for SSD-AF-StereoTri the
triangulation and depth fusion), against SSD-AF-2D on **a batch of two images** (both cameras in
one call) + post-processing + triangulation of the two tips. The candidates are timed
interleaved: each repetition runs every candidate for a block of calls, and the figure is the
median over repetitions of each block's median, so the machine's load hits all alike; the
ratio is formed per repetition, its median reported. The machine's PNG encode time of one
640x480 pair is printed beside them for scale. Untrained weights: latency depends only on the
architecture.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

# This script is bench/model.py: run as a script, its folder comes first on sys.path and its own
# name would shadow the `model` package. Put the repository root there instead.
_BENCH = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _BENCH]
sys.path.insert(0, str(_BENCH.parent))

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from inspector.geometry.rig import default_rig  # noqa: E402
from model.frames import FrameSet, SequenceInfo  # noqa: E402
from model.inference import lift_detection  # noqa: E402
from model.onnx_export import OnnxRuntime, export_onnx  # noqa: E402
from model.train import TrainConfig, train  # noqa: E402
from model.triangulation import TriangulationBaseline  # noqa: E402
from model.variants import build  # noqa: E402

#: Issue 15's targets for the bundled stereo model (held-out test users, truth-clean labels).
TARGETS = {
    "mean_3d_mm": 15.0,
    "median_3d_mm": 10.0,
    "xyz_rmse_mm": 25.0,
    "uv_mae_px": 2.5,
    "map_005": 0.98,
    "over_30mm_share": 0.05,
    "ypr_mae_rad": 0.15,
    "latency_ratio": 0.6,
}


def _interleaved(fns: dict[str, Callable[[], object]], *, calls: int, repeats: int) -> dict:
    """Median ms per call of each function, timed in interleaved blocks (module docstring)."""
    for fn in fns.values():  # warm-up
        for _ in range(3):
            fn()
    blocks: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            ts = []
            for _ in range(calls):
                t = time.perf_counter()
                fn()
                ts.append((time.perf_counter() - t) * 1000)
            blocks[name].append(statistics.median(ts))
    return {k: v for k, v in blocks.items()}


def png_pair_ms(repeats: int) -> float:
    """Median time to PNG-encode one textured 640x480 stereo pair (cv2, default level)."""
    rng = np.random.default_rng(0)
    noise = cv2.GaussianBlur(rng.random((480, 640)).astype(np.float32), (0, 0), 3)
    img = np.clip(128 + 400 * (noise - noise.mean()), 0, 255).astype(np.uint8)
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        cv2.imencode(".png", img)
        cv2.imencode(".png", img[:, ::-1].copy())
        ts.append((time.perf_counter() - t) * 1000)
    return statistics.median(ts)


def latency(variant: str, *, calls: int, repeats: int) -> dict[str, float]:
    """Latency figures of ``variant`` against the baseline, torch and onnxruntime."""
    prev = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        st = build(variant)
        m2 = build("2d")
        st.model.eval()
        m2.model.eval()
        rig = default_rig().scaled(320, 240)
        pair = torch.rand(1, 2, 240, 320)
        two = pair.reshape(2, 1, 240, 320)
        out: dict[str, float] = {}
        with tempfile.TemporaryDirectory() as tmp, torch.inference_mode():
            ort_s = OnnxRuntime(export_onnx(st, Path(tmp) / "s.onnx"), threads=1)
            ort_2 = OnnxRuntime(export_onnx(m2, Path(tmp) / "m2.onnx"), threads=1)
            for name, run_s, run_2 in (("torch", st.model, m2.model), ("onnx", ort_s, ort_2)):
                base = TriangulationBaseline(m2, rig, runtime=run_2)

                def stereo_e2e(r=run_s) -> object:
                    det = st.postprocess(r(pair), st.model.anchors, top_k=1)[0]
                    return lift_detection(st, det, 0, rig).tip_cam0_xyz

                blocks = _interleaved(
                    {
                        "stereo_net": lambda r=run_s: r(pair),
                        "2d_net_batch2": lambda r=run_2: r(two),
                        "stereo_e2e": stereo_e2e,
                        "baseline_e2e": lambda b=base: b(pair),
                    },
                    calls=calls,
                    repeats=repeats,
                )
                for k, v in blocks.items():
                    out[f"{name}_{k}_ms"] = statistics.median(v)
                out[f"{name}_ratio_e2e"] = statistics.median(
                    a / b for a, b in zip(blocks["stereo_e2e"], blocks["baseline_e2e"], strict=True)
                )
                out[f"{name}_ratio_net"] = statistics.median(
                    a / b
                    for a, b in zip(blocks["stereo_net"], blocks["2d_net_batch2"], strict=True)
                )
        return out
    finally:
        torch.set_num_threads(prev)


def _synthetic_frames(n: int) -> FrameSet:
    rng = np.random.default_rng(0)
    images = (rng.random((n, 2, 240, 320)) * 255).astype(np.uint8)
    box = np.tile(np.array([100.0, 80, 140, 120]), (n, 2, 1))
    rig = default_rig().scaled(320, 240)
    return FrameSet(
        images=images,
        has_box=np.ones((n, 2), bool),
        box_xyxy=box,
        tip_uv=np.tile([[120.0, 100.0], [95.0, 100.0]], (n, 1, 1)),
        tip_z=np.full((n, 2), 0.5),
        tip_range=np.full((n, 2), 0.55),
        q_xyzw=np.tile([0, 0, 0, 1.0], (n, 2, 1)),
        ypr=np.zeros((n, 2, 3)),
        ypr_ray=np.zeros((n, 2, 3)),
        keypoints_uvz=np.zeros((n, 2, 4, 3)),
        T_cam0_tip=np.tile(np.eye(4), (n, 1, 1)),
        seq_index=np.zeros(n, np.int64),
        frame_index=np.arange(n),
        timestamp_ns=np.arange(n, dtype=np.int64),
        sequences=[SequenceInfo("synthetic", "s", 0, rig.to_dict(), 320, 240)],
    )


def throughput(variants: list[str], steps: int, threads: int) -> dict[str, float]:
    prev = torch.get_num_threads()
    torch.set_num_threads(threads)
    frames = _synthetic_frames(64)
    res = {}
    try:
        for variant in variants:
            parts = build(variant)
            with tempfile.TemporaryDirectory() as tmp:
                cfg = TrainConfig(
                    steps=steps, batch_size=16, checkpoint_every=10**9, log_every=10**9
                )
                train(parts, frames, tmp, config=cfg, progress=False)  # warm-up run
                r = train(parts, frames, Path(tmp) / "b", config=cfg, progress=False)
            res[f"{variant}_images_per_s"] = r.images_per_s
            res[f"{variant}_data_share"] = r.data_share
    finally:
        torch.set_num_threads(prev)
    return res


def _mm(v: float) -> str:
    return f"{1000 * v:.1f}" if np.isfinite(v) else "inf"


def accuracy_lines(res: dict) -> list[str]:
    """One eval JSON's figures, named as everywhere else."""
    d, f = res["detection"], res["fields"]
    uv = f.get("uv0_px", {})
    out = [
        f"accuracy {res['model']} on users {res.get('users')} ({res['frames']} frames, "
        f"{f['true_positives']} TPs): mAP@0.05/0.25/0.5 {d['0.05']['paper_map']:.4f}/"
        f"{d['0.25']['paper_map']:.4f}/{d['0.5']['paper_map']:.4f}, AP@0.5 {d['0.5']['ap']:.4f},"
        f" uv MAE {uv.get('mae', float('nan')):.2f} px RMSE {uv.get('rmse', float('nan')):.2f}"
    ]
    if "xyz_m" in f:
        x, e = f["xyz_m"], f["error_3d_m"]
        out.append(
            f"  xyz MAE (per axis) {1000 * x['mae']:.1f} mm, xyz RMSE (per axis) "
            f"{1000 * x['rmse']:.1f} mm; 3D error (mean / median / p95 distance) "
            f"{_mm(e['mean'])} / {_mm(e['median'])} / {_mm(e['p95'])} mm; TPs > 30 mm "
            f"{100 * e['over_30mm_share']:.1f} % ({e['over_30mm']} of {e['n']}, flagged tips "
            f"{e['flagged_total']}: {e['flagged'] or 'none'})"
        )
    if "ypr_rad" in f:
        y = f["ypr_rad"]
        out.append(
            f"  yaw / pitch / roll MAE {y['yaw_mae']:.3f} / {y['pitch_mae']:.3f} / "
            f"{y['roll_mae']:.3f} rad"
        )
    return out


def target_lines(model: dict, baseline: dict | None) -> list[str]:
    """Issue 15's targets, met or not, for a stereo model (and its baseline, same frames)."""
    f = model["fields"]
    e, x = f["error_3d_m"], f["xyz_m"]
    rows = [
        ("mean 3D error", 1000 * e["mean"], "<=", TARGETS["mean_3d_mm"], "mm"),
        ("median 3D error", 1000 * e["median"], "<=", TARGETS["median_3d_mm"], "mm"),
        ("xyz RMSE (per axis)", 1000 * x["rmse"], "<=", TARGETS["xyz_rmse_mm"], "mm"),
        ("uv MAE (640x480)", f["uv0_px"]["mae"], "<=", TARGETS["uv_mae_px"], "px"),
        ("mAP@0.05", model["detection"]["0.05"]["paper_map"], ">=", TARGETS["map_005"], ""),
        ("TPs > 30 mm", 100 * e["over_30mm_share"], "<=", 100 * TARGETS["over_30mm_share"], "%"),
    ]
    if "ypr_rad" in f:
        for a in ("yaw", "pitch", "roll"):
            rows.append((f"{a} MAE", f["ypr_rad"][f"{a}_mae"], "<=", TARGETS["ypr_mae_rad"], "rad"))
    if baseline is not None:
        b = baseline["fields"]["error_3d_m"]
        rows.append(("mean 3D error vs baseline", 1000 * e["mean"], "<", 1000 * b["mean"], "mm"))
        rows.append(("p95 3D error vs baseline", 1000 * e["p95"], "<", 1000 * b["p95"], "mm"))
    out = [f"targets of {model['model']}:"]
    for name, v, op, t, unit in rows:
        ok = v <= t if op == "<=" else v >= t if op == ">=" else v < t
        out.append(f"  {name:28s} {v:9.4g} {unit:3s} {op} {t:.4g}: {'met' if ok else 'NOT met'}")
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--variant", default="stereo-tri-raybinned", help="the stereo model timed")
    ap.add_argument("--eval-json", nargs="*", default=[], type=Path)
    ap.add_argument(
        "--baseline-json",
        type=Path,
        default=None,
        help="eval JSON of 2D x2 + triangulation on the same frames as the first --eval-json",
    )
    ap.add_argument("--no-latency", action="store_true")
    ap.add_argument("--no-training", action="store_true")
    args = ap.parse_args()
    calls, repeats = (10, 5) if args.quick else (20, 9)
    print(
        f"# SSD-AF bench, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
        f"{platform.machine()}, {platform.python_version()}, torch {torch.__version__}"
    )
    if not args.no_latency:
        lat = latency(args.variant, calls=calls, repeats=repeats)
        print(
            f"latency, 1 thread, 320x240, ms per stereo pair (median of {repeats} interleaved "
            f"blocks of {calls} calls); PNG encode of one 640x480 pair: "
            f"{png_pair_ms(20):.2f} ms"
        )
        for rt in ("torch", "onnx"):
            print(
                f"  {rt:5}  {args.variant} net {lat[f'{rt}_stereo_net_ms']:.2f}  e2e "
                f"{lat[f'{rt}_stereo_e2e_ms']:.2f} | 2D net, batch of 2 images "
                f"{lat[f'{rt}_2d_net_batch2_ms']:.2f} | 2D x2 + triangulation e2e "
                f"{lat[f'{rt}_baseline_e2e_ms']:.2f} | ratio: e2e {lat[f'{rt}_ratio_e2e']:.2f}"
                f" (target <= {TARGETS['latency_ratio']}), net {lat[f'{rt}_ratio_net']:.2f}"
            )
    if not args.no_training:
        steps = 6 if args.quick else 20
        tp = throughput([args.variant, "stereo3d", "2d"], steps, 1)
        for v in (args.variant, "stereo3d", "2d"):
            print(
                f"training {v}, batch 16, 1 thread: {tp[f'{v}_images_per_s']:.1f} images/s, "
                f"data loading {100 * tp[f'{v}_data_share']:.1f}% of the step"
            )
    evals = [json.loads(p.read_text()) for p in args.eval_json]
    for res in evals:
        for line in accuracy_lines(res):
            print(line)
    baseline = json.loads(args.baseline_json.read_text()) if args.baseline_json else None
    if baseline is not None:
        for line in accuracy_lines(baseline):
            print(line)
    if evals and "error_3d_m" in evals[0]["fields"]:
        for line in target_lines(evals[0], baseline):
            print(line)


if __name__ == "__main__":
    main()

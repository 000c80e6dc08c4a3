"""From detection to tracking: per-frame SSD-AF vs the causal and smoothed IMU tracks.

On the captures of ``bench/track_data.py`` (held-out test users 15, 16: 20 captures covering the
patterns, controllers v1-v3 and lightings; validation users 19, 20: 10 captures), each compared
with the simulator's truth (``/truth/frame`` ``T_cam0_tip``) on the same frames:

- ``xyz_err_mm``: mean and p95 of the 3D distance between the estimated and the true tip, for
  the checkpoint's per-frame tip (``tip_cam0_xyz`` of ``inspector predict``), the tracker's
  measurement alone (that tip with its depth fused with the stereo depth of its own two pixels:
  no filter), the causal track and the smoothed track (target: causal <= per-frame / 2,
  smoothed < causal);
- ``ypr_rad``: orientation MAE per axis (yaw, pitch, roll, the paper's Table 4 measure, wrapped)
  and the mean geodesic angle, of the tracks (the variant predicts no orientation; target <=
  0.15 rad per axis);
- ``jitter_mm``: mean frame-to-frame change of the tip, against the truth's;
- ``cost_ratio``: the causal filter's time per frame over the model's inference time per frame
  (``inspector predict``'s path: resize, network, NMS, lifting; torch), both measured in this run,
  interleaved and repeated (target <= 0.1).

Frames compared: the truth tip within 1 m of cam0 and inside cam0's image (the detector's
domain), and every method has a tip there. The tracker's settings are chosen with ``--tune`` on
the validation users only; the test users give the final figures.

Usage::

    .venv/bin/python bench/track.py --data data/track --prepare          # make the captures
    .venv/bin/python bench/track.py --data data/track --tune             # choose settings (val)
    .venv/bin/python bench/track.py --data data/track [--ckpt CKPT] [--record]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from track_data import DEFAULT_CKPT, Capture, captures, paths, prepare  # noqa: E402

from inspector.geometry.transforms import rotation_angle, ypr_from_R  # noqa: E402
from inspector.recording import SequenceReader  # noqa: E402
from inspector.tracking import (  # noqa: E402
    TrackerParams,
    TrackInputs,
    measurements,
    read_track_inputs,
    run_causal,
    smooth,
)

METHODS = ("per_frame", "measurement", "causal", "smoothed")


@dataclass
class Loaded:
    capture: Capture
    inputs: TrackInputs
    truth: np.ndarray  # (N, 4, 4) T_cam0_tip
    domain: np.ndarray  # (N,) bool
    rig: Any


def load(data: Path, cap: Capture, ckpt: Path) -> Loaded:
    seq, pred = paths(data, cap, ckpt)
    with SequenceReader(seq) as r, SequenceReader(pred) as p:
        src = read_track_inputs(r, p)
        truth = {int(ts): np.reshape(o["T_cam0_tip"], (4, 4)) for ts, o in r.json_messages(
            "/truth/frame")}  # fmt: skip
        T = np.stack([truth[int(t)] for t in r.timestamps_ns])
        rig = r.rig
    pt = T[:, :3, 3]
    uv, ok = rig.cam0.project(pt)
    domain = ok & rig.cam0.in_image(np.nan_to_num(uv)) & (np.linalg.norm(pt, axis=1) <= 1.0)
    return Loaded(cap, src.inputs, T, domain, rig)


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.pi - np.mod(np.pi - a, 2 * np.pi)


def estimates(c: Loaded, params: TrackerParams) -> tuple[dict[str, np.ndarray], Any]:
    """Per method, (N, 3) tips (NaN where none); orientations of the tracks; the causal run."""
    n = len(c.inputs)
    per_frame = np.full((n, 3), np.nan)
    meas = np.full((n, 3), np.nan)
    for k, cands in enumerate(c.inputs.candidates):
        if cands:
            per_frame[k] = cands[0].tip_cam0
            meas[k] = measurements([cands[0]], params, c.inputs.rig)[0].z
    run = run_causal(c.inputs, params)
    sm = smooth(run)
    tips = {
        "per_frame": per_frame,
        "measurement": meas,
        "causal": run.result.positions(),
        "smoothed": sm.positions(),
    }
    rots = {"causal": run.result.rotations(), "smoothed": sm.rotations()}
    return {"tips": tips, "rots": rots}, run


def evaluate(loaded: list[Loaded], params: TrackerParams) -> dict[str, Any]:
    """The figures of the module docstring over ``loaded`` (frames pooled)."""
    err = {m: [] for m in METHODS}
    jit = {m: [] for m in (*METHODS, "truth")}
    ypr_err = {m: [] for m in ("causal", "smoothed")}
    geo = {m: [] for m in ("causal", "smoothed")}
    per_capture = []
    frames = compared = 0
    domain_frames = 0
    covered = {m: 0 for m in METHODS}
    latency = []
    for c in loaded:
        est, run = estimates(c, params)
        tips, rots = est["tips"], est["rots"]
        latency.append(run.result.latency_s)
        pt = c.truth[:, :3, 3]
        same = c.domain.copy()
        domain_frames += int(c.domain.sum())
        for m in METHODS:
            has = np.isfinite(tips[m]).all(axis=1)
            covered[m] += int((c.domain & has).sum())
            same &= has
        frames += len(same)
        compared += int(same.sum())
        row = {"capture": c.capture.name, "frames": int(same.sum())}
        for m in METHODS:
            e = np.linalg.norm(tips[m] - pt, axis=1)[same] * 1000
            err[m].append(e)
            row[m] = float(e.mean()) if len(e) else float("nan")
        pair = same[1:] & same[:-1]
        for m in METHODS:
            jit[m].append(np.linalg.norm(np.diff(tips[m], axis=0), axis=1)[pair] * 1000)
        jit["truth"].append(np.linalg.norm(np.diff(pt, axis=0), axis=1)[pair] * 1000)
        for m in ("causal", "smoothed"):
            R = rots[m]
            ok = same & np.isfinite(R).all(axis=(1, 2))
            if ok.any():
                a = np.stack(ypr_from_R(R[ok]), axis=1)
                b = np.stack(ypr_from_R(c.truth[ok, :3, :3]), axis=1)
                ypr_err[m].append(np.abs(_wrap(a - b)))
                geo[m].append(rotation_angle(R[ok], c.truth[ok, :3, :3]))
        per_capture.append(row)
    out: dict[str, Any] = {
        "frames": frames,
        "frames_in_domain": domain_frames,
        "frames_with_estimate": covered,
        "frames_compared": compared,
        "xyz_err_mm": {},
    }
    for m in METHODS:
        e = np.concatenate(err[m])
        out["xyz_err_mm"][m] = {"mean": float(e.mean()), "p95": float(np.percentile(e, 95))}
    out["jitter_mm"] = {m: float(np.concatenate(v).mean()) for m, v in jit.items()}
    out["ypr_rad"] = {}
    for m in ("causal", "smoothed"):
        if ypr_err[m]:
            e = np.concatenate(ypr_err[m])
            g = np.concatenate(geo[m])
            out["ypr_rad"][m] = {
                "yaw_mae": float(e[:, 0].mean()),
                "pitch_mae": float(e[:, 1].mean()),
                "roll_mae": float(e[:, 2].mean()),
                "geodesic_mean": float(g.mean()),
            }
    lat = np.concatenate(latency) * 1e3
    out["latency_ms"] = {
        "mean": float(lat.mean()),
        "p50": float(np.percentile(lat, 50)),
        "p95": float(np.percentile(lat, 95)),
    }
    out["per_capture"] = per_capture
    return out


# ------------------------------------------------------------------------------------------
# The detector's errors: why the measurement model is what it is


def detector_errors(loaded: list[Loaded]) -> dict[str, Any]:
    """The per-frame tip's error in cam0's ray frame (along the line of sight and across it),
    of the network's depth and of the stereo depth of its two pixels, with the along-ray
    error's autocorrelation at a few lags (frames; pooled over captures, domain frames)."""
    params = TrackerParams()
    rows: dict[str, list[np.ndarray]] = {"network": [], "stereo": [], "lateral": []}
    lags = (1, 3, 10, 30)
    acf: dict[str, dict[int, list[float]]] = {k: {g: [] for g in lags} for k in rows}
    for c in loaded:
        pt = c.truth[:, :3, 3]
        b = pt / np.linalg.norm(pt, axis=1, keepdims=True)
        net = np.full(len(pt), np.nan)
        st = np.full(len(pt), np.nan)
        lat = np.full(len(pt), np.nan)
        for k, cands in enumerate(c.inputs.candidates):
            if not cands or not c.domain[k]:
                continue
            e = cands[0].tip_cam0 - pt[k]
            net[k] = e @ b[k]
            lat[k] = np.linalg.norm(e - (e @ b[k]) * b[k])
            for m in measurements([cands[0]], params, c.inputs.rig):
                if m.depth == "stereo":
                    st[k] = (m.z - pt[k]) @ b[k]
        for name, v in (("network", net), ("stereo", st), ("lateral", lat)):
            rows[name].append(v)
            x = v - np.nanmean(v)
            for g in lags:
                a, bb = x[:-g], x[g:]
                ok = np.isfinite(a) & np.isfinite(bb)
                if ok.sum() > 20:
                    acf[name][g].append(float(np.corrcoef(a[ok], bb[ok])[0, 1]))
    out: dict[str, Any] = {}
    for name, vs in rows.items():
        v = np.concatenate(vs) * 1000
        v = v[np.isfinite(v)]
        out[name] = {
            "n": int(len(v)),
            "mean_abs_mm": float(np.abs(v).mean()),
            "median_abs_mm": float(np.median(np.abs(v))),
            "p95_abs_mm": float(np.percentile(np.abs(v), 95)),
            "autocorrelation": {g: float(np.mean(acf[name][g])) for g in lags},
        }
    return out


# ------------------------------------------------------------------------------------------
# Cost: the causal filter per frame vs the model's inference per frame, interleaved


def model_cost(seq: Path, ckpt: Path, frames: int) -> float:
    """Seconds per frame of ``inspector predict``'s path (resize, network, NMS, lifting), on one
    torch thread as the filter runs on one (two threads on this shared 2-core machine are
    oversubscribed and many times slower: that would flatter the ratio)."""
    import cv2
    import torch

    from model.checkpoint import load_parts
    from model.inference import lift_detection

    parts, _ = load_parts(ckpt)
    parts.model.eval()
    parts.postprocess.detections_per_img = 5
    h, w = parts.config.image_size
    with SequenceReader(seq) as r:
        rig_in = r.rig.scaled(w, h)
        pairs = [(f.image0, f.image1) for f in r.iter_frames(0, frames)]
    cams = [rig_in.cam0, rig_in.cam1]
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    with torch.inference_mode():
        for im0, im1 in pairs:
            imgs = [
                cv2.resize(im, (w, h), interpolation=cv2.INTER_AREA) if im.shape != (h, w) else im
                for im in (im0, im1)
            ]
            x = torch.from_numpy(np.stack(imgs)[None]).float().div_(255.0)
            det = parts.postprocess(parts.model(x), parts.model.anchors)[0]
            for k in range(len(det)):
                lift_detection(parts, det, k, cams)
    dt = (time.perf_counter() - t0) / len(pairs)
    torch.set_num_threads(threads)
    return dt


def filter_cost(c: Loaded, params: TrackerParams) -> tuple[float, float]:
    """(mean, median) seconds per frame of the causal tracker over a whole capture."""
    lat = run_causal(c.inputs, params).result.latency_s
    return float(lat.mean()), float(np.median(lat))


def cost(c: Loaded, seq: Path, ckpt: Path, params: TrackerParams, repeats: int) -> dict:
    model_s, filt_mean, filt_med = [], [], []
    model_cost(seq, ckpt, 4)  # warm up
    for _ in range(repeats):
        model_s.append(model_cost(seq, ckpt, 40))
        m, md = filter_cost(c, params)
        filt_mean.append(m)
        filt_med.append(md)
    model_ms = float(np.median(model_s)) * 1e3
    mean_ms = float(np.median(filt_mean)) * 1e3
    return {
        "model_ms_per_frame": model_ms,
        "filter_ms_per_frame_mean": mean_ms,
        "filter_ms_per_frame_median": float(np.median(filt_med)) * 1e3,
        "cost_ratio": mean_ms / model_ms,
        "repeats": repeats,
    }


# ------------------------------------------------------------------------------------------
# Tuning on the validation users

#: The values --tune tries for each parameter (coordinate descent from the defaults).
TUNE_SEARCH: dict[str, tuple[float, ...]] = {
    "box_rad": (0.03, 0.06),
    "lateral_rad": (0.016, 0.02),
    "gate_d2": (11.34, 25.0),
    "init_tilt_rad": (0.35,),
    "corr_along_m": (0.01, 0.02),
    "motion_accel": (0.001, 0.01),
    "stereo_per_m2": (0.06, 0.11),
    "depth_m": (0.025, 0.04),
}


def tune(
    loaded: list[Loaded], base: TrackerParams, *, passes: int = 1, skip: int = 0
) -> tuple[TrackerParams, list[dict]]:
    """Coordinate descent on the causal mean 3D error over ``loaded`` (the validation users):
    each parameter in turn takes the value of ``TUNE_SEARCH`` that lowers it most, ``passes``
    times over the list."""
    cache: dict[tuple, float] = {}
    rows: list[dict] = []

    def score(p: TrackerParams) -> float:
        key = tuple(sorted(p.to_json().items()))
        if key not in cache:
            res = evaluate(loaded, p)
            e = res["xyz_err_mm"]
            cache[key] = e["causal"]["mean"]
            row = {k: getattr(p, k) for k in TUNE_SEARCH}
            row.update(causal=e["causal"]["mean"], smoothed=e["smoothed"]["mean"])
            rows.append(row)
            print("  " + ", ".join(f"{k} {v:g}" for k, v in row.items()), flush=True)
        return cache[key]

    best = base
    best_err = score(best)
    for _ in range(passes):
        for name, values in list(TUNE_SEARCH.items())[skip:]:
            for v in values:
                cand = best.replace(**{name: v})
                err = score(cand)
                if err < best_err - 1e-9:
                    best, best_err = cand, err
    return best, rows


# ------------------------------------------------------------------------------------------


def _table(res: dict[str, Any]) -> str:
    e, j = res["xyz_err_mm"], res["jitter_mm"]
    lines = [
        "| estimate | xyz_err_mm mean | p95 | jitter_mm (truth {:.2f}) |".format(j["truth"]),
        "|---|---|---|---|",
    ]
    names = {
        "per_frame": "per-frame SSD-AF-Stereo3D (tip_cam0_xyz)",
        "measurement": "tracker's measurement alone (stereo-fused depth, no filter)",
        "causal": "causal track (online)",
        "smoothed": "smoothed track (RTS, offline)",
    }
    for m in METHODS:
        lines.append(f"| {names[m]} | {e[m]['mean']:.1f} | {e[m]['p95']:.1f} | {j[m]:.2f} |")
    lines.append("")
    lines.append("| track | yaw MAE rad | pitch MAE rad | roll MAE rad | geodesic mean rad |")
    lines.append("|---|---|---|---|---|")
    for m, o in res["ypr_rad"].items():
        lines.append(
            f"| {m} | {o['yaw_mae']:.3f} | {o['pitch_mae']:.3f} | {o['roll_mae']:.3f} | "
            f"{o['geodesic_mean']:.3f} |"
        )
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT / "data" / "track")
    ap.add_argument("--ckpt", type=Path, default=DEFAULT_CKPT)
    ap.add_argument("--prepare", action="store_true", help="make the captures first")
    ap.add_argument("--workers", type=int, default=1, help="--prepare: parallel captures")
    ap.add_argument("--tune", action="store_true", help="search TUNE_SEARCH on the validation set")
    ap.add_argument(
        "--tune-skip", type=int, default=0, help="--tune: start at this parameter of TUNE_SEARCH"
    )
    ap.add_argument("--split", choices=["test", "val"], default="test")
    ap.add_argument("--params", type=Path, default=None, help="tracker parameters (JSON)")
    ap.add_argument("--cost-repeats", type=int, default=3)
    ap.add_argument(
        "--errors", action="store_true", help="print the detector's error statistics and exit"
    )
    ap.add_argument("--json", type=Path, default=None, help="write the figures as JSON")
    ap.add_argument("--record", action="store_true", help="append the figures to RESULTS.md")
    args = ap.parse_args()

    if args.prepare:
        prepare(args.data, args.ckpt, workers=args.workers)
    params = TrackerParams()
    if args.params is not None:
        params = TrackerParams.from_json(json.loads(args.params.read_text()))
    if args.tune:
        val = [load(args.data, c, args.ckpt) for c in captures() if c.split == "val"]
        print(f"tuning on {len(val)} validation captures (users 19, 20):", flush=True)
        params, _rows = tune(val, params, skip=args.tune_skip)
        print("chosen:", json.dumps(params.to_json()))
        return 0
    caps = [c for c in captures() if c.split == args.split]
    loaded = [load(args.data, c, args.ckpt) for c in caps]
    if args.errors:
        for name, st in detector_errors(loaded).items():
            ac = ", ".join(f"lag {g}: {v:.2f}" for g, v in st["autocorrelation"].items())
            print(
                f"{name}: n {st['n']}, |error| mean {st['mean_abs_mm']:.1f} mm, median "
                f"{st['median_abs_mm']:.1f}, p95 {st['p95_abs_mm']:.1f}; autocorrelation {ac}"
            )
        return 0
    load_avg = os.getloadavg()[0]
    res = evaluate(loaded, params)
    seq0, _ = paths(args.data, caps[0], args.ckpt)
    res["cost"] = cost(loaded[0], seq0, args.ckpt, params, args.cost_repeats)
    res["params"] = params.to_json()
    c = res["cost"]
    e = res["xyz_err_mm"]
    summary = [
        _table(res),
        "",
        f"- frames compared: {res['frames_compared']} of {res['frames']} ({len(loaded)} captures,"
        f" users {sorted({x.capture.user for x in loaded})}); in the detector's domain (true tip"
        f" in cam0's image, within 1 m): {res['frames_in_domain']}, of which the per-frame model"
        f" gives a tip on {res['frames_with_estimate']['per_frame']}, the causal track on "
        f"{res['frames_with_estimate']['causal']}",
        "- causal / per-frame mean 3D error: "
        f"**{e['causal']['mean'] / e['per_frame']['mean']:.2f}** (target <= 0.5); smoothed / "
        f"causal: {e['smoothed']['mean'] / e['causal']['mean']:.2f}",
        f"- causal filter cost: {c['filter_ms_per_frame_mean']:.3f} ms per frame (median "
        f"{c['filter_ms_per_frame_median']:.3f}) vs the model's {c['model_ms_per_frame']:.2f} ms "
        f"per frame: **cost_ratio {c['cost_ratio']:.3f}** (target <= 0.1; median of "
        f"{c['repeats']} interleaved repeats)",
        f"- causal latency per frame over all captures: mean {res['latency_ms']['mean']:.3f} ms, "
        f"p50 {res['latency_ms']['p50']:.3f}, p95 {res['latency_ms']['p95']:.3f}",
        f"- load average at the start: {load_avg:.1f} on {os.cpu_count()} cores",
    ]
    text = "\n".join(summary)
    print(text)
    print("\nper capture (mean xyz_err_mm):")
    for row in res["per_capture"]:
        print(
            f"  {row['capture']}: {row['frames']} frames, per-frame {row['per_frame']:.1f}, "
            f"measurement {row['measurement']:.1f}, causal {row['causal']:.1f}, "
            f"smoothed {row['smoothed']:.1f}"
        )
    if args.json is not None:
        args.json.write_text(json.dumps(res, indent=2))
    if args.record:
        machine = (
            f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"
        )
        head = (
            f"\n## Tracking (bench/track.py) — {datetime.now(UTC):%Y-%m-%d %H:%M} UTC, {machine}, "
            "no GPU; a 2-core x86_64 VM shared with other jobs\n\n"
            f"`bench/track.py --split {args.split} --ckpt {args.ckpt.name}`: {len(loaded)} "
            f"simulated captures of {args.split} users (300 frames, 320x240), checkpoint "
            f"`{args.ckpt.name}`; tracker settings chosen on validation users 19, 20 "
            "(`--tune`).\n\n"
        )
        with open(ROOT / "bench" / "RESULTS.md", "a", encoding="utf-8") as fh:
            fh.write(head + text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Benchmark of ``inspector view``: logging throughput to an .rrd and peak memory vs length.

Figures (printed, and appended to bench/RESULTS.md with ``--record``):

1. Throughput: ``inspector view SEQ --pred PRED --save out.rrd`` on a 900-frame labelled
   sequence with one prediction file, as a multiple of real time (30 fps), next to the same
   pass that only reads and decodes the frames (the floor the viewer cannot beat).
2. Memory: peak RSS of the same command on 900 and 9,000 frames; the ratio should stay
   <= 1.3 (the view streams frames, it never loads the sequence).

Inputs: a short sequence made by the simulator and labelled by the labeller (30 frames by
default), tiled in time to the wanted length (same images and labels, new timestamps and frame
indices), plus a prediction file in ``model.predict``'s layout whose detections are the labels
plus noise (the bundled checkpoint is not needed to measure the view). Everything is written
with the real ``SequenceWriter``.

    python bench/view.py                # prints the figures
    python bench/view.py --record       # and appends them to bench/RESULTS.md
    python bench/view.py --before SRC --repeat 3 --long 0   # + CPU per frame against SRC

``--before SRC`` (a source tree of an earlier version, e.g. ``git archive REV inspector model |
tar -x -C SRC``) runs the same view with that tree's ``inspector`` first on ``sys.path``,
interleaved with this tree's (before, after, before, after, ...), and prints the median CPU
time per frame of each and their ratio: both measured in the same run, on the same inputs.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from inspector.recording import SequenceReader, SequenceWriter  # noqa: E402
from inspector.recording.records import Detection, FrameLabel, PredictionFrame  # noqa: E402

FRAME_NS = 33_333_333


def make_base(folder: Path, frames: int, seed: int) -> Path:
    """Simulates and labels a short sequence (cached in ``folder``)."""
    from inspector.labelling.pipeline import label_capture
    from inspector.synth.sequence import SequenceSimulator, SynthConfig

    raw = folder / f"base_{frames}_{seed}.raw.mcap"
    seq = folder / f"base_{frames}_{seed}.mcap"
    if not seq.exists():
        print(f"simulating {frames} frames ...", flush=True)
        SequenceSimulator(SynthConfig(frames=frames, seed=seed, pattern="pointing")).write(raw)
        label_capture(raw, seq)
    return seq


def _fake_prediction(label: FrameLabel, rng: np.random.Generator, rig) -> PredictionFrame:
    """A ``/pred/frame`` record near the label (model.predict's layout)."""
    from inspector.views.overlays import unproject_uvz

    dets = []
    cams = label.cams
    for k, score in enumerate((0.9, 0.3, 0.05)):
        tip_uv = {c: cams[c].tip_uv + rng.normal(0, 2 + 4 * k, 2) for c in (0, 1)}
        tip_z = {c: float(cams[c].tip_z) * (1 + rng.normal(0, 0.03)) for c in (0, 1)}
        box = cams[0].box_xyxy
        if box is None:
            box = np.array([300.0, 200.0, 340.0, 260.0])
        box = box + rng.normal(0, 3 + 5 * k, 4)
        p, ok = unproject_uvz(rig.cam0, tip_uv[0], tip_z[0])
        dets.append(
            Detection(
                score=score,
                box_xyxy=box,
                anchor_index=100 + k,
                anchor_xyxy=box + 4,
                tip_uv=tip_uv,
                tip_z=tip_z,
                tip_cam0_xyz=p if ok else None,
            )
        )
    return PredictionFrame(label.frame_index, label.timestamp_ns, tuple(dets))


def tile(base: Path, out: Path, pred_out: Path, n: int) -> None:
    """Writes an ``n``-frame labelled sequence repeating ``base``'s frames, and predictions."""
    if out.exists() and pred_out.exists():
        return
    print(f"writing {n} frames to {out.name} ...", flush=True)
    rng = np.random.default_rng(0)
    with SequenceReader(base) as r:
        rig = r.rig
        meta = {k: v for k, v in r.metadata.items() if k not in ("hmd_inspector", "calibration")}
        labels = list(r.labels())
        frames = [r.frame(i) for i in range(r.num_frames)]
        t0 = int(r.timestamps_ns[0])
        with SequenceWriter(out, kind="labelled", rig=rig, metadata=meta) as w:
            for i in range(n):
                src = i % len(frames)
                ts = t0 + i * FRAME_NS
                w.write_images(i, ts, frames[src].image0, frames[src].image1)
                rec = replace(labels[src], frame_index=i, timestamp_ns=ts)
                w.write_json("/labels", ts, rec.to_json())
            seq_id = w.sequence_id
    pmeta = {"prediction": {"sequence_id": seq_id, "model": "noisy-labels", "variant": "stereo3d"}}
    with SequenceWriter(pred_out, kind="predictions", metadata=pmeta, sequence_id=seq_id) as w:
        for i in range(n):
            src = i % len(labels)
            ts = t0 + i * FRAME_NS
            rec = _fake_prediction(replace(labels[src], frame_index=i, timestamp_ns=ts), rng, rig)
            w.write_json("/pred/frame", ts, rec.to_json())


_CHILD = """
import resource, sys, time
sys.path.insert(0, {root!r})
from inspector.cli import main
import inspector.commands.view, inspector.views.rerun_log, inspector.views.source  # imports
t, c = time.perf_counter(), time.process_time()
code = main({argv!r})
dt, dc = time.perf_counter() - t, time.process_time() - c
print("BENCH", code, dt, dc, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""

_DECODE = """
import resource, sys, time
sys.path.insert(0, {root!r})
from inspector.recording import SequenceReader
t, c = time.perf_counter(), time.process_time()
with SequenceReader({path!r}) as r:
    labels = sum(1 for _ in r.labels())
    n = sum(1 for _ in r.iter_frames())
dt, dc = time.perf_counter() - t, time.process_time() - c
print("BENCH", 0, dt, dc, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def _run(code: str) -> tuple[float, float, float]:
    """Runs a child Python; returns (wall seconds, CPU seconds, peak RSS in MiB)."""
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=False, cwd=ROOT
    )
    line = next((x for x in out.stdout.splitlines() if x.startswith("BENCH")), None)
    if line is None or line.split()[1] != "0":
        raise SystemExit(f"benchmark child failed:\n{out.stdout[-2000:]}\n{out.stderr[-2000:]}")
    _, _, dt, dc, rss_kb = line.split()
    return float(dt), float(dc), int(rss_kb) / 1024.0


#: Extra ``inspector view`` arguments of every run (``--image-format``).
VIEW_ARGS: list[str] = []


def view(seq: Path, pred: Path, rrd: Path, *, src: Path = ROOT) -> tuple[float, float, float]:
    argv = ["view", str(seq), "--pred", str(pred), "--save", str(rrd), *VIEW_ARGS]
    return _run(_CHILD.format(root=str(src), argv=argv))


def before_after(seq: Path, pred: Path, rrd: Path, n: int, before: Path, repeat: int) -> list[str]:
    """Interleaved runs of an earlier tree and this one: CPU ms per frame, median of each."""
    cpu: dict[str, list[float]] = {"before": [], "after": []}
    for _ in range(repeat):
        for name, src in (("before", before), ("after", ROOT)):
            _, c, _ = view(seq, pred, rrd, src=src)
            rrd.unlink()
            cpu[name].append(c / n * 1000)
    b, a = float(np.median(cpu["before"])), float(np.median(cpu["after"]))
    shown = " ".join(VIEW_ARGS) or "images as stored"
    runs = ", ".join(f"{x:.1f}/{y:.1f}" for x, y in zip(cpu["before"], cpu["after"], strict=True))
    return [
        f"- before/after, interleaved x{repeat} ({n} frames, {shown}, CPU ms per frame, "
        f"before/after: "
        f"{runs}): median **{b:.1f} ms before, {a:.1f} ms after = {b / a:.2f}x** "
        f"({1000 / a / 30:.2f}x real time per core after; goal 10x = 3.3 ms a frame)",
    ]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=900, help="throughput sequence length")
    ap.add_argument("--long", type=int, default=9000, help="long sequence for the memory ratio")
    ap.add_argument("--base-frames", type=int, default=30, help="simulated frames to tile")
    ap.add_argument("--dir", type=Path, default=None, help="keep inputs here (default: temp)")
    ap.add_argument("--record", action="store_true", help="append the figures to RESULTS.md")
    ap.add_argument(
        "--before", type=Path, default=None, help="source tree of an earlier version to compare"
    )
    ap.add_argument("--repeat", type=int, default=3, help="interleaved runs with --before")
    ap.add_argument(
        "--image-format",
        default=None,
        help="the view's --image-format (default: its own, images as stored; jpeg: what "
        "--web sends)",
    )
    args = ap.parse_args()
    if args.image_format:
        VIEW_ARGS[:] = ["--image-format", args.image_format]

    tmp = None
    if args.dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="bench_view_")
        folder = Path(tmp.name)
    else:
        folder = args.dir
        folder.mkdir(parents=True, exist_ok=True)
    base = make_base(folder, args.base_frames, seed=1)
    paths = {}
    for n in (args.frames, args.long) if args.long else (args.frames,):
        seq, pred = folder / f"seq_{n}.mcap", folder / f"seq_{n}.pred-noisy.mcap"
        tile(base, seq, pred, n)
        paths[n] = (seq, pred)

    n = args.frames
    seq, pred = paths[n]
    load = os.getloadavg()[0]
    t_decode, c_decode, rss_decode = _run(_DECODE.format(root=str(ROOT), path=str(seq)))
    t_view, c_view, rss_short = view(seq, pred, folder / "short.rrd")
    rrd_mb = (folder / "short.rrd").stat().st_size / 2**20
    (folder / "short.rrd").unlink()
    lines = []
    if args.before is not None:
        lines += before_after(seq, pred, folder / "ba.rrd", n, args.before, args.repeat)
    if args.long:
        t_long, c_long, rss_long = view(*paths[args.long], folder / "long.rrd")
        (folder / "long.rrd").unlink()
    else:
        t_long = c_long = float("nan")
        rss_long = rss_short
    ratio = rss_long / rss_short
    images = " ".join(VIEW_ARGS) or "images as stored, lossless"
    lines += [
        f"- throughput, {n} frames + 1 prediction file -> .rrd ({images}): "
        f"wall {t_view:.1f} s = {n / t_view:.1f} frames/s = **{n / t_view / 30:.2f}x real time** "
        f"(30 fps); CPU {c_view:.1f} s = {n / c_view:.1f} frames per CPU-second = "
        f"**{n / c_view / 30:.2f}x real time per core**; .rrd {rrd_mb:.0f} MiB",
        f"- baseline in the same run, reading + decoding the frames only (SequenceReader): "
        f"wall {n / t_decode:.1f} frames/s, CPU {n / c_decode:.1f} frames per CPU-second; "
        f"view / decode-only CPU cost: {c_view / c_decode:.2f}x",
        f"- machine load average at the start: {load:.1f} on {os.cpu_count()} cores (shared "
        "with other jobs: wall-clock rates understate the CPU rates)",
    ]
    if args.long:
        lines[-1:-1] = [
            f"- {args.long} frames: wall {t_long:.1f} s ({args.long / t_long:.1f} frames/s), "
            f"CPU {c_long:.1f} s ({args.long / c_long:.1f} frames per CPU-second)",
            f"- peak RSS: {rss_short:.0f} MiB for {n} frames, {rss_long:.0f} MiB for "
            f"{args.long} frames: **ratio {ratio:.2f}** (target <= 1.3); decode-only pass "
            f"{rss_decode:.0f} MiB",
        ]
    print("\n".join(lines))
    if args.record:
        machine = f"{platform.machine()}, {os.cpu_count()} cores, {platform.python_version()}"
        head = (
            f"\n## inspector view (bench/view.py) — {datetime.now(UTC):%Y-%m-%d %H:%M} UTC, "
            f"{machine}, no GPU\n\n"
            f"Inputs: {args.base_frames} simulated + labelled frames (640x480 PNG) tiled to "
            f"{n} and {args.long} frames; predictions = labels + noise, 3 detections/frame.\n\n"
        )
        with open(ROOT / "bench" / "RESULTS.md", "a", encoding="utf-8") as fh:
            fh.write(head + "\n".join(lines) + "\n")
    print(
        json.dumps(
            {
                "x_real_time_wall": n / t_view / 30,
                "x_real_time_cpu": n / c_view / 30,
                "rss_ratio": ratio,
            }
        )
    )
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

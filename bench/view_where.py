"""Where `inspector view --save` spends its CPU, per stage, in ms a frame (issue 13).

Runs the view in this process on the ``bench/view.py`` inputs (a simulated, labelled sequence
tiled to ``--frames``, one prediction file) with each stage of `SequenceLogger.log_frame`
wrapped in a CPU-time counter of the main thread (``time.thread_time``; a counter costs about a
microsecond, not the 2-3x of a profiler on Python code), and prints the stages sorted by cost,
the main thread's total and what Rerun's own threads (chunk encoding, the .rrd writer) add.

    python bench/view_where.py [--frames 300] [--dir DIR] [-- VIEW ARGS, e.g. --no-rectified]
"""

from __future__ import annotations

import argparse
import collections
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

STAGES = {
    "_log_images": "images (+ the rectified view: decode, remap, JPEG)",
    "_log_overlay": "2D overlays -> Rerun archetypes",
    "_log_debug": "debug layer -> Rerun archetypes",
    "_log_3d": "3D (transforms via rec.log, points, trails)",
    "_log_metrics": "scalars",
    "_log_states": "state lanes",
}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--dir", type=Path, default=None, help="keep inputs here (default: temp)")
    ap.add_argument("view_args", nargs="*", help="more `inspector view` arguments")
    args = ap.parse_args()

    import view as bench_view

    import inspector.views.rerun_columns as rc
    import inspector.views.rerun_log as rl
    import inspector.views.source as src
    from inspector.cli import main as cli

    tmp = tempfile.TemporaryDirectory(prefix="bench_view_where_") if args.dir is None else None
    folder = Path(tmp.name) if tmp is not None else args.dir
    folder.mkdir(parents=True, exist_ok=True)
    base = bench_view.make_base(folder, 30, seed=1)
    n = args.frames
    seq, pred = folder / f"seq_{n}.mcap", folder / f"seq_{n}.pred-noisy.mcap"
    if not seq.exists():
        bench_view.tile(base, seq, pred, n)

    acc: dict[str, float] = collections.defaultdict(float)

    def timed(fn: Callable[..., Any], key: str) -> Callable[..., Any]:
        def run(*a: Any, **k: Any) -> Any:
            c = time.thread_time()
            try:
                return fn(*a, **k)
            finally:
                acc[key] += time.thread_time() - c

        return run

    for name, key in STAGES.items():
        setattr(rl.SequenceLogger, name, timed(getattr(rl.SequenceLogger, name), key))
    rl.build_frame_scene = timed(rl.build_frame_scene, "scene (projections, errors)")
    rc.FrameBlock.flush = timed(rc.FrameBlock.flush, "FrameBlock.flush (send_columns)")
    frames = src.SequenceSource.frames

    def reading(self: Any, *a: Any, **k: Any) -> Iterator[Any]:
        it = frames(self, *a, **k)
        while True:
            c = time.thread_time()
            item = next(it, None)
            acc["reading (chunks, labels, predictions)"] += time.thread_time() - c
            if item is None:
                return
            yield item

    src.SequenceSource.frames = reading
    argv = ["view", str(seq), "--pred", str(pred), "--save", str(folder / "where.rrd")]
    c0, t0 = time.process_time(), time.thread_time()
    if cli([*argv, *args.view_args]) != 0:
        return 1
    proc, main_thread = time.process_time() - c0, time.thread_time() - t0
    (folder / "where.rrd").unlink()
    ms = 1000.0 / n
    print(f"{n} frames, view args {args.view_args or '(none)'}: CPU ms per frame")
    for key, v in sorted(acc.items(), key=lambda kv: -kv[1]):
        print(f"  {key}: {v * ms:.2f}")
    rest = main_thread - sum(acc.values())
    print(f"  other main-thread work (clears, summary, blueprint, start-up): {rest * ms:.2f}")
    print(
        f"  main thread: {main_thread * ms:.2f}; Rerun's threads: {(proc - main_thread) * ms:.2f}"
    )
    print(f"  process: {proc * ms:.2f} ms a frame = {1000 / (proc * ms) / 30:.2f}x real time")
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

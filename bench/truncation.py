"""Truncation: how much of each stream a cut recording loses (issue 12.4).

Simulates a raw capture (``inspector synth``'s simulator, default 300 frames of 640x480 PNG with
its calibration captures), labels it (``inspector label``), then cuts each file at 20 random byte
offsets (fixed seed; between the end of the first chunk and the summary, where a killed writer's
file ends), rebuilds each cut with `recover` and measures, per stream, the seconds lost before
the cut (`inspector.recording.truncation`: from the stream's first message missing from the
rebuilt file up to the time of the cut, 0 when nothing is missing). Prints the worst of the 20
cuts per stream and whether every stream stays within 1 s (the target).

Usage: ``.venv/bin/python bench/truncation.py [--frames 300] [--size 640x480] [--cuts 20]``.
"""

from __future__ import annotations

import argparse
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from inspector.labelling.pipeline import label_capture  # noqa: E402
from inspector.recording.truncation import cut_and_recover, random_cuts  # noqa: E402
from inspector.synth import SequenceSimulator, SynthConfig, parse_size  # noqa: E402

TARGET_S = 1.0


def worst_losses(path: Path, cuts: int, seed: int, workdir: Path) -> tuple[dict[str, float], int]:
    """Per topic, the largest loss over ``cuts`` random cuts; and the frames saved at the
    smallest cut."""
    worst: dict[str, float] = {}
    frames = []
    for cut in random_cuts(path, cuts, seed=seed):
        res = cut_and_recover(path, cut, workdir=workdir)
        frames.append(res.frames_saved)
        for topic, lost in res.lost_s.items():
            worst[topic] = max(worst.get(topic, 0.0), lost)
    return worst, min(frames) if frames else 0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--size", default="640x480")
    ap.add_argument("--cuts", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None, help="folder for the files (default: tmp)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = args.out or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        raw, lab = work / "trunc_raw.mcap", work / "trunc_lab.mcap"
        t0 = time.perf_counter()
        cfg = SynthConfig(frames=args.frames, size=parse_size(args.size), seed=args.seed)
        SequenceSimulator(cfg).write(raw)
        t_synth = time.perf_counter() - t0
        t0 = time.perf_counter()
        label_capture(raw, lab)
        t_label = time.perf_counter() - t0
        print(
            f"machine: {platform.node()} {platform.machine()}, Python {platform.python_version()}"
        )
        print(
            f"files: raw {raw.stat().st_size / 1e6:.1f} MB ({args.frames} frames {args.size}, "
            f"synth {t_synth:.0f} s), labelled {lab.stat().st_size / 1e6:.1f} MB "
            f"(label {t_label:.0f} s); {args.cuts} random cuts each (seed {args.seed})"
        )
        results = {}
        for name, path in (("raw", raw), ("labelled", lab)):
            results[name] = worst_losses(path, args.cuts, args.seed, work)
    topics = sorted(set(results["raw"][0]) | set(results["labelled"][0]))
    print(f"{'stream':34s} {'raw: worst s lost':>18s} {'labelled: worst s lost':>23s}")
    ok = True
    for t in topics:
        cells = []
        for name in ("raw", "labelled"):
            v = results[name][0].get(t)
            cells.append("-" if v is None else f"{v:.3f}")
            ok &= v is None or v <= TARGET_S + 1e-9
        print(f"{t:34s} {cells[0]:>18s} {cells[1]:>23s}")
    worst = max(v for r in results.values() for v in r[0].values())
    print(
        f"worst stream loss over {args.cuts} cuts of each file: {worst:.3f} s "
        f"(target <= {TARGET_S:g} s for every stream: {'met' if ok else 'NOT met'})"
    )


if __name__ == "__main__":
    main()

"""The simulated train / validation / test sets behind the bundled SSD-AF checkpoints.

One plan, written down once, split by user as the paper splits (§3.4):

- **test** users 15 and 16: every one of the 13 movement patterns for each (26 captures), the
  controller versions v1-v3 and the five lightings in turn, so every pattern, controller and
  lighting is held out; 150 frames each.
- **validation** users 7 and 14 (chosen once, before any training, and written in the cards):
  the 13 patterns each (26 captures, 90 frames each). Every choice (steps, fine-tunes,
  thresholds, fusion settings) is made on them.
- **train**: the 16 other users, 4 captures each (patterns, controllers and lightings in
  turn), 150 frames each.

Each capture is ``inspector synth --size 320x240 --image-format raw`` with its own seed
(fresh: 7000 + 100 user + k), then ``inspector label``; the raw file is removed once labelled.
Labelled files keep the simulator's ``/truth/frame``, which only benches read (the truth-clean
manifest, ``bench/truth_manifest.py``). Resumable: finished captures are skipped.

Usage: ``.venv/bin/python bench/model_data.py data [--workers 2] [--only test,val,train]``
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

PATTERNS = (
    "pointing",
    "circles",
    "figure_eight",
    "horizontal_swings",
    "vertical_swings",
    "reach_out_back",
    "wrist_twists",
    "rest",
    "fast_flicks",
    "reach_overhead",
    "side_reach",
    "tracing_square",
    "free_play",
)
CONTROLLERS = ("v1", "v2", "v3")
LIGHTINGS = ("normal", "dim", "bright", "side_light", "low_contrast")
TEST_USERS = (15, 16)
VAL_USERS = (7, 14)
TRAIN_USERS = tuple(u for u in range(1, 21) if u not in TEST_USERS + VAL_USERS)
TRAIN_CAPTURES_PER_USER = 4


@dataclass(frozen=True)
class Capture:
    """One simulated capture of the plan."""

    split: str
    user: int
    k: int
    pattern: str
    controller: str
    lighting: str
    frames: int

    @property
    def name(self) -> str:
        return f"u{self.user:02d}_{self.k:02d}_{self.pattern}_{self.controller}_{self.lighting}"

    @property
    def seed(self) -> int:
        return 7000 + 100 * self.user + self.k


def plan() -> list[Capture]:
    """Every capture of the three splits, in a fixed order."""
    out = []
    for u in TEST_USERS:
        for k, p in enumerate(PATTERNS):
            out.append(
                Capture("test", u, k, p, CONTROLLERS[(u + k) % 3], LIGHTINGS[(k + 2 * u) % 5], 150)
            )
    for u in VAL_USERS:
        for k, p in enumerate(PATTERNS):
            out.append(
                Capture("val", u, k, p, CONTROLLERS[(u + k) % 3], LIGHTINGS[(k + 3 * u) % 5], 90)
            )
    for k in range(TRAIN_CAPTURES_PER_USER):
        for u in TRAIN_USERS:
            p = PATTERNS[(5 * u + 3 * k) % 13]
            out.append(
                Capture("train", u, k, p, CONTROLLERS[(u + k) % 3], LIGHTINGS[(u + 2 * k) % 5], 150)
            )
    return out


def make(root: Path, cap: Capture, inspector: str) -> str:
    """Simulates and labels one capture (skipped when its labelled file exists)."""
    folder = root / cap.split
    folder.mkdir(parents=True, exist_ok=True)
    out = folder / f"{cap.name}.mcap"
    if out.exists():
        return f"skip {out}"
    raw = root / "raw" / f"{cap.name}.mcap"
    raw.parent.mkdir(parents=True, exist_ok=True)
    synth = [
        inspector, "synth", str(raw), "--user", str(cap.user), "--pattern", cap.pattern,
        "--controller", cap.controller, "--lighting", cap.lighting, "--frames", str(cap.frames),
        "--seed", str(cap.seed), "--size", "320x240", "--image-format", "raw", "--no-progress",
    ]  # fmt: skip
    subprocess.run(synth, check=True, capture_output=True)
    tmp = folder / f".{cap.name}.partial.mcap"
    label = [inspector, "label", str(raw), "-o", str(tmp), "--no-progress"]
    subprocess.run(label, check=True, capture_output=True)
    tmp.replace(out)
    raw.unlink()
    return f"done {out}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", type=Path)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--only", default="val,train,test", help="splits, made in this order")
    ap.add_argument("--list", action="store_true", help="print the plan and exit")
    args = ap.parse_args()
    splits = set(args.only.split(","))
    order = {s: i for i, s in enumerate(args.only.split(","))}
    caps = sorted((c for c in plan() if c.split in splits), key=lambda c: order[c.split])
    if args.list:
        for c in caps:
            print(c.split, c.name, c.seed, c.frames)
        return
    inspector = str(Path(sys.executable).with_name("inspector"))
    with ThreadPoolExecutor(args.workers) as pool:
        for msg in pool.map(lambda c: make(args.root, c, inspector), caps):
            print(msg, flush=True)


if __name__ == "__main__":
    main()

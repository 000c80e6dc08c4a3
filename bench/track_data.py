"""The captures of bench/track.py: simulated, labelled and predicted with the project's commands.

Test set: held-out users 15 and 16 (the bundled checkpoints never saw them), 20 captures of
300 frames (10 s) covering the 13 movement patterns, controllers v1-v3 and the 5 lightings.
Validation set: users 19 and 20, 10 captures with new seeds (the detector trained on other
captures of these users; the tracker's settings are chosen here, never on the test users).
320x240 images, as the bundled checkpoints were trained.

Each capture: ``inspector synth`` -> ``inspector label`` -> ``inspector predict --ckpt``.
Resumable: a step whose output exists is skipped (the prediction file is named after the
checkpoint, so ``--ckpt`` with a retrained bundle predicts again). Usage::

    .venv/bin/python bench/track_data.py --data data/track [--ckpt CKPT] [--workers 2]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from inspector.synth.controller import VERSIONS  # noqa: E402
from inspector.synth.lighting import LIGHTINGS  # noqa: E402
from inspector.synth.patterns import PATTERNS  # noqa: E402

DEFAULT_CKPT = ROOT / "model" / "weights" / "ssdaf-stereo3d.pt"
FRAMES = 300
SIZE = "320x240"
TEST_USERS = (15, 16)
VAL_USERS = (19, 20)


@dataclass(frozen=True)
class Capture:
    """One simulated capture of the bench."""

    split: str  # "test" or "val"
    user: int
    pattern: str
    controller: str
    lighting: str
    seed: int

    @property
    def name(self) -> str:
        return f"u{self.user}_{self.pattern}_{self.controller}_{self.lighting}_{self.seed}"


def captures() -> list[Capture]:
    """The test and validation captures (module docstring)."""
    lights = list(LIGHTINGS)
    out = []
    for i in range(20):
        out.append(
            Capture(
                "test",
                TEST_USERS[i % 2],
                PATTERNS[i % len(PATTERNS)],
                VERSIONS[i % len(VERSIONS)],
                lights[i % len(lights)],
                15100 + i,
            )
        )
    for i in range(10):
        out.append(
            Capture(
                "val",
                VAL_USERS[i % 2],
                PATTERNS[(3 * i + 1) % len(PATTERNS)],
                VERSIONS[(i + 1) % len(VERSIONS)],
                lights[(i + 2) % len(lights)],
                19100 + i,
            )
        )
    return out


def paths(data: Path, cap: Capture, ckpt: Path) -> tuple[Path, Path]:
    """(labelled sequence, its predictions by ``ckpt``)."""
    seq = data / cap.split / f"{cap.name}.mcap"
    return seq, seq.with_name(f"{seq.stem}.pred-{ckpt.stem}.mcap")


def _run(args: list[str]) -> None:
    cmd = [sys.executable, "-m", "inspector.cli", *args]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{done.stderr[-2000:]}")


def _partial(path: Path) -> Path:
    """Where a step writes before its output is renamed into place (an interrupted run leaves
    no half-written file under the final name)."""
    return path.with_name(f"{path.stem}.partial.mcap")


def prepare_one(data: Path, cap: Capture, ckpt: Path) -> Path:
    seq, pred = paths(data, cap, ckpt)
    seq.parent.mkdir(parents=True, exist_ok=True)
    if not seq.exists():
        raw = seq.with_name(f"{seq.stem}.raw.mcap")
        _run(
            [
                "synth", str(raw), "--user", str(cap.user), "--pattern", cap.pattern,
                "--controller", cap.controller, "--lighting", cap.lighting,
                "--frames", str(FRAMES), "--seed", str(cap.seed), "--size", SIZE,
                "--no-progress",
            ]
        )  # fmt: skip
        _run(["label", str(raw), "-o", str(_partial(seq))])
        _partial(seq).replace(seq)
        raw.unlink()
    if not pred.exists():
        _run(
            ["predict", str(seq), "--ckpt", str(ckpt), "-o", str(_partial(pred)), "--threads", "1"]
        )
        _partial(pred).replace(pred)
    return seq


def prepare(data: Path, ckpt: Path, *, workers: int = 1, split: str | None = None) -> None:
    todo = [c for c in captures() if split is None or c.split == split]
    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        for seq in pool.map(lambda c: prepare_one(data, c, ckpt), todo):
            print(f"ready: {seq}", flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, required=True, help="folder for the captures")
    ap.add_argument("--ckpt", type=Path, default=DEFAULT_CKPT)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--split", choices=["test", "val"], default=None)
    args = ap.parse_args()
    prepare(args.data, args.ckpt, workers=args.workers, split=args.split)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Recall and precision of the review queue against the simulator's truth.

For each labelled recording (``inspector synth`` then ``inspector label``; the labelled file
carries the simulator's ``/truth/frame``), a kept frame is *faulty* when its label's tip is more
than ``--fault-mm`` (default 30 mm, the paper's 3 cm) from the true tip. The queue is built
exactly as ``inspector score`` builds it (:func:`inspector.review.scoring.score_recording`) into a
fresh database; then

- recall = faulty kept frames inside a queued item / faulty kept frames;
- item precision = queued items holding at least one faulty frame / queued items;
- frame precision = faulty frames among the frames of queued items / frames of queued items.

With ``--ckpt`` the model is that checkpoint (the bundled one: ``model/weights/*.pt``); with
``--rules-only`` only the model-free rules run (label jumps, stereo disagreement), which shows
what the queue catches before any model exists. Labels never read the truth; only this script does.

Usage: ``.venv/bin/python bench/review_recall.py LABELLED.mcap... (--ckpt CKPT | --rules-only)``
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from inspector.recording import SequenceReader  # noqa: E402
from inspector.review.rules import RuleConfig, evaluate  # noqa: E402
from inspector.review.scoring import label_arrays, score_recording  # noqa: E402
from inspector.review.sources import RecordingSource  # noqa: E402
from inspector.review.store import ReviewStore  # noqa: E402


def truth_errors(path: Path) -> tuple[dict[int, float], dict[int, str]]:
    """Per frame: |label tip - true tip| in mm (kept frames) and the simulator's vicon_state."""
    with SequenceReader(path) as r:
        truth = {int(t["frame_index"]): t for _ts, t in r.json_messages("/truth/frame")}
        labels = list(r.labels())
    if not truth:
        raise SystemExit(f"{path}: no /truth/frame (not a simulated capture)")
    err, state = {}, {}
    for lab in labels:
        i = lab.frame_index
        state[i] = truth[i]["vicon_state"]
        if not lab.kept:
            continue
        a = lab.tip_cam0
        b = np.reshape(truth[i]["T_cam0_tip"], (4, 4))[:3, 3]
        err[i] = float(np.linalg.norm(a - b) * 1000)
    return err, state


def queued_spans(path: Path, db_dir: Path, ckpt: Path | None, config: RuleConfig) -> list:
    if ckpt is not None:
        from inspector.review.predictor import CheckpointPredictor

        src = RecordingSource(path)
        with ReviewStore(db_dir / f"{path.stem}.sqlite", create=True) as store:
            score_recording(store, src, CheckpointPredictor(ckpt), config=config)
            spans = [(i.frame_start, i.frame_end, i.rules) for i in store.items(status="open")]
        src.close()
        return spans
    src = RecordingSource(path)
    arrays = label_arrays(src.labels(), triangulate=src.triangulate, path=path)
    src.close()
    stretches, _, _ = evaluate(
        arrays.frame_index,
        arrays.timestamps_ns,
        tip_gt_m=arrays.tip_cam0_m,
        T_vicon_tip=arrays.T_vicon_tip,
        tip_triangulated_m=arrays.tip_triangulated_m,
        config=config,
    )
    return [(s.frame_start, s.frame_end, s.rules) for s in stretches]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recordings", nargs="+", type=Path)
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--ckpt", type=Path)
    g.add_argument("--rules-only", action="store_true")
    ap.add_argument("--fault-mm", type=float, default=30.0)
    ap.add_argument("--threshold-mm", type=float, default=30.0)
    args = ap.parse_args()
    config = RuleConfig(threshold_mm=args.threshold_mm)
    n_faulty = n_caught = n_items = n_items_true = n_qframes = n_qframes_true = 0
    by_state: Counter = Counter()
    caught_by_state: Counter = Counter()
    with tempfile.TemporaryDirectory() as d:
        for path in args.recordings:
            err, state = truth_errors(path)
            faulty = {i for i, e in err.items() if e > args.fault_mm}
            spans = queued_spans(path, Path(d), args.ckpt, config)
            queued = {f for lo, hi, _ in spans for f in range(lo, hi + 1) if f in err}
            n_faulty += len(faulty)
            n_caught += len(faulty & queued)
            for f in faulty:
                by_state[state[f]] += 1
                caught_by_state[state[f]] += f in queued
            n_items += len(spans)
            n_items_true += sum(any(f in faulty for f in range(lo, hi + 1)) for lo, hi, _ in spans)
            n_qframes += len(queued)
            n_qframes_true += len(queued & faulty)
            print(
                f"{path.name}: {len(err)} kept frames, {len(faulty)} faulty (> "
                f"{args.fault_mm:.0f} mm), {len(spans)} items, {len(faulty & queued)} caught"
            )
    mode = f"model {args.ckpt}" if args.ckpt else "rules only (no model)"
    print(
        f"queue ({mode}): recall {n_caught}/{n_faulty} = "
        f"{n_caught / max(n_faulty, 1):.3f}; item precision {n_items_true}/{n_items} = "
        f"{n_items_true / max(n_items, 1):.3f}; frame precision {n_qframes_true}/{n_qframes} = "
        f"{n_qframes_true / max(n_qframes, 1):.3f}"
    )
    print(
        "faulty frames by simulator state (caught/all): "
        + ", ".join(f"{k} {caught_by_state[k]}/{v}" for k, v in sorted(by_state.items()))
    )


if __name__ == "__main__":
    main()

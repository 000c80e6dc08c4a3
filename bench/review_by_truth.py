"""Plays the reviewer of ``inspector review`` from the simulator's truth (paper §3.2, rule 3).

The paper cleans its dataset by running a trained model over it, queueing the frames whose 3D
error exceeds 3 cm and having a person remove the invalid labels. On simulated captures the
person can be replaced by the truth the labeller never reads: this script takes every open item
of a review database that ``inspector score`` filled, looks at the frames it spans, and records
a verdict through the same store API the browser app uses (reviewer ``--reviewer``, committed
one decision at a time):

- **invalid** when at least ``--min-share`` of the item's kept frames have a label more than
  ``--fault-mm`` from the true tip (a reviewer sees the drawn cube off the hand);
- **valid** otherwise.

With ``--ranges`` the reviewer uses the page's "Invalid frames" range instead: an item holding
faulty frames is judged invalid on the span from its first to its last faulty frame only
(``decide(..., frames=(lo, hi))``), the rest of the stretch counting as valid.

Then ``inspector export --db DB -o cleaned/`` writes the cleaned manifest that ``inspector
train`` and ``inspector eval --manifest`` take. The script prints what the decisions did against
the truth: faulty frames removed / left, good frames removed.

Usage: ``.venv/bin/python bench/review_by_truth.py --db review.sqlite [--fault-mm 30]``
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from review_recall import truth_errors  # noqa: E402  (bench/ is on sys.path when run)

from inspector.review.store import ReviewStore  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--db", type=Path, required=True)
    ap.add_argument("--fault-mm", type=float, default=30.0)
    ap.add_argument("--min-share", type=float, default=0.5)
    ap.add_argument("--reviewer", default="sim-truth")
    ap.add_argument(
        "--ranges", action="store_true", help="judge only the faulty span of each item invalid"
    )
    args = ap.parse_args()
    n_valid = n_invalid = 0
    removed_faulty = removed_good = faulty_total = kept_total = 0
    with ReviewStore(args.db) as store:
        errors: dict[int, dict[int, float]] = {}
        for rec in store.recordings():
            errors[rec.id] = truth_errors(store.check_recording(rec))[0]
            e = errors[rec.id]
            kept_total += len(e)
            faulty_total += sum(v > args.fault_mm for v in e.values())
        for item in store.items(status="open"):
            e = errors[item.recording_id]
            frames = [f for f in range(item.frame_start, item.frame_end + 1) if f in e]
            bad_frames = [f for f in frames if e[f] > args.fault_mm]
            if args.ranges and bad_frames:
                lo, hi = bad_frames[0], bad_frames[-1]
                store.decide(item.id, args.reviewer, "invalid", frames=(lo, hi))
                judged = [f for f in frames if lo <= f <= hi]
            elif not args.ranges and frames and len(bad_frames) / len(frames) >= args.min_share:
                store.decide(item.id, args.reviewer, "invalid")
                judged = frames
            else:
                store.decide(item.id, args.reviewer, "valid")
                n_valid += 1
                continue
            n_invalid += 1
            removed_faulty += sum(e[f] > args.fault_mm for f in judged)
            removed_good += sum(e[f] <= args.fault_mm for f in judged)
    print(
        f"{args.db}: {n_invalid} items invalid, {n_valid} valid; of {kept_total} kept frames "
        f"{faulty_total} are faulty (> {args.fault_mm:.0f} mm): {removed_faulty} removed, "
        f"{faulty_total - removed_faulty} left; {removed_good} good frames removed"
    )


if __name__ == "__main__":
    main()

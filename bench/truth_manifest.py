"""A cleaned manifest from the simulator's truth: the "truth-clean" test and validation sets.

The labeller never reads the truth; the simulator plants label faults (gross Vicon errors,
calibration and clock errors) that §3.2's active-learning step exists to remove. For figures
on *truth-clean labels* this script excludes, in every labelled recording given, each kept
frame whose label tip is more than ``--fault-mm`` (default 10 mm: the labels on good Vicon
frames are 1.6 mm mean, 2.9 mm p95 off, bench/RESULTS.md) from the simulator's true tip, and
writes an ``inspector export``-style manifest that ``inspector eval --manifest`` and
``inspector train --manifest`` take. It prints how many frames it excluded and why.

Usage: ``.venv/bin/python bench/truth_manifest.py data/test -o data/test-truth-clean.json``
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from review_recall import truth_errors  # noqa: E402

from inspector.recording import SequenceReader  # noqa: E402
from model.data import find_recordings  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", nargs="+", type=Path, help="labelled recordings or folders")
    ap.add_argument("-o", "--output", type=Path, required=True)
    ap.add_argument("--fault-mm", type=float, default=10.0)
    args = ap.parse_args()
    recs = [r for d in args.data for r in find_recordings(d)]
    sequences, exclude = [], []
    kept = 0
    for path in recs:
        err, state = truth_errors(path)
        with SequenceReader(path) as r:
            sid = r.sequence_id
            ts = r.timestamps_ns
        sequences.append(
            {"sequence_id": sid, "recording": os.path.relpath(path, args.output.parent)}
        )
        kept += len(err)
        for i, e in sorted(err.items()):
            if e > args.fault_mm:
                exclude.append(
                    {
                        "sequence_id": sid,
                        "recording": str(path),
                        "timestamp_ns": int(ts[i]),
                        "frame_index": int(i),
                        "reason": f"label {e:.1f} mm from the simulator's truth "
                        f"(vicon_state {state[i]})",
                        "reviewer": "sim-truth",
                    }
                )
    doc = {
        "format": "hmd-cleaned-manifest",
        "version": 1,
        "sequences": sequences,
        "exclude": exclude,
    }
    tmp = args.output.with_name(args.output.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1))
    tmp.replace(args.output)
    states: dict[str, int] = {}
    for e in exclude:
        s = e["reason"].rsplit(" ", 1)[-1].rstrip(")")
        states[s] = states.get(s, 0) + 1
    print(
        f"{args.output}: {len(recs)} recordings, {kept} kept frames, {len(exclude)} excluded "
        f"(label > {args.fault_mm:g} mm from the truth; by Vicon state: {states})"
    )


if __name__ == "__main__":
    main()

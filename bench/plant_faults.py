"""Plant label faults the labeller cannot drop into a simulated raw capture's controller Vicon.

The simulator's own Vicon failures are a dropout followed by a re-initialisation (which the
labeller drops: it knows about the dropout) and gross marker swaps (kept). This script adds, on
a copy of a raw capture, the faults a Vicon also makes without any dropout before them, so that
they reach the labels:

- ``silent_reinit``: the constellation is refitted with an error of 4-7 cm and 3-12 degrees that
  decays over 0.6 s (min-jerk), as the simulator's ``reinit`` but with no dropout: its first
  frames are over 3 cm off, its tail under (frames that must *not* be queued);
- ``drift``: a marker slipping: an offset that ramps up to 1.2-2.5 cm and 0.5-2 degrees over
  0.45 s, holds 0.3 s and ramps back over 0.45 s: under 3 cm everywhere (must not be queued).

Both are applied to ``/vicon/controller`` in the body frame (``T @ err``, as
``inspector.synth.vicon.apply_events``), in windows clear of the simulator's own events; images,
IMUs and the truth are copied unchanged, so ``inspector label`` on the copy gives labels whose
error against ``/truth/frame`` is the planted one. ``OUT.planted.json`` lists the events
(Vicon-clock ns). Images are byte-identical, so a model's predictions of the original are its
predictions of the copy.

Usage: ``.venv/bin/python bench/plant_faults.py RAW.mcap -o OUT.mcap --seed N``
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from inspector.geometry import R_from_rotvec, se3  # noqa: E402
from inspector.recording import SequenceReader, SequenceWriter  # noqa: E402
from inspector.synth.kinematics import min_jerk  # noqa: E402

TOPIC = "/vicon/controller"


def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.standard_normal(3)
    return v / np.linalg.norm(v)


def plan(rng: np.random.Generator, t0: int, t1: int, busy: list[tuple[int, int]]) -> list[dict]:
    """One silent re-init and one drift in free windows of [t0, t1] (Vicon ns)."""
    out = []
    for kind, length_s in (("silent_reinit", 0.6), ("drift", 1.2)):
        for _ in range(200):
            a = int(rng.uniform(t0 + 0.3e9, t1 - (length_s + 0.3) * 1e9))
            b = a + int(length_s * 1e9)
            if all(b + 0.2e9 < x or a > y + 0.2e9 for x, y in busy):
                break
        else:
            continue
        busy.append((a, b))
        if kind == "silent_reinit":
            err_m, err_deg = rng.uniform(0.04, 0.07), rng.uniform(3.0, 12.0)
        else:
            err_m, err_deg = rng.uniform(0.012, 0.025), rng.uniform(0.5, 2.0)
        out.append(
            {
                "kind": kind,
                "start_vicon_ns": a,
                "end_vicon_ns": b,
                "error_m": float(err_m),
                "error_deg": float(err_deg),
                "axis": _unit(rng).tolist(),
                "direction": _unit(rng).tolist(),
            }
        )
    return out


def gain(e: dict, t: np.ndarray) -> np.ndarray:
    """(M,) the event's share of its full error at Vicon times t."""
    s = (t - e["start_vicon_ns"]) / (e["end_vicon_ns"] - e["start_vicon_ns"])
    inside = (s >= 0) & (s < 1)
    if e["kind"] == "silent_reinit":
        g = 1.0 - min_jerk(s)
    else:  # 0.45 s up, 0.3 s hold, 0.45 s down (of 1.2 s)
        g = np.minimum(min_jerk(s / 0.375), min_jerk((1.0 - s) / 0.375))
    return np.where(inside, g, 0.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("raw", type=Path)
    ap.add_argument("-o", "--output", type=Path, required=True)
    ap.add_argument("--seed", type=int, required=True)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    with SequenceReader(args.raw) as r:
        t, T = r.poses(TOPIC)
        truth = r.metadata.get("truth", {})
        busy = [
            (int(e["start_vicon_ns"]), int(e["end_vicon_ns"]))
            for e in truth.get("vicon_events", [])
            if e.get("subject") == "controller"
        ]
        # Dropouts are followed by the simulator's re-init: keep clear of both.
        events = plan(rng, int(t[0]), int(t[-1]), busy)
        T2 = T.copy()
        for e in events:
            g = gain(e, t)
            sel = g > 0
            rv = np.asarray(e["axis"])[None] * (np.radians(e["error_deg"]) * g[sel])[:, None]
            dp = np.asarray(e["direction"])[None] * (e["error_m"] * g[sel])[:, None]
            T2[sel] = T[sel] @ se3(R_from_rotvec(rv), dp)
        storage = "raw" if r.num_frames and r.image_storage() == "raw" else "png"
        writes = [
            (int(ts), lambda w, ts=int(ts), P=P: w.write_pose(TOPIC, ts, P, frame_id="vicon"))
            for ts, P in zip(t, T2, strict=True)
        ]
        with SequenceWriter(
            args.output,
            kind=r.kind,
            rig=r.rig,
            sequence_id=r.sequence_id,
            image_format=storage,
            inputs=[args.raw],
        ) as w:
            w.copy_metadata(r)
            topics = [ch.topic for ch in r.mcap.channels.values() if ch.topic != TOPIC]
            w.copy_messages(r, topics=topics, interleave=writes)
    side = args.output.with_suffix(".planted.json")
    side.write_text(json.dumps({"source": args.raw.name, "events": events}, indent=2) + "\n")
    print(
        f"wrote {args.output}: "
        + ", ".join(f"{e['kind']} {e['error_m'] * 1000:.0f} mm" for e in events)
    )


if __name__ == "__main__":
    main()

"""How well the review queue finds label errors, against the simulator's truth (held-out users).

For each labelled simulated capture (``inspector synth`` then ``inspector label``; the labelled
file carries the simulator's ``/truth/frame``), a kept frame is *faulty* when its label's tip is
more than ``--fault-mm`` (default 30 mm, the paper's 3 cm) from the true tip. Each capture is
scored exactly as ``inspector score`` scores it (:func:`inspector.review.scoring.score_recording`)
twice, into fresh databases: with the model (``--ckpt``, default the bundled one) and with
``--no-model``. From the stored per-frame probabilities and the queue this prints, over all
captures:

- the precision-recall curve of the label-error probability (with and without the model) and of
  the paper's rule 3 alone (the 3D error against the model, ranked by itself), on the same kept
  frames, with the area under each (average precision); ``--png`` draws them;
- at ``score``'s default operating point: recall (faulty kept frames inside a queued item / all
  faulty kept frames), frame precision (faulty frames / frames in queued items), items;
- reviewer frames per true fault found (frames a reviewer must look at / faulty frames caught),
  for the new queue and for today's (the rules of ``inspector.review.rules`` with the paper's
  rule 3 at 30 mm, as ``score`` queued before the probability);
- faulty frames by the simulator's state, and the frames with a small label error (10 mm to
  ``--fault-mm``: drifts that must *not* be queued) that were queued.

The calibration must not have seen these users: captures of a user listed in the calibration's
``trained_on.users`` are refused. Labels never read the truth; only this script (and
``score-calibrate``) does.

Usage: ``.venv/bin/python bench/review_recall.py HELDOUT_LABELLED... [--ckpt CKPT]
[--calibration FILE] [--png docs/images/label_error_pr.png]``
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from inspector.commands.model import DEFAULT_CKPT  # noqa: E402
from inspector.review.calibration import Calibration  # noqa: E402
from inspector.review.rules import RuleConfig, evaluate  # noqa: E402
from inspector.review.scoring import label_arrays, score_recording  # noqa: E402
from inspector.review.sources import RecordingSource  # noqa: E402
from inspector.review.store import ReviewStore  # noqa: E402
from inspector.review.truth import label_truth  # noqa: E402


def truth_errors(path: Path) -> tuple[dict[int, float], dict[int, str]]:
    """Per frame: |label tip - true tip| in mm (kept frames) and the simulator's vicon_state."""
    t = label_truth(path)
    return t.err_mm, t.state


def pr_curve(score: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(recall, precision, average precision) of ranking by ``score`` (NaN ranks last)."""
    s = np.nan_to_num(score, nan=-np.inf)
    order = np.argsort(-s, kind="stable")
    ys = y[order]
    tp = np.cumsum(ys)
    k = np.arange(1, len(ys) + 1)
    # Only the last of tied scores is an operating point.
    last = np.r_[s[order][1:] != s[order][:-1], True]
    recall = tp[last] / max(y.sum(), 1)
    precision = tp[last] / k[last]
    ap = float(np.sum(np.diff(np.r_[0.0, recall]) * precision))
    return recall, precision, ap


class Tally:
    """Frames queued and caught for one queue over all captures."""

    def __init__(self) -> None:
        self.items = self.items_true = self.frames = self.frames_true = 0
        self.faulty = self.caught = self.small_queued = self.small = 0
        self.by_state: Counter = Counter()
        self.caught_by_state: Counter = Counter()
        self.small_by_state: Counter = Counter()
        self.small_queued_by_state: Counter = Counter()

    def add(self, spans, err: dict[int, float], state: dict[int, str], fault_mm: float) -> None:
        faulty = {i for i, e in err.items() if e > fault_mm}
        small = {i for i, e in err.items() if 10.0 < e <= fault_mm}
        queued = {f for lo, hi in spans for f in range(lo, hi + 1) if f in err}
        self.items += len(spans)
        self.items_true += sum(any(f in faulty for f in range(lo, hi + 1)) for lo, hi in spans)
        self.frames += len(queued)
        self.frames_true += len(queued & faulty)
        self.faulty += len(faulty)
        self.caught += len(faulty & queued)
        self.small += len(small)
        self.small_queued += len(small & queued)
        for f in faulty:
            self.by_state[state[f]] += 1
            self.caught_by_state[state[f]] += f in queued
        for f in small:
            self.small_by_state[state[f]] += 1
            self.small_queued_by_state[state[f]] += f in queued

    def line(self, name: str) -> str:
        rec = self.caught / max(self.faulty, 1)
        prec = self.frames_true / max(self.frames, 1)
        per = self.frames / max(self.caught, 1)
        return (
            f"| {name} | {self.caught}/{self.faulty} = {rec:.3f} | {self.frames_true}/"
            f"{self.frames} = {prec:.3f} | {self.items_true}/{self.items} | {per:.2f} | "
            f"{self.small_queued}/{self.small} |"
        )


def evaluate_capture(path: Path, d: Path, args: argparse.Namespace) -> dict:
    """Score one capture with the model and without, as ``inspector score`` does; what the
    tallies need (runs in a worker process with ``--jobs``)."""
    import torch

    from inspector.review.predictor import CheckpointPredictor

    torch.set_num_threads(args.threads)  # a worker process of this script only
    cal = Calibration.load(args.calibration)
    predictor = CheckpointPredictor(args.ckpt, threads=args.threads)
    config = RuleConfig()
    truth = label_truth(path)
    err, state = truth.err_mm, dict(truth.state)
    if args.planted_dir is not None:
        side = args.planted_dir / f"{path.stem}.planted.json"
        events = json.loads(side.read_text())["events"] if side.is_file() else []
        for f, tv in truth.t_vicon_ns.items():
            for e in events:
                if e["start_vicon_ns"] <= tv < e["end_vicon_ns"] and state[f] == "ok":
                    state[f] = "planted " + e["kind"]
    out: dict = {"err": err, "state": state}
    for key, pred in (("model", predictor), ("no_model", None)):
        db = d / f"{path.stem}.{key}.sqlite"
        src = RecordingSource(path)
        with ReviewStore(db, create=True) as store:
            s = score_recording(store, src, pred, config=config, calibration=cal)
            rec = store.recordings()[0]
            spans = [(i.frame_start, i.frame_end) for i in store.items(status="open")]
            stored = store.evidence(rec.id)
            assert stored is not None
            if key == "model":
                arrays = label_arrays(src.labels(), triangulate=src.triangulate)
                pred_all = np.full((len(arrays.frame_index), 3), np.nan)
                pos = {int(f): k for k, f in enumerate(arrays.frame_index)}
                mid = store.model_id(predictor.name, predictor.checkpoint_sha256)
                for f, _e, xyz in store.scores(rec.id, mid):
                    if xyz is not None:
                        pred_all[pos[f]] = xyz
                old, _sev, _err = evaluate(
                    arrays.frame_index,
                    arrays.timestamps_ns,
                    tip_gt_m=arrays.tip_cam0_m,
                    tip_pred_m=pred_all,
                    T_vicon_tip=arrays.T_vicon_tip,
                    tip_triangulated_m=arrays.tip_triangulated_m,
                    config=config,
                )
                out["today"] = [(o.frame_start, o.frame_end) for o in old]
                out["rule3"] = stored.evidence.tip_error_mm
                kept = stored.evidence.frame_index
                out["y"] = np.array([err[int(f)] > args.fault_mm for f in kept])
        src.close()
        out[key] = {
            "spans": spans,
            "probability": stored.probability,
            "min_probability": s.min_probability,
            "line": f"{path.name} [{key}]: {s.kept} kept, "
            f"{sum(e > args.fault_mm for e in err.values())} faulty, {s.queued} items "
            f"({s.subset}, p >= {s.min_probability:.3f})",
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recordings", nargs="+", type=Path)
    ap.add_argument("--ckpt", type=Path, default=DEFAULT_CKPT)
    ap.add_argument("--calibration", type=Path, default=None)
    ap.add_argument("--fault-mm", type=float, default=30.0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=1, help="captures scored in parallel processes")
    ap.add_argument("--png", type=Path, default=None, help="draw the precision-recall curves")
    ap.add_argument("--db-dir", type=Path, default=None, help="keep the databases here")
    ap.add_argument(
        "--planted-dir",
        type=Path,
        default=None,
        help="folder of bench/plant_faults.py's NAME.planted.json: frames inside a planted "
        "event count under its kind",
    )
    args = ap.parse_args()
    cal = Calibration.load(args.calibration)
    trained = set(cal.trained_on.get("users", []))
    truths = {p: label_truth(p) for p in args.recordings}
    clash = sorted({t.user for t in truths.values() if t.user in trained})
    if clash:
        raise SystemExit(f"users {clash} were used to fit the calibration: not held out")
    tallies = {k: Tally() for k in ("today", "model", "no_model")}
    scores: dict[str, list[np.ndarray]] = {"model": [], "no_model": [], "rule3": []}
    ys: list[np.ndarray] = []
    points = {}
    combos: Counter = Counter()
    with tempfile.TemporaryDirectory() as tmp:
        d = args.db_dir or Path(tmp)
        d.mkdir(parents=True, exist_ok=True)
        jobs = [(path, d, args) for path in args.recordings]
        if args.jobs > 1:
            import multiprocessing as mp

            with mp.get_context("spawn").Pool(args.jobs) as pool:
                results = pool.starmap(evaluate_capture, jobs)
        else:
            results = [evaluate_capture(*j) for j in jobs]
    for path, r in zip(args.recordings, results, strict=True):
        truth = truths[path]
        combos[(truth.session.get("controller"), truth.session.get("lighting"))] += 1
        err, state = r["err"], r["state"]
        tallies["today"].add(r["today"], err, state, args.fault_mm)
        scores["rule3"].append(r["rule3"])
        ys.append(r["y"])
        for key in ("model", "no_model"):
            tallies[key].add(r[key]["spans"], err, state, args.fault_mm)
            scores[key].append(r[key]["probability"])
            points[key] = r[key]["min_probability"]
            print(r[key]["line"])
    y = np.concatenate(ys)
    print(
        f"\n{len(args.recordings)} held-out captures, users "
        f"{sorted({t.user for t in truths.values()})}; (controller, lighting): "
        + ", ".join(f"{c}/{lg} {n}" for (c, lg), n in sorted(combos.items()))
    )
    print(f"{len(y)} kept frames, {int(y.sum())} faulty (> {args.fault_mm:.0f} mm)\n")
    curves = {}
    names = {
        "model": "label-error probability, bundled model",
        "no_model": "label-error probability, no model",
        "rule3": "paper's rule 3 alone (3D error)",
    }
    for key in ("model", "no_model", "rule3"):
        curves[key] = pr_curve(np.concatenate(scores[key]), y)
        print(f"area under the precision-recall curve, {names[key]}: {curves[key][2]:.4f}")
    print(
        "\n| queue | recall | frame precision | items with a fault | reviewer frames per "
        "fault found | small errors (10-30 mm) queued |"
    )
    print("|---|---|---|---|---|---|")
    print(tallies["today"].line("today's (rules + rule 3 at 30 mm)"))
    print(tallies["model"].line(f"probability >= {points['model']:.3f}, bundled model"))
    print(tallies["no_model"].line(f"probability >= {points['no_model']:.3f}, no model"))
    for key in ("today", "model", "no_model"):
        t = tallies[key]
        print(
            f"{key}: faulty frames by simulator state (caught/all): "
            + ", ".join(f"{k} {t.caught_by_state[k]}/{v}" for k, v in sorted(t.by_state.items()))
            + "; small errors (10-30 mm) queued/all: "
            + ", ".join(
                f"{k} {t.small_queued_by_state[k]}/{v}" for k, v in sorted(t.small_by_state.items())
            )
        )
    if args.png is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from inspector.outputs import atomic_output

        fig, ax = plt.subplots(figsize=(6, 4.5), dpi=120)
        for key, style in (("model", "-"), ("no_model", "--"), ("rule3", ":")):
            r, p, a = curves[key]
            ax.plot(r, p, style, label=f"{names[key]} (AP {a:.3f})")
        for key, marker in (("model", "o"), ("no_model", "s")):
            t = tallies[key]
            ax.plot(
                t.caught / max(t.faulty, 1),
                t.frames_true / max(t.frames, 1),
                marker,
                color="k",
                label=f"score's default point ({'no model' if key == 'no_model' else 'model'})",
            )
        ax.axhline(0.8, color="grey", lw=0.5)
        ax.axvline(0.95, color="grey", lw=0.5)
        ax.set_xlabel("recall (faulty kept frames)")
        ax.set_ylabel("frame precision")
        ax.set_xlim(0, 1.01)
        ax.set_ylim(0, 1.01)
        ax.set_title(
            f"label errors > {args.fault_mm:.0f} mm, {len(args.recordings)} held-out captures"
        )
        ax.legend(fontsize=7, loc="lower left")
        fig.tight_layout()
        with atomic_output(args.png) as tmp_png:
            fig.savefig(tmp_png, format="png")
        print(f"wrote {args.png}")


if __name__ == "__main__":
    main()

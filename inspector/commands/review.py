"""`inspector score`, `review`, `export`: wiring only (the logic is in inspector.review)."""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from inspector.cluster.runtime import add_ray_argument
from inspector.errors import InputError

if TYPE_CHECKING:
    from inspector.review.app import ReviewApp
    from inspector.review.rules import RuleConfig
    from inspector.review.scoring import ScoreSummary

log = logging.getLogger(__name__)

#: Environment variable holding the review token when no --token-file is given.
TOKEN_ENV = "INSPECTOR_REVIEW_TOKEN"


def configure(name: str, parser: argparse.ArgumentParser) -> None:
    if name in ("score", "score-calibrate"):
        parser.add_argument(
            "recordings", nargs="+", type=Path, help="labelled .mcap recordings or folders of them"
        )
        model = parser.add_mutually_exclusive_group()
        model.add_argument(
            "--ckpt", type=Path, default=None, help="model checkpoint (default: the bundled one)"
        )
        model.add_argument(
            "--pred",
            type=Path,
            nargs="+",
            metavar="PRED",
            help="predictions files instead of a checkpoint (inspector predict or inspector "
            "track), one per recording, matched by sequence",
        )
        model.add_argument(
            "--no-model",
            action="store_true",
            help="no model: weigh the model-free evidence only (controller IMU, temporal "
            "consistency, label rules)",
        )
        parser.add_argument(
            "--db",
            type=Path,
            required=True,
            help="review database (created if missing; score-calibrate keeps the model's "
            "predictions there, so a second fit does not predict again)",
        )
        parser.add_argument(
            "--threshold-mm",
            type=float,
            default=30.0,
            help="queue frames whose 3D error (distance from the predicted to the labelled "
            "tip) exceeds this (paper: 30 mm)",
        )
        parser.add_argument(
            "--stereo-threshold-mm",
            type=float,
            default=10.0,
            help="queue frames whose 2D labels triangulate this far from the 3D label",
        )
        parser.add_argument(
            "--batch-size", type=int, default=16, help="image pairs per model inference"
        )
        parser.add_argument(
            "--threads", type=int, default=None, help="torch threads (with --ray: per worker, 1)"
        )
        if name == "score":
            parser.add_argument(
                "--double-review", action="store_true", help="new items need two agreeing verdicts"
            )
            add_ray_argument(parser)
            parser.add_argument(
                "--workers",
                type=int,
                default=None,
                help="with --ray: inference actors (default: the cluster's CPUs)",
            )
            parser.add_argument(
                "--calibration",
                type=Path,
                default=None,
                help="label-error calibration file (default: the bundled "
                "model/weights/label_error_calibration.json; refit with score-calibrate)",
            )
            parser.add_argument(
                "--min-probability",
                type=float,
                default=None,
                help="queue frames whose label-error probability is at least this (default: "
                "the calibration's operating point for the evidence a recording has)",
            )
            parser.set_defaults(func=_score)
        else:
            parser.add_argument(
                "-o", "--output", type=Path, required=True, help="calibration JSON to write"
            )
            parser.add_argument(
                "--fault-mm",
                type=float,
                default=30.0,
                help="a label this far from the simulator's true tip is an error (paper: 30 mm)",
            )
            parser.add_argument(
                "--target-recall",
                type=float,
                default=0.99,
                help="recall on these captures that the default operating point keeps",
            )
            parser.add_argument(
                "--min-precision",
                type=float,
                default=0.9,
                help="the default operating point is the lowest probability whose frame "
                "precision on these captures is still this high",
            )
            parser.set_defaults(func=_score_calibrate)
    elif name == "review":
        parser.add_argument("--db", type=Path, required=True, help="review database")
        parser.add_argument(
            "--port", type=int, default=8080, help="port to serve on (taken: an error)"
        )
        parser.add_argument(
            "--host",
            default="127.0.0.1",
            help="address to listen on (default loopback; any other address needs a token: "
            f"--token-file or {TOKEN_ENV})",
        )
        parser.add_argument(
            "--token-file",
            type=Path,
            default=None,
            metavar="FILE",
            help="file holding the shared token reviewers must give (else the environment "
            f"variable {TOKEN_ENV}); needed beyond loopback",
        )
        # Refused with a message: a token on the command line is visible to every user in `ps`.
        parser.add_argument("--token", default=None, help=argparse.SUPPRESS)
        parser.add_argument(
            "--reviewer",
            default=None,
            help="reviewer name of a tab whose browser has chosen none yet (default: the page "
            "asks each reviewer for a name; a browser remembers the name it chose)",
        )
        parser.add_argument(
            "--lease-s",
            type=float,
            default=60.0,
            help="how long a claimed item stays reserved without a heartbeat",
        )
        parser.add_argument(
            "--relocate",
            type=Path,
            nargs="+",
            default=None,
            metavar="PATH",
            help="re-point moved recordings (files or folders searched for the "
            "sequences), then exit",
        )
        parser.set_defaults(func=_review)
    elif name == "export":
        parser.add_argument("--db", type=Path, required=True, help="review database")
        parser.add_argument(
            "-o",
            "--output",
            type=Path,
            required=True,
            help="folder for manifest.json and the per-sequence masks",
        )
        parser.set_defaults(func=_export)
    else:  # pragma: no cover - cli.COMMANDS names only these
        raise ValueError(name)


def _expand(paths: list[Path]) -> list[Path]:
    from inspector.recording.inputs import labelled_recordings

    return labelled_recordings(paths)


def _predictor(args: argparse.Namespace, recordings: list[Path]):
    """The model of ``--ckpt`` (default: the bundled one) or ``--pred``; None with --no-model."""
    if args.no_model:
        return None
    if args.pred:
        from inspector.review.sources import sequence_id_of
        from inspector.review.stored import StoredPredictions

        predictor = StoredPredictions(args.pred)
        for path in recordings:  # before any work: every recording needs its file
            predictor.require(sequence_id_of(path), path)
        return predictor
    from inspector.commands.model import DEFAULT_CKPT
    from inspector.review.predictor import CheckpointPredictor

    return CheckpointPredictor(args.ckpt or DEFAULT_CKPT, threads=args.threads)


def _check_score_args(args: argparse.Namespace) -> None:
    if args.threshold_mm <= 0 or args.batch_size < 1:
        raise InputError("--threshold-mm must be positive and --batch-size at least 1")


def _score(args: argparse.Namespace) -> int:
    from inspector.progress import Progress
    from inspector.review.calibration import Calibration
    from inspector.review.rules import RuleConfig
    from inspector.review.scoring import score_recording
    from inspector.review.sources import RecordingSource
    from inspector.review.store import ReviewStore

    _check_score_args(args)
    if args.min_probability is not None and not 0.0 <= args.min_probability <= 1.0:
        raise InputError(f"--min-probability must be between 0 and 1, got {args.min_probability}")
    recordings = _expand(args.recordings)
    calibration = Calibration.load(args.calibration)
    config = RuleConfig(
        threshold_mm=args.threshold_mm, stereo_threshold_mm=args.stereo_threshold_mm
    )
    if args.ray is not None:
        return _score_on_ray(args, recordings, config, calibration)
    if args.workers is not None:
        raise InputError("--workers sets the inference actors of --ray; add --ray", field="workers")
    predictor = _predictor(args, recordings)
    with ReviewStore(args.db, create=True) as store:
        for path in recordings:
            src = RecordingSource(path)
            try:
                # Counts the frames predicted (kept, not yet scored): it ends at 100 %.
                with Progress(None, desc=f"score {path.name}", unit="frame") as bar:
                    s = score_recording(
                        store,
                        src,
                        predictor,
                        config=config,
                        calibration=calibration,
                        min_probability=args.min_probability,
                        batch_size=args.batch_size,
                        required_verdicts=2 if args.double_review else 1,
                        progress=bar.update,
                        on_total=bar.set_total,
                    )
            finally:
                src.close()
            print(_summary_line(path, s))
        p = store.progress()
    print(f"{args.db}: {p['remaining']} items to review, {p['reviewed']} reviewed")
    return 0


def _summary_line(path: Path, s: ScoreSummary) -> str:
    missing = ""
    if s.missing:
        missing = "; missing evidence: " + ", ".join(
            "no /imu/controller" if m == "imu" else "no model (--no-model)" for m in s.missing
        )
    return (
        f"{path}: {s.kept} kept frames ({s.predicted} predicted, {s.resumed} already "
        f"scored); evidence {s.subset}{missing}; {s.queued} items queued at label-error "
        f"probability >= {s.min_probability:.3f} (+{s.added} new, {s.updated} updated, "
        f"{s.retired} retired)"
    )


def _score_on_ray(
    args: argparse.Namespace, recordings: list[Path], config: RuleConfig, calibration: object
) -> int:
    from inspector.cluster.evidence import score_without_network_on_ray
    from inspector.cluster.runtime import ray_session
    from inspector.cluster.score import score_on_ray
    from inspector.commands.model import DEFAULT_CKPT
    from inspector.progress import Progress
    from inspector.review.calibration import Calibration
    from inspector.review.store import ReviewStore

    assert isinstance(calibration, Calibration)
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be at least 1, got {args.workers}", field="workers")
    stored = None
    if args.pred or args.no_model:
        if args.workers is not None:
            raise InputError(
                "--workers sets the inference actors, and --pred / --no-model run no network: "
                "drop --workers (the tasks use the cluster's CPUs)",
                field="workers",
            )
        from inspector.review.stored import StoredPredictions

        stored = _predictor(args, recordings)  # before any work: every recording has a file
        assert stored is None or isinstance(stored, StoredPredictions)
    with ray_session(args.ray) as ray, ReviewStore(args.db, create=True) as store:
        # A bar on a terminal, periodic plain lines in a log: the workers' results move it.
        with Progress(None, desc="score", unit="frame") as bar:

            def progress(done: int, total: int) -> None:
                if bar.total != total:
                    bar.set_total(total)
                bar.to(done)

            def summary(path: Path, s: ScoreSummary) -> None:
                bar.write(_summary_line(path, s))

            kwargs = {
                "batch_size": args.batch_size,
                "required_verdicts": 2 if args.double_review else 1,
                "min_probability": args.min_probability,
            }
            if args.pred or args.no_model:
                score_without_network_on_ray(
                    ray,
                    store,
                    recordings,
                    stored,
                    config=config,
                    calibration=calibration,
                    progress=progress,
                    on_summary=summary,
                    **kwargs,
                )
            else:
                score_on_ray(
                    ray,
                    store,
                    recordings,
                    args.ckpt or DEFAULT_CKPT,
                    config=config,
                    calibration=calibration,
                    progress=progress,
                    on_summary=summary,
                    workers=args.workers,
                    threads=args.threads,
                    **kwargs,
                )
        p = store.progress()
    print(f"{args.db}: {p['remaining']} items to review, {p['reviewed']} reviewed")
    return 0


def _score_calibrate(args: argparse.Namespace) -> int:
    import numpy as np
    from tqdm import tqdm

    from inspector.outputs import check_output
    from inspector.review.calibration import fit_calibration
    from inspector.review.rules import RuleConfig
    from inspector.review.scoring import recording_evidence
    from inspector.review.sources import RecordingSource
    from inspector.review.store import ReviewStore
    from inspector.review.truth import label_truth

    _check_score_args(args)
    if args.fault_mm <= 0 or not 0.0 < args.target_recall <= 1.0:
        raise InputError("--fault-mm must be positive and --target-recall in (0, 1]")
    recordings = _expand(args.recordings)
    check_output(args.output, inputs=recordings)
    truths = [label_truth(p) for p in recordings]  # before any work: all must be simulated
    predictor = _predictor(args, recordings)
    if predictor is None:
        raise InputError(
            "score-calibrate fits the model's evidence too: give --ckpt or --pred (or leave "
            "both out for the bundled model)"
        )
    config = RuleConfig(
        threshold_mm=args.threshold_mm, stereo_threshold_mm=args.stereo_threshold_mm
    )
    sets, faulty = [], []
    with ReviewStore(args.db, create=True) as store:
        for path, truth in zip(recordings, truths, strict=True):
            src = RecordingSource(path)
            try:
                with tqdm(
                    total=len(src.labels()), desc=path.name, unit="frame", leave=False
                ) as bar:
                    prep = recording_evidence(
                        store,
                        src,
                        predictor,
                        config=config,
                        batch_size=args.batch_size,
                        progress=bar.update,
                    )
            finally:
                src.close()
            if not prep.evidence.has_imu:
                raise InputError(
                    "no /imu/controller: calibration captures need every evidence source",
                    path=path,
                )
            sets.append(prep.evidence)
            faulty.append(
                np.array([truth.err_mm[int(f)] > args.fault_mm for f in prep.evidence.frame_index])
            )
    users = sorted({t.user for t in truths if t.user is not None})
    cal = fit_calibration(
        sets,
        faulty,
        fault_mm=args.fault_mm,
        target_recall=args.target_recall,
        min_precision=args.min_precision,
        trained_on={
            "users": users,
            "captures": [p.name for p in recordings],
            "model": getattr(predictor, "name", None),
            "checkpoint_sha256": getattr(predictor, "checkpoint_sha256", None),
            "command": "inspector score-calibrate",
        },
    )
    cal.save(args.output)
    for name, m in cal.models.items():
        t = m.train
        print(
            f"{name}: default min probability {m.min_probability:.4f}: recall "
            f"{t['recall']:.3f}, frame precision {t['precision']:.3f} on {int(t['frames'])} "
            f"training frames ({int(t['faulty'])} faulty)"
        )
    print(f"wrote {args.output} (users {users}, {len(recordings)} captures)")
    return 0


def _review(args: argparse.Namespace) -> int:
    from inspector.review.app import ReviewApp, wait_port
    from inspector.review.sources import sequence_id_of
    from inspector.review.store import ReviewStore

    if args.relocate:
        with ReviewStore(args.db) as store:
            known = {r.sequence_id for r in store.recordings()}
            found = 0
            for path in _expand(args.relocate):
                try:
                    sid = sequence_id_of(path)
                except Exception as exc:  # not a recording: say so and go on
                    log.warning("%s: skipped (%s)", path, exc)
                    continue
                if sid in known:
                    store.relocate(sid, path, verify=sequence_id_of)
                    print(f"sequence {sid} -> {path}")
                    found += 1
        print(f"re-pointed {found} of {len(known)} recordings; decisions unchanged")
        return 0
    token = _review_token(args)
    app = ReviewApp(
        args.db,
        host=args.host,
        port=args.port,
        token=token,
        reviewer=args.reviewer,
        lease_s=args.lease_s,
    )

    def on_sigterm(_signum: int, _frame: object) -> None:
        raise KeyboardInterrupt  # leave through the same path as Ctrl-C: claims released

    signal.signal(signal.SIGTERM, on_sigterm)
    app.start()
    try:  # from here on, Ctrl-C or SIGTERM at any moment stops the server cleanly
        wait_port(app)
        _print_url(app, token)
        app.wait()
    except KeyboardInterrupt:
        pass
    finally:
        app.stop()
    return 0


def _print_url(app: ReviewApp, token: str | None) -> None:
    """The page's address, once; with the token only where stdout is a terminal."""
    if token is None:
        print(f"review server: {app.url}  (Ctrl-C to stop)", flush=True)
    elif sys.stdout.isatty():
        # Once, to the terminal only: the URL with the token logs the reviewer in.
        print(
            f"review server: {app.login_url()}  (Ctrl-C to stop; this URL holds the token: give "
            "it to reviewers only)",
            flush=True,
        )
    else:
        print(
            f"review server: {app.url}  (Ctrl-C to stop; reviewers type the token on the page "
            "or append ?token=...; it is not printed where stdout is not a terminal)",
            flush=True,
        )


def _review_token(args: argparse.Namespace) -> str | None:
    """The shared token: ``--token-file``, else ``$INSPECTOR_REVIEW_TOKEN``, else None."""
    if args.token is not None:
        raise InputError(
            "--token puts the token on the command line, where `ps` shows it to every user; "
            f"put it in a file given with --token-file, or in {TOKEN_ENV}",
            field="token",
        )
    if args.token_file is not None:
        path = args.token_file
        try:
            token = path.read_text(encoding="utf-8").strip()
        except FileNotFoundError:
            raise InputError("no such token file", path=path, field="token-file") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(f"cannot read the token file ({exc})", path=path) from None
        if not token or "\n" in token:
            raise InputError(
                "the token file must hold one non-empty line", path=path, field="token-file"
            )
        if path.stat().st_mode & 0o077:
            log.warning("%s: the token file is readable by other users (chmod 600 it)", path)
        return token
    token = os.environ.get(TOKEN_ENV, "").strip()
    return token or None


def _export(args: argparse.Namespace) -> int:
    from inspector.review.export import export
    from inspector.review.store import ReviewStore

    with ReviewStore(args.db, read_only=True) as store:  # export only reads the database
        s = export(store, args.output)
    print(
        f"{s.manifest}: {s.frames_excluded} frames excluded ({s.items_decided} items decided, "
        f"{s.items_open} still open); masks in {len(s.masks)} sequence folders"
    )
    return 0

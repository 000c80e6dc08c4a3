"""`inspector train`, `eval`, `predict`, `export-onnx`: wiring only (logic in model/)."""

from __future__ import annotations

import argparse
import tempfile
from collections.abc import Callable
from pathlib import Path

from inspector.cluster.runtime import add_ray_argument
from inspector.errors import InputError

BUNDLED = Path(__file__).resolve().parents[2] / "model" / "weights"
DEFAULT_CKPT = BUNDLED / "ssdaf-stereo3d.pt"


def _users(text: str | None) -> list[int] | None:
    if text is None:
        return None
    try:
        return [int(u) for u in text.split(",") if u.strip()]
    except ValueError:
        raise InputError(f"users {text!r}: expected comma-separated integers") from None


def _threads(args: argparse.Namespace) -> None:
    import torch

    if args.threads:
        torch.set_num_threads(args.threads)


def _data_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--data",
        nargs="+",
        required=True,
        help="labelled recordings, folders of them, or a cleaned manifest (.json)",
    )
    p.add_argument(
        "--manifest",
        type=Path,
        default=None,
        help="cleaned manifest whose excluded frames are left out",
    )
    p.add_argument("--stride", type=int, default=1, help="use every N-th frame")
    p.add_argument(
        "--cache",
        type=Path,
        default=None,
        help=".npz cache of the decoded frames (written on first use)",
    )
    p.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")


def configure(name: str, parser: argparse.ArgumentParser) -> None:
    from model.variants import VARIANTS

    if name == "train":
        parser.add_argument(
            "--variant",
            required=True,
            choices=list(VARIANTS),
            help="the SSD-AF variant to train: " + ", ".join(VARIANTS),
        )
        _data_args(parser)
        parser.add_argument("--out", type=Path, required=True, help="run folder (checkpoints)")
        parser.add_argument("--steps", type=int, default=20000, help="optimizer steps in all")
        parser.add_argument(
            "--batch-size", type=int, default=16, help="image pairs per optimizer step"
        )
        parser.add_argument("--lr", type=float, default=2e-3, help="peak learning rate")
        parser.add_argument(
            "--test-users",
            default=None,
            help="comma-separated users held out (default: the --holdout highest-numbered)",
        )
        parser.add_argument(
            "--holdout",
            type=int,
            default=2,
            help="without --test-users: hold out this many highest-numbered users",
        )
        parser.add_argument(
            "--val-users", default=None, help="training users set aside for validation (best.pt)"
        )
        parser.add_argument(
            "--no-resume", action="store_true", help="start over even if OUT/last.pt exists"
        )
        parser.add_argument(
            "--no-augment",
            action="store_true",
            help="no photometric augmentation (random contrast and brightness)",
        )
        parser.add_argument(
            "--cam0-only",
            action="store_true",
            help="mono variants: do not also train on cam1's images",
        )
        parser.add_argument("--init", type=Path, default=None, help="start from a checkpoint")
        parser.add_argument(
            "--checkpoint-every",
            type=int,
            default=250,
            help="write OUT/step_NNNNNN.pt and OUT/last.pt every N steps",
        )
        parser.add_argument(
            "--max-minutes",
            type=float,
            default=None,
            help="stop (checkpointed) after this long; rerun to resume",
        )
        parser.add_argument(
            "--rerun",
            type=Path,
            default=None,
            metavar="RRD",
            help="also log the losses as Rerun scalars to this .rrd",
        )
        parser.add_argument(
            "--seed", type=int, default=0, help="seeds the batch sampling and the augmentation"
        )
        parser.set_defaults(func=_train)
    elif name == "eval":
        parser.add_argument(
            "--ckpt",
            type=Path,
            default=None,
            help="checkpoint (default: the bundled model/weights/ssdaf-stereo3d.pt)",
        )
        parser.add_argument(
            "--pred",
            nargs="+",
            type=Path,
            default=None,
            metavar="FILE",
            help="score predictions already made instead of a checkpoint: one file per "
            "recording of --data (REC.pred-NAME.mcap of inspector predict, REC.track-NAME.mcap "
            "of inspector track), all of one model",
        )
        _data_args(parser)
        parser.add_argument(
            "--users",
            default=None,
            help="users to evaluate (default: the checkpoint's held-out users)",
        )
        parser.add_argument(
            "--runtime",
            choices=["torch", "onnx"],
            default="torch",
            help="run the network in torch or through onnxruntime",
        )
        parser.add_argument(
            "--triangulate",
            action="store_true",
            help="mono checkpoint: run on both images and triangulate (baseline)",
        )
        parser.add_argument("--json", type=Path, default=None, help="write the tables as JSON")
        add_ray_argument(parser)
        parser.add_argument(
            "--workers",
            type=int,
            default=None,
            help="with --ray: inference actors (default: the cluster's CPUs)",
        )
        parser.set_defaults(func=_eval)
    elif name == "predict":
        parser.add_argument("recording", type=Path, help="the sequence (.mcap); only read")
        parser.add_argument(
            "--ckpt",
            type=Path,
            default=DEFAULT_CKPT,
            help="checkpoint (default: the bundled model/weights/ssdaf-stereo3d.pt)",
        )
        parser.add_argument(
            "-o",
            "--output",
            type=Path,
            default=None,
            help="predictions file (default: REC.pred-<model>.mcap)",
        )
        parser.add_argument(
            "--runtime",
            choices=["torch", "onnx"],
            default="torch",
            help="run the network in torch or through onnxruntime",
        )
        parser.add_argument(
            "--top-k", type=int, default=5, help="detections kept per frame, best scores first"
        )
        parser.add_argument(
            "--threads", type=int, default=0, help="torch threads (0: torch's default)"
        )
        parser.set_defaults(func=_predict)
    elif name == "export-onnx":
        parser.add_argument(
            "--ckpt",
            type=Path,
            default=DEFAULT_CKPT,
            help="checkpoint (default: the bundled model/weights/ssdaf-stereo3d.pt)",
        )
        parser.add_argument(
            "-o", "--output", type=Path, required=True, help="the ONNX file to write"
        )
        parser.set_defaults(func=_export)


def _train(args: argparse.Namespace) -> int:
    from inspector.outputs import check_output
    from model.pipeline import prepare_frames, run_training
    from model.train import TrainConfig

    if args.out.exists() and not args.out.is_dir():
        raise InputError(
            "--out is the run folder (checkpoints, run.json): not a file", path=args.out
        )
    # The run folder is created, and a file made in it, before the data is loaded.
    check_output(args.out / "run.json", inputs=[*args.data, args.manifest], parents=True)
    if args.rerun is not None:
        check_output(args.rerun, inputs=[*args.data, args.manifest, args.init])
    _threads(args)
    frames = prepare_frames(
        args.data, manifest=args.manifest, stride=args.stride, cache=args.cache, progress=True
    )
    cfg = TrainConfig(
        steps=args.steps,
        batch_size=args.batch_size,
        lr=args.lr,
        augment=not args.no_augment,
        both_cameras=not args.cam0_only,
        checkpoint_every=args.checkpoint_every,
        seed=args.seed,
    )
    on_scalars: Callable[[int, dict[str, float]], None] | None = None
    rrd = None
    if args.rerun is not None:
        import rerun as rr

        from inspector.views.rrd_output import RrdOutput
        from inspector.views.train_rerun import RerunScalarLogger

        rec = rr.RecordingStream("hmd-inspector-train")
        rrd = RrdOutput(rec, args.rerun, inputs=[*args.data, args.manifest, args.init])
        logger = RerunScalarLogger(rec)

        def log_scalars(step: int, scalars: dict[str, float]) -> None:
            rrd.check()  # a full disk stops the run here, checkpointed, with one line
            logger(step, scalars)

        on_scalars = log_scalars

    if args.no_resume and (args.out / "last.pt").exists():
        (args.out / "last.pt").unlink()
    try:
        result, info = run_training(
            args.variant,
            frames,
            args.out,
            config=cfg,
            test_users=_users(args.test_users),
            holdout=args.holdout,
            val_users=_users(args.val_users),
            init=args.init,
            on_scalars=on_scalars,
            max_wall_s=None if args.max_minutes is None else args.max_minutes * 60,
            data_description=[str(d) for d in args.data],
        )
    except BaseException:
        if rrd is not None:
            rrd.discard()
        raise
    if rrd is not None:
        rrd.commit()
    print(
        f"trained {info['title']} to step {result.step} on {info['train_frames']} frames of "
        f"users {info['train_users']} (held out: {info['test_users']}); "
        f"{result.images_per_s:.1f} images/s, data loading {100 * result.data_share:.0f}% "
        f"of the step; checkpoints in {args.out}"
    )
    return 0


def _onnx_runtime(parts, workdir: str):
    from model.onnx_export import OnnxRuntime, export_onnx

    path = export_onnx(parts, Path(workdir) / "model.onnx")
    return OnnxRuntime(path)


def _eval(args: argparse.Namespace) -> int:
    from inspector.outputs import check_outputs, write_json
    from model.checkpoint import load_parts
    from model.evaluate import format_tables
    from model.pipeline import prepare_frames, run_evaluation

    if args.pred is not None:
        return _eval_stored(args)
    args.ckpt = args.ckpt or DEFAULT_CKPT
    inputs = [*args.data, args.manifest, args.ckpt]
    check_outputs([args.json], inputs=[*inputs, args.cache])  # before any work
    if args.ray is not None:
        res = _eval_on_ray(args)
    elif args.workers is not None:
        raise InputError("--workers sets the inference actors of --ray; add --ray", field="workers")
    else:
        _threads(args)
        frames = prepare_frames(
            args.data, manifest=args.manifest, stride=args.stride, cache=args.cache, progress=True
        )
        with tempfile.TemporaryDirectory() as tmp:
            runtime = None
            if args.runtime == "onnx":
                runtime = _onnx_runtime(load_parts(args.ckpt)[0], tmp)
            res = run_evaluation(
                args.ckpt,
                frames,
                users=_users(args.users),
                runtime=runtime,
                triangulate=args.triangulate,
            )
    res["runtime"] = args.runtime
    print(format_tables(res))
    if args.json is not None:
        write_json(args.json, res, inputs=inputs, indent=2)
    return 0


def _eval_stored(args: argparse.Namespace) -> int:
    """``eval --pred``: the tables of stored predictions (a model's or a track's)."""
    from inspector.outputs import check_outputs, write_json
    from model.evaluate import format_tables
    from model.pipeline import prepare_frames, run_stored_evaluation

    for flag, given in (
        ("--ckpt", args.ckpt is not None),
        ("--ray", args.ray is not None),
        ("--workers", args.workers is not None),
        ("--triangulate", args.triangulate),
        ("--runtime onnx", args.runtime != "torch"),
    ):
        if given:
            raise InputError(
                f"--pred scores predictions already made: drop {flag} (it runs a checkpoint)",
                field="pred",
            )
    inputs = [*args.data, args.manifest, *args.pred]
    check_outputs([args.json], inputs=[*inputs, args.cache])  # before any work
    frames = prepare_frames(
        args.data, manifest=args.manifest, stride=args.stride, cache=args.cache, progress=True
    )
    res = run_stored_evaluation(args.pred, frames, users=_users(args.users))
    print(format_tables(res))
    if args.json is not None:
        write_json(args.json, res, inputs=inputs, indent=2)
    return 0


def _eval_on_ray(args: argparse.Namespace) -> dict:
    """Loading as one Ray task per recording, inference on an actor pool (torch, or the
    network exported once and run by onnxruntime; cam0 then cam1 with --triangulate); tables
    and triangulation here."""
    from inspector.cluster.evaluate import DetectionsRunner, sequence_map
    from inspector.cluster.runtime import ray_session
    from inspector.progress import Progress
    from model.pipeline import prepare_frames, run_evaluation

    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be at least 1, got {args.workers}", field="workers")
    with ray_session(args.ray) as ray:
        with Progress(None, desc="load", unit="recording") as bar:
            frames = prepare_frames(
                args.data,
                manifest=args.manifest,
                stride=args.stride,
                cache=args.cache,
                map_sequences=sequence_map(ray, progress=bar),
            )
        with (
            Progress(None, desc="eval", unit="frame") as bar,
            DetectionsRunner(
                ray,
                args.ckpt,
                runtime=args.runtime,
                workers=args.workers,
                threads=args.threads or 1,
                progress=bar,
                passes=2 if args.triangulate else 1,
            ) as detect,
        ):
            return run_evaluation(
                args.ckpt,
                frames,
                users=_users(args.users),
                triangulate=args.triangulate,
                detect=detect,
            )


def _predict(args: argparse.Namespace) -> int:
    from inspector.outputs import check_output
    from model.checkpoint import file_sha256, load_parts
    from model.predict import predict_recording

    name = args.ckpt.stem
    out = args.output or args.recording.with_name(f"{args.recording.stem}.pred-{name}.mcap")
    if not args.recording.exists():
        raise InputError("no such file", path=args.recording)
    if out.exists() and out.resolve() == args.recording.resolve():
        raise InputError("the predictions file would overwrite its sequence", path=out)
    check_output(out, inputs=[args.recording, args.ckpt])  # before loading the model
    from inspector.recording import SequenceReader

    with SequenceReader(args.recording) as rd:  # a bad recording is refused before torch loads
        rd.num_frames  # noqa: B018 - pairs the image topics
    _threads(args)
    parts, _ = load_parts(args.ckpt)
    with tempfile.TemporaryDirectory() as tmp:
        runtime = _onnx_runtime(parts, tmp) if args.runtime == "onnx" else None
        n = predict_recording(
            parts,
            args.recording,
            out,
            model_name=name,
            checkpoint=args.ckpt,
            checkpoint_sha256=file_sha256(args.ckpt),
            runtime=runtime,
            runtime_name=args.runtime,
            top_k=args.top_k,
            progress=True,  # a bar on a terminal, else a plain line every 10 s / 10 %
        )
    print(f"wrote {n} frame predictions of {parts.title} to {out}")
    return 0


def _export(args: argparse.Namespace) -> int:
    from inspector.outputs import check_output
    from model.checkpoint import file_sha256, load_parts
    from model.onnx_export import export_onnx

    check_output(args.output, inputs=[args.ckpt])
    parts, _ = load_parts(args.ckpt)
    export_onnx(
        parts,
        args.output,
        metadata={"checkpoint_sha256": file_sha256(args.ckpt)},
        inputs=[args.ckpt],
    )
    print(f"wrote {parts.title} as ONNX to {args.output}")
    return 0

"""`inspector label`, `inspector stats`, `inspector import` and `inspector import-hot3d`: wiring
only (logic in inspector.labelling)."""

from __future__ import annotations

import argparse
from pathlib import Path

from inspector.cluster.runtime import add_ray_argument


def configure(name: str, parser: argparse.ArgumentParser) -> None:
    if name == "label":
        parser.add_argument(
            "raw",
            type=Path,
            help="the raw capture (.mcap), or a folder of them (each labelled into -o FOLDER "
            "under its name; complete outputs are kept, so a rerun resumes)",
        )
        parser.add_argument(
            "-o",
            "--output",
            type=Path,
            required=True,
            help="the labelled sequence to write (never the input), or the folder of them",
        )
        parser.add_argument(
            "--handeye",
            type=Path,
            default=None,
            help="recording with the hand-eye capture (default: the raw capture)",
        )
        parser.add_argument(
            "--tip",
            type=Path,
            default=None,
            help="recording with the tip capture (default: the raw capture)",
        )
        parser.add_argument(
            "--handeye-method",
            default="auto",
            choices=["auto", "TSAI", "PARK", "HORAUD", "ANDREFF", "DANIILIDIS"],
            help="hand-eye solver (auto: lowest target-consistency residual)",
        )
        parser.add_argument(
            "--json",
            type=Path,
            default=None,
            help="also write the report (and truth errors) as JSON here",
        )
        parser.add_argument(
            "--no-progress",
            action="store_true",
            help="no progress (otherwise a bar on a terminal, a line every 10 s in a log)",
        )
        add_ray_argument(parser)
        parser.set_defaults(func=_label)
    elif name == "stats":
        parser.add_argument(
            "labelled",
            type=Path,
            nargs="+",
            help="labelled sequences (.mcap) or folders of them (prediction, track and audit "
            "files among them are skipped)",
        )
        parser.add_argument("--out", type=Path, required=True, help="folder for PNG and JSON")
        parser.add_argument(
            "--rerun",
            type=Path,
            default=None,
            metavar="OUT.rrd",
            help="also log the statistics to this Rerun file",
        )
        parser.set_defaults(func=_stats)
    elif name == "import":
        parser.add_argument(
            "directory", type=Path, help="capture directory (layout: recordings/README.md)"
        )
        parser.add_argument(
            "-o", "--output", type=Path, required=True, help="the raw capture to write (.mcap)"
        )
        parser.add_argument(
            "--calibration",
            type=Path,
            default=None,
            metavar="FILE",
            help="the stereo calibration, when it is not in the directory: calibration.json "
            "(ours), an Aria online_calibration.jsonl or a Quest 3 camera_models.json "
            "(default: whichever of these the directory holds)",
        )
        parser.add_argument(
            "--no-progress",
            action="store_true",
            help="no progress (otherwise a bar on a terminal, a line every 10 s in a log)",
        )
        parser.set_defaults(func=_import)
    elif name == "import-hot3d":
        parser.add_argument(
            "clip",
            type=Path,
            metavar="CLIP_OR_DIR",
            help="a HOT3D-Clips clip: clip-<ID>.tar or the folder it extracts to",
        )
        parser.add_argument(
            "--object",
            required=True,
            metavar="ID",
            help="the object (its BOP id, a key of the clip's objects.json) that plays the "
            "controller: its pose is the tip frame, its model's bounding box the hand cube",
        )
        parser.add_argument(
            "-o", "--output", type=Path, required=True, help="the labelled sequence to write"
        )
        parser.add_argument(
            "--models",
            type=Path,
            default=None,
            metavar="DIR",
            help="folder of the object models obj_<ID>.glb (default: object_models_eval or "
            "object_models beside the clip's split folder)",
        )
        parser.add_argument(
            "--image-format",
            choices=["png", "jpeg", "raw"],
            default="png",
            help="how the images are stored (default: %(default)s, a lossless copy of the "
            "clip's decoded JPEG pixels; jpeg re-encodes them, raw is foxglove.RawImage)",
        )
        parser.add_argument(
            "--min-visibility",
            type=float,
            default=0.0,
            help="flag frames whose visible fraction of the object in cam0 is at most this as "
            "not_visible (default: %(default)s: only frames where none of it is visible)",
        )
        parser.add_argument(
            "--no-progress",
            action="store_true",
            help="no progress (otherwise a bar on a terminal, a line every 10 s in a log)",
        )
        parser.set_defaults(func=_import_hot3d)
    else:  # pragma: no cover - cli.COMMANDS names only these
        raise ValueError(name)


def _bar(desc: str, *, enabled: bool):
    """A ``progress(done, total)`` callback: a bar on a terminal, plain lines otherwise."""
    from inspector.progress import Progress

    bar: Progress | None = None

    def update(done: int, total: int) -> None:
        nonlocal bar
        if bar is None:
            bar = Progress(total, desc=desc, unit="frame", enabled=enabled)
        bar.to(done)
        if done >= total:
            bar.close()

    return update


def _label(args: argparse.Namespace) -> int:
    from inspector.labelling.pipeline import label_capture
    from inspector.labelling.scoring import format_report, score_against_truth
    from inspector.outputs import check_outputs, write_json
    from inspector.recording.reader import SequenceReader

    if args.raw.is_dir():
        return _label_folder(args)
    if args.ray is not None:
        from inspector.errors import InputError

        raise InputError(
            "--ray labels a folder of captures, one task each; give the folder", path=args.raw
        )
    inputs = [args.raw, args.handeye, args.tip]
    check_outputs([args.output, args.json], inputs=inputs)  # before any work
    report = label_capture(
        args.raw,
        args.output,
        handeye_path=args.handeye,
        tip_path=args.tip,
        handeye_method=args.handeye_method,
        progress=_bar("label", enabled=not args.no_progress),
    )
    with SequenceReader(args.raw) as reader:
        scores = score_against_truth(reader, report)
    print(f"{args.raw} -> {args.output}")
    print(format_report(report, scores))
    if args.json is not None:
        out = {"labelling": report.metadata(), "truth_errors": scores.as_dict() if scores else None}
        write_json(args.json, out, inputs=inputs, indent=1)
    return 0


def _label_folder(args: argparse.Namespace) -> int:
    from inspector.errors import InputError
    from inspector.labelling.folder import label_folder
    from inspector.outputs import check_outputs, write_json
    from inspector.progress import Progress

    if args.handeye is not None or args.tip is not None:
        raise InputError(
            "a folder's captures are labelled with their own calibration captures: drop "
            "--handeye / --tip (or label one capture at a time)",
            path=args.raw,
        )
    check_outputs([args.json], inputs=[args.raw])  # before any work
    # A bar on a terminal, periodic plain lines in a log (the --ray workers feed it too).
    with Progress(None, desc="label", unit="frame", enabled=not args.no_progress) as bar:

        def done(res: dict) -> None:
            c = res["labelling"]["counts"]
            bar.write(
                f"{res['raw']} -> {args.output / res['output']}: "
                + ", ".join(f"{k} {v}" for k, v in c.items())
            )

        def progress(done_frames: int, total: int) -> None:
            if bar.total != total:
                bar.set_total(total)
            bar.to(done_frames)

        if args.ray is not None:
            from inspector.cluster.label import ray_label_runner
            from inspector.cluster.runtime import ray_session

            with ray_session(args.ray) as ray:
                report = label_folder(
                    args.raw,
                    args.output,
                    handeye_method=args.handeye_method,
                    runner=ray_label_runner(ray, handeye_method=args.handeye_method, bar=bar),
                    on_done=done,
                )
        else:
            report = label_folder(
                args.raw,
                args.output,
                handeye_method=args.handeye_method,
                on_done=done,
                progress=progress,
            )
    print(
        f"{args.raw} -> {args.output}: {report.labelled} captures labelled, {report.skipped} "
        f"already complete"
        + (f", {len(report.not_raw)} not raw (skipped)" if report.not_raw else "")
    )
    if args.json is not None:
        write_json(args.json, report.as_dict(), inputs=[args.raw], indent=1)
    return 0


def _stats(args: argparse.Namespace) -> int:
    from inspector.errors import InputError
    from inspector.labelling.stats import accumulate, figure_paths, write_figures
    from inspector.outputs import check_outputs
    from inspector.recording.reader import SequenceReader

    if args.out.exists() and not args.out.is_dir():
        raise InputError(
            "--out must be a folder (the figures and stats.json go in it)", path=args.out
        )
    from inspector.recording.inputs import labelled_recordings

    recordings = labelled_recordings(args.labelled)  # a glob's prediction files skipped
    outputs = [*figure_paths(args.out), args.rerun]
    check_outputs(outputs, inputs=recordings)  # before any work
    readers = []
    try:
        for p in recordings:
            readers.append(SequenceReader(p))
        stats = accumulate(readers)
    finally:
        for r in readers:
            r.close()
    paths = write_figures(stats, args.out, inputs=args.labelled)
    if args.rerun is not None:
        from inspector.views.stats_rerun import save_stats_rrd

        save_stats_rrd(stats, args.rerun, inputs=args.labelled)
        paths.append(args.rerun)
    c = stats.counts
    print(
        f"{len(readers)} sequences, {c['total']} frames: {c['kept']} kept, {c['dropped']} dropped "
        f"(out_of_range {c['out_of_range']}, vicon_lost {c['vicon_lost']}, reinit {c['reinit']})"
    )
    for p in paths:
        print(f"  wrote {p}")
    return 0


def _import(args: argparse.Namespace) -> int:
    from inspector.labelling.importer import import_directory
    from inspector.outputs import check_output

    check_output(args.output, inputs=[args.directory, args.calibration])
    report = import_directory(
        args.directory,
        args.output,
        calibration=args.calibration,
        progress=_bar("import", enabled=not args.no_progress),
    )
    print(
        f"{args.directory} -> {args.output}: {report.frames} image pairs, calibration "
        f"{report.calibration} ({report.layout})"
    )
    for part in report.missing:
        print(f"  missing {part.name}: {part.consequence}")
    return 0


def _import_hot3d(args: argparse.Namespace) -> int:
    from inspector.labelling.hot3d import import_hot3d_clip

    report = import_hot3d_clip(
        args.clip,
        args.output,
        object_id=args.object,
        models=args.models,
        image_format=args.image_format,
        min_visibility=args.min_visibility,
        progress=_bar("import-hot3d", enabled=not args.no_progress),
    )
    c = report.counts
    lo, hi = report.box_m
    size = " x ".join(f"{(b - a) * 100:.1f}" for a, b in zip(lo, hi, strict=True))
    print(
        f"{args.clip} -> {args.output}: {report.frames} frames ({report.device}), object "
        f"{args.object} ({report.model.name}, box {size} cm): {c['kept']} kept, "
        f"{c['dropped']} flagged (not_visible {c.get('not_visible', 0)}, vicon_lost "
        f"{c['vicon_lost']}, out_of_range {c['out_of_range']})"
    )
    return 0

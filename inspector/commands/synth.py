"""`inspector synth` and `inspector synth-dataset`: wiring only (logic in inspector.synth)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from inspector.cluster.runtime import add_ray_argument
from inspector.errors import InputError

if TYPE_CHECKING:
    from inspector.synth.dataset import DatasetReport, Job


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def configure(name: str, parser: argparse.ArgumentParser) -> None:
    if name == "synth":
        parser.add_argument("output", nargs="?", type=Path, help="the .mcap file to write")
        parser.add_argument("--user", type=_int, default=1, help="user 1..20 (default 1)")
        parser.add_argument("--pattern", default="pointing", help="movement pattern (see --list)")
        parser.add_argument("--controller", default="v1", help="controller version v1, v2 or v3")
        parser.add_argument("--frames", type=_int, default=300, help="stereo pairs (default 300)")
        parser.add_argument("--seed", type=_int, default=0, help="random seed (default 0)")
        parser.add_argument("--size", default="640x480", help="image size WxH (default 640x480)")
        parser.add_argument("--lighting", default=None, help="lighting (default: from the seed)")
        parser.add_argument(
            "--image-format",
            default="png",
            choices=("png", "jpeg", "raw"),
            help="png (default), jpeg, or raw: foxglove.RawImage mono8 (fast to read, larger)",
        )
        parser.add_argument(
            "--calibration-only",
            action="store_true",
            help="write only the hand-eye and tip calibration captures (kind 'calibration')",
        )
        parser.add_argument(
            "--handeye-views",
            type=_int,
            default=24,
            help="views of the hand-eye capture (default 24; fewer only for quick tests)",
        )
        parser.add_argument(
            "--markers",
            default="as-captured",
            choices=("as-captured", "always", "never"),
            help="tracking markers: as-captured (default: hidden by the hand unless the pose "
            "shows them), always (every marker in front of the camera drawn) or never (none)",
        )
        parser.add_argument("--list", action="store_true", help="list patterns and users, exit")
        parser.add_argument(
            "--contact-sheet",
            type=Path,
            metavar="PNG",
            help="save one labelled frame of each pattern as a grid PNG and exit",
        )
        parser.add_argument(
            "--both-cameras", action="store_true", help="contact sheet: cam0 and cam1 side by side"
        )
        parser.add_argument("--no-progress", action="store_true", help="no progress bar")
        parser.set_defaults(func=_synth)
    elif name == "synth-dataset":
        parser.add_argument("output_dir", type=Path, help="folder of the dataset (created)")
        parser.add_argument("--users", default="20", help="count (20 = users 1..20) or list 1,4-6")
        parser.add_argument("--patterns", default="all", help="'all' or a comma list")
        parser.add_argument("--controllers", default="all", help="'all' or a comma list of v1..v3")
        parser.add_argument(
            "--frames-per-sequence", type=_int, default=900, help="stereo pairs per file"
        )
        parser.add_argument(
            "--workers",
            type=_int,
            default=2,
            help="worker processes (local; with --ray one task per file on the cluster's CPUs)",
        )
        parser.add_argument("--size", default="640x480", help="image size WxH (default 640x480)")
        parser.add_argument("--seed", type=_int, default=0, help="random seed (default 0)")
        parser.add_argument("--lighting", default=None, help="lighting (default: per file)")
        parser.add_argument(
            "--handeye-views",
            type=_int,
            default=24,
            help="views of each hand-eye capture (default 24; fewer only for quick tests)",
        )
        parser.add_argument(
            "--image-format",
            default="png",
            choices=("png", "jpeg", "raw"),
            help="png (default), jpeg, or raw: foxglove.RawImage mono8 (fast to read, larger)",
        )
        parser.add_argument("--no-progress", action="store_true", help="no progress bar")
        add_ray_argument(parser)
        parser.set_defaults(func=_dataset)
    else:  # pragma: no cover - cli.COMMANDS names only these two
        raise ValueError(name)


def _list() -> int:
    from inspector.synth import LIGHTINGS, PATTERNS, VERSIONS, all_users, pattern_info

    print("Movement patterns (rate at speed 1; extent at amplitude 1):")
    for name in PATTERNS:
        info = pattern_info(name)
        rate = f"{info.rate_hz:.2f} Hz" if info.rate_hz else "aperiodic"
        print(f"  {name:18s} {rate:>10s}  {info.extent_m:.2f} m  {info.description}")
    print("\nUsers:")
    print(
        "  user  shoulder_h  shoulder_w  upper_arm  forearm  hand  speed  amplitude  "
        "head_follow  sleeves"
    )
    for u in all_users():
        print(
            f"  {u.index:4d}  {u.shoulder_height_m:8.2f} m  {u.shoulder_width_m:8.2f} m  "
            f"{u.upper_arm_m:7.3f} m  {u.forearm_m:5.3f} m  {u.hand_scale:4.2f}  {u.speed:5.2f}  "
            f"{u.amplitude:9.2f}  {u.head_follow:11.2f}  {'short' if u.short_sleeves else 'long'}"
        )
    print(f"\nControllers: {', '.join(VERSIONS)}    Lightings: {', '.join(LIGHTINGS)}")
    return 0


def _synth(args: argparse.Namespace) -> int:
    from inspector.synth import SequenceSimulator, SynthConfig, parse_size

    if args.list:
        return _list()
    size = parse_size(args.size)
    if args.contact_sheet is not None:
        from inspector.synth.contact_sheet import save_contact_sheet

        path = save_contact_sheet(
            args.contact_sheet, seed=args.seed, size=size, both_cameras=args.both_cameras
        )
        print(f"wrote {path}")
        return 0
    if args.output is None:
        raise InputError(
            "give an output .mcap path (or --list / --contact-sheet PNG)", field="output"
        )
    _check_output(args.output)
    cfg = SynthConfig(
        user=args.user,
        pattern=args.pattern,
        controller=args.controller,
        frames=args.frames,
        seed=args.seed,
        size=size,
        lighting=args.lighting,
        calibration_only=args.calibration_only,
        image_format=args.image_format,
        handeye_views=args.handeye_views,
        markers=args.markers,
    )
    cfg.validate()
    sim = SequenceSimulator(cfg)
    total = 0 if cfg.calibration_only else cfg.frames
    from inspector.progress import Progress

    # A bar on a terminal, a plain line every 10 s / 10 % in a log.
    with Progress(total, desc=args.output.name, enabled=not args.no_progress) as bar:
        summary = sim.write(
            args.output,
            progress=bar.to,
            keep_partial=False,
            clean_stale=True,
        )
    states = ", ".join(f"{k} {v}" for k, v in summary.vicon_states.items() if v)
    print(
        f"wrote {summary.path}: {summary.kind}, {summary.frames} frames, lighting "
        f"{summary.lighting}, vicon states: {states or '-'}, frames with visible markers: "
        f"{summary.frames_with_visible_markers}"
    )
    return 0


def _check_output(path: Path) -> None:
    from inspector.outputs import check_output

    if path.is_dir():
        raise InputError("output path is a folder; give a .mcap file name", path=path)
    check_output(path)


def _dataset(args: argparse.Namespace) -> int:
    from inspector.progress import Progress
    from inspector.synth import PATTERNS, VERSIONS, SynthConfig, parse_size
    from inspector.synth.dataset import parse_choice, parse_users, plan, run_dataset

    users = parse_users(args.users)
    patterns = parse_choice(args.patterns, PATTERNS, "patterns")
    controllers = parse_choice(args.controllers, VERSIONS, "controllers")
    if args.frames_per_sequence < 0:
        raise InputError(
            f"--frames-per-sequence must be >= 0, got {args.frames_per_sequence}",
            field="frames-per-sequence",
        )
    template = SynthConfig(
        frames=args.frames_per_sequence,
        seed=args.seed,
        size=parse_size(args.size),
        lighting=args.lighting,
        image_format=args.image_format,
        handeye_views=args.handeye_views,
    )
    template.validate()
    jobs = plan(users, patterns, controllers, template)
    if args.ray is not None:
        report = _dataset_on_ray(args, jobs)
    else:
        bar = Progress(
            len(jobs), desc=str(args.output_dir), unit="file", enabled=not args.no_progress
        )

        def done(res: dict) -> None:
            bar.update(1)

        try:
            report = run_dataset(args.output_dir, jobs, workers=args.workers, on_done=done)
            bar.update(report.skipped)
        finally:
            bar.close()
    print(
        f"{report.out_dir}: {report.total} files ({report.written} written, {report.skipped} "
        f"already complete, {report.removed_temporaries} stale temporaries removed); "
        f"manifest {report.manifest}"
    )
    return 0


def _dataset_on_ray(args: argparse.Namespace, jobs: list[Job]) -> DatasetReport:
    """The files as Ray tasks; one bar over the frames to write, fed by the workers."""
    from inspector.cluster.runtime import ray_session
    from inspector.cluster.synth import ray_runner
    from inspector.progress import Progress
    from inspector.synth.dataset import run_dataset

    with ray_session(args.ray) as ray:
        with Progress(
            None, desc="synth-dataset", unit="frame", enabled=not args.no_progress
        ) as bar:

            def done(res: dict) -> None:
                bar.update(0, note=f"{res['file']} {res['seconds']:.0f} s")

            return run_dataset(args.output_dir, jobs, on_done=done, runner=ray_runner(ray, bar=bar))

"""`inspector label`, `inspector stats` and `inspector import`: wiring only (logic in
inspector.labelling)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def configure(name: str, parser: argparse.ArgumentParser) -> None:
    if name == "label":
        parser.add_argument("raw", type=Path, help="the raw capture (.mcap)")
        parser.add_argument(
            "-o",
            "--output",
            type=Path,
            required=True,
            help="the labelled sequence to write (never the input)",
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
        parser.add_argument("--no-progress", action="store_true", help="no progress bar")
        parser.set_defaults(func=_label)
    elif name == "stats":
        parser.add_argument("labelled", type=Path, nargs="+", help="labelled sequences (.mcap)")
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
        parser.add_argument("--no-progress", action="store_true", help="no progress bar")
        parser.set_defaults(func=_import)
    else:  # pragma: no cover - cli.COMMANDS names only these
        raise ValueError(name)


def _bar(total_desc: str, disable: bool):
    from tqdm import tqdm

    bar = None

    def update(done: int, total: int) -> None:
        nonlocal bar
        if bar is None:
            bar = tqdm(
                total=total,
                desc=total_desc,
                unit="frame",
                disable=disable,
                file=sys.stderr,
                leave=False,
            )
        bar.n = done
        bar.refresh()
        if done >= total:
            bar.close()

    return update


def _label(args: argparse.Namespace) -> int:
    from inspector.labelling.pipeline import label_capture
    from inspector.labelling.scoring import format_report, score_against_truth
    from inspector.outputs import check_outputs, write_json
    from inspector.recording.reader import SequenceReader

    inputs = [args.raw, args.handeye, args.tip]
    check_outputs([args.output, args.json], inputs=inputs)  # before any work
    report = label_capture(
        args.raw,
        args.output,
        handeye_path=args.handeye,
        tip_path=args.tip,
        handeye_method=args.handeye_method,
        progress=_bar("label", args.no_progress or not sys.stderr.isatty()),
    )
    with SequenceReader(args.raw) as reader:
        scores = score_against_truth(reader, report)
    print(f"{args.raw} -> {args.output}")
    print(format_report(report, scores))
    if args.json is not None:
        out = {"labelling": report.metadata(), "truth_errors": scores.as_dict() if scores else None}
        write_json(args.json, out, inputs=inputs, indent=1)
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
    outputs = [*figure_paths(args.out), args.rerun]
    check_outputs(outputs, inputs=args.labelled, parents=True)  # before any work
    readers = []
    try:
        for p in args.labelled:
            if not p.is_file():
                raise InputError("labelled sequence not found", path=p)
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

    check_output(args.output, inputs=[args.directory])

    n = import_directory(
        args.directory,
        args.output,
        progress=_bar("import", args.no_progress or not sys.stderr.isatty()),
    )
    print(f"{args.directory} -> {args.output}: {n} image pairs")
    return 0

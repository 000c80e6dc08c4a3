"""The `inspector` command: argument parsing and dispatch only.

Command modules are imported lazily, so `inspector --help` and light commands start fast and do
not pay for importing torch or rerun.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from collections.abc import Sequence

from inspector import __version__
from inspector.errors import InspectorError

# (command, module under inspector.commands, one-line help). Order is the order of --help.
COMMANDS: list[tuple[str, str, str]] = [
    ("info", "recording", "print a summary of a recording (topics, rates, cameras, Vicon gaps)"),
    ("recover", "recording", "rebuild a truncated recording from its complete chunks"),
    ("synth", "synth", "simulate one raw capture (stereo fisheye, Vicon, IMU, calibration, truth)"),
    ("synth-dataset", "synth", "simulate users x patterns x controllers, resumable, N workers"),
    ("label", "labelling", "auto-label a raw capture: calibrations, clock, eq. 2, boxes, cleaning"),
    (
        "stats",
        "labelling",
        "dataset statistics of labelled sequences (heatmap, histograms, counts)",
    ),
    (
        "import",
        "labelling",
        "turn a capture directory (images, CSVs, calibration) into a raw capture",
    ),
    (
        "import-hot3d",
        "labelling",
        "turn a HOT3D-Clips clip into a labelled sequence whose controller is one object",
    ),
    ("view", "view", "view a sequence and its predictions in Rerun (native, web or .rrd)"),
    ("serve", "view", "serve a sequence and its predictions in the browser (viser 3D scene)"),
    ("demo", "view", "first run: make a labelled, predicted sample sequence and open the view"),
    ("train", "model", "train an SSD-AF variant on labelled sequences (split by user, resumable)"),
    ("eval", "model", "the paper's tables (mAP, uv / xyz / angle errors) for a checkpoint"),
    ("predict", "model", "write a model's predictions for a sequence (REC.pred-NAME.mcap)"),
    ("export-onnx", "model", "export a checkpoint's network to ONNX"),
    (
        "track",
        "track",
        "fuse per-frame predictions with the controller and headset IMUs (REC.track-NAME.mcap)",
    ),
    ("audit", "audit", "integrated gradients: do visible markers drive SSD-AF? (or --summary)"),
    ("score", "review", "weigh each label's evidence and queue the likely label errors for review"),
    (
        "score-calibrate",
        "review",
        "fit the label-error probability on simulated captures (their truth) into a JSON file",
    ),
    ("review", "review", "review the queued frames in the browser (viser app)"),
    ("export", "review", "write the cleaned manifest and HOT3D-style masks from the review"),
]

log = logging.getLogger("inspector")


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Every option's help ends with its default, unless it has none worth showing.

    A flag (default False), an option without a default (None) and help that already says its
    default ("(default: ...)") are left as written.
    """

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if (
            any(action.default is v for v in (None, False, argparse.SUPPRESS))
            or "(default" in text
            or not action.option_strings
        ):
            return text
        return super()._get_help_string(action)


def build_parser(selected: str | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="inspector",
        description="Inspect, clean and debug egocentric 6-DoF controller tracking data, models.",
    )
    parser.add_argument("--version", action="version", version=f"hmd-inspector {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module, help_text in COMMANDS:
        p = sub.add_parser(
            name, help=help_text, description=help_text, formatter_class=HelpFormatter
        )
        if name == selected:
            mod = importlib.import_module(f"inspector.commands.{module}")
            mod.configure(name, p)
    return parser


def _close_progress_bars() -> None:
    """Ends any progress bar still drawn, so the error line starts a line of its own."""
    tqdm = sys.modules.get("tqdm")
    if tqdm is None:
        return
    for bar in list(getattr(tqdm.tqdm, "_instances", ())):
        try:
            bar.close()
        except Exception:  # a bar that cannot close must not hide the error
            pass


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    names = {name for name, _, _ in COMMANDS}
    selected = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(selected if selected in names else None)
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(levelname)s %(name)s: %(message)s",
    )
    if not getattr(args, "func", None):
        parser.print_help()
        return 0 if args.command is None else 2
    from inspector.recording._signals import closing_writers_on_signals

    try:
        with closing_writers_on_signals():  # the one place that installs signal handlers
            return int(args.func(args) or 0)
    except InspectorError as exc:
        _close_progress_bars()
        print(f"inspector {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"inspector {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader of our stdout went away (`inspector info X | head`): not an error of ours.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    raise SystemExit(main())

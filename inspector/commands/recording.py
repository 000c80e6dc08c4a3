"""`inspector info` and `inspector recover`: wiring only (logic in inspector.recording)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def configure(name: str, parser: argparse.ArgumentParser) -> None:
    if name == "info":
        parser.add_argument("recording", type=Path, help="the .mcap recording")
        parser.add_argument(
            "--json", action="store_true", help="print the summary as JSON instead of text"
        )
        parser.add_argument(
            "--verify",
            action="store_true",
            help="also read the whole file: every chunk's CRC and every stored image's integrity",
        )
        parser.set_defaults(func=_info)
    elif name == "recover":
        parser.add_argument("broken", type=Path, help="the truncated .mcap recording")
        parser.add_argument(
            "-o", "--output", type=Path, required=True, help="where to write the rebuilt file"
        )
        parser.add_argument(
            "--foreign",
            action="store_true",
            help="also re-index an MCAP file that is not an hmd-inspector recording",
        )
        parser.set_defaults(func=_recover)
    else:  # pragma: no cover - cli.COMMANDS names only these two
        raise ValueError(name)


def _info(args: argparse.Namespace) -> int:
    from inspector.recording import format_info, summarize

    info = summarize(args.recording)
    if info.kind == "audit":
        _refuse_unfinished_audit(args.recording)
    checked = None
    if args.verify:
        from inspector.recording.info import verify

        checked = verify(args.recording)
    if args.json:
        out = info.to_dict()
        if checked is not None:
            out["verified"] = {"chunks": checked[0], "images": checked[1]}
        print(json.dumps(out, indent=2))
    else:
        print(format_info(info))
        if checked is not None:
            print(
                f"verified: {checked[0]} chunks, every CRC matches; {checked[1]} stored images "
                "intact (format, size, PNG CRCs)"
            )
    return 0


def _refuse_unfinished_audit(path: Path) -> None:
    """An audit file with no audited frame and no verdict is what an interrupted audit of an
    older version left at ``-o``: refused, not summarized as if it were an audit."""
    from inspector.audit.io import META_AUDIT_RESULT, TOPIC_AUDIT_FRAME
    from inspector.errors import RecordingError
    from inspector.recording import SequenceReader

    with SequenceReader(path) as rd:
        if not rd.has_topic(TOPIC_AUDIT_FRAME) and META_AUDIT_RESULT not in rd.metadata:
            raise RecordingError(
                "an audit file with no audited frame and no verdict (an interrupted audit): "
                "run `inspector audit` again",
                path=path,
                topic=TOPIC_AUDIT_FRAME,
            )


def _recover(args: argparse.Namespace) -> int:
    from inspector.recording import recover

    report = recover(args.broken, args.output, foreign=args.foreign)
    state = "complete (re-indexed)" if report.source_complete else "truncated"
    what = (
        "a foreign MCAP file (not an hmd-inspector recording), re-indexed as asked"
        if report.foreign
        else f"{report.kind} recording"
    )
    print(f"{args.broken}: {what}, {state}; wrote {args.output}")
    print(f"  frames saved           {report.frames_saved}")
    print(f"  last good timestamp    {report.last_good_timestamp_ns} ns")
    print(f"  messages saved         {report.messages_saved} in {len(report.topics)} topics")
    print(f"  complete chunks        {report.chunks_saved}")
    if not report.source_complete:
        print(f"  bytes dropped          {report.bytes_dropped} (damaged tail: {report.error})")
    if report.chunks_damaged:
        print(f"  damaged chunks skipped {report.chunks_damaged}")
        for d in report.damage:
            print(f"    {d}")
    if report.unpaired_images_dropped:
        print(f"  unpaired images dropped {report.unpaired_images_dropped}")
    print("  saved per topic (messages, last time, behind the newest saved message):")
    width = max((len(t) for t in report.topics), default=0)
    for topic in sorted(report.topics):
        print(
            f"    {topic:{width}s} {report.topics[topic]:8d}  {report.last_ns[topic]} ns  "
            f"{report.lag_s(topic):7.3f} s"
        )
    return 0

"""Wiring of ``inspector view``, ``inspector serve`` and ``inspector demo``.

Opens the readers, hands their data to ``inspector.views`` and chooses where the output goes.
"""

from __future__ import annotations

import argparse
import logging
import signal
import threading
from contextlib import ExitStack
from pathlib import Path

from inspector.errors import InputError

log = logging.getLogger(__name__)

#: JPEG quality of the images ``--web`` sends (``--png`` sends them losslessly).
WEB_JPEG_QUALITY = 90


def configure(name: str, parser: argparse.ArgumentParser) -> None:
    if name == "view":
        _configure_view(parser)
    elif name == "serve":
        _configure_serve(parser)
    elif name == "demo":
        _configure_demo(parser)
    else:  # pragma: no cover - COMMANDS and this module disagree
        raise ValueError(f"inspector.commands.view does not provide {name!r}")


# --------------------------------------------------------------------------------------------
# inspector view


def _add_output_args(parser: argparse.ArgumentParser) -> None:
    out = parser.add_mutually_exclusive_group()
    out.add_argument("--save", metavar="OUT.rrd", type=Path, help="write a Rerun .rrd file")
    out.add_argument(
        "--web",
        action="store_true",
        help="serve the Rerun web viewer (on 127.0.0.1 unless --host) and print its URL",
    )
    out.add_argument(
        "--spawn", action="store_true", help="open the native Rerun viewer (default with a display)"
    )
    parser.add_argument(
        "--host", default="127.0.0.1", help="interface for --web (default loopback)"
    )
    parser.add_argument("--port", type=int, default=9090, help="web viewer HTTP port (--web)")
    parser.add_argument(
        "--no-wait",
        action="store_true",
        help="with --web: exit once everything is logged instead of serving until Ctrl-C",
    )
    parser.add_argument(
        "--png",
        action="store_true",
        help="with --web: send the images losslessly, as the recording stores them "
        "(--image-format source), instead of as JPEG",
    )


def _add_sequence_inputs(parser: argparse.ArgumentParser) -> None:
    """The sequence and its prediction files: the inputs `view` and `serve` share."""
    parser.add_argument("recording", type=Path, help="labelled (or raw) sequence .mcap")
    parser.add_argument(
        "--pred",
        type=Path,
        action="append",
        default=[],
        metavar="PRED.mcap",
        help="prediction file of this sequence (repeat for several models)",
    )


def _configure_view(parser: argparse.ArgumentParser) -> None:
    _add_sequence_inputs(parser)
    parser.add_argument(
        "--audit",
        type=Path,
        action="append",
        default=[],
        metavar="AUDIT.mcap",
        help="marker audit of this sequence (inspector audit): the verdict, the markers' effect "
        "against its null over time, IG heatmaps over the images, the images with the markers "
        "painted out",
    )
    parser.add_argument(
        "--db",
        type=Path,
        default=None,
        metavar="REVIEW.sqlite",
        help="review database of inspector score: its label-error probability of each frame "
        "as a time series beside the errors",
    )
    parser.add_argument("--frames", metavar="A:B", help="frame range (Python slice, e.g. 100:400)")
    parser.add_argument("--every", type=int, default=1, metavar="N", help="log every N-th frame")
    parser.add_argument(
        "--no-rectified", action="store_true", help="skip the rectified pinhole view of cam0"
    )
    parser.add_argument(
        "--image-format",
        choices=("source", "jpeg", "png", "raw"),
        default=None,
        help="how images are stored in the Rerun recording: source (default, except with "
        "--web: the recording's own PNG/JPEG bytes, lossless, no re-encoding), jpeg (default "
        f"with --web, quality {WEB_JPEG_QUALITY}: a fraction of the bytes for the browser to "
        "take in), png, raw",
    )
    _add_output_args(parser)
    parser.set_defaults(func=run_view)


def _open_source(stack: ExitStack, recording: Path, preds: list[Path], *, anchors: bool = True):
    """The sequence and its predictions, checked; ``anchors=False`` leaves the debugging
    layer's default-box matchers out (`_anchor_matchers` builds them later)."""
    from inspector.recording import SequenceReader
    from inspector.views.source import SequenceSource

    for p in [recording, *preds]:
        if not p.exists():
            raise InputError("no such file", path=p)
    seq = stack.enter_context(SequenceReader(recording))
    pred_readers = [stack.enter_context(SequenceReader(p)) for p in preds]
    _check_values(seq, pred_readers)
    source = SequenceSource(seq, pred_readers)
    if anchors:
        source.anchor_matchers = _anchor_matchers(source)
    return source


def _anchor_matchers(source) -> list:
    """Per prediction file, its model's default-box matcher (imports torch: seconds)."""
    if not source.preds:
        return []
    from inspector.views.anchors import AnchorMatcher

    width = source.rig.cam0.width
    return [
        AnchorMatcher.from_prediction_metadata(r.metadata.get("prediction") or {}, width)
        for r in source.preds
    ]


def _check_values(seq, preds) -> None:
    """Reads every label and prediction message once, so a NaN, an infinity or malformed JSON
    is refused when the file is opened, not when a viewer reaches that frame (about 0.1 ms a
    message: the reader's JSON checks, without building the records)."""
    from inspector.recording import schema as s

    if seq.has_topic(s.TOPIC_LABELS):
        for _ in seq.json_messages(s.TOPIC_LABELS):
            pass
    for p in preds:
        if p.has_topic(s.TOPIC_PRED_FRAME):
            for _ in p.json_messages(s.TOPIC_PRED_FRAME):
                pass


def _open_audit(stack: ExitStack, path: Path, source, preds: list[Path]):
    """The audit file, refused when it is of another recording or of another model than the
    predictions shown (``inspector.audit.io.check_audit_matches``)."""
    from inspector.audit.io import AuditReader, check_audit_matches
    from inspector.recording import SequenceReader

    if not path.exists():
        raise InputError("no such file", path=path)
    audit = stack.enter_context(AuditReader(path))
    shas, names = None, []
    if preds:
        shas = []
        for p in preds:
            with SequenceReader(p) as r:
                meta = r.metadata.get("prediction") or {}
            shas.append(str(meta.get("checkpoint_sha256", "")))
            names.append(Path(str(meta.get("checkpoint", p.name))).name)
    check_audit_matches(
        audit,
        sequence_id=source.sequence.sequence_id,
        sequence_path=source.sequence.path,
        checkpoint_sha256=shas,
        checkpoint_names=names,
    )
    return audit


def _log_audit(rec, audit, source, start: int, stop: int) -> None:
    """Logs an audit's frames within [start, stop) on the view's timelines."""
    from inspector.views.audit_rerun import log_audit_frame, log_audit_static

    log_audit_static(rec, audit.meta, audit.result)
    ts = source.timestamps_ns
    t0, t_end = int(ts[start]), int(ts[stop - 1])
    for record in audit.records:
        t = int(record.timestamp_ns)
        if t0 <= t <= t_end:
            fr = source.sequence.frame(record.frame_index)
            log_audit_frame(
                rec,
                record,
                audit.maps(t).maps,
                t0_ns=t0,
                images={0: fr.image0, 1: fr.image1},
                image_size=audit.meta.image_size,
            )


def _log_anchor_layer(rec, source, start: int, stop: int, every: int) -> None:
    """The debugging layer's matched default boxes, once the rest is logged (torch is slow
    to import, and the layer is hidden by default)."""
    if not source.preds or not source.has_labels:
        return
    from inspector.views.rerun_anchors import log_matched_anchors

    source.anchor_matchers = _anchor_matchers(source)
    if not any(m is not None for m in source.anchor_matchers):
        return
    log_matched_anchors(
        rec,
        source.frames(start, stop, every, images=False),
        source.sources,
        t0_ns=int(source.timestamps_ns[start]),
    )


def _stored_evidence(db: Path, source):
    """This sequence's stored evidence in the review database (InputError if it has none)."""
    from inspector.review.store import ReviewStore

    sid = source.sequence.sequence_id
    with ReviewStore(db, read_only=True) as store:
        known = {r.sequence_id: r for r in store.recordings()}
        if sid not in known:
            raise InputError(
                f"sequence {sid!r} was not scored in this review database", path=db, field="--db"
            )
        stored = store.evidence(known[sid].id)
    if stored is None:
        raise InputError(
            "no label-error probabilities (scored before schema 5): run inspector score again",
            path=db,
        )
    return stored


def _log_label_error(rec, db: Path, source, start: int, stop: int) -> None:
    """The review database's probability of this sequence's frames in [start, stop)."""
    import numpy as np

    from inspector.views.label_error_rerun import log_label_error

    stored = _stored_evidence(db, source)
    ts = source.timestamps_ns
    fi = stored.evidence.frame_index
    sel = (fi >= start) & (fi < stop)
    log_label_error(
        rec,
        fi[sel],
        stored.evidence.timestamps_ns[sel],
        stored.probability[sel],
        t0_ns=int(ts[start]),
        threshold=None,
    )
    log.info("%s: label-error probability of %d frames", db, int(np.sum(sel)))


def _wait_for_ctrl_c(message: str) -> None:
    print(message, flush=True)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        while not stop.wait(0.5):
            pass
    except KeyboardInterrupt:
        pass


def _image_format(args: argparse.Namespace, mode: str) -> str:
    """``--image-format``, or its default: JPEG for the web viewer (``--png``: as stored)."""
    if args.image_format is not None:
        if getattr(args, "png", False) and args.image_format != "source":
            raise InputError(
                f"--png and --image-format {args.image_format} disagree: give one",
                field="png",
            )
        return str(args.image_format)
    if mode == "web" and not getattr(args, "png", False):
        return "jpeg"
    return "source"


def run_view(args: argparse.Namespace) -> int:
    import rerun as rr

    from inspector.views import rerun_sinks
    from inspector.views.rerun_blueprint import default_blueprint
    from inspector.views.rerun_log import log_sequence
    from inspector.views.source import parse_frame_range

    if args.every < 1:
        raise InputError(f"--every {args.every}: must be >= 1", field="every")
    mode = "save" if args.save else "web" if args.web else "spawn" if args.spawn else None
    if mode is None:
        mode = "spawn" if rerun_sinks.has_display() else "web"
    image_format = _image_format(args, mode)
    with ExitStack() as stack:
        launching = None
        if mode == "web":
            # Started first: the viewer process comes up while the files are opened and checked.
            launching = stack.enter_context(
                rerun_sinks.launch_web_viewer(host=args.host, web_port=args.port)
            )
        # The debugging layer's matchers (torch) are built after everything else is logged.
        source = _open_source(stack, args.recording, args.pred, anchors=False)
        start, stop = parse_frame_range(args.frames, source.num_frames)
        audits = [_open_audit(stack, p, source, args.pred) for p in getattr(args, "audit", [])]
        rectified = not args.no_rectified
        blueprint = default_blueprint(source.sources, rectified=rectified, audit=bool(audits))
        rec = rr.RecordingStream("hmd-inspector", recording_id=source.sequence.sequence_id)
        viewer = None
        output = None
        if mode == "save":
            from inspector.views.rrd_output import RrdOutput

            # Our own writer, not Rerun's file sink (which hangs on a full disk); written
            # beside and renamed at the end, and never over an input.
            inputs = [args.recording, *args.pred, *getattr(args, "audit", [])]
            output = RrdOutput(rec, args.save, inputs=inputs, blueprint=blueprint)
        elif launching is not None:
            viewer = launching.wait_ready()
            rerun_sinks.connect(rec, viewer, blueprint)
            print(f"Rerun web viewer: {viewer.url}", flush=True)
        else:
            rec.spawn(default_blueprint=blueprint)
        frames = source.frames(start, stop, args.every, encoded=image_format == "source")
        if output is not None:
            frames = output.guard(frames)
        try:
            summary = log_sequence(
                rec,
                source.rig,
                frames,
                sources=source.sources,
                info=source.info(),
                rectify=rectified,
                image_format=image_format,
                jpeg_quality=WEB_JPEG_QUALITY if mode == "web" else 95,
            )
            _log_anchor_layer(rec, source, start, stop, args.every)
            for audit in audits:
                _log_audit(rec, audit, source, start, stop)
            if getattr(args, "db", None) is not None:
                _log_label_error(rec, args.db, source, start, stop)
            if output is not None:
                output.commit()
            else:
                rec.flush()
        except BaseException:
            if output is not None:
                output.discard()
            else:
                rec.disconnect()
            raise
        if mode == "spawn":
            rec.disconnect()
        if output is not None:
            print(f"wrote {args.save}")
        print(summary.markdown())
        if viewer is not None and not args.no_wait:
            _wait_for_ctrl_c(f"serving {viewer.url} — press Ctrl-C to stop")
            rec.disconnect()
    return 0


# --------------------------------------------------------------------------------------------
# inspector serve


def _configure_serve(parser: argparse.ArgumentParser) -> None:
    _add_sequence_inputs(parser)
    parser.add_argument(
        "--audit",
        type=Path,
        default=None,
        metavar="AUDIT.mcap",
        help="marker audit of this sequence (inspector audit): the verdict, the markers' effect "
        "against its null, IG heatmap over the images, markers painted out, frames to look at",
    )
    parser.add_argument(
        "--db",
        type=Path,
        default=None,
        metavar="REVIEW.sqlite",
        help="review database of inspector score: the label-error probability of each frame "
        "as a chart",
    )
    parser.add_argument("--port", type=int, default=8080, help="HTTP port (default 8080)")
    parser.add_argument(
        "--host", default="127.0.0.1", help="interface to bind (default loopback only)"
    )
    parser.set_defaults(func=run_serve)


def run_serve(args: argparse.Namespace) -> int:
    from inspector.views.viser_app import ViserApp

    with ExitStack() as stack:
        source = _open_source(stack, args.recording, args.pred)
        # Every stored image checked once (headers, PNG CRCs; ~0.6 ms each): a damaged or
        # wrong-size image is refused now, not when the slider reaches it.
        source.sequence.verify_images()
        layer = None
        if getattr(args, "audit", None) is not None:
            from inspector.views.audit_viser import AuditLayerData

            audit = _open_audit(stack, args.audit, source, args.pred)
            layer = AuditLayerData(
                audit.records, lambda ts: audit.maps(ts).maps, audit.meta, audit.result
            )
        stored = None if args.db is None else _stored_evidence(args.db, source)
        app = ViserApp(source, host=args.host, port=args.port, audit=layer)
        stack.callback(app.stop)
        if stored is not None:
            from inspector.views.label_error_viser import LabelErrorPanel

            LabelErrorPanel(app.server, stored.evidence.frame_index, stored.probability)
        _wait_for_ctrl_c(f"viser: {app.url} — press Ctrl-C to stop")
    return 0


# --------------------------------------------------------------------------------------------
# inspector demo


def _configure_demo(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--dir",
        type=Path,
        default=Path("recordings"),
        help="where a simulated demo sequence is made and reused (default recordings/)",
    )
    parser.add_argument(
        "--simulate",
        action="store_true",
        help="simulate, label and predict a sequence instead of using the committed sample",
    )
    parser.add_argument("--frames", type=int, default=150, help="frames to simulate (default 150)")
    parser.add_argument(
        "--ckpt", type=Path, default=None, help="checkpoint (default: the bundled one)"
    )
    _add_output_args(parser)
    parser.set_defaults(func=run_demo)


def run_demo(args: argparse.Namespace) -> int:
    from inspector.views.demo import prepare_demo

    files = prepare_demo(
        args.dir,
        frames=args.frames,
        simulate=args.simulate,
        checkpoint=args.ckpt,
        progress=print,
        bars=True,
    )
    view_args = argparse.Namespace(
        recording=files.sequence,
        pred=[files.predictions] if files.predictions else [],
        audit=[],
        frames=None,
        every=1,
        no_rectified=False,
        image_format=None,
        png=args.png,
        save=args.save,
        web=args.web,
        spawn=args.spawn,
        host=args.host,
        port=args.port,
        no_wait=args.no_wait,
    )
    return run_view(view_args)

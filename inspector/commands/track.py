"""`inspector track`: fuse a predictions file with the capture's IMUs (wiring only; the logic is
in inspector.tracking)."""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path
from typing import TYPE_CHECKING

from inspector.errors import InputError

if TYPE_CHECKING:
    from inspector.tracking import TrackerParams

log = logging.getLogger(__name__)


def configure(name: str, parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", type=Path, help="the sequence (.mcap) the predictions are of")
    parser.add_argument(
        "--pred", type=Path, required=True, help="its predictions (REC.pred-NAME.mcap)"
    )
    parser.add_argument(
        "-o",
        "--output",
        type=Path,
        default=None,
        help="track file (default: REC.track-NAME.mcap, REC.track-NAME-smoothed.mcap)",
    )
    parser.add_argument(
        "--mode",
        choices=["causal", "smoothed"],
        default="causal",
        help="causal: each frame from the past only (online); smoothed: RTS over the whole "
        "sequence (offline)",
    )
    parser.add_argument(
        "--params",
        type=Path,
        default=None,
        help="JSON object of tracker parameters to change (inspector.tracking.TrackerParams)",
    )
    parser.set_defaults(func=_track)


def _params(path: Path | None) -> TrackerParams:
    from inspector.tracking import TrackerParams

    if path is None:
        return TrackerParams()
    try:
        obj = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError("no such file", path=path, field="--params") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"not a JSON file: {exc}", path=path, field="--params") from None
    try:
        return TrackerParams.from_json(obj)
    except InputError as exc:
        raise InputError(exc.detail, path=path, field=exc.field) from None


def _track(args: argparse.Namespace) -> int:
    import numpy as np

    from inspector.outputs import check_output, remove_stale_temporaries
    from inspector.recording import SequenceReader, SequenceWriter
    from inspector.recording import schema as s
    from inspector.tracking import (
        read_track_inputs,
        run_causal,
        smooth,
        track_metadata,
        track_name,
        track_records,
    )

    params = _params(args.params)
    for path in (args.recording, args.pred):
        if not path.is_file():
            raise InputError("no such file", path=path)
    with SequenceReader(args.recording) as seq, SequenceReader(args.pred) as pred:
        src = read_track_inputs(seq, pred)
        name = track_name(str(src.metadata.get("model") or "model"), args.mode)
        out = args.output or args.recording.with_name(f"{args.recording.stem}.{name}.mcap")
        out = out.with_name(out.name.replace(".track-track-", ".track-"))
        check_output(out, inputs=[args.recording, args.pred])
        remove_stale_temporaries(out)
        for missing, topic in (
            (src.inputs.imu_tip is None, s.TOPIC_IMU_CONTROLLER),
            (src.inputs.imu_cam is None, s.TOPIC_IMU_HEADSET),
        ):
            if missing:
                log.warning("%s has no %s", args.recording, topic)
        run = run_causal(src.inputs, params)
        result = run.result if args.mode == "causal" else smooth(run)
        for note in result.notes:
            log.warning("%s", note)
        meta = track_metadata(
            result,
            params,
            src.metadata,
            sequence_id=seq.sequence_id,
            sequence_name=args.recording.name,
            predictions_name=args.pred.name,
        )
        # Written beside `out` and renamed when complete (never one of the inputs, by inode).
        with SequenceWriter(
            out,
            kind="predictions",
            metadata={"prediction": meta},
            sequence_id=seq.sequence_id,
            inputs=[args.recording, args.pred],
            keep_partial=False,
            clean_stale=True,
        ) as writer:
            for rec in track_records(result, seq.rig, src.predictions):
                writer.write_json(s.TOPIC_PRED_FRAME, rec.timestamp_ns, rec.to_json())
    counts = ", ".join(f"{k} {v}" for k, v in result.status_counts().items() if v)
    lat = run.result.latency_s * 1e3
    print(
        f"wrote the {result.mode} track of {len(result.estimates)} frames to {out} "
        f"({result.motion_model} motion model; {counts}); causal filter latency per frame "
        f"{lat.mean():.3f} ms mean, {np.percentile(lat, 95):.3f} ms p95"
    )
    return 0

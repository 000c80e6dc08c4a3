"""``inspector label``: a raw capture in, a labelled sequence out.

Steps: read the measured streams; estimate the clock model, the hand-eye and the tip
calibrations (from the raw file's calibration captures or the files given); label every frame
(``labels.compute_labels``); write a new file holding the raw streams copied byte for byte (same
``sequence_id``) plus ``/labels``, ``/cam0/annotations``, ``/cam1/annotations``, ``/tf`` and the
``labelling`` metadata record. The new streams are interleaved with the copied ones in log-time
order, so a truncated labelled file keeps the labels up to about a second before the cut. The
output is written to a temporary file in the destination folder and renamed over the destination
when complete (`SequenceWriter` with ``keep_partial=False``), so a failure or a kill never leaves
a half file under the final name and never replaces what was there; an output that is one of the
inputs (by inode: a hard link too) is refused before any work.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from inspector.errors import InputError, RecordingError
from inspector.geometry.conventions import T_to_list
from inspector.geometry.transforms import se3_inverse
from inspector.outputs import check_output
from inspector.recording import schema as s
from inspector.recording.reader import SequenceReader
from inspector.recording.writer import SequenceWriter

from .annotations import frame_annotations
from .calibrate import (
    HandEyeCapture,
    check_increasing,
    clock_from_reader,
    hand_eye_from_reader,
    tip_from_reader,
)
from .cleaning import MAX_RANGE_M, REASONS, REINIT_FRAMES, tracking_timeline
from .clock import ClockEstimate
from .cube import HAND_CUBE_TIP, TIP_KEYPOINTS
from .labels import Calibrations, FrameLabels, compute_labels
from .tip import TipResult

__all__ = [
    "LABELLING_META",
    "LabelReport",
    "label_capture",
    "label_stream_writes",
    "read_vicon",
    "write_label_streams",
]

log = logging.getLogger(__name__)

#: Name of the metadata record holding the labeller's estimates and counts.
LABELLING_META = "labelling"

_SUBJECTS = {"headset": s.TOPIC_VICON_HEADSET, "controller": s.TOPIC_VICON_CONTROLLER}


@dataclass
class LabelReport:
    """What ``label_capture`` estimated and counted."""

    raw_path: Path
    out_path: Path
    handeye: HandEyeCapture
    tip: TipResult
    clock: ClockEstimate
    counts: dict[str, int]
    labels: FrameLabels

    def metadata(self) -> dict[str, Any]:
        """The ``labelling`` metadata record (JSON values)."""
        he = self.handeye.result
        return {
            "T_headset_cam0": T_to_list(he.T_headset_cam0),
            "T_cb_tip": T_to_list(self.tip.T_cb_tip),
            "clock": self.clock.summary(),
            "handeye": {
                "method": he.method,
                "scores_mm": {k: (v if np.isfinite(v) else None) for k, v in he.scores_mm.items()},
                "views_used": he.num_views,
                "images": self.handeye.images,
                "detected": self.handeye.detected,
                "moving": self.handeye.moving,
                "no_vicon": self.handeye.no_vicon,
                "rot_rms_deg": he.rot_rms_deg,
                "trans_rms_mm": he.trans_rms_mm,
                "pnp_reproj_rms_px": self.handeye.reproj_rms_px,
            },
            "tip": {
                "samples": self.tip.num_samples,
                "inliers": self.tip.num_inliers,
                "rot_rms_deg": self.tip.rot_rms_deg,
                "trans_rms_mm": self.tip.trans_rms_mm,
            },
            "counts": self.counts,
            "rules": {
                "max_range_m": MAX_RANGE_M,
                "reinit_frames": REINIT_FRAMES,
                "reasons": list(REASONS),
            },
            "hand_cube_tip": HAND_CUBE_TIP.tolist(),
            "keypoints_tip": TIP_KEYPOINTS.tolist(),
            "raw_file": self.raw_path.name,
        }


def read_vicon(reader) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Vicon pose streams by subject: ``{"headset": (t_ns, T), "controller": (t_ns, T)}``.

    Raises:
        RecordingError: a stream is missing, empty or has repeated timestamps.
    """
    out = {}
    for subject, topic in _SUBJECTS.items():
        if not reader.has_topic(topic):
            raise RecordingError(
                f"no Vicon poses of the {subject}: labelling needs them",
                path=reader.path,
                topic=topic,
            )
        t, T = reader.poses(topic)
        check_increasing(t, path=reader.path, topic=topic)
        out[subject] = (t, T)
    return out


def _status(reader) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    ev: dict[str, tuple[list[int], list[bool]]] = {k: ([], []) for k in _SUBJECTS}
    if reader.has_topic(s.TOPIC_VICON_STATUS):
        for t, msg in reader.json_messages(s.TOPIC_VICON_STATUS):
            subj = msg.get("subject")
            if subj not in ev or not isinstance(msg.get("tracked"), bool):
                raise RecordingError(
                    f"message at t={t} ns: expected subject headset|controller and tracked bool, "
                    f"got {msg}",
                    path=reader.path,
                    topic=s.TOPIC_VICON_STATUS,
                )
            ev[subj][0].append(t)
            ev[subj][1].append(msg["tracked"])
    return {k: (np.asarray(a, np.int64), np.asarray(b, bool)) for k, (a, b) in ev.items()}


def _open(path: str | Path, what: str) -> SequenceReader:
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{what} not found", path=p)
    return SequenceReader(p)


def label_capture(
    raw_path: str | Path,
    out_path: str | Path,
    *,
    handeye_path: str | Path | None = None,
    tip_path: str | Path | None = None,
    handeye_method: str = "auto",
    progress: Callable[[int, int], None] | None = None,
) -> LabelReport:
    """Labels a raw capture into a new labelled file.

    Args:
        raw_path: the raw capture (kind ``raw``).
        out_path: the labelled file to write (replaced atomically when complete).
        handeye_path: a recording with ``/calib/handeye/*`` (default: the raw capture).
        tip_path: a recording with ``/calib/tip/*`` (default: the raw capture).
        handeye_method: ``"auto"`` or one of ``handeye.HAND_EYE_METHODS``.
        progress: called as ``progress(done, total)`` while frames are written.

    Raises:
        InputError: missing files, an output that is one of the inputs (by inode).
        RecordingError: a malformed input stream.
        CalibrationError: a calibration cannot be estimated.
        OutputError: the output cannot be written (disk full...): nothing is replaced.
    """
    raw_path, out_path = Path(raw_path), Path(out_path)
    if not raw_path.is_file():
        raise InputError("raw capture not found", path=raw_path)
    inputs = [raw_path, handeye_path, tip_path]
    check_output(out_path, inputs=inputs)
    with SequenceReader(raw_path) as reader:
        if reader.kind != "raw":
            raise RecordingError(
                f"expected a raw capture, got a {reader.kind} recording",
                path=raw_path,
                field="kind",
            )
        rig = reader.rig
        # The images are copied byte for byte: a damaged or wrong-size one is refused here,
        # not carried into the labelled file (headers and PNG CRCs; no decoding).
        reader.verify_images()
        vicon = read_vicon(reader)
        frame_ns = reader.timestamps_ns
        if frame_ns.size == 0:
            raise RecordingError("no camera frames", path=raw_path, topic=s.TOPIC_CAM0_IMAGE)
        clock = clock_from_reader(reader, vicon["headset"], vicon["controller"])
        he_reader = _open(handeye_path, "hand-eye capture") if handeye_path else reader
        try:
            handeye = hand_eye_from_reader(he_reader, rig, clock=clock.model, method=handeye_method)
        finally:
            if he_reader is not reader:
                he_reader.close()
        tip_reader = _open(tip_path, "tip capture") if tip_path else reader
        try:
            tip = tip_from_reader(tip_reader)
        finally:
            if tip_reader is not reader:
                tip_reader.close()
        status = _status(reader)
        timelines = [
            tracking_timeline(vicon[k][0], status_ns=status[k][0], status_tracked=status[k][1])
            for k in _SUBJECTS
        ]
        markers = (reader.metadata.get(s.META_CONTROLLER) or {}).get("markers_cb")
        calib = Calibrations(handeye.result.T_headset_cam0, tip.T_cb_tip, clock.model)
        labels = compute_labels(
            np.arange(frame_ns.size),
            frame_ns,
            rig,
            calib,
            vicon["headset"],
            vicon["controller"],
            timelines,
            markers_cb=None if markers is None else np.asarray(markers, np.float64),
        )
        report = LabelReport(
            raw_path=raw_path,
            out_path=out_path,
            handeye=handeye,
            tip=tip,
            clock=clock,
            counts=labels.cleaning.counts(),
            labels=labels,
        )
        _write(reader, out_path, inputs, rig, labels, report, progress)
    return report


def label_stream_writes(
    rig,
    labels: FrameLabels,
    *,
    progress: Callable[[int, int], None] | None = None,
    cube_tip: np.ndarray | None = None,
    extra: Callable[[int], dict[str, Any]] | None = None,
) -> Iterator[tuple[int, Callable[[SequenceWriter], None]]]:
    """``(timestamp_ns, write(writer))`` of each frame's ``/labels``, ``/cam0/annotations``,
    ``/cam1/annotations`` and ``/tf``, in time order: what `SequenceWriter.copy_messages`
    (``interleave=``) or a merge with other streams interleaves, so a cut file keeps the labels.

    Args: as `write_label_streams`.
    """
    T_cam1_cam0 = se3_inverse(rig.T_cam0_cam1)
    n = len(labels)

    def frame(i: int) -> Callable[[SequenceWriter], None]:
        def write(w: SequenceWriter) -> None:
            rec = labels.record(i)
            if extra is not None:
                rec = replace(rec, **extra(i))
            ts = int(labels.timestamp_ns[i])
            w.write_json(s.TOPIC_LABELS, ts, rec.to_json())
            T0 = labels.T_cam0_tip[i]
            kept = rec.kept
            for k, (cam, topic, T) in enumerate(
                (
                    (rig.cam0, s.TOPIC_CAM0_ANNOTATIONS, T0),
                    (rig.cam1, s.TOPIC_CAM1_ANNOTATIONS, T_cam1_cam0 @ T0),
                )
            ):
                w.write_image_annotations(
                    topic,
                    ts,
                    **frame_annotations(
                        cam, T, rec.cams[k], kept=kept, reasons=rec.reasons, cube_tip=cube_tip
                    ),
                )
            w.write_transforms(
                s.TOPIC_TF, ts, [("vicon", "cam0", labels.T_vicon_cam0[i]), ("cam0", "tip", T0)]
            )
            if progress is not None:
                progress(i + 1, n)

        return write

    for i in range(n):
        yield int(labels.timestamp_ns[i]), frame(i)


def _write(
    reader,
    out_path: Path,
    inputs: list,
    rig,
    labels: FrameLabels,
    report: LabelReport,
    progress: Callable[[int, int], None] | None,
) -> None:
    # Images are copied as stored; raw (mono8) images keep their zstd chunks.
    storage = "raw" if reader.num_frames and reader.image_storage() == "raw" else "png"
    with SequenceWriter(
        out_path,
        kind="labelled",
        rig=rig,
        sequence_id=reader.sequence_id,
        image_format=storage,
        inputs=inputs,
        keep_partial=False,
        clean_stale=True,
    ) as w:
        w.copy_metadata(reader)
        w.copy_messages(reader, interleave=label_stream_writes(rig, labels, progress=progress))
        w.add_metadata(LABELLING_META, report.metadata())


def write_label_streams(
    w: SequenceWriter,
    rig,
    labels: FrameLabels,
    *,
    progress: Callable[[int, int], None] | None = None,
    cube_tip: np.ndarray | None = None,
    extra: Callable[[int], dict[str, Any]] | None = None,
) -> None:
    """Writes ``/labels``, ``/cam0/annotations``, ``/cam1/annotations`` and ``/tf`` of every frame,
    one after the other (to interleave them with other streams, merge `label_stream_writes`).

    Args:
        w: an open ``labelled`` writer.
        rig: the sequence's stereo rig.
        labels: the frames' labels.
        progress: ``progress(done, total)``.
        cube_tip: (8, 3) the cube the labels were computed with; None: ``HAND_CUBE_TIP``.
        extra: optional fields of frame i's ``FrameLabel`` to set (e.g. ``visibility``).
    """
    for _, write in label_stream_writes(
        rig, labels, progress=progress, cube_tip=cube_tip, extra=extra
    ):
        write(w)

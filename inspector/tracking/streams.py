"""The tracker's inputs from open readers of a sequence and its predictions file.

Opens no file (the command does): it reads through ``SequenceReader``'s API, checks that the
predictions belong to the sequence (``inspector.recording.pairing``), and turns the IMU topics
and ``/pred/frame`` records into ``TrackInputs``. Used at inference time, so it reads only what a
headset has: the images' timestamps, ``/imu/controller`` and ``/imu/headset`` and the
detections; never ``/labels``, ``/vicon/*`` or ``/truth/*``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from inspector.errors import InputError, RecordingError
from inspector.geometry.rig import StereoRig
from inspector.geometry.transforms import R_from_q_xyzw
from inspector.recording import schema as s
from inspector.recording.pairing import check_predictions_for
from inspector.recording.records import PredictionFrame

from .inputs import Candidate, ImuSeries, TrackInputs

__all__ = ["TrackSource", "candidates_of", "read_imu", "read_track_inputs"]


class _Reader(Protocol):  # the part of SequenceReader used here
    path: Path
    kind: str
    sequence_id: str

    @property
    def metadata(self) -> dict[str, dict[str, Any]]: ...
    @property
    def timestamps_ns(self) -> np.ndarray: ...
    @property
    def rig(self) -> StereoRig: ...
    def has_topic(self, topic: str) -> bool: ...
    def message_times_ns(self, topic: str) -> np.ndarray: ...
    def json_messages(
        self, topic: str, *, start_ns: int | None = None, end_ns: int | None = None
    ) -> Iterator[tuple[int, dict[str, Any]]]: ...
    def predictions(
        self, *, start_ns: int | None = None, end_ns: int | None = None
    ) -> Iterator[PredictionFrame]: ...


def _vector(obj: dict[str, Any], key: str, path: Path, topic: str, k: int) -> list[float]:
    v = obj.get(key)
    if (
        not isinstance(v, list)
        or len(v) != 3
        or not all(
            isinstance(a, int | float) and not isinstance(a, bool) and math.isfinite(a) for a in v
        )
    ):
        raise RecordingError(
            f"sample {k}: expected 3 finite numbers, got {v!r}", path=path, topic=topic, field=key
        )
    return v


def read_imu(reader: _Reader, topic: str, frame: str) -> ImuSeries | None:
    """The samples of an ``hmd.Imu`` topic, or None when the recording has none.

    Raises:
        RecordingError: a sample lacks finite ``gyro_rad_s`` / ``accel_m_s2`` vectors, or the
            samples are not in strictly increasing time order.
    """
    if not reader.has_topic(topic):
        return None
    t, g, a = [], [], []
    for k, (ts, obj) in enumerate(reader.json_messages(topic)):
        t.append(int(ts))
        g.append(_vector(obj, "gyro_rad_s", reader.path, topic, k))
        a.append(_vector(obj, "accel_m_s2", reader.path, topic, k))
    if not t:
        return None
    t_ns = np.asarray(t, np.int64)
    bad = np.flatnonzero(np.diff(t_ns) <= 0)
    if len(bad):
        raise RecordingError(
            f"sample {int(bad[0]) + 1} (t={int(t_ns[bad[0] + 1])} ns) is not later than the one "
            "before it: IMU samples must be in strictly increasing time order",
            path=reader.path,
            topic=topic,
        )
    return ImuSeries(t_ns, np.asarray(g, np.float64), np.asarray(a, np.float64), frame)


def candidates_of(pred: PredictionFrame) -> tuple[Candidate, ...]:
    """The detections of a frame that carry a 3D tip, as measurements (best first)."""
    out = []
    for k, d in enumerate(pred.detections):
        # A tip the model's lifting rule flagged (tip_flag) is a miss, not a measurement.
        if d.tip_flag or d.tip_cam0_xyz is None or not np.all(np.isfinite(d.tip_cam0_xyz)):
            continue
        R = None
        if d.q_cam0_tip_xyzw is not None and np.all(np.isfinite(d.q_cam0_tip_xyzw)):
            R = R_from_q_xyzw(d.q_cam0_tip_xyzw)
        out.append(
            Candidate(
                k,
                float(d.score),
                np.asarray(d.tip_cam0_xyz, np.float64),
                R,
                tip_uv0=d.tip_uv.get(0),
                tip_uv1=d.tip_uv.get(1),
                box_xyxy=d.box_xyxy,
            )
        )
    return tuple(out)


@dataclass(frozen=True, eq=False)
class TrackSource:
    """What ``read_track_inputs`` read.

    Attributes:
        inputs: the tracker's inputs.
        metadata: the predictions file's ``prediction`` metadata record.
        predictions: its records by timestamp (the track file refers to their detections).
    """

    inputs: TrackInputs
    metadata: dict[str, Any]
    predictions: dict[int, PredictionFrame]


def read_track_inputs(sequence: _Reader, pred: _Reader) -> TrackSource:
    """The tracker's inputs for ``sequence`` with the detections of ``pred``.

    Raises:
        InputError: ``pred`` is not a predictions file of this sequence, is already a track,
            or the sequence has no frames.
        RecordingError: a malformed IMU sample or prediction record.
    """
    times = np.asarray(sequence.timestamps_ns, np.int64)
    if len(times) == 0:
        raise InputError("the recording has no camera frames to track", path=sequence.path)
    meta = check_predictions_for(pred, sequence, times)
    if "tracker" in meta:
        raise InputError(
            "is already a track (made by inspector track); pass the per-frame predictions "
            "of inspector predict",
            path=pred.path,
            field="prediction.tracker",
        )
    by_time = {p.timestamp_ns: p for p in pred.predictions()}
    candidates = [candidates_of(by_time[int(t)]) if int(t) in by_time else () for t in times]
    inputs = TrackInputs(
        frame_index=np.arange(len(times), dtype=np.int64),
        t_ns=times,
        candidates=candidates,
        imu_tip=read_imu(sequence, s.TOPIC_IMU_CONTROLLER, "tip"),
        imu_cam=read_imu(sequence, s.TOPIC_IMU_HEADSET, "cam0"),
        rig=sequence.rig,
    )
    return TrackSource(inputs, meta, by_time)

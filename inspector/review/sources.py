"""Labelled recordings as the review reads them (scoring and the review page).

The only module of :mod:`inspector.review` that opens recordings; everything else takes the
arrays and images these classes return.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from inspector.errors import RecordingError
from inspector.geometry.rig import StereoRig
from inspector.labelling.cube import hand_cube_from_metadata
from inspector.recording import SequenceReader
from inspector.recording.inputs import require_labels
from inspector.recording.records import FrameLabel
from inspector.recording.schema import TOPIC_IMU_CONTROLLER, TOPIC_IMU_HEADSET
from inspector.tracking.inputs import ImuSeries
from inspector.tracking.streams import read_imu

LABELS_TOPIC = "/labels"


class RecordingSource:
    """One labelled recording: its labels, image pairs, rig and controller IMU (a
    :class:`ScoringSource`).

    Raises:
        RecordingError: not a labelled recording (no ``/labels``), or unreadable.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.reader = SequenceReader(self.path)
        self.sequence_id: str = self.reader.sequence_id
        try:
            require_labels(self.reader)
        except RecordingError:
            self.reader.close()
            raise
        self._labels: list[FrameLabel] | None = None
        self._by_frame: dict[int, FrameLabel] | None = None
        self._lock = threading.Lock()

    @property
    def rig(self) -> StereoRig:
        return self.reader.rig

    @property
    def hand_cube_tip(self) -> NDArray[np.float64]:
        """(8, 3) the cube the labels were computed with, metres, tip frame (metadata
        ``labelling.hand_cube_tip``: the paper's hand cube, or an imported object's box)."""
        return hand_cube_from_metadata(self.reader.metadata.get("labelling"))

    def labels(self) -> list[FrameLabel]:
        """Every ``/labels`` record in frame order, validated (RecordingError names a bad one)."""
        with self._lock:
            if self._labels is None:
                self._labels = list(self.reader.labels())
                self._by_frame = {lab.frame_index: lab for lab in self._labels}
            return self._labels

    def label(self, frame_index: int) -> FrameLabel | None:
        self.labels()
        assert self._by_frame is not None
        return self._by_frame.get(int(frame_index))

    def images(self, frame_indices) -> NDArray[np.uint8]:
        """(B, 2, H, W) uint8 pairs. The reader is not thread-safe, hence the lock."""
        out = None
        for k, i in enumerate(frame_indices):
            with self._lock:
                f = self.reader.frame(int(i))
            if out is None:
                out = np.empty((len(frame_indices), 2, *f.image0.shape), np.uint8)
            out[k, 0] = f.image0
            out[k, 1] = f.image1
        if out is None:
            return np.zeros((0, 2, 1, 1), np.uint8)
        return out

    def pair(self, frame_index: int) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
        with self._lock:
            f = self.reader.frame(int(frame_index))
        return f.image0, f.image1

    def triangulate(self, uv0: NDArray, uv1: NDArray) -> NDArray[np.float64]:
        return self.rig.triangulate(uv0, uv1).points

    def imu(self) -> ImuSeries | None:
        """``/imu/controller`` (tip frame, camera clock), or None when the recording has none."""
        with self._lock:
            return read_imu(self.reader, TOPIC_IMU_CONTROLLER, "tip")

    def imu_headset(self) -> ImuSeries | None:
        """``/imu/headset`` (cam0 frame, camera clock), or None when the recording has none."""
        with self._lock:
            return read_imu(self.reader, TOPIC_IMU_HEADSET, "cam0")

    def close(self) -> None:
        self.reader.close()


def sequence_id_of(path: str | Path) -> str:
    """The sequence id of a recording file (to check a re-pointed recording is the same one)."""
    with SequenceReader(path) as r:
        return r.sequence_id


class SourceCache:
    """Open recordings by path, the ``capacity`` most recently used kept open."""

    def __init__(self, capacity: int = 4) -> None:
        self.capacity = capacity
        self._open: OrderedDict[str, RecordingSource] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, path: str | Path) -> RecordingSource:
        key = str(path)
        with self._lock:
            src = self._open.pop(key, None)
            if src is None:
                src = RecordingSource(path)
            self._open[key] = src
            while len(self._open) > self.capacity:
                _k, old = self._open.popitem(last=False)
                old.close()
            return src

    def close(self) -> None:
        with self._lock:
            for src in self._open.values():
                src.close()
            self._open.clear()

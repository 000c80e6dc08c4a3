"""Frames for the views, from readers the caller opened (this module opens no file).

``SequenceSource`` takes an open ``SequenceReader`` of a sequence and of each prediction file,
checks that the predictions belong to the sequence (same ``sequence_id``, timestamps among the
sequence's frames), and yields ``FrameInput`` objects: streaming (``frames``, one frame in
memory at a time, for Rerun) or by index (``frame``, for viser's slider). Loaders never import a
viewer: nothing here imports rerun or viser.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from inspector.errors import InputError
from inspector.geometry.conventions import T_from_list
from inspector.geometry.rig import StereoRig
from inspector.labelling.cube import hand_cube_from_metadata
from inspector.recording import schema as s
from inspector.recording.pairing import check_predictions_for
from inspector.recording.records import FrameLabel, PredictionFrame

from .inputs import FrameInput, PredictionSource, SequenceInfo

__all__ = ["SequenceSource", "parse_frame_range"]

log = logging.getLogger(__name__)


class _Reader(Protocol):  # the part of SequenceReader used here
    path: Path
    kind: str
    sequence_id: str

    @property
    def metadata(self) -> dict[str, dict[str, Any]]: ...
    @property
    def rig(self) -> StereoRig: ...
    @property
    def num_frames(self) -> int: ...
    @property
    def timestamps_ns(self) -> np.ndarray: ...
    def has_topic(self, topic: str) -> bool: ...
    def message_times_ns(self, topic: str) -> np.ndarray: ...
    def frame(self, i: int) -> Any: ...
    def iter_frames(
        self, start: int = 0, stop: int | None = None, step: int = 1
    ) -> Iterator[Any]: ...
    def iter_encoded_frames(
        self, start: int = 0, stop: int | None = None, step: int = 1
    ) -> Iterator[tuple[int, int, bytes, bytes]]: ...
    def image_storage(self, topic: str = ...) -> str: ...
    def verify_images(self) -> int: ...
    def labels(
        self, *, start_ns: int | None = None, end_ns: int | None = None
    ) -> Iterator[FrameLabel]: ...
    def label_at(self, timestamp_ns: int) -> FrameLabel | None: ...
    def predictions(
        self, *, start_ns: int | None = None, end_ns: int | None = None
    ) -> Iterator[PredictionFrame]: ...
    def prediction_at(self, timestamp_ns: int) -> PredictionFrame | None: ...
    def json_messages(
        self, topic: str, *, start_ns: int | None = ..., end_ns: int | None = ...
    ) -> Iterator[tuple[int, dict[str, Any]]]: ...


def _gives_orientation(pred: _Reader) -> bool:
    """True when some frame of a predictions file has the tip's orientation (a pass over the
    raw JSON, no validation: about 10 µs a frame)."""
    for _ts, obj in pred.json_messages(s.TOPIC_PRED_FRAME):
        if obj.get("q_cam0_tip_xyzw") is not None:
            return True
        dets = obj.get("detections")
        if isinstance(dets, list) and any(
            isinstance(d, dict) and d.get("q_cam0_tip_xyzw") is not None for d in dets
        ):
            return True
    return False


def parse_frame_range(text: str | None, num_frames: int) -> tuple[int, int]:
    """``"A:B"`` (either side optional, negative from the end) to ``(start, stop)`` indices.

    Raises:
        InputError: not of the form A:B, or an empty range.
    """
    if text is None or text.strip() in ("", ":"):
        return 0, num_frames
    parts = text.split(":")
    if len(parts) != 2:
        raise InputError(
            f"--frames {text!r}: expected A:B (e.g. 0:300, 100:, :-30)", field="frames"
        )
    try:
        a = int(parts[0]) if parts[0].strip() else None
        b = int(parts[1]) if parts[1].strip() else None
    except ValueError:
        raise InputError(f"--frames {text!r}: A and B must be integers", field="frames") from None
    start, stop, _ = slice(a, b).indices(num_frames)
    if stop <= start:
        raise InputError(
            f"--frames {text!r} selects no frame of a {num_frames}-frame sequence", field="frames"
        )
    return start, stop


def _T_or_none(value: Any, name: str) -> np.ndarray | None:
    if value is None:
        return None
    try:
        return T_from_list(value, name=name)
    except ValueError:
        return None


class _NoImages:
    """A frame's index and timestamp, without its images."""

    def __init__(self, index: int, timestamp_ns: int) -> None:
        self.index = index
        self.timestamp_ns = timestamp_ns
        self.image0 = None
        self.image1 = None


class _Encoded(_NoImages):
    """A frame's index, timestamp and stored image bytes (cam0, cam1)."""

    def __init__(self, index: int, timestamp_ns: int, data0: bytes, data1: bytes) -> None:
        super().__init__(index, timestamp_ns)
        self.encoded = (data0, data1)


class SequenceSource:
    """A sequence and its prediction files, checked against each other.

    Args:
        sequence: reader of a ``labelled`` (or ``raw``) sequence.
        predictions: readers of ``predictions`` files for that sequence.
        anchor_matchers: per prediction file, a callable mapping the labelled cam0 box (4,) to
            the (M, 4) default boxes the model's matcher assigns to it (``AnchorMatcher``), or
            None; fills ``FrameInput.matched_anchors_xyxy`` for the debugging layer.

    Raises:
        InputError: a prediction file is of another kind, belongs to another sequence, or its
            timestamps are not the sequence's frames; the sequence has no frames.
    """

    def __init__(
        self,
        sequence: _Reader,
        predictions: Sequence[_Reader] = (),
        *,
        anchor_matchers: Sequence[Callable[[np.ndarray], np.ndarray] | None] | None = None,
    ) -> None:
        self.sequence = sequence
        self.preds = list(predictions)
        self.anchor_matchers = list(anchor_matchers or [None] * len(self.preds))
        if len(self.anchor_matchers) != len(self.preds):
            raise ValueError("anchor_matchers: one entry (or None) per prediction file")
        if sequence.num_frames == 0:
            raise InputError("the recording has no camera frames to view", path=sequence.path)
        self.timestamps_ns = sequence.timestamps_ns
        self.has_labels = sequence.has_topic(s.TOPIC_LABELS)
        self.sources: list[PredictionSource] = []
        for p in self.preds:
            self.sources.append(self._check_prediction(p))
        meta = sequence.metadata
        self.T_headset_cam0 = self._handeye(meta)
        #: (8, 3) the cube the labels were computed with (metadata ``labelling.hand_cube_tip``).
        self.hand_cube_tip = hand_cube_from_metadata(meta.get("labelling"))

    # ------------------------------------------------------------------------------------

    def _check_prediction(self, pred: _Reader) -> PredictionSource:
        meta = check_predictions_for(pred, self.sequence, self.timestamps_ns)
        name = str(meta.get("model") or pred.path.stem.split(".pred-")[-1])
        names = {src.name for src in self.sources}
        base, k = name, 1
        while name in names:  # two files of one model: "model", "model #2" (distinct entities)
            k += 1
            name = f"{base} #{k}"
        return PredictionSource(
            name=name,
            variant=str(meta.get("variant", "")),
            metadata=meta,
            orientation=_gives_orientation(pred),
        )

    @staticmethod
    def _handeye(meta: dict[str, dict[str, Any]]) -> np.ndarray | None:
        for record in ("labelling", "calibration_estimates", "handeye"):
            value = (meta.get(record) or {}).get("T_headset_cam0")
            T = _T_or_none(value, "T_headset_cam0")
            if T is not None:
                return T
        return None

    # ------------------------------------------------------------------------------------

    @property
    def rig(self) -> StereoRig:
        return self.sequence.rig

    @property
    def num_frames(self) -> int:
        return len(self.timestamps_ns)

    def info(self) -> SequenceInfo:
        meta = self.sequence.metadata
        extra = {
            k: v
            for k, v in meta.items()
            if k not in (s.META_HMD, s.META_CALIBRATION, s.META_SESSION, s.META_TRUTH)
            and isinstance(v, dict)
        }
        return SequenceInfo(
            path=self.sequence.path.name,
            sequence_id=self.sequence.sequence_id,
            num_frames=self.num_frames,
            session=dict(meta.get(s.META_SESSION) or {}),
            extra=extra,
            hand_cube_tip=self.hand_cube_tip,
        )

    def frames(
        self,
        start: int = 0,
        stop: int | None = None,
        step: int = 1,
        *,
        images: bool = True,
        encoded: bool = False,
    ) -> Iterator[FrameInput]:
        """Frames ``start:stop:step`` in time order, streamed (labels and predictions in step).

        Args:
            start, stop, step: the frame range (a Python slice).
            images: read the images; ``False`` makes a fast pass over labels and predictions
                only (``FrameInput.images`` is (None, None)).
            encoded: give the images as stored (``FrameInput.encoded``: PNG or JPEG bytes)
                instead of decoding them (``images`` is then (None, None)): Rerun logs them
                as they are, lossless and without a decode / encode round trip. A recording
                of raw (mono8) images has no encoded form: its frames come decoded.
        """
        idx = range(*slice(start, stop, step).indices(self.num_frames))
        if len(idx) == 0:
            return
        t_start = int(self.timestamps_ns[idx[0]])
        streams: list[Iterator[FrameLabel | PredictionFrame] | None] = []
        streams.append(self.sequence.labels(start_ns=t_start) if self.has_labels else None)
        for p in self.preds:
            streams.append(p.predictions(start_ns=t_start))
        heads: list[FrameLabel | PredictionFrame | None] = [
            next(it, None) if it else None for it in streams
        ]

        def take(k: int, ts: int) -> Any:
            it = streams[k]
            head = heads[k]
            while head is not None and head.timestamp_ns < ts:
                head = heads[k] = next(it, None) if it else None
            return head if head is not None and head.timestamp_ns == ts else None

        frames: Iterator[Any]
        if images and encoded and self.sequence.image_storage() != "raw":
            frames = (
                _Encoded(*f)
                for f in self.sequence.iter_encoded_frames(idx.start, idx.stop, idx.step)
            )
        elif images:
            frames = self.sequence.iter_frames(idx.start, idx.stop, idx.step)
        else:
            frames = (_NoImages(i, int(self.timestamps_ns[i])) for i in idx)
        for fr in frames:
            ts = int(fr.timestamp_ns)
            label = take(0, ts) if self.has_labels else None
            preds = [take(k + 1, ts) for k in range(len(self.preds))]
            yield self._frame_input(fr, label, preds)

    def frame(self, i: int) -> FrameInput:
        """Frame ``i`` with its label and predictions (random access)."""
        fr = self.sequence.frame(i)
        ts = int(fr.timestamp_ns)
        label = self.sequence.label_at(ts) if self.has_labels else None
        preds = [p.prediction_at(ts) for p in self.preds]
        return self._frame_input(fr, label, preds)

    def _matched_anchors(self, k: int, label: FrameLabel | None) -> np.ndarray | None:
        """The default boxes prediction source ``k``'s matcher assigns to the labelled box."""
        matcher = self.anchor_matchers[k]
        if matcher is None or label is None:
            return None
        box = label.cams[0].box_xyxy
        return None if box is None else matcher(box)

    def _frame_input(
        self, fr: Any, label: FrameLabel | None, preds: list[PredictionFrame | None]
    ) -> FrameInput:
        T_vh = None
        if label is not None and self.T_headset_cam0 is not None:
            if label.T_vicon_cam0 is not None:
                T_vh = label.T_vicon_cam0 @ np.linalg.inv(self.T_headset_cam0)
        return FrameInput(
            index=int(fr.index),
            timestamp_ns=int(fr.timestamp_ns),
            images=(fr.image0, fr.image1),
            label=label,
            predictions=preds,
            matched_anchors_xyxy=[self._matched_anchors(k, label) for k in range(len(preds))],
            T_vicon_headset=T_vh,
            T_headset_cam0=self.T_headset_cam0,
            encoded=getattr(fr, "encoded", None),
        )

"""Does a predictions file belong to a sequence? One check, used by every reader of both.

A ``predictions`` file (``inspector predict``, ``inspector track``) names the sequence it was
made for (metadata ``prediction.sequence_id``), and its ``/pred/frame`` messages are logged at
that sequence's frame timestamps. ``check_predictions_for`` refuses a file of another kind, of
another sequence, or whose timestamps are not the sequence's frames, with one line naming the
file and what to pass instead.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from inspector.errors import InputError

from . import schema as s

__all__ = [
    "MIN_TIMESTAMP_MATCH",
    "PredictionFileInfo",
    "check_predictions_for",
    "predictions_by_sequence",
]

#: Share of a prediction file's timestamps that must be frames of the sequence.
MIN_TIMESTAMP_MATCH = 0.99


class _Reader(Protocol):  # the part of SequenceReader used here
    path: Path
    kind: str
    sequence_id: str

    @property
    def metadata(self) -> dict[str, dict[str, Any]]: ...
    def has_topic(self, topic: str) -> bool: ...
    def message_times_ns(self, topic: str) -> np.ndarray: ...


def check_predictions_for(
    pred: _Reader, sequence: _Reader, frame_times_ns: np.ndarray
) -> dict[str, Any]:
    """Checks that ``pred`` holds predictions for ``sequence``; returns its ``prediction``
    metadata record.

    Args:
        pred: reader of the predictions file.
        sequence: reader of the sequence.
        frame_times_ns: (N,) int64 the sequence's frame timestamps.

    Raises:
        InputError: ``pred`` is not a predictions file, names another sequence, has no
            ``/pred/frame`` topic, or its timestamps are not frames of the sequence.
    """
    if pred.kind != "predictions":
        raise InputError(
            f"is a {pred.kind!r} recording, not a predictions file (made by inspector predict)",
            path=pred.path,
        )
    meta = dict(pred.metadata.get(s.META_PREDICTION) or {})
    seq_id = meta.get("sequence_id")
    if seq_id is not None and seq_id != sequence.sequence_id:
        raise InputError(
            f"predictions are for sequence {seq_id}, but {sequence.path.name} is sequence "
            f"{sequence.sequence_id}: pass the prediction file made for this sequence",
            path=pred.path,
            field="prediction.sequence_id",
        )
    if not pred.has_topic(s.TOPIC_PRED_FRAME):
        raise InputError("has no predictions", path=pred.path, topic=s.TOPIC_PRED_FRAME)
    times = pred.message_times_ns(s.TOPIC_PRED_FRAME)
    matched = np.isin(times, frame_times_ns)
    if len(times) and matched.mean() < MIN_TIMESTAMP_MATCH:
        k = int(np.flatnonzero(~matched)[0])
        raise InputError(
            f"{int((~matched).sum())} of {len(times)} prediction timestamps are not frames of "
            f"{sequence.path.name} (first: {int(times[k])} ns); the file was made for another "
            "sequence or another version of it",
            path=pred.path,
            topic=s.TOPIC_PRED_FRAME,
        )
    return meta


@dataclass(frozen=True)
class PredictionFileInfo:
    """A predictions file given on the command line, before it is paired with its sequence.

    Attributes:
        path: the file.
        sequence_id: the sequence it was made for (``prediction.sequence_id``, else the file's).
        metadata: its ``prediction`` metadata record (model, checkpoint, tracker, ...).
    """

    path: Path
    sequence_id: str
    metadata: dict[str, Any]

    @property
    def model(self) -> str | None:
        m = self.metadata.get("model")
        return None if m is None else str(m)


def predictions_by_sequence(
    paths: Sequence[str | Path], *, field: str = "--pred", action: str = "score"
) -> dict[str, PredictionFileInfo]:
    """Opens predictions files (``inspector predict`` / ``inspector track``), one per sequence,
    all of one model, and indexes them by the sequence they were made for.

    Args:
        paths: the files, any order.
        field: the option that named them (in errors).
        action: what is done with them (``score``, ``evaluate``: in errors).

    Raises:
        InputError: a file is missing or not a predictions file, two are for one sequence, or
            they are of different models (``prediction.model``).
    """
    from .reader import SequenceReader

    out: dict[str, PredictionFileInfo] = {}
    first: PredictionFileInfo | None = None
    for p in map(Path, paths):
        if not p.is_file():
            raise InputError("no such file", path=p, field=field)
        with SequenceReader(p) as r:
            if r.kind != "predictions":
                raise InputError(
                    f"is a {r.kind!r} recording, not a predictions file (made by inspector "
                    "predict or inspector track)",
                    path=p,
                )
            meta = dict(r.metadata.get(s.META_PREDICTION) or {})
            info = PredictionFileInfo(p, str(meta.get("sequence_id") or r.sequence_id), meta)
        if info.sequence_id in out:
            raise InputError(
                f"a second predictions file for sequence {info.sequence_id} (the first: "
                f"{out[info.sequence_id].path})",
                path=p,
            )
        if first is not None and info.model != first.model:
            raise InputError(
                f"is of model {info.model!r}, the other files of {first.model!r}: {action} one "
                "model at a time",
                path=p,
                field="prediction.model",
            )
        first = first or info
        out[info.sequence_id] = info
    return out

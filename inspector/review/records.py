"""Row types of the review database (:mod:`inspector.review.store`; its tables: :mod:`.schema`)."""

from __future__ import annotations

import sqlite3
from dataclasses import dataclass

from inspector.errors import ReviewError

VERDICTS = ("valid", "invalid", "unsure", "skip")
#: Verdicts that count towards closing an item (skip only hides it from that reviewer).
DECISIVE = ("valid", "invalid", "unsure")
DEFAULT_LEASE_S = 120.0

#: The ``decisions`` columns in :class:`Decision`'s field order.
DECISION_FIELDS = (
    "id",
    "item_id",
    "reviewer",
    "verdict",
    "note",
    "decided_ns",
    "superseded_by",
    "request_id",
    "frame_start",
    "frame_end",
)
DECISION_COLUMNS = ", ".join(DECISION_FIELDS)


@dataclass(frozen=True)
class ScoreDetail:
    """What a model predicted for one frame besides its 3D tip (for drawing the prediction).

    Attributes:
        score: the top detection's class probability in [0, 1] (None: not stored, e.g. a
            predictor that gives tips only, or a row scored by schema version 1).
        box_xyxy: per camera (cam0, cam1) the predicted box ``(x0, y0, x1, y1)`` in the
            recording's pixels (pixel-centre convention), or None.
        q_cam0_tip_wxyz: predicted orientation of the tip in cam0 (w, x, y, z), or None for
            variants that predict position only.
    """

    score: float | None = None
    box_xyxy: tuple[tuple[float, float, float, float] | None, ...] = (None, None)
    q_cam0_tip_wxyz: tuple[float, float, float, float] | None = None


class ConflictError(ReviewError):
    """Another reviewer decided (or holds) the item first; fetch the next one."""


class RecordingMovedError(ReviewError):
    """A recording is no longer where it was scored; re-point it with ``relocate``."""


@dataclass(frozen=True)
class Item:
    """One queued item: a stretch of consecutive frames of one recording."""

    id: int
    recording_id: int
    sequence_id: str
    path: str
    frame_start: int
    frame_end: int
    ts_start_ns: int
    ts_end_ns: int
    rules: tuple[str, ...]
    primary_rule: str
    error_mm: float | None
    priority: float
    model_id: int | None
    status: str
    verdict: str | None
    disputed: bool
    required_verdicts: int
    claimed_by: str | None
    claim_expires_ns: int | None
    version: int

    @property
    def num_frames(self) -> int:
        return self.frame_end - self.frame_start + 1


@dataclass(frozen=True)
class Decision:
    id: int
    item_id: int
    reviewer: str
    verdict: str
    note: str
    decided_ns: int
    superseded_by: int | None
    request_id: str | None
    #: an ``invalid`` verdict on part of a stretch: the frames it covers (inclusive; the other
    #: frames of the item count as valid). None: the verdict covers the whole item.
    frame_start: int | None = None
    frame_end: int | None = None


@dataclass(frozen=True)
class Recording:
    id: int
    sequence_id: str
    path: str
    size_bytes: int | None
    num_frames: int | None


@dataclass(frozen=True)
class QueueFilter:
    """Which open items a reviewer wants to see (all None: the whole queue)."""

    rule: str | None = None
    sequence_id: str | None = None
    min_error_mm: float | None = None
    max_error_mm: float | None = None


_ITEM_COLUMNS = (
    "i.id, i.recording_id, r.sequence_id, r.path, i.frame_start, i.frame_end, i.ts_start_ns,"
    " i.ts_end_ns, i.rules, i.primary_rule, i.error_mm, i.priority, i.model_id, i.status,"
    " i.verdict, i.disputed, i.required_verdicts, i.claimed_by, i.claim_expires_ns, i.version"
)


def _item(row: sqlite3.Row | tuple) -> Item:
    r = tuple(row)
    return Item(
        id=r[0],
        recording_id=r[1],
        sequence_id=r[2],
        path=r[3],
        frame_start=r[4],
        frame_end=r[5],
        ts_start_ns=r[6],
        ts_end_ns=r[7],
        rules=tuple(x for x in r[8].split(",") if x),
        primary_rule=r[9],
        error_mm=r[10],
        priority=r[11],
        model_id=r[12],
        status=r[13],
        verdict=r[14],
        disputed=bool(r[15]),
        required_verdicts=r[16],
        claimed_by=r[17],
        claim_expires_ns=r[18],
        version=r[19],
    )


def _decision(r: tuple) -> Decision:
    return Decision(*r)

"""Schema and row types of the review database (see :mod:`inspector.review.store`)."""

from __future__ import annotations

import sqlite3
from dataclasses import dataclass

from inspector.errors import ReviewError

#: Version 2 added the predicted box, score and orientation to ``frame_scores``; version 3 the
#: frame range of an ``invalid`` verdict that covers only part of a stretch (``decisions``
#: ``frame_start`` / ``frame_end``). :data:`MIGRATIONS` upgrades older files in place.
SCHEMA_VERSION = 3
#: PRAGMA application_id of a review database ("HMDR").
APPLICATION_ID = 0x484D4452
VERDICTS = ("valid", "invalid", "unsure", "skip")
#: Verdicts that count towards closing an item (skip only hides it from that reviewer).
DECISIVE = ("valid", "invalid", "unsure")
DEFAULT_LEASE_S = 120.0

_SCHEMA = """
CREATE TABLE recordings (
    id INTEGER PRIMARY KEY,
    sequence_id TEXT NOT NULL UNIQUE,
    path TEXT NOT NULL,
    size_bytes INTEGER,
    num_frames INTEGER,
    added_ns INTEGER NOT NULL
);
CREATE TABLE frames (
    recording_id INTEGER NOT NULL REFERENCES recordings(id),
    frame_index INTEGER NOT NULL,
    timestamp_ns INTEGER NOT NULL,
    PRIMARY KEY (recording_id, frame_index)
) WITHOUT ROWID;
CREATE TABLE models (
    id INTEGER PRIMARY KEY,
    name TEXT NOT NULL,
    checkpoint_sha256 TEXT NOT NULL,
    UNIQUE (name, checkpoint_sha256)
);
CREATE TABLE frame_scores (
    recording_id INTEGER NOT NULL REFERENCES recordings(id),
    model_id INTEGER NOT NULL REFERENCES models(id),
    frame_index INTEGER NOT NULL,
    err_mm REAL,
    pred_x REAL, pred_y REAL, pred_z REAL,
    score REAL,
    box0_x0 REAL, box0_y0 REAL, box0_x1 REAL, box0_y1 REAL,
    box1_x0 REAL, box1_y0 REAL, box1_x1 REAL, box1_y1 REAL,
    q_w REAL, q_x REAL, q_y REAL, q_z REAL,
    PRIMARY KEY (recording_id, model_id, frame_index)
) WITHOUT ROWID;
CREATE TABLE items (
    id INTEGER PRIMARY KEY,
    recording_id INTEGER NOT NULL REFERENCES recordings(id),
    frame_start INTEGER NOT NULL,
    frame_end INTEGER NOT NULL,
    ts_start_ns INTEGER NOT NULL,
    ts_end_ns INTEGER NOT NULL,
    rules TEXT NOT NULL,
    primary_rule TEXT NOT NULL,
    error_mm REAL,
    priority REAL NOT NULL,
    model_id INTEGER REFERENCES models(id),
    status TEXT NOT NULL DEFAULT 'open' CHECK (status IN ('open', 'decided', 'retired')),
    verdict TEXT,
    disputed INTEGER NOT NULL DEFAULT 0,
    required_verdicts INTEGER NOT NULL DEFAULT 1,
    claim_token TEXT,
    claimed_by TEXT,
    claim_expires_ns INTEGER,
    version INTEGER NOT NULL DEFAULT 0,
    created_ns INTEGER NOT NULL,
    updated_ns INTEGER NOT NULL,
    UNIQUE (recording_id, frame_start, frame_end)
);
CREATE INDEX items_queue ON items (status, priority DESC, id);
CREATE INDEX items_queue_rule ON items (status, primary_rule, priority DESC, id);
CREATE INDEX items_queue_recording ON items (recording_id, status, priority DESC, id);
CREATE INDEX items_claim ON items (claim_token);
CREATE TABLE decisions (
    id INTEGER PRIMARY KEY,
    item_id INTEGER NOT NULL REFERENCES items(id),
    reviewer TEXT NOT NULL,
    verdict TEXT NOT NULL CHECK (verdict IN ('valid', 'invalid', 'unsure', 'skip', 'undo')),
    note TEXT NOT NULL DEFAULT '',
    decided_ns INTEGER NOT NULL,
    superseded_by INTEGER REFERENCES decisions(id),
    request_id TEXT UNIQUE,
    frame_start INTEGER,
    frame_end INTEGER
);
CREATE INDEX decisions_item ON decisions (item_id, reviewer, superseded_by);
CREATE INDEX decisions_reviewer ON decisions (reviewer, id);
"""

#: Columns added to ``frame_scores`` by version 2 (all nullable: rows scored before have none).
_V2_SCORE_COLUMNS = (
    "score",
    "box0_x0",
    "box0_y0",
    "box0_x1",
    "box0_y1",
    "box1_x0",
    "box1_y0",
    "box1_x1",
    "box1_y1",
    "q_w",
    "q_x",
    "q_y",
    "q_z",
)
#: from version -> the statements that bring a database of that version to the next one.
MIGRATIONS: dict[int, tuple[str, ...]] = {
    1: tuple(f"ALTER TABLE frame_scores ADD COLUMN {c} REAL" for c in _V2_SCORE_COLUMNS),
    2: (
        "ALTER TABLE decisions ADD COLUMN frame_start INTEGER",
        "ALTER TABLE decisions ADD COLUMN frame_end INTEGER",
    ),
}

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

"""The review database's schema: tables, versions, migrations and the check of an opened file.

:data:`SCHEMA` is the one description of the tables; :func:`expected_layout` derives from it the
tables, columns and indexes an opened file must have (a file with a dropped table or index is
refused rather than failing later in the middle of a review).
"""

from __future__ import annotations

import sqlite3
from functools import cache

#: Version 2 added the predicted box, score and orientation to ``frame_scores``; version 3 the
#: frame range of an ``invalid`` verdict that covers only part of a stretch (``decisions``
#: ``frame_start`` / ``frame_end``); version 4 the reviewer name each browser chose
#: (``reviewer_names``); version 5 the per-frame evidence and label-error probability
#: (``frame_evidence``). :data:`MIGRATIONS` upgrades older files in place.
SCHEMA_VERSION = 5
#: PRAGMA application_id of a review database ("HMDR").
APPLICATION_ID = 0x484D4452

SCHEMA = """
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
#: Version 4: the reviewer name each browser chose (keyed by the browser's cookie), so a tab
#: opened again, or after a server restart, reviews under the same name.
_REVIEWER_NAMES = """CREATE TABLE reviewer_names (
    browser_id TEXT PRIMARY KEY,
    reviewer TEXT NOT NULL,
    updated_ns INTEGER NOT NULL
) WITHOUT ROWID"""
SCHEMA += _REVIEWER_NAMES + ";\n"

#: Version 5: every kept frame's evidence (one column per source, NULL where missing), its
#: label-error probability and the calibration subset that gave it; replaced for a recording on
#: each scoring (decisions live elsewhere and are never touched).
_EVIDENCE_VALUE_COLUMNS = (
    "imu_gyro_rad_s",
    "imu_accel_m_s2",
    "imu_motion_rad_s",
    "imu_orient_deg",
    "imu_position_mm",
    "head_orient_deg",
    "head_position_mm",
    "omega_label_rad_s",
    "omega_imu_rad_s",
    "temporal_mm",
    "label_jump",
    "stereo",
    "tip_error_mm",
    "model_mahalanobis",
    "model_along_mm",
    "model_across_mm",
)
_FRAME_EVIDENCE = (
    "CREATE TABLE frame_evidence (\n"
    "    recording_id INTEGER NOT NULL REFERENCES recordings(id),\n"
    "    frame_index INTEGER NOT NULL,\n"
    "    model_id INTEGER REFERENCES models(id),\n"
    + "".join(f"    {c} REAL,\n" for c in _EVIDENCE_VALUE_COLUMNS)
    + "    probability REAL NOT NULL,\n"
    "    subset TEXT NOT NULL,\n"
    "    PRIMARY KEY (recording_id, frame_index)\n"
    ") WITHOUT ROWID"
)
SCHEMA += _FRAME_EVIDENCE + ";\n"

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
    3: (_REVIEWER_NAMES,),
    4: (_FRAME_EVIDENCE,),
}


def statements(script: str) -> list[str]:
    """The SQL statements of ``script`` (``;``-separated, none empty)."""
    return [s.strip() for s in script.split(";") if s.strip()]


@cache
def expected_layout() -> tuple[dict[str, frozenset[str]], frozenset[str]]:
    """({table: its columns}, index names) of a database of the current :data:`SCHEMA_VERSION`."""
    db = sqlite3.connect(":memory:")
    try:
        for statement in statements(SCHEMA):
            db.execute(statement)
        return layout_of(db)
    finally:
        db.close()


def layout_of(db: sqlite3.Connection) -> tuple[dict[str, frozenset[str]], frozenset[str]]:
    """({table: its columns}, index names) of an open database (SQLite's own tables left out)."""
    tables: dict[str, frozenset[str]] = {}
    indexes: set[str] = set()
    rows = db.execute("SELECT type, name FROM sqlite_master WHERE name NOT LIKE 'sqlite_%'")
    for kind, name in rows.fetchall():
        if kind == "table":
            cols = db.execute("SELECT name FROM pragma_table_info(?)", (name,)).fetchall()
            tables[name] = frozenset(c[0] for c in cols)
        elif kind == "index":
            indexes.add(name)
    return tables, frozenset(indexes)


def layout_problem(db: sqlite3.Connection) -> str | None:
    """What a current-version database lacks (a table, a column, an index), or None."""
    want_tables, want_indexes = expected_layout()
    tables, indexes = layout_of(db)
    for name, cols in sorted(want_tables.items()):
        if name not in tables:
            return f"table {name!r} is missing"
        missing = sorted(cols - tables[name])
        if missing:
            return f"table {name!r} lacks column(s) {', '.join(missing)}"
    missing_idx = sorted(want_indexes - indexes)
    if missing_idx:
        return f"index(es) {', '.join(missing_idx)} missing"
    return None

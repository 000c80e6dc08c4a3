"""The review database: recordings, queued items, decisions and claims in one SQLite file.

One file (``review.sqlite``) in WAL mode holds everything a review session needs and nothing it
can recompute from the recordings:

- ``recordings``: where each scored sequence lives (path, sequence id, size); a recording that
  moved is reported by :meth:`ReviewStore.check_recording` and re-pointed with
  :meth:`ReviewStore.relocate` without touching any decision (decisions are keyed on the
  sequence, not the path).
- ``frames``: every kept frame of a scored recording (index, camera-clock timestamp), so that the
  export can list timestamps without opening the recordings.
- ``models`` and ``frame_scores``: which model scored which frame and its prediction and 3D tip
  error; this makes scoring resumable (frames already scored by that model are not predicted again).
  Since schema version 2 a score also holds the detection score, the predicted box of each camera
  and the predicted orientation (:mod:`.scores`), so the review page draws the prediction.

Schema versions: ``PRAGMA user_version``; an older file of a known version is migrated in place
when opened (:data:`~inspector.review.records.MIGRATIONS`, one transaction), a newer one refused.
- ``items``: the queue. One item is a stretch of consecutive frames (``frame_start`` ..
  ``frame_end``, inclusive) of one recording, with the rules that fired, the error, a priority,
  a status (``open`` / ``decided`` / ``retired``) and a claim (who holds it, until when).
- ``decisions``: append-only. A decision names item, reviewer, verdict, note and time, and for
  an ``invalid`` verdict on part of a stretch the frames it covers (schema version 3; the item's
  other frames count as valid); undo never deletes: it appends an ``undo`` row and points the
  undone decision's ``superseded_by`` at it.
  ``request_id`` is unique, so a retried click can never record the same decision twice.

Every write runs in ``BEGIN IMMEDIATE`` and is committed before the method returns, so whatever
the UI acknowledges is on disk. Concurrent deciders are serialised by SQLite's write lock plus a
conditional update on ``items.version``: the loser gets :class:`ConflictError`.
"""

from __future__ import annotations

import logging
import os
import sqlite3
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from inspector.errors import ReviewError

from .decisions import DecisionsMixin
from .records import _ITEM_COLUMNS, _item
from .records import _SCHEMA as _SCHEMA
from .records import APPLICATION_ID as APPLICATION_ID
from .records import DECISIVE as DECISIVE
from .records import DEFAULT_LEASE_S as DEFAULT_LEASE_S
from .records import MIGRATIONS as MIGRATIONS
from .records import SCHEMA_VERSION as SCHEMA_VERSION
from .records import VERDICTS as VERDICTS
from .records import ConflictError as ConflictError
from .records import Decision as Decision
from .records import Item as Item
from .records import QueueFilter as QueueFilter
from .records import Recording as Recording
from .records import RecordingMovedError as RecordingMovedError
from .records import ScoreDetail as ScoreDetail
from .scores import ScoresMixin

log = logging.getLogger(__name__)


class ReviewStore(ScoresMixin, DecisionsMixin):
    """A connection to one review database. Not shared between threads: open one per thread.

    Args:
        path: the SQLite file; created (with its schema) when missing and ``create`` is true.
        create: create a missing database (scoring does; the review app and export do not).
        busy_timeout_s: how long a write waits for another writer before failing with a clear
            :class:`ReviewError` ("locked").
        clock_ns: the clock for leases and decision times (tests pass a fake one).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        create: bool = False,
        busy_timeout_s: float = 5.0,
        clock_ns: Callable[[], int] = time.time_ns,
    ) -> None:
        self.path = Path(path)
        self._clock_ns = clock_ns
        exists = self.path.exists()
        if not exists and not create:
            raise ReviewError(
                "no review database here; create one with `inspector score`", path=self.path
            )
        if exists and self.path.is_dir():
            raise ReviewError("expected an SQLite file, found a directory", path=self.path)
        if exists and not os.access(self.path, os.W_OK):
            raise ReviewError(
                "the review database is read-only; decisions could not be saved", path=self.path
            )
        parent = self.path.parent if str(self.path.parent) else Path(".")
        if not parent.is_dir():
            raise ReviewError(f"directory {parent} does not exist", path=self.path)
        if not os.access(parent, os.W_OK):
            raise ReviewError(
                f"directory {parent} is not writable; SQLite needs it for the WAL journal",
                path=self.path,
            )
        try:
            self._db = sqlite3.connect(
                self.path, timeout=busy_timeout_s, isolation_level=None, check_same_thread=False
            )
        except sqlite3.Error as exc:
            raise ReviewError(f"cannot open the review database: {exc}", path=self.path) from exc
        try:
            self._prepare()
        except BaseException:
            self._db.close()
            raise

    # ---- connection and schema ----------------------------------------------------------------

    def _prepare(self) -> None:
        try:
            header = self._db.execute("PRAGMA user_version").fetchone()[0]
            app_id = self._db.execute("PRAGMA application_id").fetchone()[0]
            n_tables = self._db.execute("SELECT count(*) FROM sqlite_master").fetchone()[0]
        except sqlite3.DatabaseError as exc:
            raise ReviewError(f"not an SQLite database ({exc})", path=self.path) from exc
        if n_tables and app_id != APPLICATION_ID:
            raise ReviewError(
                "an SQLite file that is not a review database (application_id "
                f"{app_id:#x}, expected {APPLICATION_ID:#x})",
                path=self.path,
            )
        if header > SCHEMA_VERSION:
            raise ReviewError(
                f"review database schema version {header} is newer than this hmd-inspector "
                f"understands ({SCHEMA_VERSION}); upgrade hmd-inspector",
                path=self.path,
            )
        try:
            mode = self._db.execute("PRAGMA journal_mode=WAL").fetchone()[0]
            self._db.execute(f"PRAGMA busy_timeout={int(self._busy_ms())}")
            self._db.execute("PRAGMA foreign_keys=ON")
            self._db.execute("PRAGMA synchronous=FULL")
            if not n_tables:
                with self._write():
                    # Re-check inside the lock: a concurrent opener may have created it.
                    if not self._db.execute("SELECT count(*) FROM sqlite_master").fetchone()[0]:
                        for statement in _SCHEMA.split(";"):
                            if statement.strip():
                                self._db.execute(statement)
                        self._db.execute(f"PRAGMA user_version={SCHEMA_VERSION}")
                        self._db.execute(f"PRAGMA application_id={APPLICATION_ID}")
            elif header < SCHEMA_VERSION:
                self._migrate()
        except sqlite3.OperationalError as exc:
            raise self._error(exc) from exc
        if mode.lower() != "wal":
            raise ReviewError(
                f"cannot switch the database to WAL mode (got {mode})", path=self.path
            )

    def _migrate(self) -> None:
        """Upgrade an older review database in place, one version per step, in one transaction.

        Each step's statements (:data:`~inspector.review.records.MIGRATIONS`) and the new
        ``user_version`` commit together, so a crash leaves the file at the old or the new
        version, never in between. Decisions and scores are kept; new columns start NULL.
        """
        with self._write() as db:
            # Re-read inside the lock: a concurrent opener may have migrated it already.
            version = db.execute("PRAGMA user_version").fetchone()[0]
            while version < SCHEMA_VERSION:
                steps = MIGRATIONS.get(version)
                if steps is None:
                    raise ReviewError(
                        f"review database schema version {version} cannot be upgraded to "
                        f"{SCHEMA_VERSION} (no migration known); score into a new database",
                        path=self.path,
                    )
                for statement in steps:
                    db.execute(statement)
                version += 1
                db.execute(f"PRAGMA user_version={version}")
                log.info("migrated review database %s to schema version %d", self.path, version)

    def _busy_ms(self) -> float:
        return self._db.execute("PRAGMA busy_timeout").fetchone()[0] or 5000

    def _error(self, exc: sqlite3.Error) -> ReviewError:
        text = str(exc)
        if "locked" in text or "busy" in text:
            return ReviewError(
                "the review database is locked by another process (another writer holds it "
                "longer than the busy timeout); retry, or stop the other process",
                path=self.path,
            )
        if "readonly" in text or "read-only" in text:
            return ReviewError(
                "the review database is read-only; decisions could not be saved", path=self.path
            )
        return ReviewError(f"database error: {text}", path=self.path)

    @contextmanager
    def _write(self) -> Iterator[sqlite3.Connection]:
        """One write transaction (BEGIN IMMEDIATE ... COMMIT); rolled back on any exception."""
        try:
            self._db.execute("BEGIN IMMEDIATE")
        except sqlite3.OperationalError as exc:
            raise self._error(exc) from exc
        try:
            yield self._db
        except BaseException:
            self._db.execute("ROLLBACK")
            raise
        try:
            self._db.execute("COMMIT")
        except sqlite3.OperationalError as exc:
            self._db.execute("ROLLBACK")
            raise self._error(exc) from exc

    def _read(self, sql: str, params: Sequence | dict = ()) -> list[tuple]:
        try:
            return self._db.execute(sql, params).fetchall()
        except sqlite3.OperationalError as exc:
            raise self._error(exc) from exc

    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> ReviewStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def now_ns(self) -> int:
        return int(self._clock_ns())

    # ---- recordings ---------------------------------------------------------------------------

    def add_recording(
        self, sequence_id: str, path: str | Path, *, num_frames: int | None = None
    ) -> Recording:
        """Register a recording, or re-point a known sequence at ``path`` (decisions are kept)."""
        path = str(Path(path).resolve())
        size = Path(path).stat().st_size if Path(path).exists() else None
        with self._write() as db:
            row = db.execute(
                "SELECT id FROM recordings WHERE sequence_id=?", (sequence_id,)
            ).fetchone()
            if row is None:
                db.execute(
                    "INSERT INTO recordings (sequence_id, path, size_bytes, num_frames, added_ns)"
                    " VALUES (?, ?, ?, ?, ?)",
                    (sequence_id, path, size, num_frames, self.now_ns()),
                )
            else:
                db.execute(
                    "UPDATE recordings SET path=?, size_bytes=?, num_frames=coalesce(?, num_frames)"
                    " WHERE id=?",
                    (path, size, num_frames, row[0]),
                )
        return self.recording(sequence_id)

    def recording(self, sequence_id: str) -> Recording:
        rows = self._read(
            "SELECT id, sequence_id, path, size_bytes, num_frames FROM recordings"
            " WHERE sequence_id=?",
            (sequence_id,),
        )
        if not rows:
            raise ReviewError(
                f"sequence {sequence_id} is not in the review database", path=self.path
            )
        return Recording(*rows[0])

    def recordings(self) -> list[Recording]:
        rows = self._read(
            "SELECT id, sequence_id, path, size_bytes, num_frames FROM recordings ORDER BY id"
        )
        return [Recording(*r) for r in rows]

    def check_recording(self, rec: Recording) -> Path:
        """The recording's path if it is still there, else :class:`RecordingMovedError`."""
        p = Path(rec.path)
        if not p.is_file():
            raise RecordingMovedError(
                f"recording of sequence {rec.sequence_id} is no longer at {rec.path}; its "
                "decisions are kept. Re-point it: `inspector review --db DB --relocate "
                "NEW_PATH_OR_DIR` (or score the file again at its new place)",
                path=self.path,
            )
        return p

    def relocate(
        self, sequence_id: str, new_path: str | Path, *, verify: Callable[[Path], str] | None = None
    ) -> Recording:
        """Re-point a moved file; ``verify(path) -> sequence_id`` checks it is the same."""
        new_path = Path(new_path)
        if not new_path.is_file():
            raise ReviewError("no such recording file", path=new_path)
        if verify is not None:
            found = verify(new_path)
            if found != sequence_id:
                raise ReviewError(
                    f"this file holds sequence {found}, not {sequence_id}", path=new_path
                )
        self.recording(sequence_id)
        return self.add_recording(sequence_id, new_path)

    # ---- items --------------------------------------------------------------------------------

    def sync_items(
        self,
        recording_id: int,
        stretches: Iterable[dict],
        *,
        model_id: int | None,
        required_verdicts: int = 1,
    ) -> dict[str, int]:
        """Make the recording's open queue match a fresh scoring, keeping every decision.

        ``stretches``: dicts with ``frame_start``, ``frame_end`` (inclusive), ``ts_start_ns``,
        ``ts_end_ns``, ``rules`` (names), ``primary_rule``, ``error_mm``, ``priority``.
        A stretch equal to an existing item updates it (its status and decisions stay); a new one
        is inserted; an open item that nobody has decided on and that this scoring no longer
        flags is retired (kept in the file, hidden from the queue). Callers should not flag frames
        that decided items already cover (see :meth:`decided_frame_ranges`).

        Returns:
            counts ``{"added", "updated", "retired"}``.
        """
        now = self.now_ns()
        added = updated = 0
        keep: set[tuple[int, int]] = set()
        with self._write() as db:
            for s in stretches:
                key = (int(s["frame_start"]), int(s["frame_end"]))
                keep.add(key)
                rules = ",".join(sorted(set(s["rules"])))
                cur = db.execute(
                    "UPDATE items SET rules=?, primary_rule=?, error_mm=?, priority=?, model_id=?,"
                    " ts_start_ns=?, ts_end_ns=?, updated_ns=?, version=version+1,"
                    " status=CASE status WHEN 'retired' THEN 'open' ELSE status END"
                    " WHERE recording_id=? AND frame_start=? AND frame_end=?",
                    (
                        rules,
                        s["primary_rule"],
                        s["error_mm"],
                        float(s["priority"]),
                        model_id,
                        int(s["ts_start_ns"]),
                        int(s["ts_end_ns"]),
                        now,
                        recording_id,
                        *key,
                    ),
                )
                if cur.rowcount:
                    updated += 1
                    continue
                db.execute(
                    "INSERT INTO items (recording_id, frame_start, frame_end, ts_start_ns,"
                    " ts_end_ns, rules, primary_rule, error_mm, priority, model_id,"
                    " required_verdicts, created_ns, updated_ns)"
                    " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (
                        recording_id,
                        *key,
                        int(s["ts_start_ns"]),
                        int(s["ts_end_ns"]),
                        rules,
                        s["primary_rule"],
                        s["error_mm"],
                        float(s["priority"]),
                        model_id,
                        int(required_verdicts),
                        now,
                        now,
                    ),
                )
                added += 1
            stale = db.execute(
                "SELECT id, frame_start, frame_end FROM items i WHERE recording_id=? AND"
                " status='open' AND NOT EXISTS (SELECT 1 FROM decisions d WHERE d.item_id=i.id"
                " AND d.superseded_by IS NULL AND d.verdict != 'undo')",
                (recording_id,),
            ).fetchall()
            retire = [(now, r[0]) for r in stale if (r[1], r[2]) not in keep]
            db.executemany(
                "UPDATE items SET status='retired', updated_ns=?, version=version+1,"
                " claim_token=NULL, claimed_by=NULL, claim_expires_ns=NULL WHERE id=?",
                retire,
            )
        return {"added": added, "updated": updated, "retired": len(retire)}

    def decided_frame_ranges(self, recording_id: int) -> list[tuple[int, int]]:
        """(start, end) of items someone has a standing decisive verdict on (not to be re-asked)."""
        rows = self._read(
            "SELECT frame_start, frame_end FROM items i WHERE recording_id=? AND status!='retired'"
            " AND (status='decided' OR EXISTS (SELECT 1 FROM decisions d WHERE d.item_id=i.id AND"
            " d.superseded_by IS NULL AND d.verdict IN ('valid','invalid','unsure')))",
            (recording_id,),
        )
        return [(r[0], r[1]) for r in rows]

    def item(self, item_id: int) -> Item:
        rows = self._read(
            f"SELECT {_ITEM_COLUMNS} FROM items i JOIN recordings r ON r.id=i.recording_id"
            " WHERE i.id=?",
            (item_id,),
        )
        if not rows:
            raise ReviewError(f"no item {item_id}", path=self.path)
        return _item(rows[0])

    def items(self, *, status: str | None = None, recording_id: int | None = None) -> list[Item]:
        where, params = [], []
        if status is not None:
            where.append("i.status=?")
            params.append(status)
        if recording_id is not None:
            where.append("i.recording_id=?")
            params.append(recording_id)
        sql = f"SELECT {_ITEM_COLUMNS} FROM items i JOIN recordings r ON r.id=i.recording_id"
        if where:
            sql += " WHERE " + " AND ".join(where)
        return [_item(r) for r in self._read(sql + " ORDER BY i.id", params)]

    def _next_sql(self, flt: QueueFilter) -> tuple[str, list]:
        where = [
            "i.status='open'",
            "(i.claim_token IS NULL OR i.claim_expires_ns < :now OR i.claim_token = :token)",
            "NOT EXISTS (SELECT 1 FROM decisions d WHERE d.item_id=i.id AND d.reviewer=:reviewer"
            " AND d.superseded_by IS NULL AND d.verdict != 'undo')",
        ]
        index = "items_queue"
        params: dict = {}
        if flt.rule:
            # Filtering on any fired rule, not only the primary one.
            where.append("(',' || i.rules || ',') LIKE :rule")
            params["rule"] = f"%,{flt.rule},%"
        if flt.sequence_id:
            where.append("i.recording_id = (SELECT id FROM recordings WHERE sequence_id=:seq)")
            params["seq"] = flt.sequence_id
            index = "items_queue_recording"
        if flt.min_error_mm is not None:
            where.append("i.error_mm >= :emin")
            params["emin"] = float(flt.min_error_mm)
        if flt.max_error_mm is not None:
            where.append("i.error_mm <= :emax")
            params["emax"] = float(flt.max_error_mm)
        sql = (
            f"SELECT i.id FROM items i INDEXED BY {index} WHERE "
            + " AND ".join(where)
            + " ORDER BY i.priority DESC, i.id LIMIT 1"
        )
        return sql, params

    def peek_next(
        self, reviewer: str, *, flt: QueueFilter | None = None, token: str = ""
    ) -> int | None:
        """The id of the item :meth:`claim_next` would hand out (no write). O(log n) unfiltered."""
        sql, params = self._next_sql(flt or QueueFilter())
        params.update(now=self.now_ns(), token=token, reviewer=reviewer)
        rows = self._read(sql, params)
        return rows[0][0] if rows else None

    def claim_next(
        self,
        reviewer: str,
        token: str,
        *,
        flt: QueueFilter | None = None,
        lease_s: float = DEFAULT_LEASE_S,
    ) -> Item | None:
        """Claim the highest-priority open item nobody else holds, for ``lease_s`` seconds.

        ``token`` identifies one client (browser tab); a token holds at most one claim, so any
        earlier claim of this token is released. Returns None when the (filtered) queue is empty.
        """
        sql, params = self._next_sql(flt or QueueFilter())
        with self._write() as db:
            now = self.now_ns()
            params.update(now=now, token=token, reviewer=reviewer)
            row = db.execute(sql, params).fetchone()
            db.execute(
                "UPDATE items SET claim_token=NULL, claimed_by=NULL, claim_expires_ns=NULL"
                " WHERE claim_token=? AND id != ?",
                (token, -1 if row is None else row[0]),
            )
            if row is None:
                return None
            db.execute(
                "UPDATE items SET claim_token=?, claimed_by=?, claim_expires_ns=? WHERE id=?",
                (token, reviewer, now + int(lease_s * 1e9), row[0]),
            )
        return self.item(row[0])

    def claim(
        self, item_id: int, reviewer: str, token: str, *, lease_s: float = DEFAULT_LEASE_S
    ) -> Item:
        """Claim one given item (e.g. after undo); ConflictError if someone else holds it."""
        with self._write() as db:
            now = self.now_ns()
            row = db.execute(
                "SELECT status, claim_token, claim_expires_ns, claimed_by FROM items WHERE id=?",
                (item_id,),
            ).fetchone()
            if row is None:
                raise ReviewError(f"no item {item_id}", path=self.path)
            if row[1] not in (None, token) and (row[2] or 0) >= now:
                raise ConflictError(f"item {item_id} is being reviewed by {row[3]}", path=self.path)
            db.execute(
                "UPDATE items SET claim_token=NULL, claimed_by=NULL, claim_expires_ns=NULL"
                " WHERE claim_token=? AND id != ?",
                (token, item_id),
            )
            db.execute(
                "UPDATE items SET claim_token=?, claimed_by=?, claim_expires_ns=? WHERE id=?",
                (token, reviewer, now + int(lease_s * 1e9), item_id),
            )
        return self.item(item_id)

    def renew(self, token: str, *, lease_s: float = DEFAULT_LEASE_S) -> int:
        """Extend the lease of this token's claim (a heartbeat); returns how many were renewed."""
        with self._write() as db:
            cur = db.execute(
                "UPDATE items SET claim_expires_ns=? WHERE claim_token=?",
                (self.now_ns() + int(lease_s * 1e9), token),
            )
            return cur.rowcount

    def release(self, token: str) -> None:
        """Drop this token's claim (the tab closed)."""
        with self._write() as db:
            db.execute(
                "UPDATE items SET claim_token=NULL, claimed_by=NULL, claim_expires_ns=NULL"
                " WHERE claim_token=?",
                (token,),
            )

    # ---- progress -----------------------------------------------------------------------------

    def progress(self) -> dict:
        """Counts for the progress panel: by status, by verdict, open and decided by rule."""
        by_status = dict(self._read("SELECT status, count(*) FROM items GROUP BY status"))
        by_verdict = dict(
            self._read(
                "SELECT verdict, count(*) FROM items WHERE status='decided' GROUP BY verdict"
            )
        )
        by_rule: dict[str, dict[str, int]] = {}
        for rules, status, n in self._read(
            "SELECT rules, status, count(*) FROM items WHERE status!='retired'"
            " GROUP BY rules, status"
        ):
            for rule in rules.split(","):
                d = by_rule.setdefault(rule, {"open": 0, "decided": 0})
                d[status] = d.get(status, 0) + n
        return {
            "reviewed": by_status.get("decided", 0),
            "remaining": by_status.get("open", 0),
            "retired": by_status.get("retired", 0),
            "by_verdict": by_verdict,
            "by_rule": by_rule,
            "disputed": self._read("SELECT count(*) FROM items WHERE status='open' AND disputed=1")[
                0
            ][0],
        }

    def rules_present(self) -> list[str]:
        names: set[str] = set()
        for (rules,) in self._read("SELECT DISTINCT rules FROM items WHERE status!='retired'"):
            names.update(x for x in rules.split(",") if x)
        return sorted(names)

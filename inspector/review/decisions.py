"""Decisions of the review database: decide, undo, notes (the ``decisions`` table).

Append-only: a decision is never changed except for its note and, once undone, its
``superseded_by`` pointer to the ``undo`` row that withdrew it. ``request_id`` is unique, so a
retried click can never record the same decision twice. A decision and the item status it
settles commit in one transaction: concurrent deciders are serialised by SQLite's write lock
plus a conditional update on ``items.version``, and the loser gets :class:`ConflictError`.
"""

from __future__ import annotations

import sqlite3
import uuid

from inspector.errors import ReviewError

from .connection import StoreConnection
from .records import (
    DECISION_COLUMNS,
    DECISION_FIELDS,
    DECISIVE,
    VERDICTS,
    ConflictError,
    Decision,
    _decision,
)
from .reviewers import check_reviewer_name


class DecisionLog:
    """The ``decisions`` table of one connection (and the item status each decision settles)."""

    def __init__(self, conn: StoreConnection) -> None:
        self.conn = conn

    def decide(
        self,
        item_id: int,
        reviewer: str,
        verdict: str,
        *,
        note: str = "",
        token: str | None = None,
        expected_version: int | None = None,
        request_id: str | None = None,
        frames: tuple[int, int] | None = None,
    ) -> Decision:
        """Record one verdict on an item, atomically; committed before this returns.

        Args:
            verdict: one of :data:`VERDICTS`.
            token: the client's claim token; if another live claim holds the item, conflict.
            expected_version: the item version the reviewer looked at; if the item changed
                since (another reviewer decided it), :class:`ConflictError`.
            request_id: idempotency key of the click; repeating it returns the stored decision.
            frames: ``(first, last)`` frame of the item that an ``invalid`` verdict covers; the
                item's other frames count as valid (the export excludes only these). None or
                the whole stretch: the verdict covers the item.

        Raises:
            ReviewError: no reviewer name (empty, too long, control characters), an unknown
                verdict, a frame range outside the item, or the write failed (disk full).
            ConflictError: the item was closed, changed or is held by another reviewer, or this
                reviewer already has a standing verdict on it.
        """
        reviewer = check_reviewer_name(reviewer)
        if verdict not in VERDICTS:
            raise ReviewError(f"verdict {verdict!r} is not one of {', '.join(VERDICTS)}")
        if frames is not None and verdict != "invalid":
            raise ReviewError(f"only an invalid verdict takes a frame range, not {verdict!r}")
        request_id = request_id or uuid.uuid4().hex
        with self.conn.write() as db:
            prior = db.execute(
                f"SELECT {DECISION_COLUMNS} FROM decisions WHERE request_id=?",
                (request_id,),
            ).fetchone()
            if prior is not None:
                return _decision(prior)
            now = self.conn.now_ns()
            row = db.execute(
                "SELECT status, version, claim_token, claim_expires_ns, claimed_by,"
                " required_verdicts FROM items WHERE id=?",
                (item_id,),
            ).fetchone()
            if row is None:
                raise ReviewError(f"no item {item_id}", path=self.conn.path)
            status, version, claim_token, claim_exp, claimed_by, required = row
            lo = hi = None
            if frames is not None:
                first, last = db.execute(
                    "SELECT frame_start, frame_end FROM items WHERE id=?", (item_id,)
                ).fetchone()
                lo, hi = int(frames[0]), int(frames[1])
                if not first <= lo <= hi <= last:
                    raise ReviewError(
                        f"frames {lo}-{hi} are not within item {item_id}'s frames {first}-{last}",
                        path=self.conn.path,
                    )
                if (lo, hi) == (first, last):
                    lo = hi = None  # the whole stretch
            if status != "open":
                raise ConflictError(
                    f"item {item_id} was already {status} by another reviewer", path=self.conn.path
                )
            if expected_version is not None and version != expected_version:
                raise ConflictError(
                    f"item {item_id} changed while you looked at it", path=self.conn.path
                )
            if claim_token is not None and claim_token != token and (claim_exp or 0) >= now:
                raise ConflictError(f"item {item_id} is held by {claimed_by}", path=self.conn.path)
            mine = db.execute(
                "SELECT 1 FROM decisions WHERE item_id=? AND reviewer=? AND superseded_by IS NULL"
                " AND verdict != 'undo'",
                (item_id, reviewer),
            ).fetchone()
            if mine is not None:
                raise ConflictError(
                    f"you already have a verdict on item {item_id}; undo it first",
                    path=self.conn.path,
                )
            cur = db.execute(
                "INSERT INTO decisions (item_id, reviewer, verdict, note, decided_ns, request_id,"
                " frame_start, frame_end) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                (item_id, reviewer, verdict, note, now, request_id, lo, hi),
            )
            decision_id = cur.lastrowid
            self._settle(db, item_id, required, version, now)
            # The decider is done with it: free the claim for the next (double) reviewer.
            db.execute(
                "UPDATE items SET claim_token=NULL, claimed_by=NULL, claim_expires_ns=NULL"
                " WHERE id=? AND (claim_token IS ? OR claim_expires_ns < ?)",
                (item_id, token, now),
            )
            out = db.execute(
                f"SELECT {DECISION_COLUMNS} FROM decisions WHERE id=?",
                (decision_id,),
            ).fetchone()
        return _decision(out)

    def _settle(
        self, db: sqlite3.Connection, item_id: int, required: int, version: int, now: int
    ) -> None:
        """Recompute an item's status from its standing verdicts (conditional on ``version``)."""
        counts = dict(
            db.execute(
                "SELECT verdict, count(DISTINCT reviewer) FROM decisions WHERE item_id=? AND"
                " superseded_by IS NULL AND verdict IN ('valid','invalid','unsure')"
                " GROUP BY verdict",
                (item_id,),
            ).fetchall()
        )
        agreed = [v for v in DECISIVE if counts.get(v, 0) >= required]
        verdict = agreed[0] if agreed else None
        disputed = int(len(counts) > 1)
        status = "decided" if verdict else "open"
        cur = db.execute(
            "UPDATE items SET status=?, verdict=?, disputed=?, version=version+1, updated_ns=?,"
            " claim_token=CASE WHEN ?='decided' THEN NULL ELSE claim_token END,"
            " claimed_by=CASE WHEN ?='decided' THEN NULL ELSE claimed_by END,"
            " claim_expires_ns=CASE WHEN ?='decided' THEN NULL ELSE claim_expires_ns END"
            " WHERE id=? AND version=?",
            (status, verdict, disputed, now, status, status, status, item_id, version),
        )
        if cur.rowcount != 1:  # unreachable under BEGIN IMMEDIATE; kept as the atomic guard
            raise ConflictError(f"item {item_id} changed concurrently", path=self.conn.path)

    def undo_last(self, reviewer: str, *, request_id: str | None = None) -> Decision | None:
        """Withdraw this reviewer's latest standing decision; returns it (None if nothing to undo).

        The decision row stays, its ``superseded_by`` points at a new ``undo`` row, and the item
        reopens if that decision had closed it.
        """
        request_id = request_id or uuid.uuid4().hex
        with self.conn.write() as db:
            done = db.execute(
                "SELECT "
                + ", ".join(f"d.{c}" for c in DECISION_FIELDS)
                + " FROM decisions u JOIN decisions d ON d.superseded_by=u.id"
                " WHERE u.request_id=?",
                (request_id,),
            ).fetchone()
            if done is not None:
                return _decision(done)
            row = db.execute(
                f"SELECT {DECISION_COLUMNS} FROM decisions WHERE reviewer=? AND"
                " superseded_by IS NULL AND verdict != 'undo' ORDER BY id DESC LIMIT 1",
                (reviewer,),
            ).fetchone()
            if row is None:
                return None
            last = _decision(row)
            now = self.conn.now_ns()
            cur = db.execute(
                "INSERT INTO decisions (item_id, reviewer, verdict, note, decided_ns, request_id)"
                " VALUES (?, ?, 'undo', '', ?, ?)",
                (last.item_id, reviewer, now, request_id),
            )
            db.execute("UPDATE decisions SET superseded_by=? WHERE id=?", (cur.lastrowid, last.id))
            item = db.execute(
                "SELECT status, version, required_verdicts FROM items WHERE id=?", (last.item_id,)
            ).fetchone()
            if item[0] != "retired":
                self._settle(db, last.item_id, item[2], item[1], now)
        return last

    def set_note(self, decision_id: int, reviewer: str, note: str) -> None:
        """Attach or change the note of one's own standing decision (not its verdict)."""
        with self.conn.write() as db:
            cur = db.execute(
                "UPDATE decisions SET note=? WHERE id=? AND reviewer=? AND superseded_by IS NULL",
                (note, decision_id, reviewer),
            )
            if cur.rowcount != 1:
                raise ConflictError(
                    f"decision {decision_id} is not a standing decision of {reviewer}",
                    path=self.conn.path,
                )

    def decisions(
        self, *, item_id: int | None = None, standing_only: bool = False
    ) -> list[Decision]:
        where, params = [], []
        if item_id is not None:
            where.append("item_id=?")
            params.append(item_id)
        if standing_only:
            where.append("superseded_by IS NULL AND verdict != 'undo'")
        sql = f"SELECT {DECISION_COLUMNS} FROM decisions"
        if where:
            sql += " WHERE " + " AND ".join(where)
        return [_decision(r) for r in self.conn.read(sql + " ORDER BY id", params)]

    def last_decision(self, reviewer: str) -> Decision | None:
        rows = self.conn.read(
            f"SELECT {DECISION_COLUMNS} FROM decisions WHERE reviewer=? AND superseded_by IS NULL"
            " AND verdict != 'undo' ORDER BY id DESC LIMIT 1",
            (reviewer,),
        )
        return _decision(rows[0]) if rows else None

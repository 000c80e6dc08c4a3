"""The review queue: one item per stretch of frames, claims with leases, progress (``items``).

One item is a stretch of consecutive frames (``frame_start`` .. ``frame_end``, inclusive) of one
recording, with the rules that fired, the error, a priority, a status (``open`` / ``decided`` /
``retired``) and a claim (which tab holds it, until when). A tab's claim token holds at most
one claim; a claim that is not renewed within its lease is free again.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from inspector.errors import ReviewError

from .connection import StoreConnection
from .records import _ITEM_COLUMNS, DEFAULT_LEASE_S, ConflictError, Item, QueueFilter, _item


class Queue:
    """The ``items`` table of one connection."""

    def __init__(self, conn: StoreConnection) -> None:
        self.conn = conn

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
        now = self.conn.now_ns()
        added = updated = 0
        keep: set[tuple[int, int]] = set()
        with self.conn.write() as db:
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
        rows = self.conn.read(
            "SELECT frame_start, frame_end FROM items i WHERE recording_id=? AND status!='retired'"
            " AND (status='decided' OR EXISTS (SELECT 1 FROM decisions d WHERE d.item_id=i.id AND"
            " d.superseded_by IS NULL AND d.verdict IN ('valid','invalid','unsure')))",
            (recording_id,),
        )
        return [(r[0], r[1]) for r in rows]

    def item(self, item_id: int) -> Item:
        rows = self.conn.read(
            f"SELECT {_ITEM_COLUMNS} FROM items i JOIN recordings r ON r.id=i.recording_id"
            " WHERE i.id=?",
            (item_id,),
        )
        if not rows:
            raise ReviewError(f"no item {item_id}", path=self.conn.path)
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
        return [_item(r) for r in self.conn.read(sql + " ORDER BY i.id", params)]

    def _next_sql(self, flt: QueueFilter) -> tuple[str, dict[str, Any]]:
        where = [
            "i.status='open'",
            "(i.claim_token IS NULL OR i.claim_expires_ns < :now OR i.claim_token = :token)",
            "NOT EXISTS (SELECT 1 FROM decisions d WHERE d.item_id=i.id AND d.reviewer=:reviewer"
            " AND d.superseded_by IS NULL AND d.verdict != 'undo')",
        ]
        index = "items_queue"
        params: dict[str, Any] = {}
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
        params.update(now=self.conn.now_ns(), token=token, reviewer=reviewer)
        rows = self.conn.read(sql, params)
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
        with self.conn.write() as db:
            now = self.conn.now_ns()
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
        with self.conn.write() as db:
            now = self.conn.now_ns()
            row = db.execute(
                "SELECT status, claim_token, claim_expires_ns, claimed_by FROM items WHERE id=?",
                (item_id,),
            ).fetchone()
            if row is None:
                raise ReviewError(f"no item {item_id}", path=self.conn.path)
            if row[1] not in (None, token) and (row[2] or 0) >= now:
                raise ConflictError(
                    f"item {item_id} is being reviewed by {row[3]}", path=self.conn.path
                )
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
        with self.conn.write() as db:
            cur = db.execute(
                "UPDATE items SET claim_expires_ns=? WHERE claim_token=?",
                (self.conn.now_ns() + int(lease_s * 1e9), token),
            )
            return cur.rowcount

    def release(self, token: str) -> None:
        """Drop this token's claim (the tab closed)."""
        with self.conn.write() as db:
            db.execute(
                "UPDATE items SET claim_token=NULL, claimed_by=NULL, claim_expires_ns=NULL"
                " WHERE claim_token=?",
                (token,),
            )

    # ---- progress -----------------------------------------------------------------------------

    def progress(self) -> dict:
        """Counts for the progress panel: by status, by verdict, open and decided by rule."""
        by_status = dict(self.conn.read("SELECT status, count(*) FROM items GROUP BY status"))
        by_verdict = dict(
            self.conn.read(
                "SELECT verdict, count(*) FROM items WHERE status='decided' GROUP BY verdict"
            )
        )
        by_rule: dict[str, dict[str, int]] = {}
        for rules, status, n in self.conn.read(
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
            "disputed": self.conn.read(
                "SELECT count(*) FROM items WHERE status='open' AND disputed=1"
            )[0][0],
        }

    def rules_present(self) -> list[str]:
        names: set[str] = set()
        for (rules,) in self.conn.read("SELECT DISTINCT rules FROM items WHERE status!='retired'"):
            names.update(x for x in rules.split(",") if x)
        return sorted(names)

"""The reviewer name each browser chose (the ``reviewer_names`` table, schema version 4).

The review page gives every browser a random id in an HttpOnly cookie; the name typed in a tab
is stored here under that id, so the browser's next tab, or the same tab after a server
restart, reviews under the same name instead of falling back to a default.
"""

from __future__ import annotations

from inspector.errors import ReviewError

from .connection import StoreConnection

#: Longest reviewer name kept (longer ones are refused, not cut: a name is an identity).
MAX_NAME_CHARS = 80


def check_reviewer_name(name: str) -> str:
    """``name`` stripped, or :class:`ReviewError` when it is empty, too long or has controls."""
    name = name.strip()
    if not name:
        raise ReviewError("a reviewer name is needed: type yours in the Reviewer field")
    if len(name) > MAX_NAME_CHARS:
        raise ReviewError(f"a reviewer name has at most {MAX_NAME_CHARS} characters")
    if any(ord(c) < 32 or ord(c) == 127 for c in name):
        raise ReviewError("a reviewer name cannot hold control characters")
    return name


class ReviewerNames:
    """The ``reviewer_names`` table of one connection."""

    def __init__(self, conn: StoreConnection) -> None:
        self.conn = conn

    def get(self, browser_id: str) -> str | None:
        """The name this browser chose last, or None."""
        rows = self.conn.read(
            "SELECT reviewer FROM reviewer_names WHERE browser_id=?", (browser_id,)
        )
        return rows[0][0] if rows else None

    def set(self, browser_id: str, reviewer: str) -> str:
        """Remember ``reviewer`` (checked, stripped) for this browser; returns the stored name."""
        reviewer = check_reviewer_name(reviewer)
        with self.conn.write() as db:
            db.execute(
                "INSERT INTO reviewer_names (browser_id, reviewer, updated_ns) VALUES (?, ?, ?)"
                " ON CONFLICT (browser_id) DO UPDATE SET reviewer=excluded.reviewer,"
                " updated_ns=excluded.updated_ns",
                (browser_id, reviewer, self.conn.now_ns()),
            )
        return reviewer

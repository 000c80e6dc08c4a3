"""The review database: recordings, queued items, decisions and claims in one SQLite file.

One file (``review.sqlite``) in WAL mode holds everything a review session needs and nothing it
can recompute from the recordings. :class:`ReviewStore` opens it (:class:`StoreConnection`:
checks, schema, migrations, transactions) and offers the methods of its tables, each a small
class over the same connection:

- :class:`~.catalog.Catalog`: ``recordings`` (where each scored sequence lives; a moved file is
  re-pointed without touching a decision), ``frames`` (every kept frame's index and
  camera-clock timestamp, for the export) and ``models``;
- :class:`~.scores.ScoreTable`: ``frame_scores`` (which model scored which frame, its
  prediction and 3D tip error; scoring resumes where it stopped);
- :class:`~.evidence_table.EvidenceTable`: ``frame_evidence`` (each kept frame's evidence per
  source and its label-error probability, replaced on each scoring);
- :class:`~.queue.Queue`: ``items`` (the queue: one item per stretch of frames, with rules,
  error, priority, status and a claim with a lease);
- :class:`~.decisions.DecisionLog`: ``decisions`` (append-only verdicts; undo appends);
- :class:`~.reviewers.ReviewerNames`: ``reviewer_names`` (the name each browser chose).

Schema versions: ``PRAGMA user_version``; an older file of a known version is migrated in place
when opened (:data:`~inspector.review.schema.MIGRATIONS`, one transaction), a newer one refused.
Every write runs in ``BEGIN IMMEDIATE`` and is committed before the method returns, so whatever
the UI acknowledges is on disk; a failed write (disk full, locked) raises
:class:`~inspector.errors.ReviewError` and leaves the file as it was.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from .catalog import Catalog
from .connection import StoreConnection
from .decisions import DecisionLog
from .evidence_table import EvidenceTable
from .queue import Queue
from .records import DECISIVE as DECISIVE
from .records import DEFAULT_LEASE_S as DEFAULT_LEASE_S
from .records import VERDICTS as VERDICTS
from .records import ConflictError as ConflictError
from .records import Decision as Decision
from .records import Item as Item
from .records import QueueFilter as QueueFilter
from .records import Recording as Recording
from .records import RecordingMovedError as RecordingMovedError
from .records import ScoreDetail as ScoreDetail
from .reviewers import ReviewerNames
from .schema import APPLICATION_ID as APPLICATION_ID
from .schema import MIGRATIONS as MIGRATIONS
from .schema import SCHEMA_VERSION as SCHEMA_VERSION
from .scores import ScoreTable


class ReviewStore:
    """A connection to one review database. Not shared between threads: open one per thread.

    Args:
        path: the SQLite file; created (with its schema) when missing and ``create`` is true.
        create: create a missing (or empty) database: scoring does; the review app and export
            only open an existing one.
        read_only: open for reading only (export); a read-only file is then accepted.
        busy_timeout_s: how long a write waits for another writer before failing with a clear
            :class:`ReviewError` ("locked").
        clock_ns: the clock for leases and decision times (tests pass a fake one).

    The tables' methods are offered directly (``store.claim_next(...)``); each belongs to one of
    :attr:`catalog`, :attr:`score_table`, :attr:`evidence_table`, :attr:`queue`,
    :attr:`decision_log` and :attr:`reviewer_names`.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        create: bool = False,
        read_only: bool = False,
        busy_timeout_s: float = 5.0,
        clock_ns: Callable[[], int] = time.time_ns,
    ) -> None:
        self.conn = StoreConnection(
            path,
            create=create,
            read_only=read_only,
            busy_timeout_s=busy_timeout_s,
            clock_ns=clock_ns,
        )
        self.path = self.conn.path
        self.catalog = Catalog(self.conn)
        self.score_table = ScoreTable(self.conn)
        self.evidence_table = EvidenceTable(self.conn)
        self.queue = Queue(self.conn)
        self.decision_log = DecisionLog(self.conn)
        self.reviewer_names = ReviewerNames(self.conn)
        # recordings, frames, models
        self.add_recording = self.catalog.add_recording
        self.recording = self.catalog.recording
        self.recordings = self.catalog.recordings
        self.check_recording = self.catalog.check_recording
        self.relocate = self.catalog.relocate
        self.put_frames = self.catalog.put_frames
        self.frames = self.catalog.frames
        self.model_id = self.catalog.model_id
        self.model = self.catalog.model
        # scores
        self.scored_frames = self.score_table.scored_frames
        self.put_scores = self.score_table.put_scores
        self.score_detail = self.score_table.score_detail
        self.scores = self.score_table.scores
        # evidence
        self.put_evidence = self.evidence_table.put_evidence
        self.evidence = self.evidence_table.evidence
        # the queue
        self.sync_items = self.queue.sync_items
        self.decided_frame_ranges = self.queue.decided_frame_ranges
        self.item = self.queue.item
        self.items = self.queue.items
        self.peek_next = self.queue.peek_next
        self.claim_next = self.queue.claim_next
        self.claim = self.queue.claim
        self.renew = self.queue.renew
        self.release = self.queue.release
        self.progress = self.queue.progress
        self.rules_present = self.queue.rules_present
        # decisions
        self.decide = self.decision_log.decide
        self.undo_last = self.decision_log.undo_last
        self.set_note = self.decision_log.set_note
        self.decisions = self.decision_log.decisions
        self.last_decision = self.decision_log.last_decision
        self.now_ns = self.conn.now_ns
        self._read = self.conn.read

    def close(self) -> None:
        self.conn.close()

    def __enter__(self) -> ReviewStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

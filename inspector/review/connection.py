"""One open review database: checks on opening, schema creation and migration, transactions.

:class:`StoreConnection` is what the tables of :mod:`inspector.review.store` share: it opens the
file (or refuses it with a :class:`~inspector.errors.ReviewError` naming it), creates the schema
when asked to (only ``inspector score`` creates a database), migrates an older version in place,
checks that the tables, columns and indexes of the current version are all there, and runs every
write as one ``BEGIN IMMEDIATE`` ... ``COMMIT`` transaction that is rolled back on any error.
SQLite errors become one-line :class:`ReviewError`\\ s ("locked", "read-only", "disk full"); a
failed write leaves the file as it was.
"""

from __future__ import annotations

import logging
import os
import sqlite3
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any
from urllib.parse import quote

from inspector.errors import ReviewError

from .schema import APPLICATION_ID, MIGRATIONS, SCHEMA, SCHEMA_VERSION, layout_problem, statements

log = logging.getLogger(__name__)

#: SQLite's error texts mapped to what a reviewer is told (first match wins).
_MESSAGES = (
    (
        ("locked", "busy"),
        "the review database is locked by another process (another writer holds it longer "
        "than the busy timeout); retry, or stop the other process",
    ),
    (
        ("readonly", "read-only"),
        "the review database is read-only; decisions could not be saved",
    ),
    (
        ("full",),
        "disk full: the review database could not grow, nothing was written; free some space "
        "and retry",
    ),
    (("disk i/o",), "disk I/O error while writing the review database; nothing was written"),
)


class StoreConnection:
    """A connection to one review database. Not shared between threads: open one per thread.

    Args:
        path: the SQLite file.
        create: create a missing or empty file with the current schema (scoring does; the
            review app and export only open an existing database).
        read_only: open for reading only (export): a read-only file is accepted, and every
            write raises :class:`ReviewError`. An older schema version is refused (it would
            need a migration, which writes).
        busy_timeout_s: how long a write waits for another writer before failing ("locked").
        clock_ns: the clock for leases and decision times (tests pass a fake one).

    Raises:
        ReviewError: missing (and not ``create``), a directory, not SQLite, another
            application's SQLite file, an empty file (and not ``create``), a newer or unknown
            schema version, a table, column or index missing, unwritable (and not
            ``read_only``), locked.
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
        if create and read_only:
            raise ValueError("a read-only connection cannot create a database")
        self.path = Path(path)
        self.read_only = read_only
        self._clock_ns = clock_ns
        self._check_path(create)
        try:
            if read_only:
                self._db = _connect_read_only(self.path, busy_timeout_s)
            else:
                self._db = sqlite3.connect(
                    self.path,
                    timeout=busy_timeout_s,
                    isolation_level=None,
                    check_same_thread=False,
                )
        except sqlite3.OperationalError as exc:
            raise ReviewError(f"cannot open the review database: {exc}", path=self.path) from exc
        except sqlite3.DatabaseError as exc:
            raise ReviewError(f"not an SQLite database ({exc})", path=self.path) from exc
        try:
            self._prepare(create, busy_timeout_s)
        except BaseException:
            self._db.close()
            raise

    # ---- opening ------------------------------------------------------------------------------

    def _check_path(self, create: bool) -> None:
        exists = self.path.exists()
        if not exists and not create:
            raise ReviewError(
                "no review database here; create one with `inspector score`", path=self.path
            )
        if exists and self.path.is_dir():
            raise ReviewError("expected an SQLite file, found a directory", path=self.path)
        if self.read_only:
            return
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

    def _prepare(self, create: bool, busy_timeout_s: float) -> None:
        try:
            version = self._db.execute("PRAGMA user_version").fetchone()[0]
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
        if not n_tables and not create:
            raise ReviewError(
                "an empty file, not a review database; create one with `inspector score`",
                path=self.path,
            )
        if version > SCHEMA_VERSION:
            raise ReviewError(
                f"review database schema version {version} is newer than this hmd-inspector "
                f"understands ({SCHEMA_VERSION}); upgrade hmd-inspector",
                path=self.path,
            )
        if self.read_only:
            if version < SCHEMA_VERSION:
                raise ReviewError(
                    f"review database schema version {version} needs upgrading to "
                    f"{SCHEMA_VERSION}, which writes; open it once with `inspector review` "
                    "where it is writable",
                    path=self.path,
                )
            self._check_layout()
            return
        try:
            mode = self._db.execute("PRAGMA journal_mode=WAL").fetchone()[0]
            self._db.execute(f"PRAGMA busy_timeout={int(busy_timeout_s * 1000)}")
            self._db.execute("PRAGMA foreign_keys=ON")
            self._db.execute("PRAGMA synchronous=FULL")
            if not n_tables:
                self._create()
            elif version < SCHEMA_VERSION:
                self._migrate()
        except sqlite3.Error as exc:
            raise self.error(exc) from exc
        if mode.lower() != "wal":
            raise ReviewError(
                f"cannot switch the database to WAL mode (got {mode})", path=self.path
            )
        self._check_layout()

    def _create(self) -> None:
        with self.write() as db:
            # Re-check inside the lock: a concurrent opener may have created it.
            if not db.execute("SELECT count(*) FROM sqlite_master").fetchone()[0]:
                for statement in statements(SCHEMA):
                    db.execute(statement)
                db.execute(f"PRAGMA user_version={SCHEMA_VERSION}")
                db.execute(f"PRAGMA application_id={APPLICATION_ID}")

    def _migrate(self) -> None:
        """Upgrade an older review database in place, one version per step, in one transaction.

        Each step's statements (:data:`~inspector.review.schema.MIGRATIONS`) and the new
        ``user_version`` commit together, so a crash leaves the file at the old or the new
        version, never in between. Decisions and scores are kept; new columns start NULL.
        """
        with self.write() as db:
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

    def _check_layout(self) -> None:
        try:
            problem = layout_problem(self._db)
        except sqlite3.Error as exc:
            raise self.error(exc) from exc
        if problem is not None:
            raise ReviewError(
                f"damaged review database: {problem} (schema version {SCHEMA_VERSION}); "
                "restore it from a backup or score into a new database",
                path=self.path,
            )

    # ---- transactions -------------------------------------------------------------------------

    def error(self, exc: sqlite3.Error) -> ReviewError:
        """The one-line :class:`ReviewError` a reviewer is shown for an SQLite error."""
        text = str(exc)
        low = text.lower()
        for needles, message in _MESSAGES:
            if any(n in low for n in needles):
                return ReviewError(message, path=self.path)
        return ReviewError(f"database error: {text}", path=self.path)

    @contextmanager
    def write(self) -> Iterator[sqlite3.Connection]:
        """One write transaction (BEGIN IMMEDIATE ... COMMIT); rolled back on any exception.

        SQLite errors raised inside (disk full, I/O error, a constraint) become
        :class:`ReviewError`; the file keeps what the last committed transaction wrote.
        """
        if self.read_only:
            raise ReviewError("the review database was opened read-only", path=self.path)
        try:
            self._db.execute("BEGIN IMMEDIATE")
        except sqlite3.Error as exc:
            raise self.error(exc) from exc
        try:
            yield self._db
        except sqlite3.Error as exc:
            self._rollback()
            raise self.error(exc) from exc
        except BaseException:
            self._rollback()
            raise
        try:
            self._db.execute("COMMIT")
        except sqlite3.Error as exc:
            self._rollback()
            raise self.error(exc) from exc

    def _rollback(self) -> None:
        # SQLite has already rolled back after some errors (SQLITE_FULL, SQLITE_IOERR): a second
        # ROLLBACK would raise "no transaction is active" and hide the real error.
        if not self._db.in_transaction:
            return
        try:
            self._db.execute("ROLLBACK")
        except sqlite3.Error as exc:  # the connection is broken; the file keeps its last commit
            log.warning("rollback failed on %s: %s", self.path, exc)

    def read(self, sql: str, params: Sequence[Any] | dict[str, Any] = ()) -> list[tuple]:
        """The rows of one query (SQLite errors as :class:`ReviewError`)."""
        try:
            return self._db.execute(sql, params).fetchall()
        except sqlite3.Error as exc:
            raise self.error(exc) from exc

    def now_ns(self) -> int:
        return int(self._clock_ns())

    def close(self) -> None:
        self._db.close()


def _connect_read_only(path: Path, busy_timeout_s: float) -> sqlite3.Connection:
    """Open ``path`` for reading only, even where the file (or its folder) is not writable.

    ``mode=ro`` still reads a WAL journal another process is writing; where SQLite cannot open
    its shared-memory index next to an unwritable file, and no journal holds uncommitted pages,
    ``immutable=1`` reads the file as it is.
    """
    uri = f"file:{quote(str(path.resolve()))}?mode=ro"
    db = sqlite3.connect(
        uri, uri=True, timeout=busy_timeout_s, isolation_level=None, check_same_thread=False
    )
    try:
        db.execute("SELECT count(*) FROM sqlite_master").fetchone()
        return db
    except sqlite3.OperationalError:
        db.close()
        wal = Path(f"{path}-wal")
        if wal.exists() and wal.stat().st_size > 0:
            raise
    return sqlite3.connect(
        uri + "&immutable=1", uri=True, isolation_level=None, check_same_thread=False
    )

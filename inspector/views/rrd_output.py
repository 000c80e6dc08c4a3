"""Saving a Rerun recording to an ``.rrd`` file that a full disk cannot hang or corrupt.

Rerun's file sink (``RecordingStream.save``) writes from a thread of its own: when the disk fills
up it logs an error and stops, after which every ``flush()`` and ``disconnect()`` of the stream
blocks forever (measured with rerun-sdk 0.41: ``inspector view --save`` onto a full disk hung for
more than 600 s). `RrdOutput` lets Rerun save into a named pipe instead, and a thread of ours
copies the pipe into the output, written through `inspector.outputs.AtomicOutput`. A write error
there is kept, the thread goes on draining the pipe (so Rerun never blocks) and the error is
raised in the caller's thread at the next `guard` step or at `commit`: one `OutputError` ("disk
full", naming the path), the temporary removed and the target as it was. The file is byte for
byte what ``save`` writes (recording, default blueprint and footer); a single ``BinaryStream``
read in pieces is not (its pieces do not concatenate into a readable file).
"""

from __future__ import annotations

import os
import select
import shutil
import tempfile
import threading
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import rerun as rr

from inspector.errors import InspectorError, OutputError
from inspector.outputs import AtomicOutput

__all__ = ["RrdOutput"]

T = TypeVar("T")
_READ = 1 << 20


class RrdOutput:
    """An ``.rrd`` output of one `rr.RecordingStream` (nothing else may be attached to it).

    Args:
        rec: the stream to save.
        target: the ``.rrd`` path.
        inputs: files the output must not be (by inode, `inspector.outputs.check_output`).
        blueprint: the default blueprint written into the file, or None.

    Wrap the iterable being logged in `guard` (a write error stops the loop there), then call
    `commit`, or `discard` on failure. Both end the copying thread.

    Raises:
        InputError: see `inspector.outputs.check_output`.
        OutputError: the file cannot be written.
    """

    def __init__(
        self,
        rec: rr.RecordingStream,
        target: str | Path,
        *,
        inputs: Iterable[str | Path | None] = (),
        blueprint: Any = None,
    ) -> None:
        self.rec = rec
        self.bytes_written = 0
        self.error: BaseException | None = None
        self._closing = threading.Event()
        self.output = AtomicOutput(target, inputs=inputs, clean_stale=True)
        self._dir = tempfile.mkdtemp(prefix="hmd-rrd-")
        self._fifo = os.path.join(self._dir, "stream.rrd")
        self._thread: threading.Thread | None = None
        try:
            os.mkfifo(self._fifo, 0o600)
            # Open the reading end first (non-blocking), so Rerun's open for writing succeeds.
            self._rfd = os.open(self._fifo, os.O_RDONLY | os.O_NONBLOCK)
            self._fh = open(self.output.tmp, "wb", buffering=0)  # closed below
            self._thread = threading.Thread(target=self._copy, name="rrd-output", daemon=True)
            self._thread.start()
            rec.save(self._fifo, default_blueprint=blueprint)
        except BaseException as exc:
            self._end()
            self._raise(exc)

    @property
    def target(self) -> Path:
        return self.output.target

    # -- the copying thread ----------------------------------------------------------------

    def _copy(self) -> None:
        while True:
            try:
                chunk = os.read(self._rfd, _READ)
            except BlockingIOError:
                select.select([self._rfd], [], [], 0.1)
                continue
            if not chunk:  # no writer (yet, or any more)
                if self._closing.is_set():
                    return
                time.sleep(0.02)
                continue
            if self.error is not None:
                continue  # keep draining: Rerun must never block on a full pipe
            try:
                view = memoryview(chunk)
                while view:
                    n = self._fh.write(view)
                    view = view[n:]
                self.bytes_written += len(chunk)
            except BaseException as exc:  # kept for the caller's thread
                self.error = exc

    # -- the caller's side -----------------------------------------------------------------

    def _raise(self, exc: BaseException) -> None:
        err = self.output.fail(exc)
        if err is None:
            err = OutputError(f"cannot write the recording: {exc}", path=self.output.requested)
        raise err from None

    def check(self) -> None:
        """Raises the copying thread's write error, if there was one."""
        if self.error is not None:
            exc = self.error
            self.discard()
            self._raise(exc)

    def guard(self, items: Iterable[T]) -> Iterator[T]:
        """Yields ``items``; a write error stops the logging loop before the next item."""
        for item in items:
            self.check()
            yield item
        self.check()

    def _end(self) -> None:
        """Ends the copying thread (Rerun's file closed) and removes the pipe."""
        self._closing.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        for close in (lambda: os.close(self._rfd), lambda: self._fh.close()):
            try:
                close()
            except (AttributeError, OSError) as exc:
                if self.error is None and isinstance(exc, OSError):
                    self.error = exc
        shutil.rmtree(self._dir, ignore_errors=True)

    def commit(self) -> Path:
        """Flushes and closes the stream, then renames the file into place."""
        try:
            self.rec.flush()
            self.rec.disconnect()  # Rerun writes its footer and closes the pipe
        except BaseException as exc:
            self.discard()
            raise exc from None
        self._end()
        self.check()
        try:
            return self.output.commit()
        except InspectorError:
            raise

    def discard(self) -> None:
        """Drops the file: the target keeps what it held. Idempotent."""
        if not self._closing.is_set():
            try:
                self.rec.disconnect()
            finally:
                self._end()
        self.output.discard()

"""Errors a user can cause. The CLI prints them as one line on stderr and exits with code 2.

Every message names the file (and where it applies the topic, field and frame) and says what was
expected, so a person can fix the input without reading a traceback.
"""

from __future__ import annotations

import os
from pathlib import Path


class InspectorError(Exception):
    """Base class of every error caused by user input (bad file, bad argument, bad state)."""

    def __init__(
        self,
        message: str,
        *,
        path: str | os.PathLike[str] | None = None,
        topic: str | None = None,
        field: str | None = None,
        frame: int | None = None,
    ) -> None:
        self.path = None if path is None else Path(path)
        self.topic = topic
        self.field = field
        self.frame = frame
        self.detail = message
        super().__init__(self._format())

    def _format(self) -> str:
        where = []
        if self.path is not None:
            where.append(str(self.path))
        if self.topic is not None:
            where.append(f"topic {self.topic}")
        if self.frame is not None:
            where.append(f"frame {self.frame}")
        if self.field is not None:
            where.append(f"field {self.field!r}")
        prefix = ", ".join(where)
        return f"{prefix}: {self.detail}" if prefix else self.detail


class InputError(InspectorError):
    """A command-line argument or input path is unusable (missing file, bad range, bad value)."""


class OutputError(InspectorError):
    """An output cannot be written (disk full, read-only file system, permission denied)."""


class RecordingError(InspectorError):
    """A recording is unreadable or violates the format in recordings/README.md."""


class FormatVersionError(RecordingError):
    """A recording was written by a newer, incompatible major format version."""


class TruncatedRecordingError(RecordingError):
    """A recording lacks its summary or footer (writer killed): `inspector recover` mends it."""


class CalibrationError(InspectorError):
    """A calibration capture is missing, too small or degenerate."""


class ModelError(InspectorError):
    """A checkpoint, variant or model input is unusable."""


class ReviewError(InspectorError):
    """The review database is unusable (newer schema, locked, read-only) or a request conflicts."""


class ClusterError(InspectorError):
    """The Ray cluster cannot run the work (a worker dying again after every retry)."""

"""Checks of the values a writer is given (timestamps, mono8 images, rigid transforms) and of the
JSON a reader is given (no NaN or infinity).

Each raises `RecordingError` naming the file, topic and frame (or field), before anything is
written, so bad input never reaches the file.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from inspector.errors import RecordingError
from inspector.geometry.conventions import T_from_list

__all__ = ["MAYBE_NONFINITE", "mono8", "nonfinite_field", "rigid", "timestamp"]

MAX_NS = 2**63 - 1


def timestamp(path: Path, timestamp_ns: Any, topic: str, frame: int | None = None) -> int:
    """``timestamp_ns`` as an int in 0..2**63-1 (numpy integers accepted; floats are not)."""
    if isinstance(timestamp_ns, bool) or not isinstance(timestamp_ns, (int, np.integer)):
        raise RecordingError(
            f"timestamp_ns must be an int (nanoseconds), got {type(timestamp_ns).__name__} "
            f"{timestamp_ns!r}",
            path=path,
            topic=topic,
            frame=frame,
        )
    ts = int(timestamp_ns)
    if not 0 <= ts <= MAX_NS:
        raise RecordingError(
            f"timestamp_ns {ts} out of range 0..2**63-1", path=path, topic=topic, frame=frame
        )
    return ts


def mono8(
    path: Path,
    image: Any,
    topic: str,
    frame: int | None,
    size: tuple[int, int] | None,
    size_source: str = "the rig's size",
) -> np.ndarray:
    """An (H, W) uint8 array, of ``size`` = (H, W) when given."""
    if not isinstance(image, np.ndarray):
        raise RecordingError(
            f"image must be a numpy array, got {type(image).__name__}",
            path=path,
            topic=topic,
            frame=frame,
        )
    if image.dtype != np.uint8:
        raise RecordingError(
            f"image dtype {image.dtype}: expected uint8 (mono8)",
            path=path,
            topic=topic,
            frame=frame,
        )
    if image.ndim != 2:
        raise RecordingError(
            f"image shape {image.shape}: expected (height, width) mono8",
            path=path,
            topic=topic,
            frame=frame,
        )
    if size is not None and image.shape != tuple(size):
        raise RecordingError(
            f"image size {image.shape[1]}x{image.shape[0]}: expected {size[1]}x{size[0]} "
            f"({size_source})",
            path=path,
            topic=topic,
            frame=frame,
        )
    return image


def rigid(path: Path, T: ArrayLike, topic: str, what: str, ts: int) -> np.ndarray:
    """A finite (4, 4) float64 rigid transform (``what`` names it in the error)."""
    try:
        return T_from_list(np.asarray(T, dtype=np.float64), name=what)
    except (ValueError, TypeError) as exc:
        raise RecordingError(f"at t={ts} ns: {exc}", path=path, topic=topic, field=what) from None


# Python's json reads the non-standard tokens NaN / Infinity and numbers beyond float range (as
# inf): a byte scan (fast, in C) finds the messages that may hold one; those are walked.
MAYBE_NONFINITE = re.compile(rb"NaN|Infinity|[eE][+]?0*[0-9]{3,}")


def nonfinite_field(obj: Any, where: str = "") -> tuple[str, str] | None:
    """(dotted path, value) of the first NaN or infinity in a parsed JSON value, or None."""
    if isinstance(obj, float):
        if math.isfinite(obj):
            return None
        text = "NaN" if math.isnan(obj) else ("Infinity" if obj > 0 else "-Infinity")
        return where or "(the message)", text
    if isinstance(obj, dict):
        for key, value in obj.items():
            hit = nonfinite_field(value, f"{where}.{key}" if where else str(key))
            if hit is not None:
                return hit
    elif isinstance(obj, list):
        for i, value in enumerate(obj):
            hit = nonfinite_field(value, f"{where}[{i}]")
            if hit is not None:
                return hit
    return None

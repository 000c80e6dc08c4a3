"""How much of each stream a recording loses when it is cut (a killed writer, a full disk).

A writer killed at some moment leaves a file that ends inside a chunk. Every message of that
chunk had been produced by then, so the **time of the cut** is the last log time of the chunk the
cut falls in (or of the last chunk, for a cut in the summary). After `recover`, a stream has
lost the span from its first message missing from the rebuilt file (at or before the cut's time)
up to the cut's time: 0 when nothing of it before the cut is missing. A file whose streams are
interleaved in log-time order, in chunks spanning at most a second, loses at most about one second
of each stream wherever it is cut.

Used by ``bench/truncation.py`` and the tests; reads only our own `McapFile` (and the capture
attachments it holds).
"""

from __future__ import annotations

import tempfile
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .captures import open_captures
from .mcapfile import McapFile
from .recover import recover

__all__ = ["CutResult", "cut_and_recover", "random_cuts"]


@dataclass(frozen=True)
class CutResult:
    """One cut: its byte offset, its time and the seconds each stream lost before it.

    Attributes:
        cut_bytes: length of the cut file.
        cut_ns: log time of the cut (see the module docstring).
        lost_s: per topic of the original file, seconds lost before the cut (0: none).
        frames_saved: image pairs in the rebuilt file.
    """

    cut_bytes: int
    cut_ns: int
    lost_s: dict[str, float]
    frames_saved: int


def _topic_times(f: McapFile) -> dict[str, np.ndarray]:
    """Log times of every topic, those of the capture attachments included (an attachment is
    written whole, at the first camera frame: a cut keeps all of it or none)."""
    f.index_topics(f.topic_channels)
    out = {t: f.locations(t).times_ns for t in f.topic_channels}
    for _index, cap in open_captures(f):
        with cap:
            for topic in cap.mcap.topic_channels:
                out.setdefault(topic, cap.message_times_ns(topic))
    return out


def random_cuts(path: str | Path, n: int, *, seed: int) -> list[int]:
    """``n`` cut offsets drawn uniformly (fixed seed) between the end of the first chunk and
    the start of the summary: where a killed writer's file can end."""
    with McapFile(path) as f:
        chunks = f.chunk_indexes
        lo = chunks[0].chunk_start_offset + chunks[0].chunk_length if chunks else 0
        last = chunks[-1] if chunks else None
        hi = last.chunk_start_offset + last.chunk_length + last.message_index_length if last else 0
    rng = np.random.default_rng(seed)
    return sorted(int(c) for c in rng.integers(lo, max(hi, lo + 1), size=n))


def cut_and_recover(
    path: str | Path, cut_bytes: int, *, workdir: str | Path | None = None
) -> CutResult:
    """Cuts a copy of ``path`` after ``cut_bytes`` bytes, recovers it and measures the loss."""
    path = Path(path)
    with McapFile(path) as f:
        times = _topic_times(f)
        chunks = f.chunk_indexes
        cut_ns = int(chunks[-1].message_end_time) if chunks else 0
        for c in chunks:
            if cut_bytes < c.chunk_start_offset + c.chunk_length + c.message_index_length:
                cut_ns = int(c.message_end_time)
                break
    with tempfile.TemporaryDirectory(dir=workdir) as tmp:
        cut = Path(tmp) / "cut.mcap"
        with open(path, "rb") as src, open(cut, "wb") as dst:
            dst.write(src.read(cut_bytes))
        fixed = Path(tmp) / "fixed.mcap"
        report = recover(cut, fixed)
        with McapFile(fixed) as g:
            saved = _topic_times(g)
    lost: dict[str, float] = {}
    for topic, t in times.items():
        have = Counter(saved.get(topic, np.zeros(0, np.int64)).tolist())
        first_lost = None
        for v in t[t <= cut_ns].tolist():
            if have[v] > 0:
                have[v] -= 1
            else:
                first_lost = v
                break
        lost[topic] = 0.0 if first_lost is None else (cut_ns - first_lost) / 1e9
    return CutResult(int(cut_bytes), cut_ns, lost, report.frames_saved)

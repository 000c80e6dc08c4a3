"""Integrated-gradients heatmaps of the review page, read from ``REC.audit-*.mcap`` and cached.

An audit file (``inspector audit``) holds attribution maps for chosen frames of a recording;
the review page shows cam0's |attribution| summed over the targets for a frame that has one.
Stepping through frames used to re-open every audit file on every draw; this cache lists a
recording's audit files once (again when its folder changes), keeps the readers of the most
recent audit files open, and keeps the last heatmaps computed. Shared by every tab: a lock
serialises the readers (they are not thread-safe).
"""

from __future__ import annotations

import logging
import threading
from collections import OrderedDict
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from inspector.errors import InspectorError

log = logging.getLogger(__name__)


class AuditHeatmaps:
    """cam0 heatmaps of a recording's frames by camera timestamp.

    Args:
        readers: audit files kept open at once.
        maps: heatmaps (one per recording and timestamp) kept in memory.
    """

    def __init__(self, *, readers: int = 4, maps: int = 64) -> None:
        self._max_readers = readers
        self._max_maps = maps
        self._lock = threading.Lock()
        self._listing: dict[Path, tuple[float, list[Path]]] = {}
        self._readers: OrderedDict[Path, Any] = OrderedDict()
        self._maps: OrderedDict[tuple[Path, int], NDArray[np.float64] | None] = OrderedDict()
        self.files_opened = 0  # how many times an audit file was opened (tests, benches)

    def heatmap(self, recording: Path, timestamp_ns: int) -> NDArray[np.float64] | None:
        """(240, 320) float |attribution| of cam0 summed over targets, or None (no map there).

        ``recording``: the labelled recording; its audits are ``<stem>.audit-*.mcap`` beside it.
        Files holding no map for the frame, or unreadable, are skipped (see the log).
        """
        recording = Path(recording)
        key = (recording, int(timestamp_ns))
        with self._lock:
            audits = self._audits_of(recording)  # drops cached maps if the listing changed
            if key in self._maps:
                self._maps.move_to_end(key)
                return self._maps[key]
            heat = None
            for path in audits:
                reader = self._reader(path)
                if reader is None:
                    continue
                try:
                    maps = reader.maps(int(timestamp_ns)).maps
                except InspectorError:
                    continue  # no map for this frame in that file
                cam0 = [np.abs(m) for (_target, cam), m in maps.items() if cam == 0]
                if cam0:
                    heat = np.sum(cam0, axis=0)
                    break
            self._maps[key] = heat
            while len(self._maps) > self._max_maps:
                self._maps.popitem(last=False)
            return heat

    def _audits_of(self, recording: Path) -> list[Path]:
        mtime = _mtime(recording.parent)
        cached = self._listing.get(recording)
        if cached is not None and cached[0] == mtime:
            return cached[1]
        audits = sorted(recording.parent.glob(f"{recording.stem}.audit-*.mcap"))
        self._listing[recording] = (mtime, audits)
        # A new or removed audit file: maps computed before may be stale.
        for k in [k for k in self._maps if k[0] == recording]:
            del self._maps[k]
        return audits

    def _reader(self, path: Path) -> Any:
        reader = self._readers.get(path)
        if reader is not None:
            self._readers.move_to_end(path)
            return reader
        from inspector.audit.io import AuditReader

        try:
            reader = AuditReader(path)
        except InspectorError as exc:
            log.warning("audit file skipped: %s", exc)
            return None
        self.files_opened += 1
        self._readers[path] = reader
        while len(self._readers) > self._max_readers:
            _p, old = self._readers.popitem(last=False)
            old.close()
        return reader

    def close(self) -> None:
        with self._lock:
            for reader in self._readers.values():
                reader.close()
            self._readers.clear()
            self._maps.clear()


def _mtime(folder: Path) -> float:
    try:
        return folder.stat().st_mtime
    except OSError:
        return -1.0

"""Recordings, their kept frames and the models that scored them (tables of the review database).

``recordings`` says where each scored sequence lives (path, sequence id, size); a recording that
moved is reported by :meth:`Catalog.check_recording` and re-pointed with :meth:`Catalog.relocate`
without touching any decision (decisions are keyed on the sequence, not the path). ``frames``
holds every kept frame (index, camera-clock timestamp) so the export lists timestamps without
opening the recordings; ``models`` names each (model, checkpoint) pair that scored frames.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from inspector.errors import ReviewError

from .connection import StoreConnection
from .records import Recording, RecordingMovedError


class Catalog:
    """The ``recordings``, ``frames`` and ``models`` tables of one connection."""

    def __init__(self, conn: StoreConnection) -> None:
        self.conn = conn

    def add_recording(
        self, sequence_id: str, path: str | Path, *, num_frames: int | None = None
    ) -> Recording:
        """Register a recording, or re-point a known sequence at ``path`` (decisions are kept)."""
        path = str(Path(path).resolve())
        size = Path(path).stat().st_size if Path(path).exists() else None
        with self.conn.write() as db:
            row = db.execute(
                "SELECT id FROM recordings WHERE sequence_id=?", (sequence_id,)
            ).fetchone()
            if row is None:
                db.execute(
                    "INSERT INTO recordings (sequence_id, path, size_bytes, num_frames, added_ns)"
                    " VALUES (?, ?, ?, ?, ?)",
                    (sequence_id, path, size, num_frames, self.conn.now_ns()),
                )
            else:
                db.execute(
                    "UPDATE recordings SET path=?, size_bytes=?, num_frames=coalesce(?, num_frames)"
                    " WHERE id=?",
                    (path, size, num_frames, row[0]),
                )
        return self.recording(sequence_id)

    def recording(self, sequence_id: str) -> Recording:
        rows = self.conn.read(
            "SELECT id, sequence_id, path, size_bytes, num_frames FROM recordings"
            " WHERE sequence_id=?",
            (sequence_id,),
        )
        if not rows:
            raise ReviewError(
                f"sequence {sequence_id} is not in the review database", path=self.conn.path
            )
        return Recording(*rows[0])

    def recordings(self) -> list[Recording]:
        rows = self.conn.read(
            "SELECT id, sequence_id, path, size_bytes, num_frames FROM recordings ORDER BY id"
        )
        return [Recording(*r) for r in rows]

    def check_recording(self, rec: Recording) -> Path:
        """The recording's path if it is still there, else :class:`RecordingMovedError`."""
        p = Path(rec.path)
        if not p.is_file():
            raise RecordingMovedError(
                f"recording of sequence {rec.sequence_id} is no longer at {rec.path}; its "
                "decisions are kept. Re-point it: `inspector review --db DB --relocate "
                "NEW_PATH_OR_DIR` (or score the file again at its new place)",
                path=self.conn.path,
            )
        return p

    def relocate(
        self, sequence_id: str, new_path: str | Path, *, verify: Callable[[Path], str] | None = None
    ) -> Recording:
        """Re-point a moved file; ``verify(path) -> sequence_id`` checks it is the same."""
        new_path = Path(new_path)
        if not new_path.is_file():
            raise ReviewError("no such recording file", path=new_path)
        if verify is not None:
            found = verify(new_path)
            if found != sequence_id:
                raise ReviewError(
                    f"this file holds sequence {found}, not {sequence_id}", path=new_path
                )
        self.recording(sequence_id)
        return self.add_recording(sequence_id, new_path)

    def put_frames(
        self, recording_id: int, frame_index: Sequence[int], ts_ns: Sequence[int]
    ) -> None:
        with self.conn.write() as db:
            db.executemany(
                "INSERT OR REPLACE INTO frames (recording_id, frame_index, timestamp_ns)"
                " VALUES (?, ?, ?)",
                [(recording_id, int(i), int(t)) for i, t in zip(frame_index, ts_ns, strict=True)],
            )

    def frames(self, recording_id: int) -> list[tuple[int, int]]:
        """(frame_index, timestamp_ns) of every kept frame of a recording, in frame order."""
        return [
            (r[0], r[1])
            for r in self.conn.read(
                "SELECT frame_index, timestamp_ns FROM frames WHERE recording_id=?"
                " ORDER BY frame_index",
                (recording_id,),
            )
        ]

    def model_id(self, name: str, checkpoint_sha256: str) -> int:
        with self.conn.write() as db:
            db.execute(
                "INSERT OR IGNORE INTO models (name, checkpoint_sha256) VALUES (?, ?)",
                (name, checkpoint_sha256),
            )
            return db.execute(
                "SELECT id FROM models WHERE name=? AND checkpoint_sha256=?",
                (name, checkpoint_sha256),
            ).fetchone()[0]

    def model(self, model_id: int) -> tuple[str, str]:
        rows = self.conn.read("SELECT name, checkpoint_sha256 FROM models WHERE id=?", (model_id,))
        if not rows:
            raise ReviewError(f"no model with id {model_id}", path=self.conn.path)
        return rows[0][0], rows[0][1]

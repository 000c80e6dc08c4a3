"""The per-frame evidence of the review database (the ``frame_evidence`` table, schema 5).

One row per kept frame of a scored recording: each evidence source's value
(:data:`~inspector.review.evidence_set.EVIDENCE_COLUMNS`, NULL where that source is missing), the
label-error probability and the calibration subset that gave it. Scoring replaces a recording's
rows in one transaction; decisions are in other tables and never touched.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .connection import StoreConnection
from .evidence_set import EVIDENCE_COLUMNS, EvidenceSet

__all__ = ["EvidenceTable", "StoredEvidence"]


@dataclass(frozen=True, eq=False)
class StoredEvidence:
    """A recording's stored evidence (a frame range of it).

    Attributes:
        evidence: the values (timestamps from the ``frames`` table).
        probability: (N,) float64 label-error probability.
        subset: (N,) the calibration subset per frame (one value per scoring, so all equal).
        model_id: the model whose predictions fed it, or None (``score --no-model``).
    """

    evidence: EvidenceSet
    probability: NDArray[np.float64]
    subset: tuple[str, ...]
    model_id: int | None

    def __len__(self) -> int:
        return len(self.probability)


def _null(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


class EvidenceTable:
    """The ``frame_evidence`` table of one connection."""

    def __init__(self, conn: StoreConnection) -> None:
        self.conn = conn

    def put_evidence(
        self,
        recording_id: int,
        model_id: int | None,
        ev: EvidenceSet,
        probability: NDArray[np.float64],
        subset: str,
    ) -> None:
        """Replace the recording's rows with ``ev`` and its probabilities."""
        cols = ", ".join(EVIDENCE_COLUMNS)
        marks = ", ".join("?" for _ in EVIDENCE_COLUMNS)
        data = [
            (
                recording_id,
                int(f),
                model_id,
                *(_null(float(ev.column(c)[k])) for c in EVIDENCE_COLUMNS),
                float(probability[k]),
                subset,
            )
            for k, f in enumerate(ev.frame_index)
        ]
        with self.conn.write() as db:
            db.execute("DELETE FROM frame_evidence WHERE recording_id=?", (recording_id,))
            db.executemany(
                f"INSERT INTO frame_evidence (recording_id, frame_index, model_id, {cols},"
                f" probability, subset) VALUES (?, ?, ?, {marks}, ?, ?)",
                data,
            )

    def evidence(
        self,
        recording_id: int,
        *,
        frame_start: int | None = None,
        frame_end: int | None = None,
    ) -> StoredEvidence | None:
        """The recording's stored evidence (frames ``frame_start`` .. ``frame_end``), or None
        when it was scored before schema 5 (no rows)."""
        where, params = ["e.recording_id=?"], [recording_id]
        if frame_start is not None:
            where.append("e.frame_index>=?")
            params.append(int(frame_start))
        if frame_end is not None:
            where.append("e.frame_index<=?")
            params.append(int(frame_end))
        cols = ", ".join(f"e.{c}" for c in EVIDENCE_COLUMNS)
        rows = self.conn.read(
            f"SELECT e.frame_index, COALESCE(f.timestamp_ns, 0), {cols}, e.probability,"
            " e.subset, e.model_id FROM frame_evidence e LEFT JOIN frames f ON"
            " f.recording_id=e.recording_id AND f.frame_index=e.frame_index"
            f" WHERE {' AND '.join(where)} ORDER BY e.frame_index",
            params,
        )
        if not rows:
            return None
        n_c = len(EVIDENCE_COLUMNS)
        vals = np.array(
            [[np.nan if v is None else v for v in r[2 : 2 + n_c]] for r in rows], np.float64
        ).reshape(len(rows), n_c)
        ev = EvidenceSet(
            np.array([r[0] for r in rows], np.int64),
            np.array([r[1] for r in rows], np.int64),
            **{c: vals[:, k].copy() for k, c in enumerate(EVIDENCE_COLUMNS)},
        )
        prob = np.array([r[2 + n_c] for r in rows], np.float64)
        return StoredEvidence(ev, prob, tuple(r[3 + n_c] for r in rows), rows[0][4 + n_c])

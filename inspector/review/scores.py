"""Per-frame scores of the review database (the ``frame_scores`` table).

``frame_scores`` holds, per (recording, model, frame), the 3D tip error and the prediction:
the 3D tip in cam0 and (schema version 2) the detection score, the box of each camera in the
recording's pixels and the predicted orientation, so the review page can draw the prediction
without running the model again; scoring is resumable because the frames a model has scored are
known (:meth:`ScoreTable.scored_frames`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

from .connection import StoreConnection
from .records import ScoreDetail


class ScoreTable:
    """The ``frame_scores`` table of one connection."""

    def __init__(self, conn: StoreConnection) -> None:
        self.conn = conn

    def scored_frames(self, recording_id: int, model_id: int) -> set[int]:
        rows = self.conn.read(
            "SELECT frame_index FROM frame_scores WHERE recording_id=? AND model_id=?",
            (recording_id, model_id),
        )
        return {r[0] for r in rows}

    def put_scores(
        self,
        recording_id: int,
        model_id: int,
        rows: Iterable[tuple],
    ) -> None:
        """Store one batch of rows ``(frame_index, err_mm, pred_tip_cam0_xyz, [detail])``.

        ``pred_tip_cam0_xyz``: metres in cam0, or None (no detection). ``detail``: an optional
        :class:`ScoreDetail` (score, box per camera in the recording's pixels, orientation);
        rows without one store NULLs there.
        """
        data = []
        for row in rows:
            i, err, xyz = row[0], row[1], row[2]
            detail = row[3] if len(row) > 3 and row[3] is not None else ScoreDetail()
            x = y = z = None
            if xyz is not None:
                x, y, z = (float(v) for v in xyz)
            boxes = list(detail.box_xyxy) + [None] * (2 - len(detail.box_xyxy))
            box_cols: list[float | None] = []
            for b in boxes[:2]:
                box_cols.extend([None] * 4 if b is None else _finite4(b))
            q_cols = (
                [None] * 4 if detail.q_cam0_tip_wxyz is None else _finite4(detail.q_cam0_tip_wxyz)
            )
            score = None if detail.score is None else float(detail.score)
            data.append(
                (
                    recording_id,
                    model_id,
                    int(i),
                    None if err is None else float(err),
                    x,
                    y,
                    z,
                    score,
                    *box_cols,
                    *q_cols,
                )
            )
        with self.conn.write() as db:
            db.executemany(
                "INSERT OR REPLACE INTO frame_scores (recording_id, model_id, frame_index, err_mm,"
                " pred_x, pred_y, pred_z, score, box0_x0, box0_y0, box0_x1, box0_y1, box1_x0,"
                " box1_y0, box1_x1, box1_y1, q_w, q_x, q_y, q_z)"
                " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                data,
            )

    def score_detail(
        self, recording_id: int, model_id: int, frame_index: int
    ) -> ScoreDetail | None:
        """The stored :class:`ScoreDetail` of one scored frame (None: that frame is not scored)."""
        rows = self.conn.read(
            "SELECT score, box0_x0, box0_y0, box0_x1, box0_y1, box1_x0, box1_y0, box1_x1,"
            " box1_y1, q_w, q_x, q_y, q_z FROM frame_scores WHERE recording_id=? AND model_id=?"
            " AND frame_index=?",
            (recording_id, model_id, frame_index),
        )
        if not rows:
            return None
        r = rows[0]

        def four(vals: tuple) -> tuple[float, float, float, float] | None:
            if any(v is None for v in vals):
                return None
            a, b, c, d = (float(v) for v in vals)
            return a, b, c, d

        return ScoreDetail(
            score=r[0], box_xyxy=(four(r[1:5]), four(r[5:9])), q_cam0_tip_wxyz=four(r[9:13])
        )

    def scores(
        self, recording_id: int, model_id: int, frame_start: int = 0, frame_end: int = 2**62
    ) -> list[tuple[int, float | None, tuple[float, float, float] | None]]:
        rows = self.conn.read(
            "SELECT frame_index, err_mm, pred_x, pred_y, pred_z FROM frame_scores WHERE"
            " recording_id=? AND model_id=? AND frame_index BETWEEN ? AND ? ORDER BY frame_index",
            (recording_id, model_id, frame_start, frame_end),
        )
        return [(r[0], r[1], None if r[2] is None else (r[2], r[3], r[4])) for r in rows]


def _finite4(v: Sequence[float]) -> list[float | None]:
    """Four floats, or four NULLs when any is missing or not finite (a partial box is no box)."""
    vals = [float(x) for x in v]
    if len(vals) != 4 or not all(math.isfinite(x) for x in vals):
        return [None] * 4
    return [*vals]

"""The label-error probability of a scored recording as a Rerun time series (``view --db``).

Takes arrays (the review database is read by the command, never here) and sends them as
``rr.Scalars`` columns on the view's ``frame`` and ``time`` timelines under
:data:`LABEL_ERROR_PATH`, beside the errors of ``metrics/``, with the queue's threshold.
"""

from __future__ import annotations

import numpy as np
import rerun as rr
from numpy.typing import ArrayLike

__all__ = ["LABEL_ERROR_PATH", "log_label_error"]

#: Entity path of the series (``probability`` and ``queue_threshold`` under it).
LABEL_ERROR_PATH = "metrics/label_error"


def log_label_error(
    rec: rr.RecordingStream,
    frame_index: ArrayLike,
    timestamps_ns: ArrayLike,
    probability: ArrayLike,
    *,
    t0_ns: int,
    threshold: float | None = None,
) -> int:
    """Send the per-frame probability (and the threshold) as scalar columns.

    Args:
        rec: the view's recording stream (never the global one).
        frame_index: (N,) int64 kept frames; timestamps_ns: (N,) int64 their camera-clock times.
        probability: (N,) float64 label-error probability in [0, 1].
        t0_ns: the view's time origin (its first frame's timestamp), as the other series.
        threshold: the queue's ``min_probability``, drawn as a flat line; None: not drawn.

    Returns:
        Number of frames sent.
    """
    f = np.asarray(frame_index, np.int64)
    t = np.asarray(timestamps_ns, np.int64) - int(t0_ns)
    p = np.asarray(probability, np.float64)
    keep = np.isfinite(p)
    f, t, p = f[keep], t[keep], p[keep]
    if not len(f):
        return 0
    indexes = [
        rr.TimeColumn("frame", sequence=f),
        rr.TimeColumn("time", duration=t.astype("timedelta64[ns]")),
    ]
    rec.send_columns(
        f"{LABEL_ERROR_PATH}/probability", indexes=indexes, columns=rr.Scalars.columns(scalars=p)
    )
    if threshold is not None:
        rec.send_columns(
            f"{LABEL_ERROR_PATH}/queue_threshold",
            indexes=indexes,
            columns=rr.Scalars.columns(scalars=np.full(len(f), float(threshold))),
        )
    return int(len(f))

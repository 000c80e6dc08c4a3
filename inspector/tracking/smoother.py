"""Offline smoothing: Rauch-Tung-Striebel on the error state, backwards over each segment.

For step ``k`` of a segment (``FilterStep``: prior, transition ``Phi`` into it, posterior)::

    C_k   = P_k|k Phi_{k+1}^T P_{k+1|k}^-1
    x_k^s = x_k|k ⊞ C_k (x_{k+1}^s ⊟ x_{k+1|k})
    P_k^s = P_k|k + C_k (P_{k+1}^s - P_{k+1|k}) C_k^T

with ``⊞`` / ``⊟`` the manifold operations of ``state`` (the rotation error on the left, in
cam0). A segment is the stretch between two (re)starts: the filter's chain of transitions is
broken at a restart, so each segment is smoothed on its own. The statuses and associations stay
those of the causal run; only the poses and covariances change.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .result import TrackEstimate, TrackResult
from .rts import rts_segment
from .state import SL_P, SL_THETA, NominalState
from .tracker import TrackRun

__all__ = ["smooth"]

FloatArray = NDArray[np.float64]


def smooth(run: TrackRun) -> TrackResult:
    """The smoothed version of a causal run: same frames and statuses, RTS poses."""
    by_time: dict[int, tuple[NominalState, FloatArray]] = {}
    for seg in run.segments:
        for t_ns, x, P in rts_segment(seg):
            by_time[t_ns] = (x, P)  # a restart's first step belongs to the new segment
    known = run.orientation_known
    out: list[TrackEstimate] = []
    for e in run.result.estimates:
        got = by_time.get(e.t_ns) if e.has_pose else None
        if got is None:
            out.append(e)
            continue
        x, P = got
        out.append(
            TrackEstimate(
                frame_index=e.frame_index,
                t_ns=e.t_ns,
                status=e.status,
                motion=e.motion,
                tip_cam0=x.p.copy(),
                R_cam0_tip=x.R.copy() if known else None,
                tip_cov_cam0=P[SL_P, SL_P].copy(),
                rot_cov_cam0=P[SL_THETA, SL_THETA].copy() if known else None,
                detection_index=e.detection_index,
                d2=e.d2,
                score=e.score,
                since_update_s=e.since_update_s,
            )
        )
    r = run.result
    return TrackResult(
        mode="smoothed",
        motion_model=r.motion_model,
        estimates=out,
        latency_s=r.latency_s,
        notes=r.notes,
    )

"""Rauch-Tung-Striebel smoothing of one segment of an error-state filter's history.

For step ``k`` (``FilterStep``: prior, transition ``Phi`` into it, posterior)::

    C_k   = P_k|k Phi_{k+1}^T P_{k+1|k}^-1
    x_k^s = x_k|k ⊞ C_k (x_{k+1}^s ⊟ x_{k+1|k})
    P_k^s = P_k|k + C_k (P_{k+1}^s - P_{k+1|k}) C_k^T

with ``⊞`` / ``⊟`` the manifold operations of ``state`` (the rotation error on the left, in cam0).
Used by ``smoother`` (the offline track) and by the tracker's start (``tracker``: the estimate of
the state at a track's first frame given its first second).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from .filter import FilterStep
from .state import NominalState

__all__ = ["rts_segment"]

FloatArray = NDArray[np.float64]


def rts_segment(steps: Sequence[FilterStep]) -> list[tuple[int, NominalState, FloatArray]]:
    """Smoothed (t_ns, state, (21, 21) covariance) of every step of one segment."""
    n = len(steps)
    if n == 0:
        return []
    xs: list[NominalState] = [steps[-1].x_post] * n
    Ps: list[FloatArray] = [steps[-1].P_post] * n
    for k in range(n - 2, -1, -1):
        cur, nxt = steps[k], steps[k + 1]
        assert nxt.Phi is not None
        C = np.linalg.solve(nxt.P_prior, nxt.Phi @ cur.P_post).T  # P_post Phi^T P_prior^-1
        dx = C @ xs[k + 1].minus(nxt.x_prior)
        xs[k] = cur.x_post.inject(dx)
        P = cur.P_post + C @ (Ps[k + 1] - nxt.P_prior) @ C.T
        Ps[k] = 0.5 * (P + P.T)
    return [(steps[k].t_ns, xs[k], Ps[k]) for k in range(n)]

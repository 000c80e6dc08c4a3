"""Queue items from label-error probabilities: stretches of frames at or above the threshold.

Consecutive kept frames whose probability reaches ``min_probability`` form one item (split at
``max_stretch`` frames so one stays reviewable). An item's priority is its largest probability,
so the queue shows the likeliest errors first; its rules are the evidence sources that pushed
some frame of it up by at least :data:`FIRED_LOG_ODDS` (the biggest one is the primary rule).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .calibration import COVARIATES
from .rules import Stretch

__all__ = ["FIRED_LOG_ODDS", "probability_stretches"]

#: A source "fired" on a frame when its term adds at least this much to the log-odds.
FIRED_LOG_ODDS = 1.0


def probability_stretches(
    frame_index: ArrayLike,
    timestamps_ns: ArrayLike,
    probability: ArrayLike,
    contributions: Mapping[str, NDArray[np.float64]],
    *,
    min_probability: float,
    err_mm: ArrayLike | None = None,
    join_gap: int = 1,
    max_stretch: int = 150,
    exclude: ArrayLike | None = None,
) -> list[Stretch]:
    """Items of the frames whose label-error probability is at least ``min_probability``.

    Args:
        frame_index, timestamps_ns: (N,) int64 kept frames, increasing, and their times.
        probability: (N,) float64 in [0, 1].
        contributions: source -> (N,) float64 its term of the log-odds.
        err_mm: (N,) float64 3D tip error against the model (the item's maximum is shown).
        exclude: (N,) bool frames never queued (a reviewer decided them already).
    """
    fi = np.asarray(frame_index, np.int64)
    ts = np.asarray(timestamps_ns, np.int64)
    p = np.asarray(probability, np.float64)
    flagged = np.nan_to_num(p, nan=0.0) >= float(min_probability)
    if exclude is not None:
        flagged &= ~np.asarray(exclude, bool)
    idx = np.flatnonzero(flagged)
    out: list[Stretch] = []
    if idx.size == 0:
        return out
    err = None if err_mm is None else np.asarray(err_mm, np.float64)
    names = [k for k in contributions if k not in COVARIATES]
    terms = np.stack([np.asarray(contributions[k], np.float64) for k in names]) if names else None
    breaks = np.flatnonzero(np.diff(fi[idx]) > join_gap) + 1
    for run in np.split(idx, breaks):
        step = max_stretch if max_stretch > 0 else len(run)
        for start in range(0, len(run), step):
            chunk = run[start : start + step]
            lo, hi = chunk[0], chunk[-1]
            rules: list[str] = []
            primary = "label_error"
            if terms is not None:
                peak = terms[:, chunk].max(axis=1)
                rules = [names[k] for k in range(len(names)) if peak[k] >= FIRED_LOG_ODDS]
                if peak.max() > 0:
                    primary = names[int(np.argmax(peak))]
            if fi[hi] > fi[lo]:
                rules.append("stretch")
            e = None
            if err is not None and np.isfinite(err[lo : hi + 1]).any():
                e = float(np.nanmax(err[lo : hi + 1]))
            out.append(
                Stretch(
                    frame_start=int(fi[lo]),
                    frame_end=int(fi[hi]),
                    ts_start_ns=int(ts[lo]),
                    ts_end_ns=int(ts[hi]),
                    rules=tuple(sorted(set(rules))),
                    primary_rule=primary,
                    error_mm=e,
                    priority=float(np.max(p[chunk])),
                    num_flagged=len(chunk),
                )
            )
    return out

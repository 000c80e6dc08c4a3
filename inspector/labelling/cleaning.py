"""Cleaning rules of the paper's §3.2, as a reason per frame (frames are flagged, never deleted).

Rules, in the order they are reported:

- ``out_of_range``: the tip is farther than ``max_range_m`` (1 m) from cam0 (Euclidean distance
  of the labelled tip position).
- ``vicon_lost``: there is no Vicon pose of the headset or of the controller at the frame's time
  (mapped to the Vicon clock): the frame falls in a gap of that subject's samples longer than
  ``max_gap_ns`` (no bracketing samples to interpolate between), or ``/vicon/status`` says the
  subject is not tracked then.
- ``reinit``: the ``reinit_frames`` (20) camera frames after tracking of either subject resumes
  from a loss; Vicon takes about 0.6 s to re-initialise and its poses meanwhile are wrong. A loss
  counts even when it fell between two camera frames.
- ``not_visible`` (``NOT_VISIBLE``, not a paper rule; ``inspector import-hot3d`` only): the
  dataset annotates the object as not visible in cam0 (``flag_frames``). ``REASONS`` holds the
  paper's three, ``LABEL_REASONS`` all four.

A frame may carry several reasons; it is kept when it carries none.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "LABEL_REASONS",
    "MAX_RANGE_M",
    "NOT_VISIBLE",
    "REASONS",
    "REINIT_FRAMES",
    "Cleaning",
    "TrackingTimeline",
    "clean_frames",
    "flag_frames",
    "tracking_timeline",
]

#: Reasons in report order.
REASONS: tuple[str, ...] = ("out_of_range", "vicon_lost", "reinit")
#: The reason ``inspector import-hot3d`` adds (not a paper rule): the object is not visible in cam0.
NOT_VISIBLE = "not_visible"
#: Every reason a ``/labels`` record may carry, in report order.
LABEL_REASONS: tuple[str, ...] = (*REASONS, NOT_VISIBLE)
MAX_RANGE_M = 1.0
REINIT_FRAMES = 20

IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


@dataclass
class TrackingTimeline:
    """When one Vicon subject is tracked (Vicon clock).

    Attributes:
        sample_ns: (N,) int64 sample times of the subject's pose stream, ascending.
        max_gap_ns: the longest interval between samples that still counts as tracked.
        status_ns: (K,) int64 times of ``/vicon/status`` events for the subject.
        status_tracked: (K,) bool tracked flag of those events.
    """

    sample_ns: IntArray
    max_gap_ns: int
    status_ns: IntArray
    status_tracked: BoolArray

    def tracked_at(self, query_ns: IntArray) -> BoolArray:
        """(M,) bool: a pose can be interpolated at each (Vicon-clock) query time."""
        t = self.sample_ns
        q = np.asarray(query_ns, dtype=np.int64)
        if t.size == 0:
            return np.zeros(q.shape, dtype=bool)
        j = np.searchsorted(t, q, side="left")
        on = (j < t.size) & (t[np.minimum(j, t.size - 1)] == q)
        jj = np.clip(j, 1, max(t.size - 1, 1))
        inside = (q >= t[0]) & (q <= t[-1])
        if t.size > 1:
            inside &= (t[jj] - t[jj - 1]) <= self.max_gap_ns
        ok = inside | on
        if self.status_ns.size:
            k = np.searchsorted(self.status_ns, q, side="right") - 1
            status = np.where(k >= 0, self.status_tracked[np.maximum(k, 0)], True)
            ok &= status
        return ok

    def resume_times(self) -> IntArray:
        """(R,) int64 Vicon-clock times at which tracking resumes after a loss, ascending.

        A loss is a gap between samples longer than ``max_gap_ns`` (tracking resumes at the
        sample after it) or a status ``tracked: false`` event (it resumes at the next
        ``tracked: true`` event, or the first sample after it, whichever is later).
        """
        t = self.sample_ns
        out: list[int] = []
        if t.size > 1:
            gaps = np.nonzero(np.diff(t) > self.max_gap_ns)[0]
            out.extend(int(t[i + 1]) for i in gaps)
        for i in np.nonzero(~self.status_tracked)[0]:
            later = np.nonzero(self.status_tracked[i + 1 :])[0]
            if later.size == 0:
                continue
            back = int(self.status_ns[i + 1 + later[0]])
            k = np.searchsorted(t, back, side="left")
            if k < t.size:
                out.append(max(back, int(t[k])))
        return np.unique(np.asarray(out, dtype=np.int64))


def tracking_timeline(
    sample_ns: IntArray,
    *,
    status_ns: IntArray | None = None,
    status_tracked: BoolArray | None = None,
    max_gap_factor: float = 2.5,
) -> TrackingTimeline:
    """A subject's timeline, with ``max_gap_ns`` = ``max_gap_factor`` × the median sample period."""
    t = np.asarray(sample_ns, dtype=np.int64)
    period = float(np.median(np.diff(t))) if t.size > 1 else 2e6
    return TrackingTimeline(
        sample_ns=t,
        max_gap_ns=int(max_gap_factor * period),
        status_ns=np.zeros(0, np.int64) if status_ns is None else np.asarray(status_ns, np.int64),
        status_tracked=(
            np.zeros(0, bool) if status_tracked is None else np.asarray(status_tracked, bool)
        ),
    )


@dataclass
class Cleaning:
    """Outcome of ``clean_frames`` for N frames.

    Attributes:
        reasons: N lists of reason strings (empty when kept), in ``REASONS`` order.
        kept: (N,) bool.
        masks: reason -> (N,) bool, frames carrying that reason.
    """

    reasons: list[list[str]]
    kept: BoolArray
    masks: dict[str, BoolArray]

    def counts(self) -> dict[str, int]:
        """Frames per reason plus ``kept``, ``dropped`` and ``total``."""
        out = {r: int(m.sum()) for r, m in self.masks.items()}
        out["kept"] = int(self.kept.sum())
        out["dropped"] = int((~self.kept).sum())
        out["total"] = int(self.kept.size)
        return out


def clean_frames(
    frame_vicon_ns: IntArray,
    tip_distance_m: NDArray[np.float64],
    timelines: list[TrackingTimeline],
    *,
    max_range_m: float = MAX_RANGE_M,
    reinit_frames: int = REINIT_FRAMES,
) -> Cleaning:
    """Applies the three rules to N frames.

    Args:
        frame_vicon_ns: (N,) int64 frame times mapped to the Vicon clock, ascending.
        tip_distance_m: (N,) float64 distance of the labelled tip from cam0, metres (NaN where
            no pose could be computed).
        timelines: the tracking timelines of the headset and the controller.
        max_range_m: rule 1 threshold, metres.
        reinit_frames: frames dropped after each resume.
    """
    q = np.asarray(frame_vicon_ns, dtype=np.int64)
    n = q.size
    lost = np.zeros(n, dtype=bool)
    reinit = np.zeros(n, dtype=bool)
    for tl in timelines:
        lost |= ~tl.tracked_at(q)
        for r in tl.resume_times():
            first = int(np.searchsorted(q, r, side="left"))
            reinit[first : first + reinit_frames] = True
    d = np.asarray(tip_distance_m, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        far = (d > max_range_m) & ~lost
    masks = {"out_of_range": far, "vicon_lost": lost, "reinit": reinit}
    reasons = [[r for r in REASONS if masks[r][i]] for i in range(n)]
    kept = ~(far | lost | reinit)
    return Cleaning(reasons=reasons, kept=kept, masks=masks)


def flag_frames(cleaning: Cleaning, reason: str, mask: BoolArray) -> Cleaning:
    """``cleaning`` with ``reason`` (one of ``LABEL_REASONS``) added to the frames where ``mask``.

    The frames stay (flagged, never deleted); they are no longer kept.
    """
    if reason not in LABEL_REASONS:
        raise ValueError(f"reason {reason!r}: expected one of {LABEL_REASONS}")
    m = np.asarray(mask, dtype=bool)
    masks = {**cleaning.masks, reason: m}
    reasons = [[r for r in LABEL_REASONS if r in masks and masks[r][i]] for i in range(m.size)]
    return Cleaning(reasons=reasons, kept=cleaning.kept & ~m, masks=masks)

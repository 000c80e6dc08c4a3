"""Queue rules: which frames a curator should look at, and why. Pure functions on arrays.

Each rule returns a per-frame *severity* (float64, NaN where the rule cannot be evaluated): the
measured value divided by the rule's threshold, so severity > 1 means "fired". :func:`group` turns
the frames where any rule fired into items (stretches of consecutive frames on which the same label
rules fired) with the names of the rules that fired, the largest 3D error and a priority.

Rules:

- ``tip_error`` (the paper's rule 3, §3.2): the **3D error** ``|tip_gt - tip_pred|`` (the
  distance between the labelled and the predicted tip in cam0; "3D error (mean / median / p95
  distance)" in the model's tables) over ``threshold_mm`` (default 30 mm). A prediction whose
  tip fails the lifting rule (``inspector.geometry.lift``) is no prediction here (NaN).
- ``label_jump``: the labelled tip moves in a way no hand can. Tested in the Vicon (world)
  frame, so head motion does not count: speed over :data:`HUMAN_LIMITS` ``speed_m_s`` (5 m/s),
  acceleration over ``accel_m_s2`` (40 m/s², about 4 g) or angular speed over
  ``angular_rad_s`` (25 rad/s, about 1400 °/s). These are above the peaks reported for fast
  human arm and wrist motion while holding a controller (hand speeds of 2-4 m/s and
  accelerations of 10-30 m/s² in rapid reaching and swinging, wrist rotation up to about
  1000 °/s), so a genuine swing does not fire, while a Vicon re-initialisation that teleports the
  label by 5 cm or more within one 33 ms frame does (a 5 cm step gives 45 m/s² on each side of
  it). Smaller teleports are left to the tip-error rule. A glitch that holds the label off the
  track jumps only at its ends: the frames between a jump away and a jump back (within
  30 frames, ending near where it left) are flagged too. Only pairs of frames at most
  ``max_dt_s`` apart are compared.
- ``stereo_disagreement``: the two cameras' 2D tip labels, triangulated with the rig, land more
  than ``stereo_threshold_mm`` (default 10 mm) from the 3D label (a label that is not consistent
  with both views: wrong calibration, clock error, hand-edited label).

A stretch longer than one frame additionally carries the tag ``stretch``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

RULES = ("tip_error", "label_jump", "stereo_disagreement")


@dataclass(frozen=True)
class HumanLimits:
    """Motion no hand holding a controller makes (see the module docstring for the sources)."""

    speed_m_s: float = 5.0
    accel_m_s2: float = 40.0
    angular_rad_s: float = 25.0
    max_dt_s: float = 0.1


HUMAN_LIMITS = HumanLimits()


@dataclass(frozen=True)
class RuleConfig:
    threshold_mm: float = 30.0
    stereo_threshold_mm: float = 10.0
    limits: HumanLimits = field(default_factory=HumanLimits)
    #: Flagged frames at most this many frame indices apart join one stretch (1: consecutive).
    join_gap: int = 1
    #: A stretch longer than this is split, so one item stays reviewable (~5 s at 30 Hz).
    max_stretch: int = 150


def tip_error_mm(tip_gt_m: ArrayLike, tip_pred_m: ArrayLike) -> NDArray[np.float64]:
    """3D tip error: ``tip_gt_m``, ``tip_pred_m`` (N, 3) metres in cam0 -> (N,) mm (NaN: none)."""
    a = np.asarray(tip_gt_m, dtype=np.float64).reshape(-1, 3)
    b = np.asarray(tip_pred_m, dtype=np.float64).reshape(-1, 3)
    return np.linalg.norm(a - b, axis=1) * 1000.0


def tip_error_severity(err_mm: ArrayLike, *, threshold_mm: float = 30.0) -> NDArray[np.float64]:
    """(N,) severity of the paper's rule: error / threshold (fires above 1)."""
    if threshold_mm <= 0:
        raise ValueError("threshold_mm must be positive")
    return np.asarray(err_mm, dtype=np.float64) / float(threshold_mm)


def label_jump_severity(
    timestamps_ns: ArrayLike,
    T_vicon_tip: ArrayLike,
    *,
    limits: HumanLimits = HUMAN_LIMITS,
    max_excursion: int = 30,
) -> NDArray[np.float64]:
    """(N,) severity of impossible label motion, the worst of speed, acceleration, angular speed.

    Frames between a jump away and a jump back at most ``max_excursion`` frames later (a label
    held off the track by a glitch) are flagged too (0 disables).

    Args:
        timestamps_ns: (N,) int64, increasing, camera clock.
        T_vicon_tip: (N, 4, 4) float64, labelled tip pose in the Vicon frame; NaN rows are gaps.

    Returns:
        (N,) float64: ``max(speed / speed_m_s, accel / accel_m_s2, omega / angular_rad_s)``; a
        jump between frames i and i+1 is charged to both, an acceleration to the middle frame.
        NaN where no neighbour is close enough in time.
    """
    t = np.asarray(timestamps_ns, dtype=np.int64)
    T = np.asarray(T_vicon_tip, dtype=np.float64).reshape(-1, 4, 4)
    n = len(t)
    out = np.full(n, np.nan)
    if n < 2:
        return out
    p = T[:, :3, 3]
    dt = np.diff(t).astype(np.float64) * 1e-9
    ok = (dt > 0) & (dt <= limits.max_dt_s)
    ok &= np.isfinite(p[1:]).all(1) & np.isfinite(p[:-1]).all(1)
    v = np.full((n - 1, 3), np.nan)
    v[ok] = (p[1:][ok] - p[:-1][ok]) / dt[ok, None]
    speed = np.linalg.norm(v, axis=1) / limits.speed_m_s
    # Relative rotation angle between consecutive frames.
    R0, R1 = T[:-1, :3, :3], T[1:, :3, :3]
    tr = np.einsum("nij,nij->n", R0, R1)  # trace(R0^T R1)
    ang = np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0))
    omega = np.where(ok, ang / np.where(ok, dt, 1.0), np.nan) / limits.angular_rad_s
    pair = np.fmax(speed, omega)
    out[:-1] = np.fmax(out[:-1], pair)
    out[1:] = np.fmax(out[1:], pair)
    if n >= 3:
        dtm = 0.5 * (dt[1:] + dt[:-1])
        acc = np.linalg.norm(v[1:] - v[:-1], axis=1) / dtm / limits.accel_m_s2
        out[1:-1] = np.fmax(out[1:-1], acc)
    if max_excursion > 0:
        _fill_excursions(out, p, max_excursion)
    return out


def _fill_excursions(sev: NDArray[np.float64], p: NDArray[np.float64], max_len: int) -> None:
    """Flag the frames between a jump away and a jump back (in place).

    A glitch that holds the label off the track for several frames only jumps at its two ends;
    when two clusters of fired frames are at most ``max_len`` frames apart and the jump across the
    second undoes the jump across the first (their sum under half the first), every frame between
    them gets the smaller of the two clusters' severities.
    """
    fired = np.nan_to_num(sev, nan=0.0) > 1.0
    idx = np.flatnonzero(fired)
    if idx.size < 2:
        return
    clusters = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
    n = len(p)
    for a, b in zip(clusters[:-1], clusters[1:], strict=True):
        gap = b[0] - a[-1] - 1
        if gap < 1 or gap > max_len or a[0] == 0 or b[-1] == n - 1:
            continue
        # Displacements across each cluster, less what the hand's own motion (the velocity just
        # outside the excursion) explains over the same frames.
        v_in = p[a[0] - 1] - p[a[0] - 2] if a[0] >= 2 else np.zeros(3)
        v_out = p[b[-1] + 2] - p[b[-1] + 1] if b[-1] + 2 < n else np.zeros(3)
        away = p[a[-1]] - p[a[0] - 1] - v_in * (a[-1] - a[0] + 1)
        back = p[b[-1] + 1] - p[b[0] - 1] - v_out * (b[-1] - b[0] + 2)
        jump = np.linalg.norm(away)
        if np.isfinite(jump) and np.linalg.norm(away + back) < 0.5 * jump:
            level = min(np.nanmax(sev[a]), np.nanmax(sev[b]))
            sev[a[-1] + 1 : b[0]] = np.fmax(sev[a[-1] + 1 : b[0]], level)


def stereo_severity(
    tip_label_m: ArrayLike,
    tip_triangulated_m: ArrayLike,
    *,
    threshold_mm: float = 10.0,
) -> NDArray[np.float64]:
    """(N,) distance between the 3D label and the triangulated 2D labels over the threshold.

    Args:
        tip_label_m: (N, 3) metres in cam0, the 3D label.
        tip_triangulated_m: (N, 3) metres in cam0, ``rig.triangulate(uv0, uv1)`` of the two
            cameras' 2D tip labels; NaN rows where the tip is not in both images.
    """
    d = np.linalg.norm(
        np.asarray(tip_label_m, dtype=np.float64).reshape(-1, 3)
        - np.asarray(tip_triangulated_m, dtype=np.float64).reshape(-1, 3),
        axis=1,
    )
    return d * 1000.0 / float(threshold_mm)


@dataclass(frozen=True)
class Stretch:
    """One queue item: frames ``frame_start`` .. ``frame_end`` (inclusive) of one sequence."""

    frame_start: int
    frame_end: int
    ts_start_ns: int
    ts_end_ns: int
    rules: tuple[str, ...]
    primary_rule: str
    error_mm: float | None
    priority: float
    num_flagged: int

    def as_dict(self) -> dict:
        return {
            "frame_start": self.frame_start,
            "frame_end": self.frame_end,
            "ts_start_ns": self.ts_start_ns,
            "ts_end_ns": self.ts_end_ns,
            "rules": list(self.rules),
            "primary_rule": self.primary_rule,
            "error_mm": self.error_mm,
            "priority": self.priority,
        }


def group(
    frame_index: ArrayLike,
    timestamps_ns: ArrayLike,
    severities: Mapping[str, ArrayLike],
    *,
    err_mm: ArrayLike | None = None,
    join_gap: int = 1,
    max_stretch: int = 150,
    exclude: ArrayLike | None = None,
) -> list[Stretch]:
    """Group the frames where any rule fired into stretches of consecutive frames.

    A stretch holds consecutive flagged frames on which the same label rules (every rule but
    ``tip_error``) fired; where one starts or stops firing a new stretch begins, so a label
    glitch inside a longer stretch of model disagreement is an item of its own and one verdict
    fits every frame of an item.

    Args:
        frame_index: (N,) int, increasing frame indices (kept frames only).
        timestamps_ns: (N,) int64.
        severities: rule name -> (N,) float64 severity (fired where > 1; NaN never fires).
        err_mm: (N,) float64 3D tip error, reported per item as its maximum.
        join_gap: flagged frames whose indices differ by at most this join one stretch.
        max_stretch: longest stretch in frames; longer ones are split.
        exclude: (N,) bool, frames never flagged (already decided by a reviewer).

    Returns:
        Stretches in frame order. ``priority`` is the item's largest severity, raised by a quarter
        for every further rule that fired on it, so frames several rules agree on come first.
    """
    fi = np.asarray(frame_index, dtype=np.int64)
    ts = np.asarray(timestamps_ns, dtype=np.int64)
    n = len(fi)
    names = [k for k in severities]
    sev = (
        np.stack([np.asarray(severities[k], dtype=np.float64) for k in names])
        if names
        else (np.zeros((0, n)))
    )
    if sev.shape[1:] != (n,):
        raise ValueError("every severity array must have one value per frame")
    fired = np.nan_to_num(sev, nan=0.0) > 1.0
    flagged = fired.any(axis=0) if names else np.zeros(n, bool)
    if exclude is not None:
        flagged &= ~np.asarray(exclude, dtype=bool)
    err = None if err_mm is None else np.asarray(err_mm, dtype=np.float64)
    idx = np.flatnonzero(flagged)
    out: list[Stretch] = []
    if idx.size == 0:
        return out
    # A new item starts at a gap, and where a label rule (any but tip_error) starts or stops
    # firing: a glitch inside a long stretch of model disagreement becomes its own item, so one
    # verdict fits all its frames.
    label_rules = [k for k, name in enumerate(names) if name != "tip_error"]
    signature = fired[label_rules][:, idx].T if names else np.zeros((idx.size, 0), bool)
    changed = (signature[1:] != signature[:-1]).any(axis=1)
    breaks = np.flatnonzero((np.diff(fi[idx]) > join_gap) | changed) + 1
    for run in np.split(idx, breaks):
        for start in range(0, len(run), max_stretch if max_stretch > 0 else len(run)):
            chunk = run[start : start + max_stretch] if max_stretch > 0 else run
            lo, hi = chunk[0], chunk[-1]
            s = np.nan_to_num(sev[:, chunk], nan=0.0)
            fired_rules = [names[k] for k in range(len(names)) if (s[k] > 1.0).any()]
            peak = s.max(axis=1)
            primary = names[int(np.argmax(peak))]
            priority = float(peak.max()) * (1.0 + 0.25 * (len(fired_rules) - 1))
            rules = tuple(sorted(fired_rules + (["stretch"] if fi[hi] > fi[lo] else [])))
            e = None
            if err is not None:
                window = err[lo : hi + 1]
                if np.isfinite(window).any():
                    e = float(np.nanmax(window))
            out.append(
                Stretch(
                    frame_start=int(fi[lo]),
                    frame_end=int(fi[hi]),
                    ts_start_ns=int(ts[lo]),
                    ts_end_ns=int(ts[hi]),
                    rules=rules,
                    primary_rule=primary,
                    error_mm=e,
                    priority=priority,
                    num_flagged=len(chunk),
                )
            )
    return out


def evaluate(
    frame_index: ArrayLike,
    timestamps_ns: ArrayLike,
    *,
    tip_gt_m: ArrayLike,
    tip_pred_m: ArrayLike | None = None,
    T_vicon_tip: ArrayLike | None = None,
    tip_triangulated_m: ArrayLike | None = None,
    config: RuleConfig | None = None,
    exclude: ArrayLike | None = None,
) -> tuple[list[Stretch], dict[str, NDArray[np.float64]], NDArray[np.float64] | None]:
    """Run every rule whose inputs are given and group the result.

    Returns:
        (stretches, severities by rule, per-frame tip error in mm or None).
    """
    config = config or RuleConfig()
    sev: dict[str, NDArray[np.float64]] = {}
    err = None
    if tip_pred_m is not None:
        err = tip_error_mm(tip_gt_m, tip_pred_m)
        sev["tip_error"] = tip_error_severity(err, threshold_mm=config.threshold_mm)
    if T_vicon_tip is not None:
        sev["label_jump"] = label_jump_severity(timestamps_ns, T_vicon_tip, limits=config.limits)
    if tip_triangulated_m is not None:
        sev["stereo_disagreement"] = stereo_severity(
            tip_gt_m, tip_triangulated_m, threshold_mm=config.stereo_threshold_mm
        )
    stretches = group(
        frame_index,
        timestamps_ns,
        sev,
        err_mm=err,
        join_gap=config.join_gap,
        max_stretch=config.max_stretch,
        exclude=exclude,
    )
    return stretches, sev, err

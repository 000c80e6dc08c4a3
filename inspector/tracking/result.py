"""The tracker's output: one estimate per frame of the sequence.

Status of a frame (``TrackEstimate.status``), said per frame in the track file:

- ``waiting``: no track yet (no detection good enough to start one); no pose.
- ``initialised``: the track starts at this frame's detection.
- ``updated``: a detection passed the gate and was fused.
- ``gated``: the frame had detections, all rejected as outliers; the motion model bridges it.
- ``missed``: no usable detection; the motion model bridges it.
- ``reinit``: the track restarts from this frame's detection after ``reinit_after`` gated frames.
- ``lost``: nothing fused for longer than ``max_bridge_s``; no pose until a restart.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from inspector.recording.records import TRACK_STATUSES

__all__ = [
    "STATUSES",
    "STATUS_GATED",
    "STATUS_INITIALISED",
    "STATUS_LOST",
    "STATUS_MISSED",
    "STATUS_REINIT",
    "STATUS_UPDATED",
    "STATUS_WAITING",
    "TrackEstimate",
    "TrackResult",
]

FloatArray = NDArray[np.float64]

STATUS_WAITING = "waiting"
STATUS_INITIALISED = "initialised"
STATUS_UPDATED = "updated"
STATUS_GATED = "gated"
STATUS_MISSED = "missed"
STATUS_REINIT = "reinit"
STATUS_LOST = "lost"
#: The format's list (``inspector.recording.records``): the statuses above, in that order.
STATUSES = TRACK_STATUSES
#: Statuses whose frame carries a pose.
WITH_POSE = (STATUS_INITIALISED, STATUS_UPDATED, STATUS_GATED, STATUS_MISSED, STATUS_REINIT)


@dataclass(frozen=True, eq=False)
class TrackEstimate:
    """The track at one frame.

    Attributes:
        frame_index, t_ns: the frame.
        status: one of ``STATUSES`` (module docstring).
        motion: the model that carried the state to this frame (``imu`` or
            ``constant_velocity``).
        tip_cam0: (3,) float64 tip position in cam0, metres, or None (no pose).
        R_cam0_tip: (3, 3) float64 orientation, or None (no pose, or no orientation known:
            no IMU and a variant without orientation).
        tip_cov_cam0: (3, 3) float64 covariance of ``tip_cam0``, m², or None.
        rot_cov_cam0: (3, 3) float64 covariance of the orientation error ``dtheta`` (rad², in
            cam0: ``R = Exp(dtheta) R_hat``), or None.
        detection_index: the detection of the frame that was fused (or nearest, when gated), or
            None.
        d2: its squared Mahalanobis distance to the prediction, or None.
        score: the last fused detection's score, halved every ``score_half_life_s`` since.
        since_update_s: time since the last fused detection, seconds (None without a track).
    """

    frame_index: int
    t_ns: int
    status: str
    motion: str = ""
    tip_cam0: FloatArray | None = None
    R_cam0_tip: FloatArray | None = None
    tip_cov_cam0: FloatArray | None = None
    rot_cov_cam0: FloatArray | None = None
    detection_index: int | None = None
    d2: float | None = None
    score: float = 0.0
    since_update_s: float | None = None

    @property
    def has_pose(self) -> bool:
        return self.tip_cam0 is not None


@dataclass(frozen=True, eq=False)
class TrackResult:
    """A whole sequence tracked.

    Attributes:
        mode: ``causal`` (each frame from the past only) or ``smoothed`` (RTS, offline).
        motion_model: ``imu`` or ``constant_velocity`` (what drove the track overall).
        estimates: one per input frame, in frame order.
        latency_s: (N,) float64 processing time of each frame in the causal run, seconds.
        notes: what the user should know (fallbacks, missing streams), one sentence each.
    """

    mode: str
    motion_model: str
    estimates: Sequence[TrackEstimate]
    latency_s: FloatArray = field(default_factory=lambda: np.zeros(0))
    notes: tuple[str, ...] = ()

    def status_counts(self) -> dict[str, int]:
        """Frames per status."""
        out = {s: 0 for s in STATUSES}
        for e in self.estimates:
            out[e.status] = out.get(e.status, 0) + 1
        return out

    def positions(self) -> FloatArray:
        """(N, 3) float64 tip positions in cam0 (NaN rows without a pose)."""
        out = np.full((len(self.estimates), 3), np.nan)
        for k, e in enumerate(self.estimates):
            if e.tip_cam0 is not None:
                out[k] = e.tip_cam0
        return out

    def rotations(self) -> FloatArray:
        """(N, 3, 3) float64 orientations (NaN where unknown)."""
        out = np.full((len(self.estimates), 3, 3), np.nan)
        for k, e in enumerate(self.estimates):
            if e.R_cam0_tip is not None:
                out[k] = e.R_cam0_tip
        return out

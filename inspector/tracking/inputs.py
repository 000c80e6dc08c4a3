"""What the tracker consumes: per-frame detections and the two IMUs' samples, as arrays.

Everything is in the camera (headset) clock, int nanoseconds. ``inspector.tracking.streams``
builds these from open readers of a sequence and its prediction file; tests build them from
constructed trajectories.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from inspector.geometry.rig import StereoRig

__all__ = ["Candidate", "ImuSeries", "TrackInputs"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True, eq=False)
class ImuSeries:
    """The samples of one IMU.

    Attributes:
        t_ns: (N,) int64 sample times, strictly increasing, camera clock.
        gyro_rad_s: (N, 3) float64 angular rate of the body in its own frame, rad/s.
        accel_m_s2: (N, 3) float64 specific force (acceleration minus gravity) in the body frame,
            m/s².
        frame: the body frame (``tip`` for ``/imu/controller``, ``cam0`` for ``/imu/headset``).
    """

    t_ns: IntArray
    gyro_rad_s: FloatArray
    accel_m_s2: FloatArray
    frame: str

    def __post_init__(self) -> None:
        n = len(self.t_ns)
        if self.gyro_rad_s.shape != (n, 3) or self.accel_m_s2.shape != (n, 3):
            raise ValueError(
                f"IMU {self.frame}: expected (N, 3) gyro and accel for {n} times, got "
                f"{self.gyro_rad_s.shape} and {self.accel_m_s2.shape}"
            )
        if n > 1 and np.any(np.diff(self.t_ns) <= 0):
            raise ValueError(f"IMU {self.frame}: sample times must strictly increase")

    def __len__(self) -> int:
        return len(self.t_ns)

    @property
    def period_s(self) -> float:
        """Median sample period, seconds (NaN with fewer than two samples)."""
        if len(self.t_ns) < 2:
            return float("nan")
        return float(np.median(np.diff(self.t_ns))) * 1e-9

    def covers(self, t0_ns: int, t1_ns: int, max_gap_ns: int) -> bool:
        """There are samples around ``[t0_ns, t1_ns]`` with no gap longer than ``max_gap_ns``."""
        t = self.t_ns
        if len(t) < 2 or t[0] > t0_ns + max_gap_ns or t[-1] < t1_ns - max_gap_ns:
            return False
        lo = max(int(np.searchsorted(t, t0_ns, "right")) - 1, 0)
        hi = min(int(np.searchsorted(t, t1_ns, "left")) + 1, len(t))
        return bool(np.all(np.diff(t[lo:hi]) <= max_gap_ns))


@dataclass(frozen=True, eq=False)
class Candidate:
    """One detection of a frame, as a measurement of the tip.

    Attributes:
        index: its position in the frame's ``detections`` (best first).
        score: class probability.
        tip_cam0: (3,) float64 tip position in cam0, metres (the model's lifted tip).
        R_cam0_tip: (3, 3) float64 predicted orientation, or None (position-only variants).
        tip_uv0, tip_uv1: (2,) float64 the tip's pixel in cam0 / cam1 (the recording's images),
            or None where the variant predicts none.
        box_xyxy: (4,) float64 the detection's box in cam0 (x0, y0, x1, y1), pixels, or None.
    """

    index: int
    score: float
    tip_cam0: FloatArray
    R_cam0_tip: FloatArray | None = None
    tip_uv0: FloatArray | None = None
    tip_uv1: FloatArray | None = None
    box_xyxy: FloatArray | None = None


@dataclass(frozen=True, eq=False)
class TrackInputs:
    """A sequence as the tracker sees it.

    Attributes:
        frame_index: (N,) int64 frame indices of the sequence, in time order.
        t_ns: (N,) int64 their timestamps, camera clock.
        candidates: per frame, its detections as measurements (empty: no detection).
        imu_tip: the controller IMU (``/imu/controller``, tip frame), or None.
        imu_cam: the headset IMU (``/imu/headset``, cam0 frame), or None.
        rig: the stereo rig (pixels of the candidates' ``tip_uv``), or None: no stereo depth.
    """

    frame_index: IntArray
    t_ns: IntArray
    candidates: Sequence[Sequence[Candidate]]
    imu_tip: ImuSeries | None
    imu_cam: ImuSeries | None
    rig: StereoRig | None = None

    def __post_init__(self) -> None:
        n = len(self.t_ns)
        if len(self.frame_index) != n or len(self.candidates) != n:
            raise ValueError("frame_index, t_ns and candidates must have one entry per frame")
        if n > 1 and np.any(np.diff(self.t_ns) <= 0):
            raise ValueError("frame timestamps must strictly increase")

    def __len__(self) -> int:
        return len(self.t_ns)

    @property
    def has_imu(self) -> bool:
        """Both IMUs are present (the inertial motion model needs both)."""
        return (
            self.imu_tip is not None
            and self.imu_cam is not None
            and len(self.imu_tip) > 1
            and len(self.imu_cam) > 1
        )

    @property
    def predicts_orientation(self) -> bool:
        """Some detection carries an orientation (the variant predicts one)."""
        return any(c.R_cam0_tip is not None for cands in self.candidates for c in cands)

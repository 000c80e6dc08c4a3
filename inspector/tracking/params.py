"""The tracker's settings: noise models, gates, initialisation and bridging limits.

``TrackerParams`` is a frozen dataclass with ``from_json`` / ``to_json`` (it is written into
every track file's metadata, so a track can be reproduced). The defaults of the detection noise,
the persistent error, the box, the gate and the motion noise are the values chosen by
``bench/track.py --tune`` (coordinate descent on the causal mean 3D error) on validation users 19
and 20: captures with new seeds of two users the bundled detector trained on (every user but the
test users 15 and 16 took part in its training); the test users never took part in the choice.
The IMU noise values are a MEMS data sheet's order of magnitude, not tuned.

IMU noise: white-noise standard deviations per sample at the IMU's rate and bias random walks,
as an IMU's data sheet gives them; the tracker turns them into noise densities with the measured
sample period. Measurement noise of a detection is stated in the camera's ray frame: the two
directions across the line of sight (the image axes: an angle, ``lateral_rad``, so the same value
holds at any image resolution) and the line of sight itself (depth: ``depth_m`` plus
``depth_per_m`` times the range for the network's depth, ``stereo_per_m2`` times the range
squared for the triangulation of the detection's two pixels; see ``measurement``), because the
network's depth is much noisier than its pixels.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from inspector.errors import InputError

__all__ = ["TrackerParams"]


@dataclass(frozen=True)
class TrackerParams:
    """Everything the tracker can be told.

    Attributes:
        lateral_rad: detection noise across the line of sight (the part independent from frame
            to frame; ``corr_*`` is the persistent part), an angle seen from cam0, rad
            (1 sigma; about the pixel error divided by the focal length in pixels).
        depth_m: detection noise along the line of sight at zero range, metres (1 sigma).
        depth_per_m: growth of the depth noise with the range, metres per metre.
        stereo_per_m2: noise of the stereo depth (the detection's two tip pixels triangulated)
            per squared metre of range, 1/m; 0 leaves the stereo depth out.
        stereo_max_gap_m: the two pixels' rays must pass closer than this for a stereo depth.
        score_noise: a detection's sigmas are multiplied by ``1 + score_noise * (1 - score)``.
        corr_tau_s: time constant of the detector's persistent error (``state.e``), seconds;
            0 treats every detection's error as independent of the last.
        corr_lateral_rad: its stationary sigma across the line of sight, rad.
        corr_along_m: its stationary sigma along the line of sight, metres.
        orientation_rad: noise of a predicted orientation (variants that predict one), rad.
        box_rad: noise of each edge of the detected box relative to the tip pixel (``box``), an
            angle seen from cam0, rad (pixels: times the focal length); 0 leaves boxes out.
        box_gate_d2: gate of the box measurement (4 degrees of freedom; 18.47 is p = 0.999).
        box_every: fuse the box of every n-th fused detection (its errors persist from frame to
            frame, so the ones between add little; each costs a projection).
        min_score: detections below this class probability are not measurements.
        init_score: a track starts (or restarts) only from a detection at least this likely.
        gate_d2: squared Mahalanobis distance above which a detection is an outlier (gated);
            the chi-square quantile with 3 degrees of freedom (16.27 is p = 0.999).
        reinit_after: consecutive gated frames after which the track restarts from the
            detections (the filter has lost them, e.g. after a long occlusion).
        max_bridge_s: longest time without an accepted detection that the motion model bridges;
            beyond it the track is ``lost`` and gives no pose until it restarts.
        gyro_noise: gyroscope white noise per sample, rad/s (both IMUs).
        accel_noise: accelerometer white noise per sample, m/s² (both IMUs).
        gyro_bias_walk: gyroscope bias random walk, rad/s per sqrt(s).
        accel_bias_walk: accelerometer bias random walk, m/s² per sqrt(s).
        gyro_bias0: prior sigma of a gyroscope bias, rad/s.
        accel_bias0: prior sigma of an accelerometer bias, m/s².
        motion_accel: extra white acceleration of the relative motion, m/s² per sqrt(Hz):
            what the inertial model leaves out (lever arms, timing, integration error).
        motion_gyro: extra white angular rate of the relative rotation, rad/s per sqrt(Hz).
        cv_accel: white acceleration of the constant-velocity model (no IMU), m/s² per sqrt(Hz).
        cv_gyro: white angular rate of the constant-velocity model's orientation, rad/s per
            sqrt(Hz).
        init_velocity: prior sigma of the relative velocity at a start, m/s.
        restart_velocity: its sigma at a restart that keeps the running orientation (the
            velocity the IMU carried through the gated frames is kept), m/s.
        init_tilt_rad: prior sigma of the orientation's tilt (from the accelerometers), rad.
        init_heading_rad: prior sigma of each heading hypothesis, rad.
        heading_hypotheses: headings about gravity tried at the start (variants without
            orientation): one filter each, the most likely kept after ``init_window_s``.
        init_window_s: how long the heading hypotheses run side by side, and the window whose
            frames are filtered again from a smoothed start (``init_passes`` times) to refine
            the orientation a track starts with, seconds.
        init_passes: refinement passes over the start window (0: none).
        max_imu_gap_s: an IMU sample older than this does not drive the motion model (that
            interval falls back to constant velocity).
        score_half_life_s: the track's score while bridging: the last fused detection's score,
            halved every this many seconds without an accepted detection.
    """

    lateral_rad: float = 0.016
    depth_m: float = 0.03
    depth_per_m: float = 0.0
    stereo_per_m2: float = 0.08
    stereo_max_gap_m: float = 0.02
    score_noise: float = 0.0
    corr_tau_s: float = 0.3
    corr_lateral_rad: float = 0.004
    corr_along_m: float = 0.01
    orientation_rad: float = 0.15
    box_rad: float = 0.06
    box_gate_d2: float = 18.47
    box_every: int = 3
    min_score: float = 0.2
    init_score: float = 0.5
    gate_d2: float = 16.27
    reinit_after: int = 8
    max_bridge_s: float = 1.5
    gyro_noise: float = 0.004
    accel_noise: float = 0.04
    gyro_bias_walk: float = 0.0005
    accel_bias_walk: float = 0.005
    gyro_bias0: float = 0.01
    accel_bias0: float = 0.1
    motion_accel: float = 0.001
    motion_gyro: float = 0.002
    cv_accel: float = 6.0
    cv_gyro: float = 3.0
    init_velocity: float = 1.0
    restart_velocity: float = 0.3
    init_tilt_rad: float = 0.2
    init_heading_rad: float = 0.3
    heading_hypotheses: int = 12
    init_window_s: float = 1.0
    init_passes: int = 2
    max_imu_gap_s: float = 0.05
    score_half_life_s: float = 0.5

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise InputError(f"expected a finite number, got {v!r}", field=f.name)
            if v < 0:
                raise InputError(f"expected a value >= 0, got {v!r}", field=f.name)
        if self.heading_hypotheses < 1 or self.reinit_after < 1 or self.box_every < 1:
            raise InputError(
                "heading_hypotheses, reinit_after and box_every must be at least 1",
                field="heading_hypotheses",
            )
        if self.lateral_rad <= 0 or self.depth_m <= 0 or self.gate_d2 <= 0:
            raise InputError(
                "lateral_rad, depth_m and gate_d2 must be positive", field="lateral_rad"
            )

    @classmethod
    def from_json(cls, obj: Mapping[str, Any]) -> TrackerParams:
        """Parameters from a JSON object; absent fields keep their defaults.

        Raises:
            InputError: an unknown field or a value that is not a finite non-negative number.
        """
        if not isinstance(obj, Mapping):
            raise InputError(f"tracker parameters: expected a JSON object, got {obj!r}")
        names = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(obj) - set(names))
        if unknown:
            raise InputError(
                f"unknown tracker parameter(s) {', '.join(unknown)}; expected some of "
                f"{', '.join(names)}",
                field=unknown[0],
            )
        kwargs: dict[str, Any] = {}
        for k, v in obj.items():
            if names[k].type in ("int", int) and isinstance(v, float) and v.is_integer():
                v = int(v)
            kwargs[k] = v
        return cls(**kwargs)

    def to_json(self) -> dict[str, Any]:
        """Every parameter, by name."""
        return dataclasses.asdict(self)

    def replace(self, **changes: Any) -> TrackerParams:
        """A copy with some parameters changed (validated)."""
        return dataclasses.replace(self, **changes)

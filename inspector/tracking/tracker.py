"""The causal (online) tracker: one frame at a time, from the past only.

Start. A track starts at the first detection whose score reaches ``init_score``: position from
that detection's measurement, velocity zero (``init_velocity``). The orientation comes from the
detection for variants that predict one. Otherwise, with both IMUs, the accelerometers give the
tilt (averaged over the last 0.1 s each feels gravity, so ``R f_tip ≈ f_cam`` fixes
``R_cam0_tip`` up to a rotation about gravity) and the detection's box gives the heading: of 24
headings about the vertical, the one whose hand-cube box best matches the detected box
(``box``). Without a usable box, ``heading_hypotheses`` filters with headings spread evenly run
side by side for ``init_window_s``, each frame's output from the one whose innovations are the
most likely so far. Either way the start is refined once ``init_window_s`` has passed: the
window is smoothed (RTS), the orientation at its first frame taken from that, and the window
filtered again from there (``init_passes`` times). The accelerometers' tilt is off by the
hand's own acceleration (tens of degrees in fast motion): the refinement is what makes the
inertial prediction trustworthy. Without IMU the track has no orientation unless the variant
predicts one.

Each frame: predict with the motion model, associate the most likely measurement (fused,
network-only or stereo-only depth of each candidate), fuse it unless gated, then its
orientation (variants with one) and its box. ``reinit_after`` gated frames in a row restart
from the best detection (``reinit``); nothing fused for ``max_bridge_s`` makes the track
``lost`` (no pose) until a detection restarts it. A restart keeps the running orientation,
biases and velocity when the new detection's box agrees with that orientation (the filter keeps
running while lost, so the gyro-propagated orientation survives), and starts afresh otherwise.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from inspector.geometry.rig import StereoRig

from .box import box_offsets, measured_offsets
from .filter import Association, FilterStep, TipFilter
from .inputs import Candidate, ImuSeries, TrackInputs
from .measurement import Measurement, measurements, ray_covariance
from .motion import MOTION_CV, MOTION_IMU, ConstantVelocityMotion, ImuMotion
from .params import TrackerParams
from .result import (
    STATUS_GATED,
    STATUS_INITIALISED,
    STATUS_LOST,
    STATUS_MISSED,
    STATUS_REINIT,
    STATUS_UPDATED,
    STATUS_WAITING,
    TrackEstimate,
    TrackResult,
)
from .rts import rts_segment
from .so3 import exp_so3
from .state import (
    DIM,
    SL_BAC,
    SL_BAT,
    SL_BGC,
    SL_BGT,
    SL_E,
    SL_P,
    SL_THETA,
    SL_V,
    NominalState,
)

__all__ = ["CausalTracker", "TrackRun", "gravity_alignment", "run_causal"]

FloatArray = NDArray[np.float64]

#: Accelerometer samples averaged for the tilt at a start, seconds before the frame.
_TILT_WINDOW_S = 0.1
#: Headings tried against the first detection's box at a start (15 degrees apart).
_BOX_HEADINGS = 24
_I3 = np.eye(3)


def _mean_accel(imu: ImuSeries, t_ns: int) -> FloatArray:
    t = imu.t_ns
    hi = int(np.searchsorted(t, t_ns, "right"))
    lo = int(np.searchsorted(t, t_ns - int(_TILT_WINDOW_S * 1e9), "left"))
    if hi <= lo:  # no sample in the window: the nearest one
        k = int(np.clip(hi, 0, len(t) - 1))
        return imu.accel_m_s2[k]
    return imu.accel_m_s2[lo:hi].mean(axis=0)


def gravity_alignment(f_tip: FloatArray, f_cam: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The rotation ``R_cam0_tip`` that maps the tip's "up" onto cam0's, and cam0's up.

    Args:
        f_tip: (3,) mean specific force of the controller, tip frame, m/s².
        f_cam: (3,) mean specific force of the headset, cam0 frame, m/s².

    Returns:
        ((3, 3) the smallest rotation taking ``f_tip``'s direction to ``f_cam``'s, (3,) unit
        up direction in cam0). The heading about that axis is left open.
    """
    a = f_tip / np.linalg.norm(f_tip)
    up = f_cam / np.linalg.norm(f_cam)
    axis = np.cross(a, up)
    s, c = float(np.linalg.norm(axis)), float(a @ up)
    if s < 1e-9:
        if c > 0:
            return _I3.copy(), up
        perp = np.cross(a, (1.0, 0.0, 0.0) if abs(a[0]) < 0.9 else (0.0, 1.0, 0.0))
        return exp_so3(math.pi * perp / np.linalg.norm(perp)), up
    return exp_so3(axis / s * math.atan2(s, c)), up


def _heading_hypotheses(R0: FloatArray, up: FloatArray, n: int) -> list[FloatArray]:
    """``n`` orientations ``Exp(psi up) R0``, the first pointing the controller (tip -z) as
    nearly along cam0's +z as the tilt allows, the others turned by 2 pi k / n."""
    d = R0 @ np.array([0.0, 0.0, -1.0])
    fwd = np.array([0.0, 0.0, 1.0])
    d_h, f_h = d - (d @ up) * up, fwd - (fwd @ up) * up
    psi0 = 0.0
    if np.linalg.norm(d_h) > 1e-6 and np.linalg.norm(f_h) > 1e-6:
        psi0 = math.atan2(float(up @ np.cross(d_h, f_h)), float(d_h @ f_h))
    return [exp_so3((psi0 + 2.0 * math.pi * k / n) * up) @ R0 for k in range(n)]


@dataclass
class _Hypothesis:
    filter: TipFilter
    cost: float = 0.0


@dataclass
class TrackRun:
    """A causal run: the per-frame estimates and the filter histories for smoothing.

    Attributes:
        result: the causal ``TrackResult``.
        segments: the kept filter's history, one list per stretch between (re)starts.
        orientation_known: the track carries an orientation (IMU, or a variant with one).
    """

    result: TrackResult
    segments: list[list[FilterStep]] = field(default_factory=list)
    orientation_known: bool = True


class CausalTracker:
    """The online tracker (module docstring). Feed it frames in time order with ``step``.

    Args:
        params: the tracker's settings.
        imu_tip, imu_cam: the controller and headset IMUs; the inertial model needs both,
            otherwise the constant-velocity model runs.
        orientation_measured: the detections carry orientations.
        rig: the stereo rig, for the stereo depth of each detection (None: network depth only).
    """

    def __init__(
        self,
        params: TrackerParams,
        *,
        imu_tip: ImuSeries | None = None,
        imu_cam: ImuSeries | None = None,
        orientation_measured: bool = False,
        rig: StereoRig | None = None,
    ) -> None:
        self.params = params
        self.rig = rig
        self.imu_tip, self.imu_cam = imu_tip, imu_cam
        self.has_imu = (
            imu_tip is not None and imu_cam is not None and len(imu_tip) > 1 and len(imu_cam) > 1
        )
        self.motion: ImuMotion | ConstantVelocityMotion
        if self.has_imu:
            assert imu_tip is not None and imu_cam is not None
            self.motion = ImuMotion(imu_tip, imu_cam, params)
        else:
            self.motion = ConstantVelocityMotion(params)
        self.orientation_measured = orientation_measured
        self.orientation_known = self.has_imu or orientation_measured
        self.hyps: list[_Hypothesis] = []
        self.t_start_ns = 0
        self.started = False
        self.lost = False
        self.gated_run = 0
        self.last_update_ns = 0
        self.last_score = 0.0
        self.segments: list[list[FilterStep]] = []
        #: Frames since the last start (time, measurements), replayed by ``_refine``.
        self.window: list[tuple[int, list[Measurement]]] = []
        self.refined = True

    # ------------------------------------------------------------------------------------

    @property
    def motion_model(self) -> str:
        return MOTION_IMU if self.has_imu else MOTION_CV

    def _initial(self, m: Measurement, t_ns: int) -> list[tuple[NominalState, FloatArray]]:
        p = self.params
        c = m.candidate
        P = np.zeros((DIM, DIM))
        P_e = self._error_prior(m)
        # p = z - e - n with e = 0 and p = z estimated: dp = -(e + n), de = e.
        P[SL_P, SL_P] = m.R + P_e
        P[SL_E, SL_E] = P_e
        P[SL_E, SL_P] = P[SL_P, SL_E] = -P_e
        P[SL_V, SL_V] = p.init_velocity**2 * _I3
        P[SL_BGT, SL_BGT] = P[SL_BGC, SL_BGC] = p.gyro_bias0**2 * _I3
        P[SL_BAT, SL_BAT] = P[SL_BAC, SL_BAC] = p.accel_bias0**2 * _I3
        if c.R_cam0_tip is not None:
            P[SL_THETA, SL_THETA] = p.orientation_rad**2 * _I3
            return [(NominalState.at(m.z, c.R_cam0_tip), P)]
        if not self.has_imu:
            P[SL_THETA, SL_THETA] = _I3  # unknown, never reported
            return [(NominalState.at(m.z), P)]
        assert self.imu_tip is not None and self.imu_cam is not None
        R0, up = gravity_alignment(_mean_accel(self.imu_tip, t_ns), _mean_accel(self.imu_cam, t_ns))
        uu = np.outer(up, up)
        P[SL_THETA, SL_THETA] = p.init_tilt_rad**2 * (_I3 - uu) + p.init_heading_rad**2 * uu
        by_box = self._heading_from_box(m, R0, up)
        if by_box is not None:
            return [(NominalState.at(m.z, by_box), P)]
        return [
            (NominalState.at(m.z, R), P.copy())
            for R in _heading_hypotheses(R0, up, p.heading_hypotheses)
        ]

    def _error_prior(self, m: Measurement) -> FloatArray:
        """(3, 3) stationary covariance of the detector's persistent error at ``m``."""
        rng = float(np.sqrt(m.z @ m.z))
        return ray_covariance(m.z, self.params.corr_lateral_rad * rng, self.params.corr_along_m)

    def _box_offsets(self, c: Candidate) -> FloatArray | None:
        if self.rig is None or self.params.box_rad <= 0:
            return None
        return measured_offsets(self.rig.cam0, c.box_xyxy, c.tip_uv0)

    def _heading_from_box(
        self, m: Measurement, R0: FloatArray, up: FloatArray
    ) -> FloatArray | None:
        """The heading (of ``_BOX_HEADINGS`` about ``up``) whose hand-cube box best matches the
        detection's box, or None when the detection has no usable box."""
        z = self._box_offsets(m.candidate)
        if z is None or self.rig is None:
            return None
        best, best_err = None, math.inf
        for R in _heading_hypotheses(R0, up, _BOX_HEADINGS):
            bo = box_offsets(self.rig.cam0, R, m.z)
            if bo is not None:
                err = float(np.abs(bo.h - z).sum())
                if err < best_err:
                    best, best_err = R, err
        return best

    def _start(self, m: Measurement, t_ns: int) -> None:
        if self.hyps:
            self.segments.append(self.hyps[0].filter.history)
        self.hyps = [
            _Hypothesis(TipFilter(x, P, t_ns, self.motion, self.params))
            for x, P in self._initial(m, t_ns)
        ]
        self.t_start_ns = int(t_ns)
        # An orientation from the accelerometers and a box is rough: refine it once the first
        # ``init_window_s`` have been seen (``_refine``).
        self.refined = not (self.has_imu and m.candidate.R_cam0_tip is None)
        self.window = [(int(t_ns), [m])]

    def _refine(self) -> None:
        """Re-runs the start window from a better start: ``init_passes`` times, the state at the
        window's first frame is taken from an RTS pass over the window (the best estimate of it
        given the whole window) and the window's frames are filtered again from there. The
        orientation keeps the smoothed covariance, inflated four times (the pass was linearised
        about a worse orientation); the rest of the state and its priors stay those of the
        start."""
        f = self.hyps[0].filter
        for _ in range(self.params.init_passes):
            smoothed = rts_segment(f.history)
            if not smoothed:
                break
            t0, x0, Ps = smoothed[0]
            P0 = f.history[0].P_prior.copy()
            inflated = 4.0 * Ps[SL_THETA, SL_THETA] + 1e-6 * _I3
            if np.trace(inflated) < np.trace(P0[SL_THETA, SL_THETA]):
                P0[SL_THETA, SL_THETA] = inflated
            # Only the orientation is taken: the window's smoothed biases and velocity may hold
            # what a wrong first orientation left in them.
            start = f.history[0].x_prior.replace(R=x0.R)
            g = TipFilter(start, P0, t0, self.motion, self.params)
            for t, usable in self.window[1:]:
                g.predict(t)
                self._fuse(g, usable)
            f = g
        self.hyps = [_Hypothesis(f)]
        self.refined = True
        self.window = []

    def _orientation_agrees(self, f: TipFilter, m: Measurement) -> bool:
        """The running orientation explains ``m``'s box (or there is no box to say otherwise)."""
        z = self._box_offsets(m.candidate)
        if z is None or self.rig is None:
            return True
        bo = box_offsets(self.rig.cam0, f.x.R, m.z)
        if bo is None:
            return True
        sigma = self.params.box_rad * self.rig.cam0.fx
        S = bo.J @ f.P[SL_THETA, SL_THETA] @ bo.J.T + sigma**2 * np.eye(4)
        y = z - bo.h
        return float(y @ np.linalg.solve(S, y)) <= self.params.box_gate_d2

    def _restart(self, m: Measurement, t_ns: int) -> None:
        """Position restarts at ``m``; the running filter's orientation and biases are kept if
        ``m``'s box agrees with that orientation, otherwise the track starts afresh."""
        f = self.hyps[0].filter
        if not self.refined or not self._orientation_agrees(f, m):
            # An orientation not refined yet is no better than a new start's.
            self._start(m, t_ns)
            return
        self.segments.append(f.history)
        P_e = self._error_prior(m)
        # The inertially propagated velocity survives the gated run better than zero does.
        f.reset_position(m.z, m.R + P_e, self.params.restart_velocity, P_e, v=f.x.v)
        if m.candidate.R_cam0_tip is not None:
            f.update_orientation(m.candidate.R_cam0_tip)
        self.t_start_ns = int(t_ns)

    def _fuse(
        self, f: TipFilter, measured: Sequence[Measurement]
    ) -> tuple[Association | None, float]:
        a = f.associate(measured)
        if a is None:
            return None, 0.0
        cost = 0.5 * (min(a.d2, self.params.gate_d2) + np.linalg.slogdet(a.S)[1])
        if a.accepted:
            f.update_position(a)
            c = a.candidate
            if c.R_cam0_tip is not None:
                f.update_orientation(c.R_cam0_tip)
            f.fused += 1
            due = (f.fused - 1) % self.params.box_every == 0 or not self.refined
            z = self._box_offsets(c) if self.orientation_known and due else None
            if z is not None and self.rig is not None:
                f.update_box(
                    z,
                    self.rig.cam0,
                    self.params.box_rad * self.rig.cam0.fx,
                    self.params.box_gate_d2,
                )
        return a, cost

    def step(self, frame_index: int, t_ns: int, candidates: Sequence[Candidate]) -> TrackEstimate:
        """Processes one frame (time order) and returns its estimate."""
        p = self.params
        usable = measurements([c for c in candidates if c.score >= p.min_score], p, self.rig)
        starters = sorted(
            (m for m in usable if m.candidate.score >= p.init_score),
            key=lambda m: -m.candidate.score,
        )
        for h in self.hyps:
            h.filter.predict(t_ns)
        if not self.hyps or self.lost:
            if not starters:
                status = STATUS_LOST if self.lost else STATUS_WAITING
                return TrackEstimate(
                    int(frame_index),
                    int(t_ns),
                    status,
                    motion=self.hyps[0].filter.last_model if self.hyps else "",
                )
            first = not self.started
            if first or not self.hyps:
                self._start(starters[0], t_ns)
            else:
                self._restart(starters[0], t_ns)
            self.started, self.lost, self.gated_run = True, False, 0
            self.last_update_ns, self.last_score = int(t_ns), starters[0].candidate.score
            return self._estimate(
                frame_index,
                t_ns,
                STATUS_INITIALISED if first else STATUS_REINIT,
                starters[0].candidate.index,
                0.0,
            )
        status, det, d2 = STATUS_MISSED, None, None
        if len(self.hyps) > 1:
            results = []
            for h in self.hyps:
                a, cost = self._fuse(h.filter, usable)
                h.cost += cost
                results.append(a)
            best = int(np.argmin([h.cost for h in self.hyps]))
            a = results[best]
            if t_ns - self.t_start_ns >= p.init_window_s * 1e9:
                self.hyps = [self.hyps[best]]
            else:
                self.hyps.insert(0, self.hyps.pop(best))
        else:
            a, _ = self._fuse(self.hyps[0].filter, usable)
        if not self.refined:
            self.window.append((int(t_ns), usable))
            if len(self.hyps) == 1 and t_ns - self.t_start_ns >= p.init_window_s * 1e9:
                self._refine()
        if a is not None:
            det, d2 = a.candidate.index, a.d2
            if a.accepted:
                status = STATUS_UPDATED
                self.gated_run = 0
                self.last_update_ns, self.last_score = int(t_ns), a.candidate.score
            else:
                status = STATUS_GATED
                self.gated_run += 1
        if len(self.hyps) == 1 and status == STATUS_GATED and starters:
            if self.gated_run >= p.reinit_after:
                self._restart(starters[0], t_ns)
                self.gated_run = 0
                self.last_update_ns, self.last_score = int(t_ns), starters[0].candidate.score
                return self._estimate(
                    frame_index, t_ns, STATUS_REINIT, starters[0].candidate.index, None
                )
        if (t_ns - self.last_update_ns) * 1e-9 > p.max_bridge_s and len(self.hyps) == 1:
            self.lost = True
            return TrackEstimate(
                int(frame_index), int(t_ns), STATUS_LOST, motion=self.hyps[0].filter.last_model
            )
        return self._estimate(frame_index, t_ns, status, det, d2)

    def _estimate(
        self, frame_index: int, t_ns: int, status: str, det: int | None, d2: float | None
    ) -> TrackEstimate:
        f = self.hyps[0].filter
        since = (int(t_ns) - self.last_update_ns) * 1e-9
        known = self.orientation_known
        return TrackEstimate(
            frame_index=int(frame_index),
            t_ns=int(t_ns),
            status=status,
            motion=f.last_model,
            tip_cam0=f.x.p.copy(),
            R_cam0_tip=f.x.R.copy() if known else None,
            tip_cov_cam0=f.P[SL_P, SL_P].copy(),
            rot_cov_cam0=f.P[SL_THETA, SL_THETA].copy() if known else None,
            detection_index=det,
            d2=d2,
            score=float(self.last_score * 0.5 ** (since / self.params.score_half_life_s))
            if self.params.score_half_life_s > 0
            else float(self.last_score),
            since_update_s=since,
        )

    def finish(self) -> list[list[FilterStep]]:
        """The kept filter's history segments (call after the last frame)."""
        segs = list(self.segments)
        if self.hyps:
            segs.append(self.hyps[0].filter.history)
        return segs


def _notes(inputs: TrackInputs) -> tuple[str, ...]:
    if inputs.has_imu:
        return ()
    missing = [
        name
        for name, imu in (("controller", inputs.imu_tip), ("headset", inputs.imu_cam))
        if imu is None or len(imu) < 2
    ]
    what = " and ".join(missing)
    orient = (
        "orientation from the detections only"
        if inputs.predicts_orientation
        else "no orientation (the variant predicts none)"
    )
    return (f"no {what} IMU: constant-velocity motion model, {orient}",)


def run_causal(inputs: TrackInputs, params: TrackerParams | None = None) -> TrackRun:
    """Tracks a whole sequence online (each frame from the frames before it only).

    Returns:
        The causal result (with each frame's processing time in ``latency_s``) and the
        histories ``smoother.smooth`` needs.
    """
    params = params or TrackerParams()
    tracker = CausalTracker(
        params,
        imu_tip=inputs.imu_tip,
        imu_cam=inputs.imu_cam,
        orientation_measured=inputs.predicts_orientation,
        rig=inputs.rig,
    )
    n = len(inputs)
    estimates = []
    latency = np.empty(n)
    clock = time.perf_counter
    for k in range(n):
        t0 = clock()
        estimates.append(
            tracker.step(int(inputs.frame_index[k]), int(inputs.t_ns[k]), inputs.candidates[k])
        )
        latency[k] = clock() - t0
    result = TrackResult(
        mode="causal",
        motion_model=tracker.motion_model,
        estimates=estimates,
        latency_s=latency,
        notes=_notes(inputs),
    )
    return TrackRun(result, tracker.finish(), tracker.orientation_known)

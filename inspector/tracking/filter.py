"""One error-state Kalman filter: predict with a motion model, update with a detection.

Measurements (``H`` picks a block of the error state, see ``state``):

- position: the detection's tip in cam0 (``measurement``: the network's tip with its depth
  fused with the stereo depth of its two pixels); ``z = p + e + n``, ``e`` the detector's
  persistent error (a state, see ``motion``) and ``n`` of the measurement's ray-frame
  covariance;
- orientation (variants that predict one): ``Log(R_meas R^T) = dtheta + n``, ``n`` isotropic;
- the detected box's edges relative to the tip pixel (``box``), a function of the orientation.

Each is gated on its squared Mahalanobis distance ``d2 = y^T S^-1 y`` against
``params.gate_d2``; among a frame's candidates the one nearest in that distance is associated.
The covariance update is Joseph's form (stays symmetric and positive). Every step is recorded
(prior, transition, posterior) so that ``smoother`` can run Rauch-Tung-Striebel backwards.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from inspector.geometry.camera_model import CameraModel

from .box import box_offsets
from .inputs import Candidate
from .measurement import Measurement
from .motion import ConstantVelocityMotion, ImuMotion
from .params import TrackerParams
from .so3 import log_so3
from .state import DIM, SL_E, SL_P, SL_THETA, SL_V, NominalState

#: The position measurement's rows of H on the slice p..e of the error state: [I, 0, I].
_SL_PE = slice(SL_P.start, SL_E.stop)
_H_PE = np.hstack([np.eye(3), np.zeros((3, SL_E.start - SL_P.stop)), np.eye(3)])

__all__ = ["Association", "FilterStep", "TipFilter"]

FloatArray = NDArray[np.float64]

_I3 = np.eye(3)


@dataclass(frozen=True, eq=False)
class Association:
    """The measurement nearest to the prediction and its innovation.

    Attributes:
        measurement: the associated detection's measurement.
        y: (3,) innovation (measured minus predicted tip), metres.
        S: (3, 3) innovation covariance, m².
        d2: squared Mahalanobis distance.
        accepted: ``d2 <= gate_d2``.
    """

    measurement: Measurement
    y: FloatArray
    S: FloatArray
    d2: float
    accepted: bool

    @property
    def candidate(self) -> Candidate:
        return self.measurement.candidate


@dataclass(frozen=True, eq=False)
class FilterStep:
    """One frame of a filter's history (what RTS smoothing needs).

    Attributes:
        t_ns: the frame time.
        x_prior, P_prior: the state and (21, 21) covariance predicted to this frame.
        Phi: (21, 21) transition from the previous step to this one (None at the first step).
        x_post, P_post: after this frame's update (equal to the prior when none).
    """

    t_ns: int
    x_prior: NominalState
    P_prior: FloatArray
    Phi: FloatArray | None
    x_post: NominalState
    P_post: FloatArray


class TipFilter:
    """An error-state Kalman filter of the tip relative to cam0.

    Args:
        x: initial nominal state.
        P: (21, 21) initial error covariance.
        t_ns: its time.
        motion: the motion model (``ImuMotion`` or ``ConstantVelocityMotion``).
        params: noise and gates.
    """

    def __init__(
        self,
        x: NominalState,
        P: FloatArray,
        t_ns: int,
        motion: ImuMotion | ConstantVelocityMotion,
        params: TrackerParams,
    ) -> None:
        self.x = x
        self.P = P
        self.t_ns = int(t_ns)
        self.motion = motion
        self.params = params
        self.history: list[FilterStep] = [FilterStep(self.t_ns, x, P, None, x, P)]
        self.last_model = motion.name
        self.fused = 0  # detections fused so far

    # ------------------------------------------------------------------------------------

    def predict(self, t_ns: int) -> None:
        """Moves the state to ``t_ns`` and starts a history step there."""
        prop = self.motion.propagate(self.x, self.t_ns, int(t_ns))
        P = prop.Phi @ self.P @ prop.Phi.T + prop.Q
        P = 0.5 * (P + P.T)
        self.x, self.P, self.t_ns = prop.x, P, int(t_ns)
        self.last_model = prop.model
        self.history.append(FilterStep(self.t_ns, prop.x, P, prop.Phi, prop.x, P))

    def associate(self, measured: Sequence[Measurement]) -> Association | None:
        """The most likely measurement under the prediction (smallest ``d2 + log det S``; None
        when there is none). Readings of one detection with different covariances compete
        fairly: the log-determinant keeps the vaguest from winning by its size alone."""
        best: Association | None = None
        best_nll = np.inf
        P_pe = self.P[_SL_PE, _SL_PE]
        HPH = _H_PE @ P_pe @ _H_PE.T
        pred = self.x.p + self.x.e
        for m in measured:
            y = m.z - pred
            S = HPH + m.R
            d2 = float(y @ np.linalg.solve(S, y))
            nll = d2 + float(np.linalg.slogdet(S)[1])
            if nll < best_nll:
                best_nll = nll
                best = Association(m, y, S, d2, d2 <= self.params.gate_d2)
        return best

    def _update(
        self,
        sl: slice,
        y: FloatArray,
        S: FloatArray,
        R_meas: FloatArray,
        Hb: FloatArray | None = None,
    ) -> None:
        """Kalman update with ``H`` zero except ``H[:, sl] = Hb`` (identity when None)."""
        PHt = self.P[:, sl] if Hb is None else self.P[:, sl] @ Hb.T
        K = np.linalg.solve(S, PHt.T).T  # (21, m): P H^T S^-1 (S symmetric)
        dx = K @ y
        IKH = np.eye(DIM)
        IKH[:, sl] -= K if Hb is None else K @ Hb
        P = IKH @ self.P @ IKH.T + K @ R_meas @ K.T
        self.P = 0.5 * (P + P.T)
        self.x = self.x.inject(dx)
        self._record_post()

    def update_position(self, a: Association) -> None:
        """Fuses an associated detection's position."""
        self._update(_SL_PE, a.y, a.S, a.measurement.R, Hb=_H_PE)

    def orientation_d2(self, R_meas: FloatArray) -> tuple[FloatArray, FloatArray, float]:
        """Innovation (3,), its covariance (3, 3) and d2 of a measured orientation."""
        y = log_so3(R_meas @ self.x.R.T)
        S = self.P[SL_THETA, SL_THETA] + self.params.orientation_rad**2 * _I3
        return y, S, float(y @ np.linalg.solve(S, y))

    def update_orientation(self, R_meas: FloatArray) -> tuple[bool, float]:
        """Fuses a measured orientation unless gated; returns (accepted, d2)."""
        y, S, d2 = self.orientation_d2(R_meas)
        if d2 > self.params.gate_d2:
            return False, d2
        self._update(SL_THETA, y, S, self.params.orientation_rad**2 * _I3)
        return True, d2

    def update_box(
        self, z: FloatArray, cam: CameraModel, sigma_px: float, gate_d2: float
    ) -> tuple[bool, float | None]:
        """Fuses a detected box's offsets from the tip (``box``) into the orientation unless
        gated or unusable; returns (accepted, d2 or None when no measurement was possible)."""
        bo = box_offsets(cam, self.x.R, self.x.p)
        if bo is None:
            return False, None
        y = z - bo.h
        J = bo.J
        S = J @ self.P[SL_THETA, SL_THETA] @ J.T + sigma_px**2 * np.eye(4)
        d2 = float(y @ np.linalg.solve(S, y))
        if d2 > gate_d2:
            return False, d2
        self._update(SL_THETA, y, S, sigma_px**2 * np.eye(4), Hb=J)
        return True, d2

    def _record_post(self) -> None:
        h = self.history[-1]
        self.history[-1] = FilterStep(h.t_ns, h.x_prior, h.P_prior, h.Phi, self.x, self.P)

    def reset_position(
        self,
        p: FloatArray,
        P_p: FloatArray,
        sigma_v: float,
        P_e: FloatArray,
        *,
        v: FloatArray | None = None,
    ) -> None:
        """Restarts position, velocity (at ``v``, zero when None) and the detector's error
        (orientation and biases kept), as a new segment."""
        z = np.zeros(3)
        self.x = self.x.replace(
            p=np.asarray(p, np.float64).copy(), v=z if v is None else v.copy(), e=z.copy()
        )
        P = self.P.copy()
        for sl in (SL_P, SL_V, SL_E):
            P[sl, :] = 0.0
            P[:, sl] = 0.0
        P[SL_P, SL_P] = P_p
        P[SL_V, SL_V] = sigma_v**2 * _I3
        P[SL_E, SL_E] = P_e
        P[SL_E, SL_P] = P[SL_P, SL_E] = -P_e
        self.P = P
        self.history = [FilterStep(self.t_ns, self.x, P, None, self.x, P)]

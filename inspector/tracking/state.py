"""The tracker's state: a nominal state on SO(3) x R^18 and its 21-dimensional error state.

Nominal state (all in cam0, the moving left camera; the tip frame is the controller's):

- ``R``: (3, 3) float64 ``R_cam0_tip``, the tip's orientation in cam0.
- ``p``: (3,) float64 tip position in cam0, metres.
- ``v``: (3,) float64 the tip's velocity relative to cam0's origin, taken in an inertial frame
  and expressed in cam0's axes, m/s (``dp/dt = v - omega_cam0 x p``).
- ``e``: (3,) the detector's current error in cam0, metres: the part of a detection's error that
  persists from frame to frame (a first-order Gauss-Markov process, ``motion``); a detection
  measures ``p + e``.
- ``b_gyro_tip``, ``b_accel_tip``: (3,) biases of the controller IMU (tip frame), rad/s, m/s².
- ``b_gyro_cam``, ``b_accel_cam``: (3,) biases of the headset IMU (cam0 frame), rad/s, m/s².

Error state ``dx`` (24,), in this order (the ``SL_*`` slices): ``dtheta`` (rad, the rotation
error on the left, in cam0: ``R = Exp(dtheta) @ R_hat``), ``dp`` (m), ``dv`` (m/s), ``de`` (m)
and the four biases' errors. ``inject`` applies an error to the nominal state; ``minus`` is its
inverse.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .so3 import exp_so3, log_so3, orthonormalize

__all__ = [
    "DIM",
    "SL_BAC",
    "SL_BAT",
    "SL_BGC",
    "SL_BGT",
    "SL_E",
    "SL_P",
    "SL_THETA",
    "SL_V",
    "NominalState",
]

FloatArray = NDArray[np.float64]

DIM = 24
SL_THETA = slice(0, 3)
SL_P = slice(3, 6)
SL_V = slice(6, 9)
SL_E = slice(9, 12)
SL_BGT = slice(12, 15)
SL_BAT = slice(15, 18)
SL_BGC = slice(18, 21)
SL_BAC = slice(21, 24)


@dataclass(frozen=True, eq=False)
class NominalState:
    """The tracker's nominal state (module docstring gives frames and units)."""

    R: FloatArray
    p: FloatArray
    v: FloatArray
    e: FloatArray
    b_gyro_tip: FloatArray
    b_accel_tip: FloatArray
    b_gyro_cam: FloatArray
    b_accel_cam: FloatArray

    @classmethod
    def at(cls, p: FloatArray, R: FloatArray | None = None) -> NominalState:
        """A state at rest at ``p`` with orientation ``R`` (identity when None), zero biases."""
        z = np.zeros(3)
        return cls(
            R=np.eye(3) if R is None else np.asarray(R, np.float64),
            p=np.asarray(p, np.float64).copy(),
            v=z.copy(),
            e=z.copy(),
            b_gyro_tip=z.copy(),
            b_accel_tip=z.copy(),
            b_gyro_cam=z.copy(),
            b_accel_cam=z.copy(),
        )

    def replace(self, **changes: FloatArray) -> NominalState:
        values = {
            "R": self.R,
            "p": self.p,
            "v": self.v,
            "e": self.e,
            "b_gyro_tip": self.b_gyro_tip,
            "b_accel_tip": self.b_accel_tip,
            "b_gyro_cam": self.b_gyro_cam,
            "b_accel_cam": self.b_accel_cam,
        }
        values.update(changes)
        return NominalState(**values)

    def inject(self, dx: FloatArray) -> NominalState:
        """``self ⊞ dx``: the state with error ``dx`` (24,) applied."""
        return NominalState(
            R=orthonormalize(exp_so3(dx[SL_THETA]) @ self.R),
            p=self.p + dx[SL_P],
            v=self.v + dx[SL_V],
            e=self.e + dx[SL_E],
            b_gyro_tip=self.b_gyro_tip + dx[SL_BGT],
            b_accel_tip=self.b_accel_tip + dx[SL_BAT],
            b_gyro_cam=self.b_gyro_cam + dx[SL_BGC],
            b_accel_cam=self.b_accel_cam + dx[SL_BAC],
        )

    def minus(self, other: NominalState) -> FloatArray:
        """``self ⊟ other``: the (24,) error ``dx`` with ``other.inject(dx) == self``."""
        dx = np.empty(DIM)
        dx[SL_THETA] = log_so3(self.R @ other.R.T)
        dx[SL_P] = self.p - other.p
        dx[SL_V] = self.v - other.v
        dx[SL_E] = self.e - other.e
        dx[SL_BGT] = self.b_gyro_tip - other.b_gyro_tip
        dx[SL_BAT] = self.b_accel_tip - other.b_accel_tip
        dx[SL_BGC] = self.b_gyro_cam - other.b_gyro_cam
        dx[SL_BAC] = self.b_accel_cam - other.b_accel_cam
        return dx

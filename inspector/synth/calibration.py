"""Calibration captures recorded before each sequence (paper §3.1).

- Hand-eye: the headset, taken off and held by hand, looks at a chessboard standing in the room
  from 24 varied poses, holding still about 0.45 s at each, while Vicon tracks its constellation
  H. One cam0 image is taken in the middle of each hold. From the board poses in cam0 and the
  Vicon poses of H, ``inspector label`` solves AX = XB for ``T_headset_cam0``.
- Tip: the controller with a temporary marker on its tip is turned in the hand for 2 s while
  Vicon tracks both CB and the tip marker; ``T_cb_tip = inv(T_vicon_cb) @ T_vicon_tip``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from inspector.geometry import (
    CameraModel,
    R_from_rotvec,
    rotvec_from_R,
    se3,
    se3_apply,
)

from .kinematics import SmoothNoise, min_jerk, normalize, rotation_about

FloatArray = NDArray[np.float64]

HANDEYE_INNER = (8, 5)  # inner corners (cols, rows)
HANDEYE_SQUARE_M = 0.05
HANDEYE_VIEWS = 24
HOLD_S = 0.45
MOVE_S = 0.55
TIP_CAPTURE_S = 2.0


def board_pose() -> FloatArray:
    """(4, 4) T_vicon_board of the chessboard on its stand (inner corner (0, 0) at the origin,
    x along the columns, y along the rows (downwards), z into the board)."""
    cols, rows = HANDEYE_INNER
    x = np.array([1.0, 0.0, 0.0])
    y = np.array([0.0, 0.0, -1.0])
    z = np.cross(x, y)
    centre = np.array([0.2, 1.6, 1.3])
    origin = centre - (cols - 1) / 2 * HANDEYE_SQUARE_M * x - (rows - 1) / 2 * HANDEYE_SQUARE_M * y
    return se3(np.stack([x, y, z], axis=-1), origin)


def board_outline() -> FloatArray:
    """(4, 3) outer corners of the checkered area in the board frame, metres."""
    cols, rows = HANDEYE_INNER
    s = HANDEYE_SQUARE_M
    return np.array([[-s, -s, 0], [cols * s, -s, 0], [cols * s, rows * s, 0], [-s, rows * s, 0]])


@dataclass(frozen=True)
class HandeyeCapture:
    """The hand-eye capture's true motion (camera clock, seconds from its start).

    Attributes:
        T_vicon_cam0_views: (V, 4, 4) the held poses.
        start_s: (V,) start of each hold; image_s: (V,) time of each image (mid-hold).
        duration_s: whole capture.
    """

    T_vicon_cam0_views: FloatArray
    start_s: FloatArray
    image_s: FloatArray
    duration_s: float

    def T_vicon_cam0(self, t_s: FloatArray) -> FloatArray:
        """(N, 4, 4) cam0 pose at times t_s: holds, with min-jerk moves between them."""
        T = self.T_vicon_cam0_views
        i = np.clip(np.searchsorted(self.start_s, t_s, side="right") - 1, 0, len(T) - 1)
        s = min_jerk((t_s - self.start_s[i] - HOLD_S) / MOVE_S)
        j = np.minimum(i + 1, len(T) - 1)
        Ri, Rj = T[i, :3, :3], T[j, :3, :3]
        rv = rotvec_from_R(np.swapaxes(Ri, 1, 2) @ Rj)
        R = Ri @ R_from_rotvec(rv * s[:, None])
        p = T[i, :3, 3] + s[:, None] * (T[j, :3, 3] - T[i, :3, 3])
        return se3(R, p)


def plan_handeye(
    rng: np.random.Generator, camera: CameraModel, views: int = HANDEYE_VIEWS
) -> HandeyeCapture:
    """Draws ``views`` varied views of the board that keep it whole in the central part of cam0."""
    T_vb = board_pose()
    cols, rows = HANDEYE_INNER
    centre = se3_apply(T_vb, np.array([[(cols - 1) / 2, (rows - 1) / 2, 0.0]]) * HANDEYE_SQUARE_M)[
        0
    ]
    normal = T_vb[:3, 2]
    outline = se3_apply(T_vb, board_outline())
    poses: list[FloatArray] = []
    while len(poses) < views:
        az, el = np.radians(rng.uniform(-40, 40)), np.radians(rng.uniform(-35, 35))
        d = rng.uniform(0.36, 0.52)
        back = rotation_about(np.array([[0.0, 0.0, 1.0]]), np.array([az]))[0] @ (-normal)
        side = normalize(np.cross(back, [0.0, 0.0, 1.0]))
        back = rotation_about(side[None], np.array([el]))[0] @ back
        pos = centre + d * back
        target = centre + rng.uniform(-0.04, 0.04, 3)
        z = normalize(target - pos)
        down = np.array([0.0, 0.0, -1.0])
        y = normalize(down - (down @ z) * z)
        x = np.cross(y, z)
        R = np.stack([x, y, z], axis=-1)
        roll = np.array([np.radians(rng.uniform(-40, 40))])
        R = R @ rotation_about(np.array([[0.0, 0.0, 1.0]]), roll)[0]
        T = se3(R, pos)
        pts = (outline - pos) @ R
        uv, ok = camera.project(pts)
        if not np.all(ok):
            continue
        theta = np.arccos(pts[:, 2] / np.linalg.norm(pts, axis=1))
        if np.degrees(theta.max()) > 55 or not np.all(camera.in_image(uv)):
            continue
        poses.append(T)
    start = np.arange(views, dtype=np.float64) * (HOLD_S + MOVE_S)
    return HandeyeCapture(np.asarray(poses), start, start + HOLD_S / 2, float(start[-1] + HOLD_S))


class TipCapture:
    """The tip capture's true controller motion: turned about in front of the operator."""

    def __init__(self, rng: np.random.Generator) -> None:
        self._move = SmoothNoise(rng, 3, f_lo=0.15, f_hi=0.6, amplitude=0.05)
        self._turn = SmoothNoise(rng, 3, f_lo=0.1, f_hi=0.5, amplitude=0.6)
        self._p0 = np.array([0.4, 0.9, 1.1])
        self._R0 = R_from_rotvec(rng.uniform(-0.3, 0.3, 3))
        self.duration_s = TIP_CAPTURE_S

    def T_vicon_tip(self, t_s: FloatArray) -> FloatArray:
        """(N, 4, 4) true tip pose at times t_s (s from the capture's start)."""
        return se3(self._R0 @ R_from_rotvec(self._turn(t_s)), self._p0 + self._move(t_s))


PoseFn = Callable[[FloatArray], FloatArray]

"""Whole-body motion of one sequence: body placement, head, right arm with the controller, left arm.

``Motion`` is built once per sequence from the user, the pattern and a random generator, then
``evaluate(t)`` returns every pose at any (N,) array of times (seconds in the camera clock since
the start of the sequence), so camera frames, IMU samples and Vicon samples come from the same
continuous trajectory. Frames: ``vicon`` (room, z up, floor at z = 0), ``body`` (between the
shoulders, x right, y forward, z up), ``head`` (the headset's camera mount, OpenCV axes: x right,
y down, z forward; ``inspector.geometry.default_T_headset_cam0`` is relative to it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from inspector.geometry import R_from_ypr, se3

from .hand import HandShape, left_hand, right_hand
from .kinematics import (
    SmoothNoise,
    limit_cone,
    min_jerk,
    normalize,
    rotation_about,
    smooth_window,
    soft_clamp,
    two_bone_ik,
)
from .patterns import build_pattern
from .users import User

FloatArray = NDArray[np.float64]

#: R_body_head at rest: head x = body x, head y (down) = -body z, head z (forward) = body y.
_R_BODY_HEAD0 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
_NECK = np.array([0.0, -0.01, 0.10])  # neck pivot in body
_EYES_FROM_NECK = np.array([0.0, -0.10, 0.085])  # head-frame offset of the camera mount
_WRIST_LIMIT = np.radians(58.0)


@dataclass(frozen=True)
class MotionSample:
    """Poses at N times. Positions metres in ``vicon``; transforms (N, 4, 4) float64.

    Attributes:
        T_vicon_body: the torso (``body`` frame).
        T_vicon_head: camera-mount frame of the headset.
        T_vicon_tip: controller tip.
        shoulder, elbow, wrist: (N, 3) right arm joints.
        l_shoulder, l_elbow, l_wrist: (N, 3) left arm joints.
        R_vicon_lwrist: (N, 3, 3) left hand orientation (hand.py's ``lwrist`` frame).
        left_raised: (N,) 0..1, how far the left hand is raised into view.
    """

    T_vicon_body: FloatArray
    T_vicon_head: FloatArray
    T_vicon_tip: FloatArray
    shoulder: FloatArray
    elbow: FloatArray
    wrist: FloatArray
    l_shoulder: FloatArray
    l_elbow: FloatArray
    l_wrist: FloatArray
    R_vicon_lwrist: FloatArray
    left_raised: FloatArray


class Motion:
    """The continuous motion of one sequence (see module docstring).

    Args:
        user: the participant.
        pattern: one of ``patterns.PATTERNS``.
        rng: generator; everything random about the motion is drawn here, at construction.
        duration_s: length of the sequence, seconds.
    """

    def __init__(self, user: User, pattern: str, rng: np.random.Generator, duration_s: float):
        self.user = user
        self.pattern = pattern
        self.hand: HandShape = right_hand(user.hand_scale)
        self.lhand: HandShape = left_hand(user.hand_scale)
        self._tip = build_pattern(pattern, user, rng, duration_s)
        # Body placement in the room: near the middle, facing a random direction.
        self.origin = np.array([rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), 0.0])
        self.yaw0 = float(rng.uniform(-np.pi, np.pi))
        self._sway = SmoothNoise(rng, 4, f_lo=0.04, f_hi=0.3, amplitude=[0.015, 0.015, 0.006, 0.05])
        self._look = SmoothNoise(rng, 3, f_lo=0.08, f_hi=0.9, amplitude=np.radians([7.0, 4.0, 2.0]))
        self._tremor = SmoothNoise(
            rng, 3, f_lo=1.5, f_hi=4.0, amplitude=np.radians([0.6, 0.5, 0.3])
        )
        # Glances: quick head turns (0.25-0.4 s), held, and back; they give the head's angular
        # rate the variation that clock alignment needs.
        self._glances = []
        t = float(rng.uniform(0.3, 2.0))
        while t < duration_s + 1.0:
            dur = float(rng.uniform(0.25, 0.4))
            hold = float(rng.uniform(0.3, 1.2))
            amp = rng.uniform([-22.0, -10.0], [22.0, 8.0])
            self._glances.append((t, dur, hold, np.radians(amp)))
            t += 2 * dur + hold + float(rng.uniform(1.0, 3.5))
        # The other hand enters the view in 0-2 windows.
        self._left_windows = []
        n_left = int(rng.choice([0, 1, 1, 2])) if duration_s > 3 else int(rng.random() < 0.3)
        for _ in range(n_left):
            length = float(rng.uniform(1.5, 4.0))
            start = float(rng.uniform(0.0, max(duration_s - length, 0.1)))
            self._left_windows.append((start, start + length))
        self._left_target = np.array([-0.02, 0.34, -0.20]) + rng.uniform(-0.05, 0.05, 3)
        self._left_wobble = SmoothNoise(rng, 3, f_lo=0.2, f_hi=0.8, amplitude=0.02)

    # ------------------------------------------------------------------------------------------

    def _body(self, t: FloatArray) -> FloatArray:
        s = self._sway(t)
        n = len(t)
        R = rotation_about(np.broadcast_to([0.0, 0.0, 1.0], (n, 3)), self.yaw0 + s[:, 3])
        p = self.origin + np.array([0.0, 0.0, self.user.shoulder_height_m]) + s[:, :3]
        return se3(R, p)

    def _glance(self, t: FloatArray) -> FloatArray:
        out = np.zeros((len(t), 2))
        for start, dur, hold, amp in self._glances:
            g = min_jerk((t - start) / dur) - min_jerk((t - start - dur - hold) / dur)
            out += g[:, None] * amp
        return out

    def _right_arm(
        self, t: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """Tip pose and joints in ``body``: (R_body_tip, tip, shoulder, elbow, wrist)."""
        u, h = self.user, self.hand
        pos, R = self._tip(t)
        wrist = pos + R @ h.wrist
        shoulder = np.broadcast_to(
            np.array([u.shoulder_width_m / 2, u.shoulder_forward_m, 0.0]), wrist.shape
        ).copy()
        high = np.clip((wrist[:, 2] + 0.05) / 0.4, 0.0, 1.0)[:, None]
        shoulder[:, 2] += 0.04 * high[:, 0]  # the shoulder rises when reaching up
        # Keep the wrist out of the torso.
        wrist[:, 1] = soft_clamp(wrist[:, 1], 0.08, 10.0, 0.06)
        pole = normalize(
            (1 - high) * np.array([0.55, -0.25, -1.0]) + high * np.array([1.0, -0.3, -0.1])
        )
        elbow, wrist = two_bone_ik(shoulder, wrist, u.upper_arm_m, u.forearm_m, pole)
        R = limit_cone(R, h.forearm_dir, normalize(elbow - wrist), _WRIST_LIMIT, np.radians(12.0))
        tip = wrist - R @ h.wrist
        return R, tip, shoulder, elbow, wrist

    def _left_arm(
        self, t: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        u = self.user
        raised = np.zeros(len(t))
        for start, end in self._left_windows:
            raised = np.maximum(raised, smooth_window(t, start, end, 0.6))
        shoulder = np.broadcast_to(
            np.array([-u.shoulder_width_m / 2, u.shoulder_forward_m, 0.0]), (len(t), 3)
        )
        low = shoulder + np.array([-0.06, 0.06, -0.95 * u.arm_length_m])
        high = self._left_target * np.array([1, u.arm_length_m / 0.58, 1]) + self._left_wobble(t)
        target = low + raised[:, None] * (high - low)
        pole = np.array([-0.6, -0.2, -1.0])
        elbow, wrist = two_bone_ik(shoulder, target, u.upper_arm_m, u.forearm_m, pole)
        fwd = normalize(
            (1 - raised)[:, None] * normalize(wrist - elbow)
            + raised[:, None] * np.array([0.35, 1.0, -0.25])
        )
        up = np.broadcast_to(np.array([-0.3, 0.0, 1.0]), fwd.shape)
        y = normalize(up - (up * fwd).sum(-1, keepdims=True) * fwd)
        R = np.stack([np.cross(y, fwd), y, fwd], axis=-1)
        return R, shoulder, elbow, wrist, raised

    def _head(self, t: FloatArray, tip_lagged: FloatArray) -> FloatArray:
        """T_body_head (N, 4, 4)."""
        eyes = _NECK + np.array([0.0, 0.085, 0.10])
        v = tip_lagged - eyes
        yaw_h = np.arctan2(v[:, 0], v[:, 1])
        pitch_h = np.arctan2(v[:, 2], np.hypot(v[:, 0], v[:, 1]))
        f = self.user.head_follow
        look, glance, tremor = self._look(t), self._glance(t), self._tremor(t)
        yaw = f * yaw_h + look[:, 0] + glance[:, 0] + tremor[:, 0]
        pitch = (1 - f) * np.radians(-12.0) + f * (pitch_h + np.radians(20.0))
        pitch = pitch + look[:, 1] + glance[:, 1] + tremor[:, 1]
        yaw = soft_clamp(yaw, -np.radians(70), np.radians(70), np.radians(15))
        pitch = soft_clamp(pitch, -np.radians(55), np.radians(35), np.radians(10))
        R = _R_BODY_HEAD0 @ R_from_ypr(yaw, pitch, look[:, 2] + tremor[:, 2])
        p = _NECK + R @ _EYES_FROM_NECK
        return se3(R, p)

    def evaluate(self, t: FloatArray) -> MotionSample:
        """Every pose at (N,) times t, seconds since the sequence start (camera clock)."""
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        T_vb = self._body(t)
        R_bt, tip, sh, el, wr = self._right_arm(t)
        _, tip_lag, _, _, _ = self._right_arm(t - 0.18)
        T_bh = self._head(t, tip_lag)
        R_bl, lsh, lel, lwr, raised = self._left_arm(t)
        Rv, pv = T_vb[:, :3, :3], T_vb[:, :3, 3]

        def to_v(p: FloatArray) -> FloatArray:
            return np.einsum("nij,nj->ni", Rv, p) + pv

        return MotionSample(
            T_vicon_body=T_vb,
            T_vicon_head=T_vb @ T_bh,
            T_vicon_tip=T_vb @ se3(R_bt, tip),
            shoulder=to_v(sh),
            elbow=to_v(el),
            wrist=to_v(wr),
            l_shoulder=to_v(lsh),
            l_elbow=to_v(lel),
            l_wrist=to_v(lwr),
            R_vicon_lwrist=Rv @ R_bl,
            left_raised=raised,
        )

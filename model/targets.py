"""From a ``/labels`` record (``inspector.recording.records.FrameLabel``) to the training
targets of one frame.

All image quantities are rescaled from the recording's pixels to the network input's with
``inspector.geometry.lift.scale_pixels``: a 640x480 recording is downscaled by 2 (pixel
centres: ``u_in = (u + 0.5) * s - 0.5``), a 320x240 one is used as is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from inspector.geometry.lift import scale_pixels
from inspector.geometry.transforms import q_xyzw_from_R, ypr_from_R
from inspector.recording.records import FrameLabel

from .orientation import ray_ypr

__all__ = ["FrameTargets", "frame_targets"]

FloatArray = NDArray[np.float64]


@dataclass
class FrameTargets:
    """Targets of one frame, pixels of the network input, metres, radians.

    Attributes:
        has_box: (2,) the frame has a GT box in cam0 / cam1 (the hand is in view); False = a
            negative.
        box_xyxy: (2, 4) box in cam0 / cam1 (NaN without box).
        tip_uv: (2, 2) tip (u, v) in cam0 and cam1.
        tip_z: (2,) tip depth along each camera's z.
        tip_range: (2,) tip distance from each camera's centre, metres.
        q_xyzw: (2, 4) orientation of the tip in each camera, qw >= 0.
        ypr: (2, 3) yaw, pitch, roll of the tip in each camera (``ypr_from_R``).
        ypr_ray: (2, 3) yaw, pitch, roll of the tip relative to its viewing ray in each camera
            (``model.orientation.ray_ypr``).
        keypoints_uvz: (2, K, 3) controller keypoints (u, v, z) per camera.
        T_cam0_tip: (4, 4) pose of the tip in cam0.
    """

    has_box: NDArray[np.bool_]
    box_xyxy: FloatArray
    tip_uv: FloatArray
    tip_z: FloatArray
    tip_range: FloatArray
    q_xyzw: FloatArray
    ypr: FloatArray
    ypr_ray: FloatArray
    keypoints_uvz: FloatArray
    T_cam0_tip: FloatArray


def _keypoints(kp: FloatArray, k: int) -> FloatArray:
    """(K, 3) keypoints of a camera label, NaN when the label holds another count."""
    kp = np.asarray(kp, dtype=np.float64)
    return kp.copy() if kp.shape == (k, 3) else np.full((k, 3), np.nan)


def frame_targets(
    label: FrameLabel,
    *,
    scale: float,
    T_cam1_cam0: FloatArray,
    num_keypoints: int = 4,
    input_size: tuple[int, int] = (240, 320),
) -> FrameTargets:
    """Targets of one frame from its label.

    Args:
        label: the frame's validated ``/labels`` record.
        scale: network input size / recording size (0.5 for 640x480, 1 for 320x240).
        T_cam1_cam0: (4, 4) the rig's extrinsics (cam0 points -> cam1).
        num_keypoints: K.
        input_size: (height, width) of the network input; a box that is absent (null) or does
            not overlap the image by at least 1 px makes the frame a negative.

    Raises:
        ValueError: the label does not hold two cameras.
    """
    T = label.T_cam0_tip
    cams = label.cams
    if len(cams) != 2:
        raise ValueError(f"expected 2 cameras in 'cams', got {len(cams)}")
    T1 = np.asarray(T_cam1_cam0, dtype=np.float64) @ T
    Rs = [T[:3, :3], T1[:3, :3]]
    ts = [T[:3, 3], T1[:3, 3]]
    tip_uv = np.stack([scale_pixels(c.tip_uv, scale) for c in cams])
    tip_z = np.array([c.tip_z for c in cams], dtype=np.float64)
    tip_range = np.array([np.linalg.norm(t) for t in ts], dtype=np.float64)
    q = np.stack([q_xyzw_from_R(R) for R in Rs])
    ypr = np.stack([np.array(ypr_from_R(R), dtype=np.float64) for R in Rs])
    ypr_ray = np.stack([ray_ypr(R, t) for R, t in zip(Rs, ts, strict=True)])
    kps = []
    for c in cams:
        kp = _keypoints(c.keypoints_uvz, num_keypoints)
        kp[:, :2] = scale_pixels(kp[:, :2], scale)
        kps.append(kp)
    h, w = input_size
    boxes = np.full((2, 4), np.nan)
    has_box = np.zeros(2, dtype=bool)
    for i, c in enumerate(cams):
        # A box flagged box_outside_circle still holds the visible part of the hand: a positive.
        if c.box_xyxy is None or not np.all(np.isfinite(c.box_xyxy)):
            continue
        box = scale_pixels(c.box_xyxy.reshape(2, 2), scale).reshape(4)
        box = np.array(
            [max(box[0], -0.5), max(box[1], -0.5), min(box[2], w - 0.5), min(box[3], h - 0.5)]
        )
        if box[2] - box[0] >= 1.0 and box[3] - box[1] >= 1.0:
            boxes[i], has_box[i] = box, True
    return FrameTargets(has_box, boxes, tip_uv, tip_z, tip_range, q, ypr, ypr_ray, np.stack(kps), T)

"""Per-frame labels: poses interpolated to camera timestamps, eq. 2, projections, cleaning.

Pure functions of arrays; ``inspector.labelling.pipeline`` reads and writes the files.

For camera frame ``i`` at camera-clock time ``t_i``:

1. ``v_i = clock.vicon_from_camera(t_i)`` (the estimated clock model);
2. ``T_vicon_headset(v_i)`` and ``T_vicon_cb(v_i)`` by slerp / lerp between the bracketing Vicon
   samples (``geometry.interpolate_poses``);
3. eq. 2: ``T_cam0_tip = inv(T_headset_cam0) @ inv(T_vicon_headset) @ T_vicon_cb @ T_cb_tip``,
   and ``T_vicon_cam0 = T_vicon_headset @ T_headset_cam0``;
4. the hand cube, the keypoints, the tip and the controller's markers projected into both
   cameras (``T_cam1_tip = T_cam1_cam0 @ T_cam0_tip``), the 2D boxes, and the cleaning rules.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from inspector.geometry.transforms import (
    interpolate_poses,
    q_xyzw_from_R,
    se3_inverse,
    ypr_from_R,
)
from inspector.recording.records import CameraLabel, FrameLabel

from .cleaning import Cleaning, TrackingTimeline, clean_frames
from .clock import ClockModel
from .cube import (
    HAND_CUBE_TIP,
    TIP_KEYPOINTS,
    Boxes,
    CubeProjection,
    boxes_from_corners,
    project_points,
)

__all__ = ["Calibrations", "CameraLabels", "FrameLabels", "compute_labels", "eq2"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass
class Calibrations:
    """What the labeller estimated (or was given) before labelling frames.

    Attributes:
        T_headset_cam0: (4, 4) hand-eye transform (paper's T_H^Cam).
        T_cb_tip: (4, 4) tip offset (paper's T_CB^CT).
        clock: camera → Vicon clock model.
    """

    T_headset_cam0: FloatArray
    T_cb_tip: FloatArray
    clock: ClockModel


def eq2(
    T_headset_cam0: FloatArray,
    T_vicon_headset: FloatArray,
    T_vicon_cb: FloatArray,
    T_cb_tip: FloatArray,
) -> FloatArray:
    """Eq. 2 of the paper, batched: (N, 4, 4) ``T_cam0_tip``.

    Args:
        T_headset_cam0: (4, 4).
        T_vicon_headset: (N, 4, 4) at the frames' times.
        T_vicon_cb: (N, 4, 4) at the frames' times.
        T_cb_tip: (4, 4).
    """
    return se3_inverse(T_headset_cam0) @ se3_inverse(T_vicon_headset) @ T_vicon_cb @ T_cb_tip


@dataclass
class CameraLabels:
    """Labels of N frames in one camera.

    Attributes:
        T_cam_tip: (N, 4, 4) tip pose in this camera.
        cube: projection of the cube's corners (``HAND_CUBE_TIP`` or the caller's) (N, 8).
        boxes: 2D boxes (N).
        keypoints: projection of ``TIP_KEYPOINTS`` (N, 4); z in this camera.
        markers: projection of the CB markers (N, M) or None when their positions are unknown.
        tip_in_image: (N,) bool, the tip projects (valid) and lies inside the image bounds.
    """

    T_cam_tip: FloatArray
    cube: CubeProjection
    boxes: Boxes
    keypoints: CubeProjection
    markers: CubeProjection | None
    tip_in_image: NDArray[np.bool_]


@dataclass
class FrameLabels:
    """Labels of N camera frames (arrays; ``record(i)`` gives the ``/labels`` JSON of frame i).

    Attributes:
        frame_index: (N,) int64 image-pair indices.
        timestamp_ns: (N,) int64 camera-clock times.
        vicon_ns: (N,) int64 the same times on the Vicon clock.
        T_vicon_headset, T_vicon_cb: (N, 4, 4) interpolated Vicon poses.
        T_cam0_tip, T_vicon_cam0: (N, 4, 4).
        cams: labels in cam0 and cam1.
        cleaning: reasons and kept flags.
    """

    frame_index: IntArray
    timestamp_ns: IntArray
    vicon_ns: IntArray
    T_vicon_headset: FloatArray
    T_vicon_cb: FloatArray
    T_cam0_tip: FloatArray
    T_vicon_cam0: FloatArray
    cams: list[CameraLabels]
    cleaning: Cleaning

    def __len__(self) -> int:
        return int(self.frame_index.size)

    def record(self, i: int) -> FrameLabel:
        """The ``/labels`` record of frame i (``FrameLabel.to_json`` gives its JSON)."""
        T = self.T_cam0_tip[i]
        yaw, pitch, roll = ypr_from_R(T[:3, :3])
        cams = []
        for c in self.cams:
            kp_uv = np.where(c.keypoints.valid[i][:, None], c.keypoints.uv[i], np.nan)
            markers = (
                (np.zeros((0, 2)), np.zeros(0, dtype=bool))
                if c.markers is None
                else (
                    np.where(c.markers.valid[i][:, None], c.markers.uv[i], np.nan),
                    c.markers.valid[i].astype(bool),
                )
            )
            cams.append(
                CameraLabel(
                    tip_uv=kp_uv[0],
                    tip_z=float(c.keypoints.z[i, 0]),
                    tip_in_image=bool(c.tip_in_image[i]),
                    cube_uv=np.where(c.cube.valid[i][:, None], c.cube.uv[i], np.nan),
                    cube_valid=c.cube.valid[i].astype(bool),
                    box_xyxy=c.boxes.xyxy[i].astype(np.float64) if c.boxes.valid[i] else None,
                    box_valid=bool(c.boxes.valid[i]),
                    box_clipped=bool(c.boxes.clipped[i]),
                    box_outside_circle=bool(c.boxes.outside_circle[i]),
                    keypoints_uvz=np.concatenate([kp_uv, c.keypoints.z[i][:, None]], axis=1),
                    markers_uv=markers[0],
                    markers_valid=markers[1],
                )
            )
        return FrameLabel(
            frame_index=int(self.frame_index[i]),
            timestamp_ns=int(self.timestamp_ns[i]),
            vicon_timestamp_ns=int(self.vicon_ns[i]),
            kept=bool(self.cleaning.kept[i]),
            reasons=tuple(self.cleaning.reasons[i]),
            T_cam0_tip=T,
            T_vicon_cam0=self.T_vicon_cam0[i],
            q_cam0_tip_xyzw=q_xyzw_from_R(T[:3, :3]),
            ypr_cam0_tip_rad=np.array([yaw, pitch, roll], dtype=np.float64),
            cams=tuple(cams),
        )


def _camera_labels(
    camera, T_cam_tip: FloatArray, markers_tip: FloatArray | None, cube_tip: FloatArray
) -> CameraLabels:
    cube = project_points(camera, T_cam_tip, cube_tip)
    keypoints = project_points(camera, T_cam_tip, TIP_KEYPOINTS)
    markers = None if markers_tip is None else project_points(camera, T_cam_tip, markers_tip)
    tip_ok = keypoints.valid[:, 0] & camera.in_image(np.nan_to_num(keypoints.uv[:, 0]))
    return CameraLabels(
        T_cam_tip=T_cam_tip,
        cube=cube,
        boxes=boxes_from_corners(camera, cube),
        keypoints=keypoints,
        markers=markers,
        tip_in_image=np.asarray(tip_ok, dtype=bool),
    )


def compute_labels(
    frame_index: IntArray,
    timestamp_ns: IntArray,
    rig,
    calib: Calibrations,
    headset: tuple[IntArray, FloatArray],
    controller: tuple[IntArray, FloatArray],
    timelines: list[TrackingTimeline],
    *,
    markers_cb: FloatArray | None = None,
    max_range_m: float = 1.0,
    reinit_frames: int = 20,
    cube_tip: FloatArray = HAND_CUBE_TIP,
) -> FrameLabels:
    """Labels N camera frames.

    Args:
        frame_index: (N,) int64 image-pair indices.
        timestamp_ns: (N,) int64 camera-clock times, strictly increasing.
        rig: the ``StereoRig`` of the capture.
        calib: hand-eye, tip and clock.
        headset: ((H,) int64 Vicon-clock times, (H, 4, 4) ``T_vicon_headset``).
        controller: ((C,) int64 Vicon-clock times, (C, 4, 4) ``T_vicon_cb``).
        timelines: tracking timelines of headset and controller (cleaning rules 2 and 3).
        markers_cb: (M, 3) CB marker positions in the cb frame, metres, or None.
        max_range_m, reinit_frames: cleaning parameters.
        cube_tip: (8, 3) box corners in the tip frame, metres (``cube.HAND_CUBE_TIP``, or an
            object's box from ``cube.cube_from_box``).
    """
    ts = np.asarray(timestamp_ns, dtype=np.int64)
    vicon_ns = calib.clock.vicon_from_camera(ts)
    T_vh, _ = interpolate_poses(headset[0], headset[1], vicon_ns)
    T_vcb, _ = interpolate_poses(controller[0], controller[1], vicon_ns)
    T_cam0_tip = eq2(calib.T_headset_cam0, T_vh, T_vcb, calib.T_cb_tip)
    T_vicon_cam0 = T_vh @ calib.T_headset_cam0
    markers_tip = None
    if markers_cb is not None and len(markers_cb):
        # Markers are rigid on CB; express them in the tip frame once: p_tip = inv(T_cb_tip) p_cb.
        m = np.asarray(markers_cb, dtype=np.float64).reshape(-1, 3)
        T_tip_cb = se3_inverse(calib.T_cb_tip)
        markers_tip = m @ T_tip_cb[:3, :3].T + T_tip_cb[:3, 3]
    cube_tip = np.asarray(cube_tip, dtype=np.float64)
    cam0 = _camera_labels(rig.cam0, T_cam0_tip, markers_tip, cube_tip)
    cam1 = _camera_labels(rig.cam1, rig.T_cam1_cam0 @ T_cam0_tip, markers_tip, cube_tip)
    cleaning = clean_frames(
        vicon_ns,
        np.linalg.norm(T_cam0_tip[:, :3, 3], axis=1),
        timelines,
        max_range_m=max_range_m,
        reinit_frames=reinit_frames,
    )
    return FrameLabels(
        frame_index=np.asarray(frame_index, dtype=np.int64),
        timestamp_ns=ts,
        vicon_ns=vicon_ns,
        T_vicon_headset=T_vh,
        T_vicon_cb=T_vcb,
        T_cam0_tip=T_cam0_tip,
        T_vicon_cam0=T_vicon_cam0,
        cams=[cam0, cam1],
        cleaning=cleaning,
    )

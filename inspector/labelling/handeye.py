"""Hand-eye calibration ``T_headset_cam0`` (the paper's ``T_H^Cam``) from paired poses.

The headset carries a Vicon constellation ``H`` and the camera ``cam0``; during the calibration
capture the headset looks at a static target from many poses. For view ``i`` Vicon gives
``T_vicon_headset[i]`` and the camera gives ``T_cam0_target[i]`` (chessboard PnP, see
``inspector.labelling.target``). The unknown ``X = T_headset_cam0`` satisfies

    T_vicon_target = T_vicon_headset[i] @ X @ T_cam0_target[i]     for every i,

the classical ``AX = XB`` problem, solved here with OpenCV's ``cv2.calibrateHandEye``. OpenCV's
names map onto ours as gripper = headset, base = vicon, target = target, cam = cam0, and its
output ``cam2gripper`` is ``T_headset_cam0``.

Choosing the method: every method OpenCV offers (TSAI, PARK, HORAUD, ANDREFF, DANIILIDIS) is run
and scored by the same measured quantity, the *target consistency*: with the right ``X`` the
target is static in the Vicon room, so each view's chessboard corners mapped to the room
(``T_vicon_headset[i] @ X @ T_cam0_target[i] @ corner``) coincide. The score is the RMS distance
of those mapped corners from their mean over views, in mm; it mixes rotation and translation
errors at the scale that matters (the target's distance) and needs no ground truth. The method
with the lowest score is chosen; the others' scores are reported so a person can see the margin.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from inspector.errors import CalibrationError
from inspector.geometry.transforms import rotation_angle, rotvec_from_R, se3, se3_apply, se3_inverse

__all__ = [
    "HAND_EYE_METHODS",
    "MIN_HAND_EYE_VIEWS",
    "HandEyeResult",
    "check_hand_eye_motion",
    "pose_error",
    "solve_hand_eye",
    "target_consistency",
]

FloatArray = NDArray[np.float64]

#: OpenCV's hand-eye solvers, by the name used in reports and metadata.
HAND_EYE_METHODS: dict[str, int] = {
    "TSAI": cv2.CALIB_HAND_EYE_TSAI,
    "PARK": cv2.CALIB_HAND_EYE_PARK,
    "HORAUD": cv2.CALIB_HAND_EYE_HORAUD,
    "ANDREFF": cv2.CALIB_HAND_EYE_ANDREFF,
    "DANIILIDIS": cv2.CALIB_HAND_EYE_DANIILIDIS,
}

#: AX = XB needs two motions about non-parallel axes, i.e. at least three views.
MIN_HAND_EYE_VIEWS = 3
#: A relative rotation smaller than this carries no information about the axis (deg).
_MIN_MOTION_DEG = 2.0
#: Second singular value ratio of the motion axes below which all axes are taken as parallel.
_MIN_AXIS_SPREAD = 0.1


@dataclass
class HandEyeResult:
    """Outcome of ``solve_hand_eye``.

    Attributes:
        T_headset_cam0: (4, 4) float64, the chosen estimate.
        method: name of the chosen method (a key of ``HAND_EYE_METHODS``).
        scores_mm: target-consistency RMS per method, mm (lower is better); NaN where a method
            failed.
        rot_rms_deg: per-view rotation spread of ``T_vicon_target`` about its mean, deg, for the
            chosen method (the paper's Table 1 "rotation" column).
        trans_rms_mm: per-view spread of the target origin in the Vicon room, mm (Table 1's
            "position" column).
        num_views: views used.
        estimates: every method's ``T_headset_cam0``.
    """

    T_headset_cam0: FloatArray
    method: str
    scores_mm: dict[str, float]
    rot_rms_deg: float
    trans_rms_mm: float
    num_views: int
    estimates: dict[str, FloatArray] = field(default_factory=dict)


def check_hand_eye_motion(T_vicon_headset: FloatArray, *, source: str = "hand-eye capture") -> None:
    """Raises CalibrationError unless the views constrain ``X``: >= 3 views, 2+ rotation axes.

    Args:
        T_vicon_headset: (N, 4, 4) headset poses of the views.
        source: what the poses came from (file name), for the message.
    """
    n = int(T_vicon_headset.shape[0])
    if n < MIN_HAND_EYE_VIEWS:
        raise CalibrationError(
            f"hand-eye calibration found {n} usable views, needs at least {MIN_HAND_EYE_VIEWS} "
            "(headset poses with the target detected)",
            path=source,
        )
    R = T_vicon_headset[:, :3, :3]
    rel = rotvec_from_R(np.swapaxes(R[:1], -1, -2) @ R[1:])  # motions from view 0
    ang = np.linalg.norm(rel, axis=-1)
    moving = ang > np.deg2rad(_MIN_MOTION_DEG)
    distinct = 0
    if np.any(moving):
        axes = rel[moving] / ang[moving, None]
        s = np.linalg.svd(axes, compute_uv=False)
        distinct = 1 + int(s.shape[0] > 1 and s[1] / s[0] > _MIN_AXIS_SPREAD)
    if distinct < 2:
        raise CalibrationError(
            f"hand-eye calibration poses are degenerate: {n} views, {int(moving.sum())} of them "
            f"rotated by more than {_MIN_MOTION_DEG:g} deg from the first, about {distinct} "
            "distinct axis; needs rotations about at least 2 non-parallel axes",
            path=source,
        )


def target_consistency(
    T_vicon_headset: FloatArray,
    T_cam0_target: FloatArray,
    T_headset_cam0: FloatArray,
    target_points: FloatArray,
) -> tuple[float, float, float]:
    """How static the target is in the Vicon room under a hand-eye estimate.

    Args:
        T_vicon_headset: (N, 4, 4) headset poses of the views.
        T_cam0_target: (N, 4, 4) target poses in cam0 of the same views.
        T_headset_cam0: (4, 4) candidate hand-eye transform.
        target_points: (P, 3) points on the target (e.g. chessboard corners), metres, target frame.

    Returns:
        (corner RMS mm, rotation RMS deg, origin RMS mm) of the views' ``T_vicon_target`` about
        their mean.
    """
    T_vt = T_vicon_headset @ T_headset_cam0 @ T_cam0_target
    pts = se3_apply(T_vt, target_points)  # (N, P, 3)
    corner_rms = float(np.sqrt(np.mean(np.sum((pts - pts.mean(axis=0)) ** 2, axis=-1))))
    R_mean = Rotation.from_matrix(T_vt[:, :3, :3]).mean().as_matrix()
    rot_rms = float(np.sqrt(np.mean(rotation_angle(R_mean, T_vt[:, :3, :3]) ** 2)))
    t = T_vt[:, :3, 3]
    origin_rms = float(np.sqrt(np.mean(np.sum((t - t.mean(axis=0)) ** 2, axis=-1))))
    return corner_rms * 1e3, float(np.rad2deg(rot_rms)), origin_rms * 1e3


def solve_hand_eye(
    T_vicon_headset: FloatArray,
    T_cam0_target: FloatArray,
    *,
    target_points: FloatArray | None = None,
    method: str = "auto",
    source: str = "hand-eye capture",
) -> HandEyeResult:
    """Solves ``AX = XB`` for ``X = T_headset_cam0`` with every OpenCV method; keeps the best.

    Args:
        T_vicon_headset: (N, 4, 4) float64 ``T_vicon_headset`` of each view (Vicon).
        T_cam0_target: (N, 4, 4) float64 ``T_cam0_target`` of each view (PnP).
        target_points: (P, 3) points of the target, metres, target frame, for the score; default
            a 0.3 m square around the target origin.
        method: ``"auto"`` (lowest target-consistency score) or a key of ``HAND_EYE_METHODS``.
        source: file name for error messages.

    Raises:
        CalibrationError: fewer than 3 views, degenerate motion, or every method failed.
    """
    T_vh = np.asarray(T_vicon_headset, dtype=np.float64)
    T_ct = np.asarray(T_cam0_target, dtype=np.float64)
    if T_vh.shape != T_ct.shape or T_vh.ndim != 3 or T_vh.shape[1:] != (4, 4):
        raise CalibrationError(
            f"hand-eye calibration needs paired (N, 4, 4) poses, got {T_vh.shape} and {T_ct.shape}",
            path=source,
        )
    if method != "auto" and method not in HAND_EYE_METHODS:
        raise CalibrationError(
            f"unknown hand-eye method {method!r}; expected 'auto' or one of "
            f"{', '.join(HAND_EYE_METHODS)}",
            path=source,
        )
    check_hand_eye_motion(T_vh, source=source)
    if target_points is None:
        g = np.array([-0.15, 0.15])
        target_points = np.array([[x, y, 0.0] for x in g for y in g])
    methods = HAND_EYE_METHODS if method == "auto" else {method: HAND_EYE_METHODS[method]}
    estimates: dict[str, FloatArray] = {}
    scores: dict[str, float] = {}
    for name, flag in methods.items():
        try:
            # One 3x3 / 3x1 array per pose: the sequences of matrices cv2's signature names.
            R, t = cv2.calibrateHandEye(
                list(T_vh[:, :3, :3]),
                list(T_vh[:, :3, 3].reshape(-1, 3, 1)),
                list(T_ct[:, :3, :3]),
                list(T_ct[:, :3, 3].reshape(-1, 3, 1)),
                method=flag,
            )
        except cv2.error:
            scores[name] = float("nan")
            continue
        R = np.asarray(R, dtype=np.float64)
        if not np.all(np.isfinite(R)) or not np.all(np.isfinite(t)):
            scores[name] = float("nan")
            continue
        # Re-orthonormalise: some solvers return a slightly non-orthogonal matrix.
        U, _, Vt = np.linalg.svd(R)
        R = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
        X = se3(R, np.asarray(t, dtype=np.float64).reshape(3))
        estimates[name] = X
        scores[name] = target_consistency(T_vh, T_ct, X, target_points)[0]
    finite = {k: v for k, v in scores.items() if np.isfinite(v)}
    if not finite:
        raise CalibrationError(
            f"every hand-eye method failed on {T_vh.shape[0]} views", path=source
        )
    best = min(finite, key=finite.__getitem__)
    _, rot_rms, origin_rms = target_consistency(T_vh, T_ct, estimates[best], target_points)
    return HandEyeResult(
        T_headset_cam0=estimates[best],
        method=best,
        scores_mm=scores,
        rot_rms_deg=rot_rms,
        trans_rms_mm=origin_rms,
        num_views=int(T_vh.shape[0]),
        estimates=estimates,
    )


def pose_error(T_est: FloatArray, T_true: FloatArray) -> tuple[float, float]:
    """(rotation error deg, translation error mm) between two (4, 4) transforms ``T_a_b``."""
    rot = float(np.rad2deg(rotation_angle(T_est[:3, :3], T_true[:3, :3])))
    D = se3_inverse(T_true) @ T_est
    return rot, float(np.linalg.norm(D[:3, 3]) * 1e3)

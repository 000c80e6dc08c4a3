"""The one place that converts between libraries' conventions.

- Quaternion order: scipy, Rerun and Foxglove use (x, y, z, w); viser uses (w, x, y, z).
- Transforms on the wire: JSON fields hold a 4x4 transform as a 16-float row-major list.
- Foxglove's ``Pose`` JSON form: ``{"position": {x, y, z}, "orientation": {x, y, z, w}}``.
- Camera axes: every camera frame here is OpenCV's (x right, y down, z forward), which Rerun
  calls ``RDF`` (``rr.ViewCoordinates.RDF``) and viser's camera frustums also use.

This module imports no viewer library: it returns plain numpy arrays, tuples and dicts that the
view code passes to ``rr.Transform3D``, ``viser`` scene handles or Foxglove messages.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .camera import CameraModelError, FisheyeCamera, PinholeCamera
from .fisheye624 import Fisheye624Camera
from .transforms import R_from_q_xyzw, q_xyzw_from_R, se3

__all__ = [
    "RERUN_CAMERA_XYZ",
    "T_from_foxglove_pose",
    "T_from_list",
    "T_from_rerun",
    "T_from_viser",
    "T_to_list",
    "camera_from_foxglove_calibration",
    "foxglove_calibration_from_camera",
    "foxglove_pose_from_T",
    "q_wxyz_from_q_xyzw",
    "q_xyzw_from_q_wxyz",
    "rerun_from_T",
    "viser_from_T",
]

FloatArray = NDArray[np.float64]

#: Rerun's name (``rr.ViewCoordinates.RDF``) for the OpenCV camera axes used by cam0 and cam1.
RERUN_CAMERA_XYZ = "RDF"


def q_wxyz_from_q_xyzw(q_xyzw: ArrayLike) -> FloatArray:
    """Reorders (..., 4) quaternions from (x, y, z, w) to (w, x, y, z)."""
    q = np.asarray(q_xyzw, dtype=np.float64)
    if q.shape[-1:] != (4,):
        raise ValueError(f"q_xyzw: expected shape (..., 4), got {q.shape}")
    return np.roll(q, 1, axis=-1)


def q_xyzw_from_q_wxyz(q_wxyz: ArrayLike) -> FloatArray:
    """Reorders (..., 4) quaternions from (w, x, y, z) to (x, y, z, w)."""
    q = np.asarray(q_wxyz, dtype=np.float64)
    if q.shape[-1:] != (4,):
        raise ValueError(f"q_wxyz: expected shape (..., 4), got {q.shape}")
    return np.roll(q, -1, axis=-1)


# --------------------------------------------------------------------------------------------
# viser: (wxyz, position)


def viser_from_T(T: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """(..., 4, 4) ``T_parent_child`` to viser's ``(wxyz (..., 4), position (..., 3))``.

    viser scene nodes take ``wxyz`` and ``position`` of the child in the parent frame.
    """
    T = np.asarray(T, dtype=np.float64)
    return q_wxyz_from_q_xyzw(q_xyzw_from_R(T[..., :3, :3])), T[..., :3, 3].copy()


def T_from_viser(wxyz: ArrayLike, position: ArrayLike) -> FloatArray:
    """viser's (..., 4) ``wxyz`` and (..., 3) ``position`` to (..., 4, 4) ``T_parent_child``."""
    return se3(R_from_q_xyzw(q_xyzw_from_q_wxyz(wxyz)), position)


# --------------------------------------------------------------------------------------------
# Rerun: translation + quaternion (xyzw)


def rerun_from_T(T: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """(..., 4, 4) ``T_parent_child`` to ``(translation (..., 3), q_xyzw (..., 4))`` for Rerun.

    Pass as ``rr.Transform3D(translation=translation, quaternion=rr.Quaternion(xyzw=q_xyzw))``
    (or the batched ``rr.InstancePoses3D``); Rerun's transforms map child to parent, like ours.
    """
    T = np.asarray(T, dtype=np.float64)
    return T[..., :3, 3].copy(), q_xyzw_from_R(T[..., :3, :3])


def T_from_rerun(translation: ArrayLike, q_xyzw: ArrayLike) -> FloatArray:
    """Rerun's (..., 3) translation and (..., 4) xyzw quaternion to (..., 4, 4) transforms."""
    return se3(R_from_q_xyzw(q_xyzw), translation)


# --------------------------------------------------------------------------------------------
# Foxglove: Pose {position, orientation (xyzw)}


def foxglove_pose_from_T(T: ArrayLike) -> dict[str, dict[str, float]]:
    """One (4, 4) ``T_parent_child`` to Foxglove's ``Pose`` in JSON form.

    Returns:
        ``{"position": {"x", "y", "z"}, "orientation": {"x", "y", "z", "w"}}``, floats (metres).
        The same field names as ``foxglove_schemas_protobuf.Pose``, so
        ``Pose(position=Vector3(**d["position"]), orientation=Quaternion(**d["orientation"]))``.
    """
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"T: expected shape (4, 4), got {T.shape}")
    x, y, z, w = (float(v) for v in q_xyzw_from_R(T[:3, :3]))
    px, py, pz = (float(v) for v in T[:3, 3])
    return {
        "position": {"x": px, "y": py, "z": pz},
        "orientation": {"x": x, "y": y, "z": z, "w": w},
    }


def T_from_foxglove_pose(pose: Mapping[str, Any] | Any) -> FloatArray:
    """Foxglove ``Pose`` (JSON dict or protobuf message with position/orientation) to (4, 4)."""

    def get(obj: Any, key: str) -> Any:
        if isinstance(obj, Mapping):
            if key not in obj:
                raise ValueError(f"Foxglove pose: missing field {key!r}")
            return obj[key]
        if not hasattr(obj, key):
            raise ValueError(f"Foxglove pose: missing field {key!r}")
        return getattr(obj, key)

    p = get(pose, "position")
    o = get(pose, "orientation")
    t = [float(get(p, k)) for k in "xyz"]
    q = [float(get(o, k)) for k in "xyzw"]
    return se3(R_from_q_xyzw(q), t)


# --------------------------------------------------------------------------------------------
# 16-float row-major lists (JSON)


def T_to_list(T: ArrayLike) -> list[float]:
    """(4, 4) transform to a 16-float row-major list (the JSON form used in recordings)."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"T: expected shape (4, 4), got {T.shape}")
    return [float(v) for v in T.reshape(16)]


def T_from_list(
    values: Sequence[float] | ArrayLike, *, name: str = "T", atol: float = 1e-6
) -> FloatArray:
    """16-float row-major list to a (4, 4) float64 rigid transform, checked.

    Args:
        values: 16 numbers, row-major.
        name: what the list is (a field name), used in error messages.
        atol: tolerance on the last row being (0, 0, 0, 1) and the rotation being orthonormal.

    Raises:
        ValueError: wrong length, non-finite values, or not a rigid transform; the message names
            ``name``.
    """
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected 16 numbers (row-major 4x4), got {values!r}") from exc
    if arr.shape == (4, 4):
        arr = arr.reshape(16)
    if arr.shape != (16,):
        raise ValueError(f"{name}: expected 16 numbers (row-major 4x4), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: transform has non-finite values")
    T = arr.reshape(4, 4)
    # Plain max-abs checks: np.allclose costs ~100 us a call, and poses are written at 500 Hz.
    if np.abs(T[3] - _LAST_ROW).max() > atol:
        raise ValueError(f"{name}: last row must be [0, 0, 0, 1], got {T[3].tolist()}")
    R = T[:3, :3]
    if np.abs(R.T @ R - _EYE3).max() > atol or np.linalg.det(R) < 0:
        raise ValueError(f"{name}: upper-left 3x3 is not a rotation matrix")
    return T.copy()


_LAST_ROW = np.array([0.0, 0.0, 0.0, 1.0])
_EYE3 = np.eye(3)


# --------------------------------------------------------------------------------------------
# Foxglove CameraCalibration (ROS sensor_msgs/CameraInfo layout)


def foxglove_calibration_from_camera(
    camera: FisheyeCamera | Fisheye624Camera | PinholeCamera, *, frame_id: str
) -> dict[str, Any]:
    """Fields of ``foxglove.CameraCalibration`` for a camera (all but ``timestamp``).

    ``CameraCalibration(timestamp=..., **fields)`` builds the message. A Kannala-Brandt camera
    becomes ``distortion_model="kannala_brandt"`` with ``D = [k1, k2, k3, k4]`` (Foxglove's
    model; a 6-coefficient camera carries all six, of which Foxglove reads the first four). A
    Fisheye624 camera becomes ``distortion_model="fisheye624"`` with the 12 coefficients
    ``[k0..k5, p0, p1, s0..s3]``: Foxglove's schema has no such model (its ``fisheye62`` has
    four radial terms), so this is a project name, and the recording's calibration metadata holds
    the full model. A pinhole camera gets ``distortion_model=""`` and empty D. K and R are 9
    row-major floats, P 12 (``[K | 0]``: a monocular camera, no rectification). theta_max has no
    Foxglove field: the recording keeps it in the calibration metadata (recordings/README.md).
    """
    if isinstance(camera, FisheyeCamera | Fisheye624Camera):
        model, D = camera.model, [float(v) for v in camera.D]
    elif isinstance(camera, PinholeCamera):
        model, D = "", []
    else:
        raise TypeError(
            "expected FisheyeCamera, Fisheye624Camera or PinholeCamera, "
            f"got {type(camera).__name__}"
        )
    K = camera.K
    P = np.c_[K, np.zeros(3)]
    return {
        "frame_id": frame_id,
        "width": camera.width,
        "height": camera.height,
        "distortion_model": model,
        "D": D,
        "K": [float(v) for v in K.reshape(9)],
        "R": [float(v) for v in np.eye(3).reshape(9)],
        "P": [float(v) for v in P.reshape(12)],
    }


def camera_from_foxglove_calibration(
    calibration: Mapping[str, Any] | Any, *, theta_max: float | None = None
) -> FisheyeCamera | Fisheye624Camera | PinholeCamera:
    """Camera from a ``foxglove.CameraCalibration`` (protobuf message or dict of its fields).

    Args:
        calibration: the message or mapping (``width``, ``height``, ``distortion_model``, ``D``,
            ``K``).
        theta_max: valid incidence limit, radians; required for ``kannala_brandt``; for
            ``fisheye624`` None derives it (``fisheye624.default_theta_max``).

    Raises:
        CameraModelError: a missing or malformed field (``field`` names it) or an unsupported
            distortion model.
    """

    def get(key: str) -> Any:
        if isinstance(calibration, Mapping):
            if key not in calibration:
                raise CameraModelError("missing field in CameraCalibration", field=key)
            return calibration[key]
        if not hasattr(calibration, key):
            raise CameraModelError("missing field in CameraCalibration", field=key)
        return getattr(calibration, key)

    K = np.asarray(list(get("K")), dtype=np.float64)
    if K.shape != (9,):
        raise CameraModelError(f"expected 9 numbers, got {K.shape[0]}", field="K")
    fx, cx, fy, cy = K[0], K[2], K[4], K[5]
    width, height = int(get("width")), int(get("height"))
    model = get("distortion_model")
    if model == "kannala_brandt":
        D = [float(v) for v in get("D")]
        if len(D) not in (4, 6):
            raise CameraModelError(
                f"kannala_brandt needs 4 (or 6) numbers, got {len(D)}", field="D"
            )
        if theta_max is None:
            raise CameraModelError("theta_max is required for a kannala_brandt camera")
        return FisheyeCamera(width, height, fx, fy, cx, cy, tuple(D), theta_max)
    if model == Fisheye624Camera.model:
        D = [float(v) for v in get("D")]
        if len(D) != 12:
            raise CameraModelError(
                f"fisheye624 needs 12 numbers (k0..k5, p0, p1, s0..s3), got {len(D)}", field="D"
            )
        return Fisheye624Camera(width, height, fx, fy, cx, cy, D[:6], D[6:8], D[8:], theta_max)
    if model in ("", "none"):
        return PinholeCamera(width, height, fx, fy, cx, cy)
    raise CameraModelError(
        f"unsupported distortion model {model!r} (expected 'kannala_brandt' or 'fisheye624')",
        field="distortion_model",
    )

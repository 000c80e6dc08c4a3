"""Stereo rig: two fisheye cameras (any ``CameraModel``) with the transform between them, and
triangulation.

``cam0`` is the left camera and the reference frame of every label; ``T_cam0_cam1`` maps points in
cam1's frame into cam0's, so cam1's optical centre in cam0 is ``T_cam0_cam1[:3, 3]``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .camera import CameraModelError, FisheyeCamera
from .camera_model import CameraModel, fisheye_from_dict
from .conventions import T_from_list, T_to_list
from .transforms import R_from_ypr, se3, se3_apply, se3_inverse

__all__ = [
    "DEFAULT_BASELINE_M",
    "DEFAULT_PITCH_DOWN_DEG",
    "DEFAULT_TOE_OUT_DEG",
    "StereoProjection",
    "StereoRig",
    "Triangulation",
    "default_T_headset_cam0",
    "default_T_headset_cam1",
    "default_camera",
    "default_rig",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


class Triangulation(NamedTuple):
    """Result of ``StereoRig.triangulate``; unpacks as ``points, residual_m = ...``.

    Attributes:
        points: (N, 3) float64 points in cam0, metres; NaN rows where triangulation failed (a
            bearing outside its image circle, parallel rays, or the closest approach behind
            either camera).
        residual_m: (N,) float64 distance between the two rays at closest approach, metres (0 for
            exact correspondences); NaN where triangulation failed.
    """

    points: FloatArray
    residual_m: FloatArray

    @property
    def valid(self) -> BoolArray:
        """(N,) bool: rows that triangulated."""
        return np.isfinite(self.residual_m)


class StereoProjection(NamedTuple):
    """Projections of cam0-frame points into both cameras (each as ``CameraModel.project``).

    Attributes:
        uv0, uv1: (N, 2) float64 pixels in cam0 and cam1.
        valid0, valid1: (N,) bool, within each camera's theta_max.
    """

    uv0: FloatArray
    valid0: BoolArray
    uv1: FloatArray
    valid1: BoolArray


@dataclass(frozen=True, eq=False)
class StereoRig:
    """A calibrated stereo pair.

    Attributes:
        cam0: left camera (reference of every label): any ``CameraModel`` (Kannala-Brandt or
            Fisheye624; the two may differ).
        cam1: right camera.
        T_cam0_cam1: (4, 4) float64 rigid transform mapping cam1 points into cam0 (read-only).
    """

    cam0: CameraModel
    cam1: CameraModel
    T_cam0_cam1: FloatArray

    def __post_init__(self) -> None:
        T = T_from_list(np.asarray(self.T_cam0_cam1, dtype=np.float64), name="T_cam0_cam1")
        T.flags.writeable = False
        object.__setattr__(self, "T_cam0_cam1", T)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, StereoRig):
            return NotImplemented
        return (
            self.cam0 == other.cam0
            and self.cam1 == other.cam1
            and bool(np.array_equal(self.T_cam0_cam1, other.T_cam0_cam1))
        )

    # Unhashable (the pose is an array): defining __eq__ in the class body sets __hash__ to None.

    @property
    def T_cam1_cam0(self) -> FloatArray:
        """(4, 4) float64 inverse of ``T_cam0_cam1``."""
        return se3_inverse(self.T_cam0_cam1)

    @property
    def models(self) -> tuple[str, str]:
        """The cameras' model names (``kannala_brandt``, ``fisheye624``), cam0 then cam1."""
        return (self.cam0.model, self.cam1.model)

    @property
    def baseline_m(self) -> float:
        """Distance between the optical centres, metres."""
        return float(np.linalg.norm(self.T_cam0_cam1[:3, 3]))

    def project_both(self, points_cam0: ArrayLike) -> StereoProjection:
        """Projects (N, 3) cam0-frame points (metres) into both cameras."""
        p0 = np.asarray(points_cam0, dtype=np.float64)
        uv0, valid0 = self.cam0.project(p0)
        uv1, valid1 = self.cam1.project(se3_apply(self.T_cam1_cam0, p0))
        return StereoProjection(uv0, valid0, uv1, valid1)

    def triangulate(self, uv0: ArrayLike, uv1: ArrayLike) -> Triangulation:
        """Triangulates corresponding pixels by the midpoint of the rays' closest approach.

        Each pixel is unprojected to a bearing (cam1's rotated into cam0); the two rays
        ``s b0`` and ``c1 + u b1`` are solved in closed form for the closest pair of points, and
        the result is their midpoint. This works for any incidence (including beyond 90°, where a
        pinhole DLT breaks down) and returns the gap between the rays as a residual in metres.

        Args:
            uv0: (N, 2) pixels in cam0.
            uv1: (N, 2) matching pixels in cam1.

        Returns:
            ``Triangulation(points, residual_m)``: (N, 3) in cam0, metres, and (N,), metres; rows
            that cannot be triangulated are NaN.
        """
        uv0 = np.asarray(uv0, dtype=np.float64)
        uv1 = np.asarray(uv1, dtype=np.float64)
        if uv0.shape != uv1.shape or uv0.ndim != 2 or uv0.shape[1] != 2:
            raise ValueError(f"uv0 and uv1 must both be (N, 2), got {uv0.shape} and {uv1.shape}")
        b0, valid0 = self.cam0.unproject(uv0)
        b1_cam1, valid1 = self.cam1.unproject(uv1)
        R, c1 = self.T_cam0_cam1[:3, :3], self.T_cam0_cam1[:3, 3]
        b1 = b1_cam1 @ R.T
        # Minimise |s b0 - (c1 + u b1)|² with unit b0, b1: normal equations
        # [1, -c; c, -1] [s, u]^T = [b0.c1, b1.c1], c = b0.b1.
        c = np.einsum("ij,ij->i", b0, b1)
        d0 = b0 @ c1
        d1 = b1 @ c1
        denom = 1.0 - c * c
        ok = valid0 & valid1 & (denom > 1e-12)
        denom = np.where(ok, denom, 1.0)
        s = (d0 - c * d1) / denom
        u = (c * d0 - d1) / denom
        ok &= (s > 0.0) & (u > 0.0)
        p0 = s[:, None] * b0
        p1 = c1 + u[:, None] * b1
        points = np.where(ok[:, None], 0.5 * (p0 + p1), np.nan)
        residual = np.where(ok, np.linalg.norm(p0 - p1, axis=-1), np.nan)
        return Triangulation(points, residual)

    def scaled(self, width: int, height: int) -> StereoRig:
        """The same rig with both cameras sampled on a ``width`` x ``height`` grid."""
        return StereoRig(
            self.cam0.scaled(width, height), self.cam1.scaled(width, height), self.T_cam0_cam1
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form: ``{"cam0": {...}, "cam1": {...}, "T_cam0_cam1": [16 floats]}``.

        The transform is row-major (``conventions.T_to_list``).
        """
        return {
            "cam0": self.cam0.to_dict(),
            "cam1": self.cam1.to_dict(),
            "T_cam0_cam1": T_to_list(self.T_cam0_cam1),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> StereoRig:
        """Inverse of ``to_dict``.

        Raises:
            CameraModelError: a field is missing or bad; ``field`` names it (``"cam1.fx"``,
                ``"T_cam0_cam1"``).
        """
        if not isinstance(d, Mapping):
            raise CameraModelError(f"expected a mapping for the rig, got {type(d).__name__}")
        for key in ("cam0", "cam1", "T_cam0_cam1"):
            if key not in d:
                raise CameraModelError("missing field in rig description", field=key)
        cam0 = fisheye_from_dict(d["cam0"], prefix="cam0.")
        cam1 = fisheye_from_dict(d["cam1"], prefix="cam1.")
        try:
            T = T_from_list(d["T_cam0_cam1"], name="T_cam0_cam1")
        except ValueError as exc:
            raise CameraModelError(str(exc), field="T_cam0_cam1") from None
        return cls(cam0, cam1, T)


# --------------------------------------------------------------------------------------------
# Default rig

#: Project Aria SLAM camera intrinsics (approximate KB4 fit quoted in issue 2).
_ARIA_SLAM_F_PX = 241.5
_ARIA_SLAM_C_PX = (318.4, 237.4)
_ARIA_SLAM_KB4 = (-0.0254, 0.0955, -0.0650, 0.0113)
#: Incidence at which the image circle passes just outside the farthest image corner: the pixel
#: edge (639.5, 479.5) lies 402.2 px from the principal point, theta_d = 402.2 / 241.5 = 1.665,
#: which the KB4 polynomial reaches at theta = 100.9°. 102° leaves a small margin, so every pixel
#: of the 640x480 image is inside the circle (the lens covers the sensor, as on Aria), and
#: theta_d(theta) is still increasing there (it is on all of [0, pi] for these coefficients).
_ARIA_SLAM_THETA_MAX = float(np.radians(102.0))

DEFAULT_BASELINE_M = 0.10
DEFAULT_PITCH_DOWN_DEG = 20.0
DEFAULT_TOE_OUT_DEG = 1.0


def default_camera() -> FisheyeCamera:
    """One 640x480 fisheye camera modelled on Project Aria's SLAM (tracking) cameras.

    Numbers (approximations, from the Aria SLAM camera calibration values quoted in issue 2):
    f = 241.5 px, c = (318.4, 237.4) px, KB4 D = [-0.0254, 0.0955, -0.0650, 0.0113]. With these,
    the half-width of 320 px is theta_d = 1.325 -> theta = 75.4°, i.e. about 151° horizontal FOV;
    the half-height 240 px -> 56.1°, about 112° vertical. theta_max = 102° (derivation at
    ``_ARIA_SLAM_THETA_MAX``) puts every pixel inside the calibrated circle.
    """
    cx, cy = _ARIA_SLAM_C_PX
    f = _ARIA_SLAM_F_PX
    return FisheyeCamera(640, 480, f, f, cx, cy, _ARIA_SLAM_KB4, _ARIA_SLAM_THETA_MAX)


def _T_headset_cam(x_m: float, yaw_deg: float, pitch_down_deg: float) -> FloatArray:
    R = R_from_ypr(np.radians(yaw_deg), -np.radians(pitch_down_deg), 0.0)
    return se3(R, np.array([x_m, 0.0, 0.0]))


def default_T_headset_cam0(
    *,
    baseline_m: float = DEFAULT_BASELINE_M,
    pitch_down_deg: float = DEFAULT_PITCH_DOWN_DEG,
    toe_out_deg: float = DEFAULT_TOE_OUT_DEG,
) -> FloatArray:
    """Mounting of cam0 on a level headset frame, for the simulator.

    The headset frame here has OpenCV-like axes (x right, y down, z forward, level when the head
    is upright) and its origin midway between the optical centres. cam0 sits at
    (-baseline/2, 0, 0), yawed ``toe_out_deg`` to the left and pitched ``pitch_down_deg`` down
    (``R_from_ypr(-toe_out, -pitch_down, 0)``), so it looks at the hands in front of the user as
    on standalone headsets.

    Returns:
        (4, 4) float64 ``T_headset_cam0``.
    """
    return _T_headset_cam(-baseline_m / 2.0, -toe_out_deg, pitch_down_deg)


def default_T_headset_cam1(
    *,
    baseline_m: float = DEFAULT_BASELINE_M,
    pitch_down_deg: float = DEFAULT_PITCH_DOWN_DEG,
    toe_out_deg: float = DEFAULT_TOE_OUT_DEG,
) -> FloatArray:
    """Mounting of cam1 (mirror of ``default_T_headset_cam0``: at +baseline/2, yawed right)."""
    return _T_headset_cam(baseline_m / 2.0, toe_out_deg, pitch_down_deg)


def default_rig(
    *,
    baseline_m: float = DEFAULT_BASELINE_M,
    pitch_down_deg: float = DEFAULT_PITCH_DOWN_DEG,
    toe_out_deg: float = DEFAULT_TOE_OUT_DEG,
) -> StereoRig:
    """The default stereo rig: two ``default_camera()`` cameras, cam1 to the right of cam0.

    Both face forward, pitched down 20° on the headset (``default_T_headset_cam0/1``), each
    yawed out by 1° about the headset's vertical (a 2° relative rotation; 1.88° between the
    pitched optical axes), 10 cm apart: within the 6–12 cm of headset
    tracking cameras, and nearly parallel so both see the hand. The two cameras share the same
    (approximate Aria SLAM) intrinsics. Project Aria's real SLAM cameras are toed out much more;
    this rig keeps the paper's setting (both cameras see the hand in front of the user).

    Returns:
        StereoRig with ``T_cam0_cam1 = inv(T_headset_cam0) @ T_headset_cam1``.
    """
    kw = {"baseline_m": baseline_m, "pitch_down_deg": pitch_down_deg, "toe_out_deg": toe_out_deg}
    T = se3_inverse(default_T_headset_cam0(**kw)) @ default_T_headset_cam1(**kw)
    cam = default_camera()
    return StereoRig(cam, cam, T)

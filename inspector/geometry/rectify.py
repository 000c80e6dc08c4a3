"""Pinhole views of fisheye cameras and stereo rectification.

A ``PinholeRemap`` resamples a fisheye image into a virtual pinhole camera sharing the fisheye's
optical centre but rotated by ``R_view_cam`` (view-frame vectors = ``R_view_cam @`` camera-frame
vectors). Straight 3D lines stay straight in it, and a cam-frame point projects into it with
``remap.project(points_cam)``, so views can draw 3D entities over the remapped image.

``stereo_rectify(rig)`` builds the pair of such views for the stereo rig with one common
orientation whose x axis runs along the baseline (Fusiello et al., "A compact algorithm for
rectification of stereo pairs", 2000): both virtual cameras share intrinsics, cam1's centre lies
on the rectified x axis, so corresponding points share an image row and disparity = f b / Z.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, TypeVar

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .camera import PinholeCamera
from .camera_model import CameraModel
from .rig import StereoRig
from .transforms import se3

__all__ = [
    "PinholeRemap",
    "StereoRectification",
    "pinhole_view",
    "rectify_image",
    "remap_tables",
    "stereo_rectify",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
#: The pixel type of an image OpenCV can remap (integer or floating); remapping keeps it.
_Pixel = TypeVar("_Pixel", bound=np.integer[Any] | np.floating[Any])


def remap_tables(
    fisheye: CameraModel, pinhole: PinholeCamera, R_view_cam: ArrayLike
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """``cv2.remap`` tables resampling a fisheye image into a rotated pinhole view.

    Args:
        fisheye: the source camera.
        pinhole: the virtual camera (its image size is the tables' size).
        R_view_cam: (3, 3) rotation from the fisheye camera frame to the view frame.

    Returns:
        ``(map_x, map_y)``: (pinhole.height, pinhole.width) float32 source pixel coordinates for
        every target pixel; -1 where the ray falls outside the fisheye's image circle or image
        (``cv2.remap`` with ``BORDER_CONSTANT`` then fills those with the border value).
    """
    R = np.asarray(R_view_cam, dtype=np.float64)
    rays_view = pinhole.ray_directions()
    rays_cam = rays_view @ R  # (R^T @ v) for each row vector v
    uv, valid = fisheye.project(rays_cam)
    valid &= fisheye.in_image(uv)
    map_x = np.where(valid, uv[..., 0], -1.0).astype(np.float32)
    map_y = np.where(valid, uv[..., 1], -1.0).astype(np.float32)
    return map_x, map_y


def rectify_image(
    image: NDArray[_Pixel],
    map_x: NDArray[np.float32],
    map_y: NDArray[np.float32],
    *,
    interpolation: int = cv2.INTER_LINEAR,
    border_value: float = 0.0,
) -> NDArray[_Pixel]:
    """Applies remap tables to an image (H, W) or (H, W, C) of any dtype cv2 accepts."""
    out = cv2.remap(
        np.ascontiguousarray(image),
        map_x,
        map_y,
        interpolation=interpolation,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=border_value,
    )
    return np.asarray(out, image.dtype)  # remap keeps the dtype


@dataclass(frozen=True, eq=False)
class PinholeRemap:
    """A virtual pinhole view of one fisheye camera.

    Attributes:
        fisheye: the source camera.
        pinhole: the virtual pinhole camera.
        R_view_cam: (3, 3) float64 rotation, fisheye camera frame -> view frame (read-only).
        map_x, map_y: (pinhole.height, pinhole.width) float32 ``cv2.remap`` tables.
    """

    fisheye: CameraModel
    pinhole: PinholeCamera
    R_view_cam: FloatArray
    map_x: NDArray[np.float32]
    map_y: NDArray[np.float32]

    @property
    def T_view_cam(self) -> FloatArray:
        """(4, 4) float64: the pure rotation ``R_view_cam`` as a transform (shared centre)."""
        return se3(self.R_view_cam, np.zeros(3))

    @property
    def valid_mask(self) -> BoolArray:
        """(height, width) bool: view pixels that see inside the fisheye image."""
        return self.map_x >= -0.5

    def apply(
        self,
        image: NDArray[_Pixel],
        *,
        interpolation: int = cv2.INTER_LINEAR,
        border_value: float = 0.0,
    ) -> NDArray[_Pixel]:
        """Resamples a fisheye image of ``fisheye.size`` into the view (``rectify_image`` args)."""
        if image.shape[:2] != (self.fisheye.height, self.fisheye.width):
            raise ValueError(
                f"image: expected {self.fisheye.height}x{self.fisheye.width} (HxW), "
                f"got {image.shape[0]}x{image.shape[1]}"
            )
        return rectify_image(
            image, self.map_x, self.map_y, interpolation=interpolation, border_value=border_value
        )

    def points_to_view(self, points_cam: ArrayLike) -> FloatArray:
        """(..., 3) points in the fisheye camera frame to the view frame (same units)."""
        return np.asarray(points_cam, dtype=np.float64) @ self.R_view_cam.T

    def project(self, points_cam: ArrayLike) -> tuple[FloatArray, BoolArray]:
        """(..., 3) fisheye-camera-frame points to view pixels: ``((..., 2), (...,) valid)``."""
        return self.pinhole.project(self.points_to_view(points_cam))

    def view_to_fisheye(self, uv_view: ArrayLike) -> tuple[FloatArray, BoolArray]:
        """(..., 2) view pixels to (..., 2) fisheye pixels and validity."""
        b, ok = self.pinhole.unproject(uv_view)
        uv, valid = self.fisheye.project(b @ self.R_view_cam)
        return uv, ok & valid

    def fisheye_to_view(self, uv_fisheye: ArrayLike) -> tuple[FloatArray, BoolArray]:
        """(..., 2) fisheye pixels to (..., 2) view pixels and validity (in front of the view)."""
        b, ok = self.fisheye.unproject(uv_fisheye)
        uv, valid = self.project(b)
        return uv, ok & valid


def _check_rotation(R: FloatArray) -> None:
    if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-9):
        raise ValueError(f"R_view_cam must be a (3, 3) rotation, got {R!r}")


def pinhole_view(
    fisheye: CameraModel,
    *,
    R_view_cam: ArrayLike | None = None,
    width: int | None = None,
    height: int | None = None,
    hfov_deg: float = 100.0,
) -> PinholeRemap:
    """A pinhole view of one fisheye camera (for views that need straight lines).

    Args:
        fisheye: the source camera.
        R_view_cam: (3, 3) rotation camera -> view; identity (same optical axis) when None.
        width, height: view size, pixels; the fisheye's size when None.
        hfov_deg: horizontal field of view of the view, degrees (square pixels, centred).
    """
    R = np.eye(3) if R_view_cam is None else np.asarray(R_view_cam, dtype=np.float64)
    _check_rotation(R)
    pinhole = PinholeCamera.from_fov(width or fisheye.width, height or fisheye.height, hfov_deg)
    map_x, map_y = remap_tables(fisheye, pinhole, R)
    R = R.copy()
    R.flags.writeable = False
    return PinholeRemap(fisheye, pinhole, R, map_x, map_y)


@dataclass(frozen=True, eq=False)
class StereoRectification:
    """Rectified pinhole views of a stereo rig.

    Attributes:
        left: view of cam0; its frame is ``rect0`` (``R_view_cam`` = ``R_rect0_cam0``).
        right: view of cam1; frame ``rect1``, same orientation as rect0, origin at cam1's centre.
        baseline_m: distance between the centres, metres; cam1 sits at (baseline_m, 0, 0) in rect0.
    """

    left: PinholeRemap
    right: PinholeRemap
    baseline_m: float

    @property
    def R_rect0_cam0(self) -> FloatArray:
        """(3, 3) float64 rotation cam0 -> rect0 (maps a cam0 point into the left view's frame)."""
        return self.left.R_view_cam

    @property
    def R_rect1_cam1(self) -> FloatArray:
        """(3, 3) float64 rotation cam1 -> rect1."""
        return self.right.R_view_cam

    @property
    def T_rect0_cam0(self) -> FloatArray:
        """(4, 4) float64 ``T_rect0_cam0`` (pure rotation)."""
        return self.left.T_view_cam

    @property
    def camera(self) -> PinholeCamera:
        """The shared pinhole intrinsics of both rectified views."""
        return self.left.pinhole

    def rectify(
        self, image0: NDArray[_Pixel], image1: NDArray[_Pixel]
    ) -> tuple[NDArray[_Pixel], NDArray[_Pixel]]:
        """Rectifies a (cam0, cam1) image pair: corresponding points then share a row."""
        return self.left.apply(image0), self.right.apply(image1)

    def project_cam0_points(self, points_cam0: ArrayLike) -> tuple[FloatArray, BoolArray]:
        """(..., 3) cam0-frame points to left rectified pixels ``((..., 2), (...,) valid)``."""
        return self.left.project(points_cam0)

    def depth_from_disparity(self, disparity_px: ArrayLike) -> FloatArray:
        """Depth along rect0's z, metres, from disparity u_left - u_right, pixels (> 0)."""
        d = np.asarray(disparity_px, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(d > 0.0, self.camera.fx * self.baseline_m / d, np.nan)

    def points_from_disparity(self, uv_left: ArrayLike, disparity_px: ArrayLike) -> FloatArray:
        """(N, 2) left rectified pixels and (N,) disparities to (N, 3) points in cam0, metres."""
        z = self.depth_from_disparity(disparity_px)
        b, _ = self.camera.unproject(uv_left)
        p_rect = b / b[..., 2:3] * z[..., None]
        return p_rect @ self.R_rect0_cam0  # R^T p for row vectors


def stereo_rectify(
    rig: StereoRig,
    *,
    width: int | None = None,
    height: int | None = None,
    hfov_deg: float = 100.0,
) -> StereoRectification:
    """Rectifies a fisheye stereo rig into two pinhole views with horizontal epipolar lines.

    The common orientation (rows of ``R_rect0_cam0``, in cam0 coordinates): x along the
    baseline from cam0's to cam1's centre; z the mean of the two optical axes made perpendicular
    to x; y = z x x (down, as the cameras' y). Both views get the same square-pixel pinhole
    intrinsics with the given horizontal FOV and centred principal point.

    Args:
        rig: the stereo rig (cam1 should be roughly to the right of cam0).
        width, height: rectified image size, pixels; cam0's size when None.
        hfov_deg: horizontal FOV of the rectified views, degrees.

    Returns:
        StereoRectification with remap tables for both cameras.
    """
    R_cam0_cam1 = rig.T_cam0_cam1[:3, :3]
    c1 = rig.T_cam0_cam1[:3, 3]
    baseline = float(np.linalg.norm(c1))
    if baseline <= 0.0:
        raise ValueError("stereo rig has zero baseline; cannot rectify")
    x = c1 / baseline
    mean_z = np.array([0.0, 0.0, 1.0]) + R_cam0_cam1[:, 2]
    z = mean_z - (mean_z @ x) * x
    nz = np.linalg.norm(z)
    if nz < 1e-6:
        raise ValueError("baseline is parallel to the optical axes; cannot rectify sideways")
    z /= nz
    y = np.cross(z, x)
    R_rect0_cam0 = np.stack([x, y, z])
    R_rect1_cam1 = R_rect0_cam0 @ R_cam0_cam1
    w = width or rig.cam0.width
    h = height or rig.cam0.height
    left = pinhole_view(rig.cam0, R_view_cam=R_rect0_cam0, width=w, height=h, hfov_deg=hfov_deg)
    right = pinhole_view(rig.cam1, R_view_cam=R_rect1_cam1, width=w, height=h, hfov_deg=hfov_deg)
    return StereoRectification(left, right, baseline)

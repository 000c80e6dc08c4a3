"""From pixels (and a depth) back to 3D points, with one validity rule; pixel rescaling.

Everything here works through a camera's ``unproject(uv) -> (bearings, valid)`` only, so it
serves any camera model that offers it (Kannala-Brandt ``FisheyeCamera``, ``PinholeCamera``, or
any other with the same interface).

The rule (``lift_tip``), checked in this order; the first that fails names the flag:

1. ``non_finite``: a pixel coordinate or the depth is NaN or infinite;
2. ``outside_fov``: the pixel is outside the camera's valid field of view (``unproject``'s
   ``valid``: for a fisheye, outside the calibrated image circle, where no bearing is trusted);
3. ``behind_camera``: the depth is not positive, or (for a depth along the optical axis ``z``)
   the bearing does not look forward (incidence >= 90 degrees minus ``min_bz``, where a ``z``
   names no point or one arbitrarily far away: grazing incidence);
4. ``too_far``: the point is more than ``max_range_m`` from the camera (no hand-held controller is;
   the paper's cleaning drops labels beyond 1 m).

Where a flag is raised the point is still returned when it is finite (so a viewer can show what
was predicted) but ``valid`` is False; callers count it as a miss, never drop it silently.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "LIFT_FLAGS",
    "MAX_RANGE_M",
    "MIN_BZ",
    "LiftedPoints",
    "UnprojectingCamera",
    "lift_tip",
    "scale_pixels",
    "unproject_range",
    "unproject_uvz",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Flag names, by code: ``LiftedPoints.flags`` holds indices into this tuple (0 = valid).
LIFT_FLAGS: tuple[str, ...] = ("", "non_finite", "outside_fov", "behind_camera", "too_far")
#: Farthest plausible tip from a camera, metres (labels beyond 1 m are dropped by the cleaning).
MAX_RANGE_M = 1.5
#: Smallest forward component of a bearing for a z depth (cos 87 deg): beyond, a 1 mm depth error
#: moves the point by more than 19 mm sideways.
MIN_BZ = float(np.cos(np.radians(87.0)))


class UnprojectingCamera(Protocol):
    """What lifting needs from a camera: the ``unproject`` of ``camera_model.CameraModel`` (so
    any ``CameraModel``, Kannala-Brandt, Fisheye624 or pinhole, serves)."""

    def unproject(self, uv: ArrayLike) -> tuple[FloatArray, BoolArray]:
        """(..., 2) pixels to (..., 3) unit bearings in the camera frame and (...,) validity."""
        ...


class LiftedPoints(NamedTuple):
    """Points lifted from pixels and depths.

    Attributes:
        points: (..., 3) float64, metres, camera frame; NaN where not computable (non-finite
            input, no forward bearing for a z depth).
        flags: (...,) int8 codes into ``LIFT_FLAGS`` (0: valid).
    """

    points: FloatArray
    flags: NDArray[np.int8]

    @property
    def valid(self) -> BoolArray:
        """(...,) bool: the point passed every check."""
        return self.flags == 0

    def flag_names(self) -> list[str]:
        """The flag name of each point, flattened ("" where valid)."""
        return [LIFT_FLAGS[int(f)] for f in np.asarray(self.flags).reshape(-1)]


def scale_pixels(uv: ArrayLike, scale: ArrayLike) -> FloatArray:
    """Pixel coordinates from one image size to another: ``(uv + 0.5) * scale - 0.5``.

    Pixel-centre convention (the centre of the top-left pixel is (0, 0), the image spans
    [-0.5, W - 0.5]): a 640x480 image downscaled to 320x240 has ``scale = 0.5``; going back is
    ``scale = 2``.

    Args:
        uv: (..., 2) pixels (or (..., 2k) for k points, with a scalar ``scale``).
        scale: new size / old size, a scalar or (2,) per axis (x, y).

    Returns:
        float64 array of ``uv``'s shape, pixels of the new size.
    """
    return (np.asarray(uv, dtype=np.float64) + 0.5) * np.asarray(scale, dtype=np.float64) - 0.5


def lift_tip(
    camera: UnprojectingCamera,
    uv: ArrayLike,
    depth: ArrayLike,
    *,
    depth_kind: str = "z",
    max_range_m: float = MAX_RANGE_M,
    min_bz: float = MIN_BZ,
) -> LiftedPoints:
    """Points on the pixels' bearings at a given depth, checked by the module's rule.

    Args:
        camera: the camera of the pixels (anything with ``unproject``).
        uv: (..., 2) pixels.
        depth: (...,) metres: the camera-frame ``z`` (``depth_kind="z"``, the paper's t_z) or
            the distance from the camera centre (``depth_kind="range"``).
        depth_kind: "z" or "range".
        max_range_m: beyond this distance the point is flagged ``too_far``.
        min_bz: for a z depth, bearings with a smaller forward component are ``behind_camera``.

    Returns:
        ``LiftedPoints(points, flags)`` in the camera frame, metres.
    """
    if depth_kind not in ("z", "range"):
        raise ValueError(f"depth_kind must be 'z' or 'range', got {depth_kind!r}")
    uv = np.asarray(uv, dtype=np.float64)
    d = np.asarray(depth, dtype=np.float64)
    finite = np.all(np.isfinite(uv), axis=-1) & np.isfinite(d)
    safe_uv = np.where(finite[..., None], uv, 0.0)
    bearings, in_fov = camera.unproject(safe_uv)
    bz = bearings[..., 2]
    if depth_kind == "z":
        forward = (bz >= min_bz) & (d > 0.0)
        scale = np.divide(d, bz, out=np.full_like(bz, np.nan), where=finite & (bz > 0.0))
    else:
        forward = d > 0.0
        scale = np.where(finite, d, np.nan)
    points = bearings * scale[..., None]
    rng = np.linalg.norm(points, axis=-1)
    flags = np.zeros(np.shape(finite), dtype=np.int8)
    too_far = ~(rng <= max_range_m)
    for code, bad in ((4, too_far), (3, ~forward), (2, ~in_fov), (1, ~finite)):
        flags = np.where(bad, np.int8(code), flags)  # the earliest rule wins: applied last
    points = np.where(finite[..., None], points, np.nan)
    return LiftedPoints(points, flags.astype(np.int8))


def unproject_uvz(
    camera: UnprojectingCamera, uv: ArrayLike, z: ArrayLike, **kwargs: Any
) -> tuple[FloatArray, BoolArray]:
    """3D points from pixels and a depth along the optical axis (the model's (u, v, z)).

    The point lies on the pixel's bearing at camera-frame z coordinate ``z``: P = b z / b_z.

    Args:
        camera: the camera of the pixels.
        uv: (..., 2) pixels.
        z: (...,) depth, metres (the camera-frame z, not the range).
        **kwargs: ``max_range_m``, ``min_bz`` of ``lift_tip``.

    Returns:
        ``(points, valid)``: (..., 3) float64 metres in the camera frame and (...,) bool, by the
        module's rule (``lift_tip``): invalid for non-finite input, a pixel outside the valid
        field of view, z <= 0 or a bearing at grazing incidence, or a point beyond
        ``max_range_m``.
    """
    lifted = lift_tip(camera, uv, z, depth_kind="z", **kwargs)
    return lifted.points, lifted.valid


def unproject_range(
    camera: UnprojectingCamera, uv: ArrayLike, range_m: ArrayLike, **kwargs: Any
) -> tuple[FloatArray, BoolArray]:
    """3D points from pixels and their distance from the camera centre: P = b r.

    Well conditioned at any incidence (no division by b_z). Same rule as ``unproject_uvz``.

    Returns:
        ``(points, valid)``: (..., 3) float64 metres in the camera frame and (...,) bool.
    """
    lifted = lift_tip(camera, uv, range_m, depth_kind="range", **kwargs)
    return lifted.points, lifted.valid

"""Painting disks out of an image from their surroundings (the counterfactual's edit).

A visible marker is a bright 2.5 px blob (at 320x240); to ask what the model would predict
without it, the disk it covers (its projected radius plus a rim for the anti-aliasing, the
sensor's blur and the position's uncertainty: :func:`marker_disk_radius`) is filled from the
neighbouring pixels (OpenCV's Navier-Stokes inpainting, ``cv2.INPAINT_NS``: its fill was closer
to the simulator's marker-free render than Telea's, 6.8 against 8.4 grey levels of mean error
over the disks, on simulated frames of users 17 and 18), in the
recording's own images, before the frame is prepared for the model exactly as ``inspector
predict`` prepares it. The same edit on random disks of the hand and controller is the null
distribution (:mod:`inspector.audit.regions`).

Pixels: (u, v) with pixel centres at integers, u along columns (OpenCV's convention); a pixel
belongs to a disk when its centre lies within the radius.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray

from .share import region_mask

__all__ = [
    "INPAINT_RADIUS_PX",
    "MARKER_RIM_PX",
    "disk_mask",
    "inpaint_disks",
    "marker_disk_radius",
]

#: Neighbourhood radius of the inpainting, pixels of the image being edited: the pixels within
#: it of a disk are what the fill is made from (and what the null disks must keep away from).
INPAINT_RADIUS_PX = 3.0


#: Rim added to a marker's projected radius, in pixels of a 320-px-wide image (scaled with the
#: image): the anti-aliased edge (0.7 px) and the sensor's 3x3 blur (1 px) around it, and a
#: little of the projected size's uncertainty (the label's tip depth, not the marker's own).
#: Measured on simulated frames (users 17, 18), against the simulator's marker-free render:
#: with 1.0 px the marker's light left outside the disk was up to 26 grey levels (median 11),
#: with 1.5 px up to 9 (median 1), with 2.0 px up to 9 (median 0).
MARKER_RIM_PX = 2.0


def marker_disk_radius(radius_px: float | NDArray[np.float64], image_width: int) -> NDArray:
    """Radius of the disk painted out around a marker, pixels of an image ``image_width`` wide.

    Args:
        radius_px: projected marker radius (f_x · r / z), pixels of this image.
        image_width: width of this image, pixels.

    Returns:
        ``radius_px + MARKER_RIM_PX · image_width / 320``.
    """
    return np.asarray(radius_px, np.float64) + MARKER_RIM_PX * image_width / 320.0


def disk_mask(
    height: int,
    width: int,
    centres_uv: NDArray[np.float64] | Sequence[Sequence[float]],
    radii_px: NDArray[np.float64] | Sequence[float] | float,
) -> NDArray[np.bool_]:
    """(height, width) bool: pixels whose centres lie within any disk."""
    return region_mask(height, width, centres_uv, radii_px, dilate_px=0.0)


def inpaint_disks(
    image: NDArray[np.uint8],
    centres_uv: NDArray[np.float64] | Sequence[Sequence[float]],
    radii_px: NDArray[np.float64] | Sequence[float] | float,
    *,
    radius_px: float = INPAINT_RADIUS_PX,
) -> NDArray[np.uint8]:
    """``image`` with the disks filled from their surroundings (``cv2.INPAINT_NS``).

    Args:
        image: (H, W) mono8.
        centres_uv: (N, 2) disk centres, pixels; N may be 0.
        radii_px: (N,) radii, pixels (or one for all).
        radius_px: the inpainting's neighbourhood radius.

    Returns:
        (H, W) uint8, a new array; equal to ``image`` when no pixel lies in a disk.
    """
    if image.ndim != 2 or image.dtype != np.uint8:
        raise ValueError(f"expected an (H, W) uint8 image, got {image.dtype} {image.shape}")
    mask = disk_mask(image.shape[0], image.shape[1], centres_uv, radii_px)
    if not mask.any():
        return image.copy()
    out = cv2.inpaint(image, mask.astype(np.uint8), float(radius_px), cv2.INPAINT_NS)
    return np.asarray(out, np.uint8)

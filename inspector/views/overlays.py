"""Overlay geometry for the raw fisheye images, computed with the project's camera model.

Rerun's ``Pinhole`` and viser's frustums know no distortion (rerun issue #2315), so nothing 3D
may be projected into a fisheye image by a viewer. Every 2D overlay of a fisheye image is made
here, in pixels, with the camera model's ``project`` (Kannala-Brandt or Fisheye624): the hand
cube's 12 edges are sampled densely and projected point by point, so they come out as the curves
a fisheye lens makes of straight lines, broken wherever an edge leaves the calibrated field of
view (``theta_max``).

This module is pure numpy: no viewer, no file. ``rerun_log`` and ``viser_app`` draw what it
returns; ``draw`` renders the same overlays onto an image with OpenCV.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from inspector.geometry.camera_model import CameraModel
from inspector.geometry.lift import unproject_uvz as unproject_uvz
from inspector.geometry.transforms import se3_apply
from inspector.labelling.cube import HAND_CUBE_TIP

__all__ = [
    "HAND_CUBE_CORNERS_TIP",
    "HAND_CUBE_EDGES",
    "CubeOverlay",
    "cube_edge_indices",
    "hand_cube_overlay",
    "project_polylines",
    "sample_segments",
    "unproject_uvz",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: (8, 3) float64, metres, tip frame: the paper's hand cube (§3.3), the labeller's own constant
#: (``itertools.product`` order, the order of the labels' ``cube_uv``).
HAND_CUBE_CORNERS_TIP: FloatArray = HAND_CUBE_TIP


def cube_edge_indices(corners: ArrayLike) -> NDArray[np.intp]:
    """The 12 edges of an axis-aligned box given by its 8 corners, in any order.

    Two corners share an edge when they differ in exactly one coordinate, so the result does
    not depend on how the corners are ordered.

    Args:
        corners: (8, 3) corners of an axis-aligned box (in its own frame).

    Returns:
        (12, 2) corner index pairs ``(i, j)`` with ``i < j``.
    """
    c = np.asarray(corners, dtype=np.float64)
    if c.shape != (8, 3):
        raise ValueError(f"corners: expected shape (8, 3), got {c.shape}")
    same = np.isclose(c[:, None, :], c[None, :, :])
    pairs = np.argwhere(np.triu(same.sum(axis=-1) == 2, k=1))
    if pairs.shape != (12, 2):
        raise ValueError("corners: not the 8 corners of an axis-aligned box")
    return pairs


#: (12, 2) corner index pairs of the hand cube's edges (indices into HAND_CUBE_CORNERS_TIP).
HAND_CUBE_EDGES: NDArray[np.intp] = cube_edge_indices(HAND_CUBE_CORNERS_TIP)
HAND_CUBE_EDGES.flags.writeable = False


def sample_segments(a: ArrayLike, b: ArrayLike, samples: int) -> FloatArray:
    """Evenly spaced points along straight 3D segments, both ends included.

    Args:
        a, b: (S, 3) segment ends.
        samples: points per segment, >= 2.

    Returns:
        (S, samples, 3) float64 points, same units and frame as ``a`` and ``b``.
    """
    if samples < 2:
        raise ValueError(f"samples must be >= 2, got {samples}")
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    t = np.linspace(0.0, 1.0, samples)[None, :, None]
    return a[:, None, :] * (1.0 - t) + b[:, None, :] * t


def _refine_crossing(
    camera: CameraModel, inside: FloatArray, outside: FloatArray, iterations: int
) -> FloatArray:
    """Bisects each 3D segment ``inside -> outside`` for the point where validity is lost.

    Returns the (K, 2) pixels of the last valid point found (at the field-of-view boundary to
    within 2**-iterations of the sample spacing).
    """
    lo = inside.copy()
    hi = outside.copy()
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        _, ok = camera.project(mid)
        lo = np.where(ok[:, None], mid, lo)
        hi = np.where(ok[:, None], hi, mid)
    uv, _ = camera.project(lo)
    return uv


def project_polylines(
    camera: CameraModel,
    points_cam: ArrayLike,
    *,
    refine_iterations: int = 12,
) -> list[FloatArray]:
    """Projects densely sampled 3D polylines through the fisheye model, broken where invalid.

    A polyline is cut wherever a sample projects invalid (beyond ``theta_max``, behind the
    camera, non-finite); each surviving run of >= 2 valid samples becomes one 2D strip. At a
    cut, the strip is extended to the field-of-view boundary found by bisection along the 3D
    segment, so a clipped edge ends on the image circle rather than one sample short of it.

    Args:
        camera: the fisheye camera.
        points_cam: (S, N, 3) S polylines of N samples each, metres, camera frame.
        refine_iterations: bisection steps at each cut (0 to disable).

    Returns:
        List of (M, 2) float64 pixel strips, M >= 2, in polyline order.
    """
    p = np.asarray(points_cam, dtype=np.float64)
    if p.ndim != 3 or p.shape[-1] != 3 or p.shape[1] < 2:
        raise ValueError(f"points_cam: expected shape (S, N>=2, 3), got {p.shape}")
    uv, valid = camera.project(p)
    strips: list[FloatArray] = []
    for s in range(p.shape[0]):
        v = valid[s]
        if not v.any():
            continue
        if v.all():
            strips.append(uv[s])
            continue
        # Runs of consecutive valid samples: [start, stop).
        edges = np.diff(np.concatenate([[0], v.astype(np.int8), [0]]))
        starts = np.flatnonzero(edges == 1)
        stops = np.flatnonzero(edges == -1)
        for start, stop in zip(starts, stops, strict=True):
            run = [uv[s, start:stop]]
            if refine_iterations > 0 and start > 0:
                head = _refine_crossing(
                    camera, p[s, start][None], p[s, start - 1][None], refine_iterations
                )
                run.insert(0, head)
            if refine_iterations > 0 and stop < p.shape[1]:
                tail = _refine_crossing(
                    camera, p[s, stop - 1][None], p[s, stop][None], refine_iterations
                )
                run.append(tail)
            strip = np.concatenate(run, axis=0)
            if strip.shape[0] >= 2:
                strips.append(strip)
    return strips


@dataclass(frozen=True)
class CubeOverlay:
    """The hand cube drawn in one fisheye image.

    Attributes:
        strips: the projected edges, each (M, 2) float64 pixels; an edge crossing the edge of
            the field of view yields fewer or shorter strips, an edge wholly outside none.
        corners_uv: (8, 2) float64 pixels of the corners (meaningless where not valid).
        corners_valid: (8,) bool, True where the corner projects within ``theta_max``.
    """

    strips: tuple[FloatArray, ...]
    corners_uv: FloatArray
    corners_valid: BoolArray


def hand_cube_overlay(
    camera: CameraModel,
    T_cam_tip: ArrayLike,
    *,
    corners_tip: ArrayLike = HAND_CUBE_CORNERS_TIP,
    samples_per_edge: int = 32,
) -> CubeOverlay:
    """Projects the hand cube's 12 edges and 8 corners into a fisheye camera.

    Args:
        camera: the camera to draw in.
        T_cam_tip: (4, 4) pose of the tip frame in that camera (``T_cam1_tip`` for cam1).
        corners_tip: (8, 3) cube corners, metres, tip frame.
        samples_per_edge: points per edge before projection (the curve's resolution).

    Returns:
        The overlay, in the camera's pixels.
    """
    corners_tip = np.asarray(corners_tip, dtype=np.float64)
    corners_cam = se3_apply(np.asarray(T_cam_tip, dtype=np.float64), corners_tip)
    edges = (
        HAND_CUBE_EDGES if corners_tip is HAND_CUBE_CORNERS_TIP else cube_edge_indices(corners_tip)
    )
    pts = sample_segments(corners_cam[edges[:, 0]], corners_cam[edges[:, 1]], samples_per_edge)
    strips = project_polylines(camera, pts)
    corners_uv, corners_valid = camera.project(corners_cam)
    return CubeOverlay(tuple(strips), corners_uv, corners_valid)


def box_strip(box_xyxy: Sequence[float] | FloatArray) -> FloatArray:
    """(5, 2) closed rectangle polyline of an ``(x0, y0, x1, y1)`` box, pixels."""
    x0, y0, x1, y1 = (float(v) for v in box_xyxy)
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]], dtype=np.float64)

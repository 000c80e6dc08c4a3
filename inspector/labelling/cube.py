"""The hand cube (paper §3.3), controller keypoints, and their projection into a fisheye image.

Everything here is a pure function of arrays: no I/O.

Hand cube: the 8 corners ``P_CT^ci`` of x ∈ {-0.03, 0.05} × y ∈ {-0.05, 0.01} × z ∈ {-0.01, 0.10}
metres in the tip frame (``HAND_CUBE_TIP``, in ``itertools.product`` order: index
``4 * ix + 2 * iy + iz``), joined by the 12 edges ``CUBE_EDGES``.

Keypoints (``TIP_KEYPOINTS``) for SSD-AF-MultiplePoint: four non-coplanar points rigid on the
controller, in the tip frame (x right, y up out of the top face, z backward along the body; see
``inspector.synth.controller``), metres: the tip itself (0, 0, 0), a point 8 cm back along the
controller's axis near its rear end (0, 0, 0.08), one 3 cm to the controller's right (0.03, 0, 0)
and one 3 cm above its top face (0, 0.03, 0). They are the tip frame's origin and points on its
three axes, well spread so that the frame (and the orientation) follows from them by a rigid fit
(``orientation_from_keypoints``) even with pixel noise; points on the controller's surface would
be nearly coplanar (the body is 17 mm wide and 16 mm thick).

2D box: the smallest axis-aligned box holding the projections of the corners the model can
project (incidence <= theta_max), clipped to the image ``[-0.5, W - 0.5] × [-0.5, H - 0.5]``
(pixel-centre convention, as ``FisheyeCamera.in_image``). Flags: ``box_clipped`` when clipping
changed the box, ``box_outside_circle`` when a corner is beyond theta_max (behind the camera
included) or outside the image circle, so the box may understate the hand's extent;
``box_valid`` is False when no corner projects or the clipped box is empty.
"""

from __future__ import annotations

import itertools
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from inspector.geometry.transforms import se3, se3_apply

__all__ = [
    "CUBE_EDGES",
    "HAND_CUBE_TIP",
    "TIP_KEYPOINTS",
    "Boxes",
    "CubeProjection",
    "boxes_from_corners",
    "cube_from_box",
    "hand_cube_from_metadata",
    "orientation_from_keypoints",
    "project_points",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: (8, 3) float64 hand-cube corners in the tip frame, metres.
HAND_CUBE_TIP: FloatArray = np.array(
    list(itertools.product((-0.03, 0.05), (-0.05, 0.01), (-0.01, 0.10))), dtype=np.float64
)

#: (12, 2) int corner index pairs of the cube's edges (corners differing in one coordinate).
CUBE_EDGES: NDArray[np.int64] = np.array(
    [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1],
    dtype=np.int64,
)


def cube_from_box(lo: FloatArray, hi: FloatArray) -> FloatArray:
    """(8, 3) float64 corners of the box [lo, hi] (each (3,), metres) in ``HAND_CUBE_TIP``'s order
    (index ``4 * ix + 2 * iy + iz``), so that ``CUBE_EDGES`` joins them."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    return np.array(list(itertools.product(*zip(lo, hi, strict=True))), dtype=np.float64)


def hand_cube_from_metadata(labelling: object) -> FloatArray:
    """The labelled sequence's hand cube: ``labelling.hand_cube_tip`` ((8, 3) metres, tip frame)
    when the ``labelling`` metadata record holds a finite one, else ``HAND_CUBE_TIP``.

    A labelled file states the cube its labels were computed with: the paper's hand cube for
    ``inspector label``, an object's bounding box for ``inspector import-hot3d``.
    """
    value = labelling.get("hand_cube_tip") if isinstance(labelling, dict) else None
    try:
        cube = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return HAND_CUBE_TIP
    if cube.shape != (8, 3) or not np.all(np.isfinite(cube)):
        return HAND_CUBE_TIP
    return cube


#: (4, 3) float64 controller keypoints in the tip frame, metres (module docstring).
TIP_KEYPOINTS: FloatArray = np.array(
    [[0.0, 0.0, 0.0], [0.0, 0.0, 0.08], [0.03, 0.0, 0.0], [0.0, 0.03, 0.0]], dtype=np.float64
)


class CubeProjection(NamedTuple):
    """Points of the tip frame seen by one camera, for N frames.

    Attributes:
        uv: (N, P, 2) float64 pixels (meaningless where not valid).
        valid: (N, P) bool, the camera model projects the point (incidence <= theta_max).
        z: (N, P) float64 depth along the optical axis, metres.
    """

    uv: FloatArray
    valid: BoolArray
    z: FloatArray


class Boxes(NamedTuple):
    """2D boxes of N frames in one camera.

    Attributes:
        xyxy: (N, 4) float64 (x0, y0, x1, y1) pixels, clipped; NaN where not valid.
        valid: (N,) bool, a non-empty box exists in the image.
        clipped: (N,) bool, the unclipped box extended beyond the image.
        outside_circle: (N,) bool, some corner is beyond theta_max or outside the image circle.
        xyxy_unclipped: (N, 4) float64, the box before clipping (NaN where no corner projects).
    """

    xyxy: FloatArray
    valid: BoolArray
    clipped: BoolArray
    outside_circle: BoolArray
    xyxy_unclipped: FloatArray


def project_points(camera, T_cam_tip: FloatArray, points_tip: FloatArray) -> CubeProjection:
    """Projects tip-frame points into a camera for N poses.

    Args:
        camera: a ``FisheyeCamera`` (``project(points) -> (uv, valid)``).
        T_cam_tip: (N, 4, 4) float64 tip poses in the camera frame.
        points_tip: (P, 3) float64 points in the tip frame, metres.

    Returns:
        The projection, shapes (N, P, ...).
    """
    p_cam = se3_apply(np.asarray(T_cam_tip, dtype=np.float64), points_tip)  # (N, P, 3)
    uv, valid = camera.project(p_cam)
    return CubeProjection(np.asarray(uv), np.asarray(valid, dtype=bool), p_cam[..., 2])


def boxes_from_corners(camera, proj: CubeProjection) -> Boxes:
    """Smallest axis-aligned boxes of projected corners, clipped to the image, with flags.

    Args:
        camera: the ``FisheyeCamera`` the corners were projected with (size, image circle).
        proj: the hand-cube projection, (N, 8, ...).
    """
    uv, valid = proj.uv, proj.valid
    n = uv.shape[0]
    big = np.inf
    u = np.where(valid, uv[..., 0], np.nan)
    v = np.where(valid, uv[..., 1], np.nan)
    any_valid = valid.any(axis=1)
    with np.errstate(invalid="ignore"):
        x0 = np.where(any_valid, np.nanmin(np.where(valid, u, big), axis=1), np.nan)
        x1 = np.where(any_valid, np.nanmax(np.where(valid, u, -big), axis=1), np.nan)
        y0 = np.where(any_valid, np.nanmin(np.where(valid, v, big), axis=1), np.nan)
        y1 = np.where(any_valid, np.nanmax(np.where(valid, v, -big), axis=1), np.nan)
    raw = np.stack([x0, y0, x1, y1], axis=1)
    lo_u, hi_u = -0.5, camera.width - 0.5
    lo_v, hi_v = -0.5, camera.height - 0.5
    clipped_box = np.stack(
        [
            np.clip(x0, lo_u, hi_u),
            np.clip(y0, lo_v, hi_v),
            np.clip(x1, lo_u, hi_u),
            np.clip(y1, lo_v, hi_v),
        ],
        axis=1,
    )
    clipped = any_valid & np.any(np.abs(clipped_box - raw) > 0, axis=1)
    nonempty = (
        any_valid
        & (clipped_box[:, 2] > clipped_box[:, 0])
        & (clipped_box[:, 3] > clipped_box[:, 1])
    )
    in_circle = np.where(valid, camera.in_image_circle(np.nan_to_num(uv)), False)
    outside = ~np.all(valid & in_circle, axis=1)
    xyxy = np.where(nonempty[:, None], clipped_box, np.nan)
    return Boxes(
        xyxy=xyxy.reshape(n, 4),
        valid=nonempty,
        clipped=clipped,
        outside_circle=outside,
        xyxy_unclipped=raw,
    )


def orientation_from_keypoints(keypoints_cam: FloatArray) -> FloatArray:
    """Tip pose from the 4 keypoints in a camera frame (Kabsch fit to ``TIP_KEYPOINTS``).

    Args:
        keypoints_cam: (N, 4, 3) keypoints in the camera frame, metres.

    Returns:
        (N, 4, 4) float64 ``T_cam_tip``.
    """
    P = np.asarray(keypoints_cam, dtype=np.float64)
    A = TIP_KEYPOINTS - TIP_KEYPOINTS.mean(axis=0)
    Pc = P - P.mean(axis=1, keepdims=True)
    H = np.einsum("pi,npj->nij", A, Pc)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.swapaxes(Vt, -1, -2) @ np.swapaxes(U, -1, -2)))
    D = np.zeros((P.shape[0], 3, 3))
    D[:, 0, 0] = 1.0
    D[:, 1, 1] = 1.0
    D[:, 2, 2] = d
    R = np.swapaxes(Vt, -1, -2) @ D @ np.swapaxes(U, -1, -2)
    t = P.mean(axis=1) - np.einsum("nij,j->ni", R, TIP_KEYPOINTS.mean(axis=0))
    return se3(R, t)

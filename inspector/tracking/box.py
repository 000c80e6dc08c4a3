"""The detection's 2D box as a measurement of the orientation.

SSD-AF regresses the box of the hand cube (paper §3.3: corners at x -0.03..0.05, y -0.05..0.01,
z -0.01..0.10 m in the tip frame) around the tip it predicts. The cube reaches 10 cm back along
the controller, towards the wrist, so where the box lies around the tip pixel depends on the
controller's orientation: turning the controller about the vertical moves the hand to the
other side of the tip in the image. That is exactly what the positions and accelerometers
observe worst (the heading about gravity). The measurement is the box's four edges relative to
the tip pixel, in cam0::

    z = (x0 - u0, y0 - v0, x1 - u0, y1 - v0)   (detected box, detected tip pixel)
    h = the same for the hand cube projected with (R, p) and the projection of p

so an error of the tip pixel, shared by box and tip, cancels. ``h``'s Jacobian with respect to
the rotation error is taken numerically (three small rotations, one projection of 33 points).
The noise is ``box_rad`` times the focal length, pixels, per edge. A box the image border
clips, or a cube corner the camera cannot see, gives no measurement.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from inspector.geometry.camera_model import CameraModel
from inspector.labelling.cube import HAND_CUBE_TIP

__all__ = ["BoxOffsets", "box_offsets", "measured_offsets"]

FloatArray = NDArray[np.float64]

#: Rotation step of the numerical Jacobian, rad.
_EPS = 1e-4
#: A box edge closer than this to the image border counts as clipped, pixels.
_BORDER_PX = 1.0
_PERTURB = np.concatenate([np.zeros((1, 3)), _EPS * np.eye(3)])  # nominal + 3 rotations


class BoxOffsets:
    """The predicted box offsets of a pose and their Jacobian.

    Attributes:
        h: (4,) float64 predicted (x0 - u, y0 - v, x1 - u, y1 - v), pixels.
        J: (4, 3) float64 derivative with respect to the rotation error (left, cam0), px / rad.
    """

    __slots__ = ("J", "h")

    def __init__(self, h: FloatArray, J: FloatArray) -> None:
        self.h = h
        self.J = J


def _inside(cam: CameraModel, box: FloatArray) -> bool:
    lo, hi_u, hi_v = -0.5 + _BORDER_PX, cam.width - 0.5 - _BORDER_PX, cam.height - 0.5 - _BORDER_PX
    return bool(box[0] > lo and box[1] > lo and box[2] < hi_u and box[3] < hi_v)


def measured_offsets(
    cam: CameraModel, box_xyxy: FloatArray | None, tip_uv: FloatArray | None
) -> FloatArray | None:
    """(4,) the detected box's edges relative to the detected tip pixel, or None when either is
    missing or the box touches the image border."""
    if box_xyxy is None or tip_uv is None or not _inside(cam, box_xyxy):
        return None
    u, v = float(tip_uv[0]), float(tip_uv[1])
    return np.array([box_xyxy[0] - u, box_xyxy[1] - v, box_xyxy[2] - u, box_xyxy[3] - v])


def box_offsets(cam: CameraModel, R: FloatArray, p: FloatArray) -> BoxOffsets | None:
    """The hand cube's box offsets for tip pose ``(R, p)`` in ``cam``, with their Jacobian.

    Args:
        cam: cam0's model (pixels of the detections' images).
        R: (3, 3) ``R_cam0_tip``.
        p: (3,) tip in cam0, metres.

    Returns:
        None when a corner does not project or the box touches the image border.
    """
    c = HAND_CUBE_TIP @ R.T  # (8, 3) corners about the tip, cam0 axes
    # Small left rotations: Exp(e) c ≈ c + e x c.
    pts = c[None] + np.cross(_PERTURB[:, None, :], c[None])  # (4, 8, 3)
    allp = np.concatenate([pts.reshape(-1, 3) + p, p[None]])
    uv, ok = cam.project(allp)
    if not ok.all():
        return None
    tip = uv[-1]
    uv = uv[:-1].reshape(4, 8, 2)
    boxes = np.concatenate([uv.min(axis=1), uv.max(axis=1)], axis=1)  # (4, 4) x0 y0 x1 y1
    if not _inside(cam, boxes[0]):
        return None
    off = boxes - np.concatenate([tip, tip])
    return BoxOffsets(off[0], ((off[1:] - off[0]) / _EPS).T)

"""How a track's uncertainty is drawn: the tip covariance as an ellipsoid and image ellipses.

A track file (``inspector track``) gives each frame's tip covariance in cam0
(``Detection.tip_cov_cam0``, m²). ``tip_uncertainty`` turns it into what both viewers draw: the
``SIGMAS``-sigma ellipsoid (principal half axes and their rotation, in cam0) and, in each fisheye
image, the ellipse of the covariance carried through the camera model's local Jacobian
(``FisheyeCamera.project``, differentiated numerically), as a closed polyline in pixels. Pure
numpy: no viewer, no file.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from inspector.geometry.rig import StereoRig
from inspector.geometry.transforms import se3_apply

__all__ = ["SIGMAS", "TipUncertainty", "tip_uncertainty"]

FloatArray = NDArray[np.float64]

#: The drawn ellipsoid and ellipses are this many standard deviations wide (each way).
SIGMAS = 2.0
_ELLIPSE_POINTS = 33
_STEP_M = 1e-4


@dataclass(frozen=True, eq=False)
class TipUncertainty:
    """A tip covariance, ready to draw.

    Attributes:
        center_cam0: (3,) float64 the tip in cam0, metres.
        cov_cam0: (3, 3) float64 its covariance, m².
        half_axes_m: (3,) float64 ``SIGMAS``-sigma half axes of the ellipsoid, metres.
        R_cam0_axes: (3, 3) float64 rotation whose columns are those axes' directions in cam0.
        sigma_mm: one standard deviation along the least certain axis, millimetres.
        ellipses_uv: (cam0, cam1) (K, 2) float64 closed ``SIGMAS``-sigma ellipse in each image,
            pixels, or None where the tip does not project.
    """

    center_cam0: FloatArray
    cov_cam0: FloatArray
    half_axes_m: FloatArray
    R_cam0_axes: FloatArray
    sigma_mm: float
    ellipses_uv: tuple[FloatArray | None, FloatArray | None]


def _ellipse(cam, p: FloatArray, cov: FloatArray) -> FloatArray | None:
    pts = np.concatenate([p[None], p[None] + _STEP_M * np.eye(3)])
    uv, ok = cam.project(pts)
    if not ok.all() or not cam.in_image(uv[:1])[0]:
        return None
    J = ((uv[1:] - uv[0]) / _STEP_M).T  # (2, 3) px / m
    S = J @ cov @ J.T
    w, V = np.linalg.eigh(0.5 * (S + S.T))
    t = np.linspace(0.0, 2.0 * np.pi, _ELLIPSE_POINTS)
    circle = np.stack([np.cos(t), np.sin(t)], axis=1)
    return uv[0] + SIGMAS * (circle * np.sqrt(np.clip(w, 0.0, None))) @ V.T


def tip_uncertainty(p_cam0: FloatArray, cov_cam0: FloatArray, rig: StereoRig) -> TipUncertainty:
    """The drawing of a tip covariance (module docstring).

    Args:
        p_cam0: (3,) tip in cam0, metres.
        cov_cam0: (3, 3) its covariance, m².
        rig: the sequence's rig (pixels of its images).
    """
    p = np.asarray(p_cam0, np.float64)
    C = 0.5 * (np.asarray(cov_cam0, np.float64) + np.asarray(cov_cam0, np.float64).T)
    w, V = np.linalg.eigh(C)
    w = np.clip(w, 0.0, None)
    if np.linalg.det(V) < 0:  # a rotation, not a reflection
        V[:, 0] = -V[:, 0]
    p1 = se3_apply(rig.T_cam1_cam0, p[None])[0]
    C1 = rig.T_cam1_cam0[:3, :3] @ C @ rig.T_cam1_cam0[:3, :3].T
    return TipUncertainty(
        center_cam0=p,
        cov_cam0=C,
        half_axes_m=SIGMAS * np.sqrt(w),
        R_cam0_axes=V,
        sigma_mm=float(np.sqrt(w[-1]) * 1000.0),
        ellipses_uv=(_ellipse(rig.cam0, p, C), _ellipse(rig.cam1, p1, C1)),
    )

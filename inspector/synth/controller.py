"""The handheld controller: body shape, the tip frame, and the three marker constellations.

Tip frame ``tip`` (the paper's CT), axis-aligned with the physical controller, origin at the
centre of its front end:

- x: to the controller's right (the user's right when held pointing forward, thumb on top),
- y: up, out of the top face (the touchpad side, under the thumb),
- z: backward, from the tip along the body towards the user's wrist; the controller points along -z.

With these axes the paper's 3D hand cube (x in [-0.03, 0.05], y in [-0.05, 0.01], z in
[-0.01, 0.10] m) encloses a right hand holding the controller: the hand lies behind the tip (+z),
mostly below the top face (-y), and more to the right (palm) than to the left (finger tips).

The ``cb`` frame is the back-constellation frame the Vicon system reports (``T_vicon_cb``): its
origin is the markers' centroid and its axes are tilted arbitrarily relative to ``tip``, as for a
constellation defined by clicking markers in the Vicon software. Three versions (v1, v2, v3) carry
the markers at different places, each mostly hidden by the hand: over the 13 patterns of users 3
and 17 (one capture each, every 5th frame), a marker shows in either camera in 16 % (v1), 11 %
(v2) and 20 % (v3) of the frames, from none in ``rest`` to most frames of ``wrist_twists``
(the paper: "occluded by human hand most of the time", yet visible in some poses).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from inspector.errors import InputError
from inspector.geometry import R_from_rotvec, se3, se3_apply, se3_inverse

FloatArray = NDArray[np.float64]

#: Retro-reflective marker diameter (a standard 9.5 mm Vicon marker): about 2.5 px wide at 45 cm
#: in the 320x240 training images (paper §3.2), 5 px at 640x480.
MARKER_RADIUS_M = 0.00475

#: Body: a flattened capsule along z (local scale x 17 mm, y 8 mm), centre below the top face.
BODY_CENTER_TIP = np.array([0.0, -0.007, 0.053])
BODY_SCALE = np.array([0.017, 0.008, 0.017])
BODY_HALF_LENGTH = 0.037  # segment half-length, metres; total length 2 * (0.037 + 0.017)
#: Touchpad: a slightly raised, lighter disc on the top face, under the thumb.
PAD_CENTER_TIP = np.array([0.0, 0.0008, 0.030])
PAD_SCALE = np.array([0.011, 0.0016, 0.011])

_MARKERS_TIP = {
    # Underside, between the curled fingers and the palm.
    "v1": [
        [-0.010, -0.022, 0.041],
        [0.012, -0.024, 0.056],
        [-0.006, -0.024, 0.076],
        [0.010, -0.021, 0.091],
    ],
    # On a bracket along the outside of the palm's heel (seen when the wrist turns).
    "v2": [
        [0.045, -0.060, 0.045],
        [0.050, -0.056, 0.062],
        [0.042, -0.064, 0.078],
        [0.052, -0.052, 0.090],
        [0.046, -0.062, 0.100],
    ],
    # On a bracket behind the controller's nose, below and right of the index finger.
    "v3": [
        [-0.005, -0.018, 0.020],
        [0.016, -0.008, 0.018],
        [0.025, -0.036, 0.022],
        [0.026, -0.018, 0.022],
    ],
}
_CB_TILT_ROTVEC = {
    "v1": [0.21, -0.35, 0.12],
    "v2": [-0.15, 0.42, -0.28],
    "v3": [0.33, 0.08, 0.51],
}
VERSIONS = ("v1", "v2", "v3")


@dataclass(frozen=True)
class ControllerVersion:
    """One controller build.

    Attributes:
        version: "v1", "v2" or "v3".
        markers_tip: (M, 3) float64 marker centres in the tip frame, metres.
        T_cb_tip: (4, 4) float64 true tip offset (paper's T_CB^CT).
    """

    version: str
    markers_tip: FloatArray
    T_cb_tip: FloatArray

    @property
    def markers_cb(self) -> FloatArray:
        """(M, 3) float64 marker centres in the cb frame, metres (what Vicon knows)."""
        return se3_apply(self.T_cb_tip, self.markers_tip)

    def metadata(self) -> dict[str, object]:
        """The ``controller`` metadata record (recordings/README.md)."""
        return {
            "version": self.version,
            "markers_cb": [[round(float(c), 6) for c in m] for m in self.markers_cb],
            "marker_radius_m": MARKER_RADIUS_M,
        }


def get_controller(version: str) -> ControllerVersion:
    """Controller ``version`` ("v1", "v2", "v3").

    Raises:
        InputError: unknown version.
    """
    if version not in _MARKERS_TIP:
        raise InputError(
            f"unknown controller version {version!r}; expected one of {', '.join(VERSIONS)}",
            field="controller",
        )
    markers = np.asarray(_MARKERS_TIP[version], dtype=np.float64)
    T_tip_cb = se3(R_from_rotvec(np.asarray(_CB_TILT_ROTVEC[version])), markers.mean(axis=0))
    return ControllerVersion(version, markers, se3_inverse(T_tip_cb))

"""The camera interface every fisheye model implements, and building a camera from its dict.

Overlays, labels, triangulation, rectification, the simulator's renderer and the model's lifting
use a camera only through ``CameraModel``: ``FisheyeCamera`` (Kannala-Brandt, KB4 / KB6) and
``Fisheye624Camera`` (radial + tangential + thin prism) both implement it. Frames and pixels:
camera frame x right, y down, z forward (metres); pixel centres at integer (u, v), the image
spanning [-0.5, W - 0.5] x [-0.5, H - 0.5].
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._camera_common import CameraModelError
from .camera import FisheyeCamera, PinholeCamera
from .fisheye624 import Fisheye624Camera

__all__ = ["FISHEYE_MODELS", "CameraModel", "camera_from_dict", "fisheye_from_dict"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Fisheye model classes by their ``model`` name (``to_dict()["model"]``).
FISHEYE_MODELS: dict[str, type[FisheyeCamera] | type[Fisheye624Camera]] = {
    FisheyeCamera.model: FisheyeCamera,
    Fisheye624Camera.model: Fisheye624Camera,
}


@runtime_checkable
class CameraModel(Protocol):
    """A calibrated central fisheye camera.

    Attributes:
        model: the model's name (``kannala_brandt``, ``fisheye624``), as in ``to_dict``.
        width, height: image size, pixels.
        fx, fy: focal lengths, pixels; cx, cy: principal point, pixels.
        theta_max: largest valid incidence angle, radians.
    """

    model: str

    @property
    def width(self) -> int: ...

    @property
    def height(self) -> int: ...

    @property
    def fx(self) -> float: ...

    @property
    def fy(self) -> float: ...

    @property
    def cx(self) -> float: ...

    @property
    def cy(self) -> float: ...

    @property
    def theta_max(self) -> float: ...

    @property
    def K(self) -> FloatArray:
        """(3, 3) float64 intrinsic matrix."""
        ...

    @property
    def D(self) -> FloatArray:
        """(n,) float64 distortion coefficients in the model's own order."""
        ...

    @property
    def size(self) -> tuple[int, int]:
        """(width, height), pixels."""
        ...

    def project(self, points: ArrayLike) -> tuple[FloatArray, BoolArray]:
        """(..., 3) camera-frame points, metres -> ((..., 2) float64 pixels, (...,) bool valid:
        finite, not the origin, incidence <= theta_max)."""
        ...

    def unproject(self, uv: ArrayLike) -> tuple[FloatArray, BoolArray]:
        """(..., 2) pixels -> ((..., 3) float64 unit bearings in the camera frame, (...,) bool
        valid: incidence <= theta_max)."""
        ...

    def in_image(self, uv: ArrayLike) -> BoolArray:
        """(..., 2) pixels -> (...,) bool, within the image bounds."""
        ...

    def in_image_circle(self, uv: ArrayLike) -> BoolArray:
        """(..., 2) pixels -> (...,) bool, inside the valid field of view."""
        ...

    def ray_directions(self) -> FloatArray:
        """(height, width, 3) float64 bearings of the pixel centres (cached, read-only)."""
        ...

    def valid_pixels(self) -> BoolArray:
        """(height, width) bool: pixel centres inside the valid field of view."""
        ...

    def field_of_view_deg(self) -> tuple[float, float]:
        """(horizontal, vertical) field of view through the principal point, degrees."""
        ...

    def scaled(self, width: int, height: int) -> CameraModel:
        """The same optics sampled on a ``width`` x ``height`` pixel grid."""
        ...

    def to_dict(self) -> dict[str, Any]:
        """JSON-able description with ``model``; ``camera_from_dict`` inverts it."""
        ...

    def describe(self) -> str:
        """One line naming the model and its parameters."""
        ...


def fisheye_from_dict(
    d: Mapping[str, Any], *, prefix: str = ""
) -> FisheyeCamera | Fisheye624Camera:
    """A fisheye camera from its ``to_dict`` form, dispatching on ``d["model"]``.

    A dict without ``model`` is Kannala-Brandt (files written before Fisheye624 existed).

    Raises:
        CameraModelError: an unknown model or a bad field (``field`` names it, with ``prefix``).
    """
    if not isinstance(d, Mapping):
        raise CameraModelError(f"expected a mapping, got {type(d).__name__}", field=prefix or None)
    model = d.get("model", FisheyeCamera.model)
    cls = FISHEYE_MODELS.get(model) if isinstance(model, str) else None
    if cls is None:
        raise CameraModelError(
            f"expected one of {', '.join(repr(m) for m in FISHEYE_MODELS)}, got {model!r}",
            field=f"{prefix}model",
        )
    return cls.from_dict(d, prefix=prefix)


def camera_from_dict(
    d: Mapping[str, Any], *, prefix: str = ""
) -> FisheyeCamera | Fisheye624Camera | PinholeCamera:
    """Builds any camera (fisheye or pinhole) from its ``to_dict`` form (``d["model"]``)."""
    if not isinstance(d, Mapping):
        raise CameraModelError(f"expected a mapping, got {type(d).__name__}", field=prefix or None)
    model = d.get("model")
    if model == "pinhole":
        return PinholeCamera.from_dict(d, prefix=prefix)
    if model in FISHEYE_MODELS:
        return fisheye_from_dict(d, prefix=prefix)
    raise CameraModelError(
        f"expected one of {', '.join(repr(m) for m in (*FISHEYE_MODELS, 'pinhole'))}, "
        f"got {model!r}",
        field=f"{prefix}model",
    )

"""What every camera model here shares: argument checks, the pixel grid, intrinsics scaling, and
the methods a fisheye model derives from its ``project`` / ``unproject`` (``FisheyeBase``).

Private to ``inspector.geometry``; the public interface is ``camera_model.CameraModel``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from inspector.errors import InspectorError

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


class CameraModelError(InspectorError, ValueError):
    """A camera description (a calibration dict or constructor arguments) is unusable.

    ``field`` names the offending entry (``"fx"``, ``"k"``, ``"cam1.theta_max"``...). The
    recording layer re-raises it with the file and topic it came from.
    """


def points_array(points: ArrayLike) -> FloatArray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim < 1 or p.shape[-1] != 3:
        raise ValueError(f"points: expected shape (..., 3), got {p.shape}")
    return p


def pixels_array(uv: ArrayLike) -> FloatArray:
    q = np.asarray(uv, dtype=np.float64)
    if q.ndim < 1 or q.shape[-1] != 2:
        raise ValueError(f"uv: expected shape (..., 2), got {q.shape}")
    return q


def is_number(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, int | float | np.integer | np.floating)


def get_number(d: Mapping[str, Any], key: str, prefix: str, kind: type) -> Any:
    """Fetches ``d[key]`` as ``kind`` (int or float), raising CameraModelError naming the field."""
    name = f"{prefix}{key}"
    if not isinstance(d, Mapping):
        raise CameraModelError(f"expected a mapping, got {type(d).__name__}", field=prefix or None)
    if key not in d:
        raise CameraModelError("missing field in camera description", field=name)
    value = d[key]
    if not is_number(value):
        raise CameraModelError(f"expected a number, got {value!r}", field=name)
    if kind is int:
        if float(value) != int(value):
            raise CameraModelError(f"expected an integer, got {value!r}", field=name)
        return int(value)
    return float(value)


def get_numbers(d: Mapping[str, Any], key: str, prefix: str, counts: tuple[int, ...]) -> tuple:
    """Fetches ``d[key]`` as a tuple of floats whose length is one of ``counts``."""
    name = f"{prefix}{key}"
    if key not in d:
        raise CameraModelError("missing field in camera description", field=name)
    values = d[key]
    allowed = " or ".join(str(c) for c in counts)
    if (
        not isinstance(values, list | tuple | np.ndarray)
        or len(values) not in counts
        or not all(is_number(v) for v in values)
    ):
        raise CameraModelError(f"expected a list of {allowed} numbers, got {values!r}", field=name)
    return tuple(float(v) for v in values)


def check_common(
    width: int, height: int, fx: float, fy: float, cx: float, cy: float, prefix: str
) -> None:
    for name, value in (("width", width), ("height", height)):
        if value <= 0:
            raise CameraModelError(f"must be a positive integer, got {value}", field=prefix + name)
    for name, value in (("fx", fx), ("fy", fy)):
        if not np.isfinite(value) or value <= 0:
            raise CameraModelError(
                f"focal length must be finite and > 0, got {value}", field=prefix + name
            )
    for name, value in (("cx", cx), ("cy", cy)):
        if not np.isfinite(value):
            raise CameraModelError(
                f"principal point must be finite, got {value}", field=prefix + name
            )


def normalise_intrinsics(obj: Any) -> None:
    """Coerces a frozen camera dataclass's size to int and intrinsics to float, in place."""
    for name in ("fx", "fy", "cx", "cy"):
        object.__setattr__(obj, name, float(getattr(obj, name)))
    object.__setattr__(obj, "width", int(obj.width))
    object.__setattr__(obj, "height", int(obj.height))


def check_theta_max(theta_max: float) -> float:
    tm = float(theta_max)
    if not (0.0 < tm <= np.pi):
        raise CameraModelError(f"must be in (0, pi] radians, got {tm}", field="theta_max")
    return tm


_DERIVED = ("_cache", "theta_limit", "theta_d_max", "_inverse_table", "_radial")


def getstate(obj: Any) -> dict[str, Any]:
    """Pickle state without cached derived arrays (a ray table is 7 MB); rebuilt on demand."""
    return {k: v for k, v in obj.__dict__.items() if k not in _DERIVED}


def setstate(obj: Any, state: dict[str, Any]) -> None:
    obj.__dict__.update(state)
    obj.__dict__["_cache"] = {}


def pixel_grid(width: int, height: int) -> FloatArray:
    """(H, W, 2) float64 pixel-centre coordinates (u, v)."""
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    return np.stack([u, v], axis=-1)


def scale_intrinsics(
    width: int, height: int, fx: float, fy: float, cx: float, cy: float, new_w: int, new_h: int
) -> tuple[float, float, float, float]:
    """Intrinsics for the same optics sampled on a new_w x new_h grid (pixel-centre convention)."""
    if new_w <= 0 or new_h <= 0:
        raise ValueError(f"scaled size must be positive, got {new_w}x{new_h}")
    sx, sy = new_w / width, new_h / height
    return fx * sx, fy * sy, (cx + 0.5) * sx - 0.5, (cy + 0.5) * sy - 0.5


def scaled_grid(cam: Any, width: int, height: int) -> tuple[int, int, float, float, float, float]:
    """(width, height, fx, fy, cx, cy) of ``cam``'s optics sampled on a new grid."""
    return (
        width,
        height,
        *scale_intrinsics(cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy, width, height),
    )


def grid_dict(cam: Any, model: str) -> dict[str, Any]:
    """The entries every camera's ``to_dict`` starts with: model, size, intrinsics."""
    return {
        "model": model,
        "width": cam.width,
        "height": cam.height,
        "fx": cam.fx,
        "fy": cam.fy,
        "cx": cam.cx,
        "cy": cam.cy,
    }


def read_grid(
    d: Mapping[str, Any], prefix: str, model: str, *, default_model: bool = True
) -> tuple[int, int, float, float, float, float]:
    """(width, height, fx, fy, cx, cy) from ``grid_dict``'s entries of ``d``.

    Args:
        d: a camera description.
        prefix: prepended to field names in errors (``"cam1."``).
        model: the model ``d`` must name.
        default_model: whether a description without ``model`` is taken as this model.

    Raises:
        CameraModelError: naming the field (``"cam1.model"``, ``"cam1.fx"``...).
    """
    if not isinstance(d, Mapping):
        raise CameraModelError(f"expected a mapping, got {type(d).__name__}", field=prefix or None)
    named = d.get("model", model if default_model else None)
    if named != model:
        got = d.get("model")
        raise CameraModelError(f"expected {model!r}, got {got!r}", field=f"{prefix}model")
    width = get_number(d, "width", prefix, int)
    height = get_number(d, "height", prefix, int)
    fx, fy, cx, cy = (get_number(d, key, prefix, float) for key in ("fx", "fy", "cx", "cy"))
    return width, height, fx, fy, cx, cy


def describe_grid(cam: Any) -> str:
    """The start of a camera's one-line description: model, size, intrinsics."""
    return (
        f"{cam.model} {cam.width}x{cam.height}, f=({cam.fx:.3f}, {cam.fy:.3f}) px, "
        f"c=({cam.cx:.3f}, {cam.cy:.3f}) px"
    )


def in_image_bounds(uv: ArrayLike, width: int, height: int) -> BoolArray:
    """(..., 2) pixels to (...,) bool: True within [-0.5, W - 0.5] x [-0.5, H - 0.5]."""
    q = pixels_array(uv)
    u, v = q[..., 0], q[..., 1]
    return (u >= -0.5) & (u <= width - 0.5) & (v >= -0.5) & (v <= height - 0.5)


class FisheyeBase:
    """Methods every fisheye model derives from its own ``project`` / ``unproject``.

    A subclass is a frozen dataclass with ``width``, ``height``, ``fx``, ``fy``, ``cx``, ``cy``,
    ``theta_max`` and a ``_cache`` dict, and implements ``project``, ``unproject``, ``scaled``,
    ``to_dict``, ``model``, ``D`` and ``describe``.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    theta_max: float
    _cache: dict[str, Any]

    def unproject(self, uv: ArrayLike) -> tuple[FloatArray, BoolArray]:  # pragma: no cover
        raise NotImplementedError

    def __getstate__(self) -> dict[str, Any]:
        return getstate(self)

    def __setstate__(self, state: dict[str, Any]) -> None:
        setstate(self, state)

    @property
    def K(self) -> FloatArray:
        """(3, 3) float64 intrinsic matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def size(self) -> tuple[int, int]:
        """(width, height), pixels: OpenCV's ``imageSize`` order."""
        return (self.width, self.height)

    def in_image(self, uv: ArrayLike) -> BoolArray:
        """(..., 2) pixels to (...,) bool: True within [-0.5, W - 0.5] x [-0.5, H - 0.5]."""
        return in_image_bounds(uv, self.width, self.height)

    def in_image_circle(self, uv: ArrayLike) -> BoolArray:
        """(..., 2) pixels to (...,) bool: True inside the calibrated field of view
        (the pixel's bearing has incidence <= theta_max).

        Says nothing about the image bounds; combine with ``in_image``.
        """
        return self.unproject(uv)[1]

    def field_of_view_deg(self) -> tuple[float, float]:
        """(horizontal, vertical) field of view through the principal point, degrees.

        The sum of the incidences of the left and right (top and bottom) image edges at the
        principal point's row (column); edges beyond theta_max count at theta_max.
        """
        edges = np.array(
            [
                [-0.5, self.cy],
                [self.width - 0.5, self.cy],
                [self.cx, -0.5],
                [self.cx, self.height - 0.5],
            ]
        )
        b, _ = self.unproject(edges)
        theta = np.minimum(np.arccos(np.clip(b[:, 2], -1.0, 1.0)), self.theta_max)
        return (
            float(np.degrees(theta[0] + theta[1])),
            float(np.degrees(theta[2] + theta[3])),
        )

    def ray_directions(self) -> FloatArray:
        """Per-pixel bearings for ray casting, computed once per camera and cached.

        Returns:
            (height, width, 3) float64 unit vectors in the camera frame through each pixel centre
            (read-only; copy before modifying). ``valid_pixels()`` says which lie in the circle.
        """
        if "rays" not in self._cache:
            rays, valid = self.unproject(pixel_grid(self.width, self.height))
            rays.flags.writeable = False
            valid.flags.writeable = False
            self._cache["rays"], self._cache["rays_valid"] = rays, valid
        return self._cache["rays"]

    def valid_pixels(self) -> BoolArray:
        """(height, width) bool, read-only: pixel centres inside the image circle."""
        self.ray_directions()
        return self._cache["rays_valid"]

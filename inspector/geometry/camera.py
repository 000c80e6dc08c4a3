"""Camera models: Kannala–Brandt fisheye (OpenCV ``cv2.fisheye`` layout) and pinhole.

Frames and pixels:

- Points and bearings are in the camera frame, OpenCV axes: x right, y down, z forward; metres.
- Pixel coordinates ``(u, v)`` are float64 with OpenCV's convention: the centre of the top-left
  pixel is (0, 0), so the image spans [-0.5, width - 0.5] x [-0.5, height - 0.5].

Fisheye model (Kannala–Brandt, as ``cv2.fisheye`` with zero skew): for a point (x, y, z) at
incidence ``theta = atan2(sqrt(x² + y²), z)`` (0 on the optical axis, pi/2 sideways, pi straight
behind),

    theta_d = theta (1 + k1 theta² + k2 theta⁴ + k3 theta⁶ + k4 theta⁸)          (4 coefficients)
    theta_d = theta (1 + k1 theta² + ... + k6 theta¹²)                           (6 coefficients)
    u = fx theta_d x / sqrt(x² + y²) + cx,   v = fy theta_d y / sqrt(x² + y²) + cy.

For z > 0 this is exactly ``cv2.fisheye.projectPoints`` (which uses theta = atan(r / z) and so
mirrors points behind the camera into the image); using atan2 handles points at or beyond 90°.
The model is calibrated up to ``theta_max``: projections beyond it are flagged invalid, and the
image circle is the set of pixels with theta <= theta_max.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._camera_common import (
    CameraModelError,
    FisheyeBase,
    check_common,
    check_theta_max,
    describe_grid,
    get_number,
    get_numbers,
    getstate,
    grid_dict,
    in_image_bounds,
    normalise_intrinsics,
    pixel_grid,
    pixels_array,
    points_array,
    read_grid,
    scaled_grid,
    setstate,
)

__all__ = [
    "CameraModelError",
    "FisheyeCamera",
    "PinholeCamera",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

_NEWTON_ITERATIONS = 30
_NEWTON_STEP_TOL = 1e-7
_TABLE_SIZE = 4096


@dataclass(frozen=True)
class FisheyeCamera(FisheyeBase):
    """Kannala–Brandt fisheye camera (OpenCV ``cv2.fisheye`` layout; module docstring has the
    equations). Implements ``camera_model.CameraModel``.

    Attributes:
        width, height: image size, pixels.
        fx, fy: focal lengths, pixels per radian of theta_d.
        cx, cy: principal point, pixels (pixel-centre convention).
        k: 4 coefficients (k1..k4, ``cv2.fisheye``'s D) or 6 (radial polynomial up to theta¹³).
        theta_max: largest calibrated incidence angle, radians (in (0, pi]); theta_d(theta) must
            increase monotonically on [0, theta_max].
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    k: tuple[float, ...]
    theta_max: float
    _cache: dict[str, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    #: The ``model`` name of ``to_dict`` and of the recording's calibration record.
    model = "kannala_brandt"

    def __post_init__(self) -> None:
        check_common(self.width, self.height, self.fx, self.fy, self.cx, self.cy, "")
        k = tuple(float(v) for v in np.asarray(self.k, dtype=np.float64).reshape(-1))
        if len(k) not in (4, 6):
            raise CameraModelError(f"expected 4 or 6 coefficients, got {len(k)}", field="k")
        if not all(np.isfinite(k)):
            raise CameraModelError(f"coefficients must be finite, got {k}", field="k")
        tm = check_theta_max(self.theta_max)
        normalise_intrinsics(self)
        object.__setattr__(self, "k", k)
        object.__setattr__(self, "theta_max", tm)
        grid = np.linspace(0.0, tm, 2048)
        if np.any(self._dtheta_d(grid) <= 0.0):
            raise CameraModelError(
                f"theta_d(theta) is not increasing on [0, theta_max={tm:.4f} rad]; "
                "lower theta_max or fix the coefficients",
                field="theta_max",
            )

    # ---------------------------------------------------------------------------------------
    # Polynomial

    def _theta_d(self, theta: FloatArray) -> FloatArray:
        t2 = theta * theta
        acc = np.zeros_like(theta)
        for ki in reversed(self.k):
            acc = (acc + ki) * t2
        return theta * (1.0 + acc)

    def _dtheta_d(self, theta: FloatArray) -> FloatArray:
        t2 = theta * theta
        acc = np.zeros_like(theta)
        for i in reversed(range(len(self.k))):
            acc = (acc + (2 * i + 3) * self.k[i]) * t2
        return 1.0 + acc

    @cached_property
    def theta_limit(self) -> float:
        """End of the monotonic range of theta_d(theta) (>= theta_max, <= pi), radians.

        ``unproject`` searches theta in [0, theta_limit]; beyond ``theta_max`` results are flagged.
        """
        grid = np.linspace(self.theta_max, np.pi, 4096)
        bad = np.nonzero(self._dtheta_d(grid) <= 0.0)[0]
        return float(np.pi if bad.size == 0 else grid[max(bad[0] - 1, 0)])

    @cached_property
    def theta_d_max(self) -> float:
        """theta_d at theta_max: the radius of the image circle in normalised units."""
        return float(self._theta_d(np.array(self.theta_max)))

    @cached_property
    def _inverse_table(self) -> tuple[float, FloatArray]:
        """theta sampled on a uniform theta_d grid over the monotonic range: (step, theta)."""
        theta = np.linspace(0.0, self.theta_limit, 8192)
        td = self._theta_d(theta)
        grid = np.linspace(0.0, td[-1], _TABLE_SIZE)
        table = np.interp(grid, td, theta)
        table = self._newton(table, grid, np.zeros(grid.shape, dtype=bool))
        return float(grid[1]), table

    def _newton(self, theta: FloatArray, rd: FloatArray, fixed: BoolArray) -> FloatArray:
        lim = self.theta_limit
        for _ in range(_NEWTON_ITERATIONS):
            t2 = theta * theta
            poly = np.zeros_like(theta)
            dpoly = np.zeros_like(theta)
            for i in reversed(range(len(self.k))):
                poly += self.k[i]
                poly *= t2
                dpoly += (2 * i + 3) * self.k[i]
                dpoly *= t2
            poly += 1.0
            poly *= theta
            poly -= rd
            dpoly += 1.0
            step = np.divide(poly, dpoly, out=poly)
            step[fixed] = 0.0
            theta = np.clip(theta - step, 0.0, lim)
            # Quadratic convergence: after a step of size e the error is about e² (|f''/2f'| <~ 1
            # on the monotonic range), so a step below 1e-7 leaves an error near 1e-14 rad.
            if step.size == 0 or np.max(np.abs(step)) < _NEWTON_STEP_TOL:
                break
        return theta

    def theta_from_theta_d(self, theta_d: ArrayLike) -> tuple[FloatArray, BoolArray]:
        """Inverts the radial polynomial: Newton's method from a tabulated first guess.

        The first guess (linear interpolation in a table of theta on a uniform theta_d grid over
        the monotonic range) is within ~1e-7 rad, so one vectorised Newton step reaches ~1e-14 rad.

        Args:
            theta_d: (...,) distorted radii, normalised (pixels / focal length).

        Returns:
            ``(theta, valid)``: (...,) float64 incidence angles, radians, and (...,) bool, True
            where theta <= theta_max. Radii beyond the monotonic range give ``theta_limit``;
            non-finite radii give NaN.
        """
        rd = np.asarray(theta_d, dtype=np.float64)
        shape = rd.shape
        rd = rd.reshape(-1)
        finite = np.isfinite(rd)
        all_finite = bool(finite.all())
        rd_c = (
            rd if all_finite and bool((rd > 0.0).all()) else np.where(finite & (rd > 0.0), rd, 0.0)
        )
        step, table = self._inverse_table
        x = rd_c / step
        beyond = x >= table.shape[0] - 1
        x = np.minimum(x, table.shape[0] - 1.000001)
        i = x.astype(np.intp)
        w = x - i
        theta = table[i] * (1.0 - w) + table[i + 1] * w
        theta = self._newton(theta, rd_c, beyond | (rd_c <= 0.0))
        theta[beyond] = self.theta_limit
        if not all_finite:
            theta[~finite] = np.nan
        valid = finite & (rd >= 0.0) & (theta <= self.theta_max + 1e-12)
        return theta.reshape(shape), valid.reshape(shape)

    # ---------------------------------------------------------------------------------------
    # Matrices

    @property
    def D(self) -> FloatArray:
        """(4,) or (6,) float64 distortion coefficients; the (4,) form is ``cv2.fisheye``'s D."""
        return np.array(self.k, dtype=np.float64)

    # ---------------------------------------------------------------------------------------
    # Projection

    def project(self, points: ArrayLike) -> tuple[FloatArray, BoolArray]:
        """Projects points in the camera frame to pixels.

        Args:
            points: (..., 3) points (or directions) in the camera frame, metres.

        Returns:
            ``(uv, valid)``: (..., 2) float64 pixels and (..., ) bool. ``valid`` is False for the
            origin, non-finite points and points with incidence > theta_max (including any point
            behind the camera when theta_max <= pi/2). uv is computed for every finite point from
            the polynomial along the point's true azimuth (never mirrored); it is meaningless
            where valid is False. Points need not be inside the image: check ``in_image``.
        """
        p = points_array(points)
        x, y, z = p[..., 0], p[..., 1], p[..., 2]
        rho = np.hypot(x, y)
        theta = np.arctan2(rho, z)
        theta_d = self._theta_d(theta)
        safe = rho > 0.0
        scale = np.divide(theta_d, rho, out=np.zeros_like(rho), where=safe)
        uv = np.stack([self.fx * scale * x + self.cx, self.fy * scale * y + self.cy], axis=-1)
        finite = np.all(np.isfinite(p), axis=-1)
        valid = finite & ((rho > 0.0) | (z > 0.0)) & (theta <= self.theta_max)
        uv = np.where(finite[..., None], uv, np.nan)
        return uv, valid

    def unproject(self, uv: ArrayLike) -> tuple[FloatArray, BoolArray]:
        """Bearing vectors of pixels.

        Args:
            uv: (..., 2) pixel coordinates.

        Returns:
            ``(bearings, valid)``: (..., 3) float64 unit vectors in the camera frame and (...,)
            bool, True where the pixel lies inside the image circle (theta <= theta_max). Outside
            it the bearing is still a unit vector along the pixel's azimuth, at theta clamped to
            the model's monotonic range; do not trust it.
        """
        q = pixels_array(uv)
        mx = (q[..., 0] - self.cx) / self.fx
        my = (q[..., 1] - self.cy) / self.fy
        rd = np.hypot(mx, my)
        theta, valid = self.theta_from_theta_d(rd)  # NaN where rd is not finite
        b = np.empty((*rd.shape, 3), dtype=np.float64)
        scale = np.divide(np.sin(theta), rd, out=np.zeros_like(rd), where=rd > 0.0)
        np.multiply(scale, mx, out=b[..., 0])
        np.multiply(scale, my, out=b[..., 1])
        np.cos(theta, out=b[..., 2])
        if not valid.all():
            b[np.isnan(theta)] = np.nan
        return b, valid

    def in_image_circle(self, uv: ArrayLike) -> BoolArray:
        """(..., 2) pixels to (...,) bool: True inside the calibrated circle (theta <= theta_max).

        With fx != fy the "circle" is an ellipse in pixels. Says nothing about the image bounds;
        combine with ``in_image``.
        """
        q = pixels_array(uv)
        rd = np.hypot((q[..., 0] - self.cx) / self.fx, (q[..., 1] - self.cy) / self.fy)
        return rd <= self.theta_d_max

    # ---------------------------------------------------------------------------------------
    # Derived cameras and serialisation

    def scaled(self, width: int, height: int) -> FisheyeCamera:
        """The same optics sampled on a ``width`` x ``height`` grid (same k and theta_max)."""
        return FisheyeCamera(*scaled_grid(self, width, height), self.k, self.theta_max)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able description; ``FisheyeCamera.from_dict`` inverts it exactly."""
        return {**grid_dict(self, self.model), "k": list(self.k), "theta_max": self.theta_max}

    def describe(self) -> str:
        """One line for ``inspector info`` and the views: model, size, intrinsics, coefficients."""
        k = ", ".join(f"{v:.6g}" for v in self.k)
        return f"{describe_grid(self)}, k=[{k}], theta_max {np.degrees(self.theta_max):.1f} deg"

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], *, prefix: str = "") -> FisheyeCamera:
        """Builds a camera from ``to_dict``'s form.

        Args:
            d: the mapping.
            prefix: prepended to field names in errors (``"cam1."``).

        Raises:
            CameraModelError: a field is missing, of the wrong type or out of range; ``field``
                names it.
        """
        grid = read_grid(d, prefix, "kannala_brandt")
        k = d.get("k")
        if isinstance(k, list | tuple) and len(k) in (8, 12):
            raise CameraModelError(
                f"expected a list of 4 or 6 numbers, got {len(k)}: a camera with tangential "
                "(and thin-prism) terms is model 'fisheye624' with k (6), p (2) and s (4)",
                field=f"{prefix}k",
            )
        k = get_numbers(d, "k", prefix, (4, 6))
        theta_max = get_number(d, "theta_max", prefix, float)
        try:
            return cls(*grid, k, theta_max)
        except CameraModelError as exc:
            raise CameraModelError(exc.detail, field=f"{prefix}{exc.field}") from None


@dataclass(frozen=True)
class PinholeCamera:
    """Ideal pinhole camera (no distortion), e.g. a rectified virtual view.

    Attributes:
        width, height: image size, pixels.
        fx, fy: focal lengths, pixels.
        cx, cy: principal point, pixels (pixel-centre convention).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    _cache: dict[str, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        check_common(self.width, self.height, self.fx, self.fy, self.cx, self.cy, "")
        normalise_intrinsics(self)

    def __getstate__(self) -> dict[str, Any]:
        return getstate(self)

    def __setstate__(self, state: dict[str, Any]) -> None:
        setstate(self, state)

    @classmethod
    def from_fov(cls, width: int, height: int, hfov_deg: float) -> PinholeCamera:
        """Square-pixel camera with the given horizontal field of view, centred principal point."""
        if not 0.0 < hfov_deg < 180.0:
            raise ValueError(f"hfov_deg must be in (0, 180), got {hfov_deg}")
        f = (width / 2.0) / np.tan(np.radians(hfov_deg) / 2.0)
        return cls(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0)

    @property
    def K(self) -> FloatArray:
        """(3, 3) float64 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def size(self) -> tuple[int, int]:
        """(width, height), pixels."""
        return (self.width, self.height)

    def field_of_view_deg(self) -> tuple[float, float]:
        """(horizontal, vertical) field of view through the principal point, degrees."""
        left, right = (self.cx + 0.5) / self.fx, (self.width - 0.5 - self.cx) / self.fx
        top, bottom = (self.cy + 0.5) / self.fy, (self.height - 0.5 - self.cy) / self.fy
        return (
            float(np.degrees(np.arctan(left) + np.arctan(right))),
            float(np.degrees(np.arctan(top) + np.arctan(bottom))),
        )

    def project(
        self, points: ArrayLike, *, min_depth: float = 1e-9
    ) -> tuple[FloatArray, BoolArray]:
        """(..., 3) camera-frame points to ((..., 2) float64 pixels, (...,) bool valid).

        ``valid`` is True where z > ``min_depth`` (metres); elsewhere uv is NaN.
        """
        p = points_array(points)
        z = p[..., 2]
        valid = np.all(np.isfinite(p), axis=-1) & (z > min_depth)
        zs = np.where(valid, z, 1.0)
        uv = np.stack([self.fx * p[..., 0] / zs + self.cx, self.fy * p[..., 1] / zs + self.cy], -1)
        return np.where(valid[..., None], uv, np.nan), valid

    def unproject(self, uv: ArrayLike) -> tuple[FloatArray, BoolArray]:
        """(..., 2) pixels to ((..., 3) float64 unit bearings, (...,) bool valid: finite input)."""
        q = pixels_array(uv)
        b = np.stack(
            [
                (q[..., 0] - self.cx) / self.fx,
                (q[..., 1] - self.cy) / self.fy,
                np.ones(q.shape[:-1]),
            ],
            axis=-1,
        )
        b /= np.linalg.norm(b, axis=-1, keepdims=True)
        return b, np.all(np.isfinite(q), axis=-1)

    def in_image(self, uv: ArrayLike) -> BoolArray:
        """(..., 2) pixels to (...,) bool: True within [-0.5, W - 0.5] x [-0.5, H - 0.5]."""
        return in_image_bounds(uv, self.width, self.height)

    def ray_directions(self) -> FloatArray:
        """(height, width, 3) float64 unit bearings through pixel centres (cached, read-only)."""
        if "rays" not in self._cache:
            rays, _ = self.unproject(pixel_grid(self.width, self.height))
            rays.flags.writeable = False
            self._cache["rays"] = rays
        return self._cache["rays"]

    def scaled(self, width: int, height: int) -> PinholeCamera:
        """The same view sampled on a ``width`` x ``height`` grid."""
        return PinholeCamera(*scaled_grid(self, width, height))

    def to_dict(self) -> dict[str, Any]:
        """JSON-able description; ``PinholeCamera.from_dict`` inverts it exactly."""
        return grid_dict(self, "pinhole")

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], *, prefix: str = "") -> PinholeCamera:
        """Builds a camera from ``to_dict``'s form; CameraModelError names a bad field."""
        grid = read_grid(d, prefix, "pinhole")
        try:
            return cls(*grid)
        except CameraModelError as exc:
            raise CameraModelError(exc.detail, field=f"{prefix}{exc.field}") from None

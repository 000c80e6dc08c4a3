"""Fisheye624: radial (6), tangential (2) and thin-prism (4) fisheye model.

This is the camera model of Project Aria's SLAM and RGB cameras and of Quest 3's tracking
cameras as published in HOT3D (projectaria_tools calls it ``FisheyeRadTanThinPrism``, HOT3D's
files ``CameraModelType.FISHEYE624``). Frames and pixels are those of ``camera.py``: camera frame
x right, y down, z forward (metres); pixel centres at integer (u, v).

For a point (x, y, z) at incidence ``theta = atan2(rho, z)``, ``rho = sqrt(x² + y²)``:

    theta_d = theta (1 + k0 theta² + k1 theta⁴ + ... + k5 theta¹²)            (radial)
    (xr, yr) = theta_d (x, y) / rho,   r² = xr² + yr²
    ux = xr + (2 xr² + r²) p0 + 2 xr yr p1 + s0 r² + s1 r⁴                   (tangential,
    uy = yr + (2 yr² + r²) p1 + 2 xr yr p0 + s2 r² + s3 r⁴                    thin prism)
    u = fx ux + cx,   v = fy uy + cy.

The radial part is the 6-coefficient Kannala-Brandt model of ``FisheyeCamera`` (so dropping p and
s gives exactly that camera). For z > 0 this is projectaria's formula (which writes theta =
atan(rho / z) and so mirrors points behind the camera); atan2 handles incidences at or beyond 90°,
as ``FisheyeCamera`` does.

Unprojection inverts the two steps: Newton's method on the 2x2 tangential + thin-prism map (its
derivative is closed-form; the projection's Jacobian with respect to the point is never needed),
then the radial polynomial's inverse of ``FisheyeCamera.theta_from_theta_d``. Both converge to
about 1e-15 (normalised units, radians) inside the valid field of view.

Valid field of view: incidences up to ``theta_max``. A calibration file rarely states it (HOT3D's
``max_solid_angle`` is unreliable, and HOT3D's own loader overrides it), so
``default_theta_max`` derives one: the incidence that covers the whole image (its farthest border
pixel plus 1°), but no farther than where the radial polynomial's slope d theta_d / d theta falls
below ``MIN_RADIAL_SLOPE`` (the lens' calibrated range ends well before the polynomial turns).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._camera_common import (
    CameraModelError,
    FisheyeBase,
    check_common,
    describe_grid,
    get_number,
    get_numbers,
    grid_dict,
    normalise_intrinsics,
    pixels_array,
    points_array,
    read_grid,
    scaled_grid,
)
from .camera import FisheyeCamera

__all__ = ["MIN_RADIAL_SLOPE", "Fisheye624Camera", "default_theta_max"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Smallest d theta_d / d theta (1 on the optical axis) that ``default_theta_max`` accepts.
MIN_RADIAL_SLOPE = 0.2
#: Margin beyond the farthest image pixel's incidence in ``default_theta_max``, radians.
COVER_MARGIN_RAD = float(np.radians(1.0))

_NEWTON_ITERATIONS = 20
_NEWTON_STEP_TOL = 1e-7
#: A point whose last Newton step is larger did not converge (unproject flags it invalid).
_CONVERGED_STEP = 1e-6
_PARAM_LAYOUT = "f, cx, cy, k0..k5, p0, p1, s0..s3"


def _distort(
    xr: FloatArray, yr: FloatArray, p: Sequence[float], s: Sequence[float]
) -> tuple[FloatArray, FloatArray]:
    """Tangential + thin-prism map (xr, yr) -> (ux, uy), normalised units."""
    r2 = xr * xr + yr * yr
    t = 2.0 * (p[0] * xr + p[1] * yr)
    ux = xr + t * xr + p[0] * r2 + (s[0] + s[1] * r2) * r2
    uy = yr + t * yr + p[1] * r2 + (s[2] + s[3] * r2) * r2
    return ux, uy


def _distort_jacobian(
    xr: FloatArray, yr: FloatArray, p: Sequence[float], s: Sequence[float]
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """d(ux, uy) / d(xr, yr) as its four entries (a, b; c, d)."""
    r2 = xr * xr + yr * yr
    gx = 2.0 * (s[0] + 2.0 * s[1] * r2)
    gy = 2.0 * (s[2] + 2.0 * s[3] * r2)
    a = 1.0 + 6.0 * p[0] * xr + 2.0 * p[1] * yr + gx * xr
    b = 2.0 * (p[1] * xr + p[0] * yr) + gx * yr
    c = 2.0 * (p[0] * yr + p[1] * xr) + gy * xr
    d = 1.0 + 2.0 * p[0] * xr + 6.0 * p[1] * yr + gy * yr
    return a, b, c, d


def default_theta_max(
    width: int,
    height: int,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    k: Sequence[float],
    p: Sequence[float],
    s: Sequence[float],
) -> float:
    """The valid field of view of a calibration that does not state one, radians.

    The incidence of the image's farthest border point (pixel edges) plus ``COVER_MARGIN_RAD``,
    capped where the radial slope d theta_d / d theta first drops below ``MIN_RADIAL_SLOPE``
    (then part of the image lies outside the valid field of view, as on fisheye images whose
    corners are vignetted).
    """
    radial = FisheyeCamera(width, height, fx, fy, cx, cy, tuple(k), np.radians(1.0))
    theta = np.linspace(0.0, np.pi, 20001)
    low = np.flatnonzero(radial._dtheta_d(theta) < MIN_RADIAL_SLOPE)
    theta_slope = float(theta[max(low[0] - 1, 1)] if low.size else np.pi)
    provisional = Fisheye624Camera(width, height, fx, fy, cx, cy, k, p, s, theta_slope)
    n = 512
    u = np.linspace(-0.5, width - 0.5, n)
    v = np.linspace(-0.5, height - 0.5, n)
    border = np.concatenate(
        [
            np.stack([u, np.full(n, -0.5)], -1),
            np.stack([u, np.full(n, height - 0.5)], -1),
            np.stack([np.full(n, -0.5), v], -1),
            np.stack([np.full(n, width - 0.5), v], -1),
        ]
    )
    b, valid = provisional.unproject(border)
    if not valid.all():
        return theta_slope
    theta_cover = float(np.max(np.arccos(np.clip(b[:, 2], -1.0, 1.0))))
    return min(theta_cover + COVER_MARGIN_RAD, theta_slope)


@dataclass(frozen=True, init=False)
class Fisheye624Camera(FisheyeBase):
    """Fisheye624 camera (module docstring has the equations). Implements
    ``camera_model.CameraModel``.

    Attributes:
        width, height: image size, pixels.
        fx, fy: focal lengths, pixels per normalised unit.
        cx, cy: principal point, pixels (pixel-centre convention).
        k: (k0, ..., k5) radial coefficients (theta³ ... theta¹³).
        p: (p0, p1) tangential coefficients.
        s: (s0, s1, s2, s3) thin-prism coefficients.
        theta_max: largest valid incidence angle, radians (in (0, pi]); None derives it
            (``default_theta_max``). theta_d must increase on [0, theta_max] and the tangential
            and thin-prism map must not fold the image there.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    k: tuple[float, ...]
    p: tuple[float, ...]
    s: tuple[float, ...]
    theta_max: float
    _cache: dict[str, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    #: The ``model`` name of ``to_dict``, of the calibration record and of the Foxglove
    #: ``CameraCalibration.distortion_model`` (a project name: Foxglove has no Fisheye624).
    model = "fisheye624"

    # An explicit __init__ (dataclass(init=False)): it takes k, p, s as any sequence and
    # theta_max=None, and stores tuples and a float, so the attributes have one type each.
    def __init__(
        self,
        width: int,
        height: int,
        fx: float,
        fy: float,
        cx: float,
        cy: float,
        k: Sequence[float],
        p: Sequence[float],
        s: Sequence[float],
        theta_max: float | None = None,
    ) -> None:
        check_common(width, height, fx, fy, cx, cy, "")
        set_ = object.__setattr__
        intrinsics = {"width": width, "height": height, "fx": fx, "fy": fy, "cx": cx, "cy": cy}
        for name, value in intrinsics.items():
            set_(self, name, value)
        set_(self, "_cache", {})
        for name, coeffs, n in (("k", k, 6), ("p", p, 2), ("s", s, 4)):
            vals = tuple(float(v) for v in np.asarray(coeffs, np.float64).ravel())
            if len(vals) != n:
                raise CameraModelError(f"expected {n} coefficients, got {len(vals)}", field=name)
            if not all(np.isfinite(vals)):
                raise CameraModelError(f"coefficients must be finite, got {vals}", field=name)
            set_(self, name, vals)
        normalise_intrinsics(self)
        if theta_max is None:
            theta_max = default_theta_max(
                self.width, self.height, self.fx, self.fy, self.cx, self.cy, self.k, self.p, self.s
            )
        set_(self, "theta_max", theta_max)
        # The radial part checks theta_max's range and the polynomial's monotonicity.
        set_(self, "_radial", self._radial_camera())
        self._check_no_fold()

    # ---------------------------------------------------------------------------------------
    # Construction helpers

    def _radial_camera(self) -> FisheyeCamera:
        return FisheyeCamera(
            self.width, self.height, self.fx, self.fy, self.cx, self.cy, self.k, self.theta_max
        )

    @cached_property
    def _radial(self) -> FisheyeCamera:
        """The 6-coefficient Kannala-Brandt camera of the radial part (rebuilt after unpickling)."""
        return self._radial_camera()

    def _check_no_fold(self) -> None:
        theta = np.linspace(0.0, self.theta_max, 96)
        phi = np.linspace(-np.pi, np.pi, 97)
        td = self._radial._theta_d(theta)[:, None]
        a, b, c, d = _distort_jacobian(td * np.cos(phi), td * np.sin(phi), self.p, self.s)
        det = a * d - b * c
        if np.any(det <= 0.0):
            i = int(np.argmax((det <= 0.0).any(axis=1)))
            raise CameraModelError(
                f"the tangential and thin-prism terms fold the image at incidence "
                f"{np.degrees(theta[i]):.1f} deg (within theta_max); lower theta_max or fix p, s",
                field="theta_max",
            )

    @classmethod
    def from_params(
        cls,
        width: int,
        height: int,
        params: Sequence[float],
        *,
        theta_max: float | None = None,
    ) -> Fisheye624Camera:
        """A camera from projectaria's parameter vector.

        Args:
            width, height: image size, pixels.
            params: 15 numbers ``[f, cx, cy, k0..k5, p0, p1, s0..s3]`` (one focal length, as in
                Aria's calibration files) or 16 ``[fx, fy, cx, cy, k0..k5, p0, p1, s0..s3]`` (as
                in Quest 3's ``camera_models.json`` and HOT3D-Clips' ``cameras.json``).
            theta_max: valid incidence limit, radians; None derives it.

        Raises:
            CameraModelError: another number of parameters (``field`` = ``projection_params``),
                or a bad value.
        """
        vals = list(params) if isinstance(params, list | tuple | np.ndarray) else None
        if vals is None or not all(
            isinstance(v, int | float | np.floating) and not isinstance(v, bool) for v in vals
        ):
            raise CameraModelError(
                f"expected a list of numbers ({_PARAM_LAYOUT}), got {params!r}",
                field="projection_params",
            )
        if len(vals) == 15:
            fx = fy = float(vals[0])
            rest = vals[1:]
        elif len(vals) == 16:
            fx, fy = float(vals[0]), float(vals[1])
            rest = vals[2:]
        else:
            raise CameraModelError(
                f"Fisheye624 has 15 parameters ({_PARAM_LAYOUT}) or 16 (fx and fy separate), "
                f"got {len(vals)}",
                field="projection_params",
            )
        cx, cy = float(rest[0]), float(rest[1])
        d = [float(v) for v in rest[2:]]
        return cls(width, height, fx, fy, cx, cy, d[:6], d[6:8], d[8:12], theta_max)

    # ---------------------------------------------------------------------------------------
    # Matrices

    @property
    def D(self) -> FloatArray:
        """(12,) float64 distortion coefficients in projectaria's order: k0..k5, p0, p1, s0..s3."""
        return np.array([*self.k, *self.p, *self.s], dtype=np.float64)

    # ---------------------------------------------------------------------------------------
    # Projection

    def project(self, points: ArrayLike) -> tuple[FloatArray, BoolArray]:
        """Projects points in the camera frame to pixels.

        Args:
            points: (..., 3) points (or directions) in the camera frame, metres.

        Returns:
            ``(uv, valid)``: (..., 2) float64 pixels and (...,) bool. ``valid`` is False for the
            origin, non-finite points and points with incidence > theta_max. uv is computed for
            every finite point along the point's true azimuth (never mirrored); it is meaningless
            where valid is False. Points need not be inside the image: check ``in_image``.
        """
        p = points_array(points)
        x, y, z = p[..., 0], p[..., 1], p[..., 2]
        rho = np.hypot(x, y)
        theta = np.arctan2(rho, z)
        scale = np.divide(
            self._radial._theta_d(theta), rho, out=np.zeros_like(rho), where=rho > 0.0
        )
        ux, uy = _distort(scale * x, scale * y, self.p, self.s)
        uv = np.stack([self.fx * ux + self.cx, self.fy * uy + self.cy], axis=-1)
        finite = np.all(np.isfinite(p), axis=-1)
        valid = finite & ((rho > 0.0) | (z > 0.0)) & (theta <= self.theta_max)
        return np.where(finite[..., None], uv, np.nan), valid

    def _undistort(
        self, ux: FloatArray, uy: FloatArray
    ) -> tuple[FloatArray, FloatArray, BoolArray]:
        """Inverts the tangential + thin-prism map by Newton's method: (xr, yr, converged).

        Starts from one fixed-point step (x0 = u - (D(u) - u)), then takes Newton steps with the
        closed-form 2x2 derivative. The map is the identity plus terms of order |p|, |s| (~1e-3),
        so Newton's error after a step e is below ~0.1 e²: a step under ``_NEWTON_STEP_TOL``
        (1e-7) leaves an error near 1e-15, and two steps usually get there.
        """
        finite = np.isfinite(ux) & np.isfinite(uy)
        tu = np.where(finite, ux, 0.0)
        tv = np.where(finite, uy, 0.0)
        p, s = self.p, self.s
        d0x, d0y = _distort(tu, tv, p, s)
        xr = 2.0 * tu - d0x
        yr = 2.0 * tv - d0y
        step = np.full(tu.shape, np.inf)
        for _ in range(_NEWTON_ITERATIONS):
            fx, fy = _distort(xr, yr, p, s)
            fx -= tu
            fy -= tv
            a, b, c, d = _distort_jacobian(xr, yr, p, s)
            det = a * d - b * c
            det = np.where(np.abs(det) > 1e-12, det, 1e-12)
            dx = (d * fx - b * fy) / det
            dy = (a * fy - c * fx) / det
            xr -= dx
            yr -= dy
            step = np.maximum(np.abs(dx), np.abs(dy))
            if step.size == 0 or float(step.max()) < _NEWTON_STEP_TOL:
                break
        ok = finite & (step < _CONVERGED_STEP)
        return np.where(finite, xr, np.nan), np.where(finite, yr, np.nan), ok

    def unproject(self, uv: ArrayLike) -> tuple[FloatArray, BoolArray]:
        """Bearing vectors of pixels.

        Args:
            uv: (..., 2) pixel coordinates.

        Returns:
            ``(bearings, valid)``: (..., 3) float64 unit vectors in the camera frame and (...,)
            bool, True where the pixel's incidence is within theta_max (and the inversion
            converged). Elsewhere the bearing is a unit vector along the pixel's azimuth at an
            incidence clamped to the model's monotonic range; do not trust it. Non-finite pixels
            give NaN.
        """
        q = pixels_array(uv)
        xr, yr, ok = self._undistort(
            (q[..., 0] - self.cx) / self.fx, (q[..., 1] - self.cy) / self.fy
        )
        rd = np.hypot(xr, yr)
        theta, valid = self._radial.theta_from_theta_d(rd)  # NaN where rd is not finite
        b = np.empty((*rd.shape, 3), dtype=np.float64)
        scale = np.divide(np.sin(theta), rd, out=np.zeros_like(rd), where=rd > 0.0)
        np.multiply(scale, xr, out=b[..., 0])
        np.multiply(scale, yr, out=b[..., 1])
        np.cos(theta, out=b[..., 2])
        if not valid.all():
            b[np.isnan(theta)] = np.nan
        return b, valid & ok

    # ---------------------------------------------------------------------------------------
    # Derived cameras and serialisation

    def scaled(self, width: int, height: int) -> Fisheye624Camera:
        """The same optics sampled on a ``width`` x ``height`` grid (same k, p, s, theta_max).

        Exact for any scale: the distortion acts before the focal lengths.
        """
        return Fisheye624Camera(
            *scaled_grid(self, width, height), self.k, self.p, self.s, self.theta_max
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-able description; ``Fisheye624Camera.from_dict`` inverts it exactly."""
        return {
            **grid_dict(self, self.model),
            "k": list(self.k),
            "p": list(self.p),
            "s": list(self.s),
            "theta_max": self.theta_max,
        }

    def describe(self) -> str:
        """One line for ``inspector info`` and the views: model, size, intrinsics, coefficients."""

        def fmt(v: tuple[float, ...]) -> str:
            return ", ".join(f"{x:.6g}" for x in v)

        return (
            f"{describe_grid(self)}, k=[{fmt(self.k)}], p=[{fmt(self.p)}], "
            f"s=[{fmt(self.s)}], theta_max {np.degrees(self.theta_max):.1f} deg"
        )

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], *, prefix: str = "") -> Fisheye624Camera:
        """Builds a camera from ``to_dict``'s form (``theta_max`` may be omitted: derived).

        Raises:
            CameraModelError: a field is missing, of the wrong type or out of range; ``field``
                names it (with ``prefix``, e.g. ``"cam1.p"``).
        """
        grid = read_grid(d, prefix, cls.model, default_model=False)
        k = get_numbers(d, "k", prefix, (6,))
        p = get_numbers(d, "p", prefix, (2,))
        s = get_numbers(d, "s", prefix, (4,))
        theta_max = (
            get_number(d, "theta_max", prefix, float) if d.get("theta_max") is not None else None
        )
        try:
            return cls(*grid, k, p, s, theta_max)
        except CameraModelError as exc:
            raise CameraModelError(exc.detail, field=f"{prefix}{exc.field}") from None

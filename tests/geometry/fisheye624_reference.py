"""An independent implementation of the published Fisheye624 formula, in 40-digit arithmetic.

Written from projectaria_tools' description of ``FisheyeRadTanThinPrism`` (a = x/z, b = y/z,
r = |(a, b)|, th = atan(r), cos(phi) = a/r, sin(phi) = b/r, th_d = th + k0 th³ + ... + k5 th¹³,
(x_r, y_r) = th_d (cos phi, sin phi), tangential [(2 x_r² + r_d²) p0 + 2 x_r y_r p1,
(2 y_r² + r_d²) p1 + 2 x_r y_r p0], thin prism [s0 r_d² + s1 r_d⁴, s2 r_d² + s3 r_d⁴]), point by
point with mpmath and no code shared with ``inspector.geometry``. For z <= 0 (incidence >= 90°),
where the published formula mirrors the point, th is the incidence angle atan2(rho, z), which is
what the project's model uses there.
"""

from __future__ import annotations

from collections.abc import Sequence

import mpmath as mp

mp.mp.dps = 40


def _params(cam) -> tuple:
    f = [mp.mpf(float(v)) for v in (cam.fx, cam.fy, cam.cx, cam.cy)]
    k = [mp.mpf(float(v)) for v in cam.k]
    p = [mp.mpf(float(v)) for v in cam.p]
    s = [mp.mpf(float(v)) for v in cam.s]
    return f, k, p, s


def _distort(xr, yr, p, s):
    rd2 = xr * xr + yr * yr
    ux = xr + (2 * xr * xr + rd2) * p[0] + 2 * xr * yr * p[1] + s[0] * rd2 + s[1] * rd2 * rd2
    uy = yr + (2 * yr * yr + rd2) * p[1] + 2 * xr * yr * p[0] + s[2] * rd2 + s[3] * rd2 * rd2
    return ux, uy


def _theta_d(th, k):
    return th + sum(ki * th ** (2 * i + 3) for i, ki in enumerate(k))


def project(cam, point: Sequence[float]) -> tuple[float, float]:
    """Pixel (u, v) of one camera-frame point."""
    (fx, fy, cx, cy), k, p, s = _params(cam)
    x, y, z = (mp.mpf(float(v)) for v in point)
    if z > 0:
        a, b = x / z, y / z
        r = mp.sqrt(a * a + b * b)
        th = mp.atan(r)
        cos_phi, sin_phi = (a / r, b / r) if r > 0 else (mp.mpf(1), mp.mpf(0))
    else:
        rho = mp.sqrt(x * x + y * y)
        th = mp.atan2(rho, z)
        cos_phi, sin_phi = (x / rho, y / rho) if rho > 0 else (mp.mpf(1), mp.mpf(0))
    th_d = _theta_d(th, k)
    ux, uy = _distort(th_d * cos_phi, th_d * sin_phi, p, s)
    return float(fx * ux + cx), float(fy * uy + cy)


def unproject(cam, u: float, v: float) -> tuple[float, float, float]:
    """Unit bearing of one pixel, by root finding on the formula above."""
    (fx, fy, cx, cy), k, p, s = _params(cam)
    tu, tv = (mp.mpf(float(u)) - cx) / fx, (mp.mpf(float(v)) - cy) / fy
    xr, yr = mp.findroot(
        lambda a, b: tuple(d - t for d, t in zip(_distort(a, b, p, s), (tu, tv), strict=True)),
        (tu, tv),
    )
    rd = mp.sqrt(xr * xr + yr * yr)
    if rd == 0:
        return 0.0, 0.0, 1.0
    # Bracketed (the polynomial may turn just beyond the valid field of view).
    lo, hi = mp.mpf(0), mp.mpf(float(cam.theta_max)) + mp.mpf("0.001")
    th = mp.findroot(lambda t: _theta_d(t, k) - rd, (lo, hi), solver="illinois")
    return (
        float(mp.sin(th) * xr / rd),
        float(mp.sin(th) * yr / rd),
        float(mp.cos(th)),
    )

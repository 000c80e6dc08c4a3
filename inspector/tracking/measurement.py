"""A detection as a measurement of the tip: a 3D point with its covariance in the ray frame.

A stereo detection carries two independent depths of the tip along cam0's line of sight ``b``:

- the network's: its lifted tip ``p_net = b(u0, v0) z0 / b_z`` (``Candidate.tip_cam0``), whose
  error is large, heavy-tailed and slowly varying (it stays biased for seconds);
- the stereo one: the triangulation of its own two tip pixels ``(u0, v0)``, ``(u1, v1)`` with
  the rig, whose error grows with the square of the range (disparity) but is nearly
  independent of the network's.

The measurement keeps ``p_net``'s direction (both points share ``(u0, v0)``, so their lateral
errors are the same error and are not averaged) and takes the inverse-variance mean of the two
depths along it::

    d = (d_net / s_net² + d_st / s_st²) / (1 / s_net² + 1 / s_st²),   s² = 1 / (1/s_net² + 1/s_st²)
    s_net = depth_m + depth_per_m * range,   s_st = stereo_per_m2 * range²

The covariance is ``s_lat² (I - b b^T) + s² b b^T`` with ``s_lat = lateral_rad * range``; every
sigma is multiplied by ``1 + score_noise * (1 - score)``, so a doubtful detection counts less. The
stereo depth is left out when the variant gives no cam1 pixel, when the rays miss each other by
more than ``stereo_max_gap_m`` (a wrong cam1 pixel) or when ``stereo_per_m2`` is 0.

Either depth can be gross on its own (a wrong cam1 pixel, a network depth off by centimetres), so
a candidate with both offers three readings of the same detection: the fused one, the network's
depth alone and the stereo depth alone, each with its covariance. The filter associates the
reading of highest likelihood under its prediction (``filter.TipFilter.associate``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from inspector.geometry.rig import StereoRig

from .inputs import Candidate
from .params import TrackerParams

__all__ = ["Measurement", "measurements", "ray_covariance"]

FloatArray = NDArray[np.float64]

_I3 = np.eye(3)


def _stereo_depth(rig: StereoRig, b0: FloatArray, uv1: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Depth along cam0's rays ``b0`` (N, 3) of their closest approach to cam1's rays through
    ``uv1`` (N, 2) pixels, and the gap between the rays there, metres (NaN where the rays do
    not meet in front of both cameras). The midpoint triangulation of ``StereoRig.triangulate``
    with cam0's bearing already known: the detection's tip lies on it, so only cam1's pixel is
    unprojected."""
    b1_cam1, ok = rig.cam1.unproject(uv1)
    R, c1 = rig.T_cam0_cam1[:3, :3], rig.T_cam0_cam1[:3, 3]
    b1 = b1_cam1 @ R.T
    c = np.einsum("ij,ij->i", b0, b1)
    d0, d1 = b0 @ c1, b1 @ c1
    denom = 1.0 - c * c
    ok &= denom > 1e-12
    denom = np.where(ok, denom, 1.0)
    s = (d0 - c * d1) / denom  # along b0
    u = (c * d0 - d1) / denom  # along b1 from cam1's centre
    ok &= (s > 0.0) & (u > 0.0)
    gap = np.linalg.norm(s[:, None] * b0 - (c1 + u[:, None] * b1), axis=1)
    # The midpoint's depth along b0 (as triangulate's point, projected on the ray).
    mid = 0.5 * (s[:, None] * b0 + c1 + u[:, None] * b1)
    depth = np.einsum("ij,ij->i", mid, b0)
    return np.where(ok, depth, np.nan), np.where(ok, gap, np.inf)


def ray_covariance(p: FloatArray, sigma_lateral_m: float, sigma_along_m: float) -> FloatArray:
    """(3, 3) covariance, m², of a point ``p`` (3,) in cam0: ``sigma_lateral_m`` across the line
    of sight from cam0's origin, ``sigma_along_m`` along it."""
    b = p / max(float(np.sqrt(p @ p)), 1e-9)
    lat2 = sigma_lateral_m * sigma_lateral_m
    return lat2 * _I3 + (sigma_along_m * sigma_along_m - lat2) * (b[:, None] * b[None, :])


@dataclass(frozen=True, eq=False)
class Measurement:
    """One candidate as a measurement.

    Attributes:
        candidate: the detection.
        z: (3,) float64 measured tip in cam0, metres.
        R: (3, 3) float64 its noise covariance, m².
        depth: which depth it carries: ``fused``, ``network`` or ``stereo``.
    """

    candidate: Candidate
    z: FloatArray
    R: FloatArray
    depth: str


def measurements(
    candidates: Sequence[Candidate], params: TrackerParams, rig: StereoRig | None = None
) -> list[Measurement]:
    """The measurements of a frame's candidates (module docstring).

    Args:
        candidates: the frame's usable detections.
        params: ``lateral_rad``, ``depth_m``, ``depth_per_m``, ``stereo_per_m2``,
            ``stereo_max_gap_m``.
        rig: the stereo rig (pixels of the candidates' ``tip_uv``); None: no stereo depth.
    """
    if not candidates:
        return []
    stereo_depth = np.full(len(candidates), np.nan)
    pairs = [k for k, c in enumerate(candidates) if c.tip_uv1 is not None]
    if rig is not None and params.stereo_per_m2 > 0 and pairs:
        b0 = np.array([candidates[k].tip_cam0 for k in pairs])
        uv1 = np.array([candidates[k].tip_uv1 for k in pairs])
        depth, gap = _stereo_depth(rig, b0 / np.linalg.norm(b0, axis=1, keepdims=True), uv1)
        for j, k in enumerate(pairs):
            if np.isfinite(depth[j]) and gap[j] <= params.stereo_max_gap_m:
                stereo_depth[k] = depth[j]
    out = []
    for k, c in enumerate(candidates):
        p = c.tip_cam0
        rng = float(np.sqrt(p @ p))
        # A less certain detection is a noisier one: sigmas grow as the score falls.
        m = 1.0 + params.score_noise * (1.0 - float(np.clip(c.score, 0.0, 1.0)))
        lat = params.lateral_rad * rng * m
        s_net = (params.depth_m + params.depth_per_m * rng) * m
        net = Measurement(c, p, ray_covariance(p, lat, s_net), "network")
        if not np.isfinite(stereo_depth[k]):
            out.append(net)
            continue
        s_st = params.stereo_per_m2 * rng * rng * m
        w_net, w_st = 1.0 / s_net**2, 1.0 / s_st**2
        d = (rng * w_net + stereo_depth[k] * w_st) / (w_net + w_st)
        z = p * (d / rng)
        z_st = p * (stereo_depth[k] / rng)
        out.append(
            Measurement(c, z, ray_covariance(z, lat, float(np.sqrt(1.0 / (w_net + w_st)))), "fused")
        )
        out.append(net)
        out.append(Measurement(c, z_st, ray_covariance(z_st, lat, s_st), "stereo"))
    return out

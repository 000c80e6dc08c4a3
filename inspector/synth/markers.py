"""Retro-reflective tracking markers in the headset's images: anti-aliased, bright, occludable.

The paper's markers are 9.5 mm Vicon spheres on the controller (the CB constellation), placed so
that the hand hides them most of the time; when one shows it is "approximately 2.5 pixels wide on
average in training images" (§3.2; 320x240, so about 5 px at 640x480). They are retro-reflective
and the headset's cameras see through IR illuminators beside the lenses, so a visible marker
sends the illuminator's light straight back into the lens: it is far brighter than the skin or
the room under any room lighting, and clips the sensor at its core.

A 2.5 px sphere cannot be drawn with one ray per pixel (it would cover 0 to 9 pixel centres
depending on where it falls), so markers are splatted here after the ray-cast of everything
else: each pixel of a small patch around the marker is sampled with ``SUPERSAMPLE``² sub-pixel
bearings (the exact fisheye model's ``unproject``), each sample ray is intersected with the
sphere and kept where it lies in front of the depth the ray-cast left in that pixel. The pixel
becomes ``(1 - coverage) · shade + coverage · MARKER_COUNTS``, so a marker's brightness and
width fall off smoothly at its rim and where a finger crosses it.

Modes (``inspector synth --markers``):

- ``as-captured``: markers occluded by hand, controller and arms (the physical capture);
- ``always``: every marker in front of the camera is drawn over whatever lies before it, so each
  frame shows the whole constellation (a controlled experiment: the markers are always there);
- ``never``: no marker is drawn (the marker-free render of the same frame).

The visible fraction of each marker (unoccluded samples over the samples that hit the sphere)
and its projected area are returned for the truth record: a marker is *visible* when what shows
of it covers at least ``VISIBLE_AREA_PX`` of a pixel (a sliver that faint changes its pixel by
less than about 15 grey levels after the sensor's blur; anything more is there to be seen, and
to be painted out by the audit).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from inspector.errors import InputError
from inspector.geometry import CameraModel

from .raycast import sphere_t

__all__ = [
    "MARKER_COUNTS",
    "MARKER_MODES",
    "SUPERSAMPLE",
    "VISIBLE_AREA_PX",
    "MarkerMode",
    "MarkerSplat",
    "check_marker_mode",
    "splat_markers",
]

MarkerMode = Literal["as-captured", "always", "never"]
MARKER_MODES: tuple[MarkerMode, ...] = ("as-captured", "always", "never")
#: Sub-pixel samples per pixel side (16 rays per pixel of a marker's patch).
SUPERSAMPLE = 4
#: Sensor counts (before vignetting, blur and clipping) of a fully covered marker pixel: the
#: illuminator's return clips the 8-bit sensor (255) at the core, whatever the room's lighting.
MARKER_COUNTS = 420.0
#: Area of a marker that must show, in pixels, for the truth to call it visible.
VISIBLE_AREA_PX = 0.1


def check_marker_mode(mode: str) -> MarkerMode:
    """``mode`` if it is one of :data:`MARKER_MODES`.

    Raises:
        InputError: any other value.
    """
    if mode not in MARKER_MODES:
        raise InputError(
            f"markers {mode!r}: expected one of {', '.join(MARKER_MODES)}", field="markers"
        )
    return mode


@dataclass(frozen=True)
class MarkerSplat:
    """What splatting did in one image.

    Attributes:
        visible_fraction: (M,) float64 share of each marker's projected disk drawn (0 when
            behind the camera, outside the image or occluded; 0 for every marker in ``never``).
        area_px: (M,) float64 projected area of each marker's disk, pixels (occlusion ignored).
    """

    visible_fraction: NDArray[np.float64]
    area_px: NDArray[np.float64]

    @property
    def visible_area_px(self) -> NDArray[np.float64]:
        """(M,) float64: the area of each marker that shows, pixels."""
        return self.visible_fraction * self.area_px

    @property
    def visible(self) -> NDArray[np.bool_]:
        """(M,) bool: at least :data:`VISIBLE_AREA_PX` of the marker shows."""
        return self.visible_area_px >= VISIBLE_AREA_PX


def _patch_bounds(
    camera: CameraModel, c: NDArray[np.float64], r: float
) -> tuple[int, int, int, int] | None:
    """Pixel bounds (u0, u1, v0, v1), inclusive, of the sphere's silhouette plus a margin."""
    d = float(np.linalg.norm(c))
    if d <= r * 1.01:
        return None
    axis = c / d
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(axis, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    beta = np.arcsin(min(r / d, 1.0)) * 1.05
    ang = np.linspace(0.0, 2 * np.pi, 12, endpoint=False)
    rim = np.cos(beta) * axis + np.sin(beta) * (
        np.cos(ang)[:, None] * e1 + np.sin(ang)[:, None] * e2
    )
    uv, ok = camera.project(np.vstack([axis, rim]))
    if not ok.all():
        return None
    u0, v0 = np.floor(uv.min(axis=0) - 1.0).astype(int)
    u1, v1 = np.ceil(uv.max(axis=0) + 1.0).astype(int)
    u0, v0 = max(u0, 0), max(v0, 0)
    u1, v1 = min(u1, camera.width - 1), min(v1, camera.height - 1)
    if u0 > u1 or v0 > v1:
        return None
    return int(u0), int(u1), int(v0), int(v1)


def splat_markers(
    camera: CameraModel,
    centres: NDArray[np.float64],
    radii_m: NDArray[np.float64],
    shade: NDArray[np.float32],
    depth: NDArray[np.float32],
    obj: NDArray[np.uint8] | None,
    *,
    level: float,
    mode: MarkerMode,
    obj_id: int,
) -> MarkerSplat:
    """Draws the markers into a camera's radiance image, in place.

    Args:
        camera: the image's fisheye camera.
        centres: (M, 3) marker centres in the camera frame, metres.
        radii_m: (M,) marker radii, metres.
        shade: (H, W) float32 radiance left by the ray-cast (modified in place).
        depth: (H, W) float32 distance along each pixel-centre ray to the nearest other surface,
            metres (``inf`` for the room); updated where a marker covers at least half a pixel.
        obj: (H, W) uint8 object ids, or None; set to ``obj_id`` where coverage >= 0.5.
        level: radiance of a fully covered marker pixel.
        mode: see the module docstring.
        obj_id: the marker's object id.

    Returns:
        :class:`MarkerSplat` of the M markers.
    """
    m = len(centres)
    frac = np.zeros(m, np.float64)
    area = np.zeros(m, np.float64)
    if mode == "never" or m == 0:
        return MarkerSplat(frac, area)
    s = SUPERSAMPLE
    offsets = (np.arange(s) + 0.5) / s - 0.5
    for k in range(m):
        c = np.asarray(centres[k], np.float64)
        r = np.array([radii_m[k]], np.float64)
        bounds = _patch_bounds(camera, c, float(r[0]))
        if bounds is None:
            continue
        u0, u1, v0, v1 = bounds
        uu = np.arange(u0, u1 + 1, dtype=np.float64)
        vv = np.arange(v0, v1 + 1, dtype=np.float64)
        # (rows, cols, s, s) sub-pixel sample positions
        su = uu[None, :, None, None] + offsets[None, None, None, :]
        sv = vv[:, None, None, None] + offsets[None, None, :, None]
        su, sv = np.broadcast_arrays(su, sv)
        rays, ok = camera.unproject(np.stack([su, sv], axis=-1).reshape(-1, 2))
        t = sphere_t(rays.astype(np.float32), c[None], r)[0]
        hit = ok & np.isfinite(t)
        if not hit.any():
            continue
        rows, cols = len(vv), len(uu)
        t = t.reshape(rows, cols, s * s)
        hit = hit.reshape(rows, cols, s * s)
        d_pix = depth[v0 : v1 + 1, u0 : u1 + 1][..., None]
        shown = hit if mode == "always" else hit & (t < d_pix)
        area[k] = hit.sum() / (s * s)
        frac[k] = shown.sum() / max(hit.sum(), 1)
        cov = shown.mean(axis=-1).astype(np.float32)
        if not cov.any():
            continue
        win = shade[v0 : v1 + 1, u0 : u1 + 1]
        win *= 1.0 - cov
        win += cov * np.float32(level)
        tmin = np.where(shown, t, np.inf).min(axis=-1).astype(np.float32)
        solid = cov >= 0.5
        dwin = depth[v0 : v1 + 1, u0 : u1 + 1]
        dwin[solid] = np.minimum(dwin[solid], tmin[solid])
        if obj is not None:
            obj[v0 : v1 + 1, u0 : u1 + 1][solid] = obj_id
    return MarkerSplat(frac, area)

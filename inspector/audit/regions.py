"""Where the null distribution's random disks may go: the hand and controller near the tip.

The counterfactual paints the visible markers out and measures how far the prediction moves.
To read that number it needs a reference: how far does the prediction move when the *same
amount* of the hand and controller is painted out, somewhere else near the tip? Each null draw
is a set of disks with exactly the markers' count and radii (so the same area), placed at random

- on the hand or the controller (never on the room behind), within ``NEAR_TIP_M`` (projected at
  the tip's depth) of the tip, where the markers themselves sit (with ``matched``: each disk as
  far from the tip as the marker it stands for, ±25 %, since the model weighs the pixels beside
  the tip more than those 10 cm behind it; on validation users 17, 18 it gave the same
  verdicts as ``near-tip`` on fewer testable frames, so ``near-tip`` is the default); the
  disk's core, a marker's own
  projected size, lies wholly on hand or controller pixels, as a marker sits on the controller;
  its rim (``MARKER_RIM_PX``) may reach past the silhouette, as the markers' rims do;
- never on a visible marker's disk (its projected radius and rim: every pixel the marker
  lit), nor so close that the fill would read one of those pixels (a null disk's rim keeps
  ``INPAINT_RADIUS_PX`` clear of them); markers hidden behind the hand lit no pixel and do not
  count;
- not overlapping each other (the set covers the same area as the markers).

The region comes from the simulator's object mask when the sequence is simulated (re-rendered
by :mod:`inspector.audit.reference`), else from the labelled hand cube: the convex hull of its
projected corners (which also holds a little background between the fingers and the cube's
edges: say so when reporting).

Pure numpy and OpenCV: no model, no files.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .inpaint import INPAINT_RADIUS_PX, disk_mask

__all__ = [
    "MATCH_TOLERANCE",
    "NEAR_TIP_M",
    "NULL_PLACEMENTS",
    "DiskSet",
    "cube_region",
    "matched_distances",
    "null_region",
    "sample_disk_sets",
]

#: Null disks lie within this distance of the tip (projected at the tip's depth): the hand cube
#: extends 10 cm behind the tip and every controller version's markers sit within it.
NEAR_TIP_M = 0.10
#: ``matched`` placement: a null disk's distance from the tip is its marker's ± 25 %.
MATCH_TOLERANCE = 0.25
#: How the null disks are placed: ``near-tip`` (default: anywhere on the hand and controller
#: within ``NEAR_TIP_M``) or ``matched`` (each as far from the tip as the marker it stands for,
#: so that the null also controls for where the markers sit).
NULL_PLACEMENTS = ("near-tip", "matched")


@dataclass(frozen=True)
class DiskSet:
    """Disks painted out in one camera's image.

    Attributes:
        cam: the camera (0, 1).
        centres_uv: (N, 2) float64 centres, pixels of the recording's images.
        radii_px: (N,) float64 radii, same pixels.
    """

    cam: int
    centres_uv: NDArray[np.float64]
    radii_px: NDArray[np.float64]

    def mask(self, height: int, width: int) -> NDArray[np.bool_]:
        """(height, width) bool: the pixels the set covers."""
        return disk_mask(height, width, self.centres_uv, self.radii_px)

    def to_json(self) -> dict:
        return {
            "cam": self.cam,
            "disks": [
                [round(float(u), 2), round(float(v), 2), round(float(r), 3)]
                for (u, v), r in zip(self.centres_uv, self.radii_px, strict=True)
            ],
        }

    @classmethod
    def from_json(cls, d: dict) -> DiskSet:
        a = np.asarray(d["disks"], dtype=np.float64).reshape(-1, 3)
        return cls(int(d["cam"]), a[:, :2].copy(), a[:, 2].copy())


def cube_region(
    height: int, width: int, cube_uv: NDArray[np.float64], cube_valid: NDArray[np.bool_]
) -> NDArray[np.bool_]:
    """(height, width) bool: the convex hull of the hand cube's projected corners.

    Args:
        cube_uv: (8, 2) projected corners, pixels (NaN where not projectable).
        cube_valid: (8,) which corners project.
    """
    out = np.zeros((height, width), np.uint8)
    pts = np.asarray(cube_uv, np.float64)[np.asarray(cube_valid, bool)]
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) >= 3:
        hull = cv2.convexHull(np.round(pts).astype(np.int32))
        cv2.fillConvexPoly(out, hull, 1)
    return out.astype(bool)


def null_region(
    surface: NDArray[np.bool_],
    tip_uv: ArrayLike,
    near_px: float,
    marker_disks: DiskSet | None,
    *,
    extra_forbidden: NDArray[np.bool_] | None = None,
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """The pixels a null disk may cover, and the pixels it must keep clear of.

    Args:
        surface: (H, W) bool hand-and-controller pixels (object mask or :func:`cube_region`).
        tip_uv: the tip's projection, pixels. near_px: ``NEAR_TIP_M`` in pixels at its depth.
        marker_disks: the visible markers' disks in this image, or None.
        extra_forbidden: (H, W) bool more pixels to keep clear of (e.g. the mask's markers).

    Returns:
        (allowed (H, W) bool, forbidden (H, W) bool): a disk lies inside ``allowed`` and at least
        ``INPAINT_RADIUS_PX`` from every ``forbidden`` pixel.
    """
    h, w = surface.shape
    vv, uu = np.mgrid[0:h, 0:w]
    tip_u, tip_v = np.asarray(tip_uv, np.float64).reshape(2)
    near = (uu - tip_u) ** 2 + (vv - tip_v) ** 2 <= near_px * near_px
    forbidden = np.zeros((h, w), bool)
    if marker_disks is not None and len(marker_disks.radii_px):
        forbidden |= marker_disks.mask(h, w)
    if extra_forbidden is not None:
        forbidden |= extra_forbidden
    return surface & near & ~forbidden, forbidden


def matched_distances(
    disks: DiskSet, tip_uv: ArrayLike, *, tolerance: float = MATCH_TOLERANCE
) -> NDArray[np.float64]:
    """(N, 2) distances from the tip between which disk i's null stand-in is placed: the
    marker's own distance d_i ± max(``tolerance`` · d_i, 2 r_i), pixels."""
    d = np.hypot(*(disks.centres_uv - np.asarray(tip_uv, np.float64)).T).reshape(-1)
    half = np.maximum(tolerance * d, 2.0 * disks.radii_px)
    return np.column_stack([np.maximum(d - half, 0.0), d + half])


def _distance_to(zero: NDArray[np.bool_]) -> NDArray[np.float32]:
    """Distance of each pixel centre to the nearest True pixel of ``zero`` (large if none)."""
    if not zero.any():
        return np.full(zero.shape, 1e9, np.float32)
    d = cv2.distanceTransform((~zero).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return np.asarray(d, np.float32)


def sample_disk_sets(
    cam: int,
    allowed: NDArray[np.bool_],
    forbidden: NDArray[np.bool_],
    radii_px: NDArray[np.float64],
    count: int,
    rng: np.random.Generator,
    *,
    core_px: NDArray[np.float64] | None = None,
    tip_uv: ArrayLike | None = None,
    distance_px: NDArray[np.float64] | None = None,
    clearance_px: float = INPAINT_RADIUS_PX,
    max_tries: int = 50,
) -> list[DiskSet]:
    """Up to ``count`` random disk sets with the given radii (see the module docstring).

    Args:
        cam: camera of the image.
        allowed, forbidden: from :func:`null_region`.
        radii_px: (N,) radii of the disks of each set (the markers' disks).
        count: sets wanted. rng: the generator (seeded per frame by the caller).
        core_px: (N,) radius of each disk's core that must lie wholly inside ``allowed``
            (default: the whole disk).
        tip_uv, distance_px: with both, disk i's centre lies between ``distance_px[i, 0]`` and
            ``distance_px[i, 1]`` from ``tip_uv`` ((N, 2), pixels): each null disk as far from
            the tip as the marker it stands for (:func:`matched_distances`).
        clearance_px: gap kept between a disk's rim and any forbidden pixel.
        max_tries: attempts per set before giving up on it.

    Returns:
        the sets that could be placed (fewer than ``count`` when the region is too small).
    """
    radii = np.asarray(radii_px, np.float64).reshape(-1)
    if len(radii) == 0:
        return []
    cores = radii if core_px is None else np.asarray(core_px, np.float64).reshape(-1)
    d_out = _distance_to(~allowed & ~forbidden)  # to the nearest pixel off the hand/controller
    d_bad = _distance_to(forbidden)
    sets: list[DiskSet] = []
    ring = None
    if tip_uv is not None and distance_px is not None:
        vv, uu = np.mgrid[0 : allowed.shape[0], 0 : allowed.shape[1]]
        tip_u, tip_v = np.asarray(tip_uv, np.float64).reshape(2)
        ring = np.hypot(uu - tip_u, vv - tip_v)
        bands = np.asarray(distance_px, np.float64).reshape(-1, 2)
    cand_cache: dict[int, NDArray[np.int64]] = {}
    for _ in range(count):
        for _attempt in range(max_tries):
            placed: list[tuple[float, float, float]] = []
            for key, (r, core) in enumerate(zip(radii, cores, strict=True)):
                if key not in cand_cache:
                    ok = allowed & (d_out > core + 0.5) & (d_bad > r + clearance_px)
                    if ring is not None:
                        ok &= (ring >= bands[key, 0]) & (ring <= bands[key, 1])
                    cand_cache[key] = np.flatnonzero(ok)
                cand = cand_cache[key]
                if len(cand) == 0:
                    return sets
                for _pick in range(20):
                    idx = int(cand[rng.integers(len(cand))])
                    v, u = divmod(idx, allowed.shape[1])
                    if all(
                        (u - pu) ** 2 + (v - pv) ** 2 > (r + pr + 1.0) ** 2 for pu, pv, pr in placed
                    ):
                        placed.append((float(u), float(v), float(r)))
                        break
                else:
                    break
            if len(placed) == len(radii):
                a = np.asarray(placed)
                sets.append(DiskSet(cam, a[:, :2].copy(), a[:, 2].copy()))
                break
        else:
            return sets
    return sets

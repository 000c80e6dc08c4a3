"""Ray-casting renderer: per-pixel fisheye bearings against capsules, blobs and spheres.

Each camera keeps its exact per-pixel bearings (``FisheyeCamera.ray_directions()``), so the image
follows the Kannala-Brandt model exactly. Per frame, every primitive's bounding sphere is culled
against 16x16-pixel tiles (a tile's bearing cone against the sphere's cone), and rays are cast
only inside the bounding box of the tiles it touches. The room behind is evaluated at a reduced
resolution (the background moves with the head: its rays are rotated by the camera pose) and
upsampled. Shading is Lambert (key light) + ambient + a fill from the headset's direction.
Markers (spheres with the marker id) are not ray-cast with the rest: :mod:`.markers` splats them
afterwards, anti-aliased and retro-reflective (they return the headset's IR illumination and clip
the sensor), occluded by what the ray-cast found in front of them. The sensor adds vignetting, a
slight blur and read noise, and writes monochrome uint8.

Object ids in the optional mask: 0 background, 1 right hand and arm, 2 controller, 3 marker,
4 left hand and arm.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import NamedTuple

import cv2
import numpy as np
from numpy.typing import NDArray

from inspector.geometry import CameraModel

from .lighting import Lighting, key_direction
from .markers import MARKER_COUNTS, MarkerMode, MarkerSplat, splat_markers
from .raycast import blob_normal, blob_t, capsule_normal, capsule_t, sphere_normal, sphere_t
from .room import EnvironmentMap

F32 = NDArray[np.float32]
FloatArray = NDArray[np.float64]

OBJ_BACKGROUND, OBJ_HAND, OBJ_CONTROLLER, OBJ_MARKER, OBJ_LEFT_HAND = 0, 1, 2, 3, 4
OBJECT_NAMES = {0: "background", 1: "hand", 2: "controller", 3: "marker", 4: "left_hand"}

_TILE = 16
_COUNTS_PER_RADIANCE = 200.0


def _empty(*shape: int) -> FloatArray:
    return np.zeros((0, *shape), dtype=np.float64)


@dataclass
class Primitives:
    """Shapes of a scene in one frame (vicon or camera). Positions metres.

    Spheres: ``sph_c`` (K, 3), ``sph_r`` (K,). Capsules: ``cap_a``, ``cap_b`` (K, 3), ``cap_r``
    (K,), ``cap_group`` (K,) int (capsules of a group are cast together over their joint box).
    Blobs (raycast.py): ``blob_c`` (K, 3), ``blob_R`` (K, 3, 3), ``blob_s`` (K, 3), ``blob_h`` (K,).
    Each kind has ``*_obj`` (K,) uint8 object ids and ``*_alb`` (K,) albedo; spheres with
    ``sph_obj == OBJ_MARKER`` are retro-reflective markers (splatted, see :mod:`.markers`).
    Blobs with the same ``blob_group`` are cast together (empty ``blob_group``: each alone); all
    other spheres are cast together.
    """

    sph_c: FloatArray = field(default_factory=lambda: _empty(3))
    sph_r: FloatArray = field(default_factory=lambda: _empty())
    sph_obj: NDArray[np.uint8] = field(default_factory=lambda: np.zeros(0, np.uint8))
    sph_alb: FloatArray = field(default_factory=lambda: _empty())
    cap_a: FloatArray = field(default_factory=lambda: _empty(3))
    cap_b: FloatArray = field(default_factory=lambda: _empty(3))
    cap_r: FloatArray = field(default_factory=lambda: _empty())
    cap_group: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    cap_obj: NDArray[np.uint8] = field(default_factory=lambda: np.zeros(0, np.uint8))
    cap_alb: FloatArray = field(default_factory=lambda: _empty())
    blob_c: FloatArray = field(default_factory=lambda: _empty(3))
    blob_R: FloatArray = field(default_factory=lambda: _empty(3, 3))
    blob_s: FloatArray = field(default_factory=lambda: _empty(3))
    blob_h: FloatArray = field(default_factory=lambda: _empty())
    blob_obj: NDArray[np.uint8] = field(default_factory=lambda: np.zeros(0, np.uint8))
    blob_alb: FloatArray = field(default_factory=lambda: _empty())
    blob_group: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))

    def transformed(self, T: FloatArray) -> Primitives:
        """The same shapes mapped by the rigid transform T (4, 4) (e.g. T_cam_vicon)."""
        R, t = T[:3, :3], T[:3, 3]
        return replace(
            self,
            sph_c=self.sph_c @ R.T + t,
            cap_a=self.cap_a @ R.T + t,
            cap_b=self.cap_b @ R.T + t,
            blob_c=self.blob_c @ R.T + t,
            blob_R=R @ self.blob_R,
        )

    def bounding_spheres(self) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:
        """Spheres covering every shape: spheres, then capsules, then blobs.

        Capsules and blobs (as the capsule along their axis with their largest radius) are
        covered by chains of up to 8 spheres, so an arm or the torso near the camera culls
        tightly. Returns centres (S, 3), radii (S,) and, per covering sphere, the index of its
        shape in the order spheres, capsules, blobs (ascending).
        """
        axis = self.blob_R[:, :, 2] * (self.blob_h * self.blob_s[:, 2])[:, None]
        seg_a = np.concatenate([self.cap_a, self.blob_c - axis])
        seg_b = np.concatenate([self.cap_b, self.blob_c + axis])
        seg_r = np.concatenate([self.cap_r, self.blob_s.max(axis=1) if len(self.blob_s) else []])
        length = np.linalg.norm(seg_b - seg_a, axis=-1)
        n = np.clip(np.ceil(length / np.maximum(seg_r, 1e-6)), 1, 8).astype(np.int64)
        owner = np.repeat(np.arange(len(n)), n)
        start = np.cumsum(n) - n
        frac = (np.arange(len(owner)) - start[owner] + 0.5) / n[owner]
        cc = seg_a[owner] + frac[:, None] * (seg_b - seg_a)[owner]
        cr = np.hypot(seg_r[owner], 0.5 * length[owner] / n[owner]) * 1.001
        ns = len(self.sph_r)
        return (
            np.concatenate([self.sph_c, cc]),
            np.concatenate([self.sph_r, cr]),
            np.concatenate([np.arange(ns), ns + owner]),
        )


class CameraRender(NamedTuple):
    """One rendered image.

    Attributes:
        image: (H, W) uint8. mask: (H, W) uint8 object ids, or None.
        markers: what was drawn of the marker spheres (``sph_obj == OBJ_MARKER``, in order).
    """

    image: NDArray[np.uint8]
    mask: NDArray[np.uint8] | None
    markers: MarkerSplat


class _Tables(NamedTuple):
    rays: F32
    valid: NDArray[np.bool_]
    theta: F32
    tiles: tuple[int, int]
    rays_t: F32
    tile_c: FloatArray
    tile_r: FloatArray
    bg_rays: F32
    bg_size: tuple[int, int]


def _tiles_of(img: NDArray, tiles: tuple[int, int], size: tuple[int, int]) -> NDArray:
    ty, tx = tiles
    W, H = size
    pad = np.zeros((ty * _TILE, tx * _TILE, *img.shape[2:]), img.dtype)
    pad[:H, :W] = img
    pad = pad.reshape(ty, _TILE, tx, _TILE, *img.shape[2:]).swapaxes(1, 2)
    return pad.reshape(ty * tx, _TILE * _TILE, *img.shape[2:])


@lru_cache(maxsize=8)
def _camera_tables(camera: CameraModel, bg_scale: int) -> _Tables:
    """Per-camera constants (bearings, tiles, room bearings), memoised: unprojecting every
    pixel is the costliest part of setting a renderer up, and cameras are immutable."""
    W, H = camera.width, camera.height
    rays = np.array(camera.ray_directions(), dtype=np.float32)
    valid = camera.valid_pixels() & np.all(np.isfinite(rays), axis=-1)
    rays[~valid] = 0.0
    theta = np.arccos(np.clip(rays[..., 2], -1, 1))
    tiles = (-(-H // _TILE), -(-W // _TILE))
    rays_t = _tiles_of(rays, tiles, (W, H))
    centre = rays_t.sum(axis=1)
    centre /= np.maximum(np.linalg.norm(centre, axis=-1, keepdims=True), 1e-9)
    cosang = np.einsum("tpi,ti->tp", rays_t, centre)
    nonzero = np.linalg.norm(rays_t, axis=-1) > 0.5
    ang = np.where(nonzero, np.arccos(np.clip(cosang, -1, 1)), 0.0)
    bw, bh = max(W // bg_scale, 8), max(H // bg_scale, 8)
    brays = np.array(camera.scaled(bw, bh).ray_directions(), dtype=np.float32)
    brays[~np.all(np.isfinite(brays), axis=-1)] = 0.0
    for a in (rays, valid, theta, rays_t, brays):
        a.flags.writeable = False
    return _Tables(
        rays,
        valid,
        theta,
        tiles,
        rays_t,
        centre.astype(np.float64),
        ang.max(axis=-1) + 1e-3,
        brays.reshape(-1, 3),
        (bw, bh),
    )


class Renderer:
    """Renders one camera of the rig.

    Buffers are kept tile-major ((tiles, 256) for 16x16 tiles), so a primitive is ray-cast
    exactly on the tiles its bounding cone touches.

    Args:
        camera: the fisheye camera (its size is the output size).
        noise_seed: seed of the sensor-noise bank (read noise is cut from it per frame).
        bg_scale: the room is looked up at 1/bg_scale resolution and upsampled.
        vignetting: relative fall-off at theta_max (0 = none).
    """

    def __init__(
        self,
        camera: CameraModel,
        *,
        noise_seed: int = 0,
        bg_scale: int = 2,
        vignetting: float = 0.5,
    ) -> None:
        self.camera = camera
        W, H = camera.width, camera.height
        self.size = (W, H)
        tables = _camera_tables(camera, bg_scale)
        self.rays, self.valid, theta = tables.rays, tables.valid, tables.theta
        self._all_valid = bool(self.valid.all())
        self.gain = np.where(
            self.valid, 1.0 - vignetting * (theta / camera.theta_max) ** 2, 0.0
        ).astype(np.float32)
        self._tiles = tables.tiles
        self._rays_t, self._tile_c, self._tile_r = tables.rays_t, tables.tile_c, tables.tile_r
        self._bg_rays, self._bg_size = tables.bg_rays, tables.bg_size
        rng = np.random.default_rng(noise_seed)
        self._noise = rng.standard_normal((H + 64, W + 64), dtype=np.float32)

    def _to_tiles(self, img: NDArray) -> NDArray:
        """(H, W, ...) image -> (T, 256, ...) tile-major copy (zero padded)."""
        return _tiles_of(img, self._tiles, self.size)

    def _from_tiles(self, buf: NDArray) -> NDArray:
        """(T, 256) tile-major -> (H, W) image."""
        ty, tx = self._tiles
        W, H = self.size
        img = buf.reshape(ty, tx, _TILE, _TILE).swapaxes(1, 2).reshape(ty * _TILE, tx * _TILE)
        return img[:H, :W]

    def _cull(self, centres: FloatArray, radii: FloatArray) -> NDArray[np.bool_]:
        """(N, T) bool: tiles each bounding sphere may cover."""
        if len(radii) == 0:
            return np.zeros((0, len(self._tile_r)), bool)
        dist = np.linalg.norm(centres, axis=-1)
        inside = dist <= radii * 1.01
        beta = np.arcsin(np.clip(radii / np.maximum(dist, 1e-9), 0, 1))
        u = centres / np.maximum(dist, 1e-9)[:, None]
        ang = np.arccos(np.clip(u @ self._tile_c.T, -1, 1))
        return (ang <= beta[:, None] + self._tile_r[None]) | inside[:, None]

    def background(self, env: EnvironmentMap, T_vicon_cam: FloatArray) -> F32:
        """(H, W) float32 radiance of the room behind everything, for this camera pose."""
        W, H = self.size
        dirs = self._bg_rays @ T_vicon_cam[:3, :3].T.astype(np.float32)
        low = env.lookup(dirs, (self._bg_size[1], self._bg_size[0]))
        return np.asarray(cv2.resize(low, (W, H), interpolation=cv2.INTER_LINEAR), np.float32)

    def render(
        self,
        prims: Primitives,
        T_vicon_cam: FloatArray,
        env: EnvironmentMap,
        light: Lighting,
        rng: np.random.Generator,
        *,
        with_mask: bool = False,
        board: Board | None = None,
    ) -> tuple[NDArray[np.uint8], NDArray[np.uint8] | None]:
        """Renders one image (markers as captured); see :meth:`render_full`.

        Returns:
            ((H, W) uint8 image, (H, W) uint8 object ids or None).
        """
        out = self.render_full(
            prims, T_vicon_cam, env, light, rng, with_mask=with_mask, board=board
        )
        return out.image, out.mask

    def render_full(
        self,
        prims: Primitives,
        T_vicon_cam: FloatArray,
        env: EnvironmentMap,
        light: Lighting,
        rng: np.random.Generator,
        *,
        with_mask: bool = False,
        board: Board | None = None,
        markers: MarkerMode = "as-captured",
    ) -> CameraRender:
        """Renders one image.

        Args:
            prims: shapes in this camera's frame (``Primitives.transformed(T_cam_vicon)``).
            T_vicon_cam: (4, 4) camera pose in the room (for the background and the light).
            env: the room's environment map; light: the lighting condition.
            rng: draws the per-frame noise offsets (two integers per image).
            with_mask: also return the object-id mask.
            board: a calibration chessboard to draw (in this camera's frame), if any.
            markers: ``as-captured``, ``always`` or ``never`` (:mod:`.markers`).

        Returns:
            :class:`CameraRender`.
        """
        W, H = self.size
        is_marker = prims.sph_obj == OBJ_MARKER
        marker_c, marker_r = prims.sph_c[is_marker], prims.sph_r[is_marker]
        if is_marker.any():
            keep = ~is_marker
            prims = replace(
                prims,
                sph_c=prims.sph_c[keep],
                sph_r=prims.sph_r[keep],
                sph_obj=prims.sph_obj[keep],
                sph_alb=prims.sph_alb[keep],
            )
        R_vc = T_vicon_cam[:3, :3]
        shade_t = self._to_tiles(self.background(env, T_vicon_cam))
        depth_t = np.full(shade_t.shape, np.inf, np.float32)
        obj_t = np.zeros(shade_t.shape, np.uint8)
        l_cam = (R_vc.T @ key_direction(light)).astype(np.float32)
        if board is not None:
            board.draw(self._rays_t, shade_t, depth_t, light, l_cam)

        centres, radii, owner = prims.bounding_spheres()
        cover = self._cull(centres, radii)
        n_shapes = len(prims.sph_r) + len(prims.cap_r) + len(prims.blob_h)
        onehot = np.zeros((n_shapes, len(owner)), np.float32)
        onehot[owner, np.arange(len(owner))] = 1.0
        tiles = (onehot @ cover.astype(np.float32)) > 0
        ns, nc = len(prims.sph_r), len(prims.cap_r)
        jobs: list[tuple[str, NDArray[np.int64], NDArray[np.int64]]] = []
        nb = len(prims.blob_h)
        groups = (
            ("s", 0, np.zeros(ns, np.int64)),
            ("c", ns, prims.cap_group),
            ("b", ns + nc, prims.blob_group if len(prims.blob_group) == nb else np.arange(nb)),
        )
        for kind, offset, group in groups:
            for g in np.unique(group):
                idx = np.flatnonzero(group == g)
                keep = idx[tiles[offset + idx].any(axis=1)]
                if len(keep):
                    jobs.append((kind, keep, np.flatnonzero(tiles[offset + keep].any(axis=0))))
        for kind, idx, tt in jobs:
            rays = self._rays_t[tt].reshape(-1, 3)
            if kind == "s":
                t = sphere_t(rays, prims.sph_c[idx], prims.sph_r[idx])
            elif kind == "c":
                t = capsule_t(rays, prims.cap_a[idx], prims.cap_b[idx], prims.cap_r[idx])
            else:
                t = blob_t(
                    rays,
                    prims.blob_c[idx],
                    prims.blob_R[idx],
                    prims.blob_s[idx],
                    prims.blob_h[idx],
                )
            if len(idx) > 1:
                k = np.argmin(t, axis=0)
                tmin = np.take_along_axis(t, k[None], axis=0)[0]
            else:
                k = np.zeros(t.shape[1], np.int64)
                tmin = t[0]
            dsub = depth_t[tt].reshape(-1)
            hit = np.flatnonzero(tmin < dsub)
            if len(hit) == 0:
                continue
            kh = k[hit]
            d = rays[hit]
            p = d * tmin[hit, None]
            n = np.empty_like(p)
            o = np.empty(len(hit), np.uint8)
            alb = np.empty(len(hit), np.float32)
            # Normals per primitive of the job (a handful), each with its own parameters.
            for kk in np.unique(kh) if len(idx) > 1 else (0,):
                sel = slice(None) if len(idx) == 1 else kh == kk
                jj = int(idx[kk])
                if kind == "s":
                    n[sel] = sphere_normal(p[sel], prims.sph_c[jj], prims.sph_r[jj])
                    o[sel], alb[sel] = prims.sph_obj[jj], prims.sph_alb[jj]
                elif kind == "c":
                    n[sel] = capsule_normal(
                        p[sel], prims.cap_a[jj], prims.cap_b[jj], prims.cap_r[jj]
                    )
                    o[sel], alb[sel] = prims.cap_obj[jj], prims.cap_alb[jj]
                else:
                    n[sel] = blob_normal(
                        p[sel],
                        prims.blob_c[jj],
                        prims.blob_R[jj],
                        prims.blob_s[jj],
                        prims.blob_h[jj],
                    )
                    o[sel], alb[sel] = prims.blob_obj[jj], prims.blob_alb[jj]
            facing = np.clip(-np.einsum("pi,pi->p", n, d), 0.0, 1.0)
            lam = np.clip(-(n @ l_cam), 0.0, 1.0)
            rad = alb * (
                light.ambient * (0.6 + 0.4 * facing) + light.key * lam + light.fill * facing
            )
            shape = (len(tt), _TILE * _TILE)
            dsub[hit] = tmin[hit]
            depth_t[tt] = dsub.reshape(shape)
            sub = shade_t[tt].reshape(-1)
            sub[hit] = rad
            shade_t[tt] = sub.reshape(shape)
            osub = obj_t[tt].reshape(-1)
            osub[hit] = o
            obj_t[tt] = osub.reshape(shape)

        counts = self._from_tiles(shade_t)  # a fresh (H, W) float32 array
        obj = np.ascontiguousarray(self._from_tiles(obj_t)) if with_mask else None
        gain = np.float32(_COUNTS_PER_RADIANCE * light.exposure * light.contrast)
        # Radiance of a fully covered marker pixel: MARKER_COUNTS at the sensor (before
        # vignetting), whatever the exposure, since the headset's own illuminator lights it.
        level = (MARKER_COUNTS - (1 - light.contrast) * 110) / float(gain)
        splat = splat_markers(
            self.camera,
            marker_c,
            marker_r,
            counts,
            self._from_tiles(depth_t),
            obj,
            level=level,
            mode=markers,
            obj_id=OBJ_MARKER,
        )
        cv2.multiply(counts, self.gain, dst=counts, scale=float(gain))
        if light.contrast != 1.0:
            counts += np.float32((1 - light.contrast) * 110)
        counts = cv2.GaussianBlur(counts, (3, 3), 0.65)
        oy, ox = (int(v) for v in rng.integers(0, 64, size=2))
        counts = cv2.scaleAdd(self._noise[oy : oy + H, ox : ox + W], float(light.noise), counts)
        img = np.empty((H, W), np.uint8)
        np.clip(counts + np.float32(1.5), 0, 255, out=counts)
        img[...] = counts
        if not self._all_valid:
            img[~self.valid] = 0
        return CameraRender(img, obj, splat)


@dataclass(frozen=True)
class Board:
    """A planar chessboard target for the hand-eye capture, in a camera's frame.

    The board frame has the inner corners at (i * square, j * square, 0), i < cols, j < rows
    (OpenCV's object points); the squares extend one square beyond the inner corners and a white
    margin of ``margin_squares`` surrounds them.

    Attributes:
        T_cam_board: (4, 4) board pose in the camera frame.
        inner: (cols, rows) inner corners.
        square_m: square size, metres.
        f_px: the camera's focal length, pixels (sets the anti-aliasing width).
    """

    T_cam_board: FloatArray
    inner: tuple[int, int]
    square_m: float
    f_px: float
    margin_squares: float = 0.8

    def draw(self, rays_t: F32, shade_t: F32, depth_t: F32, light: Lighting, l_cam: F32) -> None:
        R, t = self.T_cam_board[:3, :3], self.T_cam_board[:3, 3]
        n = R[:, 2]
        rays = rays_t.reshape(-1, 3)
        denom = rays @ n
        front = denom > 1e-6  # rays that meet the board's front (camera-facing) side
        dist = np.full(len(rays), np.inf, np.float32)
        dist[front] = (t @ n) / denom[front]
        p = rays * np.where(front, dist, 0.0)[:, None] - t
        bx, by = (p @ R[:, 0]) / self.square_m, (p @ R[:, 1]) / self.square_m
        cols, rows = self.inner
        m = self.margin_squares
        on = front & (dist > 0) & (bx > -1 - m) & (bx < cols + m) & (by > -1 - m) & (by < rows + m)
        sq = on & (bx > -1) & (bx < cols) & (by > -1) & (by < rows)
        width = np.maximum(
            np.where(on, dist, 1.0) / (self.f_px * self.square_m), 1e-4
        )  # pixel size, in squares

        def s(x: FloatArray) -> FloatArray:
            d = 0.5 - np.abs(x - np.floor(x) - 0.5)
            parity = np.where(np.floor(x) % 2 == 0, 1.0, -1.0)
            return parity * np.clip(d / width, 0.0, 1.0)

        checker = 0.5 + 0.5 * s(bx) * s(by)
        value = np.where(sq, 0.06 + 0.86 * checker, 0.92)
        lam = max(0.0, float(-(n @ l_cam)))
        shade = value * (0.55 + 0.5 * lam)
        flat_d, flat_s = depth_t.reshape(-1), shade_t.reshape(-1)
        keep = on & (dist < flat_d)
        flat_d[keep] = dist[keep]
        flat_s[keep] = shade[keep]

"""A procedural room seen by the headset cameras: walls, floor, ceiling lights, furniture.

The room is an axis-aligned box in the ``vicon`` frame (z up, floor at 0) with a few boxes of
furniture. ``Room.radiance`` intersects rays analytically and evaluates procedural textures, all
vectorised. Per sequence, ``Room.environment`` bakes the radiance seen from the user's mean head
position into an equirectangular map (the head moves a few centimetres against walls metres
away, so the parallax is negligible); each frame then only looks its rays up in the map.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from .lighting import Lighting, key_direction

F32 = NDArray[np.float32]

_LO = np.array([-3.2, -3.8, 0.0], dtype=np.float32)
_HI = np.array([3.2, 3.8, 2.7], dtype=np.float32)


def _hash2(i: NDArray, j: NDArray) -> F32:
    """Cheap deterministic hash of integer lattice cells to [0, 1)."""
    h = (i.astype(np.int64) * 73856093) ^ (j.astype(np.int64) * 19349663)
    return ((h % 1000) / 1000.0).astype(np.float32)


class Room:
    """The room of one sequence (layout and shades drawn from ``rng``)."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.wall_albedo = rng.uniform(0.45, 0.75, size=4).astype(np.float32)  # -x, +x, -y, +y
        self.floor_albedo = np.float32(rng.uniform(0.22, 0.4))
        # Posters / whiteboards / door / window as rectangles (wall index, u0, u1, z0, z1, value).
        rects = []
        for wall in range(4):
            width = float(_HI[1] - _LO[1]) if wall < 2 else float(_HI[0] - _LO[0])
            for _ in range(int(rng.integers(1, 4))):
                w = rng.uniform(0.4, 1.4)
                u0 = rng.uniform(0.2, width - w - 0.2)
                z0 = rng.uniform(0.8, 1.3)
                rects.append(
                    (
                        wall,
                        u0,
                        u0 + w,
                        z0,
                        z0 + rng.uniform(0.3, 0.9),
                        rng.choice([0.15, 0.25, 0.9, 1.05]),
                    )
                )
        door_wall = int(rng.integers(0, 4))
        rects.append((door_wall, 0.6, 1.5, 0.0, 2.05, 0.2))
        win_wall = (door_wall + 2) % 4
        rects.append((win_wall, 2.0, 3.6, 0.9, 2.1, 1.8))
        self.rects = np.array(rects, dtype=np.float32)
        # Furniture: (lo, hi, albedo) boxes standing on the floor against the walls.
        boxes = []
        for _ in range(3):
            size = rng.uniform([0.5, 0.4, 0.7], [1.6, 0.8, 1.9])
            cx = rng.choice([-1.0, 1.0]) * (_HI[0] - size[0] / 2 - 0.05)
            cy = rng.uniform(-2.5, 2.5)
            if rng.random() < 0.5:
                cx, cy = (
                    rng.uniform(-2.0, 2.0),
                    rng.choice([-1.0, 1.0]) * (_HI[1] - size[1] / 2 - 0.05),
                )
            lo = np.array([cx - size[0] / 2, cy - size[1] / 2, 0.0])
            boxes.append((lo, lo + size, rng.uniform(0.15, 0.6)))
        self.boxes = boxes

    def radiance(self, dirs: F32, origin: NDArray, light: Lighting) -> F32:
        """Radiance along rays from ``origin``.

        Args:
            dirs: (P, 3) float32 unit directions, vicon frame (zero rows give 0).
            origin: (3,) camera centre, vicon frame, metres (inside the room).
            light: lighting condition.

        Returns:
            (P,) float32 radiance (1 = a white wall in normal light).
        """
        o = np.asarray(origin, dtype=np.float32)
        d = np.where(np.abs(dirs) < 1e-6, np.float32(1e-6), dirs)
        bound = np.where(d > 0, _HI, _LO)
        tt = (bound - o) / d  # (P, 3)
        axis = np.argmin(tt, axis=1)
        t = np.take_along_axis(tt, axis[:, None], axis=1)[:, 0]
        p = o + t[:, None] * d
        x, y, z = p[:, 0], p[:, 1], p[:, 2]
        positive = np.take_along_axis(d, axis[:, None], axis=1)[:, 0] > 0
        out = np.empty(len(d), dtype=np.float32)

        # Walls: index 0 (-x), 1 (+x) run along y; 2 (-y), 3 (+y) along x.
        wall = np.where(axis == 0, positive.astype(np.int64), 2 + positive.astype(np.int64))
        u = np.where(axis == 0, y - _LO[1], x - _LO[0])
        val = self.wall_albedo[np.minimum(wall, 3)]
        for w, u0, u1, z0, z1, v in self.rects:
            inside = (wall == w) & (u > u0) & (u < u1) & (z > z0) & (z < z1)
            frame = inside & ((u < u0 + 0.04) | (u > u1 - 0.04) | (z < z0 + 0.04) | (z > z1 - 0.04))
            val = np.where(inside, np.where(frame, 0.3, v), val)
        val = np.where(z < 0.1, 0.18, val)  # skirting board
        # Vicon cameras: small bright rings high on the walls.
        cam = (np.abs(z - 2.45) < 0.05) & (np.abs((u % 1.6) - 0.8) < 0.05)
        val = np.where(cam, 2.5, val)
        kd = key_direction(light).astype(np.float32)
        normal_dot = np.where(
            axis == 0, np.where(positive, kd[0], -kd[0]), np.where(positive, kd[1], -kd[1])
        )
        wall_shade = 0.75 + light.side * np.clip(normal_dot, -1, 1)
        out[:] = val * wall_shade

        # Floor: large tiles with darker grout and per-tile variation.
        fl = (axis == 2) & ~positive
        if np.any(fl):
            fx, fy = x[fl] / 0.6, y[fl] / 0.6
            ix, iy = np.floor(fx), np.floor(fy)
            edge = np.maximum(np.abs(fx - ix - 0.5), np.abs(fy - iy - 0.5))
            grout = np.clip((edge - 0.46) / 0.03, 0.0, 1.0)
            tile = self.floor_albedo * (0.85 + 0.3 * _hash2(ix, iy))
            out[fl] = tile * (1.0 - 0.4 * grout)
        # Ceiling: grey with rows of bright light panels.
        ce = (axis == 2) & positive
        if np.any(ce):
            cx, cy = x[ce] % 2.4, y[ce] % 2.0
            panel = (np.abs(cx - 1.2) < 0.6) & (np.abs(cy - 1.0) < 0.3)
            out[ce] = np.where(panel, 3.0, 0.55)

        # Furniture boxes (slab test), shaded per face.
        for lo, hi, alb in self.boxes:
            t1 = (lo.astype(np.float32) - o) / d
            t2 = (hi.astype(np.float32) - o) / d
            tn = np.minimum(t1, t2)
            tnear = tn.max(axis=1)
            tfar = np.maximum(t1, t2).min(axis=1)
            hit = (tnear <= tfar) & (tnear > 0) & (tnear < t)
            if np.any(hit):
                face = np.argmax(tn[hit], axis=1)
                shade = np.array([0.8, 0.65, 1.05], dtype=np.float32)[face]
                grain = 0.9 + 0.2 * _hash2(np.floor(p[hit, 0] * 8), np.floor(p[hit, 2] * 8))
                out[hit] = alb * shade * grain
                t = np.where(hit, tnear, t)
        return out * np.float32(light.room_gain)


class EnvironmentMap:
    """Equirectangular radiance map around a point: longitude atan2(y, x), latitude from +z.

    Args:
        image: (H, 2H) float32 radiance; row 0 looks straight up (+z), column 0 along -x.
    """

    def __init__(self, image: F32) -> None:
        self.image = image
        self.h, self.w = image.shape

    def lookup(self, dirs: F32, shape: tuple[int, int]) -> F32:
        """Bilinear look-up of (P, 3) float32 unit directions (vicon frame) -> (h, w) radiance."""
        lon = np.arctan2(dirs[:, 1], dirs[:, 0])
        lat = np.arccos(np.clip(dirs[:, 2], -1.0, 1.0))
        mx = ((lon + np.pi) * (self.w / (2 * np.pi)) - 0.5).astype(np.float32).reshape(shape)
        my = (lat * (self.h / np.pi) - 0.5).astype(np.float32).reshape(shape)
        out = cv2.remap(self.image, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
        return np.asarray(out, np.float32)


def bake_environment(
    room: Room, origin: NDArray, light: Lighting, *, height: int = 512
) -> EnvironmentMap:
    """Renders ``room`` as seen from ``origin`` (vicon frame, metres) into an EnvironmentMap."""
    w = 2 * height
    lon = (np.arange(w, dtype=np.float64) + 0.5) * (2 * np.pi / w) - np.pi
    lat = (np.arange(height, dtype=np.float64) + 0.5) * (np.pi / height)
    lon, lat = np.meshgrid(lon, lat)
    dirs = np.stack([np.sin(lat) * np.cos(lon), np.sin(lat) * np.sin(lon), np.cos(lat)], axis=-1)
    rad = room.radiance(dirs.reshape(-1, 3).astype(np.float32), origin, light)
    return EnvironmentMap(rad.reshape(height, w).astype(np.float32))

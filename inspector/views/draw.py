"""Draws a frame's overlays onto its fisheye images with OpenCV (for viser's GUI and frustums).

The geometry is the same as Rerun's (``scene.build_frame_scene``: the fisheye model's curves);
only the rendering differs. Images come back as (H, W, 3) uint8 RGB.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from .scene import DebugOverlay2D, FrameScene, Overlay2D
from .style import ANCHOR_COLOR, CANDIDATE_COLOR

__all__ = ["DrawLayers", "draw_camera"]

_SHIFT = 4  # sub-pixel precision for cv2 drawing (coordinates * 16)


class DrawLayers:
    """Which layers to draw (each a GUI toggle)."""

    def __init__(
        self,
        *,
        cube: bool = True,
        box: bool = True,
        tip: bool = True,
        predictions: bool = True,
        debug: bool = False,
        hidden_sources: frozenset[str] = frozenset(),
    ) -> None:
        self.cube = cube
        self.box = box
        self.tip = tip
        self.predictions = predictions
        self.debug = debug
        self.hidden_sources = hidden_sources


def _pts(uv: NDArray[np.float64]) -> NDArray[np.int32]:
    return np.round(np.asarray(uv) * (1 << _SHIFT)).astype(np.int32)


def _box(
    img: NDArray[np.uint8], xyxy: NDArray[np.float64], color: tuple[int, int, int], t: int
) -> None:
    p = _pts(np.asarray(xyxy).reshape(2, 2))
    cv2.rectangle(img, tuple(p[0]), tuple(p[1]), color, t, cv2.LINE_AA, _SHIFT)


def _label(
    img: NDArray[np.uint8], text: str, uv: NDArray[np.float64], color: tuple[int, int, int]
) -> None:
    x, y = int(uv[0]), max(int(uv[1]) - 4, 10)
    cv2.putText(img, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(img, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, 0.4, color, 1, cv2.LINE_AA)


def _overlay(img: NDArray[np.uint8], ov: Overlay2D, layers: DrawLayers) -> None:
    color = ov.style.color
    if layers.cube and ov.cube is not None:
        strips = [_pts(s) for s in ov.cube.strips]
        cv2.polylines(img, strips, False, color, 1, cv2.LINE_AA, _SHIFT)
    if layers.box and ov.box_xyxy is not None:
        _box(img, ov.box_xyxy, color, 1)
        _label(img, ov.caption, ov.box_xyxy[:2], color)
    if layers.tip and ov.tip_uv is not None:
        c = _pts(ov.tip_uv)
        cv2.circle(img, (int(c[0]), int(c[1])), 4 << _SHIFT, color, 2, cv2.LINE_AA, _SHIFT)
    if layers.tip and ov.keypoints_uv is not None:
        for k in _pts(ov.keypoints_uv):
            cv2.circle(img, (int(k[0]), int(k[1])), 2 << _SHIFT, color, -1, cv2.LINE_AA, _SHIFT)


def _debug(img: NDArray[np.uint8], dbg: DebugOverlay2D) -> None:
    for xyxy in dbg.matched_anchors_xyxy:
        _box(img, xyxy, ANCHOR_COLOR, 1)
    for i, (xyxy, score) in enumerate(zip(dbg.candidates_xyxy, dbg.candidate_scores, strict=True)):
        _box(img, xyxy, CANDIDATE_COLOR, 1)
        _label(img, f"#{i} {score:.2f}", np.array([xyxy[2] - 40, xyxy[3] + 12]), CANDIDATE_COLOR)
    for tip in dbg.candidate_tips_uv:
        if np.all(np.isfinite(tip)):
            c = _pts(tip)
            cv2.drawMarker(
                img,
                (int(c[0]) >> _SHIFT, int(c[1]) >> _SHIFT),
                CANDIDATE_COLOR,
                cv2.MARKER_CROSS,
                8,
                1,
            )


def draw_camera(
    image: NDArray[np.uint8], scene: FrameScene, cam: int, layers: DrawLayers | None = None
) -> NDArray[np.uint8]:
    """One fisheye image with the frame's overlays drawn on it.

    Args:
        image: (H, W) uint8 mono or (H, W, 3) uint8 RGB.
        scene: the frame's scene (``build_frame_scene``).
        cam: 0 or 1.
        layers: what to draw (all but the debugging layer by default).

    Returns:
        (H, W, 3) uint8 RGB copy with the overlays.
    """
    layers = layers or DrawLayers()
    if image.ndim == 2:
        img = np.asarray(cv2.cvtColor(image, cv2.COLOR_GRAY2RGB), np.uint8)
    else:
        img = image.copy()
    if layers.predictions:
        for p in scene.predictions:
            if p.source.name in layers.hidden_sources:
                continue
            if layers.debug:
                _debug(img, p.debug[cam])
            _overlay(img, p.overlays[cam], layers)
            ellipse = p.uncertainty.ellipses_uv[cam] if p.uncertainty is not None else None
            if layers.tip and ellipse is not None:  # a track's 2-sigma tip ellipse
                cv2.polylines(img, [_pts(ellipse)], True, p.style.color, 1, cv2.LINE_AA, _SHIFT)
    if scene.gt is not None:
        _overlay(img, scene.gt[cam], layers)
    return img

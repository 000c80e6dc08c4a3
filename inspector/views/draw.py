"""Draws a frame's overlays onto its fisheye images with OpenCV: the one overlay rasteriser.

viser's GUI and frustums (:func:`draw_camera`) and the review page
(:func:`inspector.review.render.draw_overlays`) both rasterise through :func:`draw_overlay`
and :func:`draw_segment`. The geometry is the same as Rerun's (``scene.build_frame_scene``:
the fisheye model's curves); only the rendering differs. Images come back as (H, W, 3) uint8
RGB.
"""

from __future__ import annotations

from typing import Literal

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .scene import DebugOverlay2D, FrameScene, Overlay2D
from .style import ANCHOR_COLOR, CANDIDATE_COLOR

__all__ = ["DrawLayers", "TipMarker", "draw_camera", "draw_overlay", "draw_segment"]

#: How a tip is marked: a ring (the viewers), a filled dot or a cross (the review page's
#: ground truth and prediction, told apart without colour).
TipMarker = Literal["ring", "dot", "cross"]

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


def _pts(uv: ArrayLike) -> NDArray[np.int32]:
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


def _tip(
    img: NDArray[np.uint8], uv: ArrayLike, color: tuple[int, int, int], marker: TipMarker
) -> None:
    c = _pts(uv)
    if marker == "ring":
        cv2.circle(img, (int(c[0]), int(c[1])), 4 << _SHIFT, color, 2, cv2.LINE_AA, _SHIFT)
    elif marker == "dot":
        cv2.circle(img, (int(c[0]), int(c[1])), 4 << _SHIFT, color, -1, cv2.LINE_AA, _SHIFT)
    else:
        q = np.round(np.asarray(uv, np.float64)).astype(int)
        cv2.drawMarker(img, (int(q[0]), int(q[1])), color, cv2.MARKER_CROSS, 10, 2)


def draw_overlay(
    img: NDArray[np.uint8],
    ov: Overlay2D,
    *,
    cube: bool = True,
    box: bool = True,
    tip: bool = True,
    caption: bool = True,
    thickness: int = 1,
    tip_marker: TipMarker = "ring",
) -> None:
    """Draws one layer (ground truth or a prediction) of one image onto ``img``, in place.

    Args:
        img: (H, W, 3) uint8 RGB, written.
        ov: the layer's pixels (cube strips, box, tip, keypoints) and colour.
        cube, box, tip: which parts to draw.
        caption: the layer's name (and score) by its box.
        thickness: line width of the cube and the box, pixels.
        tip_marker: how the tip is marked.
    """
    color = ov.style.color
    if cube and ov.cube is not None:
        strips = [_pts(s) for s in ov.cube.strips]
        cv2.polylines(img, strips, False, color, thickness, cv2.LINE_AA, _SHIFT)
    if box and ov.box_xyxy is not None:
        _box(img, ov.box_xyxy, color, thickness)
        if caption:
            _label(img, ov.caption, ov.box_xyxy[:2], color)
    if tip and ov.tip_uv is not None:
        _tip(img, ov.tip_uv, color, tip_marker)
    if tip and ov.keypoints_uv is not None:
        for k in _pts(ov.keypoints_uv):
            cv2.circle(img, (int(k[0]), int(k[1])), 2 << _SHIFT, color, -1, cv2.LINE_AA, _SHIFT)


def draw_segment(
    img: NDArray[np.uint8],
    a_uv: ArrayLike,
    b_uv: ArrayLike,
    color: tuple[int, int, int],
    thickness: int = 1,
) -> None:
    """A straight segment between two (2,) pixel positions (the 2D error vector), in place."""
    a, b = _pts(a_uv), _pts(b_uv)
    cv2.line(
        img, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])), color, thickness, cv2.LINE_AA, _SHIFT
    )


def _overlay(img: NDArray[np.uint8], ov: Overlay2D, layers: DrawLayers) -> None:
    draw_overlay(img, ov, cube=layers.cube, box=layers.box, tip=layers.tip)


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

"""Foxglove image annotations of a label: the hand cube's edges, the 2D box, the tip, the reasons.

A straight cube edge is a curve in a fisheye image, so each edge is sampled at ``EDGE_SAMPLES``
points in 3D and every sample is projected with the fisheye model; runs of samples that the model
cannot project (beyond theta_max) split the edge into several polylines.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from inspector.geometry.transforms import se3_apply
from inspector.recording.messages import Circle, PointSet, Polyline, Text
from inspector.recording.records import CameraLabel

from .cube import CUBE_EDGES, HAND_CUBE_TIP

__all__ = ["EDGE_SAMPLES", "frame_annotations"]

EDGE_SAMPLES = 12

KEPT_COLOR = (0.1, 0.9, 0.2, 1.0)
DROPPED_COLOR = (1.0, 0.3, 0.1, 1.0)
BOX_COLOR = (0.2, 0.6, 1.0, 1.0)
TIP_COLOR = (1.0, 1.0, 0.0, 1.0)
MARKER_COLOR = (1.0, 0.0, 1.0, 1.0)

_s = np.linspace(0.0, 1.0, EDGE_SAMPLES)


def _edge_points(cube_tip: NDArray[np.float64]) -> NDArray[np.float64]:
    """(12 * EDGE_SAMPLES, 3) points along the cube's edges in the tip frame."""
    return (
        cube_tip[CUBE_EDGES[:, 0], None, :] * (1 - _s)[None, :, None]
        + cube_tip[CUBE_EDGES[:, 1], None, :] * _s[None, :, None]
    ).reshape(-1, 3)


_EDGE_POINTS_TIP = _edge_points(HAND_CUBE_TIP)


def _runs(uv: np.ndarray, ok: np.ndarray) -> list[np.ndarray]:
    out, cur = [], []
    for p, good in zip(uv, ok, strict=True):
        if good:
            cur.append(p)
        elif cur:
            out.append(np.array(cur))
            cur = []
    if cur:
        out.append(np.array(cur))
    return [r for r in out if len(r) >= 2]


def frame_annotations(
    camera,
    T_cam_tip: np.ndarray,
    cam_label: CameraLabel,
    *,
    kept: bool,
    reasons: Sequence[str],
    cube_tip: NDArray[np.float64] | None = None,
) -> dict:
    """Keyword arguments of ``SequenceWriter.write_image_annotations`` for one camera and frame.

    Args:
        camera: the camera model (``inspector.geometry.CameraModel``).
        T_cam_tip: (4, 4) tip pose in this camera.
        cam_label: this camera's label (``box_xyxy``, ``tip_uv``, ``markers_uv``, ...).
        kept, reasons: the frame's cleaning outcome (colours the cube; reasons are written).
        cube_tip: (8, 3) cube corners in the tip frame, metres; None: ``HAND_CUBE_TIP``.
    """
    color = KEPT_COLOR if kept else DROPPED_COLOR
    edges = _EDGE_POINTS_TIP if cube_tip is None else _edge_points(np.asarray(cube_tip, float))
    uv, valid = camera.project(se3_apply(T_cam_tip, edges))
    uv = uv.reshape(len(CUBE_EDGES), EDGE_SAMPLES, 2)
    valid = valid.reshape(len(CUBE_EDGES), EDGE_SAMPLES) & np.all(np.isfinite(uv), axis=-1)
    polylines = [
        Polyline(run, color=color, thickness=1.5)
        for e in range(len(CUBE_EDGES))
        for run in _runs(uv[e], valid[e])
    ]
    box = cam_label.box_xyxy
    if box is not None:
        x0, y0, x1, y1 = (float(v) for v in box)
        polylines.append(
            Polyline(
                [[x0, y0], [x1, y0], [x1, y1], [x0, y1]],
                color=BOX_COLOR,
                thickness=2.0,
                closed=True,
            )
        )
    circles = []
    points = []
    tip = cam_label.tip_uv
    if cam_label.tip_in_image and cam_label.has_tip:
        circles.append(Circle((float(tip[0]), float(tip[1])), 8.0, color=TIP_COLOR, thickness=2.0))
    m_uv = np.zeros((0, 2)) if cam_label.markers_uv is None else cam_label.markers_uv
    n = min(len(m_uv), len(cam_label.markers_valid))
    ok = cam_label.markers_valid[:n] & np.all(np.isfinite(m_uv[:n]), axis=1)
    if ok.any():
        points.append(PointSet(m_uv[:n][ok], color=MARKER_COLOR, size=3.0))
    texts = []
    if not kept:
        texts.append(Text((4.0, 4.0), "dropped: " + ", ".join(reasons), color=DROPPED_COLOR))
    return {"polylines": polylines, "points": points, "circles": circles, "texts": texts}

"""Where the visible tracking markers are in a frame: the regions the marker share measures.

Positions come from the labels: ``/labels`` ``cams[c].markers_uv``, the CB constellation
projected with the *labelled* pose (what a user of real data has). Visibility, and where the
marker really is in the image:

- ``truth``: a simulated capture carries ``/truth/frame`` ``markers[m].visible<c>`` and
  ``uv<c>`` (the renderer's own answer: at least a quarter of the marker's disk is drawn,
  not hidden by the hand). When present it is used, visibility and position, so the audit is
  measured against what was really drawn (the labelled projection is off by the label's error,
  a pixel or two).
- ``detected``: a real capture has no truth. A marker counts as visible when the image has a
  bright blob near its projected position: the brightest pixel within ``search_px`` of it is at
  least ``contrast`` grey levels above the median of the ring ``[2 search_px, 3 search_px]``
  around it (markers are retro-reflective and show as ≈2.5 px bright blobs in the 320x240
  training images, about 5 px in the 640x480 captures). Occluded markers and markers over a
  bright background are not counted. Its position is then the blob's brightness-weighted
  centroid (:func:`blob_centroid`), not the labelled projection.
- ``all``: every marker projected inside the image counts (an upper bound of the regions).

The projected radius of a marker is ``f_x r_m / z`` with r_m the marker radius (the
``controller`` metadata's ``marker_radius_m`` when it has one, else ``DEFAULT_MARKER_RADIUS_M``)
and z the labelled tip depth in that camera (the CB markers sit within ~10 cm of the tip).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from inspector.errors import RecordingError
from inspector.recording.records import FrameLabel

__all__ = [
    "DEFAULT_MARKER_RADIUS_M",
    "Marker",
    "VisibilityPolicy",
    "blob_centroid",
    "detect_blob",
    "frame_markers",
]

#: 9.5 mm Vicon markers: ≈2.5 px wide at 0.4 m in the 320x240 images (paper §3.2).
DEFAULT_MARKER_RADIUS_M = 0.00475
VisibilityPolicy = Literal["auto", "truth", "detected", "all"]


@dataclass(frozen=True)
class Marker:
    """One CB marker in one camera's image.

    Attributes:
        cam: 0 or 1. index: the marker's index in the constellation.
        uv: (u, v) projected centre, pixels of the full-resolution image (640x480).
        radius_px: projected radius, same pixels.
        visible: whether it is drawn in the image, per ``source``.
        source: ``truth``, ``detected`` or ``all`` (see the module docstring).
    """

    cam: int
    index: int
    uv: tuple[float, float]
    radius_px: float
    visible: bool
    source: str

    def to_dict(self) -> dict:
        return {
            "cam": self.cam,
            "index": self.index,
            "uv": list(self.uv) if all(np.isfinite(self.uv)) else None,  # null: not projectable
            "radius_px": self.radius_px,
            "visible": self.visible,
            "source": self.source,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Marker:
        return cls(
            int(d["cam"]),
            int(d["index"]),
            (np.nan, np.nan) if d["uv"] is None else (float(d["uv"][0]), float(d["uv"][1])),
            float(d["radius_px"]),
            bool(d["visible"]),
            str(d["source"]),
        )


def detect_blob(
    image: np.ndarray, uv: Sequence[float], *, search_px: float = 4.0, contrast: float = 30.0
) -> bool:
    """Whether a bright blob sits within ``search_px`` of ``uv`` in a mono8 image."""
    h, w = image.shape[:2]
    u, v = float(uv[0]), float(uv[1])
    r_out = 3.0 * search_px
    u0, u1 = max(0, int(np.floor(u - r_out))), min(w - 1, int(np.ceil(u + r_out)))
    v0, v1 = max(0, int(np.floor(v - r_out))), min(h - 1, int(np.ceil(v + r_out)))
    if u0 > u1 or v0 > v1:
        return False
    patch = image[v0 : v1 + 1, u0 : u1 + 1].astype(np.float64)
    uu, vv = np.meshgrid(np.arange(u0, u1 + 1) - u, np.arange(v0, v1 + 1) - v)
    d = np.hypot(uu, vv)
    inner = patch[d <= search_px]
    ring = patch[(d >= 2 * search_px) & (d <= r_out)]
    if inner.size == 0 or ring.size == 0:
        return False
    return float(inner.max()) - float(np.median(ring)) >= contrast


def blob_centroid(
    image: np.ndarray, uv: Sequence[float], *, search_px: float = 4.0
) -> tuple[float, float]:
    """Brightness-weighted centroid of the blob near ``uv``: pixels within ``search_px`` of the
    brightest pixel there, weighted by their excess over the local median."""
    h, w = image.shape[:2]
    u, v = float(uv[0]), float(uv[1])
    r = int(np.ceil(2 * search_px))
    u0, u1 = max(0, int(u) - r), min(w - 1, int(u) + r)
    v0, v1 = max(0, int(v) - r), min(h - 1, int(v) + r)
    if u0 > u1 or v0 > v1:
        return u, v
    patch = image[v0 : v1 + 1, u0 : u1 + 1].astype(np.float64)
    uu, vv = np.meshgrid(np.arange(u0, u1 + 1), np.arange(v0, v1 + 1))
    near = np.hypot(uu - u, vv - v) <= search_px
    if not near.any():
        return u, v
    k = np.argmax(np.where(near, patch, -np.inf))
    pu, pv = float(uu.flat[k]), float(vv.flat[k])
    wgt = np.clip(patch - np.median(patch), 0.0, None) * (
        np.hypot(uu - pu, vv - pv) <= search_px / 2
    )
    if wgt.sum() <= 0:
        return pu, pv
    return float((wgt * uu).sum() / wgt.sum()), float((wgt * vv).sum() / wgt.sum())


def frame_markers(
    label: FrameLabel,
    *,
    truth: Mapping[str, Any] | None,
    images: Mapping[int, np.ndarray] | None,
    focal_px: Sequence[float],
    image_size: tuple[int, int],
    marker_radius_m: float = DEFAULT_MARKER_RADIUS_M,
    policy: VisibilityPolicy = "auto",
    cams: Sequence[int] = (0, 1),
    path: str | None = None,
) -> list[Marker]:
    """The CB markers of one frame in each camera, with their visibility.

    Args:
        label: the frame's label (``cams[c].markers_uv``, ``cams[c].tip_z``).
        truth: its ``/truth/frame`` record, or None for a real capture.
        images: mono8 (H, W) full-resolution image of each camera (for ``detected``).
        focal_px: f_x of each camera, pixels of the full-resolution image.
        image_size: (width, height) of the full-resolution images.
        marker_radius_m: physical marker radius, metres.
        policy: ``auto`` = ``truth`` when ``truth`` is given, else ``detected``.
        cams: the cameras to report.
        path: the sequence's path, for error messages.

    Raises:
        RecordingError: the label has no ``markers_uv``, or truth and labels disagree on the
            number of markers.
    """
    frame = label.frame_index
    if policy == "auto":
        policy = "truth" if truth is not None else "detected"
    if policy == "truth" and truth is None:
        raise RecordingError(
            "visibility 'truth' asked for but the sequence has no /truth/frame record",
            path=path,
            frame=frame,
        )
    width, height = image_size
    out: list[Marker] = []
    for c in cams:
        cam = label.cam(c)
        if cam is None or cam.markers_uv is None:
            raise RecordingError(
                f"the label has no cams[{c}].markers_uv (expected the projected CB markers)",
                path=path,
                topic="/labels",
                frame=frame,
                field="markers_uv",
            )
        uvs = cam.markers_uv
        valid = cam.markers_valid  # the labeller's "projects in front of the camera"
        z = float(cam.tip_z) if np.isfinite(cam.tip_z) else 0.0
        radius = focal_px[c] * marker_radius_m / z if z > 1e-3 else 0.0
        truth_markers = None
        if policy == "truth":
            truth_markers = (truth or {}).get("markers") or []
            if len(truth_markers) != len(uvs):
                raise RecordingError(
                    f"{len(truth_markers)} markers in /truth/frame but {len(uvs)} in "
                    f"/labels cams[{c}].markers_uv",
                    path=path,
                    frame=frame,
                    field="markers",
                )
        for m, (u, v) in enumerate(uvs):
            finite = bool(np.isfinite(u) and np.isfinite(v))
            in_image = finite and -0.5 <= u < width - 0.5 and -0.5 <= v < height - 0.5
            if m < len(valid):
                in_image = in_image and bool(valid[m])
            if truth_markers is not None:
                tm = truth_markers[m]
                visible = bool(tm.get(f"visible{c}", False)) and in_image
                tuv = tm.get(f"uv{c}")
                if visible and tuv is not None:
                    u, v = float(tuv[0]), float(tuv[1])
            elif policy == "detected":
                img = None if images is None else images.get(c)
                visible = in_image and img is not None and detect_blob(img, (u, v))
                if visible and img is not None:
                    u, v = blob_centroid(img, (u, v))
            else:
                visible = in_image
            out.append(
                Marker(
                    c,
                    m,
                    (float(u), float(v)) if finite else (np.nan, np.nan),
                    radius,
                    visible,
                    policy,
                )
            )
    return out

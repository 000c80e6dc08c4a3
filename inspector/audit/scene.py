"""One frame of a sequence, prepared for the audit: model input, markers' disks, null region.

:func:`model_input` makes the network's input from the recording's images exactly as
``inspector predict`` does (INTER_AREA down to the input size, /255, the pair stacked as two
channels for stereo variants, cam0 alone otherwise). :func:`frame_scene` gathers what the
counterfactual needs: the visible markers' disks, every marker's disk (kept clear of), the
hand-and-controller surface near the tip (the simulator's object mask when the sequence is
simulated, else the labelled hand cube's hull) and the marker-free render when there is one.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import cv2
import numpy as np
import torch
from numpy.typing import NDArray

from inspector.recording.records import FrameLabel

from .counterfactual import FrameScene
from .inpaint import marker_disk_radius
from .markers import Marker
from .reference import ReferenceFrame
from .regions import NEAR_TIP_M, DiskSet, cube_region

__all__ = ["frame_scene", "model_input"]


def model_input(
    images: Mapping[int, NDArray[np.uint8]], size_hw: tuple[int, int], stereo: bool
) -> torch.Tensor:
    """(C, H, W) float32 in [0, 1]: cam0 (and cam1 for stereo variants) resized with INTER_AREA.

    Args:
        images: {cam: (H', W') uint8} the recording's images.
        size_hw: (height, width) of the model input.
        stereo: stack cam0 and cam1 as two channels.
    """
    h, w = size_hw
    cams = (0, 1) if stereo else (0,)
    pair = [
        im if im.shape == (h, w) else cv2.resize(im, (w, h), interpolation=cv2.INTER_AREA)
        for im in (images[c] for c in cams)
    ]
    return torch.from_numpy(np.ascontiguousarray(np.stack(pair))).float().div_(255.0)


def _disks(markers: Sequence[Marker], cam: int, width: int, *, visible_only: bool) -> DiskSet:
    ms = [
        m
        for m in markers
        if m.cam == cam and (m.visible or not visible_only) and np.all(np.isfinite(m.uv))
    ]
    uv = np.array([m.uv for m in ms], np.float64).reshape(-1, 2)
    r = marker_disk_radius(np.array([m.radius_px for m in ms], np.float64), width)
    return DiskSet(cam, uv, np.asarray(r, np.float64).reshape(-1))


def frame_scene(
    images: Mapping[int, NDArray[np.uint8]],
    label: FrameLabel,
    markers: Sequence[Marker],
    *,
    cams: Sequence[int],
    focal_px: Sequence[float],
    reference: ReferenceFrame | None,
) -> FrameScene:
    """The counterfactual's view of one frame.

    Args:
        images: {cam: (H, W) uint8} the recording's images.
        label: the frame's label (tip projection and depth, hand cube).
        markers: the frame's markers (:func:`inspector.audit.markers.frame_markers`).
        cams: cameras the model reads. focal_px: f_x of each camera, recording pixels.
        reference: the simulator's renders of the frame, or None.
    """
    visible, every, surface, tip, near, extra = {}, {}, {}, {}, {}, {}
    for c in cams:
        img = images[c]
        h, w = img.shape
        visible[c] = _disks(markers, c, w, visible_only=True)
        every[c] = _disks(markers, c, w, visible_only=False)
        cl = label.cam(c)
        tip_uv = np.array(cl.tip_uv if cl is not None else (np.nan, np.nan), np.float64)
        z = float(cl.tip_z) if cl is not None and np.isfinite(cl.tip_z) else np.nan
        tip[c] = tip_uv
        near[c] = float(focal_px[c] * NEAR_TIP_M / z) if np.isfinite(z) and z > 1e-3 else 0.0
        if reference is not None and c in reference.masks:
            surface[c] = reference.surface(c)
            extra[c] = reference.marker_pixels(c)
        elif cl is not None:
            surface[c] = cube_region(
                h, w, np.asarray(cl.cube_uv, np.float64), np.asarray(cl.cube_valid, bool)
            )
        else:
            surface[c] = np.zeros((h, w), bool)
    return FrameScene(
        images={c: images[c] for c in cams},
        visible=visible,
        all_markers=every,
        surface=surface,
        tip_uv=tip,
        near_px=near,
        extra_forbidden=extra,
        reference=None if reference is None else {c: reference.images[c] for c in cams},
        region_source="mask" if reference is not None else "cube",
    )

"""The paper's baseline: SSD-AF-2D on both images, tips triangulated with the rig (§5.4)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from numpy.typing import NDArray

from inspector.errors import ModelError
from inspector.geometry.rig import StereoRig

from .evaluate import input_rigs
from .frames import FrameSet
from .inference import Runtime, run_frames, torch_runtime
from .postprocess import Detections
from .variants import SSDAFParts

__all__ = ["TriangulationBaseline", "triangulate_detections", "triangulate_frames"]


def _check(parts: SSDAFParts) -> None:
    if parts.stereo or 0 not in parts.cams:
        raise ModelError(
            f"the triangulation baseline needs a mono variant with a tip (e.g. 2d), not "
            f"{parts.config.variant!r}"
        )


def _tip_uv(det: Detections) -> NDArray[np.float64]:
    if len(det) == 0:
        return np.full(2, np.nan)
    return det.fields["tip_uv0"][0].numpy().astype(np.float64)


def triangulate_frames(
    parts: SSDAFParts,
    frames: FrameSet,
    *,
    runtime: Runtime | None = None,
    batch_size: int = 16,
    detect: Callable[..., list[Detections]] | None = None,
) -> tuple[list[Detections], list[Detections], NDArray[np.float64]]:
    """Runs the mono model on cam0 and cam1 images and triangulates the two top tips.

    Args:
        detect: ``detect(parts, frames, batch_size, cam=c)`` -> one ``Detections`` per frame
            (``inspector.cluster``'s actor pool, which holds its own runtime), instead of
            ``run_frames`` with ``runtime`` here.

    Returns:
        (cam0 detections, cam1 detections, (N, 3) tip in cam0, metres; NaN where the rays do
        not meet in front of both cameras or a camera has no detection).
    """
    _check(parts)
    if detect is None:
        d0 = run_frames(parts, frames, runtime=runtime, batch_size=batch_size, cam=0)
        d1 = run_frames(parts, frames, runtime=runtime, batch_size=batch_size, cam=1)
    else:
        d0 = detect(parts, frames, batch_size, cam=0)
        d1 = detect(parts, frames, batch_size, cam=1)
    return d0, d1, triangulate_detections(frames, d0, d1)


def triangulate_detections(
    frames: FrameSet, d0: list[Detections], d1: list[Detections]
) -> NDArray[np.float64]:
    """(N, 3) tips in cam0 (metres) from the top detections' ``tip_uv0`` in each camera."""
    rigs = input_rigs(frames)
    xyz = np.full((len(frames), 3), np.nan)
    for i in range(len(frames)):
        uv0, uv1 = _tip_uv(d0[i]), _tip_uv(d1[i])
        if np.all(np.isfinite(uv0)) and np.all(np.isfinite(uv1)):
            tri = rigs[int(frames.seq_index[i])].triangulate(uv0[None], uv1[None])
            xyz[i] = tri.points[0]
    return xyz


class TriangulationBaseline:
    """Callable on one stereo pair: the mono model on both images, triangulation of the tips.

    Both images go through the network in one call (a batch of two), then post-processing keeps
    each image's top detection and the two tips are triangulated through the rig.

    Args:
        parts: a mono variant (SSD-AF-2D).
        rig: the ``StereoRig`` scaled to the network input.
        runtime: torch (default) or an ``OnnxRuntime``.
    """

    def __init__(
        self, parts: SSDAFParts, rig: StereoRig, *, runtime: Runtime | None = None
    ) -> None:
        _check(parts)
        self.parts = parts
        self.rig = rig
        self.run = runtime or torch_runtime(parts)

    def __call__(self, pair: torch.Tensor) -> NDArray[np.float64]:
        """(1, 2, H, W) float32 pair to the (3,) tip in cam0, metres (NaN if none)."""
        x = pair.reshape(2, 1, *pair.shape[-2:])
        dets = self.parts.postprocess(self.run(x), self.parts.model.anchors, top_k=1)
        uvs = [_tip_uv(d) for d in dets]
        if not (np.all(np.isfinite(uvs[0])) and np.all(np.isfinite(uvs[1]))):
            return np.full(3, np.nan)
        return self.rig.triangulate(uvs[0][None], uvs[1][None]).points[0]

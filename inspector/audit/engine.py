"""One frame's audit: anchor from the clean input, IG of every target, completeness, marker share.

No files here: :mod:`inspector.audit.run` reads the sequence and writes the audit file; this
module takes the model input tensor and the frame's markers and returns a :class:`FrameAudit`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from inspector.geometry.lift import scale_pixels

from .ig import BaselineKind, Completeness, IGResult, Method, integrated_gradients, make_baseline
from .markers import Marker
from .share import DEFAULT_DILATE_PX, ShareResult, marker_share, region_mask
from .targets import AnchoredTargets, AuditTarget, select_anchor

__all__ = ["FrameAudit", "audit_input", "compute_shares", "scale_uv"]


def scale_uv(uv: np.ndarray, from_size: tuple[int, int], to_size: tuple[int, int]) -> np.ndarray:
    """Pixel coordinates (pixel centres at integers) from one image size to another.

    Args:
        uv: (..., 2) pixels of an image of ``from_size`` = (width, height).
        to_size: (width, height) of the target image.
    """
    return scale_pixels(uv, [to_size[0] / from_size[0], to_size[1] / from_size[1]])


def compute_shares(
    attributions: np.ndarray,
    markers: Sequence[Marker],
    *,
    cams: Sequence[int],
    image_size: tuple[int, int],
    dilate_px: float = DEFAULT_DILATE_PX,
) -> tuple[dict[str, ShareResult], list[np.ndarray]]:
    """Marker share of one target's attribution, per camera and pooled over the cameras.

    Args:
        attributions: (C, H, W) attributions of one target; channel i is camera ``cams[i]``.
        markers: the frame's markers (full-resolution pixels); only visible ones form regions.
        cams: camera of each input channel.
        image_size: (width, height) of the full-resolution images.
        dilate_px: dilation of the disks, pixels of the attribution map.

    Returns:
        ({"all": pooled, "cam0": ..., "cam1": ...}, the (H, W) bool region mask per channel).
    """
    c, h, w = attributions.shape
    if c != len(cams):
        raise ValueError(f"{c} input channels but cameras {list(cams)}")
    maps, masks, counts = [], [], []
    out: dict[str, ShareResult] = {}
    for i, cam in enumerate(cams):
        vis = [m for m in markers if m.cam == cam and m.visible]
        uv = scale_uv(np.array([m.uv for m in vis]).reshape(-1, 2), image_size, (w, h))
        radii = np.array([m.radius_px for m in vis]) * (w / image_size[0])
        mask = region_mask(h, w, uv, radii, dilate_px=dilate_px)
        a = np.abs(attributions[i])
        out[f"cam{cam}"] = marker_share(a, mask, num_markers=len(vis))
        maps.append(a)
        masks.append(mask)
        counts.append(len(vis))
    out["all"] = marker_share(maps, masks, num_markers=sum(counts))
    return out, masks


@dataclass
class FrameAudit:
    """The audit of one frame.

    Attributes:
        frame_index, timestamp_ns: the frame of the sequence (camera clock).
        anchor: default-box index fixed on the clean input; anchor_score its probability.
        anchor_box_cxcywh: the default box, pixels of the model input.
        cams: camera of each input channel (``(0, 1)`` stereo, ``(0,)`` mono).
        targets: what was attributed, in the order of ``attributions``' first axis.
        attributions: (T, C, H, W) float32 at the model input's resolution.
        completeness: one per target.
        markers: the frame's markers (full-resolution pixels) with visibility.
        shares: per target name, {"all", "cam0", "cam1"} → :class:`ShareResult`.
        settings: steps, baseline, method, dilate_px, image_size, input_size.
    """

    frame_index: int
    timestamp_ns: int
    anchor: int
    anchor_score: float
    anchor_box_cxcywh: list[float]
    cams: tuple[int, ...]
    targets: list[AuditTarget]
    attributions: np.ndarray
    completeness: list[Completeness]
    markers: list[Marker]
    shares: dict[str, dict[str, ShareResult]]
    settings: dict[str, Any] = field(default_factory=dict)

    def record(self) -> dict[str, Any]:
        """The JSON record of ``/audit/frame`` (everything but the maps)."""
        return {
            "frame_index": self.frame_index,
            "timestamp_ns": self.timestamp_ns,
            "anchor": {
                "index": self.anchor,
                "score": self.anchor_score,
                "box_cxcywh": self.anchor_box_cxcywh,
            },
            "cams": list(self.cams),
            "targets": [
                {
                    **t.to_dict(),
                    "completeness": c.to_dict(),
                    "share": {k: v.to_dict() for k, v in self.shares[t.name].items()},
                }
                for t, c in zip(self.targets, self.completeness, strict=True)
            ],
            "markers": [m.to_dict() for m in self.markers],
            "num_visible_markers": sum(m.visible for m in self.markers),
            "completeness_ok": all(c.ok for c in self.completeness),
            "settings": self.settings,
        }


def audit_input(
    model: nn.Module,
    x: Tensor,
    targets: Sequence[AuditTarget],
    *,
    baseline: BaselineKind = "blur",
    steps: int = 32,
    method: Method = "gausslegendre",
    noise_seed: int = 0,
    blur_sigma_px: float = 8.0,
    batch_size: int | None = None,
) -> tuple[int, float, Tensor, IGResult]:
    """Integrated gradients of ``targets`` for one model input, anchor fixed on the clean input.

    Args:
        model: SSD-AF in eval mode. x: (C, H, W) float32 model input in [0, 1].
        targets: what to attribute.

    Returns:
        (anchor, anchor probability, anchor box cxcywh (4,) in input pixels, IG result).
    """
    b = make_baseline(x, baseline, blur_sigma_px=blur_sigma_px, noise_seed=noise_seed)
    with torch.no_grad():
        out = model(torch.stack([x, b]))
    anchor, score = select_anchor(out.cls_logits[0])
    fn = AnchoredTargets(model, anchor, targets)
    with torch.no_grad():
        ends = fn.columns(out)
    res = integrated_gradients(
        fn, x, b, steps=steps, method=method, batch_size=batch_size, f_endpoints=(ends[0], ends[1])
    )
    anchors = getattr(model, "anchors", None)
    box = anchors[anchor].detach().cpu() if anchors is not None else torch.full((4,), float("nan"))
    return anchor, score, box, res

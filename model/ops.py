"""Detection ops written in plain torch (torchvision does not import beside this torch).

Boxes are (N, 4) tensors ``(x0, y0, x1, y1)`` in pixels of the network input unless a docstring
says otherwise; ``cxcywh`` is ``(cx, cy, w, h)``.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

__all__ = ["box_area", "box_iou", "cxcywh_to_xyxy", "nms", "xyxy_to_cxcywh"]


def box_area(boxes: Tensor) -> Tensor:
    """(N, 4) xyxy boxes to (N,) areas (zero for degenerate boxes)."""
    return (boxes[:, 2] - boxes[:, 0]).clamp(min=0) * (boxes[:, 3] - boxes[:, 1]).clamp(min=0)


def box_iou(boxes1: Tensor, boxes2: Tensor) -> Tensor:
    """Pairwise intersection over union.

    Args:
        boxes1: (N, 4) xyxy boxes.
        boxes2: (M, 4) xyxy boxes.

    Returns:
        (N, M) IoU in [0, 1]; 0 where both boxes are degenerate.
    """
    area1 = box_area(boxes1)
    area2 = box_area(boxes2)
    lt = torch.maximum(boxes1[:, None, :2], boxes2[None, :, :2])
    rb = torch.minimum(boxes1[:, None, 2:], boxes2[None, :, 2:])
    wh = (rb - lt).clamp(min=0)
    inter = wh[..., 0] * wh[..., 1]
    union = area1[:, None] + area2[None, :] - inter
    return torch.where(union > 0, inter / union.clamp(min=1e-12), torch.zeros_like(inter))


def xyxy_to_cxcywh(boxes: Tensor) -> Tensor:
    """(..., 4) xyxy to (..., 4) cxcywh."""
    x0, y0, x1, y1 = boxes.unbind(-1)
    return torch.stack(((x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0), dim=-1)


def cxcywh_to_xyxy(boxes: Tensor) -> Tensor:
    """(..., 4) cxcywh to (..., 4) xyxy."""
    cx, cy, w, h = boxes.unbind(-1)
    return torch.stack((cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2), dim=-1)


def nms(
    boxes: Tensor, scores: Tensor, iou_threshold: float, *, max_keep: int | None = None
) -> Tensor:
    """Greedy non-maximum suppression, as ``torchvision.ops.nms``.

    Args:
        boxes: (N, 4) xyxy boxes.
        scores: (N,) scores.
        iou_threshold: a box is dropped when its IoU with a kept, higher-scoring box is above it.
        max_keep: stop once this many boxes are kept (the same first boxes as without it).

    Returns:
        (K,) int64 indices of the kept boxes, by decreasing score.
    """
    if boxes.numel() == 0:
        return torch.empty(0, dtype=torch.int64, device=boxes.device)
    order = torch.argsort(scores, descending=True, stable=True)
    over = (box_iou(boxes[order], boxes[order]) > iou_threshold).cpu().numpy()
    n = order.numel()
    limit = n if max_keep is None else max_keep
    suppressed = np.zeros(n, dtype=bool)
    keep: list[int] = []
    # A Python loop over candidates (numpy rows: a few µs each); at most a few hundred boxes.
    for i in range(n):
        if suppressed[i]:
            continue
        keep.append(i)
        if len(keep) >= limit:
            break
        suppressed |= over[i]
    return order[torch.tensor(keep, dtype=torch.int64, device=boxes.device)]

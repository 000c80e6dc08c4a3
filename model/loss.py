"""SSD-AF's loss: (1/n)[L_loc + alpha L_conf + beta L_fields] with hard-negative mining."""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor

from .coders import BoxCoder, FieldCoder
from .matcher import SSDMatcher
from .ssd import SSDAFOutput

__all__ = ["LossOutput", "SSDAFLoss", "Target"]

# A per-image target: "boxes" (G, 4) xyxy pixels of the network input, and per-GT field values
# "tip_uv" (G, C, 2), "tip_z" (G, C), "tip_range" (G, C), "q_xyzw" (G, C, 4), "ypr" (G, C, 3),
# "ypr_ray" (G, C, 3), "keypoints_uvz" (G, C, K, 3) (only those the variant's coder reads must
# be present).
Target = dict[str, Tensor]


class LossOutput(NamedTuple):
    """Losses of one batch, each already divided by ``num_foreground`` (n of the paper)."""

    total: Tensor
    bbox: Tensor
    cls: Tensor
    fields: Tensor
    num_foreground: int


class SSDAFLoss:
    """Loss of the paper (§4, after SSD).

    - L_loc: Smooth L1 over the matched default boxes' 4 box offsets.
    - L_conf: binary cross-entropy of the class logit, over matched boxes and the hardest
      negatives: ``neg_to_pos_ratio`` (3) per positive in each image, and at least
      ``min_negatives`` in an image (an image without GT still teaches "nothing here").
    - L_fields: each field component's own loss over matched boxes (Smooth L1 for regressed
      fields, binary cross-entropy summed over bins for binned fields; see the components).
    - all divided by n = number of matched boxes in the batch (at least 1); alpha = beta = 1.
    """

    def __init__(
        self,
        box_coder: BoxCoder,
        field_coder: FieldCoder,
        matcher: SSDMatcher,
        *,
        alpha: float = 1.0,
        beta: float = 1.0,
        neg_to_pos_ratio: int = 3,
        min_negatives: int = 8,
    ) -> None:
        self.box_coder = box_coder
        self.field_coder = field_coder
        self.matcher = matcher
        self.alpha = alpha
        self.beta = beta
        self.neg_to_pos_ratio = neg_to_pos_ratio
        self.min_negatives = min_negatives

    def match(self, targets: list[Target], anchors: Tensor) -> list[Tensor]:
        """``matched_idxs`` of each image, (A,) int64 (-1 background)."""
        return [self.matcher(t["boxes"], anchors) for t in targets]

    def __call__(
        self,
        outputs: SSDAFOutput,
        targets: list[Target],
        anchors: Tensor,
        matched_idxs: list[Tensor] | None = None,
    ) -> LossOutput:
        """Loss of a batch.

        Args:
            outputs: the network's raw outputs for B images.
            targets: B per-image targets (see ``Target``).
            anchors: (A, 4) cxcywh default boxes.
            matched_idxs: precomputed matches (else computed here).
        """
        if matched_idxs is None:
            matched_idxs = self.match(targets, anchors)
        bbox_loss = outputs.bbox_regression.new_zeros(())
        field_loss = outputs.bbox_regression.new_zeros(())
        cls_targets = []
        for i, (t, m) in enumerate(zip(targets, matched_idxs, strict=True)):
            fg = torch.nonzero(m >= 0, as_tuple=True)[0]
            cls_targets.append((m >= 0).to(outputs.cls_logits.dtype))
            if fg.numel() == 0:
                continue
            gt = m[fg]
            a = anchors[fg]
            bbox_t = self.box_coder.encode(t["boxes"][gt], a)
            bbox_loss = bbox_loss + F.smooth_l1_loss(
                outputs.bbox_regression[i, fg], bbox_t, reduction="sum"
            )
            if self.field_coder.num_fields:
                per_gt = {k: v[gt] for k, v in t.items() if k != "boxes"}
                field_t = self.field_coder.encode(per_gt, a)
                pred = outputs.field_regression[i, fg]
                # A label that is missing (NaN, e.g. cam1's tip behind the camera) is ignored.
                known = torch.isfinite(field_t)
                # Each component owns its loss (Smooth L1, BCE, likelihood of its scales).
                field_loss = field_loss + self.field_coder.field_loss(pred, field_t, known)
        cls_t = torch.stack(cls_targets)  # (B, A)
        logits = outputs.cls_logits[..., 0]
        cls_all = F.binary_cross_entropy_with_logits(logits, cls_t, reduction="none")
        fg_mask = cls_t > 0
        num_fg_per_image = fg_mask.sum(dim=1)
        # Hard-negative mining: rank the background anchors by loss within each image.
        neg_loss = cls_all.detach().clone()
        neg_loss[fg_mask] = -float("inf")
        order = neg_loss.argsort(dim=1, descending=True)
        rank = order.argsort(dim=1)
        num_neg = torch.clamp(
            self.neg_to_pos_ratio * num_fg_per_image, min=self.min_negatives
        ).clamp(max=logits.shape[1])
        neg_mask = (rank < num_neg[:, None]) & ~fg_mask
        cls_loss = cls_all[fg_mask | neg_mask].sum()
        num_foreground = int(num_fg_per_image.sum())
        n = max(1, num_foreground)
        bbox_loss = bbox_loss / n
        cls_loss = cls_loss / n
        field_loss = field_loss / n
        total = bbox_loss + self.alpha * cls_loss + self.beta * field_loss
        return LossOutput(total, bbox_loss, cls_loss, field_loss, num_foreground)

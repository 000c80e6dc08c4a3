"""Post-processing: scores, box and field decoding, NMS, top-k detections per image."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from .coders import BoxCoder, FieldCoder
from .ops import box_iou, nms
from .ssd import SSDAFOutput

__all__ = ["Detections", "PostProcessor"]


@dataclass
class Detections:
    """Detections of one image, by decreasing score.

    Attributes:
        boxes: (D, 4) float32 xyxy, pixels of the network input (pixel-centre convention),
            clipped to the image ``[-0.5, W - 0.5] x [-0.5, H - 0.5]``.
        scores: (D,) float32 class probabilities in [0, 1].
        anchor_idxs: (D,) int64 index of the default box each detection comes from.
        fields: decoded fields, each (D, ...) (see ``FieldCoder.decode``).
    """

    boxes: Tensor
    scores: Tensor
    anchor_idxs: Tensor
    fields: dict[str, Tensor]

    def __len__(self) -> int:
        return int(self.scores.shape[0])


class PostProcessor:
    """Turns raw outputs into detections, as torchvision's ``SSD.postprocess_detections``.

    No score threshold is applied by default: the paper's metric compares the best score with
    t_c = 0.0001, so the top detection is always kept, however low its score.

    Args:
        box_coder, field_coder: the variant's coders.
        image_size: (height, width) of the network input (boxes are clipped to it).
        score_thresh: detections below are dropped (0 keeps all).
        topk_candidates: best anchors considered before NMS.
        nms_thresh: IoU above which NMS suppresses a lower-scoring box.
        detections_per_img: detections kept after NMS by default (the top-k of the prediction
            files); a call's ``top_k`` overrides it for that call only (the post-processor is
            shared, never changed by its callers).
        vote_iou: when > 0, the continuous position fields of each kept detection (the
            components' ``vote_fields``: tips, depths, ranges) are the score-weighted mean over
            the candidates whose box overlaps its box by at least this IoU (box voting, Gidaris
            and Komodakis 2015): neighbouring default boxes see the same hand and their errors
            partly cancel. Boxes, scores and the other fields stay the top detection's.
    """

    def __init__(
        self,
        box_coder: BoxCoder,
        field_coder: FieldCoder,
        *,
        image_size: tuple[int, int] = (240, 320),
        score_thresh: float = 0.0,
        topk_candidates: int = 100,
        nms_thresh: float = 0.45,
        detections_per_img: int = 5,
        vote_iou: float = 0.0,
    ) -> None:
        self.box_coder = box_coder
        self.field_coder = field_coder
        self.image_size = image_size
        self.score_thresh = score_thresh
        self.topk_candidates = topk_candidates
        self.nms_thresh = nms_thresh
        self.detections_per_img = detections_per_img
        self.vote_iou = vote_iou

    @torch.no_grad()
    def __call__(
        self, outputs: SSDAFOutput, anchors: Tensor, *, top_k: int | None = None
    ) -> list[Detections]:
        """Detections for each image of the batch (B lists).

        Args:
            outputs: raw head outputs of B images.
            anchors: (A, 4) cxcywh default boxes.
            top_k: detections kept per image (default ``detections_per_img``).
        """
        keep_n = self.detections_per_img if top_k is None else int(top_k)
        if keep_n < 1:
            raise ValueError(f"top_k must be at least 1, got {keep_n}")
        h, w = self.image_size
        scores_all = torch.sigmoid(outputs.cls_logits[..., 0])
        result = []
        for i in range(scores_all.shape[0]):
            scores = scores_all[i]
            k = min(self.topk_candidates, scores.shape[0])
            top_scores, idx = scores.topk(k)
            keep = top_scores >= self.score_thresh
            top_scores, idx = top_scores[keep], idx[keep]
            a = anchors[idx]
            boxes = self.box_coder.decode(outputs.bbox_regression[i, idx], a)
            # The image spans [-0.5, W - 0.5] in pixel-centre coordinates, as the labels' boxes.
            boxes[:, 0::2] = boxes[:, 0::2].clamp(-0.5, w - 0.5)
            boxes[:, 1::2] = boxes[:, 1::2].clamp(-0.5, h - 0.5)
            kept = nms(boxes, top_scores, self.nms_thresh, max_keep=keep_n)
            fields = self.field_coder.decode(
                outputs.field_regression[i, idx[kept]], anchors[idx[kept]]
            )
            if self.vote_iou > 0.0 and len(kept):
                self._vote(
                    fields, outputs.field_regression[i, idx], anchors[idx], boxes, kept, top_scores
                )
            result.append(Detections(boxes[kept], top_scores[kept], idx[kept], fields))
        return result

    def _vote(
        self,
        fields: dict[str, Tensor],
        rel: Tensor,
        anchors: Tensor,
        boxes: Tensor,
        kept: Tensor,
        scores: Tensor,
    ) -> None:
        """Replaces the vote fields of the kept detections by their neighbours' weighted mean."""
        names = self.field_coder.vote_fields()
        if not names:
            return
        cand = self.field_coder.decode_votes(rel, anchors)
        w = (box_iou(boxes[kept], boxes) >= self.vote_iou).to(scores.dtype) * scores[None]
        w = w / w.sum(dim=1, keepdim=True).clamp(min=1e-12)
        for name in names:
            v = cand[name]
            fields[name] = torch.einsum("kc,c...->k...", w.to(v.dtype), v)

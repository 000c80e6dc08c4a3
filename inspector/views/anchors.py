"""The default boxes the SSD matcher assigns to a ground-truth box: the model's training target.

For the debugging layer: given the ``prediction`` metadata of a predictions file (variant,
network input size, default-box configuration), rebuild the model's default boxes with
``model``'s own generator and match them to the labelled cam0 box with its ``SSDMatcher``, so
the view shows exactly which anchors training would have made foreground. Imports torch and
``model`` only when used.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from inspector.geometry.lift import scale_pixels

__all__ = ["AnchorMatcher"]

log = logging.getLogger(__name__)


class AnchorMatcher:
    """Matches a cam0 ground-truth box (recording pixels) to the model's default boxes.

    Args:
        anchors_cxcywh: (A, 4) default boxes, pixels of the network input.
        scale: network-input pixels per recording pixel (input width / image width).
        iou_threshold: the matcher's IoU threshold (the paper: 0.5).
    """

    def __init__(
        self, anchors_cxcywh: ArrayLike, scale: float, *, iou_threshold: float = 0.5
    ) -> None:
        import torch

        from model.matcher import SSDMatcher

        self._torch = torch
        self.anchors = torch.as_tensor(np.asarray(anchors_cxcywh, np.float32))
        self.scale = float(scale)
        self.matcher = SSDMatcher(iou_threshold)

    @classmethod
    def from_prediction_metadata(
        cls, meta: Mapping[str, Any], image_width: int
    ) -> AnchorMatcher | None:
        """Rebuilds the default boxes named by a predictions file; None when it says too little.

        Args:
            meta: the file's ``prediction`` metadata (``variant``, ``input_size`` [h, w],
                ``anchors``).
            image_width: the recording's image width, pixels.
        """
        if not all(k in meta for k in ("variant", "input_size", "anchors")):
            return None
        try:
            from model.anchors import AnchorConfig
            from model.variants import ModelConfig, build

            h, w = (int(v) for v in meta["input_size"])
            config = ModelConfig(
                str(meta["variant"]),
                image_size=(h, w),
                anchors=AnchorConfig.from_dict(meta["anchors"]),
            )
            anchors = build(config).anchors.numpy()
        except Exception as exc:  # an unknown variant or config: the layer is simply absent
            log.warning("cannot rebuild the default boxes of %s: %s", meta.get("model"), exc)
            return None
        return cls(anchors, w / float(image_width))

    def __call__(self, box_xyxy: ArrayLike) -> NDArray[np.float64]:
        """(4,) box in recording pixels to the (M, 4) xyxy matched default boxes, same pixels."""
        torch = self._torch
        b = np.asarray(box_xyxy, dtype=np.float64).reshape(2, 2)
        b_in = scale_pixels(b, self.scale)
        gt = torch.as_tensor(b_in.reshape(1, 4), dtype=torch.float32)
        idx = torch.nonzero(self.matcher(gt, self.anchors) == 0).reshape(-1)
        a = self.anchors[idx].numpy().astype(np.float64)
        xyxy_in = np.stack(
            [
                a[:, 0] - a[:, 2] / 2,
                a[:, 1] - a[:, 3] / 2,
                a[:, 0] + a[:, 2] / 2,
                a[:, 1] + a[:, 3] / 2,
            ],
            axis=1,
        )
        return scale_pixels(xyxy_in.reshape(-1, 2), 1.0 / self.scale).reshape(-1, 4)

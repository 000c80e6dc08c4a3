"""The SSD-AF network: backbone, default boxes and heads; ``forward`` returns raw head outputs."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple, cast

import torch
from torch import Tensor, nn

from .anchors import DefaultBoxGenerator
from .backbone import MobileNetV1Features

__all__ = ["SSDAF", "SSDAFHead", "SSDAFOutput", "build_backbone"]


class SSDAFOutput(NamedTuple):
    """Raw outputs of the heads for every default box.

    Attributes:
        bbox_regression: (B, A, 4) float32 encoded box offsets (see ``BoxCoder``).
        cls_logits: (B, A, 1) float32 logits of the one class (hand holding the controller).
        field_regression: (B, A, k) float32 encoded additional fields (regressed values, or
            logits for binned fields; see the variant's ``FieldCoder``).
    """

    bbox_regression: Tensor
    cls_logits: Tensor
    field_regression: Tensor


class SSDAFHead(nn.Module):
    """One output head over every feature map: depthwise 3x3 + pointwise 1x1 (SSDLite style).

    Args:
        in_channels: channels of each feature map.
        boxes_per_location: default boxes per location of each feature map.
        outputs_per_box: numbers predicted per default box.
        bias_init: initial bias of the last layer (the class prior for the class head).
    """

    def __init__(
        self,
        in_channels: list[int],
        boxes_per_location: list[int],
        outputs_per_box: int,
        *,
        bias_init: float = 0.0,
    ) -> None:
        super().__init__()
        self.outputs_per_box = outputs_per_box
        self.layers = nn.ModuleList()
        for c, a in zip(in_channels, boxes_per_location, strict=True):
            last = nn.Conv2d(c, a * outputs_per_box, 1)
            nn.init.normal_(last.weight, std=0.01)
            assert last.bias is not None, "Conv2d is built with a bias"
            nn.init.constant_(last.bias, bias_init)
            self.layers.append(
                nn.Sequential(
                    nn.Conv2d(c, c, 3, padding=1, groups=c, bias=False),
                    nn.BatchNorm2d(c),
                    nn.ReLU6(inplace=True),
                    last,
                )
            )

    def forward(self, features: list[Tensor]) -> Tensor:
        """Feature maps to (B, A, outputs_per_box), in the default boxes' order."""
        outs = []
        for f, layer in zip(features, self.layers, strict=True):
            y = layer(f)  # (B, a*k, H, W)
            b, _, h, w = y.shape
            y = y.view(b, -1, self.outputs_per_box, h, w).permute(0, 3, 4, 1, 2)
            outs.append(y.reshape(b, -1, self.outputs_per_box))
        return torch.cat(outs, dim=1)


class SSDAF(nn.Module):
    """SSD with Additional Fields (Pandey et al. §4).

    Built from collaborators, as torchvision's ``SSD``: a backbone returning feature maps, a
    default-box generator and the number of fields k.

    Args:
        backbone: module mapping (B, C, H, W) to a list of feature maps, with ``out_channels``.
        anchor_generator: the default boxes.
        num_fields: k, numbers per default box besides the box and the class.
        image_size: (height, width) of the network input, pixels (fixed: the default boxes are
            computed once and kept as the ``anchors`` buffer).
        in_channels: channels of the input (1 mono, 2 stereo pair).

    ``forward(images)`` takes (B, in_channels, H, W) float32 in [0, 1] and returns ``SSDAFOutput``.
    """

    #: (A, 4) float32 default boxes (cx, cy, w, h), pixels of the network input; a buffer.
    anchors: Tensor

    def __init__(
        self,
        backbone: nn.Module,
        anchor_generator: DefaultBoxGenerator,
        num_fields: int,
        *,
        image_size: tuple[int, int] = (240, 320),
        in_channels: int = 1,
        prior_probability: float = 0.01,
    ) -> None:
        super().__init__()
        self.backbone = backbone
        self.anchor_generator = anchor_generator
        self.image_size = image_size
        self.in_channels = in_channels
        self.num_fields = num_fields
        was_training = backbone.training
        backbone.eval()  # BatchNorm cannot run on a 1x1 map of one sample in training mode
        with torch.no_grad():
            shapes = [
                (int(f.shape[-2]), int(f.shape[-1]))
                for f in backbone(torch.zeros(1, in_channels, *image_size))
            ]
        backbone.train(was_training)
        self.feature_shapes: list[tuple[int, int]] = shapes
        bpl = anchor_generator.config.boxes_per_location()
        # The backbone's contract (Args above); nn.Module's type knows no out_channels.
        chans = [int(c) for c in cast("Sequence[int]", backbone.out_channels)]
        self.bbox_head = SSDAFHead(chans, bpl, 4)
        self.cls_head = SSDAFHead(
            chans, bpl, 1, bias_init=-math.log((1 - prior_probability) / prior_probability)
        )
        self.field_head = SSDAFHead(chans, bpl, max(num_fields, 1))
        self.register_buffer("anchors", anchor_generator(shapes, image_size), persistent=False)

    def forward(self, images: Tensor) -> SSDAFOutput:
        feats = self.backbone(images)
        fields = self.field_head(feats)
        if self.num_fields == 0:
            fields = fields[..., :0]
        return SSDAFOutput(self.bbox_head(feats), self.cls_head(feats), fields)


def build_backbone(in_channels: int, depth_multiplier: float) -> MobileNetV1Features:
    """The paper's feature extractor: MobileNet v1 at ``depth_multiplier`` plus SSD extras."""
    return MobileNetV1Features(in_channels, depth_multiplier=depth_multiplier)

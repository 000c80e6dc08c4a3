"""The audit's targets computed by only the part of SSD-AF that one default box depends on.

Integrated gradients differentiates a few outputs of ONE default box (the matched detection's
anchor, fixed on the clean input; :mod:`inspector.audit.targets`). In SSD-AF that box's class
logit and fields are read by the class and field heads from one location ``(i, j)`` of one
feature map ``L``: a depthwise 3x3 convolution over the 3x3 neighbourhood of ``(i, j)`` (zero
padded at the map's border), the folded BatchNorm, ReLU6 and a pointwise convolution. The box
head, the heads of the other feature maps and the backbone's layers after ``L`` do not touch
it. :class:`SlicedTargets` computes exactly those outputs (the same float32 operations on the
same values; outputs agree with :class:`inspector.audit.targets.AnchoredTargets` to round-off,
tests/audit/test_anchorslice.py), so every IG forward and backward pass skips the rest: for an
anchor on the stride-16 map of the bundled SSD-AF-Stereo3D that is the stride-32 stage, the
two extra layers and 13 of the 15 head branches.

:func:`sliced_targets` returns None for a network of another structure; the caller then uses
``AnchoredTargets`` on the whole network.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .targets import AuditTarget

__all__ = ["SlicedTargets", "anchor_location", "sliced_targets"]


def anchor_location(
    feature_shapes: Sequence[tuple[int, int]], boxes_per_location: Sequence[int], anchor: int
) -> tuple[int, int, int, int]:
    """Where default box ``anchor`` sits: (feature map L, row i, column j, box b at (i, j)).

    The anchors are ordered map by map, then row-major over (i, j), then by box
    (``model.ssd.SSDAFHead.forward``).
    """
    start = 0
    for level, ((h, w), a) in enumerate(zip(feature_shapes, boxes_per_location, strict=True)):
        n = h * w * a
        if anchor < start + n:
            r = anchor - start
            loc, box = divmod(r, a)
            i, j = divmod(loc, w)
            return level, i, j, box
        start += n
    raise ValueError(f"anchor {anchor} beyond the {start} default boxes")


def _head_branch(layer: nn.Module) -> tuple[nn.Conv2d, nn.Module, nn.Module, nn.Conv2d] | None:
    mods = list(layer.children()) if isinstance(layer, nn.Sequential) else []
    if len(mods) != 4:
        return None
    dw, norm, act, last = mods
    if not (isinstance(dw, nn.Conv2d) and isinstance(last, nn.Conv2d)):
        return None
    if dw.kernel_size != (3, 3) or dw.stride != (1, 1) or dw.padding != (1, 1):
        return None
    if dw.dilation != (1, 1) or last.kernel_size != (1, 1):
        return None
    return dw, norm, act, last


def _convs(modules: Iterable[nn.Module]) -> list[nn.Conv2d]:
    return [m for mod in modules for m in mod.modules() if isinstance(m, nn.Conv2d)]


def input_window(
    convs: Sequence[nn.Conv2d], index: tuple[int, int], size_hw: tuple[int, int]
) -> tuple[tuple[int, int], tuple[int, int], int]:
    """The input rows and columns that rows ``i - 1 .. i + 1`` and columns ``j - 1 .. j + 1``
    of the last of ``convs`` (run in sequence) depend on, widened to start on a multiple of
    the chain's stride so that a crop of the input samples the same grid.

    Returns:
        ((row0, row1), (col0, col1), stride): half-open pixel ranges of the input, clipped to it,
        and the chain's total stride.
    """
    out = []
    for axis in (0, 1):
        lo = hi = index[axis]
        lo, hi, jump = lo - 1, hi + 1, 1
        for c in reversed(convs):
            k, s, p = c.kernel_size[axis], c.stride[axis], c.padding[axis]
            d = c.dilation[axis]
            assert isinstance(p, int), "numeric padding (checked by sliced_targets)"
            lo, hi = lo * s - p, hi * s - p + d * (k - 1)
        for c in convs:
            jump *= c.stride[axis]
        lo = max(0, lo) // jump * jump
        out.append((lo, min(size_hw[axis], hi + 1), jump))
    (r0, r1, jr), (c0, c1, jc) = out
    assert jr == jc, "the same stride along rows and columns"
    return (r0, r1), (c0, c1), jr


class SlicedTargets(nn.Module):
    """``scalar_fn`` of one default box, (N, C, H, W) → (N, T), on the needed layers only.

    Args:
        model: an ``model.ssd.SSDAF`` whose backbone runs ``stages`` then ``extras`` in
            sequence (``model.backbone.MobileNetV1Features``), eval mode.
        anchor: the fixed default box.
        targets: the columns, as :class:`inspector.audit.targets.AnchoredTargets` returns them.
    """

    def __init__(self, model: Any, anchor: int, targets: Sequence[AuditTarget]) -> None:
        super().__init__()
        bpl = list(model.anchor_generator.config.boxes_per_location())
        self.level, self.i, self.j, self.box = anchor_location(
            model.feature_shapes, bpl, int(anchor)
        )
        self.boxes = int(bpl[self.level])
        bb = model.backbone
        chain = [*bb.stages, *bb.extras]
        self.trunk = nn.ModuleList(chain[: self.level + 1])
        # Only the input window the box's 3x3 neighbourhood sees is run (exact: the crop
        # starts on the chain's stride, and everything the outputs read lies inside it).
        (self.r0, self.r1), (self.c0, self.c1), stride = input_window(
            _convs(self.trunk), (self.i, self.j), tuple(model.image_size)
        )
        self.i_crop, self.j_crop = self.i - self.r0 // stride, self.j - self.c0 // stride
        self.targets = list(targets)
        self.cls = model.cls_head.layers[self.level]
        self.fields = model.field_head.layers[self.level]
        self.k_fields = int(model.field_head.outputs_per_box)

    def _branch(self, layer: nn.Module, patch: Tensor, k: int) -> Tensor:
        parts = _head_branch(layer)
        assert parts is not None, "checked by sliced_targets"
        dw, norm, act, last = parts
        y = F.conv2d(patch, dw.weight, dw.bias, 1, 0, 1, dw.groups)  # (N, c, 1, 1)
        y = last(act(norm(y)))  # (N, a * k, 1, 1)
        return y.reshape(y.shape[0], self.boxes, k)[:, self.box, :]

    def forward(self, x: Tensor) -> Tensor:
        f = x[:, :, self.r0 : self.r1, self.c0 : self.c1]
        for m in self.trunk:
            f = m(f)
        i, j = self.i_crop, self.j_crop
        patch = F.pad(f, (1, 1, 1, 1))[:, :, i : i + 3, j : j + 3]
        need_score = any(t.field_index is None for t in self.targets)
        need_fields = any(t.field_index is not None for t in self.targets)
        logit = self._branch(self.cls, patch, 1)[:, 0] if need_score else None
        fields = self._branch(self.fields, patch, self.k_fields) if need_fields else None
        cols = [
            logit if t.field_index is None else fields[:, t.field_index]  # type: ignore[index]
            for t in self.targets
        ]
        return torch.stack(cols, dim=1)  # pyright: ignore[reportArgumentType]


def sliced_targets(model: Any, anchor: int, targets: Sequence[AuditTarget]) -> SlicedTargets | None:
    """:class:`SlicedTargets` for ``model``, or None when its structure is not SSD-AF's
    (backbone ``stages`` + ``extras`` in sequence, heads of depthwise 3x3 + pointwise 1x1)."""
    bb = getattr(model, "backbone", None)
    heads = [getattr(model, n, None) for n in ("cls_head", "field_head")]
    if bb is None or any(h is None for h in heads):
        return None
    if not (hasattr(bb, "stages") and hasattr(bb, "extras")):
        return None
    if type(bb).forward.__qualname__ != "MobileNetV1Features.forward":
        return None  # a backbone that does more than run its stages in sequence
    n_levels = len(bb.stages) + len(bb.extras)
    if len(model.feature_shapes) != n_levels:
        return None
    chain = [*bb.stages, *bb.extras]
    for c in _convs(chain):
        if not isinstance(c.padding, tuple) or c.padding_mode != "zeros":
            return None
    for h in heads:
        if h is None or len(h.layers) != n_levels:
            return None
        if any(_head_branch(layer) is None for layer in h.layers):
            return None
    return SlicedTargets(model, anchor, targets)

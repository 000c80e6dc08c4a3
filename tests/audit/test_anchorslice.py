"""The sliced targets (only the layers one default box reads, on its input window) compute the
same outputs and input gradients as the whole network."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from inspector.audit.anchorslice import anchor_location, sliced_targets
from inspector.audit.fastnet import audit_network, to_channels_last
from inspector.audit.targets import AnchoredTargets, resolve_targets, uvz_field_names


def _net(variant: str = "stereo3d") -> tuple[Any, Any]:
    from model.variants import ModelConfig, build

    torch.manual_seed(3)
    parts = build(ModelConfig(variant, image_size=(120, 160)))  # small: a quick test
    net = parts.model.eval()
    with torch.no_grad():  # running statistics away from (0, 1), so folding does something
        for m in net.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                assert m.running_mean is not None and m.running_var is not None
                m.running_mean.uniform_(-0.2, 0.2)
                m.running_var.uniform_(0.5, 2.0)
    return parts, audit_network(net)


def _anchors(net: Any) -> list[tuple[int, bool]]:
    """Every feature map's corners and centre: (anchor, check its gradient too)."""
    bpl = net.anchor_generator.config.boxes_per_location()
    out, start = [], 0
    for (h, w), a in zip(net.feature_shapes, bpl, strict=True):
        for i, j in sorted({(0, 0), (0, w - 1), (h - 1, 0), (h - 1, w - 1), (h // 2, w // 2)}):
            out.append((start + (i * w + j) * a + (i + j) % a, (i, j) == (h - 1, w - 1)))
        start += h * w * a
    return out


def test_anchor_location_follows_the_heads_order():
    shapes, bpl = [(3, 4), (2, 2)], [2, 3]
    assert anchor_location(shapes, bpl, 0) == (0, 0, 0, 0)
    assert anchor_location(shapes, bpl, 2 * (1 * 4 + 2) + 1) == (0, 1, 2, 1)
    assert anchor_location(shapes, bpl, 24 + 3 * 3 + 2) == (1, 1, 1, 2)


def test_sliced_outputs_and_gradients_equal_the_whole_network():
    parts, net = _net()
    targets = resolve_targets(
        "all", uvz_field_names(parts.field_coder.components), variant="stereo3d"
    )
    g = torch.Generator().manual_seed(0)
    x = to_channels_last(torch.rand(2, 2, *parts.config.image_size, generator=g))
    with torch.no_grad():
        out = net(x)
    levels = set()
    for a, with_grad in _anchors(net):
        fn = sliced_targets(net, a, targets)
        assert fn is not None
        levels.add(fn.level)
        whole = AnchoredTargets(net, a, targets)
        got_x = x.clone().requires_grad_(True)
        got = fn(got_x)
        np.testing.assert_allclose(got.detach(), whole.columns(out), rtol=1e-5, atol=1e-5)
        if with_grad:
            ref_x = x.clone().requires_grad_(True)
            (gr,) = torch.autograd.grad(whole(ref_x)[:, -1].sum(), ref_x)
            (gs,) = torch.autograd.grad(got[:, -1].sum(), got_x)
            assert float((gr - gs).abs().max()) <= 1e-4 * float(gr.abs().max()), a
    assert levels == set(range(len(net.feature_shapes)))
    # A box on the finest map reads a small window of the input, not the whole image.
    fine = sliced_targets(net, 0, targets)
    assert fine is not None and (fine.r1 - fine.r0) * (fine.c1 - fine.c0) < x[0, 0].numel() / 4


def test_a_network_of_another_structure_is_not_sliced():
    class Other(torch.nn.Module):
        def forward(self, x):
            return x

    assert sliced_targets(Other(), 0, []) is None

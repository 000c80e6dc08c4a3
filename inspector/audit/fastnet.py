"""The audited network in its fastest exact form: BatchNorm folded into the convolutions, NHWC.

In eval mode a ``Conv2d`` followed by ``BatchNorm2d`` is one affine convolution,
``W' = W · γ / √(σ² + ε)`` and ``b' = β − μ γ / √(σ² + ε)`` (+ the conv's own bias, scaled),
so folding changes no function (outputs agree to float32 round-off, ~1e-5 on the bundled
SSD-AF). The folded copy runs in PyTorch's channels-last layout, which oneDNN's CPU
convolutions prefer. Together they made a forward + 4 backward passes of a batch of 33
SSD-AF-Stereo3D inputs 4.6x faster on one thread (bench/audit.py, RESULTS.md): BatchNorm's
backward and the NCHW <-> NHWC reorders around every convolution were most of IG's time.

The caller's model is never modified: a deep copy is folded.
"""

from __future__ import annotations

import copy

import torch
from torch import nn

__all__ = ["audit_network", "to_channels_last"]


def _fold(conv: nn.Conv2d, bn: nn.BatchNorm2d) -> None:
    var, mean = bn.running_var, bn.running_mean
    assert var is not None and mean is not None, "BatchNorm2d without running statistics"
    s = bn.weight.detach() / torch.sqrt(var + bn.eps)
    w = conv.weight.detach() * s.view(-1, 1, 1, 1)
    b = bn.bias.detach() - mean * s
    if conv.bias is not None:
        b = b + conv.bias.detach() * s
    conv.weight = nn.Parameter(w, requires_grad=False)
    conv.bias = nn.Parameter(b, requires_grad=False)


def audit_network(model: nn.Module) -> nn.Module:
    """A frozen, eval-mode copy of ``model`` with every Conv2d → BatchNorm2d pair (adjacent in
    an ``nn.Sequential``) folded, in channels-last layout. Attributes such as ``anchors`` are
    kept."""
    m = copy.deepcopy(model).eval()
    for mod in m.modules():
        if not isinstance(mod, nn.Sequential):
            continue
        names = list(mod._modules)
        for a, b in zip(names, names[1:], strict=False):
            conv, bn = mod._modules[a], mod._modules[b]
            if isinstance(conv, nn.Conv2d) and isinstance(bn, nn.BatchNorm2d):
                _fold(conv, bn)
                mod._modules[b] = nn.Identity()
    for p in m.parameters():
        p.requires_grad_(False)
    # The stub lists no memory_format overload of Module.to; torch documents and accepts it.
    return m.to(memory_format=torch.channels_last)  # pyright: ignore[reportCallIssue]


def to_channels_last(x: torch.Tensor) -> torch.Tensor:
    """(N, C, H, W) in the layout :func:`audit_network`'s copy runs fastest on."""
    return x.contiguous(memory_format=torch.channels_last)

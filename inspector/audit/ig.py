"""Integrated gradients (Sundararajan et al. 2017) over an arbitrary torch module, batched.

IG attributes a scalar output f(x) to the input pixels:

    A_i = (x_i - x'_i) * ∫_0^1 ∂f(x' + α (x - x')) / ∂x_i dα

approximated by a quadrature over ``steps`` nodes α_s with weights w_s. Completeness says
Σ_i A_i = f(x) − f(x'); the quadrature error is what :class:`Completeness` reports.

Everything here works on *several scalar targets at once*: ``scalar_fn`` maps a batch of inputs
(N, C, H, W) to (N, T) target values. All ``steps`` interpolated inputs go through ONE forward
pass, and the T targets share that forward: their backward passes run either batched through
``torch.autograd.grad(..., is_grads_batched=True)`` (vmap over the backward) or one after the
other on the retained graph (``backward="loop"``), whichever the caller picks; ``"auto"`` uses
the loop, which measured faster on one CPU thread (bench/audit.py).

Nothing here knows about SSD-AF: :mod:`inspector.audit.targets` builds ``scalar_fn`` for a fixed
anchor.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch
from torch import Tensor

from .completeness import COMPLETENESS_ABS_TOL as COMPLETENESS_ABS_TOL
from .completeness import COMPLETENESS_REL_TOL as COMPLETENESS_REL_TOL
from .completeness import Completeness as Completeness

__all__ = [
    "COMPLETENESS_ABS_TOL",
    "COMPLETENESS_REL_TOL",
    "Completeness",
    "IGResult",
    "integrated_gradients",
    "make_baseline",
    "quadrature",
]

Method = Literal[
    "gausslegendre", "riemann_middle", "riemann_trapezoid", "riemann_left", "riemann_right"
]
#: ``blur`` is the audit's default: on SSD-AF a black reference drags the path through images
#: far darker than any training image, where completeness failed even at 256 steps
#: (selfcheck models, RESULTS.md), and it spreads attribution over every lit background pixel;
#: the blurred image keeps the lighting and removes small structure, so IG answers "which
#: structures (hand, controller, markers) drive the output".
BaselineKind = Literal["black", "blur", "noise"]


def quadrature(steps: int, method: Method = "gausslegendre") -> tuple[np.ndarray, np.ndarray]:
    """Nodes α in [0, 1] and weights (summing to 1) of a quadrature rule on [0, 1].

    Returns:
        (alphas, weights): each (steps,) float64.
    """
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    n = steps
    if method == "gausslegendre":
        x, w = np.polynomial.legendre.leggauss(n)
        return (x + 1.0) / 2.0, w / 2.0
    if method == "riemann_middle":
        return (np.arange(n) + 0.5) / n, np.full(n, 1.0 / n)
    if method == "riemann_left":
        return np.arange(n) / n, np.full(n, 1.0 / n)
    if method == "riemann_right":
        return np.arange(1, n + 1) / n, np.full(n, 1.0 / n)
    if method == "riemann_trapezoid":
        if n < 2:
            raise ValueError("riemann_trapezoid needs steps >= 2")
        w = np.full(n, 1.0 / (n - 1))
        w[0] = w[-1] = 0.5 / (n - 1)
        return np.linspace(0.0, 1.0, n), w
    raise ValueError(f"unknown quadrature method {method!r}")


def make_baseline(
    x: Tensor,
    kind: BaselineKind,
    *,
    blur_sigma_px: float = 8.0,
    noise_seed: int = 0,
) -> Tensor:
    """The IG reference input x' for ``x``.

    Args:
        x: (C, H, W) float input of the model (here images in [0, 1]).
        kind: ``black``: all zeros (no light). ``blur``: each channel blurred by a Gaussian of
            ``blur_sigma_px`` pixels (of ``x``), which keeps the brightness layout and removes
            small structure such as 2.5 px markers. ``noise``: independent uniform [0, 1] pixels
            drawn from a generator seeded with ``noise_seed`` (reproducible per frame).

    Returns:
        (C, H, W) tensor of x's dtype and device.
    """
    if x.ndim != 3:
        raise ValueError(f"x must be (C, H, W), got shape {tuple(x.shape)}")
    if kind == "black":
        return torch.zeros_like(x)
    if kind == "blur":
        radius = max(1, int(math.ceil(3.0 * blur_sigma_px)))
        t = torch.arange(-radius, radius + 1, dtype=torch.float64)
        k = torch.exp(-0.5 * (t / blur_sigma_px) ** 2)
        k = (k / k.sum()).to(x.dtype)
        c = x.shape[0]
        y = x[None]
        # Separable blur with edge replication, so the image border does not darken.
        y = torch.nn.functional.pad(y, (radius, radius, 0, 0), mode="replicate")
        y = torch.nn.functional.conv2d(y, k.view(1, 1, 1, -1).expand(c, 1, 1, -1), groups=c)
        y = torch.nn.functional.pad(y, (0, 0, radius, radius), mode="replicate")
        y = torch.nn.functional.conv2d(y, k.view(1, 1, -1, 1).expand(c, 1, -1, 1), groups=c)
        return y[0]
    if kind == "noise":
        g = torch.Generator().manual_seed(int(noise_seed))
        return torch.rand(x.shape, generator=g, dtype=torch.float32).to(x.dtype).to(x.device)
    raise ValueError(f"unknown baseline {kind!r} (expected black, blur or noise)")


@dataclass(frozen=True)
class IGResult:
    """Attributions of T targets for one input.

    Attributes:
        attributions: (T, C, H, W) float32, in units of the target per input element.
        completeness: one :class:`Completeness` per target.
    """

    attributions: Tensor
    completeness: tuple[Completeness, ...]


def _completeness(attr: Tensor, f_x: Tensor, f_b: Tensor, rel_tol: float, abs_tol: float):
    sums = attr.double().flatten(1).sum(1)
    out = []
    for t in range(attr.shape[0]):
        fx, fb, s = float(f_x[t]), float(f_b[t]), float(sums[t])
        out.append(
            Completeness(
                f_input=fx,
                f_baseline=fb,
                attribution_sum=s,
                delta=s - (fx - fb),
                tolerance=rel_tol * abs(fx - fb) + abs_tol,
            )
        )
    return tuple(out)


def integrated_gradients(
    scalar_fn: Callable[[Tensor], Tensor],
    x: Tensor,
    baseline: Tensor,
    *,
    steps: int = 32,
    method: Method = "gausslegendre",
    batch_size: int | None = None,
    backward: Literal["auto", "loop", "batched"] = "auto",
    f_endpoints: tuple[Tensor, Tensor] | None = None,
    rel_tol: float = COMPLETENESS_REL_TOL,
    abs_tol: float = COMPLETENESS_ABS_TOL,
) -> IGResult:
    """Integrated gradients of every column of ``scalar_fn`` with respect to ``x``.

    Args:
        scalar_fn: maps (N, C, H, W) inputs to (N, T) target values; must treat the N inputs
            independently (a module in eval mode).
        x: (C, H, W) input. baseline: (C, H, W) reference x'.
        steps: quadrature nodes. method: the quadrature rule (:func:`quadrature`).
        batch_size: interpolated inputs per forward pass; default all ``steps`` in one pass.
        backward: how the T targets' backward passes run over the one forward: ``loop`` (one
            ``autograd.grad`` per target on the retained graph), ``batched`` (vmap over the
            backward, ``is_grads_batched=True``), ``auto`` = loop.
        f_endpoints: (f(x), f(x')) as (T,) tensors if the caller already has them (saves a
            forward pass); else computed here in one no-grad forward of batch 2.
        rel_tol, abs_tol: the completeness tolerance (see :data:`COMPLETENESS_REL_TOL`).

    Returns:
        :class:`IGResult` with (T, C, H, W) float32 attributions.
    """
    if x.shape != baseline.shape or x.ndim != 3:
        raise ValueError(
            f"x and baseline must both be (C, H, W); got {tuple(x.shape)}, {tuple(baseline.shape)}"
        )
    alphas_np, weights_np = quadrature(steps, method)
    alphas = torch.as_tensor(alphas_np, dtype=x.dtype, device=x.device)
    weights = torch.as_tensor(weights_np, dtype=torch.float64)
    diff = (x - baseline).detach()
    if f_endpoints is None:
        with torch.no_grad():
            ends = scalar_fn(torch.stack([x, baseline]).detach())
        f_endpoints = (ends[0], ends[1])
    f_x, f_b = f_endpoints
    num_targets = int(f_x.shape[0])
    bs = steps if batch_size is None else max(1, int(batch_size))
    grad_sum = torch.zeros((num_targets, *x.shape), dtype=torch.float64, device=x.device)
    mode = "loop" if backward == "auto" else backward
    for start in range(0, steps, bs):
        a = alphas[start : start + bs]
        w = weights[start : start + bs].to(x.device)
        xs = (baseline[None] + a.view(-1, 1, 1, 1) * diff[None]).requires_grad_(True)
        y = scalar_fn(xs)
        if y.ndim != 2 or y.shape != (xs.shape[0], num_targets):
            raise ValueError(f"scalar_fn must return (N, {num_targets}), got {tuple(y.shape)}")
        if mode == "batched" and num_targets > 1:
            eye = torch.eye(num_targets, dtype=y.dtype, device=y.device)
            go = eye[:, None, :].expand(num_targets, y.shape[0], num_targets)
            (g,) = torch.autograd.grad(y, xs, grad_outputs=go, is_grads_batched=True)
            grad_sum += torch.einsum("tnchw,n->tchw", g.double(), w)
        else:
            for t in range(num_targets):
                (g,) = torch.autograd.grad(y[:, t].sum(), xs, retain_graph=t < num_targets - 1)
                grad_sum[t] += torch.einsum("nchw,n->chw", g.double(), w)
        del y, xs
    attr = (grad_sum * diff.double()[None]).float()
    return IGResult(attributions=attr, completeness=_completeness(attr, f_x, f_b, rel_tol, abs_tol))

"""Integrated gradients with adaptive steps: refine each target until completeness holds.

The integrand of IG on a ReLU network is only piecewise smooth, so no fixed step count suits
every frame and target: on the bundled SSD-AF-Stereo3D, 32 steps left the tip fields' sums off
by 0.6 px on some frames and by less than 0.1 px on others (bench/RESULTS.md). Here the path is
integrated with the composite trapezoid rule on ``steps`` intervals (``steps + 1`` gradient
evaluations, both ends included), and every target whose completeness fails is refined by
halving the intervals: the new nodes are the midpoints, so each refinement reuses every
gradient already computed (``2 · steps + 1`` evaluations in all after one refinement, not
``steps + 1 + 2 · steps``). Refinement stops when the target passes or when ``max_steps`` is
reached; the caller reports the targets that never passed.

Completeness holds when ``|Σ A − (f(x) − f(x'))| <= rel_tol · |f(x) − f(x')| + abs_tol``, with
``abs_tol`` per target in the target's own units (the caller converts a tolerance stated in
pixels, millimetres or logits; :mod:`inspector.audit.targets`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from .ig import Completeness

__all__ = ["AdaptiveIGResult", "adaptive_integrated_gradients"]


@dataclass(frozen=True)
class AdaptiveIGResult:
    """Attributions of T targets with the steps each needed.

    Attributes:
        attributions: (T, C, H, W) float32, in the target's units per input element.
        completeness: one per target, at its final steps.
        steps: (T,) intervals of each target's final trapezoid rule.
        evaluations: gradient evaluations made in all (inputs through forward + backward).
    """

    attributions: Tensor
    completeness: tuple[Completeness, ...]
    steps: tuple[int, ...]
    evaluations: int


def _grad_sums(
    scalar_fn: Callable[[Tensor], Tensor],
    baseline: Tensor,
    diff: Tensor,
    alphas: Tensor,
    weights: Tensor,
    targets: Sequence[int],
    num_targets: int,
    batch_size: int,
) -> Tensor:
    """Σ_k w_k ∂f_t/∂x at x' + α_k (x − x'), for the targets listed: (len, C, H, W) float64."""
    out = torch.zeros((len(targets), *diff.shape), dtype=torch.float64, device=diff.device)
    for start in range(0, len(alphas), batch_size):
        a = alphas[start : start + batch_size]
        w = weights[start : start + batch_size].to(torch.float64)
        xs = baseline[None] + a.view(-1, 1, 1, 1) * diff[None]
        xs = xs.contiguous(memory_format=torch.channels_last).requires_grad_(True)
        y = scalar_fn(xs)
        if y.ndim != 2 or y.shape != (xs.shape[0], num_targets):
            raise ValueError(f"scalar_fn must return (N, {num_targets}), got {tuple(y.shape)}")
        for j, t in enumerate(targets):
            (g,) = torch.autograd.grad(y[:, t].sum(), xs, retain_graph=j < len(targets) - 1)
            out[j] += torch.einsum("nchw,n->chw", g.double(), w)
        del y, xs
    return out


def adaptive_integrated_gradients(
    scalar_fn: Callable[[Tensor], Tensor],
    x: Tensor,
    baseline: Tensor,
    *,
    abs_tol: Sequence[float],
    rel_tol: float,
    steps: int = 32,
    max_steps: int = 256,
    batch_size: int | None = None,
    f_endpoints: tuple[Tensor, Tensor] | None = None,
) -> AdaptiveIGResult:
    """IG of every column of ``scalar_fn``, each refined until its completeness holds.

    Args:
        scalar_fn: maps (N, C, H, W) to (N, T), the N inputs independently (eval mode).
        x: (C, H, W) input. baseline: (C, H, W) reference x'.
        abs_tol: (T,) absolute completeness tolerance of each target, its own units.
        rel_tol: relative completeness tolerance (of |f(x) − f(x')|).
        steps: intervals of the first trapezoid rule (>= 1).
        max_steps: most intervals a target may be refined to (>= steps; refinements double).
        batch_size: inputs per forward pass (default ``steps + 1``).
        f_endpoints: (f(x), f(x')) as (T,) tensors, if the caller has them.

    Returns:
        :class:`AdaptiveIGResult`.
    """
    if x.shape != baseline.shape or x.ndim != 3:
        raise ValueError(
            f"x and baseline must both be (C, H, W); got {tuple(x.shape)}, {tuple(baseline.shape)}"
        )
    if steps < 1 or max_steps < steps:
        raise ValueError(f"need 1 <= steps <= max_steps, got {steps}, {max_steps}")
    diff = (x - baseline).detach()
    if f_endpoints is None:
        with torch.no_grad():
            ends = scalar_fn(torch.stack([x, baseline]).detach())
        f_endpoints = (ends[0], ends[1])
    f_x, f_b = (t.detach().double().cpu() for t in f_endpoints)
    num_t = int(f_x.shape[0])
    if len(abs_tol) != num_t:
        raise ValueError(f"{len(abs_tol)} tolerances for {num_t} targets")
    bs = (steps + 1) if batch_size is None else max(1, int(batch_size))
    dd = diff.double()[None]

    # Trapezoid on [0, 1] with n intervals: h (G_0 / 2 + G_1 + ... + G_{n-1} + G_n / 2).
    n = int(steps)
    nodes = torch.linspace(0.0, 1.0, n + 1, dtype=x.dtype, device=x.device)
    all_t = list(range(num_t))
    w0 = torch.ones(n + 1, dtype=torch.float64)
    w0[0] = w0[n] = 0.5
    sums = _grad_sums(scalar_fn, baseline, diff, nodes, w0, all_t, num_t, bs)  # Σ' G
    evaluations = n + 1
    n_t = [n] * num_t

    def check(t: int) -> Completeness:
        a_sum = float((sums[t] / n_t[t] * dd[0]).sum())
        fx, fb = float(f_x[t]), float(f_b[t])
        return Completeness(
            f_input=fx,
            f_baseline=fb,
            attribution_sum=a_sum,
            delta=a_sum - (fx - fb),
            tolerance=rel_tol * abs(fx - fb) + float(abs_tol[t]),
        )

    comp = [check(t) for t in all_t]
    while True:
        todo = [t for t in all_t if not comp[t].ok and 2 * n_t[t] <= max_steps]
        if not todo:
            break
        m = n_t[todo[0]]
        # Targets refined together share their step count (all start at ``steps``, double).
        group = [t for t in todo if n_t[t] == m]
        mids = (torch.arange(m, dtype=x.dtype, device=x.device) + 0.5) / m
        ones = torch.ones(m, dtype=torch.float64)
        new = _grad_sums(scalar_fn, baseline, diff, mids, ones, group, num_t, bs)
        evaluations += m
        for j, t in enumerate(group):
            sums[t] += new[j]
            n_t[t] = 2 * m
            comp[t] = check(t)
    attr = torch.stack([(sums[t] / n_t[t]) * dd[0] for t in all_t]).float()
    return AdaptiveIGResult(
        attributions=attr,
        completeness=tuple(comp),
        steps=tuple(n_t),
        evaluations=evaluations,
    )

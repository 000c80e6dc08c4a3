"""Integrated gradients with adaptive steps: refine each target where its path integral is off.

The integrand of IG on a ReLU6 network is only piecewise smooth (piecewise constant for the
piecewise-linear SSD-AF): its kinks sit anywhere on the path, so no fixed step count suits every
frame and target, and refining every interval alike (session 3's doubling) spends most new
gradients where the rule was already exact (92 % of held-out frames passed at up to 256 steps,
bench/RESULTS.md). Here the path is integrated with the composite trapezoid rule on a grid of
nodes α_0 = 0 < ... < α_n = 1, first ``steps`` equal intervals (``steps + 1`` gradient
evaluations), and refined where the error is:

- every evaluation gives, besides the gradient G_k, the target's value f(α_k) on the path (the
  forward pass made it anyway), so each interval's exact integral is known:
  ``∫ df/dα dα = f(α_{k+1}) − f(α_k)``; the trapezoid's estimate is
  ``h_k (g_k + g_{k+1}) / 2`` with ``g_k = G_k · (x − x')``; their difference e_k is that
  interval's share of the completeness error (``Σ_k e_k = Σ A − (f(x) − f(x'))`` exactly);
- while a target's completeness fails, the intervals with the largest |e_k| (the worst quarter
  of its intervals, at least one) are bisected; the new midpoints of every failing target go
  through one batched forward, each failing target's backward, and join its grid (every
  gradient already computed is reused: a node's weight is half its two intervals' widths).

Refinement stops when the target passes or when ``max_steps`` intervals are reached; the caller
reports the targets that never passed. The attribution is the trapezoid rule on the final grid,
``A = (x − x') ⊙ Σ_k w_k G_k``: the completeness check stays a check of the quadrature (the
attributions are never rescaled to make it hold).

Completeness holds when ``|Σ A − (f(x) − f(x'))| <= rel_tol · |f(x) − f(x')| + abs_tol``, with
``abs_tol`` per target in the target's own units (the caller converts a tolerance stated in
pixels, millimetres or logits; :mod:`inspector.audit.targets`).
"""

from __future__ import annotations

import bisect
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


@dataclass
class _Grid:
    """One target's nodes: α (sorted), G_k (C, H, W) float32, g_k = G_k · d, f(α_k)."""

    alpha: list[float]
    grad: list[Tensor]
    g: list[float]
    f: list[float]

    def insert(self, a: float, grad: Tensor, g: float, f: float) -> None:
        k = bisect.bisect(self.alpha, a)
        self.alpha.insert(k, a)
        self.grad.insert(k, grad)
        self.g.insert(k, g)
        self.f.insert(k, f)

    def interval_errors(self) -> list[float]:
        """e_k of each interval (module docstring)."""
        a, g, f = self.alpha, self.g, self.f
        return [
            (a[k + 1] - a[k]) * (g[k] + g[k + 1]) / 2.0 - (f[k + 1] - f[k])
            for k in range(len(a) - 1)
        ]

    def weights(self) -> Tensor:
        """(n + 1,) float64 trapezoid weights of the nodes."""
        a = torch.tensor(self.alpha, dtype=torch.float64)
        h = a[1:] - a[:-1]
        w = torch.zeros_like(a)
        w[:-1] += h / 2
        w[1:] += h / 2
        return w


def _evaluate(
    scalar_fn: Callable[[Tensor], Tensor],
    baseline: Tensor,
    diff: Tensor,
    alphas: Sequence[float],
    targets: Sequence[int],
    num_targets: int,
    batch_size: int,
) -> list[tuple[list[Tensor], Tensor, Tensor]]:
    """Per batch of nodes: (per target listed, the (n, C, H, W) gradients; (n, len) g = G · d
    float64; (n, T) f float64), every target's backward over the one forward."""
    out = []
    a_all = torch.tensor(list(alphas), dtype=diff.dtype, device=diff.device)
    d_cl = diff[None].contiguous(memory_format=torch.channels_last)  # the gradients' layout
    for start in range(0, len(a_all), batch_size):
        a = a_all[start : start + batch_size]
        xs = baseline[None] + a.view(-1, 1, 1, 1) * diff[None]
        xs = xs.contiguous(memory_format=torch.channels_last).requires_grad_(True)
        y = scalar_fn(xs)
        if y.ndim != 2 or y.shape != (xs.shape[0], num_targets):
            raise ValueError(f"scalar_fn must return (N, {num_targets}), got {tuple(y.shape)}")
        grads, dots = [], []
        for j, t in enumerate(targets):
            (g,) = torch.autograd.grad(y[:, t].sum(), xs, retain_graph=j < len(targets) - 1)
            grads.append(g)
            dots.append((g * d_cl).sum(dim=(1, 2, 3)).double())
        out.append((grads, torch.stack(dots, dim=1), y.detach().double()))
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
        max_steps: most intervals a target may be refined to (>= steps).
        batch_size: inputs per forward pass (default ``steps + 1``).
        f_endpoints: (f(x), f(x')) as (T,) tensors, if the caller has them (the completeness
            is stated against them; else one no-grad forward of batch 2 makes them).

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
    all_t = list(range(num_t))
    grids = [_Grid([], [], [], []) for _ in all_t]

    def run(alphas: list[float], targets: list[int]) -> None:
        k = 0
        for grads, dots, fs in _evaluate(scalar_fn, baseline, diff, alphas, targets, num_t, bs):
            for i in range(dots.shape[0]):
                for j, t in enumerate(targets):
                    grids[t].insert(alphas[k], grads[j][i], float(dots[i, j]), float(fs[i, t]))
                k += 1

    run([i / steps for i in range(steps + 1)], all_t)
    evaluations = steps + 1

    def attribution(t: int) -> Tensor:
        w = grids[t].weights().to(diff.dtype)
        return torch.tensordot(w, torch.stack(grids[t].grad), dims=1) * diff

    def check(t: int, attr: Tensor) -> Completeness:
        a_sum = float(attr.double().sum())
        fx, fb = float(f_x[t]), float(f_b[t])
        return Completeness(
            f_input=fx,
            f_baseline=fb,
            attribution_sum=a_sum,
            delta=a_sum - (fx - fb),
            tolerance=rel_tol * abs(fx - fb) + float(abs_tol[t]),
        )

    attrs = [attribution(t) for t in all_t]
    comp = [check(t, attrs[t]) for t in all_t]
    while True:
        todo = [t for t in all_t if not comp[t].ok and len(grids[t].alpha) - 1 < max_steps]
        if not todo:
            break
        # The failing targets share their grid (all start alike and are refined together);
        # their worst intervals are taken in turn, a quarter of the intervals in all.
        a = grids[todo[0]].alpha
        n = len(a) - 1
        take = min(max(1, n // 4), max_steps - n)
        ranked = []
        for t in todo:
            e = grids[t].interval_errors()
            ranked.append(sorted(range(n), key=lambda k, e=e: -abs(e[k])))
        chosen: list[int] = []
        for k in (k for rank in zip(*ranked, strict=True) for k in rank):
            if len(chosen) == take:
                break
            if k not in chosen:
                chosen.append(k)
        alphas = sorted((a[k] + a[k + 1]) / 2.0 for k in chosen)
        run(alphas, todo)
        evaluations += len(alphas)
        for t in todo:
            attrs[t] = attribution(t)
            comp[t] = check(t, attrs[t])
    return AdaptiveIGResult(
        attributions=torch.stack(attrs).float().contiguous(),
        completeness=tuple(comp),
        steps=tuple(len(g.alpha) - 1 for g in grids),
        evaluations=evaluations,
    )

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from inspector.audit.ig import (
    COMPLETENESS_REL_TOL,
    integrated_gradients,
    make_baseline,
    quadrature,
)


class TinyConvNet(nn.Module):
    """A stand-in with the shape of a detector head: (N, 2, H, W) -> (N, 3) scalars."""

    def __init__(self) -> None:
        super().__init__()
        torch.manual_seed(0)
        self.body = nn.Sequential(
            nn.Conv2d(2, 8, 3, padding=1), nn.Softplus(), nn.Conv2d(8, 8, 3, stride=2, padding=1)
        )
        self.head = nn.Linear(8, 3)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(torch.tanh(self.body(x)).mean((2, 3)))


@pytest.mark.parametrize("method", ["gausslegendre", "riemann_middle", "riemann_trapezoid"])
def test_quadrature_integrates_polynomials(method):
    a, w = quadrature(16, method)
    assert w.sum() == pytest.approx(1.0)
    assert (a * w).sum() == pytest.approx(0.5)
    assert (a**2 * w).sum() == pytest.approx(1 / 3, rel=3e-3)


def test_linear_model_attributions_are_exact():
    # f(x) = <c, x>: IG gives exactly c * (x - x').
    torch.manual_seed(1)
    c = torch.randn(1, 6, 5)
    x, b = torch.rand(1, 6, 5), torch.rand(1, 6, 5)
    res = integrated_gradients(lambda z: (z * c).flatten(1).sum(1, keepdim=True), x, b, steps=4)
    torch.testing.assert_close(res.attributions[0], (c * (x - b)), rtol=1e-5, atol=1e-6)
    assert res.completeness[0].ok and abs(res.completeness[0].delta) < 1e-5


@pytest.mark.parametrize("backward", ["loop", "batched"])
def test_completeness_smooth_net_within_tolerance(backward):
    net = TinyConvNet().eval()
    torch.manual_seed(2)
    x = torch.rand(2, 24, 32)
    res = integrated_gradients(net, x, make_baseline(x, "black"), steps=32, backward=backward)
    assert res.attributions.shape == (3, 2, 24, 32)
    for c in res.completeness:
        assert c.ok, c
        assert c.relative_error < COMPLETENESS_REL_TOL
    # Chunked batches give the same answer as one batch.
    res2 = integrated_gradients(net, x, make_baseline(x, "black"), steps=32, batch_size=7)
    torch.testing.assert_close(res.attributions, res2.attributions, rtol=1e-4, atol=1e-6)


def test_matches_captum():
    from captum.attr import IntegratedGradients

    net = TinyConvNet().eval()
    torch.manual_seed(3)
    x = torch.rand(2, 24, 32)
    b = make_baseline(x, "blur", blur_sigma_px=3.0)
    ours = integrated_gradients(net, x, b, steps=32).attributions
    ig = IntegratedGradients(net)
    for t in range(3):
        ref = ig.attribute(x[None], b[None], target=t, n_steps=32, method="gausslegendre")[0]
        torch.testing.assert_close(ours[t], ref.float(), rtol=1e-4, atol=1e-6)


def test_baselines():
    x = torch.rand(2, 20, 30)
    assert torch.count_nonzero(make_baseline(x, "black")) == 0
    blur = make_baseline(x, "blur", blur_sigma_px=2.0)
    assert blur.shape == x.shape and blur.std() < x.std()
    const = torch.full((1, 20, 30), 0.7)
    torch.testing.assert_close(make_baseline(const, "blur"), const)  # no border darkening
    n1, n2 = make_baseline(x, "noise", noise_seed=5), make_baseline(x, "noise", noise_seed=5)
    torch.testing.assert_close(n1, n2)
    assert 0 <= float(n1.min()) and float(n1.max()) <= 1
    with pytest.raises(ValueError, match="unknown baseline"):
        make_baseline(x, "white")  # type: ignore[arg-type]


def test_bad_shapes():
    with pytest.raises(ValueError, match="C, H, W"):
        integrated_gradients(
            lambda z: z.sum((1, 2, 3))[:, None], torch.zeros(3, 4), torch.zeros(3, 4)
        )
    assert np.isfinite(quadrature(1)[0]).all()


def test_adaptive_trapezoid_refines_only_what_fails():
    from inspector.audit.adaptive import adaptive_integrated_gradients

    net = TinyConvNet().eval()
    x = torch.rand(2, 8, 8, generator=torch.Generator().manual_seed(1))
    b = make_baseline(x, "black")
    # Target 0 with a loose floor passes at once; targets 1, 2 with a tiny one are refined.
    res = adaptive_integrated_gradients(
        net, x, b, abs_tol=[1.0, 1e-9, 1e-9], rel_tol=0.0, steps=4, max_steps=64
    )
    assert res.steps[0] == 4 and min(res.steps[1:]) > 4
    for c, n in zip(res.completeness[1:], res.steps[1:], strict=True):
        assert c.ok or n == 64  # refined until it holds, or up to the cap
    # Nested nodes: every gradient computed once (4 + 1, then 4, 8, ... new midpoints).
    assert res.evaluations == max(res.steps) + 1
    # The refined attributions agree with a fine fixed-step reference.
    ref = integrated_gradients(net, x, b, steps=256, method="riemann_trapezoid")
    for t in (1, 2):
        s = float(res.attributions[t].double().sum())
        assert s == pytest.approx(float(ref.attributions[t].double().sum()), rel=1e-3, abs=1e-5)
    # Completeness is stated against f(x) - f(x'), as for the fixed rule.
    with torch.no_grad():
        fx, fb = net(x[None])[0], net(b[None])[0]
    for t, c in enumerate(res.completeness):
        assert c.f_input == pytest.approx(float(fx[t]), abs=1e-6)
        assert c.f_baseline == pytest.approx(float(fb[t]), abs=1e-6)


def test_adaptive_stops_at_the_cap_and_says_so():
    from inspector.audit.adaptive import adaptive_integrated_gradients

    net = TinyConvNet().eval()
    x = torch.rand(2, 8, 8, generator=torch.Generator().manual_seed(2))
    res = adaptive_integrated_gradients(
        net, x, make_baseline(x, "black"), abs_tol=[0.0] * 3, rel_tol=0.0, steps=2, max_steps=8
    )
    assert max(res.steps) == 8 and not all(c.ok for c in res.completeness)


def test_adaptive_refines_where_the_path_integral_is_off():
    """A kink at α = 0.37 on the path: only the intervals around it are bisected, so completeness
    to 1e-4 takes a few dozen gradients where halving every interval would take thousands."""
    from inspector.audit.adaptive import adaptive_integrated_gradients

    x = torch.rand(1, 4, 4, generator=torch.Generator().manual_seed(3)) + 0.5
    total = float(x.sum())

    def fn(z: torch.Tensor) -> torch.Tensor:
        s = z.sum((1, 2, 3))
        return torch.relu(s - 0.37 * total)[:, None]

    res = adaptive_integrated_gradients(
        fn, x, torch.zeros_like(x), abs_tol=[1e-4 * total], rel_tol=0.0, steps=4, max_steps=256
    )
    c = res.completeness[0]
    assert c.ok and c.f_input == pytest.approx(0.63 * total, rel=1e-5)
    assert res.evaluations <= 40 and res.steps[0] == res.evaluations - 1
    # The attribution of this function is uniform over the pixels (each pixel's share of Σ x).
    a = res.attributions[0]
    np.testing.assert_allclose(a.numpy(), (x * 0.63).numpy(), rtol=2e-3)

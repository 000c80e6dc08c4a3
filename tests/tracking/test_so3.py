"""The filter's fast rotation helpers agree with inspector.geometry's (scipy-based) ones."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from inspector.geometry.transforms import R_from_rotvec, rotvec_from_R, skew
from inspector.tracking.so3 import exp_so3, exp_so3_batch, hat, log_so3, orthonormalize

vectors = st.lists(st.floats(-3.0, 3.0, allow_nan=False), min_size=3, max_size=3).map(np.array)


@settings(max_examples=200, deadline=None)
@given(vectors)
def test_exp_and_log_match_geometry(w: np.ndarray) -> None:
    R = exp_so3(w)
    np.testing.assert_allclose(R, R_from_rotvec(w), atol=1e-12)
    np.testing.assert_allclose(exp_so3_batch(w[None])[0], R, atol=1e-12)
    np.testing.assert_allclose(hat(w), skew(w), atol=0)
    if np.linalg.norm(w) < np.pi - 1e-2:
        np.testing.assert_allclose(log_so3(R), w, atol=1e-9)
    np.testing.assert_allclose(log_so3(R), rotvec_from_R(R), atol=1e-8)


def test_log_near_pi_and_tiny_angles() -> None:
    w = np.array([0.0, np.pi - 1e-5, 0.0])
    np.testing.assert_allclose(np.abs(log_so3(exp_so3(w))), np.abs(w), atol=1e-6)
    tiny = np.array([1e-9, -2e-9, 3e-9])
    np.testing.assert_allclose(log_so3(exp_so3(tiny)), tiny, atol=1e-15)


def test_orthonormalize_repairs_rounding() -> None:
    R = exp_so3(np.array([0.3, -0.2, 0.9])) + 1e-7 * np.random.default_rng(0).normal(size=(3, 3))
    Q = orthonormalize(R)
    assert np.abs(Q.T @ Q - np.eye(3)).max() < 1e-12
    assert np.abs(Q - R).max() < 1e-6

"""It must be able to tell: a model that reads the markers and one that does not (the bundled
SSD-AF-Stereo3D) get opposite verdicts from the counterfactual test; the old marker share is
kept against the bundled model. Both slow tests share the cheater and the bundled model."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch

from inspector.audit.selfcheck import (
    MARKER_OFFSETS_PX,
    _audit_frames,
    audit_reference,
    counterfactual_verdict,
    make_frames,
    train_model,
)
from inspector.audit.verdict import DRIVE, NO_EVIDENCE

BUNDLED = Path(__file__).resolve().parents[2] / "model" / "weights" / "ssdaf-stereo3d.pt"


def test_frames_put_markers_at_the_fixed_offset():
    imgs, tips, marks = make_frames(3, "cheat", seed=1, decoy=True)
    assert imgs.shape == (3, 1, 96, 128) and 0 <= imgs.min() and imgs.max() <= 1
    np.testing.assert_allclose(
        marks - tips[:, None], np.broadcast_to(MARKER_OFFSETS_PX, marks.shape)
    )
    for img, m in zip(imgs, marks, strict=True):
        for u, v in m:  # a bright blob at each marker
            assert img[0, int(round(v)), int(round(u))] > 0.8
    _, tips_h, marks_h = make_frames(50, "honest", seed=2)
    off = (marks_h - tips_h[:, None]).reshape(-1, 2)
    assert off.std(axis=0).min() > 10  # honest frames: markers unrelated to the tip


@dataclass(frozen=True)
class _Cheat:
    parts: object
    imgs: np.ndarray
    tips: np.ndarray
    marks: np.ndarray
    shares: np.ndarray


@pytest.fixture(scope="module")
def cheater() -> _Cheat:
    """The cheater of ``run_self_check`` (same seed, steps, test frames and IG settings)."""
    prev = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        parts = train_model("cheat", steps=120, batch=16, seed=0)
        imgs, tips, marks = make_frames(8, "test", seed=999)
        shares, uv = _audit_frames(parts, imgs, marks, steps=16, dilate_px=2.0)
    finally:
        torch.set_num_threads(prev)
    assert np.median(np.linalg.norm(uv - tips, axis=1)) < 10.0  # it learned the (cheat) task
    return _Cheat(parts, imgs, tips, marks, shares)


@pytest.fixture(scope="module")
def bundled():
    """The bundled SSD-AF-Stereo3D's parts (loaded once for the module), model in eval mode."""
    assert BUNDLED.is_file(), f"the bundled checkpoint is committed: {BUNDLED} is missing"
    from model.checkpoint import load_parts

    parts, _ = load_parts(BUNDLED)
    parts.model.eval()
    return parts


@pytest.mark.slow
def test_cheater_share_clearly_above_the_bundled_model(cheater: _Cheat, bundled):
    ref, uv = audit_reference(bundled, cheater.imgs, cheater.marks, steps=16, dilate_px=2.0)
    # The bundled model finds the hand on these frames: its low share is not from looking away.
    assert np.median(np.linalg.norm(uv - cheater.tips, axis=1)) < 10.0
    # Measured (bench/RESULTS.md): cheater median 13.97, bundled Stereo3D 2.04 (session-2 bundle).
    assert np.median(cheater.shares) > 3.0 * max(np.median(ref), 1.0), (cheater.shares, ref)
    assert (cheater.shares > ref).mean() >= 0.75, (cheater.shares, ref)


@pytest.mark.slow
def test_cheater_and_the_bundled_model_get_opposite_verdicts(cheater: _Cheat, bundled):
    """The counterfactual test on the self-check's frames (hand at the tip, markers at the fixed
    offset): painting the markers out against painting as much of the hand out. The honest
    model is the bundled SSD-AF-Stereo3D, reading the frames at its own input (as
    ``audit_reference`` does). Measured (bench/RESULTS.md, 2026-12-18): cheater tip uv 20.7 px
    against a null of 1.8 px, median z +21, combined p 2e-4; bundled 0.06 against 0.71 px,
    median z -1.4, combined p 1.0 (the small honest model trained here before: 1.3 against
    1.2 px, z 0.0, p 0.67)."""
    masks: list[np.ndarray] = []
    imgs, tips, marks = make_frames(8, "test", seed=999, masks=masks)
    v_cheat, _ = counterfactual_verdict(cheater.parts, imgs, tips, marks, masks)
    v_honest, _ = counterfactual_verdict(bundled, imgs, tips, marks, masks)
    assert v_cheat.verdict == DRIVE, v_cheat.lines()
    assert v_honest.verdict == NO_EVIDENCE, v_honest.lines()
    c, h = v_cheat.components["tip_uv_px"], v_honest.components["tip_uv_px"]
    # Wide margins: the threshold is a median z of 2; the cheater sits ~10x above it, the
    # honest model at or below 0; the cheater moves 10x further than the hand does.
    assert c.median_z > 8 and h.median_z < 1.0, (c, h)
    assert c.median_effect > 4 * c.median_null and h.median_effect < 2 * h.median_null
    assert c.combined_p < 1e-3 and h.combined_p > 0.05

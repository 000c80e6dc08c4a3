from __future__ import annotations

import numpy as np
import pytest
import torch

from inspector.errors import ModelError
from model.checkpoint import load_checkpoint, load_parts
from model.inference import run_frames
from model.train import TrainConfig, evaluate_loss, train
from model.variants import build

from .conftest import tiny_config, tiny_frames


def _tip_error(parts, frames):
    dets = run_frames(parts, frames, batch_size=32)
    pos = np.flatnonzero(frames.has_box[:, 0])
    return float(
        np.mean(
            [
                np.linalg.norm(dets[i].fields["tip_uv0"][0].numpy() - frames.tip_uv[i, 0])
                for i in pos
            ]
        )
    )


@pytest.mark.slow
def test_training_lowers_the_loss_and_moves_the_tip_toward_the_truth(tmp_path):
    frames = tiny_frames(16, seed=1)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(3)  # the same initial weights on every run and machine
        parts = build(tiny_config("3d"))
    before_loss = evaluate_loss(parts, frames)["loss"]
    before_tip = _tip_error(parts, frames)
    cfg = TrainConfig(
        steps=200,
        batch_size=8,
        lr=3e-3,
        checkpoint_every=200,
        log_every=20,
        augment=False,
        both_cameras=False,
    )
    scalars = []
    result = train(
        parts,
        frames,
        tmp_path / "run",
        config=cfg,
        progress=False,
        on_scalars=lambda step, s: scalars.append((step, s)),
    )
    after_loss = evaluate_loss(parts, frames)["loss"]
    after_tip = _tip_error(parts, frames)
    assert result.step == 200
    assert after_loss < 0.5 * before_loss
    assert after_tip < 0.5 * before_tip
    assert [s for s, _ in scalars][:2] == [20, 40] and "loss" in scalars[0][1]
    assert (tmp_path / "run" / "last.pt").exists()
    reloaded, _ = load_parts(tmp_path / "run" / "last.pt", expected_variant="3d")
    assert abs(_tip_error(reloaded, frames) - after_tip) < 1e-4


def test_training_resumes_where_it_stopped(tmp_path):
    frames = tiny_frames(8, seed=2)
    cfg = TrainConfig(steps=6, batch_size=4, checkpoint_every=3, log_every=1, both_cameras=False)
    out = tmp_path / "run"
    # An interrupted run: stopped after its first checkpoint.
    torch.manual_seed(0)
    first = train(build(tiny_config("2d")), frames, out, config=cfg, progress=False, max_wall_s=0.0)
    assert first.step == 1
    second = train(build(tiny_config("2d")), frames, out, config=cfg, progress=False)
    assert second.step == 6
    state = load_checkpoint(out / "last.pt")["train_state"]
    assert state["step"] == 6
    assert [h["step"] for h in state["history"] if "loss" in h] == [1, 2, 3, 4, 5, 6]
    # Same steps in one go give the same weights: resuming restores optimiser and RNG states.
    torch.manual_seed(0)
    straight = build(tiny_config("2d"))
    train(straight, frames, tmp_path / "straight", config=cfg, progress=False)
    a = load_checkpoint(out / "last.pt")["state_dict"]
    b = straight.model.state_dict()
    for k in b:
        np.testing.assert_allclose(a[k].numpy(), b[k].numpy(), rtol=1e-4, atol=1e-5)


def test_resuming_a_run_of_another_variant_is_refused(tmp_path):
    frames = tiny_frames(6)
    cfg = TrainConfig(steps=1, batch_size=2, both_cameras=False)
    train(build(tiny_config("2d")), frames, tmp_path, config=cfg, progress=False)
    with pytest.raises(ModelError, match="holds variant '2d', not '3d'"):
        train(build(tiny_config("3d")), frames, tmp_path, config=cfg, progress=False)


def test_no_frames_is_a_clear_error(tmp_path):
    frames = tiny_frames(4).subset(np.zeros(4, bool))
    with pytest.raises(ModelError, match="no training frames"):
        train(build(tiny_config("2d")), frames, tmp_path, progress=False)

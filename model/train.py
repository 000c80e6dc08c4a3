"""Training: Adam, photometric augmentation, checkpoints, resume, scalar callbacks.

The loop is a plain function of its collaborators (the built variant, the frames, an optional
``on_scalars`` callback). It never logs to a viewer itself: ``inspector train --rerun`` passes a
callback from ``inspector.views.train_rerun``.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from inspector.errors import ModelError

from .checkpoint import load_checkpoint, save_checkpoint
from .frames import FrameSet, augment_photometric
from .variants import SSDAFParts

__all__ = ["TrainConfig", "TrainResult", "evaluate_loss", "train"]

log = logging.getLogger(__name__)

ScalarCallback = Callable[[int, dict[str, float]], None]


@dataclass(frozen=True)
class TrainConfig:
    """Settings of a training run (stored in its checkpoints).

    Attributes:
        steps: optimiser steps in total (a resumed run continues up to it).
        batch_size: frames per step.
        lr: Adam's learning rate; cosine-decayed to ``lr * final_lr_fraction``.
        weight_decay: L2 on the weights (Adam's ``weight_decay``).
        augment: random contrast and brightness.
        both_cameras: mono variants also train on cam1's images (with cam1's labels).
        negatives_fraction: cap on the share of frames without a GT box in a batch (None: as
            they come).
        checkpoint_every: steps between checkpoints (``last.pt``; ``step_NNNNNN.pt`` too).
        log_every: steps between logged scalars.
        seed: seeds the sampling and the augmentation.
    """

    steps: int = 20000
    batch_size: int = 16
    lr: float = 2e-3
    final_lr_fraction: float = 0.05
    weight_decay: float = 0.0
    augment: bool = True
    both_cameras: bool = True
    negatives_fraction: float | None = 0.25
    checkpoint_every: int = 250
    log_every: int = 10
    seed: int = 0


@dataclass
class TrainResult:
    """What ``train`` did.

    Attributes:
        step: the last step done.
        history: logged scalars, one dict per log point ({"step", "loss", ...}).
        images_per_s: throughput over this run's steps.
        data_share: share of the step time spent preparing batches (0-1).
        wall_s: seconds of this run.
    """

    step: int
    history: list[dict[str, float]]
    images_per_s: float
    data_share: float
    wall_s: float


def _lr_at(cfg: TrainConfig, step: int) -> float:
    warm = min(1.0, (step + 1) / 100)
    t = min(1.0, step / max(1, cfg.steps))
    cos = cfg.final_lr_fraction + (1 - cfg.final_lr_fraction) * 0.5 * (1 + math.cos(math.pi * t))
    return cfg.lr * warm * cos


def _sampler(frames: FrameSet, cfg: TrainConfig, stereo: bool, rng: np.random.Generator):
    """Yields (idx, cams) batches forever, balancing negatives as configured."""
    n = len(frames)
    cams_avail = [0] if stereo or not cfg.both_cameras else [0, 1]
    pool = [(i, c) for i in range(n) for c in cams_avail]
    pos = np.array([p for p in pool if frames.has_box[p[0], p[1]]], dtype=np.int64).reshape(-1, 2)
    neg = np.array([p for p in pool if not frames.has_box[p[0], p[1]]], dtype=np.int64).reshape(
        -1, 2
    )
    while True:
        if cfg.negatives_fraction is None or len(pos) == 0 or len(neg) == 0:
            allp = np.array(pool, dtype=np.int64)
            pick = allp[rng.integers(0, len(allp), cfg.batch_size)]
        else:
            natural = len(neg) / (len(neg) + len(pos))
            share = min(natural, cfg.negatives_fraction)
            k = int(rng.binomial(cfg.batch_size, share))
            pick = np.concatenate(
                [
                    pos[rng.integers(0, len(pos), cfg.batch_size - k)],
                    neg[rng.integers(0, len(neg), k)],
                ]
            )
        yield pick[:, 0], pick[:, 1]


@torch.no_grad()
def evaluate_loss(parts: SSDAFParts, frames: FrameSet, *, batch_size: int = 32) -> dict[str, float]:
    """Mean losses over ``frames`` (cam0 / stereo input), model in eval mode."""
    model = parts.model
    was_training = model.training
    model.eval()
    sums = {"loss": 0.0, "bbox": 0.0, "cls": 0.0, "fields": 0.0}
    count = 0
    for start in range(0, len(frames), batch_size):
        idx = np.arange(start, min(len(frames), start + batch_size))
        x, targets = frames.batch(idx, stereo=parts.stereo)
        out = parts.loss(model(x), targets, model.anchors)
        for k, v in zip(sums, (out.total, out.bbox, out.cls, out.fields), strict=True):
            sums[k] += float(v) * len(idx)
        count += len(idx)
    model.train(was_training)
    return {k: v / max(1, count) for k, v in sums.items()}


def train(
    parts: SSDAFParts,
    frames: FrameSet,
    out_dir: str | Path,
    *,
    config: TrainConfig | None = None,
    val_frames: FrameSet | None = None,
    resume: bool = True,
    on_scalars: ScalarCallback | None = None,
    progress: bool = True,
    extra: dict[str, Any] | None = None,
    max_wall_s: float | None = None,
) -> TrainResult:
    """Trains ``parts.model`` on ``frames``, checkpointing to ``out_dir``.

    Args:
        parts: the built variant (its model is trained in place).
        frames: training frames.
        out_dir: run folder; ``last.pt`` (resumable), ``step_NNNNNN.pt``, ``best.pt`` (lowest
            validation loss, when ``val_frames`` is given).
        config: settings (default ``TrainConfig()``); a resumed run keeps its stored settings
            except ``steps``.
        val_frames: frames for the validation loss at each checkpoint.
        resume: continue from ``out_dir/last.pt`` when it exists.
        on_scalars: called with (step, {"loss", "bbox", "cls", "fields", "lr", ...}).
        progress: show progress on stderr (`inspector.progress.Progress`).
        extra: stored in checkpoints (data description, held-out users...).
        max_wall_s: stop (after a checkpoint) when this much time has passed.

    Raises:
        ModelError: no frames, or ``last.pt`` is of another variant.
    """
    cfg = config or TrainConfig()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if len(frames) == 0:
        raise ModelError("no training frames (every frame excluded or unlabelled?)", path=out)
    model = parts.model
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    rng = np.random.default_rng(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)
    step = 0
    history: list[dict[str, float]] = []
    best_val = math.inf
    last = out / "last.pt"
    if resume and last.exists():
        payload = load_checkpoint(last)
        if payload["variant"] != parts.config.variant:
            raise ModelError(
                f"run folder holds variant {payload['variant']!r}, not {parts.config.variant!r}",
                path=last,
            )
        model.load_state_dict(payload["state_dict"])
        ts = payload.get("train_state", {})
        opt.load_state_dict(ts["optimizer"])
        step = int(ts["step"])
        history = list(ts.get("history", []))
        best_val = float(ts.get("best_val", math.inf))
        rng.bit_generator.state = ts["numpy_rng"]
        gen.set_state(ts["torch_rng"])
        log.info("resumed %s at step %d", last, step)
    batches = _sampler(frames, cfg, parts.stereo, rng)
    # channels_last: depthwise convolutions run ~1.6x faster on CPU in NHWC (measured).
    # The stub lists no memory_format overload of Module.to; torch documents and accepts it.
    model.to(memory_format=torch.channels_last)  # pyright: ignore[reportCallIssue]
    model.train()

    def state() -> dict[str, Any]:
        return {
            "optimizer": opt.state_dict(),
            "step": step,
            "history": history,
            "best_val": best_val,
            "numpy_rng": rng.bit_generator.state,
            "torch_rng": gen.get_state(),
            "train_config": asdict(cfg),
        }

    from inspector.progress import Progress

    # A bar on a terminal, plain lines every 10 s / 10 % in a log (with the latest loss).
    bar = Progress(
        cfg.steps, desc=f"train {parts.title}", unit="step", enabled=progress, initial=step
    )
    t_start = time.perf_counter()
    data_s = 0.0
    steps_done = 0
    run = {"loss": 0.0, "bbox": 0.0, "cls": 0.0, "fields": 0.0, "n": 0}
    while step < cfg.steps:
        t0 = time.perf_counter()
        idx, cams = next(batches)
        x, targets = frames.batch(idx, stereo=parts.stereo, cams=cams)
        if cfg.augment:
            x = augment_photometric(x, gen)
        x = x.contiguous(memory_format=torch.channels_last)
        t1 = time.perf_counter()
        data_s += t1 - t0
        for g in opt.param_groups:
            g["lr"] = _lr_at(cfg, step)
        lo = parts.loss(model(x), targets, model.anchors)
        opt.zero_grad(set_to_none=True)
        lo.total.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
        opt.step()
        step += 1
        steps_done += 1
        for k, v in zip(("loss", "bbox", "cls", "fields"), lo[:4], strict=True):
            run[k] += float(v.detach())
        run["n"] += 1
        bar.update(1, note=f"loss {float(lo.total.detach()):.3f}")
        if step % cfg.log_every == 0 or step == cfg.steps:
            n = max(1, run["n"])
            scalars = {k: run[k] / n for k in ("loss", "bbox", "cls", "fields")}
            scalars["lr"] = opt.param_groups[0]["lr"]
            history.append({"step": step, **scalars})
            if on_scalars is not None:
                on_scalars(step, scalars)
            run = {"loss": 0.0, "bbox": 0.0, "cls": 0.0, "fields": 0.0, "n": 0}
        out_of_time = max_wall_s is not None and time.perf_counter() - t_start > max_wall_s
        if step % cfg.checkpoint_every == 0 or step == cfg.steps or out_of_time:
            if val_frames is not None and len(val_frames):
                val = evaluate_loss(parts, val_frames)
                history.append({"step": step, **{f"val_{k}": v for k, v in val.items()}})
                if on_scalars is not None:
                    on_scalars(step, {f"val_{k}": v for k, v in val.items()})
                if val["loss"] < best_val:
                    best_val = val["loss"]
                    save_checkpoint(out / "best.pt", parts, extra=extra)
            save_checkpoint(out / f"step_{step:06d}.pt", parts, extra=extra)
            save_checkpoint(last, parts, train_state=state(), extra=extra)
        if out_of_time:
            log.info("stopping at step %d: max_wall_s reached", step)
            break
    bar.close()
    wall = time.perf_counter() - t_start
    return TrainResult(
        step=step,
        history=history,
        images_per_s=steps_done * cfg.batch_size / wall if wall > 0 else float("nan"),
        data_share=data_s / wall if wall > 0 else float("nan"),
        wall_s=wall,
    )

"""The steps behind ``inspector train`` / ``eval``: data, user split, training, tables.

Functions of their inputs (paths, settings, callbacks) that the CLI wires; nothing here parses
arguments or prints.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from inspector.errors import InputError, ModelError
from inspector.outputs import atomic_output, check_output, same_file, write_json

from .checkpoint import file_sha256, load_parts
from .data import SequenceMap, load_frames, resolve_data
from .evaluate import evaluate_detections
from .frames import FrameSet
from .inference import run_frames
from .postprocess import Detections
from .train import ScalarCallback, TrainConfig, TrainResult, train
from .triangulation import triangulate_frames
from .variants import ModelConfig, SSDAFParts, build

__all__ = [
    "choose_test_users",
    "held_out_users",
    "prepare_frames",
    "run_evaluation",
    "run_training",
]

log = logging.getLogger(__name__)


def prepare_frames(
    data: list[str | Path],
    *,
    manifest: str | Path | None = None,
    input_size: tuple[int, int] = (240, 320),
    stride: int = 1,
    cache: str | Path | None = None,
    progress: bool = False,
    map_sequences: SequenceMap | None = None,
) -> FrameSet:
    """Loads the labelled frames (or the ``.npz`` cache, written on first use).

    ``map_sequences``: runs the per-recording loading elsewhere (``model.data.load_frames``).

    Raises:
        InputError: the cache is one of the data files (by inode), or not a frame cache.
        OutputError: the cache cannot be written (disk full...); nothing is replaced.
    """
    if cache is not None:
        for d in [*data, manifest]:
            if d is not None and same_file(cache, d):
                raise InputError(
                    f"--cache is the data file {d}: give a new .npz path for the cache", path=cache
                )
    if cache is not None and Path(cache).is_dir():
        raise InputError("--cache is a folder: give a .npz file name", path=cache)
    if cache is not None and Path(cache).exists():
        log.info("frames from cache %s", cache)
        try:
            return FrameSet.load_npz(cache)
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise InputError(
                f"not a frame cache written by --cache ({type(exc).__name__}: {exc}); remove it "
                "or give another path",
                path=cache,
            ) from None
    if cache is not None:
        check_output(cache, inputs=[*data, manifest])  # before the decoding work
    recs, man = resolve_data(data, manifest=manifest)
    frames = load_frames(
        recs,
        manifest=man,
        input_size=input_size,
        stride=stride,
        progress=progress,
        map_sequences=map_sequences,
    )
    if cache is not None:
        with atomic_output(cache, inputs=[*data, manifest]) as tmp, open(tmp, "wb") as fh:
            frames.save_npz(fh)
    return frames


def choose_test_users(
    users: np.ndarray, *, test_users: list[int] | None, holdout: int
) -> list[int]:
    """The held-out users: those given, else the ``holdout`` highest-numbered ones.

    Given users absent from the data are still recorded as held out (with a warning).

    Raises:
        InputError: nothing would be left to train.
    """
    present = sorted({int(u) for u in users})
    if test_users is not None:
        missing = [u for u in test_users if u not in present]
        if missing:
            # Held-out users may well be absent from a training set: say so, do not refuse.
            log.warning("test users %s have no frames here (users present: %s)", missing, present)
        if not set(present) - set(test_users):
            raise InputError(f"holding out users {test_users} leaves no training user ({present})")
        return sorted(test_users)
    else:
        chosen = present[-holdout:] if holdout > 0 and len(present) > holdout else []
    if len(chosen) >= len(present):
        raise InputError(f"holding out users {chosen} leaves no training user ({present})")
    return chosen


def run_training(
    variant: str,
    frames: FrameSet,
    out: str | Path,
    *,
    config: TrainConfig,
    test_users: list[int] | None = None,
    holdout: int = 2,
    val_users: list[int] | None = None,
    init: str | Path | None = None,
    on_scalars: ScalarCallback | None = None,
    progress: bool = True,
    max_wall_s: float | None = None,
    data_description: list[str] | None = None,
) -> tuple[TrainResult, dict[str, Any]]:
    """Splits by user, trains, and writes ``out/run.json`` (what was trained on and how)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    h, w = frames.input_size
    parts = build(ModelConfig(variant, image_size=(h, w)))
    if init is not None:
        src, _ = load_parts(init)
        if src.config.variant != variant:
            raise ModelError(
                f"--init checkpoint is {src.config.variant!r}, not {variant!r}", path=init
            )
        parts.model.load_state_dict(src.model.state_dict())
    test = choose_test_users(frames.users, test_users=test_users, holdout=holdout)
    train_set, _ = frames.split_by_user(test)
    val_set = None
    if val_users:
        train_set, val_set = train_set.split_by_user(val_users)
    info = {
        "variant": variant,
        "title": parts.title,
        "test_users": test,
        "val_users": val_users or [],
        "train_users": sorted({int(u) for u in train_set.users}),
        "train_frames": len(train_set),
        "train_frames_with_box": int(train_set.has_box[:, 0].sum()),
        "sequences": len({int(s) for s in train_set.seq_index}),
        "data": data_description or [],
    }
    t0 = time.time()
    result = train(
        parts,
        train_set,
        out,
        config=config,
        val_frames=val_set,
        on_scalars=on_scalars,
        progress=progress,
        extra=info,
        max_wall_s=max_wall_s,
    )
    run_path = out / "run.json"
    prev = json.loads(run_path.read_text()) if run_path.exists() else {}
    info["sessions"] = prev.get("sessions", []) + [
        {
            "started_unix": t0,
            "wall_s": result.wall_s,
            "last_step": result.step,
            "images_per_s": result.images_per_s,
            "data_share": result.data_share,
        }
    ]
    info["total_wall_s"] = sum(s["wall_s"] for s in info["sessions"])
    info["train_config"] = config.__dict__
    write_json(run_path, info, indent=2)
    return result, info


def held_out_users(ckpt: str | Path) -> list[int] | None:
    """The users a checkpoint's training held out (None when it does not say)."""
    from .checkpoint import load_checkpoint

    held = (load_checkpoint(ckpt).get("extra") or {}).get("test_users")
    return [int(u) for u in held] if held else None


def run_evaluation(
    ckpt: str | Path,
    frames: FrameSet,
    *,
    users: list[int] | None = None,
    runtime=None,  # noqa: ANN001
    triangulate: bool = False,
    batch_size: int = 16,
    detect: Callable[[SSDAFParts, FrameSet, int], list[Detections]] | None = None,
) -> dict[str, Any]:
    """The paper's tables for a checkpoint on ``frames`` (restricted to ``users``).

    Args:
        detect: ``detect(parts, frames, batch_size)`` -> one ``Detections`` per frame, instead
            of ``run_frames`` here (``inspector.cluster``'s actor pool; torch runtime only).
    """
    parts, payload = load_parts(ckpt)
    if users is None:
        held = (payload.get("extra") or {}).get("test_users") or []
        present = {int(u) for u in frames.users}
        users = [u for u in held if u in present] or None
    if users is not None:
        frames = frames.subset(np.isin(frames.users, np.asarray(users)))
        if len(frames) == 0:
            raise InputError(f"no frames of users {users} in the data")
    if triangulate:
        if detect is not None:
            raise InputError("--triangulate runs on this machine only; drop --ray")
        d0, _, xyz = triangulate_frames(parts, frames, runtime=runtime, batch_size=batch_size)
        res = evaluate_detections(parts, frames, d0, xyz_override=xyz)
        res["model"] = f"{parts.title} x2 + triangulation"
    else:
        if detect is not None:
            if runtime is not None:
                raise InputError("--ray runs the torch runtime only; drop --runtime onnx")
            dets = detect(parts, frames, batch_size)
        else:
            dets = run_frames(parts, frames, runtime=runtime, batch_size=batch_size)
        res = evaluate_detections(parts, frames, dets)
    res["checkpoint"] = str(ckpt)
    res["checkpoint_sha256"] = file_sha256(ckpt)
    res["users"] = sorted({int(u) for u in frames.users})
    return res

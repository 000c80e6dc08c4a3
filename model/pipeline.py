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
    "run_stored_evaluation",
    "run_training",
    "select_users",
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
    import torch

    seed = (config or TrainConfig()).seed
    with torch.random.fork_rng(devices=[]):
        # The initial weights follow the seed (a run is repeatable); the caller's global RNG is
        # left as it was.
        torch.manual_seed(seed)
        parts = build(ModelConfig(variant, image_size=(h, w)))
    warm: dict[str, Any] | None = None
    if init is not None:
        warm = warm_start(parts, init)
    test = choose_test_users(frames.users, test_users=test_users, holdout=holdout)
    if warm is not None:
        held = warm["test_users"]
        if held is None or not set(test) <= {int(u) for u in held}:
            raise ModelError(
                f"--init checkpoint was not trained with the test users {test} held out "
                f"(it held out {held}): its weights would leak them",
                path=init,
            )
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
        "init": warm,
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


def warm_start(parts: SSDAFParts, init: str | Path) -> dict[str, Any]:
    """Loads a checkpoint's weights into ``parts.model`` before training.

    A checkpoint of the same variant gives every weight. One of another variant with the same
    input (mono / stereo) and default boxes gives every tensor of the same name and shape (the
    backbone, the box and class heads, the field head's inner layers): the rest (the field
    head's last layers, whose size is the variant's number of fields) keep their
    initialisation. What was taken and what was not is returned and stored in ``run.json``.

    Raises:
        ModelError: the checkpoint is unreadable, sees another input (1 vs 2 channels) or has
            other default boxes, or it shares no weight with the variant.
    """
    src, payload = load_parts(init)
    cfg = parts.config
    if src.model.in_channels != parts.model.in_channels:
        raise ModelError(
            f"--init checkpoint {src.config.variant!r} sees {src.model.in_channels} channel(s), "
            f"{cfg.variant!r} {parts.model.in_channels}",
            path=init,
        )
    if src.config.anchors != cfg.anchors or src.config.image_size != cfg.image_size:
        raise ModelError(
            f"--init checkpoint has other default boxes or input size than {cfg.variant!r}",
            path=init,
        )
    own = parts.model.state_dict()
    theirs = src.model.state_dict()
    taken = {k: v for k, v in theirs.items() if k in own and own[k].shape == v.shape}
    if not taken:
        raise ModelError(f"--init checkpoint shares no weight with {cfg.variant!r}", path=init)
    own.update(taken)
    parts.model.load_state_dict(own)
    skipped = sorted(k for k in own if k not in taken)
    if skipped:
        log.info("warm start from %s: %d tensors taken, kept fresh: %s", init, len(taken), skipped)
    return {
        "checkpoint": str(init),
        "checkpoint_sha256": file_sha256(init),
        "variant": src.config.variant,
        "tensors_taken": len(taken),
        "tensors_fresh": skipped,
        "test_users": (payload.get("extra") or {}).get("test_users"),
    }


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
    runtime=None,
    triangulate: bool = False,
    batch_size: int = 16,
    depth_mode: str = "fused",
    detect: Callable[..., list[Detections]] | None = None,
) -> dict[str, Any]:
    """The paper's tables for a checkpoint on ``frames`` (restricted to ``users``).

    Without ``users``, the users the checkpoint's training held out: when none of them is in
    ``frames`` that is refused, never answered with figures of training users. The result says
    which users the figures cover (``users``) and what they are (``users_role``).

    Args:
        depth_mode: how stereo-tip variants set the depth ("fused", "triangulated",
            "regressed"; ``model.fields.LiftContext``).
        detect: ``detect(parts, frames, batch_size, cam=0)`` -> one ``Detections`` per frame
            of camera ``cam``'s images (stereo variants: both), instead of ``run_frames`` here
            (``inspector.cluster``'s actor pool, which holds its own runtime: torch or onnx;
            ``runtime`` must then be None).

    Raises:
        InputError: none of the held-out users (or of ``users``) has frames here.
    """
    parts, payload = load_parts(ckpt)
    held = sorted(int(u) for u in (payload.get("extra") or {}).get("test_users") or [])
    frames, role = select_users(frames, held, users, source=ckpt, what="checkpoint")
    if detect is not None and runtime is not None:
        raise ValueError("give runtime to the detect callable, not beside it")
    if triangulate:
        d0, _, xyz = triangulate_frames(
            parts, frames, runtime=runtime, batch_size=batch_size, detect=detect
        )
        res = evaluate_detections(parts, frames, d0, xyz_override=xyz)
        res["model"] = f"{parts.title} x2 + triangulation"
    else:
        if detect is not None:
            dets = detect(parts, frames, batch_size, cam=0)
        else:
            dets = run_frames(parts, frames, runtime=runtime, batch_size=batch_size)
        res = evaluate_detections(parts, frames, dets, depth_mode=depth_mode)
        res["depth_mode"] = depth_mode
    res["checkpoint"] = str(ckpt)
    res["checkpoint_sha256"] = file_sha256(ckpt)
    res["users"] = sorted({int(u) for u in frames.users})
    res["users_role"] = role
    return res


def select_users(
    frames: FrameSet,
    held: list[int] | None,
    users: list[int] | None,
    *,
    source: str | Path,
    what: str,
) -> tuple[FrameSet, str]:
    """The frames a figure covers, and what their users are.

    Without ``users``, the users the model's training held out (``held``): when none of them is
    in ``frames`` that is refused, never answered with figures of training users; when the
    model names none (``held`` empty or None), every user, with a warning.

    Args:
        source: the checkpoint (or predictions file) named in errors; ``what`` says which.

    Returns:
        (the frames of those users, the role: "held out in training", "chosen with --users",
        or "all users in --data (...)").

    Raises:
        InputError: none of the held-out users (or of ``users``) has frames here.
    """
    held = sorted(held or [])
    present = sorted({int(u) for u in frames.users})
    if users is None and held:
        users = [u for u in held if u in present]
        if not users:
            raise InputError(
                f"none of the {what}'s held-out users {held} is in --data (users there: "
                f"{present}); give their recordings, or name users with --users",
                path=source,
            )
        missing = [u for u in held if u not in present]
        if missing:
            log.warning("held-out users %s have no frames in --data: not evaluated", missing)
        role = "held out in training"
    elif users is None:
        log.warning("%s names no held-out users: evaluating every user in --data", source)
        role = f"all users in --data (the {what} names no held-out users)"
    else:
        trained = [u for u in users if held and u not in held]
        if trained:
            log.warning("users %s were not held out in training: not a held-out figure", trained)
        role = "held out in training" if held and not trained else "chosen with --users"
    if users is not None:
        frames = frames.subset(np.isin(frames.users, np.asarray(users)))
        if len(frames) == 0:
            raise InputError(f"no frames of users {users} in the data (users there: {present})")
    return frames, role


def stored_held_out_users(meta: dict[str, Any]) -> list[int] | None:
    """The users held out in training the checkpoint a predictions file names (metadata
    ``prediction.checkpoint``), when that file is at hand with the recorded sha256; else
    None."""
    ckpt = meta.get("checkpoint")
    if not ckpt or not Path(ckpt).is_file():
        return None
    if meta.get("checkpoint_sha256") and file_sha256(ckpt) != meta["checkpoint_sha256"]:
        log.warning("%s is not the checkpoint the predictions were made with (sha256)", ckpt)
        return None
    return held_out_users(ckpt)


def run_stored_evaluation(
    pred: list[str | Path], frames: FrameSet, *, users: list[int] | None = None
) -> dict[str, Any]:
    """The paper's tables for predictions files (``inspector predict`` / ``inspector track``)
    on the labelled ``frames`` of their recordings (restricted to ``users``).

    Without ``users``: the users the predictions' checkpoint held out in training, when the
    checkpoint the files name is at hand (as ``run_evaluation``); otherwise every user, and the
    result says so (``users_role``).

    Raises:
        InputError: a file is not a predictions file, the files are of different models or two
            are for one sequence, a file's sequence is not in ``frames`` (or an evaluated
            sequence has no file), or no frame of the users is left.
    """
    from inspector.recording.pairing import predictions_by_sequence

    from .evaluate_stored import evaluate_stored, stored_frames

    files = predictions_by_sequence(pred, field="--pred", action="evaluate")
    known = {s.sequence_id for s in frames.sequences}
    for sid, info in files.items():
        if sid not in known:
            raise InputError(
                f"predictions for sequence {sid}, which is not among the --data recordings "
                "(or has no labelled frame there): pass its recording too",
                path=info.path,
                field="prediction.sequence_id",
            )
    first = next(iter(files.values()))
    meta = first.metadata
    held = stored_held_out_users(meta)
    frames, role = select_users(
        frames, held, users, source=first.path, what="predictions' checkpoint"
    )
    res = evaluate_stored(
        frames,
        stored_frames(frames, files),
        title=str(meta.get("title") or first.model or "predictions"),
    )
    res["variant"] = meta.get("variant")
    res["predictions"] = [str(f.path) for f in files.values()]
    res["checkpoint"] = meta.get("checkpoint")
    res["checkpoint_sha256"] = meta.get("checkpoint_sha256")
    tracker = meta.get("tracker")
    if isinstance(tracker, dict):
        res["tracker"] = {k: tracker.get(k) for k in ("mode", "motion_model", "source_model")}
    res["users"] = sorted({int(u) for u in frames.users})
    res["users_role"] = role
    return res

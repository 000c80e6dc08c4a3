"""Checkpoints: ``torch.save`` of a plain dict, loaded back with ``weights_only=True``.

Layout: ``{"format": "hmd-ssdaf", "version": 1, "variant": name, "config": ModelConfig dict,
"state_dict": ..., "train_state": {...} (optional: optimizer, step, epoch, rng, history)}``.
"""

from __future__ import annotations

import hashlib
from dataclasses import replace
from pathlib import Path
from typing import Any

import torch

from inspector.errors import ModelError

from .variants import ModelConfig, SSDAFParts, build

__all__ = [
    "CHECKPOINT_FORMAT",
    "file_sha256",
    "load_checkpoint",
    "load_parts",
    "derive_parts",
    "save_checkpoint",
    "strip_checkpoint",
]

CHECKPOINT_FORMAT = "hmd-ssdaf"
CHECKPOINT_VERSION = 1


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def save_checkpoint(
    path: str | Path,
    parts: SSDAFParts,
    *,
    train_state: dict[str, Any] | None = None,
    extra: dict[str, Any] | None = None,
) -> None:
    """Writes a checkpoint atomically (`inspector.outputs`: temporary file, fsync, rename):
    never a half file; a full disk is an `OutputError` and the old file stays."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload: dict[str, Any] = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "variant": parts.config.variant,
        "config": parts.config.to_dict(),
        "state_dict": parts.model.state_dict(),
    }
    if train_state is not None:
        payload["train_state"] = train_state
    if extra:
        payload["extra"] = extra
    from inspector.outputs import atomic_output

    with atomic_output(path) as tmp:
        torch.save(payload, tmp)


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Reads and validates a checkpoint's dict (``weights_only=True``: no code is run).

    Raises:
        ModelError: missing, unreadable, corrupt or not an hmd-ssdaf checkpoint.
    """
    path = Path(path)
    if not path.is_file():
        raise ModelError("checkpoint not found", path=path)
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for a corrupt file
        raise ModelError(
            f"not a readable checkpoint (corrupt or not written by torch.save): {exc}".splitlines()[
                0
            ],
            path=path,
        ) from exc
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise ModelError(f"not an {CHECKPOINT_FORMAT} checkpoint (no format marker)", path=path)
    version = payload.get("version")
    if not isinstance(version, int) or version > CHECKPOINT_VERSION:
        raise ModelError(
            f"checkpoint version {version!r}: this program reads up to {CHECKPOINT_VERSION}",
            path=path,
        )
    for key in ("variant", "config", "state_dict"):
        if key not in payload:
            raise ModelError("checkpoint lacks this entry", path=path, field=key)
    return payload


def load_parts(
    path: str | Path, *, expected_variant: str | None = None
) -> tuple[SSDAFParts, dict[str, Any]]:
    """Builds the checkpoint's variant and loads its weights.

    Args:
        path: checkpoint file.
        expected_variant: when given, a checkpoint of another variant is refused.

    Returns:
        (parts in eval mode, the checkpoint dict).

    Raises:
        ModelError: unreadable file, other variant, weights that do not fit the variant.
    """
    payload = load_checkpoint(path)
    variant = payload["variant"]
    if expected_variant is not None and variant != expected_variant:
        raise ModelError(
            f"checkpoint is of variant {variant!r}, expected {expected_variant!r}", path=path
        )
    try:
        config = ModelConfig.from_dict(payload["config"])
    except ModelError as exc:
        raise ModelError(exc.detail, path=path, field="config") from exc
    if config.variant != variant:
        raise ModelError(
            f"variant {variant!r} disagrees with config's {config.variant!r}", path=path
        )
    parts = build(config)
    try:
        parts.model.load_state_dict(payload["state_dict"])
    except RuntimeError as exc:
        first = str(exc).splitlines()[0]
        raise ModelError(
            f"weights do not fit variant {variant!r}: {first}", path=path, field="state_dict"
        ) from exc
    parts.model.eval()
    return parts, payload


def strip_checkpoint(src: str | Path, dst: str | Path) -> None:
    """Copies a checkpoint without its training state (optimiser, RNG): a bundle-sized file."""
    payload = load_checkpoint(src)
    payload.pop("train_state", None)
    from inspector.outputs import atomic_output

    with atomic_output(dst, inputs=[src]) as tmp:
        torch.save(payload, tmp)


def derive_parts(src: SSDAFParts, variant: str) -> SSDAFParts:
    """A variant whose field components are some of ``src``'s, with ``src``'s trained weights.

    The network is the same but for the field head's last layers, which keep only the rows of
    the components the target variant has: its outputs for those fields are exactly
    ``src``'s, at the target's cost (e.g. SSD-AF-StereoTri from SSD-AF-StereoTri-RayBinned:
    the same tips, without the 60 orientation bins per default box).

    Raises:
        ModelError: the target sees another input, or lists a component ``src`` does not have.
    """
    dst = build(replace(src.config, variant=variant))
    if dst.stereo != src.stereo:
        raise ModelError(f"{variant!r} and {src.config.variant!r} see different inputs")
    src_fields = dict(zip(src.components, src.field_coder.slices, strict=True))
    keep: list[int] = []
    for comp in dst.components:
        if comp not in src_fields:
            raise ModelError(
                f"{variant!r} has a field component ({comp.title}) that "
                f"{src.config.variant!r} lacks"
            )
        s = src_fields[comp]
        keep += list(range(s.start, s.stop))
    k_src = src.field_coder.num_fields
    state = src.model.state_dict()
    own = dst.model.state_dict()
    for name, value in own.items():
        if name.startswith("field_head.") and value.shape != state[name].shape:
            a = value.shape[0] // dst.field_coder.num_fields
            rows = [j * k_src + i for j in range(a) for i in keep]
            state[name] = state[name][rows]
    dst.model.load_state_dict(state)
    dst.model.eval()
    return dst

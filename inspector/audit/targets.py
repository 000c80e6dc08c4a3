"""What integrated gradients attributes in SSD-AF: the top box's score and fields, anchor fixed.

The anchor (default box) is chosen ONCE, on the clean input: the arg-max of the class logits,
which is the box that NMS keeps first. Along the integration path x' + α (x − x') the arg-max
moves (at α = 0 there is no hand at all), so a target that re-selected the top box at every α
would integrate a different function at every step and break completeness.

Targets, named as in the audit files:

- ``score``: the class *logit* of the anchor (pre-sigmoid). The sigmoid of a confident box
  saturates (gradient ≈ 0 at x), the logit is what the head computes.
- a field: the raw encoded output ``field_regression[:, anchor, i]`` of the variant's field i,
  named ``t_u0``, ``t_v0``, ``t_z0`` (cam0) and ``t_u1``, ``t_v1``, ``t_z1`` (cam1). For a fixed
  anchor every one of them is an affine function of the decoded tip u, v (pixels) or z (metres)
  (``model.coders.UVZCoder``), so its attribution map is the decoded quantity's, scaled.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from inspector.errors import ModelError

__all__ = [
    "AnchoredTargets",
    "AuditTarget",
    "resolve_targets",
    "select_anchor",
    "uvz_field_names",
]


@dataclass(frozen=True)
class AuditTarget:
    """One scalar of the model to attribute.

    Attributes:
        name: ``score`` or a field name (``t_u0`` ... ``t_z1``).
        field_index: index into ``field_regression``'s last axis; None for the score.
        cam: the camera the field describes (0, 1); None for the score.
    """

    name: str
    field_index: int | None
    cam: int | None

    def to_dict(self) -> dict:
        return {"name": self.name, "field_index": self.field_index, "cam": self.cam}


def uvz_field_names(components: Sequence[object]) -> list[str | None]:
    """Names of each field of a variant, from its field coder's components.

    Args:
        components: the variant's ``FieldComponent`` objects in output order; each names its
            fields (``field_names()``: ``t_u<cam>``, ``t_v<cam>``, ``t_z<cam>``, ... or None
            for fields that cannot be audit targets).

    Returns:
        one entry per field.
    """
    names: list[str | None] = []
    for comp in components:
        size = int(getattr(comp, "size", 0))
        own = list(comp.field_names()) if hasattr(comp, "field_names") else []  # type: ignore[attr-defined]
        names += own + [None] * (size - len(own))
    return names


def resolve_targets(
    requested: Sequence[str] | None,
    field_names: Sequence[str | None],
    *,
    variant: str,
    checkpoint: str | None = None,
) -> list[AuditTarget]:
    """Turns target names into :class:`AuditTarget` for a variant.

    Args:
        requested: names (``score``, ``t_u0``, ...); None = the score and every t_u/t_v/t_z field
            the variant has.
        field_names: the variant's field names (:func:`uvz_field_names`).
        variant: the variant's name, for the error message. checkpoint: its path, likewise.

    Raises:
        ModelError: a requested field the variant does not have (e.g. ``t_z0`` of SSD-AF-2D).
    """
    index = {n: i for i, n in enumerate(field_names) if n is not None}
    if requested is None:
        requested = ["score", *index]
    out: list[AuditTarget] = []
    for name in requested:
        if name == "score":
            out.append(AuditTarget("score", None, None))
        elif name in index:
            out.append(AuditTarget(name, index[name], int(name[-1])))
        else:
            have = ", ".join(["score", *index]) or "score"
            raise ModelError(
                f"variant {variant!r} has no field {name!r} to audit (it has: {have})",
                path=checkpoint,
                field=name,
            )
    if len({t.name for t in out}) != len(out):
        raise ModelError(f"targets named twice: {list(requested)}", path=checkpoint)
    return out


def select_anchor(cls_logits: Tensor) -> tuple[int, float]:
    """The anchor of the top box on the clean input.

    Args:
        cls_logits: (A, 1) or (A,) logits of one image.

    Returns:
        (anchor index, its class probability).
    """
    logits = cls_logits.reshape(-1)
    a = int(torch.argmax(logits))
    return a, float(torch.sigmoid(logits[a]))


class AnchoredTargets(nn.Module):
    """``scalar_fn`` for :func:`inspector.audit.ig.integrated_gradients`: (N, C, H, W) → (N, T).

    Args:
        model: an SSD-AF module whose ``forward`` returns ``(bbox_regression, cls_logits,
            field_regression)`` (any NamedTuple or tuple with those attributes/positions).
        anchor: the fixed anchor index (:func:`select_anchor` on the clean input).
        targets: what to return, one column each.
    """

    def __init__(self, model: nn.Module, anchor: int, targets: Sequence[AuditTarget]) -> None:
        super().__init__()
        self.model = model
        self.anchor = int(anchor)
        self.targets = list(targets)

    def columns(self, out: object) -> Tensor:
        cls_logits = getattr(out, "cls_logits", None)
        fields = getattr(out, "field_regression", None)
        if cls_logits is None:
            cls_logits, fields = out[1], out[2]  # type: ignore[index]
        a = self.anchor
        cols = [
            cls_logits[:, a, 0] if t.field_index is None else fields[:, a, t.field_index]
            for t in self.targets
        ]
        return torch.stack(cols, dim=1)

    def forward(self, x: Tensor) -> Tensor:
        return self.columns(self.model(x))

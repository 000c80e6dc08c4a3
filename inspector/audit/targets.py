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
from typing import TYPE_CHECKING

import torch
from torch import Tensor, nn

from inspector.errors import ModelError

if TYPE_CHECKING:
    from model.fields import FieldComponent

__all__ = [
    "ABS_TOL_LOGIT",
    "ABS_TOL_UV_PX",
    "ABS_TOL_Z_M",
    "DEFAULT_TARGETS",
    "AnchoredTargets",
    "AuditTarget",
    "abs_tolerances",
    "resolve_targets",
    "select_anchor",
    "select_matched_anchor",
    "uvz_field_names",
]

#: The default targets: the matched detection's score and its tip (u, v, z) in cam0, the
#: reference camera (fields a variant lacks, such as ``t_z0`` of SSD-AF-2D, are left out).
#: ``--targets all``: the score and every tip field of every camera.
DEFAULT_TARGETS = ("score", "t_u0", "t_v0", "t_z0")

#: Completeness's absolute floor per kind of target, in the decoded units a user reads: a
#: logit of 0.1 (the probability moves by at most 2.5 %), a quarter pixel of the model input
#: for the tip's u and v (half a pixel of a 640x480 recording; the bundled model's tip error is
#: ~3 px), 5 mm of depth (the paper's label noise floor is 6.7 mm, Table 1). Converted to the
#: encoded fields with the audited default box (:func:`abs_tolerances`).
ABS_TOL_LOGIT = 0.1
ABS_TOL_UV_PX = 0.25
ABS_TOL_Z_M = 0.005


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


def uvz_field_names(components: Sequence[FieldComponent]) -> list[str | None]:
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
        size = int(comp.size)
        own = list(comp.field_names())
        names += own + [None] * (size - len(own))
    return names


def resolve_targets(
    requested: Sequence[str] | str | None,
    field_names: Sequence[str | None],
    *,
    variant: str,
    checkpoint: str | None = None,
) -> list[AuditTarget]:
    """Turns target names into :class:`AuditTarget` for a variant.

    Args:
        requested: names (``score``, ``t_u0``, ...); ``"all"`` = the score and every
            t_u/t_v/t_z field the variant has; None = :data:`DEFAULT_TARGETS` that it has.
        field_names: the variant's field names (:func:`uvz_field_names`).
        variant: the variant's name, for the error message. checkpoint: its path, likewise.

    Raises:
        ModelError: a requested field the variant does not have (e.g. ``t_z0`` of SSD-AF-2D).
    """
    index = {n: i for i, n in enumerate(field_names) if n is not None}
    if requested is None:
        requested = [t for t in DEFAULT_TARGETS if t == "score" or t in index]
    elif isinstance(requested, str):
        if requested != "all":
            raise ModelError(f"targets {requested!r}: expected 'all' or a list", path=checkpoint)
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


def select_matched_anchor(
    cls_logits: Tensor,
    boxes_xyxy: Tensor,
    label_box_xyxy: Sequence[float] | None,
    *,
    min_iou: float = 0.05,
) -> tuple[int, float, bool]:
    """The anchor of the matched detection on the clean input.

    The matched detection is the best-scoring box that overlaps the labelled box with
    IoU >= ``min_iou`` (the paper's t_IOU for a true positive, §5.2); without a labelled box,
    or when no box overlaps it, the top-scoring box.

    Args:
        cls_logits: (A, 1) or (A,) logits of one image.
        boxes_xyxy: (A, 4) every anchor's decoded box, pixels of the model input.
        label_box_xyxy: the labelled cam0 box in the same pixels, or None.

    Returns:
        (anchor index, its class probability, matched).
    """
    from model.ops import box_iou

    logits = cls_logits.reshape(-1)
    if label_box_xyxy is not None and all(v == v for v in label_box_xyxy):  # v == v: not NaN
        gt = torch.as_tensor([list(label_box_xyxy)], dtype=boxes_xyxy.dtype)
        iou = box_iou(boxes_xyxy, gt)[:, 0]
        ok = iou >= min_iou
        if bool(ok.any()):
            masked = torch.where(ok, logits, torch.full_like(logits, -torch.inf))
            a = int(torch.argmax(masked))
            return a, float(torch.sigmoid(logits[a])), True
    a, p = select_anchor(logits)
    return a, p, False


def abs_tolerances(
    targets: Sequence[AuditTarget],
    anchor_box_cxcywh: Sequence[float],
    image_height: float,
    *,
    w_uv: float = 10.0,
    w_z: float = 1.0,
) -> list[float]:
    """Completeness's absolute floor of each target, in its encoded units, for one anchor.

    ``t_u = w_uv (u - x_a) / w_a``, ``t_v = w_uv (v - y_a) / h_a`` and ``t_z = w_z P_z /
    (h_a / H)`` (``model.coders.UVZCoder``, whose ``w_uv``, ``w_z`` the caller passes), so
    ``ABS_TOL_UV_PX`` is ``w_uv ABS_TOL_UV_PX / w_a`` (``/ h_a``) of a field and ``ABS_TOL_Z_M``
    is ``w_z ABS_TOL_Z_M / (h_a / H)``; the score is a logit.
    """
    _, _, w_a, h_a = (float(v) for v in anchor_box_cxcywh)
    out = []
    for t in targets:
        if t.field_index is None:
            out.append(ABS_TOL_LOGIT)
        elif t.name.startswith("t_u"):
            out.append(w_uv * ABS_TOL_UV_PX / max(w_a, 1e-6))
        elif t.name.startswith("t_v"):
            out.append(w_uv * ABS_TOL_UV_PX / max(h_a, 1e-6))
        else:
            out.append(w_z * ABS_TOL_Z_M / max(h_a / float(image_height), 1e-9))
    return out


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

    def columns(self, out: Sequence[Tensor]) -> Tensor:
        cls_logits = getattr(out, "cls_logits", None)
        fields = getattr(out, "field_regression", None)
        if cls_logits is None:
            cls_logits, fields = out[1], out[2]
        assert fields is not None
        a = self.anchor
        cols = [
            cls_logits[:, a, 0] if t.field_index is None else fields[:, a, t.field_index]
            for t in self.targets
        ]
        return torch.stack(cols, dim=1)

    def forward(self, x: Tensor) -> Tensor:
        return self.columns(self.model(x))

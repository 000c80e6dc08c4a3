"""What a field component is: one group of a variant's fields, owning everything about it.

A variant's additional fields (§4: k numbers per default box) are the concatenation of its
components. Each component owns, for its slice of the fields:

- ``encode`` / ``decode``: ground truth <-> the numbers the head regresses, per default box;
- ``field_loss``: its share of L_fields;
- ``lift``: turning a decoded detection into what a user reads (per-camera tips, the 3D tip in
  cam0 with its validity flag, the orientation), given the rig at the network's input size;
- ``record_fields``: its entries of a ``/pred/frame`` detection's ``fields`` (recording pixels);
- ``metrics``: its own figures over the true positives (bin mAP ...);
- ``title``: what it predicts, in words.

Inference, evaluation and prediction ask the components; nothing branches on a variant's name.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray
from torch import Tensor

from inspector.geometry.lift import MAX_RANGE_M

if TYPE_CHECKING:
    from inspector.geometry.rig import StereoRig

    from .frames import FrameSet

__all__ = ["FieldComponent", "LiftContext", "LiftState", "Lifted"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class LiftContext:
    """What lifting needs besides the detection.

    Attributes:
        rig: the stereo rig scaled to the network input (pixels of the input).
        max_range_m: tips farther than this from cam0 are flagged ``too_far``.
        depth_mode: how a stereo-tip component sets the depth: "fused" (triangulated and
            regressed range weighted by their uncertainties), "triangulated" or "regressed".
    """

    rig: StereoRig
    max_range_m: float = MAX_RANGE_M
    depth_mode: str = "fused"


@dataclass
class LiftState:
    """Filled by the components of a variant, in order (position components first).

    Attributes:
        tip_uv: {camera: (2,) float64 tip pixels of the network input}.
        tip_z: {camera: tip z in that camera's frame, metres}.
        tip_cam0_xyz: (3,) float64 tip in cam0, metres (None: the variant gives no 3D tip).
        tip_flag: "" when the 3D tip passed the lifting rule, else its flag
            (``inspector.geometry.lift.LIFT_FLAGS``); None without a 3D tip.
        R_cam0_tip: (3, 3) float64 orientation of the tip frame in cam0, or None.
        extras: per-component values (bins, keypoints, depth sources ...), JSON-able numbers.
    """

    tip_uv: dict[int, FloatArray] = field(default_factory=dict)
    tip_z: dict[int, float] = field(default_factory=dict)
    tip_cam0_xyz: FloatArray | None = None
    tip_flag: str | None = None
    R_cam0_tip: FloatArray | None = None
    extras: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Lifted:
    """One detection, lifted: what the eval tables, prediction files and views read.

    Attributes:
        tip_uv: {camera: (2,) float64 pixels of the network input}.
        tip_z: {camera: metres, z in that camera's frame}.
        tip_cam0_xyz: (3,) float64 metres in cam0, or None (no 3D tip in this variant). It may
            be set although ``tip_flag`` is not "": it is then not trusted (counted as a miss).
        tip_flag: "" (valid), a ``LIFT_FLAGS`` name, or None without a 3D tip.
        R_cam0_tip: (3, 3) float64 rotation tip -> cam0, or None.
        ypr: (3,) float64 (yaw, pitch, roll) radians of ``R_cam0_tip``
            (``inspector.geometry.ypr_from_R``), or None.
        extras: per-component values (see each component).
    """

    tip_uv: Mapping[int, FloatArray]
    tip_z: Mapping[int, float]
    tip_cam0_xyz: FloatArray | None
    tip_flag: str | None
    R_cam0_tip: FloatArray | None
    ypr: FloatArray | None
    extras: Mapping[str, Any]

    @property
    def tip_valid(self) -> bool:
        """The 3D tip exists and passed the lifting rule."""
        return self.tip_cam0_xyz is not None and self.tip_flag == ""


@dataclass(frozen=True)
class FieldComponent:
    """One group of fields. ``loss`` is "smooth_l1" (regression) or "bce" (one-hot bins).

    Subclasses override what they own; the defaults below are those of a component that only
    regresses numbers and contributes nothing to lifting.
    """

    name: str
    size: int
    loss: str

    #: True when the component sets ``LiftState.tip_cam0_xyz`` (a 3D tip).
    predicts_position = False
    #: True when the component sets ``LiftState.R_cam0_tip``.
    predicts_orientation = False
    #: Decoded outputs that box voting may average (continuous, in image or metric units).
    vote_fields: ClassVar[tuple[str, ...]] = ()

    @property
    def title(self) -> str:
        """What the component predicts, in words."""
        return self.name

    @property
    def tip_cams(self) -> tuple[int, ...]:
        """Cameras whose tip pixel this component predicts."""
        return ()

    def field_names(self) -> list[str | None]:
        """One name per field (``t_u0`` ...; None for fields that are no audit target)."""
        return [None] * self.size

    def encode(self, targets: dict[str, Tensor], anchors: Tensor) -> Tensor:  # pragma: no cover
        raise NotImplementedError

    def decode(self, rel: Tensor, anchors: Tensor) -> dict[str, Tensor]:  # pragma: no cover
        raise NotImplementedError

    def field_loss(self, pred: Tensor, target: Tensor, known: Tensor) -> Tensor:
        """Summed loss of (M, size) predictions against encoded targets; unknown ones ignored."""
        target = torch.where(known, target, torch.zeros_like(target))
        if self.loss == "bce":
            per = F.binary_cross_entropy_with_logits(pred, target, reduction="none")
        else:
            per = F.smooth_l1_loss(pred, target, reduction="none")
        return (per * known).sum()

    def lift(self, fields: Mapping[str, FloatArray], ctx: LiftContext, state: LiftState) -> None:
        """Adds this component's share to ``state`` (default: nothing)."""

    def record_fields(
        self, fields: Mapping[str, FloatArray], lifted: Lifted, scale: float
    ) -> dict[str, Any]:
        """Its entries of a detection's ``fields`` in a ``/pred/frame`` record (recording pixels:
        network-input pixels rescaled by 1 / ``scale``)."""
        return {}

    def metrics(
        self, fields: Sequence[Mapping[str, FloatArray]], frames: FrameSet, idx: NDArray[np.int64]
    ) -> dict[str, float]:
        """Its figures over true positives: ``fields[i]`` is the top detection of frame
        ``idx[i]`` (default: none)."""
        return {}

"""Box coder and field coders: GT values <-> the numbers the heads regress, per default box.

Every coder works on matched pairs: row i of the values goes with row i of ``anchors``, the
(N, 4) cxcywh default boxes in pixels of the network input (320x240 in the paper).

Field encodings (the choice the paper leaves open, written down here):

- ``t_u = w_uv (u - x_a) / w_a`` and ``t_v = w_uv (v - y_a) / h_a``: the paper's offsets of the
  tip keypoint from the default box centre (u, v in pixels of the network input), multiplied by
  ``w_uv = 10``, the scale that SSD's box coder applies to the box centre (TF Object Detection
  API's ``center_variance = 0.1``), so that the targets of matched boxes are of order 1.
- ``t_z = w_z P_z / (h_a / H)``: the paper's ``P_z / h_a`` with the default box height ``h_a``
  as a fraction of the input height ``H`` (not in pixels: with pixels the targets are ~0.005 and
  depth is not learned), ``w_z = 1``. On the simulator's data the matched boxes' t_z have mean
  ~2.4 and spread ~0.9 (P_z 0.3-0.6 m, h_a/H 0.1-0.25): of order 1, like the other targets
  (a 1 cm depth error moves t_z by ~0.07, as a 0.25 px tip error moves t_u). (A factor
  w_z = 0.1 was tried first: the targets' spread was 0.09 and the Smooth L1 loss, quadratic
  below 1, gave depth almost no gradient.) Decoding inverts it exactly.
- In stereo variants the fields of cam1 (tip u, v, z in cam1) are relative to the same default
  box, which lies in cam0's image.
- Orientation: quaternion ``(qx, qy, qz, qw)`` of ``R_cam<i>_tip`` in the hemisphere qw >= 0,
  regressed as is; Euler ``(yaw, pitch, roll)`` radians of ``inspector.geometry.ypr_from_R``.
  These do not depend on the default box (the paper's future work names the box-relative one).
- Binned orientation: (yaw, pitch, roll) cut into b equal bins per axis over
  yaw, roll in [-pi, pi) and pitch in [-pi/2, pi/2]; the b^3 cells are the classes (27 = 3^3,
  512 = 8^3), one-hot targets trained with binary cross-entropy. Axis-binned: b bins per axis,
  each axis its own one-hot group.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor

from inspector.geometry.lift import lift_tip, scale_pixels, unproject_uvz

from .fields import FieldComponent, LiftContext, Lifted, LiftState
from .ops import cxcywh_to_xyxy, xyxy_to_cxcywh

FloatArray = NDArray[np.float64]

__all__ = [
    "AXIS_RANGES",
    "AxisBinCoder",
    "BoxCoder",
    "EulerCoder",
    "FieldCoder",
    "FieldComponent",
    "KeypointCoder",
    "OrientationBinCoder",
    "QuatCoder",
    "RayAxisBinCoder",
    "StereoTipCoder",
    "UVZCoder",
]


class BoxCoder:
    """SSD's box coder: (dx, dy, dw, dh) = (10 dx/w_a, 10 dy/h_a, 5 log(w/w_a), 5 log(h/h_a)).

    Args:
        weights: the scale factors (torchvision's SSD uses (10, 10, 5, 5)).
        clip: largest dw, dh before exp on decoding (log(1000/16), as torchvision).
    """

    def __init__(
        self,
        weights: tuple[float, float, float, float] = (10.0, 10.0, 5.0, 5.0),
        *,
        clip: float = math.log(1000.0 / 16),
    ) -> None:
        self.weights = weights
        self.clip = clip

    def encode(self, boxes_xyxy: Tensor, anchors: Tensor) -> Tensor:
        """(N, 4) xyxy GT boxes and (N, 4) cxcywh anchors (pixels) to (N, 4) targets."""
        wx, wy, ww, wh = self.weights
        g = xyxy_to_cxcywh(boxes_xyxy)
        w = g[:, 2].clamp(min=1e-3)
        h = g[:, 3].clamp(min=1e-3)
        return torch.stack(
            (
                wx * (g[:, 0] - anchors[:, 0]) / anchors[:, 2],
                wy * (g[:, 1] - anchors[:, 1]) / anchors[:, 3],
                ww * torch.log(w / anchors[:, 2]),
                wh * torch.log(h / anchors[:, 3]),
            ),
            dim=1,
        )

    def decode(self, rel: Tensor, anchors: Tensor) -> Tensor:
        """(..., N, 4) offsets and (N, 4) cxcywh anchors to (..., N, 4) xyxy boxes, pixels."""
        wx, wy, ww, wh = self.weights
        cx = rel[..., 0] / wx * anchors[:, 2] + anchors[:, 0]
        cy = rel[..., 1] / wy * anchors[:, 3] + anchors[:, 1]
        w = torch.exp((rel[..., 2] / ww).clamp(max=self.clip)) * anchors[:, 2]
        h = torch.exp((rel[..., 3] / wh).clamp(max=self.clip)) * anchors[:, 3]
        return cxcywh_to_xyxy(torch.stack((cx, cy, w, h), dim=-1))


# --------------------------------------------------------------------------------------------
# Position components. ``targets`` given to ``encode`` is a dict of per-GT tensors (rows matched
# to ``anchors``): "tip_uv" (N, C, 2) pixels of the network input, "tip_z" (N, C) metres,
# "tip_range" (N, C) metres, "q_xyzw" (N, C, 4), "ypr" (N, C, 3) radians, "ypr_ray" (N, C, 3)
# radians, "keypoints_uvz" (N, C, K, 3); C = 2 cameras.


def _np(fields: Mapping[str, Any], name: str) -> FloatArray:
    return np.asarray(fields[name], dtype=np.float64)


def lift_cam0_tip(
    uv: FloatArray, depth: float, ctx: LiftContext, state: LiftState, *, depth_kind: str
) -> None:
    """Sets ``state.tip_cam0_xyz`` and ``tip_flag`` from cam0 pixels and a depth (the one rule of
    ``inspector.geometry.lift.lift_tip``)."""
    lifted = lift_tip(ctx.rig.cam0, uv, depth, depth_kind=depth_kind, max_range_m=ctx.max_range_m)
    state.tip_cam0_xyz = np.asarray(lifted.points, dtype=np.float64)
    state.tip_flag = lifted.flag_names()[0]


@dataclass(frozen=True)
class UVZCoder(FieldComponent):
    """Tip (t_u, t_v[, t_z]) of camera ``cam`` relative to the default box (module docstring).

    Lifting: the tip of camera ``cam`` in its pixels; cam0's (u, v, z) also gives the 3D tip,
    P = b(u, v) z / b_z (``inspector.geometry.lift.lift_tip`` with a z depth).
    """

    cam: int = 0
    with_z: bool = True
    image_height: float = 240.0
    w_uv: float = 10.0
    w_z: float = 1.0

    @property
    def predicts_position(self) -> bool:
        return self.with_z and self.cam == 0

    @property
    def title(self) -> str:
        return f"tip (u, v{', z' if self.with_z else ''}) in cam{self.cam}"

    @property
    def tip_cams(self) -> tuple[int, ...]:
        return (self.cam,)

    @property
    def vote_fields(self) -> tuple[str, ...]:
        c = self.cam
        return (f"tip_uv{c}", f"tip_z{c}") if self.with_z else (f"tip_uv{c}",)

    def field_names(self) -> list[str | None]:
        c = self.cam
        names: list[str | None] = [f"t_u{c}", f"t_v{c}"]
        return names + [f"t_z{c}"] if self.with_z else names

    def encode(self, targets: dict[str, Tensor], anchors: Tensor) -> Tensor:
        uv = targets["tip_uv"][:, self.cam]
        cols = [
            self.w_uv * (uv[:, 0] - anchors[:, 0]) / anchors[:, 2],
            self.w_uv * (uv[:, 1] - anchors[:, 1]) / anchors[:, 3],
        ]
        if self.with_z:
            cols.append(
                self.w_z * targets["tip_z"][:, self.cam] / (anchors[:, 3] / self.image_height)
            )
        return torch.stack(cols, dim=-1)

    def decode(self, rel: Tensor, anchors: Tensor) -> dict[str, Tensor]:
        u = rel[..., 0] / self.w_uv * anchors[:, 2] + anchors[:, 0]
        v = rel[..., 1] / self.w_uv * anchors[:, 3] + anchors[:, 1]
        out = {f"tip_uv{self.cam}": torch.stack((u, v), dim=-1)}
        if self.with_z:
            out[f"tip_z{self.cam}"] = rel[..., 2] / self.w_z * (anchors[:, 3] / self.image_height)
        return out

    def lift(self, fields: Mapping[str, FloatArray], ctx: LiftContext, state: LiftState) -> None:
        c = self.cam
        state.tip_uv[c] = _np(fields, f"tip_uv{c}")
        if self.with_z:
            state.tip_z[c] = float(_np(fields, f"tip_z{c}"))
            if c == 0:
                lift_cam0_tip(state.tip_uv[0], state.tip_z[0], ctx, state, depth_kind="z")

    def record_fields(
        self, fields: Mapping[str, FloatArray], lifted: Lifted, scale: float
    ) -> dict[str, Any]:
        c = self.cam
        out: dict[str, Any] = {f"tip_uv{c}": scale_pixels(lifted.tip_uv[c], 1.0 / scale).tolist()}
        if self.with_z:
            out[f"tip_z{c}"] = float(lifted.tip_z[c])
        return out


@dataclass(frozen=True)
class KeypointCoder(FieldComponent):
    """(t_u, t_v, t_z) of each of ``num_points`` controller keypoints in camera ``cam``.

    Keypoint 0 is the tip. Lifting (cam0): the tip from keypoint 0, the orientation from a
    plane fitted to the lifted keypoints (``inspector.labelling.cube.orientation_from_keypoints``)
    when every keypoint lifts validly.
    """

    cam: int = 0
    num_points: int = 4
    image_height: float = 240.0
    w_uv: float = 10.0
    w_z: float = 1.0

    @property
    def predicts_position(self) -> bool:
        return self.cam == 0

    @property
    def predicts_orientation(self) -> bool:
        return self.cam == 0

    @property
    def title(self) -> str:
        return f"{self.num_points} keypoints (u, v, z) in cam{self.cam}"

    @property
    def tip_cams(self) -> tuple[int, ...]:
        return (self.cam,)

    def encode(self, targets: dict[str, Tensor], anchors: Tensor) -> Tensor:
        k = targets["keypoints_uvz"][:, self.cam]  # (N, K, 3)
        a = anchors[:, None, :]
        t = torch.stack(
            (
                self.w_uv * (k[..., 0] - a[..., 0]) / a[..., 2],
                self.w_uv * (k[..., 1] - a[..., 1]) / a[..., 3],
                self.w_z * k[..., 2] / (a[..., 3] / self.image_height),
            ),
            dim=-1,
        )
        return t.reshape(t.shape[0], -1)

    def decode(self, rel: Tensor, anchors: Tensor) -> dict[str, Tensor]:
        r = rel.reshape(*rel.shape[:-1], self.num_points, 3)
        a = anchors[:, None, :]
        u = r[..., 0] / self.w_uv * a[..., 2] + a[..., 0]
        v = r[..., 1] / self.w_uv * a[..., 3] + a[..., 1]
        z = r[..., 2] / self.w_z * (a[..., 3] / self.image_height)
        return {f"keypoints_uvz{self.cam}": torch.stack((u, v, z), dim=-1)}

    def lift(self, fields: Mapping[str, FloatArray], ctx: LiftContext, state: LiftState) -> None:
        c = self.cam
        kp = _np(fields, f"keypoints_uvz{c}")
        state.extras.setdefault("keypoints_uvz", {})[c] = kp
        state.tip_uv[c] = kp[0, :2]
        state.tip_z[c] = float(kp[0, 2])
        if c != 0:
            return
        lift_cam0_tip(kp[0, :2], float(kp[0, 2]), ctx, state, depth_kind="z")
        pts, ok = unproject_uvz(ctx.rig.cam0, kp[:, :2], kp[:, 2], max_range_m=ctx.max_range_m)
        if np.all(ok):
            from inspector.labelling.cube import orientation_from_keypoints

            state.R_cam0_tip = orientation_from_keypoints(pts[None])[0, :3, :3]

    def record_fields(
        self, fields: Mapping[str, FloatArray], lifted: Lifted, scale: float
    ) -> dict[str, Any]:
        kp = np.array(lifted.extras["keypoints_uvz"][self.cam], dtype=np.float64)
        kp[:, :2] = scale_pixels(kp[:, :2], 1.0 / scale)
        return {f"keypoints_uvz{self.cam}": kp.tolist()}


class FieldCoder:
    """The concatenation of a variant's field components, in order.

    ``encode`` -> (N, k) targets; ``decode`` -> dict of decoded values keyed by the components'
    output names (``tip_uv0`` (.., 2) pixels of the network input, ``tip_z0`` (..,) metres,
    ``q_xyzw0`` (.., 4), ``ypr0`` (.., 3) rad, ``bin`` ..., see each component).
    """

    def __init__(self, components: Sequence[FieldComponent]) -> None:
        self.components = list(components)
        self.num_fields = sum(c.size for c in self.components)
        self.slices: list[slice] = []
        start = 0
        for c in self.components:
            self.slices.append(slice(start, start + c.size))
            start += c.size

    def encode(self, targets: dict[str, Tensor], anchors: Tensor) -> Tensor:
        if not self.components:
            return anchors.new_zeros((anchors.shape[0], 0))
        return torch.cat([c.encode(targets, anchors) for c in self.components], dim=-1)

    def decode(self, rel: Tensor, anchors: Tensor) -> dict[str, Tensor]:
        out: dict[str, Tensor] = {}
        for c, s in zip(self.components, self.slices, strict=True):
            out.update(c.decode(rel[..., s], anchors))
        return out

    def decode_votes(self, rel: Tensor, anchors: Tensor) -> dict[str, Tensor]:
        """:meth:`decode` of the components that have vote fields only (box voting decodes
        every candidate: the orientation heads' bins need not be)."""
        out: dict[str, Tensor] = {}
        for c, s in zip(self.components, self.slices, strict=True):
            if c.vote_fields:
                out.update(c.decode(rel[..., s], anchors))
        return out

    def field_loss(self, pred: Tensor, target: Tensor, known: Tensor) -> Tensor:
        """Summed L_fields of (M, k) predictions: each component's own loss on its slice."""
        total = pred.new_zeros(())
        for c, s in zip(self.components, self.slices, strict=True):
            total = total + c.field_loss(pred[:, s], target[:, s], known[:, s])
        return total

    def loss_groups(self) -> list[tuple[str, slice]]:
        """(loss kind, slice of the fields) of each component."""
        return [(c.loss, s) for c, s in zip(self.components, self.slices, strict=True)]

    def field_names(self) -> list[str | None]:
        """Every field's name (``t_u0`` ...; None where the field is no audit target)."""
        return [n for c in self.components for n in c.field_names()]

    def vote_fields(self) -> list[str]:
        """Decoded outputs that box voting may average (``PostProcessor.vote_iou``)."""
        return [n for c in self.components for n in c.vote_fields]


# The orientation and stereo-tip components live in their own modules; they are part of this
# module's public surface.
from .orientation import (  # noqa: E402
    AXIS_RANGES as AXIS_RANGES,
)
from .orientation import (  # noqa: E402
    AxisBinCoder as AxisBinCoder,
)
from .orientation import (  # noqa: E402
    EulerCoder as EulerCoder,
)
from .orientation import (  # noqa: E402
    OrientationBinCoder as OrientationBinCoder,
)
from .orientation import (  # noqa: E402
    QuatCoder as QuatCoder,
)
from .orientation import (  # noqa: E402
    RayAxisBinCoder as RayAxisBinCoder,
)
from .stereo_tip import StereoTipCoder as StereoTipCoder  # noqa: E402

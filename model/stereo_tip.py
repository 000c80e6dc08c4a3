"""The stereo tip component: depth from the two views' geometry, fused with a regressed range.

One default box, in cam0's image, predicts (its 8 fields, in order):

- ``t_u0, t_v0 = w_uv (u0 - x_a) / w_a, w_uv (v0 - y_a) / h_a``: the tip in cam0, as SSD-AF's
  tip fields;
- ``t_du, t_dv = w_uv (u1 - u0) / w_a, w_uv (v1 - v0) / h_a``: where the same tip lies in cam1,
  as an offset from cam0's (the stereo shift; the box, and so the anchor, is cam0's). The shift
  scales with 1 / distance as the box does, so these targets are of order 1 at any depth;
- ``t_r = w_r log(r0 (h_a / H) / r_ref)``: the tip's distance from cam0's centre (range, not
  z: well conditioned at any incidence, where P = b z / b_z blows up at grazing angles),
  relative to the default box's height as a fraction of the input height H;
- ``s_uv, s_d, s_r``: log scales (Laplace b, in the units of the targets above) of the errors
  of the tip, the shift and the range: the network's own uncertainty, trained by the Laplace
  negative log-likelihood of its (detached) residuals, ``|e| / b + log b``, weighted by
  ``w_scale``.

Post-processing (``lift``): the two tips are triangulated through the rig (any camera with
``unproject``: ``StereoRig.triangulate``) to a range ``r_tri``; its standard deviation follows
from the predicted shift scale by finite differences of the triangulation along u and v (plus
the rays' gap); the regressed range ``r_reg`` has ``sqrt(2) b_r r_reg / w_r``. The depth is
their inverse-variance weighted mean (``LiftContext.depth_mode`` "fused"; "triangulated" or
"regressed" use one alone; a failed triangulation falls back to the regressed range), and the
tip is P = b(u0, v0) r on cam0's bearing, checked by ``inspector.geometry.lift.lift_tip``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray
from torch import Tensor

from inspector.geometry.lift import lift_tip, scale_pixels
from inspector.geometry.transforms import se3_apply

from .fields import FieldComponent, LiftContext, Lifted, LiftState

__all__ = ["StereoTipCoder"]

FloatArray = NDArray[np.float64]
_SQRT2 = math.sqrt(2.0)
_LOG_SCALE_RANGE = (-8.0, 4.0)
_STEP_PX = 0.25


@dataclass(frozen=True)
class StereoTipCoder(FieldComponent):
    """cam0 tip, its stereo shift to cam1 and its range, with uncertainties (module docstring).

    Attributes:
        image_height: H, pixels of the network input.
        w_uv: scale of the tip and shift offsets (as SSD's centre variance, 10).
        w_r: scale of the log range (as SSD's box size, 5).
        r_ref: range times box height fraction of a typical matched box, metres.
        w_scale: weight of the uncertainty (log-likelihood) terms in L_fields.
    """

    image_height: float = 240.0
    w_uv: float = 10.0
    w_r: float = 5.0
    r_ref: float = 0.08
    w_scale: float = 0.1

    predicts_position = True
    vote_fields = (
        "tip_uv0",
        "tip_uv1",
        "tip_range0",
        "sigma_uv0_px",
        "sigma_shift_px",
        "sigma_range_m",
    )

    @property
    def title(self) -> str:
        return "tip in cam0, its stereo shift to cam1 and its range, with uncertainties"

    @property
    def tip_cams(self) -> tuple[int, ...]:
        return (0, 1)

    def field_names(self) -> list[str | None]:
        return ["t_u0", "t_v0", "t_du1", "t_dv1", "t_r0", None, None, None]

    def encode(self, targets: dict[str, Tensor], anchors: Tensor) -> Tensor:
        uv0 = targets["tip_uv"][:, 0]
        uv1 = targets["tip_uv"][:, 1]
        r0 = targets["tip_range"][:, 0]
        wa, ha = anchors[:, 2], anchors[:, 3]
        zeros = torch.zeros_like(r0)
        return torch.stack(
            (
                self.w_uv * (uv0[:, 0] - anchors[:, 0]) / wa,
                self.w_uv * (uv0[:, 1] - anchors[:, 1]) / ha,
                self.w_uv * (uv1[:, 0] - uv0[:, 0]) / wa,
                self.w_uv * (uv1[:, 1] - uv0[:, 1]) / ha,
                self.w_r * torch.log(r0 * (ha / self.image_height) / self.r_ref),
                zeros,  # the scales have no target: their loss reads the residuals
                zeros,
                zeros,
            ),
            dim=-1,
        )

    def field_loss(self, pred: Tensor, target: Tensor, known: Tensor) -> Tensor:
        """Smooth L1 on the five values, Laplace NLL of their detached residuals on the scales."""
        t = torch.where(known, target, torch.zeros_like(target))
        k = known[:, :5].to(pred.dtype)
        total = (F.smooth_l1_loss(pred[:, :5], t[:, :5], reduction="none") * k).sum()
        err = (pred[:, :5] - t[:, :5]).detach().abs()
        s = pred[:, 5:8].clamp(*_LOG_SCALE_RANGE)
        s_per = torch.stack((s[:, 0], s[:, 0], s[:, 1], s[:, 1], s[:, 2]), dim=-1)
        nll = err * torch.exp(-s_per) + s_per
        return total + self.w_scale * (nll * k).sum()

    def decode(self, rel: Tensor, anchors: Tensor) -> dict[str, Tensor]:
        wa, ha = anchors[:, 2], anchors[:, 3]
        u0 = rel[..., 0] / self.w_uv * wa + anchors[:, 0]
        v0 = rel[..., 1] / self.w_uv * ha + anchors[:, 1]
        du = rel[..., 2] / self.w_uv * wa
        dv = rel[..., 3] / self.w_uv * ha
        r = self.r_ref * self.image_height / ha * torch.exp(rel[..., 4] / self.w_r)
        b = torch.exp(rel[..., 5:8].clamp(*_LOG_SCALE_RANGE))
        return {
            "tip_uv0": torch.stack((u0, v0), dim=-1),
            "tip_uv1": torch.stack((u0 + du, v0 + dv), dim=-1),
            "tip_range0": r,
            # Standard deviations (Laplace: sqrt(2) b) in pixels of the input and metres.
            "sigma_uv0_px": _SQRT2 * b[..., 0] / self.w_uv * torch.stack((wa, ha), -1).mean(-1),
            "sigma_shift_px": _SQRT2 * b[..., 1:2] / self.w_uv * torch.stack((wa, ha), -1),
            "sigma_range_m": _SQRT2 * b[..., 2] * r / self.w_r,
        }

    def lift(self, fields: Mapping[str, FloatArray], ctx: LiftContext, state: LiftState) -> None:
        rig = ctx.rig
        uv0 = np.asarray(fields["tip_uv0"], np.float64)
        uv1 = np.asarray(fields["tip_uv1"], np.float64)
        r_reg = float(fields["tip_range0"])
        sd_reg = float(fields["sigma_range_m"])
        sd_shift = np.asarray(fields["sigma_shift_px"], np.float64)
        h = _STEP_PX
        tri = rig.triangulate(
            np.stack([uv0, uv0, uv0]), np.stack([uv1, uv1 + [h, 0.0], uv1 + [0.0, h]])
        )
        r_all = np.linalg.norm(tri.points, axis=-1)
        r_tri = float(r_all[0])
        sd_tri = math.nan
        if np.all(np.isfinite(r_all)):
            grad = (r_all[1:] - r_tri) / h  # d r / d (u1, v1), metres per pixel
            sd_tri = float(np.sqrt(np.sum((grad * sd_shift) ** 2) + tri.residual_m[0] ** 2))
        mode = ctx.depth_mode
        if mode == "regressed" or not np.isfinite(r_tri) or not np.isfinite(sd_tri):
            r, w_tri, source = r_reg, 0.0, "regressed"
        elif mode == "triangulated":
            r, w_tri, source = r_tri, 1.0, "triangulated"
        elif mode == "fused":
            v_tri, v_reg = max(sd_tri, 1e-9) ** 2, max(sd_reg, 1e-9) ** 2
            w_tri = v_reg / (v_tri + v_reg)
            r, source = w_tri * r_tri + (1.0 - w_tri) * r_reg, "fused"
        else:
            raise ValueError(f"unknown depth_mode {mode!r}")
        lifted = lift_tip(rig.cam0, uv0, r, depth_kind="range", max_range_m=ctx.max_range_m)
        p = np.asarray(lifted.points, np.float64)
        state.tip_cam0_xyz = p
        state.tip_flag = lifted.flag_names()[0]
        state.tip_uv[0], state.tip_uv[1] = uv0, uv1
        state.tip_z[0] = float(p[2])
        state.tip_z[1] = float(se3_apply(rig.T_cam1_cam0, p[None])[0, 2])
        state.extras["depth"] = {
            "source": source,
            "range_m": float(r),
            "range_triangulated_m": r_tri,
            "range_regressed_m": r_reg,
            "sigma_triangulated_m": sd_tri,
            "sigma_regressed_m": sd_reg,
            "weight_triangulated": float(w_tri),
        }

    def record_fields(
        self, fields: Mapping[str, FloatArray], lifted: Lifted, scale: float
    ) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for c in (0, 1):
            out[f"tip_uv{c}"] = scale_pixels(lifted.tip_uv[c], 1.0 / scale).tolist()
            out[f"tip_z{c}"] = _finite(lifted.tip_z[c])
        d = lifted.extras["depth"]
        out["depth_source"] = d["source"]
        for k in ("range_m", "range_triangulated_m", "range_regressed_m"):
            out[f"tip_{k}"] = _finite(d[k])
        out["sigma_range_triangulated_m"] = _finite(d["sigma_triangulated_m"])
        out["sigma_range_regressed_m"] = _finite(d["sigma_regressed_m"])
        out["sigma_uv0_px"] = _finite(float(fields["sigma_uv0_px"]) / scale)
        return out


def _finite(v: float) -> float | None:
    return float(v) if np.isfinite(v) else None

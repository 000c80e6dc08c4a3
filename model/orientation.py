"""Orientation field components: quaternion, Euler, binned, axis-binned and ray-relative bins.

Encodings (the paper leaves them open; written down here):

- ``QuatCoder``: quaternion ``(qx, qy, qz, qw)`` of ``R_cam<i>_tip`` in the hemisphere qw >= 0,
  regressed as is. ``EulerCoder``: (yaw, pitch, roll) radians of ``inspector.geometry.ypr_from_R``.
- ``OrientationBinCoder``: (yaw, pitch, roll) cut into b equal bins per axis over yaw, roll in
  [-pi, pi) and pitch in [-pi/2, pi/2]; the b^3 cells are the classes (27 = 3^3, 512 = 8^3),
  one-hot targets trained with binary cross-entropy. ``AxisBinCoder``: b bins per axis, each axis
  its own one-hot group (the paper's SSD-AF-3D-AxisBinned). These are egocentric: the same
  controller pose looks different at the image centre and at its edge, so the network must
  learn the position dependence.
- ``RayAxisBinCoder`` (the paper's future work, §6: orientation invariant to where the object
  is): the bins hold the orientation relative to the **viewing ray** of the tip,
  ``R_ray_tip = R_ray_cam(b) R_cam_tip``, where ``R_ray_cam(b)`` is the smallest rotation taking
  the tip's bearing b to the optical axis. A controller seen at the image edge with the same
  appearance as at the centre has the same ray-relative orientation. Its Euler angles are taken
  of ``R_ray_tip C^T``, C a fixed canonical pose (``RAY_CANONICAL_YPR``: the chordal mean of
  ``R_ray_tip`` over the first 310 training frames, rounded), so that held poses lie near zero,
  within about 1.3 rad on every axis, far from the Euler singularity at pitch +-pi/2 (in camera
  axes 3 % of the frames have |pitch| > 1.3 rad and yaw and roll wrap at +-pi). Targets are
  Gaussian bumps over the bins (``label_sigma_bins``; circular for yaw and roll) trained with binary
  cross-entropy; decoding takes the arg-max bin and the vertex of the parabola through the log
  probabilities of it and its two neighbours (exact for a Gaussian bump), so the estimate is not
  quantised to bin centres. Lifting unprojects the predicted tip pixel with the camera model
  (any camera with ``unproject``) and rotates back: ``R_cam_tip = R_ray_cam(b)^T R_ray_tip``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray
from torch import Tensor

from inspector.geometry.transforms import R_from_q_xyzw, R_from_ypr, ypr_from_R

from .fields import FieldComponent, LiftContext, Lifted, LiftState

if TYPE_CHECKING:
    from .frames import FrameSet

__all__ = [
    "AXES",
    "AXIS_RANGES",
    "AxisBinCoder",
    "EulerCoder",
    "OrientationBinCoder",
    "QuatCoder",
    "RAY_CANONICAL_YPR",
    "R_cam_tip_from_ray_ypr",
    "R_ray_cam",
    "RayAxisBinCoder",
    "bin_of",
    "ray_ypr",
]

FloatArray = NDArray[np.float64]

AXES = ("yaw", "pitch", "roll")
#: (low, high) of each Euler angle, radians.
AXIS_RANGES: dict[str, tuple[float, float]] = {
    "yaw": (-math.pi, math.pi),
    "pitch": (-math.pi / 2, math.pi / 2),
    "roll": (-math.pi, math.pi),
}
_CIRCULAR = {"yaw": True, "pitch": False, "roll": True}
_AXIS_INDEX = {a: i for i, a in enumerate(AXES)}
#: (yaw, pitch, roll) of the canonical ray-relative pose C, radians (module docstring).
RAY_CANONICAL_YPR = (2.36, -0.91, 3.05)
_C = R_from_ypr(*RAY_CANONICAL_YPR)


def R_ray_cam(bearings: ArrayLike) -> FloatArray:
    """Smallest rotations taking bearings to the optical axis: ``R_ray_cam(b) @ b = (0, 0, 1)``.

    Args:
        bearings: (..., 3) directions in the camera frame (normalised here).

    Returns:
        (..., 3, 3) float64 rotations camera -> ray frame (identity on the optical axis and for
        a zero vector; a half turn about x straight behind; NaN for non-finite bearings).
    """
    b = np.asarray(bearings, dtype=np.float64)
    norm = np.linalg.norm(b, axis=-1, keepdims=True)
    b = np.where(norm > 0.0, b / np.where(norm > 0.0, norm, 1.0), [0.0, 0.0, 1.0])
    axis = np.stack([b[..., 1], -b[..., 0], np.zeros_like(b[..., 0])], axis=-1)  # b x z
    s = np.linalg.norm(axis, axis=-1)
    c = b[..., 2]
    k = np.where(s[..., None] > 1e-12, axis / np.maximum(s, 1e-12)[..., None], [1.0, 0.0, 0.0])
    angle = np.arctan2(s, c)
    K = np.zeros((*k.shape[:-1], 3, 3))
    K[..., 0, 1], K[..., 0, 2] = -k[..., 2], k[..., 1]
    K[..., 1, 0], K[..., 1, 2] = k[..., 2], -k[..., 0]
    K[..., 2, 0], K[..., 2, 1] = -k[..., 1], k[..., 0]
    sa, ca = np.sin(angle)[..., None, None], np.cos(angle)[..., None, None]
    return np.eye(3) + sa * K + (1.0 - ca) * (K @ K)


def ray_ypr(R_cam_tip: ArrayLike, t_cam_tip: ArrayLike) -> FloatArray:
    """(yaw, pitch, roll) the ray bins hold: of ``R_ray_cam(t) R_cam_tip C^T``.

    Args:
        R_cam_tip: (3, 3) orientation of the tip in a camera.
        t_cam_tip: (3,) the tip's position (or bearing) in that camera.

    Returns:
        (3,) float64 radians.
    """
    R = R_ray_cam(t_cam_tip) @ np.asarray(R_cam_tip, np.float64) @ _C.T
    return np.array(ypr_from_R(R), dtype=np.float64)


def R_cam_tip_from_ray_ypr(ypr: ArrayLike, bearing: ArrayLike) -> FloatArray:
    """Inverse of ``ray_ypr``: the (3, 3) orientation in the camera, given the tip's bearing."""
    y = np.asarray(ypr, np.float64)
    return R_ray_cam(bearing).T @ R_from_ypr(float(y[0]), float(y[1]), float(y[2])) @ _C


def bin_of(angle: Tensor, axis: str, bins: int) -> Tensor:
    """Bin index (int64) of angles (radians) on ``axis`` cut into ``bins`` equal bins."""
    lo, hi = AXIS_RANGES[axis]
    idx = torch.floor((angle - lo) / (hi - lo) * bins).long()
    return idx.clamp(0, bins - 1)


def _bin_centre(idx: Tensor, axis: str, bins: int) -> Tensor:
    lo, hi = AXIS_RANGES[axis]
    return lo + (idx.to(torch.float32) + 0.5) * (hi - lo) / bins


def _R_from_ypr(ypr: FloatArray) -> FloatArray:
    return R_from_ypr(float(ypr[0]), float(ypr[1]), float(ypr[2]))


def _bin_map(probs: list[FloatArray], labels: list[int]) -> float:
    from .metrics import bin_map

    return bin_map(np.array(probs), np.array(labels))


@dataclass(frozen=True)
class _RegressedOrientation(FieldComponent):
    """R_cam<i>_tip regressed per anchor as a vector: what the quaternion and Euler heads share.

    A subclass names its record field (``field``: the target key and the prefix of the decoded
    field), maps a raw head output to the stored vector (:meth:`canonical`) and a stored vector
    to a rotation (:meth:`rotation`); only cam0's orientation is lifted and counted as predicted.
    """

    cam: int = 0
    field: ClassVar[str]
    what: ClassVar[str]

    @property
    def predicts_orientation(self) -> bool:
        return self.cam == 0

    @property
    def title(self) -> str:
        return f"orientation {self.what} in cam{self.cam}"

    def canonical(self, v: Tensor) -> Tensor:
        """(..., D) raw vector -> the form encoded and decoded (identity by default)."""
        return v

    def rotation(self, v: FloatArray) -> FloatArray:
        """(D,) float64 stored vector -> (3, 3) R_cam_tip."""
        raise NotImplementedError

    def encode(self, targets: dict[str, Tensor], anchors: Tensor) -> Tensor:
        return self.canonical(targets[self.field][:, self.cam])

    def decode(self, rel: Tensor, anchors: Tensor) -> dict[str, Tensor]:
        return {f"{self.field}{self.cam}": self.canonical(rel)}

    def lift(self, fields: Mapping[str, FloatArray], ctx: LiftContext, state: LiftState) -> None:
        if self.cam == 0:
            state.R_cam0_tip = self.rotation(np.asarray(fields[f"{self.field}0"], np.float64))

    def record_fields(
        self, fields: Mapping[str, FloatArray], lifted: Lifted, scale: float
    ) -> dict[str, Any]:
        name = f"{self.field}{self.cam}"
        return {name: np.asarray(fields[name], np.float64).tolist()}


@dataclass(frozen=True)
class QuatCoder(_RegressedOrientation):
    """Quaternion (qx, qy, qz, qw) of R_cam<i>_tip, hemisphere qw >= 0; decoded normalised."""

    field: ClassVar[str] = "q_xyzw"
    what: ClassVar[str] = "quaternion"

    def canonical(self, v: Tensor) -> Tensor:
        q = v / v.norm(dim=-1, keepdim=True).clamp(min=1e-8)
        return torch.where(q[..., 3:4] < 0, -q, q)

    def rotation(self, v: FloatArray) -> FloatArray:
        return R_from_q_xyzw(v)


@dataclass(frozen=True)
class EulerCoder(_RegressedOrientation):
    """(yaw, pitch, roll) radians of R_cam<i>_tip, regressed as is."""

    field: ClassVar[str] = "ypr"
    what: ClassVar[str] = "(yaw, pitch, roll)"

    def rotation(self, v: FloatArray) -> FloatArray:
        return _R_from_ypr(v)


@dataclass(frozen=True)
class OrientationBinCoder(FieldComponent):
    """One class per cell of a ``bins_per_axis``^3 grid over (yaw, pitch, roll) of cam0.

    Cell index = (i_yaw * b + i_pitch) * b + i_roll. Decoding gives the cell probabilities
    (sigmoid of the logits), the arg-max cell and its centre angles.
    """

    bins_per_axis: int = 3

    predicts_orientation = True

    @property
    def title(self) -> str:
        return f"orientation: {self.bins_per_axis**3} (yaw, pitch, roll) cells in cam0"

    def cell_of(self, ypr: Tensor) -> Tensor:
        """(N, 3) angles to (N,) int64 cell indices."""
        b = self.bins_per_axis
        return (bin_of(ypr[:, 0], "yaw", b) * b + bin_of(ypr[:, 1], "pitch", b)) * b + bin_of(
            ypr[:, 2], "roll", b
        )

    def encode(self, targets: dict[str, Tensor], anchors: Tensor) -> Tensor:
        ypr = targets["ypr"][:, 0]
        return torch.nn.functional.one_hot(self.cell_of(ypr), self.bins_per_axis**3).to(ypr.dtype)

    def decode(self, rel: Tensor, anchors: Tensor) -> dict[str, Tensor]:
        b = self.bins_per_axis
        probs = torch.sigmoid(rel)
        idx = probs.argmax(dim=-1)
        ypr = torch.stack(
            (
                _bin_centre(idx // (b * b), "yaw", b),
                _bin_centre((idx // b) % b, "pitch", b),
                _bin_centre(idx % b, "roll", b),
            ),
            dim=-1,
        )
        return {"bin_probs": probs, "bin": idx, "ypr0": ypr}

    def lift(self, fields: Mapping[str, FloatArray], ctx: LiftContext, state: LiftState) -> None:
        state.R_cam0_tip = _R_from_ypr(np.asarray(fields["ypr0"], np.float64))
        state.extras["bin"] = int(fields["bin"])

    def record_fields(
        self, fields: Mapping[str, FloatArray], lifted: Lifted, scale: float
    ) -> dict[str, Any]:
        return {"bin": int(fields["bin"])}

    def metrics(
        self, fields: Sequence[Mapping[str, FloatArray]], frames: FrameSet, idx: NDArray[np.int64]
    ) -> dict[str, float]:
        if len(idx) == 0:
            return {}
        gt = self.cell_of(torch.as_tensor(frames.ypr[idx, 0])).tolist()
        return {"bin_map": _bin_map([np.asarray(f["bin_probs"]) for f in fields], gt)}


@dataclass(frozen=True)
class AxisBinCoder(FieldComponent):
    """``bins`` classes per Euler axis of cam0, each axis its own one-hot group (egocentric)."""

    axes: tuple[str, ...] = AXES
    bins: int = 20

    predicts_orientation = True
    #: The targets' angles: "ypr" (camera axes) or "ypr_ray" (ray-relative, ``RayAxisBinCoder``).
    target_key = "ypr"

    @property
    def title(self) -> str:
        return f"orientation: {self.bins} bins per axis (yaw, pitch, roll) in cam0"

    def _targets(self, ypr: Tensor) -> Tensor:
        groups = [
            torch.nn.functional.one_hot(bin_of(ypr[:, _AXIS_INDEX[a]], a, self.bins), self.bins)
            for a in self.axes
        ]
        return torch.cat(groups, dim=-1).to(ypr.dtype)

    def encode(self, targets: dict[str, Tensor], anchors: Tensor) -> Tensor:
        return self._targets(targets[self.target_key][:, 0])

    def _angle(self, p: Tensor, idx: Tensor, axis: str) -> Tensor:
        return _bin_centre(idx, axis, self.bins)

    def decode(self, rel: Tensor, anchors: Tensor) -> dict[str, Tensor]:
        out: dict[str, Tensor] = {}
        angles = []
        for i, a in enumerate(self.axes):
            p = torch.sigmoid(rel[..., i * self.bins : (i + 1) * self.bins])
            idx = p.argmax(dim=-1)
            out[f"{a}_bin_probs"] = p
            out[f"{a}_bin"] = idx
            angles.append(self._angle(p, idx, a))
        out[self._ypr_name] = torch.stack(angles, dim=-1)
        return out

    @property
    def _ypr_name(self) -> str:
        return "ypr_axis0"

    def _ypr(self, fields: Mapping[str, FloatArray]) -> FloatArray:
        y = np.zeros(3)
        for a, v in zip(self.axes, np.asarray(fields[self._ypr_name], np.float64), strict=True):
            y[_AXIS_INDEX[a]] = v
        return y

    def lift(self, fields: Mapping[str, FloatArray], ctx: LiftContext, state: LiftState) -> None:
        state.R_cam0_tip = _R_from_ypr(self._ypr(fields))
        state.extras["axis_bins"] = {a: int(fields[f"{a}_bin"]) for a in self.axes}

    def record_fields(
        self, fields: Mapping[str, FloatArray], lifted: Lifted, scale: float
    ) -> dict[str, Any]:
        return {f"{a}_bin": int(fields[f"{a}_bin"]) for a in self.axes}

    def metrics(
        self, fields: Sequence[Mapping[str, FloatArray]], frames: FrameSet, idx: NDArray[np.int64]
    ) -> dict[str, float]:
        if len(idx) == 0:
            return {}
        ypr = torch.as_tensor(getattr(frames, self.target_key)[idx, 0])
        out = {}
        for a in self.axes:
            gt = bin_of(ypr[:, _AXIS_INDEX[a]], a, self.bins).tolist()
            out[f"{a}_bin_map"] = _bin_map([np.asarray(f[f"{a}_bin_probs"]) for f in fields], gt)
        return out


@dataclass(frozen=True)
class RayAxisBinCoder(AxisBinCoder):
    """Axis bins of the orientation relative to the tip's viewing ray (module docstring).

    Attributes:
        label_sigma_bins: width of the Gaussian target bump, in bins.
    """

    label_sigma_bins: float = 1.0

    target_key = "ypr_ray"

    @property
    def title(self) -> str:
        return f"orientation relative to the tip's ray: {self.bins} bins per axis"

    @property
    def _ypr_name(self) -> str:
        return "ypr_ray0"

    def _targets(self, ypr: Tensor) -> Tensor:
        groups = []
        for a in self.axes:
            lo, hi = AXIS_RANGES[a]
            width = (hi - lo) / self.bins
            pos = (ypr[:, _AXIS_INDEX[a]] - lo) / width - 0.5  # in bins, 0 = first centre
            d = torch.arange(self.bins, dtype=ypr.dtype)[None, :] - pos[:, None]
            if _CIRCULAR[a]:
                d = torch.remainder(d + self.bins / 2, self.bins) - self.bins / 2
            groups.append(torch.exp(-0.5 * (d / self.label_sigma_bins) ** 2))
        return torch.cat(groups, dim=-1)

    def _angle(self, p: Tensor, idx: Tensor, axis: str) -> Tensor:
        lo, hi = AXIS_RANGES[axis]
        width = (hi - lo) / self.bins
        n = self.bins
        if _CIRCULAR[axis]:
            left, right = torch.remainder(idx - 1, n), torch.remainder(idx + 1, n)
            inner = torch.ones_like(idx, dtype=torch.bool)
        else:
            left, right = (idx - 1).clamp(0, n - 1), (idx + 1).clamp(0, n - 1)
            inner = (idx > 0) & (idx < n - 1)
        lp = [
            torch.log(torch.gather(p, -1, i[..., None])[..., 0].clamp(min=1e-12))
            for i in (left, idx, right)
        ]
        # Vertex of the parabola through the three log-probabilities: exact for a Gaussian bump.
        curv = lp[0] - 2 * lp[1] + lp[2]
        offset = torch.where(
            inner & (curv < -1e-9), 0.5 * (lp[0] - lp[2]) / curv.clamp(max=-1e-9), 0.0
        ).clamp(-1.0, 1.0)
        ang = lo + (idx.to(p.dtype) + 0.5 + offset) * width
        if _CIRCULAR[axis]:
            ang = torch.remainder(ang - lo, hi - lo) + lo
        return ang

    def lift(self, fields: Mapping[str, FloatArray], ctx: LiftContext, state: LiftState) -> None:
        if 0 not in state.tip_uv:
            return  # needs the tip's ray: list a cam0 tip component before this one
        b, _ = ctx.rig.cam0.unproject(state.tip_uv[0])
        if not np.all(np.isfinite(b)):
            return
        state.R_cam0_tip = R_cam_tip_from_ray_ypr(self._ypr(fields), b)
        state.extras["axis_bins"] = {a: int(fields[f"{a}_bin"]) for a in self.axes}

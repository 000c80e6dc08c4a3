"""Typed records of the two per-frame JSON topics: ``/labels`` and ``/pred/frame``.

One class per record, with ``from_json`` (validating: types, shapes, finite numbers, rigid
transforms) and ``to_json`` (the exact layout of recordings/README.md). Every reader of labels or
predictions goes through these classes (``SequenceReader.labels`` / ``SequenceReader.predictions``),
so no module indexes a record dict by field name and a malformed or non-finite value is refused in
one place, naming the file, topic, frame and field.

Conventions: pixels at the recording's resolution (u right, v down, integer values at pixel
centres); metres; a point the camera model cannot produce is ``null`` on the wire and NaN here.
JSON has no NaN or infinity, but Python's ``json`` module reads the tokens ``NaN`` and
``Infinity``: such a value is refused, never read as a number.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from inspector.errors import RecordingError
from inspector.geometry.lift import LIFT_FLAGS

__all__ = [
    "TRACK_MODES",
    "TRACK_MOTIONS",
    "TRACK_STATUSES",
    "CameraLabel",
    "Detection",
    "FrameLabel",
    "PredictionFrame",
    "RecordFieldError",
    "TrackInfo",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Largest deviation of a label's rotation from orthonormal that is still a rigid transform.
RIGID_TOL = 1e-5


class RecordFieldError(ValueError):
    """A record field is missing or malformed (``field`` is its dotted path in the record)."""

    def __init__(self, field: str, detail: str) -> None:
        self.field = field
        self.detail = detail
        super().__init__(f"field {field!r}: {detail}")


# -- parsing helpers (every one names the field it reads) ----------------------------------------


def _finite_or_nan(value: Any, name: str) -> float:
    """A JSON number, or NaN for null; NaN/inf tokens, bools and strings are refused."""
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise RecordFieldError(name, f"expected a number or null, got {_show(value)}")
    v = float(value)
    if not math.isfinite(v):
        raise RecordFieldError(name, f"expected a finite number, got {value!r}")
    return v


def _number(value: Any, name: str) -> float:
    if value is None:
        raise RecordFieldError(name, "expected a number, got null")
    return _finite_or_nan(value, name)


def _int(value: Any, name: str, *, minimum: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise RecordFieldError(name, f"expected an integer, got {_show(value)}")
    if minimum is not None and value < minimum:
        raise RecordFieldError(name, f"expected an integer >= {minimum}, got {value}")
    return int(value)


def _bool(value: Any, name: str) -> bool:
    if not isinstance(value, bool):
        raise RecordFieldError(name, f"expected true or false, got {_show(value)}")
    return value


def _array(value: Any, shape: tuple[int, ...], name: str, *, nullable_items: bool) -> FloatArray:
    """A nested list of numbers of ``shape`` (-1: any length); null items become NaN."""
    if not isinstance(value, list | tuple):
        raise RecordFieldError(
            name, f"expected a list of shape {_shape(shape)}, got {_show(value)}"
        )
    if len(shape) == 1:
        if shape[0] >= 0 and len(value) != shape[0]:
            raise RecordFieldError(name, f"expected {shape[0]} numbers, got {len(value)}")
        read = _finite_or_nan if nullable_items else _number
        return np.array([read(v, f"{name}[{i}]") for i, v in enumerate(value)], dtype=np.float64)
    if shape[0] >= 0 and len(value) != shape[0]:
        raise RecordFieldError(name, f"expected {shape[0]} rows, got {len(value)}")
    rows = [
        _array(v, shape[1:], f"{name}[{i}]", nullable_items=nullable_items)
        for i, v in enumerate(value)
    ]
    if not rows:
        return np.zeros((0, *shape[1:]), dtype=np.float64)
    return np.stack(rows)


def _optional_array(value: Any, shape: tuple[int, ...], name: str) -> FloatArray | None:
    """``null`` or a fully finite array of ``shape``."""
    if value is None:
        return None
    return _array(value, shape, name, nullable_items=False)


def _bools(value: Any, n: int | None, name: str) -> BoolArray:
    if not isinstance(value, list | tuple) or (n is not None and len(value) != n):
        want = "a list of booleans" if n is None else f"a list of {n} booleans"
        raise RecordFieldError(name, f"expected {want}, got {_show(value)}")
    return np.array([_bool(v, f"{name}[{i}]") for i, v in enumerate(value)], dtype=bool)


def _transform(value: Any, name: str) -> FloatArray:
    """16 finite floats, row-major, of a rigid transform (orthonormal R, last row 0 0 0 1)."""
    if not isinstance(value, list | tuple) or len(value) != 16:
        raise RecordFieldError(name, f"expected 16 numbers (4x4 row-major), got {_show(value)}")
    T = _array(value, (16,), name, nullable_items=False).reshape(4, 4)
    R = T[:3, :3]
    if (
        np.abs(T[3] - (0.0, 0.0, 0.0, 1.0)).max() > RIGID_TOL
        or np.abs(R.T @ R - np.eye(3)).max() > RIGID_TOL
        or np.linalg.det(R) < 0.0
    ):
        raise RecordFieldError(name, "expected a rigid transform (rotation and translation)")
    return T


#: Largest asymmetry of a stored covariance, relative to its largest entry.
COV_SYMMETRY_TOL = 1e-6


def _optional_covariance(value: Any, name: str) -> FloatArray | None:
    """``null`` or a (3, 3) symmetric matrix of finite numbers with a non-negative diagonal."""
    if value is None:
        return None
    C = _array(value, (3, 3), name, nullable_items=False)
    scale = max(float(np.abs(C).max()), 1e-300)
    if np.abs(C - C.T).max() > COV_SYMMETRY_TOL * scale or np.any(np.diag(C) < 0):
        raise RecordFieldError(
            name, "expected a covariance (3x3, symmetric, non-negative diagonal)"
        )
    return C


def _optional_transform(value: Any, name: str) -> FloatArray | None:
    return None if value is None else _transform(value, name)


def _mapping(value: Any, name: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise RecordFieldError(name, f"expected a JSON object, got {_show(value)}")
    return value


def _require(obj: Mapping[str, Any], key: str, prefix: str = "") -> Any:
    if key not in obj:
        raise RecordFieldError(f"{prefix}{key}", "missing (required by the format)")
    return obj[key]


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _shape(shape: tuple[int, ...]) -> str:
    return "x".join("N" if n < 0 else str(n) for n in shape)


# -- writing helpers --------------------------------------------------------------------------


def _json_floats(a: FloatArray | Sequence[float]) -> list[Any] | float | None:
    """Nested lists of floats (a float for a 0-d array); NaN (a point the camera model cannot
    produce) becomes null."""
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim == 0:
        v = float(arr)
        return v if math.isfinite(v) else None
    return [_json_floats(x) if arr.ndim > 1 else _scalar(x) for x in arr]


def _scalar(v: float) -> float | None:
    f = float(v)
    return f if math.isfinite(f) else None


def _T_list(T: FloatArray) -> list[float]:
    return [float(v) for v in np.asarray(T, dtype=np.float64).reshape(16)]


_K = TypeVar("_K")
_V = TypeVar("_V")


def _frozen(d: Mapping[_K, _V]) -> Mapping[_K, _V]:
    return MappingProxyType(dict(d))


def _wrap(exc: RecordFieldError, *, path: str | Path | None, topic: str, frame: Any) -> Exception:
    return RecordingError(
        f"malformed record: {exc.detail}",
        path=path,
        topic=topic,
        field=exc.field,
        frame=frame if isinstance(frame, int) and not isinstance(frame, bool) else None,
    )


# -- /labels ----------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class CameraLabel:
    """The label of one frame in one camera (``cams[c]`` of ``hmd.FrameLabel``).

    Attributes:
        tip_uv: (2,) float64, the tip's pixel; NaN when the camera model cannot project it.
        tip_z: tip depth along this camera's z, metres (NaN when unknown).
        tip_in_image: the tip projects and lies inside the image bounds.
        cube_uv: (8, 2) float64 hand-cube corners, pixels (NaN rows where invalid).
        cube_valid: (8,) bool, the corner's incidence is within the model's ``theta_max``.
        box_xyxy: (4,) float64 2D box (x0, y0, x1, y1), pixels, or None (``box_valid`` false).
        box_valid, box_clipped, box_outside_circle: as recordings/README.md says.
        keypoints_uvz: (K, 3) float64 (u, v pixels; z metres); keypoint 0 is the tip.
        markers_uv: (M, 2) float64 CB markers projected, pixels (NaN where invalid); None when
            the record has no ``markers_uv`` (an empty array when the markers are unknown).
        markers_valid: (M,) bool.
    """

    tip_uv: FloatArray
    tip_z: float
    tip_in_image: bool = False
    cube_uv: FloatArray = field(default_factory=lambda: np.full((8, 2), np.nan))
    cube_valid: BoolArray = field(default_factory=lambda: np.zeros(8, dtype=bool))
    box_xyxy: FloatArray | None = None
    box_valid: bool = False
    box_clipped: bool = False
    box_outside_circle: bool = False
    keypoints_uvz: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    markers_uv: FloatArray | None = None
    markers_valid: BoolArray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    @property
    def has_tip(self) -> bool:
        """The tip pixel is known (the camera model projects it)."""
        return bool(np.all(np.isfinite(self.tip_uv)))

    @classmethod
    def from_json(cls, obj: Any, prefix: str = "") -> CameraLabel:
        """Parses ``cams[c]``; missing optional fields take their defaults.

        Raises:
            RecordFieldError: a field is malformed or not finite.
        """
        c = _mapping(obj, prefix.rstrip(".") or "cams[]")
        tip_uv = c.get("tip_uv")
        box = c.get("box_xyxy")
        box_valid = _bool(c.get("box_valid", box is not None), f"{prefix}box_valid")
        cube_uv = c.get("cube_uv")
        markers = c.get("markers_uv")
        return cls(
            tip_uv=(
                np.full(2, np.nan)
                if tip_uv is None
                else _array(tip_uv, (2,), f"{prefix}tip_uv", nullable_items=True)
            ),
            tip_z=_finite_or_nan(c.get("tip_z"), f"{prefix}tip_z"),
            tip_in_image=_bool(c.get("tip_in_image", False), f"{prefix}tip_in_image"),
            cube_uv=(
                np.full((8, 2), np.nan)
                if cube_uv is None
                else _array(cube_uv, (8, 2), f"{prefix}cube_uv", nullable_items=True)
            ),
            cube_valid=(
                np.zeros(8, dtype=bool)
                if c.get("cube_valid") is None
                else _bools(c["cube_valid"], 8, f"{prefix}cube_valid")
            ),
            box_xyxy=_optional_array(box, (4,), f"{prefix}box_xyxy") if box_valid else None,
            box_valid=box_valid and box is not None,
            box_clipped=_bool(c.get("box_clipped", False), f"{prefix}box_clipped"),
            box_outside_circle=_bool(
                c.get("box_outside_circle", False), f"{prefix}box_outside_circle"
            ),
            keypoints_uvz=(
                np.zeros((0, 3))
                if c.get("keypoints_uvz") is None
                else _array(
                    c["keypoints_uvz"], (-1, 3), f"{prefix}keypoints_uvz", nullable_items=True
                )
            ),
            markers_uv=(
                None
                if markers is None
                else _array(markers, (-1, 2), f"{prefix}markers_uv", nullable_items=True)
            ),
            markers_valid=(
                np.zeros(0, dtype=bool)
                if c.get("markers_valid") is None
                else _bools(c["markers_valid"], None, f"{prefix}markers_valid")
            ),
        )

    def to_json(self) -> dict[str, Any]:
        """The ``cams[c]`` JSON object (recordings/README.md)."""
        out = {
            "tip_uv": _json_floats(self.tip_uv),
            "tip_z": _scalar(self.tip_z),
            "tip_in_image": bool(self.tip_in_image),
            "cube_uv": _json_floats(self.cube_uv),
            "cube_valid": [bool(b) for b in self.cube_valid],
            "box_xyxy": None if self.box_xyxy is None else _json_floats(self.box_xyxy),
            "box_valid": bool(self.box_valid),
            "box_clipped": bool(self.box_clipped),
            "box_outside_circle": bool(self.box_outside_circle),
            "keypoints_uvz": _json_floats(self.keypoints_uvz.reshape(-1, 3)),
        }
        if self.markers_uv is not None:
            out["markers_uv"] = _json_floats(self.markers_uv.reshape(-1, 2))
            out["markers_valid"] = [bool(b) for b in self.markers_valid]
        return out


@dataclass(frozen=True, eq=False)
class FrameLabel:
    """One ``/labels`` message (``hmd.FrameLabel``): the label of one image pair.

    Attributes:
        frame_index: index of the image pair in the sequence.
        timestamp_ns: the frame's camera-clock time.
        vicon_timestamp_ns: the same time on the Vicon clock, or None.
        kept: the cleaning rules keep the frame.
        reasons: why it was dropped (``out_of_range``, ``vicon_lost``, ``reinit``); empty if kept.
        T_cam0_tip: (4, 4) float64 tip pose in cam0 (eq. 2), a rigid transform.
        T_vicon_cam0: (4, 4) float64 cam0 pose in the Vicon frame, or None.
        q_cam0_tip_xyzw: (4,) float64 the rotation of ``T_cam0_tip`` as (x, y, z, w), or None.
        ypr_cam0_tip_rad: (3,) float64 yaw, pitch, roll of ``T_cam0_tip``, or None.
        cams: (cam0, cam1) per-camera labels.
        visibility: (2,) float64 the share of the object visible in cam0 and cam1 where the
            source annotates it (HOT3D clips; NaN: not annotated in that camera), or None.
    """

    frame_index: int
    timestamp_ns: int
    kept: bool
    reasons: tuple[str, ...]
    T_cam0_tip: FloatArray
    cams: tuple[CameraLabel, ...]
    vicon_timestamp_ns: int | None = None
    T_vicon_cam0: FloatArray | None = None
    q_cam0_tip_xyzw: FloatArray | None = None
    ypr_cam0_tip_rad: FloatArray | None = None
    visibility: FloatArray | None = None

    @property
    def tip_cam0(self) -> FloatArray:
        """(3,) float64 labelled tip position in cam0, metres."""
        return self.T_cam0_tip[:3, 3].copy()

    def cam(self, c: int) -> CameraLabel | None:
        """The label in camera ``c``, or None when the record has none."""
        return self.cams[c] if 0 <= c < len(self.cams) else None

    def T_cam_tip(self, c: int, T_cam1_cam0: FloatArray) -> FloatArray:
        """(4, 4) tip pose in camera ``c`` (cam1 through the rig's ``T_cam1_cam0``)."""
        return self.T_cam0_tip if c == 0 else T_cam1_cam0 @ self.T_cam0_tip

    @classmethod
    def from_json(
        cls, obj: Any, *, path: str | Path | None = None, topic: str = "/labels"
    ) -> FrameLabel:
        """Parses and validates one message.

        Raises:
            RecordingError: a required field is missing, a value is malformed or not finite, or
                a transform is not rigid (names the file, topic, frame and field).
        """
        frame = obj.get("frame_index") if isinstance(obj, Mapping) else None
        try:
            o = _mapping(obj, "(record)")
            cams = _require(o, "cams")
            if not isinstance(cams, list | tuple) or len(cams) != 2:
                raise RecordFieldError("cams", f"expected 2 cameras, got {_show(cams)}")
            reasons = _require(o, "reasons")
            if not isinstance(reasons, list | tuple) or not all(
                isinstance(r, str) for r in reasons
            ):
                raise RecordFieldError(
                    "reasons", f"expected a list of strings, got {_show(reasons)}"
                )
            vts = o.get("vicon_timestamp_ns")
            q = o.get("q_cam0_tip_xyzw")
            ypr = o.get("ypr_cam0_tip_rad")
            return cls(
                frame_index=_int(_require(o, "frame_index"), "frame_index", minimum=0),
                timestamp_ns=_int(_require(o, "timestamp_ns"), "timestamp_ns", minimum=0),
                kept=_bool(_require(o, "kept"), "kept"),
                reasons=tuple(reasons),
                T_cam0_tip=_transform(_require(o, "T_cam0_tip"), "T_cam0_tip"),
                cams=tuple(
                    CameraLabel.from_json(c, prefix=f"cams[{i}].") for i, c in enumerate(cams)
                ),
                vicon_timestamp_ns=None if vts is None else _int(vts, "vicon_timestamp_ns"),
                T_vicon_cam0=_optional_transform(o.get("T_vicon_cam0"), "T_vicon_cam0"),
                q_cam0_tip_xyzw=_optional_array(q, (4,), "q_cam0_tip_xyzw"),
                ypr_cam0_tip_rad=_optional_array(ypr, (3,), "ypr_cam0_tip_rad"),
                visibility=(
                    None
                    if o.get("visibility") is None
                    else _array(o["visibility"], (2,), "visibility", nullable_items=True)
                ),
            )
        except RecordFieldError as exc:
            raise _wrap(exc, path=path, topic=topic, frame=frame) from None

    def to_json(self) -> dict[str, Any]:
        """The ``hmd.FrameLabel`` JSON object (recordings/README.md)."""
        out: dict[str, Any] = {
            "frame_index": int(self.frame_index),
            "timestamp_ns": int(self.timestamp_ns),
        }
        if self.vicon_timestamp_ns is not None:
            out["vicon_timestamp_ns"] = int(self.vicon_timestamp_ns)
        out["kept"] = bool(self.kept)
        out["reasons"] = list(self.reasons)
        out["T_cam0_tip"] = _T_list(self.T_cam0_tip)
        if self.T_vicon_cam0 is not None:
            out["T_vicon_cam0"] = _T_list(self.T_vicon_cam0)
        if self.q_cam0_tip_xyzw is not None:
            out["q_cam0_tip_xyzw"] = _json_floats(self.q_cam0_tip_xyzw)
        if self.ypr_cam0_tip_rad is not None:
            out["ypr_cam0_tip_rad"] = _json_floats(self.ypr_cam0_tip_rad)
        out["cams"] = [c.to_json() for c in self.cams]
        if self.visibility is not None:
            out["visibility"] = _json_floats(self.visibility)
        return out


# -- /pred/frame ------------------------------------------------------------------------------

#: ``tip_flag`` values: the lifting rule's flags ("" = valid).
TIP_FLAGS = LIFT_FLAGS

#: Per-camera decoded fields of a detection, by name prefix (``tip_uv0``, ``tip_z1``, ...).
_PER_CAM_SHAPES: dict[str, tuple[int, ...]] = {
    "tip_uv": (2,),
    "tip_z": (),
    "keypoints_uvz": (-1, 3),
    "q_xyzw": (4,),
    "ypr": (3,),
}


def _split_field(name: str) -> tuple[str, int] | None:
    """``"tip_uv1"`` -> ("tip_uv", 1); None for a field that is not per camera."""
    if name[-1:].isdigit() and name[:-1] in _PER_CAM_SHAPES:
        return name[:-1], int(name[-1])
    return None


@dataclass(frozen=True, eq=False)
class Detection:
    """One detection of a model in one frame (``detections[k]`` of ``hmd.Prediction``).

    Every pixel is in the recording's images (full resolution).

    Attributes:
        score: class probability in [0, 1].
        box_xyxy: (4,) float64 cam0 box, pixels, or None.
        anchor_index: index of the default box it was decoded from, or None.
        anchor_xyxy: (4,) float64 that default box in cam0, pixels, or None.
        tip_uv: camera index -> (2,) float64 decoded tip pixel.
        tip_z: camera index -> tip depth along that camera's z, metres.
        keypoints_uvz: camera index -> (K, 3) float64 keypoints (u, v px; z m).
        q_xyzw: camera index -> (4,) float64 decoded orientation (x, y, z, w) of the tip in that
            camera, for variants that regress one.
        ypr: camera index -> (3,) float64 decoded yaw, pitch, roll (Euler variant), rad.
        other_fields: the variant's other decoded fields (``bin``, ``yaw_bin``, ...), as stored.
        tip_cam0_xyz: (3,) float64 lifted tip in cam0, metres, or None.
        tip_flag: "" when the lifted tip passed the model's lifting rule
            (``inspector.geometry.lift``), else why not (``non_finite``, ``outside_fov``,
            ``behind_camera``, ``too_far``: the tip is not to be trusted, a miss); None when the
            record does not say (older files, variants without a 3D tip).
        q_cam0_tip_xyzw: (4,) float64 lifted orientation of the tip in cam0, or None.
        ypr_cam0_tip: (3,) float64 its yaw, pitch, roll, rad, or None.
        tip_cov_cam0: (3, 3) float64 covariance of ``tip_cam0_xyz``, m², or None (tracks only,
            ``inspector track``).
        rot_cov_cam0: (3, 3) float64 covariance of the orientation error ``dtheta`` in cam0
            (``R = Exp(dtheta) R_est``), rad², or None (tracks only).
    """

    score: float
    box_xyxy: FloatArray | None = None
    anchor_index: int | None = None
    anchor_xyxy: FloatArray | None = None
    tip_uv: Mapping[int, FloatArray] = field(default_factory=dict)
    tip_z: Mapping[int, float] = field(default_factory=dict)
    keypoints_uvz: Mapping[int, FloatArray] = field(default_factory=dict)
    q_xyzw: Mapping[int, FloatArray] = field(default_factory=dict)
    ypr: Mapping[int, FloatArray] = field(default_factory=dict)
    other_fields: Mapping[str, Any] = field(default_factory=dict)
    tip_cam0_xyz: FloatArray | None = None
    tip_flag: str | None = None
    q_cam0_tip_xyzw: FloatArray | None = None
    ypr_cam0_tip: FloatArray | None = None
    tip_cov_cam0: FloatArray | None = None
    rot_cov_cam0: FloatArray | None = None

    @classmethod
    def from_json(cls, obj: Any, prefix: str = "detections[]") -> Detection:
        """Parses one detection.

        Raises:
            RecordFieldError: a field is missing, malformed or not finite.
        """
        d = _mapping(obj, prefix)
        score = _number(_require(d, "score", f"{prefix}."), f"{prefix}.score")
        if not 0.0 <= score <= 1.0:
            raise RecordFieldError(f"{prefix}.score", f"expected a probability, got {score}")
        fields = _mapping(d.get("fields") or {}, f"{prefix}.fields")
        per_cam: dict[str, dict[int, Any]] = {k: {} for k in _PER_CAM_SHAPES}
        other: dict[str, Any] = {}
        for name, value in fields.items():
            split = _split_field(name)
            where = f"{prefix}.fields.{name}"
            if split is None:
                other[name] = value
            elif value is None:
                continue
            elif split[0] == "tip_z":
                per_cam["tip_z"][split[1]] = _number(value, where)
            else:
                per_cam[split[0]][split[1]] = _array(
                    value, _PER_CAM_SHAPES[split[0]], where, nullable_items=False
                )
        anchor = d.get("anchor_index")
        flag = d.get("tip_flag")
        if flag is not None and flag not in TIP_FLAGS:
            raise RecordFieldError(
                f"{prefix}.tip_flag", f"expected null or one of {TIP_FLAGS}, got {_show(flag)}"
            )
        return cls(
            score=score,
            box_xyxy=_optional_array(d.get("box_xyxy"), (4,), f"{prefix}.box_xyxy"),
            anchor_index=None if anchor is None else _int(anchor, f"{prefix}.anchor_index"),
            anchor_xyxy=_optional_array(d.get("anchor_xyxy"), (4,), f"{prefix}.anchor_xyxy"),
            tip_uv=_frozen(per_cam["tip_uv"]),
            tip_z=_frozen(per_cam["tip_z"]),
            keypoints_uvz=_frozen(per_cam["keypoints_uvz"]),
            q_xyzw=_frozen(per_cam["q_xyzw"]),
            ypr=_frozen(per_cam["ypr"]),
            other_fields=_frozen(other),
            tip_cam0_xyz=_optional_array(d.get("tip_cam0_xyz"), (3,), f"{prefix}.tip_cam0_xyz"),
            tip_flag=flag,
            q_cam0_tip_xyzw=_optional_array(
                d.get("q_cam0_tip_xyzw"), (4,), f"{prefix}.q_cam0_tip_xyzw"
            ),
            ypr_cam0_tip=_optional_array(d.get("ypr_cam0_tip"), (3,), f"{prefix}.ypr_cam0_tip"),
            tip_cov_cam0=_optional_covariance(d.get("tip_cov_cam0"), f"{prefix}.tip_cov_cam0"),
            rot_cov_cam0=_optional_covariance(d.get("rot_cov_cam0"), f"{prefix}.rot_cov_cam0"),
        )

    def fields_json(self) -> dict[str, Any]:
        """The ``fields`` object: decoded fields named as ``model/coders.py`` names them."""
        out: dict[str, Any] = {}
        for c, uv in sorted(self.tip_uv.items()):
            out[f"tip_uv{c}"] = _json_floats(uv)
        for c, z in sorted(self.tip_z.items()):
            out[f"tip_z{c}"] = float(z)
        for c, kp in sorted(self.keypoints_uvz.items()):
            out[f"keypoints_uvz{c}"] = _json_floats(kp)
        for c, q in sorted(self.q_xyzw.items()):
            out[f"q_xyzw{c}"] = _json_floats(q)
        for c, e in sorted(self.ypr.items()):
            out[f"ypr{c}"] = _json_floats(e)
        out.update(self.other_fields)
        return out

    def to_json(self) -> dict[str, Any]:
        """The ``detections[k]`` JSON object (recordings/README.md)."""
        out = {
            "score": float(self.score),
            "box_xyxy": None if self.box_xyxy is None else _json_floats(self.box_xyxy),
            "anchor_index": None if self.anchor_index is None else int(self.anchor_index),
            "anchor_xyxy": None if self.anchor_xyxy is None else _json_floats(self.anchor_xyxy),
            "fields": self.fields_json(),
            "tip_cam0_xyz": None if self.tip_cam0_xyz is None else _json_floats(self.tip_cam0_xyz),
            "tip_flag": self.tip_flag,
            "q_cam0_tip_xyzw": (
                None if self.q_cam0_tip_xyzw is None else _json_floats(self.q_cam0_tip_xyzw)
            ),
            "ypr_cam0_tip": None if self.ypr_cam0_tip is None else _json_floats(self.ypr_cam0_tip),
        }
        # Written only by tracks: a model's detections keep the 1.0 layout exactly.
        if self.tip_cov_cam0 is not None:
            out["tip_cov_cam0"] = _json_floats(self.tip_cov_cam0)
        if self.rot_cov_cam0 is not None:
            out["rot_cov_cam0"] = _json_floats(self.rot_cov_cam0)
        if self.tip_flag is None:  # absent = null (files written before the field existed)
            del out["tip_flag"]
        return out


#: Per-frame states of a track (``inspector.tracking.result`` says what each means).
TRACK_STATUSES = ("waiting", "initialised", "updated", "gated", "missed", "reinit", "lost")
#: ``causal``: each frame from the frames before it only; ``smoothed``: from the whole sequence.
TRACK_MODES = ("causal", "smoothed")
#: The motion model that carried the state to the frame.
TRACK_MOTIONS = ("imu", "constant_velocity")


@dataclass(frozen=True, eq=False)
class TrackInfo:
    """The tracker's account of one frame (``track`` of ``hmd.Prediction``, tracks only).

    Attributes:
        status: one of ``TRACK_STATUSES``: ``updated`` (a detection was fused), ``gated`` (the
            frame's detections were outliers), ``missed`` (no detection), ``initialised`` /
            ``reinit`` (the track starts / restarts here), ``waiting`` / ``lost`` (no pose).
        mode: ``causal`` or ``smoothed``.
        motion: ``imu`` or ``constant_velocity``.
        detection_index: index of the source frame's detection that was associated (fused, or
            nearest when gated), or None.
        mahalanobis_d2: its squared Mahalanobis distance to the prediction, or None.
        since_update_s: seconds since a detection was last fused, or None without a track.
    """

    status: str
    mode: str = "causal"
    motion: str = "imu"
    detection_index: int | None = None
    mahalanobis_d2: float | None = None
    since_update_s: float | None = None

    @classmethod
    def from_json(cls, obj: Any, prefix: str = "track") -> TrackInfo:
        """Parses the ``track`` object.

        Raises:
            RecordFieldError: a field is missing, malformed or not one of its values.
        """
        t = _mapping(obj, prefix)

        def choice(key: str, allowed: tuple[str, ...], default: str | None = None) -> str:
            v = t.get(key, default) if default is not None else _require(t, key, f"{prefix}.")
            if v not in allowed:
                raise RecordFieldError(
                    f"{prefix}.{key}", f"expected one of {', '.join(allowed)}, got {_show(v)}"
                )
            return str(v)

        det = t.get("detection_index")
        d2 = t.get("mahalanobis_d2")
        since = t.get("since_update_s")
        return cls(
            status=choice("status", TRACK_STATUSES),
            mode=choice("mode", TRACK_MODES, "causal"),
            motion=choice("motion", TRACK_MOTIONS, "imu"),
            detection_index=None
            if det is None
            else _int(det, f"{prefix}.detection_index", minimum=0),
            mahalanobis_d2=None if d2 is None else _number(d2, f"{prefix}.mahalanobis_d2"),
            since_update_s=None if since is None else _number(since, f"{prefix}.since_update_s"),
        )

    def to_json(self) -> dict[str, Any]:
        """The ``track`` JSON object (recordings/README.md, "Tracks")."""
        return {
            "status": self.status,
            "mode": self.mode,
            "motion": self.motion,
            "detection_index": self.detection_index,
            "mahalanobis_d2": _scalar(self.mahalanobis_d2)
            if self.mahalanobis_d2 is not None
            else None,
            "since_update_s": _scalar(self.since_update_s)
            if self.since_update_s is not None
            else None,
        }


@dataclass(frozen=True, eq=False)
class PredictionFrame:
    """One ``/pred/frame`` message (``hmd.Prediction``): a model's output for one frame.

    Attributes:
        frame_index: index of the image pair in the sequence.
        timestamp_ns: the frame's camera-clock time (the message's log time).
        detections: top-k after NMS by decreasing score; ``detections[0]`` is the prediction.
        track: the tracker's account of the frame (``inspector track`` files), or None.
    """

    frame_index: int
    timestamp_ns: int
    detections: tuple[Detection, ...] = ()
    track: TrackInfo | None = None

    @property
    def best(self) -> Detection | None:
        """The top detection, or None when the model returned nothing."""
        return self.detections[0] if self.detections else None

    @property
    def score(self) -> float:
        """The best detection's score (0 when none)."""
        return self.detections[0].score if self.detections else 0.0

    @classmethod
    def from_json(
        cls,
        obj: Any,
        *,
        timestamp_ns: int | None = None,
        path: str | Path | None = None,
        topic: str = "/pred/frame",
    ) -> PredictionFrame:
        """Parses and validates one message.

        Args:
            obj: the JSON object.
            timestamp_ns: the message's log time, used when the record has no ``timestamp_ns``.
            path, topic: named in errors.

        Raises:
            RecordingError: a required field is missing, a value is malformed or not finite.
        """
        frame = obj.get("frame_index") if isinstance(obj, Mapping) else None
        try:
            o = _mapping(obj, "(record)")
            dets = _require(o, "detections")
            if not isinstance(dets, list | tuple):
                raise RecordFieldError("detections", f"expected a list, got {_show(dets)}")
            parsed = [Detection.from_json(d, f"detections[{i}]") for i, d in enumerate(dets)]
            ts = o.get("timestamp_ns", timestamp_ns)
            if ts is None:
                raise RecordFieldError("timestamp_ns", "missing (required by the format)")
            track = o.get("track")
            return cls(
                frame_index=_int(_require(o, "frame_index"), "frame_index", minimum=0),
                timestamp_ns=_int(ts, "timestamp_ns", minimum=0),
                detections=tuple(sorted(parsed, key=lambda d: -d.score)),
                track=None if track is None else TrackInfo.from_json(track),
            )
        except RecordFieldError as exc:
            raise _wrap(exc, path=path, topic=topic, frame=frame) from None

    def to_json(self) -> dict[str, Any]:
        """The ``hmd.Prediction`` JSON object: the best detection's fields at the top level."""
        dets = [d.to_json() for d in self.detections]
        top = dets[0] if dets else None
        rec: dict[str, Any] = {
            "frame_index": int(self.frame_index),
            "timestamp_ns": int(self.timestamp_ns),
            "score": top["score"] if top else 0.0,
            "box_xyxy": top["box_xyxy"] if top else None,
            "anchor_index": top["anchor_index"] if top else None,
        }
        for c in (0, 1):
            rec[f"tip_uv{c}"] = top["fields"].get(f"tip_uv{c}") if top else None
            rec[f"tip_z{c}"] = top["fields"].get(f"tip_z{c}") if top else None
        for key in ("tip_cam0_xyz", "tip_flag", "q_cam0_tip_xyzw", "ypr_cam0_tip"):
            if key != "tip_flag" or (top and "tip_flag" in top):
                rec[key] = top[key] if top else None
        rec["detections"] = dets
        if self.track is not None:
            rec["track"] = self.track.to_json()
        return rec

"""Typed records of the two per-frame JSON topics: ``/labels`` and ``/pred/frame``.

One class per record, with ``from_json`` (validating: types, shapes, finite numbers, rigid
transforms) and ``to_json`` (the exact layout of recordings/README.md). Every reader of labels or
predictions goes through these classes (``SequenceReader.labels`` / ``SequenceReader.predictions``),
so no module indexes a record dict by field name and a malformed or non-finite value is refused in
one place, naming the file, topic, frame and field.

This module holds the label records and re-exports the prediction records
(:mod:`inspector.recording.prediction_records`); the field parsers they share are
:mod:`inspector.recording.record_fields`.

Conventions: pixels at the recording's resolution (u right, v down, integer values at pixel
centres); metres; a point the camera model cannot produce is ``null`` on the wire and NaN here.
JSON has no NaN or infinity, but Python's ``json`` module reads the tokens ``NaN`` and
``Infinity``: such a value is refused, never read as a number.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import record_fields as rf
from .prediction_records import (
    TRACK_MODES,
    TRACK_MOTIONS,
    TRACK_STATUSES,
    Detection,
    PredictionFrame,
    TrackInfo,
)
from .record_fields import BoolArray, FloatArray, RecordFieldError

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


# -- /labels ------------------------------------------------------------------------------------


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
        c = rf.mapping(obj, prefix.rstrip(".") or "cams[]")
        tip_uv = c.get("tip_uv")
        box = c.get("box_xyxy")
        box_valid = rf.boolean(c.get("box_valid", box is not None), f"{prefix}box_valid")
        cube_uv = c.get("cube_uv")
        markers = c.get("markers_uv")
        return cls(
            tip_uv=(
                np.full(2, np.nan)
                if tip_uv is None
                else rf.array(tip_uv, (2,), f"{prefix}tip_uv", nullable_items=True)
            ),
            tip_z=rf.finite_or_nan(c.get("tip_z"), f"{prefix}tip_z"),
            tip_in_image=rf.boolean(c.get("tip_in_image", False), f"{prefix}tip_in_image"),
            cube_uv=(
                np.full((8, 2), np.nan)
                if cube_uv is None
                else rf.array(cube_uv, (8, 2), f"{prefix}cube_uv", nullable_items=True)
            ),
            cube_valid=(
                np.zeros(8, dtype=bool)
                if c.get("cube_valid") is None
                else rf.bools(c["cube_valid"], 8, f"{prefix}cube_valid")
            ),
            box_xyxy=rf.optional_array(box, (4,), f"{prefix}box_xyxy") if box_valid else None,
            box_valid=box_valid and box is not None,
            box_clipped=rf.boolean(c.get("box_clipped", False), f"{prefix}box_clipped"),
            box_outside_circle=rf.boolean(
                c.get("box_outside_circle", False), f"{prefix}box_outside_circle"
            ),
            keypoints_uvz=(
                np.zeros((0, 3))
                if c.get("keypoints_uvz") is None
                else rf.array(
                    c["keypoints_uvz"], (-1, 3), f"{prefix}keypoints_uvz", nullable_items=True
                )
            ),
            markers_uv=(
                None
                if markers is None
                else rf.array(markers, (-1, 2), f"{prefix}markers_uv", nullable_items=True)
            ),
            markers_valid=(
                np.zeros(0, dtype=bool)
                if c.get("markers_valid") is None
                else rf.bools(c["markers_valid"], None, f"{prefix}markers_valid")
            ),
        )

    def to_json(self) -> dict[str, Any]:
        """The ``cams[c]`` JSON object (recordings/README.md)."""
        out = {
            "tip_uv": rf.json_floats(self.tip_uv),
            "tip_z": rf.scalar(self.tip_z),
            "tip_in_image": bool(self.tip_in_image),
            "cube_uv": rf.json_floats(self.cube_uv),
            "cube_valid": [bool(b) for b in self.cube_valid],
            "box_xyxy": None if self.box_xyxy is None else rf.json_floats(self.box_xyxy),
            "box_valid": bool(self.box_valid),
            "box_clipped": bool(self.box_clipped),
            "box_outside_circle": bool(self.box_outside_circle),
            "keypoints_uvz": rf.json_floats(self.keypoints_uvz.reshape(-1, 3)),
        }
        if self.markers_uv is not None:
            out["markers_uv"] = rf.json_floats(self.markers_uv.reshape(-1, 2))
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
            o = rf.mapping(obj, "(record)")
            cams = rf.require(o, "cams")
            if not isinstance(cams, list | tuple) or len(cams) != 2:
                raise RecordFieldError("cams", f"expected 2 cameras, got {rf.show(cams)}")
            reasons = rf.require(o, "reasons")
            if not isinstance(reasons, list | tuple) or not all(
                isinstance(r, str) for r in reasons
            ):
                raise RecordFieldError(
                    "reasons", f"expected a list of strings, got {rf.show(reasons)}"
                )
            vts = o.get("vicon_timestamp_ns")
            q = o.get("q_cam0_tip_xyzw")
            ypr = o.get("ypr_cam0_tip_rad")
            return cls(
                frame_index=rf.integer(rf.require(o, "frame_index"), "frame_index", minimum=0),
                timestamp_ns=rf.integer(rf.require(o, "timestamp_ns"), "timestamp_ns", minimum=0),
                kept=rf.boolean(rf.require(o, "kept"), "kept"),
                reasons=tuple(reasons),
                T_cam0_tip=rf.transform(rf.require(o, "T_cam0_tip"), "T_cam0_tip"),
                cams=tuple(
                    CameraLabel.from_json(c, prefix=f"cams[{i}].") for i, c in enumerate(cams)
                ),
                vicon_timestamp_ns=None if vts is None else rf.integer(vts, "vicon_timestamp_ns"),
                T_vicon_cam0=rf.optional_transform(o.get("T_vicon_cam0"), "T_vicon_cam0"),
                q_cam0_tip_xyzw=rf.optional_array(q, (4,), "q_cam0_tip_xyzw"),
                ypr_cam0_tip_rad=rf.optional_array(ypr, (3,), "ypr_cam0_tip_rad"),
                visibility=(
                    None
                    if o.get("visibility") is None
                    else rf.array(o["visibility"], (2,), "visibility", nullable_items=True)
                ),
            )
        except RecordFieldError as exc:
            raise rf.wrap(exc, path=path, topic=topic, frame=frame) from None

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
        out["T_cam0_tip"] = rf.T_list(self.T_cam0_tip)
        if self.T_vicon_cam0 is not None:
            out["T_vicon_cam0"] = rf.T_list(self.T_vicon_cam0)
        if self.q_cam0_tip_xyzw is not None:
            out["q_cam0_tip_xyzw"] = rf.json_floats(self.q_cam0_tip_xyzw)
        if self.ypr_cam0_tip_rad is not None:
            out["ypr_cam0_tip_rad"] = rf.json_floats(self.ypr_cam0_tip_rad)
        out["cams"] = [c.to_json() for c in self.cams]
        if self.visibility is not None:
            out["visibility"] = rf.json_floats(self.visibility)
        return out

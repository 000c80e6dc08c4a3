"""JSON schemas of the JSON channels, one per topic (recordings/README.md lists the fields).

Each JSON channel of a recording stores its schema (JSON Schema, draft 2020-12) as the MCAP
channel's schema, with ``encoding = "jsonschema"``, so Foxglove can show the fields and other tools
can validate them. :func:`schema_for_topic` picks the schema of a topic; topics without a
registered schema get the generic ``hmd.Json`` (any JSON object).

The writer checks each message cheaply against its schema: it must be a JSON object holding every
``required`` top-level field. Full JSON-Schema validation is left to tools that want it.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from . import schema as s

__all__ = ["GENERIC", "JsonSchema", "missing_fields", "schema_for_topic"]

_DRAFT = "https://json-schema.org/draft/2020-12/schema"


@dataclass(frozen=True)
class JsonSchema:
    """A named JSON schema of a JSON channel.

    Attributes:
        name: schema name stored in the MCAP Schema record, e.g. ``hmd.Imu``.
        schema: the JSON Schema document (a dict).
    """

    name: str
    schema: Mapping[str, Any] = field(hash=False, compare=False)

    @property
    def required(self) -> tuple[str, ...]:
        return tuple(self.schema.get("required", ()))

    def encode(self) -> bytes:
        """The schema document as stored in the MCAP Schema record (UTF-8 JSON)."""
        return json.dumps(dict(self.schema), sort_keys=True, separators=(",", ":")).encode()


def _num_array(n: int | None = None, desc: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {"type": "array", "items": {"type": "number"}}
    if n is not None:
        out["minItems"] = n
        out["maxItems"] = n
    if desc:
        out["description"] = desc
    return out


def _obj(name: str, desc: str, props: dict[str, Any], required: list[str]) -> JsonSchema:
    return JsonSchema(
        name,
        {
            "$schema": _DRAFT,
            "title": name,
            "description": desc,
            "type": "object",
            "properties": props,
            "required": required,
            "additionalProperties": True,
        },
    )


_T16 = _num_array(16, "4x4 rigid transform T_<to>_<from>, row-major, metres")
_UV = _num_array(2, "pixel coordinates (u, v), origin at the top-left pixel's centre")

VICON_STATUS = _obj(
    "hmd.ViconStatus",
    "Tracking state of a Vicon subject, written when it changes (Vicon clock).",
    {
        "subject": {"type": "string", "enum": ["headset", "controller"]},
        "tracked": {"type": "boolean"},
    },
    ["subject", "tracked"],
)

IMU = _obj(
    "hmd.Imu",
    "One IMU sample (camera clock). /imu/headset in the cam0 frame, /imu/controller in tip.",
    {
        "gyro_rad_s": _num_array(3, "angular velocity, rad/s"),
        "accel_m_s2": _num_array(3, "specific force, m/s^2"),
    },
    ["gyro_rad_s", "accel_m_s2"],
)

TRUTH_FRAME = _obj(
    "hmd.TruthFrame",
    "Simulator truth for one camera frame (camera clock). Never read by the labeller.",
    {
        "frame_index": {"type": "integer", "minimum": 0},
        "T_cam0_tip": _T16,
        "T_vicon_headset": _T16,
        "vicon_state": {"type": "string", "enum": ["ok", "lost", "reinit", "gross"]},
        "markers": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {
                    "uv0": _UV,
                    "visible0": {"type": "boolean"},
                    "uv1": _UV,
                    "visible1": {"type": "boolean"},
                },
            },
        },
        "hand_in_view0": {"type": "boolean"},
        "hand_in_view1": {"type": "boolean"},
        "lighting": {"type": "string"},
    },
    ["frame_index", "T_cam0_tip"],
)

_CAM_LABEL = {
    "type": "object",
    "properties": {
        "tip_uv": _UV,
        "tip_z": {"type": "number", "description": "depth of the tip along the camera z, m"},
        "tip_in_image": {"type": "boolean"},
        "cube_uv": {"type": "array", "items": _UV, "minItems": 8, "maxItems": 8},
        "cube_valid": {"type": "array", "items": {"type": "boolean"}},
        "box_xyxy": {**_num_array(4, "2D box x0, y0, x1, y1, pixels"), "type": ["array", "null"]},
        "box_clipped": {"type": "boolean"},
        "box_outside_circle": {"type": "boolean"},
        "keypoints_uvz": {"type": "array", "items": _num_array(3)},
        "markers_uv": {"type": "array", "items": _UV},
    },
}

FRAME_LABEL = _obj(
    "hmd.FrameLabel",
    "Label of one image pair (camera clock); frame_index is the index of the pair.",
    {
        "frame_index": {"type": "integer", "minimum": 0},
        "timestamp_ns": {"type": "integer"},
        "kept": {"type": "boolean"},
        "reasons": {"type": "array", "items": {"type": "string"}},
        "T_cam0_tip": _T16,
        "T_vicon_cam0": _T16,
        "cams": {"type": "array", "items": _CAM_LABEL, "minItems": 2, "maxItems": 2},
        "visibility": {
            "type": ["array", "null"],
            "items": {"type": "number"},
            "description": "inspector import-hot3d (1.2): HOT3D's visible fraction in cam0, cam1",
        },
    },
    ["frame_index", "timestamp_ns", "kept", "reasons", "T_cam0_tip", "cams"],
)

_NUM_OR_NULL = {"type": ["number", "null"]}
_ARR_OR_NULL = {"type": ["array", "null"], "items": {"type": "number"}}

PREDICTION = _obj(
    "hmd.Prediction",
    "A model's output for one frame of a sequence, logged at that frame's timestamp (camera "
    "clock), pixels in the sequence's images. The layout is the model package's "
    "(model/predict.py); recordings/README.md lists it.",
    {
        "frame_index": {"type": "integer", "minimum": 0},
        "timestamp_ns": {"type": "integer"},
        "score": {"type": "number"},
        "box_xyxy": _ARR_OR_NULL,
        "anchor_index": {"type": ["integer", "null"]},
        "tip_uv0": _ARR_OR_NULL,
        "tip_z0": _NUM_OR_NULL,
        "tip_uv1": _ARR_OR_NULL,
        "tip_z1": _NUM_OR_NULL,
        "tip_cam0_xyz": _ARR_OR_NULL,
        "q_cam0_tip_xyzw": _ARR_OR_NULL,
        "ypr_cam0_tip": _ARR_OR_NULL,
        "detections": {"type": "array", "items": {"type": "object"}},
    },
    ["frame_index"],
)

#: Any JSON object: the schema of topics without a registered one.
GENERIC = JsonSchema(
    "hmd.Json",
    {"$schema": _DRAFT, "title": "hmd.Json", "description": "Any JSON object.", "type": "object"},
)

_BY_TOPIC: dict[str, JsonSchema] = {
    s.TOPIC_VICON_STATUS: VICON_STATUS,
    s.TOPIC_IMU_HEADSET: IMU,
    s.TOPIC_IMU_CONTROLLER: IMU,
    s.TOPIC_TRUTH_FRAME: TRUTH_FRAME,
    s.TOPIC_LABELS: FRAME_LABEL,
    s.TOPIC_PRED_FRAME: PREDICTION,
}

#: Every registered schema by name.
SCHEMAS: dict[str, JsonSchema] = {js.name: js for js in (*_BY_TOPIC.values(), GENERIC)}


def schema_for_topic(topic: str) -> JsonSchema:
    """The registered schema of ``topic``; ``/imu/*`` topics share ``hmd.Imu``; else ``GENERIC``."""
    if topic in _BY_TOPIC:
        return _BY_TOPIC[topic]
    if topic.startswith("/imu/"):
        return IMU
    return GENERIC


def missing_fields(js: JsonSchema, obj: Mapping[str, Any]) -> list[str]:
    """Required top-level fields of ``js`` absent from ``obj``."""
    return [k for k in js.required if k not in obj]

"""Typed records of ``/pred/frame``: a frame's detections, and a track's state where the file is
a track (:mod:`inspector.recording.records` re-exports them).

``from_json`` validates (types, shapes, finite numbers, symmetric covariances) and names the
file, topic, frame and field of a bad value; ``to_json`` writes the exact layout of
recordings/README.md.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from inspector.geometry.lift import LIFT_FLAGS

from . import record_fields as rf
from .record_fields import FloatArray, RecordFieldError

__all__ = [
    "TIP_FLAGS",
    "TRACK_MODES",
    "TRACK_MOTIONS",
    "TRACK_STATUSES",
    "Detection",
    "PredictionFrame",
    "TrackInfo",
]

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
        d = rf.mapping(obj, prefix)
        score = rf.number(rf.require(d, "score", f"{prefix}."), f"{prefix}.score")
        if not 0.0 <= score <= 1.0:
            raise RecordFieldError(f"{prefix}.score", f"expected a probability, got {score}")
        fields = rf.mapping(d.get("fields") or {}, f"{prefix}.fields")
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
                per_cam["tip_z"][split[1]] = rf.number(value, where)
            else:
                per_cam[split[0]][split[1]] = rf.array(
                    value, _PER_CAM_SHAPES[split[0]], where, nullable_items=False
                )
        anchor = d.get("anchor_index")
        flag = d.get("tip_flag")
        if flag is not None and flag not in TIP_FLAGS:
            raise RecordFieldError(
                f"{prefix}.tip_flag", f"expected null or one of {TIP_FLAGS}, got {rf.show(flag)}"
            )
        return cls(
            score=score,
            box_xyxy=rf.optional_array(d.get("box_xyxy"), (4,), f"{prefix}.box_xyxy"),
            anchor_index=None if anchor is None else rf.integer(anchor, f"{prefix}.anchor_index"),
            anchor_xyxy=rf.optional_array(d.get("anchor_xyxy"), (4,), f"{prefix}.anchor_xyxy"),
            tip_uv=rf.frozen(per_cam["tip_uv"]),
            tip_z=rf.frozen(per_cam["tip_z"]),
            keypoints_uvz=rf.frozen(per_cam["keypoints_uvz"]),
            q_xyzw=rf.frozen(per_cam["q_xyzw"]),
            ypr=rf.frozen(per_cam["ypr"]),
            other_fields=rf.frozen(other),
            tip_cam0_xyz=rf.optional_array(d.get("tip_cam0_xyz"), (3,), f"{prefix}.tip_cam0_xyz"),
            tip_flag=flag,
            q_cam0_tip_xyzw=rf.optional_array(
                d.get("q_cam0_tip_xyzw"), (4,), f"{prefix}.q_cam0_tip_xyzw"
            ),
            ypr_cam0_tip=rf.optional_array(d.get("ypr_cam0_tip"), (3,), f"{prefix}.ypr_cam0_tip"),
            tip_cov_cam0=rf.optional_covariance(d.get("tip_cov_cam0"), f"{prefix}.tip_cov_cam0"),
            rot_cov_cam0=rf.optional_covariance(d.get("rot_cov_cam0"), f"{prefix}.rot_cov_cam0"),
        )

    def fields_json(self) -> dict[str, Any]:
        """The ``fields`` object: decoded fields named as ``model/coders.py`` names them."""
        out: dict[str, Any] = {}
        for c, uv in sorted(self.tip_uv.items()):
            out[f"tip_uv{c}"] = rf.json_floats(uv)
        for c, z in sorted(self.tip_z.items()):
            out[f"tip_z{c}"] = float(z)
        for c, kp in sorted(self.keypoints_uvz.items()):
            out[f"keypoints_uvz{c}"] = rf.json_floats(kp)
        for c, q in sorted(self.q_xyzw.items()):
            out[f"q_xyzw{c}"] = rf.json_floats(q)
        for c, e in sorted(self.ypr.items()):
            out[f"ypr{c}"] = rf.json_floats(e)
        out.update(self.other_fields)
        return out

    def to_json(self) -> dict[str, Any]:
        """The ``detections[k]`` JSON object (recordings/README.md)."""
        out = {
            "score": float(self.score),
            "box_xyxy": None if self.box_xyxy is None else rf.json_floats(self.box_xyxy),
            "anchor_index": None if self.anchor_index is None else int(self.anchor_index),
            "anchor_xyxy": None if self.anchor_xyxy is None else rf.json_floats(self.anchor_xyxy),
            "fields": self.fields_json(),
            "tip_cam0_xyz": None
            if self.tip_cam0_xyz is None
            else rf.json_floats(self.tip_cam0_xyz),
            "tip_flag": self.tip_flag,
            "q_cam0_tip_xyzw": (
                None if self.q_cam0_tip_xyzw is None else rf.json_floats(self.q_cam0_tip_xyzw)
            ),
            "ypr_cam0_tip": None
            if self.ypr_cam0_tip is None
            else rf.json_floats(self.ypr_cam0_tip),
        }
        # Written only by tracks: a model's detections keep the 1.0 layout exactly.
        if self.tip_cov_cam0 is not None:
            out["tip_cov_cam0"] = rf.json_floats(self.tip_cov_cam0)
        if self.rot_cov_cam0 is not None:
            out["rot_cov_cam0"] = rf.json_floats(self.rot_cov_cam0)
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
        t = rf.mapping(obj, prefix)

        def choice(key: str, allowed: tuple[str, ...], default: str | None = None) -> str:
            v = t.get(key, default) if default is not None else rf.require(t, key, f"{prefix}.")
            if v not in allowed:
                raise RecordFieldError(
                    f"{prefix}.{key}", f"expected one of {', '.join(allowed)}, got {rf.show(v)}"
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
            else rf.integer(det, f"{prefix}.detection_index", minimum=0),
            mahalanobis_d2=None if d2 is None else rf.number(d2, f"{prefix}.mahalanobis_d2"),
            since_update_s=None if since is None else rf.number(since, f"{prefix}.since_update_s"),
        )

    def to_json(self) -> dict[str, Any]:
        """The ``track`` JSON object (recordings/README.md, "Tracks")."""
        return {
            "status": self.status,
            "mode": self.mode,
            "motion": self.motion,
            "detection_index": self.detection_index,
            "mahalanobis_d2": rf.scalar(self.mahalanobis_d2)
            if self.mahalanobis_d2 is not None
            else None,
            "since_update_s": rf.scalar(self.since_update_s)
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
            o = rf.mapping(obj, "(record)")
            dets = rf.require(o, "detections")
            if not isinstance(dets, list | tuple):
                raise RecordFieldError("detections", f"expected a list, got {rf.show(dets)}")
            parsed = [Detection.from_json(d, f"detections[{i}]") for i, d in enumerate(dets)]
            ts = o.get("timestamp_ns", timestamp_ns)
            if ts is None:
                raise RecordFieldError("timestamp_ns", "missing (required by the format)")
            track = o.get("track")
            return cls(
                frame_index=rf.integer(rf.require(o, "frame_index"), "frame_index", minimum=0),
                timestamp_ns=rf.integer(ts, "timestamp_ns", minimum=0),
                detections=tuple(sorted(parsed, key=lambda d: -d.score)),
                track=None if track is None else TrackInfo.from_json(track),
            )
        except RecordFieldError as exc:
            raise rf.wrap(exc, path=path, topic=topic, frame=frame) from None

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

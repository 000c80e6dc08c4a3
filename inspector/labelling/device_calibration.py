"""Headset camera calibrations in the layouts real devices ship, read into a ``StereoRig``.

Three layouts are read directly (``read_rig`` picks by content):

- ours: ``{"rig": StereoRig.to_dict()}`` or the rig dict itself (``calibration.json``; cameras of
  model ``kannala_brandt`` or ``fisheye624``);
- Project Aria MPS online calibration (``mps/slam/online_calibration.jsonl``): one JSON object per
  line, ``CameraCalibrations[]`` with ``Label``, ``Projection {"Name": "FisheyeRadTanThinPrism",
  "Params": [f, cx, cy, k0..k5, p0, p1, s0..s3]}`` and ``T_Device_Camera {"Translation",
  "UnitQuaternion": [w, [x, y, z]]}``. The file has no image size: Aria's SLAM cameras are
  640x480 (``ARIA_IMAGE_SIZES``);
- Quest 3 ``camera_models.json`` (HOT3D): a list of ``{"label", "imageWidth", "imageHeight",
  "projectionModelType": "CameraModelType.FISHEYE624", "projectionParams": [fx, fy, cx, cy,
  k0..k5, p0, p1, s0..s3], "T_Device_Camera": {"translation_xyz", "quaternion_wxyz"}}``;

and HOT3D-Clips' per-frame ``cameras.json`` (``cameras_from_hot3d_clip``).

``cam0`` is ``camera-slam-left`` and ``cam1`` ``camera-slam-right``; ``T_cam0_cam1 =
inv(T_device_cam0) @ T_device_cam1``. Quaternions must be unit (within ``QUATERNION_NORM_TOL``):
a non-unit one means a mis-read file, and is refused rather than normalised. The files state no
valid field of view that can be trusted (HOT3D's own loader overrides ``max_solid_angle``), so
``theta_max`` is derived (``geometry.fisheye624.default_theta_max``).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from inspector.errors import InputError
from inspector.geometry import (
    CameraModelError,
    Fisheye624Camera,
    StereoRig,
    T_from_q_wxyz_t,
    se3_inverse,
)

__all__ = [
    "ARIA_IMAGE_SIZES",
    "CAM0_LABEL",
    "CAM1_LABEL",
    "QUATERNION_NORM_TOL",
    "DeviceCamera",
    "cameras_from_hot3d_clip",
    "check_unit_quaternion",
    "pose_from_wxyz_json",
    "read_rig",
    "rig_from_cameras",
]

FloatArray = NDArray[np.float64]

CAM0_LABEL = "camera-slam-left"
CAM1_LABEL = "camera-slam-right"
#: Native image sizes of Aria's cameras, (width, height), by label (the JSONL states none).
ARIA_IMAGE_SIZES = {"camera-slam-left": (640, 480), "camera-slam-right": (640, 480)}
#: Largest accepted | |q| - 1 | of a stored quaternion (6-decimal rounding stays below 1e-5).
QUATERNION_NORM_TOL = 1e-4
_FISHEYE624_NAMES = ("FisheyeRadTanThinPrism", "CameraModelType.FISHEYE624", "FISHEYE624")


@dataclass(frozen=True)
class DeviceCamera:
    """One camera of a device calibration.

    Attributes:
        label: the device's name for it (``camera-slam-left``...).
        camera: its Fisheye624 model.
        T_device_camera: (4, 4) float64, camera points into the device frame, metres.
    """

    label: str
    camera: Fisheye624Camera
    T_device_camera: FloatArray


def check_unit_quaternion(q: Sequence[Any], *, path: Path, field: str) -> FloatArray:
    """(4,) float64 from a stored quaternion, refusing one that is not unit.

    Raises:
        InputError: not 4 finite numbers, or a norm off 1 by more than ``QUATERNION_NORM_TOL``.
    """
    try:
        arr = np.asarray(q, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"expected 4 numbers, got {q!r}", path=path, field=field) from None
    if arr.shape != (4,) or not np.all(np.isfinite(arr)):
        raise InputError(f"expected 4 finite numbers, got {q!r}", path=path, field=field)
    norm = float(np.linalg.norm(arr))
    if abs(norm - 1.0) > QUATERNION_NORM_TOL:
        raise InputError(
            f"quaternion has norm {norm:.6g}: expected a unit quaternion (|q| = 1 within "
            f"{QUATERNION_NORM_TOL:g}); it is not normalised silently, check the file",
            path=path,
            field=field,
        )
    return arr


def _translation(t: Any, *, path: Path, field: str) -> FloatArray:
    try:
        arr = np.asarray(t, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        arr = np.zeros(0)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise InputError(f"expected 3 finite numbers (metres), got {t!r}", path=path, field=field)
    return arr


def pose_from_wxyz_json(d: Any, *, path: Path, field: str) -> FloatArray:
    """(4, 4) float64 from HOT3D's ``{"quaternion_wxyz": [w, x, y, z], "translation_xyz": [x, y,
    z]}`` (metres), the quaternion checked to be unit (``check_unit_quaternion``)."""
    if not isinstance(d, Mapping):
        raise InputError("expected {quaternion_wxyz, translation_xyz}", path=path, field=field)
    q = check_unit_quaternion(
        _need(d, "quaternion_wxyz", path=path, field=f"{field}."),
        path=path,
        field=f"{field}.quaternion_wxyz",
    )
    t = _translation(
        _need(d, "translation_xyz", path=path, field=f"{field}."),
        path=path,
        field=f"{field}.translation_xyz",
    )
    return T_from_q_wxyz_t(q, t)


def _need(d: Any, key: str, *, path: Path, field: str) -> Any:
    if not isinstance(d, Mapping) or key not in d:
        raise InputError("missing", path=path, field=f"{field}{key}")
    return d[key]


_LAYOUT_PARAMS = {
    15: "f, cx, cy, k0..k5, p0, p1, s0..s3",
    16: "fx, fy, cx, cy, k0..k5, p0, p1, s0..s3",
}


def _camera(
    label: str,
    params: Any,
    width: Any,
    height: Any,
    *,
    path: Path,
    field: str,
    count: int,
) -> Fisheye624Camera:
    """A camera from a parameter vector (``field`` names it) that this layout always stores with
    ``count`` numbers."""
    if not isinstance(params, list) or len(params) != count:
        got = len(params) if isinstance(params, list) else repr(params)
        raise InputError(
            f"camera {label!r}: Fisheye624 in this layout has {count} parameters "
            f"({_LAYOUT_PARAMS[count]}), got {got}",
            path=path,
            field=field,
        )
    try:
        return Fisheye624Camera.from_params(int(width), int(height), params)
    except (CameraModelError, TypeError, ValueError) as exc:
        detail = exc.detail if isinstance(exc, CameraModelError) else str(exc)
        raise InputError(f"camera {label!r}: {detail}", path=path, field=field) from None


def _aria_cameras(path: Path, line_no: int, record: Mapping[str, Any]) -> list[DeviceCamera]:
    cams = _need(record, "CameraCalibrations", path=path, field=f"line {line_no}: ")
    if not isinstance(cams, list):
        raise InputError("expected a list", path=path, field=f"line {line_no}: CameraCalibrations")
    out = []
    for i, c in enumerate(cams):
        where = f"line {line_no}: CameraCalibrations[{i}]."
        label = str(_need(c, "Label", path=path, field=where))
        if label not in ARIA_IMAGE_SIZES:
            continue  # the RGB camera and others: not part of the stereo pair
        proj = _need(c, "Projection", path=path, field=where)
        name = proj.get("Name") if isinstance(proj, Mapping) else None
        if name not in _FISHEYE624_NAMES:
            raise InputError(
                f"camera {label!r}: projection {name!r}, expected FisheyeRadTanThinPrism",
                path=path,
                field=f"{where}Projection.Name",
            )
        params = _need(proj, "Params", path=path, field=f"{where}Projection.")
        w, h = ARIA_IMAGE_SIZES[label]
        cam = _camera(label, params, w, h, path=path, field=f"{where}Projection.Params", count=15)
        T = _need(c, "T_Device_Camera", path=path, field=where)
        uq = _need(T, "UnitQuaternion", path=path, field=f"{where}T_Device_Camera.")
        if not (isinstance(uq, list) and len(uq) == 2 and isinstance(uq[1], list)):
            raise InputError(
                f"expected [w, [x, y, z]], got {uq!r}",
                path=path,
                field=f"{where}T_Device_Camera.UnitQuaternion",
            )
        q_wxyz = check_unit_quaternion(
            [uq[0], *uq[1]], path=path, field=f"{where}T_Device_Camera.UnitQuaternion"
        )
        t = _translation(
            _need(T, "Translation", path=path, field=f"{where}T_Device_Camera."),
            path=path,
            field=f"{where}T_Device_Camera.Translation",
        )
        out.append(DeviceCamera(label, cam, T_from_q_wxyz_t(q_wxyz, t)))
    return out


def _read_aria_jsonl(path: Path, *, at_us: int | None) -> list[DeviceCamera]:
    records: list[tuple[int, dict]] = []
    for line_no, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except ValueError as exc:
            raise InputError(f"line {line_no}: not JSON ({exc})", path=path) from None
        if not isinstance(rec, dict):
            raise InputError(f"line {line_no}: expected a JSON object", path=path)
        records.append((line_no, rec))
    if not records:
        raise InputError("no calibration records (empty file)", path=path)
    line_no, rec = records[0]
    if at_us is not None:
        # The online calibration drifts slightly over a recording: take the record nearest the
        # first image (tracking_timestamp_us is the device clock, as Aria's image timestamps).
        stamped = [(n, r) for n, r in records if isinstance(r.get("tracking_timestamp_us"), int)]
        if stamped:
            line_no, rec = min(stamped, key=lambda nr: abs(nr[1]["tracking_timestamp_us"] - at_us))
    return _aria_cameras(path, line_no, rec)


@dataclass(frozen=True)
class _CameraKeys:
    """Where a calibration layout keeps a FISHEYE624 camera's entries."""

    model: str
    params: str
    width: str
    height: str
    T_device_camera: str


_QUEST_KEYS = _CameraKeys(
    "projectionModelType", "projectionParams", "imageWidth", "imageHeight", "T_Device_Camera"
)
_CLIP_KEYS = _CameraKeys(
    "projection_model_type",
    "projection_params",
    "image_width",
    "image_height",
    "T_device_from_camera",
)


def _device_camera(
    c: Any, keys: _CameraKeys, label: str, *, path: Path, where: str
) -> DeviceCamera:
    """One FISHEYE624 camera and its ``T_device_camera`` from ``c`` (an entry of ``path`` at
    ``where``, read with ``keys``); an error names the file and the field."""
    model = c.get(keys.model) if isinstance(c, Mapping) else None
    if model not in _FISHEYE624_NAMES:
        raise InputError(
            f"camera {label!r}: projection model {model!r}, expected CameraModelType.FISHEYE624",
            path=path,
            field=f"{where}{keys.model}",
        )
    cam = _camera(
        label,
        _need(c, keys.params, path=path, field=where),
        _need(c, keys.width, path=path, field=where),
        _need(c, keys.height, path=path, field=where),
        path=path,
        field=f"{where}{keys.params}",
        count=16,
    )
    T = pose_from_wxyz_json(
        _need(c, keys.T_device_camera, path=path, field=where),
        path=path,
        field=f"{where}{keys.T_device_camera}",
    )
    return DeviceCamera(label, cam, T)


def _read_quest(path: Path, items: list[Any]) -> list[DeviceCamera]:
    out = []
    for i, c in enumerate(items):
        where = f"[{i}]."
        label = str(_need(c, "label", path=path, field=where))
        out.append(_device_camera(c, _QUEST_KEYS, label, path=path, where=where))
    return out


def cameras_from_hot3d_clip(obj: Any, *, path: Path) -> dict[str, tuple[DeviceCamera, FloatArray]]:
    """HOT3D-Clips' ``<FRAME-ID>.cameras.json``: by stream id, the camera and its
    ``T_world_camera`` ((4, 4) float64, metres).

    Layout: ``{stream_id: {"calibration": {"label", "image_width", "image_height",
    "projection_model_type", "projection_params" (16), "T_device_from_camera"
    {"translation_xyz", "quaternion_wxyz"}, ...}, "T_world_from_camera" {...}}}``.
    """
    if not isinstance(obj, Mapping):
        raise InputError("expected a JSON object by stream id", path=path)
    out = {}
    for stream, entry in obj.items():
        cal = _need(entry, "calibration", path=path, field=f"{stream}.")
        where = f"{stream}.calibration."
        label = str(cal.get("label", stream)) if isinstance(cal, Mapping) else str(stream)
        model = cal.get(_CLIP_KEYS.model) if isinstance(cal, Mapping) else None
        if model not in _FISHEYE624_NAMES and (
            str(model).endswith("LINEAR") or str(stream).startswith("214")
        ):
            continue  # the RGB stream of Aria clips (or a pinhole): not part of the pair
        device_camera = _device_camera(cal, _CLIP_KEYS, label, path=path, where=where)
        T_world_camera = pose_from_wxyz_json(
            _need(entry, "T_world_from_camera", path=path, field=f"{stream}."),
            path=path,
            field=f"{stream}.T_world_from_camera",
        )
        out[str(stream)] = (device_camera, T_world_camera)
    return out


def rig_from_cameras(cameras: Sequence[DeviceCamera], *, path: Path) -> StereoRig:
    """The stereo rig of ``camera-slam-left`` (cam0) and ``camera-slam-right`` (cam1)."""
    by_label = {c.label: c for c in cameras}
    for label in (CAM0_LABEL, CAM1_LABEL):
        if label not in by_label:
            raise InputError(
                f"no camera {label!r} (found {', '.join(sorted(by_label)) or 'none'}): the stereo "
                "pair is camera-slam-left (cam0) and camera-slam-right (cam1)",
                path=path,
            )
    c0, c1 = by_label[CAM0_LABEL], by_label[CAM1_LABEL]
    return StereoRig(c0.camera, c1.camera, se3_inverse(c0.T_device_camera) @ c1.T_device_camera)


def read_rig(path: str | Path, *, at_ns: int | None = None) -> tuple[StereoRig, dict[str, Any]]:
    """Reads a calibration file in any of the three layouts.

    Args:
        path: ``calibration.json`` (ours), an Aria ``online_calibration.jsonl`` or a Quest 3
            ``camera_models.json``.
        at_ns: the first image's time (device clock, ns): an Aria file's record nearest to it is
            used; None takes the first record.

    Returns:
        ``(rig, source)``: the rig and a JSON-able note of where it came from (``layout``,
        ``file``, and for Aria the ``line`` used), for the recording's metadata.

    Raises:
        InputError: unreadable file, unknown layout, a missing or bad field, a non-unit
            quaternion, a wrong parameter count; the message names the file and the field.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError("calibration file not found", path=path)
    if path.suffix == ".jsonl":
        cams = _read_aria_jsonl(path, at_us=None if at_ns is None else at_ns // 1000)
        return rig_from_cameras(cams, path=path), {"layout": "aria_online_calibration"}
    try:
        obj = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read JSON: {exc}", path=path) from None
    if (
        isinstance(obj, list)
        and obj
        and isinstance(obj[0], Mapping)
        and "projectionParams" in obj[0]
    ):
        return rig_from_cameras(_read_quest(path, obj), path=path), {
            "layout": "quest3_camera_models"
        }
    if isinstance(obj, Mapping) and "CameraCalibrations" in obj:  # one Aria record as JSON
        return rig_from_cameras(_aria_cameras(path, 1, obj), path=path), {
            "layout": "aria_online_calibration"
        }
    if isinstance(obj, Mapping):
        try:
            rig = StereoRig.from_dict(obj.get("rig", obj))
        except CameraModelError as exc:
            raise InputError(f"bad stereo rig: {exc.detail}", path=path, field=exc.field) from None
        return rig, {"layout": "hmd_inspector"}
    raise InputError(
        'unknown calibration layout: expected {"rig": ...} (recordings/README.md), an Aria '
        "online_calibration.jsonl or a Quest 3 camera_models.json",
        path=path,
    )

"""Reading one HOT3D-Clips clip (hot3d repository, ``hot3d/clips/README.md``) into typed frames.

A clip is a ``clip-<ID>.tar`` (or the folder it extracts to) holding, per frame ``<FRAME-ID>``
(``000000``, ``000001``, ...):

- ``<FRAME-ID>.image_1201-1.jpg``, ``<FRAME-ID>.image_1201-2.jpg``: the two monochrome streams
  (Aria's SLAM cameras or Quest 3's tracking cameras; Aria clips also hold the RGB ``214-1``,
  which is not used here);
- ``<FRAME-ID>.cameras.json``: per stream ``{"calibration": {"label", "image_width",
  "image_height", "projection_model_type": "CameraModelType.FISHEYE624", "projection_params"
  (16: fx, fy, cx, cy, k0..k5, p0, p1, s0..s3), "T_device_from_camera" {"translation_xyz",
  "quaternion_wxyz"}, "max_solid_angle"}, "T_world_from_camera" {...}}`` (metres);
- ``<FRAME-ID>.objects.json``: per object id (BOP id, a string) a list of instances
  ``{"T_world_from_object" {...}, "visibilities_modeled" {stream: fraction}, "boxes_amodal",
  ...}`` (withheld in the test splits);
- ``<FRAME-ID>.info.json``: ``{"device": "Aria" | "Quest3", "image_timestamps_ns" {stream: ns},
  ...}``;
- ``<FRAME-ID>.hands.json``, ``hand_crops.json``, ``__hand_shapes.json__``: not used here.

``cam0`` is stream ``1201-1`` (``camera-slam-left``), ``cam1`` is ``1201-2``. The rig is frame
0's calibration. Nothing here writes a file.
"""

from __future__ import annotations

import json
import re
import tarfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from inspector.errors import InputError
from inspector.geometry import StereoRig, se3_inverse

from .device_calibration import cameras_from_hot3d_clip, pose_from_wxyz_json

__all__ = ["STREAMS", "ClipFrame", "Hot3dClip", "open_clip"]

FloatArray = NDArray[np.float64]

#: (cam0, cam1) stream ids of the two monochrome cameras.
STREAMS = ("1201-1", "1201-2")
_FRAME_FILE = re.compile(r"^(\d{6})\.(.+)$")
_PER_FRAME = ("cameras.json", "info.json", f"image_{STREAMS[0]}.jpg", f"image_{STREAMS[1]}.jpg")


@dataclass(frozen=True)
class ClipFrame:
    """One frame of a clip, for one chosen object.

    Attributes:
        key: the frame id (``"000012"``).
        timestamp_ns: cam0's image timestamp (device clock), ns.
        timestamp1_ns: cam1's image timestamp, ns.
        T_world_cam: (T_world_cam0, T_world_cam1), (4, 4) float64 each, metres.
        T_world_object: (4, 4) float64 pose of the object, or None when this frame does not
            annotate it.
        visibility: (cam0, cam1) ``visibilities_modeled`` fractions (0 when the stream is not
            listed), or None when the object is not annotated.
    """

    key: str
    timestamp_ns: int
    timestamp1_ns: int
    T_world_cam: tuple[FloatArray, FloatArray]
    T_world_object: FloatArray | None
    visibility: tuple[float, float] | None


class _Files:
    """The members of a clip, from its tar or its folder."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._tar: tarfile.TarFile | None = None
        if path.is_dir():
            self.names = {p.name for p in path.iterdir() if p.is_file()}
        elif path.is_file():
            try:
                self._tar = tarfile.open(path)  # closed by close()
            except (tarfile.TarError, OSError) as exc:
                raise InputError(f"not a readable tar archive: {exc}", path=path) from None
            self._members = {Path(m.name).name: m for m in self._tar.getmembers() if m.isfile()}
            self.names = set(self._members)
        else:
            raise InputError("clip not found (a clip-<ID>.tar or its folder)", path=path)

    def read(self, name: str) -> bytes:
        if name not in self.names:
            raise InputError(f"{name} missing from the clip", path=self.path, field=name)
        if self._tar is None:
            return (self.path / name).read_bytes()
        fh = self._tar.extractfile(self._members[name])
        if fh is None:  # pragma: no cover - isfile() members always extract
            raise InputError(f"{name}: cannot read", path=self.path)
        return fh.read()

    def json(self, name: str) -> Any:
        try:
            return json.loads(self.read(name))
        except ValueError as exc:
            raise InputError(f"{name}: not JSON ({exc})", path=self.path, field=name) from None

    def close(self) -> None:
        if self._tar is not None:
            self._tar.close()


class Hot3dClip:
    """One clip, opened and checked: every frame file present, both streams, the object known.

    Attributes:
        path: the clip (tar or folder).
        name: its name (``clip-001234``).
        device: ``Aria`` or ``Quest3`` (``info.json``).
        rig: cam0 = ``1201-1``, cam1 = ``1201-2``, from frame 0's ``cameras.json``.
        T_device_cam0: (4, 4) float64, cam0 into the headset (device) frame.
        object_id: the chosen object (BOP id, as in ``objects.json``).
        object_ids: every object annotated somewhere in the clip (sorted).
        frames: the frames in time order.
    """

    def __init__(self, path: str | Path, *, object_id: str | int) -> None:
        self.path = Path(path)
        self.name = self.path.name.removesuffix(".tar")
        self._files = _Files(self.path)
        try:
            self._open(str(object_id).strip())
        except BaseException:
            self._files.close()
            raise

    def _open(self, object_id: str) -> None:
        files = self._files
        keys = sorted({m.group(1) for n in files.names if (m := _FRAME_FILE.match(n))})
        if not keys:
            clips = (
                sorted(p.name for p in self.path.glob("clip-*.tar")) if self.path.is_dir() else []
            )
            if clips:
                raise InputError(
                    f"a folder of {len(clips)} clips ({clips[0]}, ...): pass one clip",
                    path=self.path,
                )
            raise InputError(
                "no HOT3D-Clips frames (<FRAME-ID>.cameras.json, .image_1201-1.jpg, ...)",
                path=self.path,
            )
        for key in keys:
            for suffix in _PER_FRAME:
                name = f"{key}.{suffix}"
                if name not in files.names:
                    what = (
                        f"stream {suffix[6:-4]} ({'cam0' if STREAMS[0] in suffix else 'cam1'})"
                        if suffix.startswith("image_")
                        else suffix
                    )
                    raise InputError(
                        f"frame {key} has no {name} ({what}): a HOT3D-Clips frame holds both "
                        f"monochrome streams {STREAMS[0]} and {STREAMS[1]}, cameras.json and "
                        "info.json",
                        path=self.path,
                        field=name,
                    )
        if not any(f"{k}.objects.json" in files.names for k in keys):
            raise InputError(
                "no objects.json in the clip: object poses are withheld in HOT3D's test clips; "
                "use a clip of train_aria or train_quest3",
                path=self.path,
            )
        frames: list[ClipFrame] = []
        self.object_ids: list[str] = []
        seen_ids: set[str] = set()
        rig = None
        device = None
        for key in keys:
            cams = cameras_from_hot3d_clip(files.json(f"{key}.cameras.json"), path=self.path)
            for stream in STREAMS:
                if stream not in cams:
                    raise InputError(
                        f"{key}.cameras.json has no stream {stream}",
                        path=self.path,
                        field=f"{key}.cameras.json",
                    )
            (c0, T_w0), (c1, T_w1) = cams[STREAMS[0]], cams[STREAMS[1]]
            if rig is None:
                rig = StereoRig(
                    c0.camera, c1.camera, se3_inverse(c0.T_device_camera) @ c1.T_device_camera
                )
                self.T_device_cam0 = c0.T_device_camera
            info = files.json(f"{key}.info.json")
            stamps = info.get("image_timestamps_ns") if isinstance(info, dict) else None
            if not isinstance(stamps, dict) or not all(
                isinstance(stamps.get(s), int) and not isinstance(stamps.get(s), bool)
                for s in STREAMS
            ):
                raise InputError(
                    f"expected image_timestamps_ns with integer {STREAMS[0]} and {STREAMS[1]}",
                    path=self.path,
                    field=f"{key}.info.json",
                )
            device = device or (info.get("device") if isinstance(info, dict) else None)
            pose, vis = None, None
            if f"{key}.objects.json" in files.names:
                objects = files.json(f"{key}.objects.json")
                if not isinstance(objects, dict):
                    raise InputError(
                        "expected an object by object id",
                        path=self.path,
                        field=f"{key}.objects.json",
                    )
                for oid in objects:
                    if str(oid) not in seen_ids:
                        seen_ids.add(str(oid))
                entry = objects.get(object_id)
                if isinstance(entry, list) and entry:
                    inst = entry[0]
                    field = f"{key}.objects.json.{object_id}"
                    pose = pose_from_wxyz_json(
                        inst.get("T_world_from_object"), path=self.path, field=field
                    )
                    v = inst.get("visibilities_modeled") or {}
                    vis = (float(v.get(STREAMS[0], 0.0)), float(v.get(STREAMS[1], 0.0)))
            frames.append(
                ClipFrame(
                    key, int(stamps[STREAMS[0]]), int(stamps[STREAMS[1]]), (T_w0, T_w1), pose, vis
                )
            )
        self.object_ids = sorted(seen_ids, key=lambda x: (len(x), x))
        if object_id not in seen_ids:
            raise InputError(
                f"object {object_id} is not annotated in this clip (objects: "
                f"{', '.join(self.object_ids)})",
                path=self.path,
                field="--object",
            )
        t = np.array([f.timestamp_ns for f in frames], dtype=np.int64)
        bad = np.flatnonzero(np.diff(t) <= 0)
        if bad.size:
            k = frames[int(bad[0]) + 1].key
            raise InputError(
                f"frame {k}'s timestamp is not after the previous frame's",
                path=self.path,
                field=f"{k}.info.json",
            )
        assert rig is not None
        self.rig: StereoRig = rig
        self.device = str(device or "unknown")
        self.object_id = object_id
        self.frames = frames

    def images(self, frame: ClipFrame) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
        """The frame's (cam0, cam1) images, (H, W) uint8 mono8, the rig's size.

        Raises:
            InputError: an image that does not decode or is not the calibration's size.
        """
        out = []
        for stream, cam in zip(STREAMS, (self.rig.cam0, self.rig.cam1), strict=True):
            name = f"{frame.key}.image_{stream}.jpg"
            buf = np.frombuffer(self._files.read(name), dtype=np.uint8)
            img = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)
            if img is None:
                raise InputError(f"{name}: cannot decode the image", path=self.path, field=name)
            if img.shape != (cam.height, cam.width):
                raise InputError(
                    f"{name} is {img.shape[1]}x{img.shape[0]}, its cameras.json says "
                    f"{cam.width}x{cam.height}",
                    path=self.path,
                    field=name,
                )
            out.append(img)
        return out[0], out[1]

    def input_files(self) -> list[Path]:
        """The files the clip is read from: the tar, or every member of the folder."""
        if self.path.is_dir():
            return [self.path / name for name in sorted(self._files.names)]
        return [self.path]

    def __iter__(self) -> Iterator[ClipFrame]:
        return iter(self.frames)

    def close(self) -> None:
        self._files.close()

    def __enter__(self) -> Hot3dClip:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_clip(path: str | Path, *, object_id: str | int) -> Hot3dClip:
    """Opens and checks a clip (``Hot3dClip``); close it (or use ``with``)."""
    return Hot3dClip(path, object_id=object_id)

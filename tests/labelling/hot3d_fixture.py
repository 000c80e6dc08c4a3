"""A HOT3D-Clips clip built in the test: the real Aria / Quest 3 calibrations of tests/data/hot3d,
images rendered by the project's simulator through those Fisheye624 cameras, and the simulator's
truth as HOT3D's annotations. The simulated controller's tip plays the object, whose model (a real
glTF binary) is a box around it (``OBJECT_BOX``), so the imported labels can be checked against
the truth.
"""

from __future__ import annotations

import io
import json
import struct
import tarfile
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from inspector.geometry import StereoRig, q_wxyz_from_R, se3_inverse
from inspector.labelling.device_calibration import read_rig
from inspector.synth import SequenceSimulator, SynthConfig

DATA = Path(__file__).resolve().parents[1] / "data" / "hot3d"
CALIBRATIONS = {
    "aria": DATA / "aria_online_calibration.jsonl",
    "quest3": DATA / "quest3_camera_models.json",
}
OBJECT_ID = 7
OTHER_OBJECT_ID = 3
#: The object model's box (lo, hi), metres, object frame: not the paper's hand cube, so that a
#: view drawing the constant hand cube instead of the recording's would be caught.
OBJECT_BOX = (np.array([-0.04, -0.06, -0.02]), np.array([0.045, 0.02, 0.12]))
STREAMS = ("1201-1", "1201-2")


@dataclass(frozen=True)
class Clip:
    """What the fixture wrote and the truth behind it."""

    path: Path
    models: Path
    rig: StereoRig
    T_device_cam0: np.ndarray
    frame_ns: np.ndarray
    T_cam0_tip: np.ndarray  # (N, 4, 4) truth
    not_visible: frozenset[int]  # frames annotated with no visible part in cam0
    unannotated: frozenset[int]  # frames whose objects.json omits the object


def _pose_json(T: np.ndarray) -> dict:
    return {
        "quaternion_wxyz": [float(v) for v in q_wxyz_from_R(T[:3, :3])],
        "translation_xyz": [float(v) for v in T[:3, 3]],
    }


def write_glb(path: Path, lo: np.ndarray, hi: np.ndarray) -> None:
    """A glTF binary box: vertices in millimetres under a node scaled by 0.001 and shifted, as
    HOT3D's models are, so only the node transform makes them metres in the object frame."""
    shift = np.array([0.01, -0.02, 0.005])
    lo_mm, hi_mm = (lo - shift) * 1000.0, (hi - shift) * 1000.0
    verts = np.array(
        [
            [x, y, z]
            for x in (lo_mm[0], hi_mm[0])
            for y in (lo_mm[1], hi_mm[1])
            for z in (lo_mm[2], hi_mm[2])
        ],
        dtype=np.float32,
    )
    blob = verts.tobytes()
    doc = {
        "asset": {"version": "2.0", "generator": "hmd-inspector tests"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [
            {"name": "root", "children": [1]},
            {"mesh": 0, "scale": [0.001] * 3, "translation": shift.tolist()},
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "mode": 0}]}],
        "buffers": [{"byteLength": len(blob)}],
        "bufferViews": [{"buffer": 0, "byteLength": len(blob)}],
        "accessors": [
            {
                "bufferView": 0,
                "componentType": 5126,
                "count": 8,
                "type": "VEC3",
                "min": verts.min(axis=0).tolist(),
                "max": verts.max(axis=0).tolist(),
            }
        ],
    }
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    blob += b"\0" * (-len(blob) % 4)
    body = (
        struct.pack("<I4s", len(js), b"JSON") + js + struct.pack("<I4s", len(blob), b"BIN\0") + blob
    )
    path.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body)


def _device_cameras(calibration: Path) -> dict[str, tuple[list[float], np.ndarray]]:
    """The real file's cameras as HOT3D-Clips stores them: 16 parameters and T_device_camera."""
    out = {}
    if calibration.suffix == ".jsonl":
        rec = json.loads(calibration.read_text().splitlines()[0])
        for c in rec["CameraCalibrations"]:
            if c["Label"].startswith("camera-slam"):
                f, *rest = c["Projection"]["Params"]
                q = c["T_Device_Camera"]["UnitQuaternion"]
                from inspector.geometry import T_from_q_wxyz_t

                T = T_from_q_wxyz_t([q[0], *q[1]], c["T_Device_Camera"]["Translation"])
                out[c["Label"]] = ([f, f, *rest], T)
    else:
        from inspector.geometry import T_from_q_wxyz_t

        for c in json.loads(calibration.read_text()):
            T = T_from_q_wxyz_t(
                c["T_Device_Camera"]["quaternion_wxyz"], c["T_Device_Camera"]["translation_xyz"]
            )
            out[c["label"]] = (list(c["projectionParams"]), T)
    return out


def write_clip(
    folder: Path,
    device: str,
    *,
    frames: int,
    not_visible: tuple[int, ...] = (),
    unannotated: tuple[int, ...] = (),
    as_tar: bool = True,
    seed: int = 3,
) -> Clip:
    """Writes ``folder/train_<device>/clip-000001.tar`` (or the folder) and
    ``folder/object_models_eval/obj_000007.glb``; returns the truth."""
    rig, _ = read_rig(CALIBRATIONS[device])
    cams = _device_cameras(CALIBRATIONS[device])
    size = rig.cam0.size
    sim = SequenceSimulator(
        SynthConfig(
            user=2,
            pattern="pointing",
            controller="v1",
            frames=frames,
            seed=seed,
            size=size,
            lighting="normal",
        ),
        rig=rig,
    )
    T_device_cam0 = cams["camera-slam-left"][1]
    split = folder / f"train_{device}"
    split.mkdir(parents=True, exist_ok=True)
    models = folder / "object_models_eval"
    models.mkdir(exist_ok=True)
    write_glb(models / f"obj_{OBJECT_ID:06d}.glb", *OBJECT_BOX)
    members: dict[str, bytes] = {}
    truth = []
    for i in range(frames):
        fr = sim.render_frame(i)
        key = f"{i:06d}"
        T_cam0_tip = np.asarray(fr.truth["T_cam0_tip"], np.float64).reshape(4, 4)
        T_vicon_headset = np.asarray(fr.truth["T_vicon_headset"], np.float64).reshape(4, 4)
        T_world_cam0 = T_vicon_headset @ sim.T_headset_cam0
        T_world_device = T_world_cam0 @ se3_inverse(T_device_cam0)
        truth.append(T_cam0_tip)
        t = int(sim.frame_ns[i])
        for stream, img in zip(STREAMS, (fr.image0, fr.image1), strict=True):
            ok, jpg = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 95])
            assert ok
            members[f"{key}.image_{stream}.jpg"] = jpg.tobytes()
        cameras = {}
        for stream, label in zip(STREAMS, ("camera-slam-left", "camera-slam-right"), strict=True):
            params, T_dc = cams[label]
            cam = rig.cam0 if stream == STREAMS[0] else rig.cam1
            cameras[stream] = {
                "calibration": {
                    "label": label,
                    "stream_id": stream,
                    "serial_number": "test",
                    "image_width": cam.width,
                    "image_height": cam.height,
                    "projection_model_type": "CameraModelType.FISHEYE624",
                    "projection_params": params,
                    "T_device_from_camera": _pose_json(T_dc),
                    "max_solid_angle": 1.0,
                },
                "T_world_from_camera": _pose_json(T_world_device @ T_dc),
            }
        members[f"{key}.cameras.json"] = json.dumps(cameras).encode()
        members[f"{key}.info.json"] = json.dumps(
            {
                "device": "Aria" if device == "aria" else "Quest3",
                "image_timestamps_ns": {STREAMS[0]: t, STREAMS[1]: t, "214-1": t},
            }
        ).encode()
        v0 = 0.0 if i in not_visible else (0.8 if fr.truth["hand_in_view0"] else 0.05)
        v1 = 0.6 if fr.truth["hand_in_view1"] else 0.0
        obj = {
            "T_world_from_object": _pose_json(T_world_cam0 @ T_cam0_tip),
            "object_bop_id": OBJECT_ID,
            "visibilities_modeled": {STREAMS[0]: v0, STREAMS[1]: v1},
            "boxes_amodal": {},
        }
        other = {"T_world_from_object": _pose_json(np.eye(4)), "visibilities_modeled": {}}
        objects = {str(OTHER_OBJECT_ID): [other]}
        if i not in unannotated:
            objects[str(OBJECT_ID)] = [obj]
        members[f"{key}.objects.json"] = json.dumps(objects).encode()
        members[f"{key}.hands.json"] = b"{}"
    if as_tar:
        path = split / "clip-000001.tar"
        with tarfile.open(path, "w") as tar:
            for name, data in members.items():
                info = tarfile.TarInfo(name)
                info.size = len(data)
                tar.addfile(info, io.BytesIO(data))
    else:
        path = split / "clip-000001"
        path.mkdir()
        for name, data in members.items():
            (path / name).write_bytes(data)
    return Clip(
        path=path,
        models=models,
        rig=rig,
        T_device_cam0=T_device_cam0,
        frame_ns=np.asarray(sim.frame_ns, np.int64),
        T_cam0_tip=np.stack(truth),
        not_visible=frozenset(not_visible),
        unannotated=frozenset(unannotated),
    )

"""A tiny capture on disk for the ``inspector track`` tests, written with the real writer.

The motion is ``construct.construct``'s (exact IMU at 200 Hz, camera clock); the recording is
a ``labelled`` sequence (320x240 blank images, both IMU topics, ``/truth/frame`` and ``/labels``
equal to the truth with the hand cube's box, kept) and the predictions
file holds, per frame, a detection near the truth (ray-frame noise, its projections in both
images, the true hand cube's box) and a low-scored decoy, as ``inspector predict`` writes them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from inspector.geometry.conventions import T_to_list
from inspector.geometry.rig import StereoRig, default_rig
from inspector.geometry.transforms import se3_apply
from inspector.labelling.cube import HAND_CUBE_TIP, boxes_from_corners, project_points
from inspector.recording import SequenceWriter
from inspector.recording.records import CameraLabel, Detection, FrameLabel, PredictionFrame

from .construct import Constructed, _cam_pose, construct, ray_noise

SECONDS = 4.0


@dataclass(frozen=True)
class TrackFiles:
    sequence: Path
    pred: Path
    truth: np.ndarray  # (N, 4, 4) T_cam0_tip
    rig: StereoRig
    sequence_id: str


def _label(k: int, t: int, c: Constructed, rig: StereoRig) -> FrameLabel:
    T = c.T_cam0_tip[k]
    cams = []
    for cam, Tc in ((rig.cam0, T), (rig.cam1, rig.T_cam1_cam0 @ T)):
        uv, ok = cam.project(Tc[:3, 3])
        # The hand cube's box, as the labeller boxes it (``inspector eval`` scores against it).
        boxes = boxes_from_corners(cam, project_points(cam, Tc[None], HAND_CUBE_TIP))
        valid = bool(boxes.valid[0])
        box = boxes.xyxy[0].copy() if valid else None
        cams.append(
            CameraLabel(
                uv, float(Tc[2, 3]), bool(ok and cam.in_image(uv)), box_xyxy=box, box_valid=valid
            )
        )
    R, pos = _cam_pose(np.array([(t - c.inputs.t_ns[0]) * 1e-9]))
    T_vicon_cam0 = np.eye(4)
    T_vicon_cam0[:3, :3], T_vicon_cam0[:3, 3] = R[0], pos[0]
    return FrameLabel(k, t, True, (), T, tuple(cams), T_vicon_cam0=T_vicon_cam0)


def _write_sequence(path: Path, c: Constructed, rig: StereoRig, *, imu_tip: bool) -> str:
    blank = np.zeros((rig.cam0.height, rig.cam0.width), np.uint8)
    events: list[tuple[int, int, str, dict]] = []
    imus = [("/imu/headset", c.inputs.imu_cam)]
    if imu_tip:
        imus.append(("/imu/controller", c.inputs.imu_tip))
    for order, (topic, imu) in enumerate(imus):
        for k in range(len(imu)):
            events.append(
                (
                    int(imu.t_ns[k]),
                    order + 1,
                    topic,
                    {"gyro_rad_s": imu.gyro_rad_s[k], "accel_m_s2": imu.accel_m_s2[k]},
                )
            )
    for k, t in enumerate(c.inputs.t_ns):
        events.append((int(t), 0, "frame", {"k": k}))
    events.sort(key=lambda e: (e[0], e[1]))
    with SequenceWriter(path, kind="labelled", rig=rig, metadata={"session": {"user": 1}}) as w:
        for t, _, topic, obj in events:
            if topic == "frame":
                k = obj["k"]
                w.write_images(k, t, blank, blank)
                w.write_json(
                    "/truth/frame", t, {"frame_index": k, "T_cam0_tip": T_to_list(c.T_cam0_tip[k])}
                )
                w.write_json("/labels", t, _label(k, t, c, rig).to_json())
            else:
                w.write_json(topic, t, obj)
        return w.sequence_id


def _detection(T: np.ndarray, rig: StereoRig, rng: np.random.Generator) -> Detection:
    p = T[:3, 3] + ray_noise(T[:3, 3], rng, 2.0, 0.02)
    uv0, _ = rig.cam0.project(p)
    p1 = se3_apply(rig.T_cam1_cam0, p[None])[0]
    uv1, _ = rig.cam1.project(p1)
    box = boxes_from_corners(rig.cam0, project_points(rig.cam0, T[None], HAND_CUBE_TIP)).xyxy[0]
    return Detection(
        score=0.95,
        box_xyxy=box + rng.normal(0, 0.3, 4),
        anchor_index=7,
        anchor_xyxy=box + 2.0,
        tip_uv={0: uv0, 1: uv1 + rng.normal(0, 0.2, 2)},
        tip_z={0: float(p[2]), 1: float(p1[2])},
        tip_cam0_xyz=p,
    )


def write_track_files(folder: Path, *, imu_tip: bool = True, seed: int = 5) -> TrackFiles:
    """The sequence and its predictions in ``folder`` (module docstring)."""
    c = construct(seconds=SECONDS, seed=seed)
    rig = default_rig().scaled(320, 240)
    seq = folder / "capture.mcap"
    sid = _write_sequence(seq, c, rig, imu_tip=imu_tip)
    pred = folder / "capture.pred-fake.mcap"
    rng = np.random.default_rng(seed)
    meta = {"prediction": {"sequence_id": sid, "source": seq.name, "model": "fake",
                           "variant": "stereo3d", "title": "fake detector"}}  # fmt: skip
    with SequenceWriter(pred, kind="predictions", metadata=meta, sequence_id=sid) as w:
        for k, t in enumerate(c.inputs.t_ns):
            good = _detection(c.T_cam0_tip[k], rig, rng)
            decoy = Detection(score=0.05, tip_cam0_xyz=good.tip_cam0_xyz + [0.3, 0.0, 0.0])
            rec = PredictionFrame(k, int(t), (good, decoy))
            w.write_json("/pred/frame", int(t), rec.to_json())
    return TrackFiles(seq, pred, c.T_cam0_tip, rig, sid)


@pytest.fixture(scope="session")
def track_files(tmp_path_factory: pytest.TempPathFactory) -> TrackFiles:
    return write_track_files(tmp_path_factory.mktemp("track"))

"""Tiny labelled sequences and prediction files, written with the real SequenceWriter."""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pytest

from inspector.geometry.conventions import T_to_list
from inspector.geometry.rig import StereoRig, default_rig
from inspector.geometry.transforms import R_from_ypr, se3, se3_apply
from inspector.labelling.cube import HAND_CUBE_TIP, boxes_from_corners, project_points
from inspector.recording import SequenceWriter
from model.anchors import AnchorConfig

FRAME_NS = 33_333_333
T0_NS = 5_000_000_000


@dataclass(frozen=True)
class SyntheticSequence:
    path: Path
    pred: Path
    rig: StereoRig
    sequence_id: str
    num_frames: int


def tip_pose(i: int) -> np.ndarray:
    """A smooth tip trajectory in front of cam0, about 0.35 m away."""
    a = i / 15.0
    return se3(
        R_from_ypr(0.4 * np.sin(a), -0.3 + 0.2 * np.cos(a), 0.2 * np.sin(0.5 * a)),
        [0.08 * np.sin(a), 0.06 + 0.03 * np.cos(a), 0.35 + 0.05 * np.sin(0.7 * a)],
    )


def camera_pose(i: int) -> np.ndarray:
    return se3(R_from_ypr(0.0, 0.0, 0.0), [0.002 * i, 0.0, 1.6])


def label_record(i: int, rig: StereoRig, *, kept: bool, reasons: list[str]) -> dict:
    T0 = tip_pose(i)
    cams = []
    for cam, T in ((rig.cam0, T0), (rig.cam1, rig.T_cam1_cam0 @ T0)):
        proj = project_points(cam, T[None], HAND_CUBE_TIP)
        boxes = boxes_from_corners(cam, proj)
        tip_uv, tip_ok = cam.project(T[:3, 3])
        cams.append(
            {
                "tip_uv": tip_uv.tolist(),
                "tip_z": float(T[2, 3]),
                "tip_in_image": bool(tip_ok and cam.in_image(tip_uv)),
                "cube_uv": proj.uv[0].tolist(),
                "cube_valid": proj.valid[0].tolist(),
                "box_xyxy": boxes.xyxy[0].tolist(),
                "box_clipped": bool(boxes.clipped[0]),
                "box_outside_circle": bool(boxes.outside_circle[0]),
                "keypoints_uvz": [[*tip_uv.tolist(), float(T[2, 3])]] * 4,
                "markers_uv": [],
            }
        )
    return {
        "frame_index": i,
        "timestamp_ns": T0_NS + i * FRAME_NS,
        "kept": kept,
        "reasons": reasons,
        "T_cam0_tip": T_to_list(T0),
        "T_vicon_cam0": T_to_list(camera_pose(i)),
        "cams": cams,
    }


@functools.lru_cache(maxsize=4)
def _background(h: int, w: int) -> np.ndarray:
    yy, xx = np.mgrid[0:h, 0:w]
    return (40 + 30 * np.sin(xx / 40.0) * np.cos(yy / 50.0)).astype(np.uint8)


def render(i: int, rig: StereoRig, cam: int) -> np.ndarray:
    """A smooth mono image with a bright disc at the tip (compresses like a real frame)."""
    img = np.roll(_background(rig.cam0.height, rig.cam0.width), i, axis=1)
    T = tip_pose(i) if cam == 0 else rig.T_cam1_cam0 @ tip_pose(i)
    camera = rig.cam0 if cam == 0 else rig.cam1
    uv, ok = camera.project(T[:3, 3])
    if ok:
        cv2.circle(img, (int(uv[0]), int(uv[1])), 12, 220, -1)
    return img


def prediction_record(i: int, rig: StereoRig, rng: np.random.Generator) -> dict:
    """Detections near the truth: the best one offset by a few pixels and millimetres."""
    T0 = tip_pose(i)
    dets = []
    for k, score in enumerate((0.93, 0.41, 0.07)):
        p0 = T0[:3, 3] + (0.004 * (k + 1)) * np.array([1.0, -0.5, 2.0])
        p1 = se3_apply(rig.T_cam1_cam0, p0[None])[0]
        uv0, _ = rig.cam0.project(p0)
        uv1, _ = rig.cam1.project(p1)
        box = [uv0[0] - 40 - 5 * k, uv0[1] - 60, uv0[0] + 30, uv0[1] + 20 + 5 * k]
        dets.append(
            {
                "score": score,
                "box_xyxy": box,
                "anchor_xyxy": [b + 3.0 for b in box],
                "fields": {
                    "tip_uv0": uv0.tolist(),
                    "tip_z0": float(p0[2]),
                    "tip_uv1": uv1.tolist(),
                    "tip_z1": float(p1[2]),
                },
            }
        )
    return {
        "frame_index": i,
        "timestamp_ns": T0_NS + i * FRAME_NS,
        "detections": dets,
    }


def write_sequence(
    folder: Path, n: int, *, rig: StereoRig | None = None, pred_every: int = 1
) -> SyntheticSequence:
    rig = rig or default_rig()
    path = folder / "seq.mcap"
    rng = np.random.default_rng(0)
    session = {"user": 3, "pattern": "figure_eight", "controller": "v2", "lighting": "office"}
    with SequenceWriter(path, kind="labelled", rig=rig, metadata={"session": session}) as w:
        for i in range(n):
            ts = T0_NS + i * FRAME_NS
            w.write_images(i, ts, render(i, rig, 0), render(i, rig, 1))
            reasons = ["vicon_lost"] if i % 10 == 7 else []
            w.write_json("/labels", ts, label_record(i, rig, kept=not reasons, reasons=reasons))
        seq_id = w.sequence_id
    pred = folder / "seq.pred-ssd-test.mcap"
    meta = {
        "prediction": {
            "sequence_id": seq_id,
            "model": "ssd-test",
            "variant": "stereo3d",
            "checkpoint_sha256": "0" * 64,
            # What `inspector predict` writes: the view rebuilds the default boxes from these
            # and draws the ones the matcher assigns to the labelled box.
            "input_size": [240, 320],
            "anchors": AnchorConfig().to_dict(),
        }
    }
    with SequenceWriter(pred, kind="predictions", metadata=meta, sequence_id=seq_id) as w:
        for i in range(0, n, pred_every):
            w.write_json("/pred/frame", T0_NS + i * FRAME_NS, prediction_record(i, rig, rng))
    return SyntheticSequence(path, pred, rig, seq_id, n)


@pytest.fixture(scope="session")
def synthetic_sequence(tmp_path_factory: pytest.TempPathFactory) -> SyntheticSequence:
    return write_sequence(tmp_path_factory.mktemp("views_seq"), 24)

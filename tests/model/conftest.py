"""Tiny generated fixtures for the model tests: synthetic frames and a small network config."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from inspector.geometry.lift import scale_pixels
from inspector.geometry.rig import default_rig
from inspector.geometry.transforms import q_xyzw_from_R, se3, ypr_from_R
from model.anchors import AnchorConfig
from model.frames import FrameSet, SequenceInfo
from model.variants import ModelConfig

# One thread: the machine is shared and tiny tensors gain nothing from more.
torch.set_num_threads(1)

TINY_SIZE = (48, 64)  # (height, width) of the tiny network input
TINY_ANCHORS = AnchorConfig(
    scales=(0.25, 0.4, 0.55, 0.7, 0.85), extra_scale=0.95, aspect_ratios=((2.0,),) * 5
)


def tiny_config(variant: str) -> ModelConfig:
    return ModelConfig(variant, image_size=TINY_SIZE, anchors=TINY_ANCHORS)


def tiny_frames(n: int = 24, *, seed: int = 0, negatives: int = 2, users: int = 3) -> FrameSet:
    """Frames with a bright square (the "hand") on a dark noisy background.

    The tip is the square's centre shifted by a known offset; its depth grows as the square
    shrinks (z = 6 / side); cam1 sees the square shifted 4 px left. Orientation is a yaw that
    follows the square's position. The last ``negatives`` frames have no square.
    """
    rng = np.random.default_rng(seed)
    h, w = TINY_SIZE
    images = (rng.random((n, 2, h, w)) * 40).astype(np.uint8)
    has_box = np.zeros((n, 2), bool)
    box = np.full((n, 2, 4), np.nan)
    tip_uv = np.zeros((n, 2, 2))
    tip_z = np.ones((n, 2))
    ypr = np.zeros((n, 2, 3))
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 2, 1))
    kp = np.zeros((n, 2, 4, 3))
    T = np.tile(np.eye(4), (n, 1, 1))
    for i in range(n - negatives):
        side = int(rng.integers(12, 22))
        x0 = int(rng.integers(6, w - side - 6))
        y0 = int(rng.integers(0, h - side))
        for c, dx in ((0, 0), (1, -4)):
            images[i, c, y0 : y0 + side, x0 + dx : x0 + dx + side] = 220
            box[i, c] = [x0 + dx - 0.5, y0 - 0.5, x0 + dx + side - 0.5, y0 + side - 0.5]
            has_box[i, c] = True
            tip_uv[i, c] = [x0 + dx + side * 0.5 + 1.0, y0 + side * 0.4]
            tip_z[i, c] = 6.0 / side
            yaw = (x0 / w - 0.5) * 2.0
            from inspector.geometry.transforms import R_from_ypr

            R = R_from_ypr(yaw, 0.1, -0.2)
            ypr[i, c] = ypr_from_R(R)
            q[i, c] = q_xyzw_from_R(R)
            for k in range(4):
                kp[i, c, k] = [tip_uv[i, c, 0] + 2 * k, tip_uv[i, c, 1] - k, tip_z[i, c] + 0.01 * k]
        T[i] = se3(R_from_ypr(ypr[i, 0, 0], ypr[i, 0, 1], ypr[i, 0, 2]), [0.0, 0.0, tip_z[i, 0]])
    rig = default_rig().scaled(w, h)
    seqs = [SequenceInfo(f"seq{u}.mcap", f"seq-{u}", u, rig.to_dict(), w, h) for u in range(users)]
    return FrameSet(
        images=images,
        has_box=has_box,
        box_xyxy=box,
        tip_uv=tip_uv,
        tip_z=tip_z,
        tip_range=tip_z * 1.05,
        q_xyzw=q,
        ypr=ypr,
        ypr_ray=ypr * 0.5,
        keypoints_uvz=kp,
        T_cam0_tip=T,
        seq_index=np.arange(n) % users,
        frame_index=np.arange(n),
        timestamp_ns=np.arange(n) * 33_333_333,
        sequences=seqs,
    )


@pytest.fixture(scope="session")
def frames() -> FrameSet:
    return tiny_frames()


def write_labelled(
    path, frames: FrameSet, *, user: int = 0, kind: str = "labelled", scale: int = 2, kept=None
) -> str:
    """Writes ``frames`` as a labelled recording at ``scale`` times the tiny input size.

    Returns the sequence id. Labels follow recordings/README.md; ``kept`` (N,) bools.
    """
    import cv2

    from inspector.recording.writer import SequenceWriter

    h, w = TINY_SIZE
    rig = default_rig().scaled(w * scale, h * scale)

    def up(uv):
        return scale_pixels(uv, scale).tolist()

    with SequenceWriter(
        path, kind=kind, rig=rig, metadata={"session": {"user": user, "pattern": "test"}}
    ) as wr:
        for i in range(len(frames)):
            ts = 1_000_000_000 + i * 33_333_333
            ims = [
                cv2.resize(
                    frames.images[i, c], (w * scale, h * scale), interpolation=cv2.INTER_NEAREST
                )
                for c in (0, 1)
            ]
            wr.write_images(i, ts, ims[0], ims[1])
            if kind != "labelled":
                continue
            cams = []
            for c in (0, 1):
                box = frames.box_xyxy[i, c]
                kp = frames.keypoints_uvz[i, c].copy()
                kp[:, :2] = scale_pixels(kp[:, :2], scale)
                cams.append(
                    {
                        "tip_uv": up(frames.tip_uv[i, c]),
                        "tip_z": float(frames.tip_z[i, c]),
                        "tip_in_image": True,
                        "box_xyxy": sum(up(box.reshape(2, 2)), [])
                        if frames.has_box[i, c]
                        else None,
                        "box_clipped": False,
                        "box_outside_circle": False,
                        "keypoints_uvz": kp.tolist(),
                    }
                )
            ok = True if kept is None else bool(kept[i])
            wr.write_json(
                "/labels",
                ts,
                {
                    "frame_index": i,
                    "timestamp_ns": ts,
                    "kept": ok,
                    "reasons": [] if ok else ["vicon_lost"],
                    "T_cam0_tip": frames.T_cam0_tip[i].reshape(-1).tolist(),
                    "cams": cams,
                },
            )
        return wr.sequence_id

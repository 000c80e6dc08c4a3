"""The views draw the cube the labels were computed with, and skip keypoints stored as null."""

from __future__ import annotations

import numpy as np

from inspector.geometry import default_rig, se3_apply
from inspector.labelling.cube import HAND_CUBE_TIP, cube_from_box, hand_cube_from_metadata
from inspector.recording.records import FrameLabel
from inspector.views.draw import draw_camera
from inspector.views.inputs import FrameInput
from inspector.views.scene import build_frame_scene

from .conftest import label_record, tip_pose


def test_scene_uses_the_sequences_cube_and_skips_null_keypoints() -> None:
    rig = default_rig()
    label = label_record(2, rig, kept=True, reasons=[])
    label["cams"][0]["keypoints_uvz"][1] = [None, None, 0.3]  # a keypoint beyond theta_max
    record = FrameLabel.from_json(label)
    frame = FrameInput(2, record.timestamp_ns, (np.zeros((480, 640), np.uint8),) * 2, record)
    box = cube_from_box(np.array([-0.04, -0.06, -0.02]), np.array([0.045, 0.02, 0.12]))
    scene = build_frame_scene(frame, rig, corners_tip=box)
    uv, ok = rig.cam0.project(se3_apply(tip_pose(2), box))
    assert ok.all()
    np.testing.assert_allclose(scene.gt[0].cube.corners_uv, uv, atol=1e-9)
    assert scene.gt[0].keypoints_uv.shape == (3, 2)
    assert np.isfinite(scene.gt[0].keypoints_uv).all()
    out = draw_camera(frame.images[0], scene, 0)  # no NaN cast into pixel coordinates
    assert out.shape == (480, 640, 3) and out.any()
    default = build_frame_scene(frame, rig)
    uv_hand, _ = rig.cam0.project(se3_apply(tip_pose(2), HAND_CUBE_TIP))
    np.testing.assert_allclose(default.gt[0].cube.corners_uv, uv_hand, atol=1e-9)


def test_hand_cube_from_metadata() -> None:
    box = cube_from_box(np.zeros(3), np.ones(3))
    np.testing.assert_array_equal(hand_cube_from_metadata({"hand_cube_tip": box.tolist()}), box)
    for bad in (None, {}, {"hand_cube_tip": [[1, 2, 3]]}, {"hand_cube_tip": "x"}):
        assert hand_cube_from_metadata(bad) is HAND_CUBE_TIP

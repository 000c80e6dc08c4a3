"""The in-memory data the views draw: one frame of a sequence and its predictions.

Views never open files. The command module reads a sequence and its prediction files with
``inspector.recording`` and hands the views these objects (one ``FrameInput`` at a time, so a
long sequence streams through in constant memory). Label dictionaries keep the layout of the
``/labels`` records (recordings/README.md); prediction records are turned into ``Prediction``
by ``prediction_from_record`` so that the drawing code does not depend on the file layout.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from inspector.labelling.cube import HAND_CUBE_TIP

__all__ = [
    "Detection",
    "FrameInput",
    "Prediction",
    "PredictionSource",
    "SequenceInfo",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Detection:
    """One detection of the model in one frame (all pixels at the sequence's full resolution).

    Attributes:
        score: class probability in [0, 1].
        boxes_xyxy: per camera index, the (4,) box (x0, y0, x1, y1), pixels.
        tip_uv: per camera index, the (2,) tip pixel.
        tip_z: per camera index, tip depth along that camera's z, metres (absent for 2D models).
        q_xyzw: (4,) orientation of the tip frame in cam0, (x, y, z, w), or None.
        keypoints_uvz: per camera index, (K, 3) keypoints (u, v in pixels, z in metres) or None.
        anchor_xyxy: per camera index, the (4,) default box the detection was decoded from.
        anchor_index: index of that default box in the model's anchors, or None.
        tip_cam0_xyz: (3,) tip in cam0, metres, as the file gives it (the model unprojects its
            (u, v, z) with cam0's fisheye model), or None.
    """

    score: float
    boxes_xyxy: dict[int, FloatArray] = field(default_factory=dict)
    tip_uv: dict[int, FloatArray] = field(default_factory=dict)
    tip_z: dict[int, float] = field(default_factory=dict)
    q_xyzw: FloatArray | None = None
    keypoints_uvz: dict[int, FloatArray] = field(default_factory=dict)
    anchor_xyxy: dict[int, FloatArray] = field(default_factory=dict)
    anchor_index: int | None = None
    tip_cam0_xyz: FloatArray | None = None


@dataclass(frozen=True)
class Prediction:
    """A model's output for one frame.

    Attributes:
        frame_index: index of the image pair in the sequence.
        timestamp_ns: the frame's timestamp (camera clock), ns.
        detections: by decreasing score; ``detections[0]`` is the prediction (NMS's best), the
            rest are the top-k candidates shown by the debugging layer.
        matched_anchors_xyxy: per camera index, (M, 4) default boxes that the matcher assigned
            to the ground truth (the training target), pixels; empty when unknown.
    """

    frame_index: int
    timestamp_ns: int
    detections: tuple[Detection, ...]
    matched_anchors_xyxy: dict[int, FloatArray] = field(default_factory=dict)

    @property
    def best(self) -> Detection | None:
        """The top detection, or None when the model returned nothing."""
        return self.detections[0] if self.detections else None


@dataclass(frozen=True)
class PredictionSource:
    """One prediction file, as the views name it.

    Attributes:
        name: display name (the model name, unique among the sources of a view).
        variant: model variant ("2d", "3d", "stereo3d", ...).
        metadata: the file's ``prediction`` metadata record.
    """

    name: str
    variant: str = ""
    metadata: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class SequenceInfo:
    """What the text panel shows about a sequence.

    Attributes:
        path: the sequence's file name (display only).
        sequence_id: the recording's UUID.
        num_frames: image pairs in the sequence.
        session: the ``session`` metadata (user, pattern, controller, lighting, ...).
        extra: any other metadata record worth showing (name -> mapping).
        hand_cube_tip: (8, 3) float64 corners of the cube the labels were computed with, metres,
            tip frame (the paper's hand cube, or an imported object's bounding box).
    """

    path: str
    sequence_id: str
    num_frames: int
    session: Mapping[str, Any] = field(default_factory=dict)
    extra: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    hand_cube_tip: NDArray[np.float64] = field(default_factory=lambda: HAND_CUBE_TIP)


@dataclass(frozen=True)
class FrameInput:
    """Everything the views draw for one frame.

    Attributes:
        index: frame index in the sequence.
        timestamp_ns: camera-clock timestamp, ns.
        images: (cam0, cam1) decoded images, (H, W) uint8 mono (or (H, W, 3) uint8 RGB); an
            entry may be None when ``encoded`` holds that image and no view needs the pixels.
        label: the frame's ``/labels`` record (dict, README layout), or None if unlabelled.
        predictions: one entry per prediction source, in source order; None where that file
            has no record for this frame.
        T_vicon_headset: (4, 4) headset pose in the Vicon frame at this frame, or None.
        T_headset_cam0: (4, 4) hand-eye calibration, or None when unknown.
        encoded: (cam0, cam1) the images as stored (PNG or JPEG bytes), or None; Rerun logs
            these as they are instead of re-encoding the pixels.
    """

    index: int
    timestamp_ns: int
    images: tuple[NDArray[np.uint8] | None, NDArray[np.uint8] | None]
    label: Mapping[str, Any] | None = None
    predictions: Sequence[Prediction | None] = ()
    T_vicon_headset: FloatArray | None = None
    T_headset_cam0: FloatArray | None = None
    encoded: tuple[bytes, bytes] | None = None

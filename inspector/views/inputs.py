"""The in-memory data the views draw: one frame of a sequence and its predictions.

Views never open files. The command module reads a sequence and its prediction files with
``inspector.recording`` and hands the views these objects (one ``FrameInput`` at a time, so a
long sequence streams through in constant memory). Labels and predictions are the typed records
of ``inspector.recording.records`` (``FrameLabel``, ``PredictionFrame``), validated by the reader,
so the drawing code never depends on the file layout.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from inspector.labelling.cube import HAND_CUBE_TIP
from inspector.recording.records import FrameLabel, PredictionFrame

__all__ = [
    "FrameInput",
    "PredictionSource",
    "SequenceInfo",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class PredictionSource:
    """One prediction file, as the views name it.

    Attributes:
        name: display name (the model name, unique among the sources of a view).
        variant: model variant ("2d", "3d", "stereo3d", ...).
        metadata: the file's ``prediction`` metadata record.
        orientation: the file gives the tip's orientation on some frame; False for a variant
            that predicts none (and a track of one without IMU): the views say "not predicted
            by this variant" where its orientation errors would be.
    """

    name: str
    variant: str = ""
    metadata: Mapping[str, Any] = field(default_factory=dict)
    orientation: bool = True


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
        label: the frame's ``/labels`` record, or None if unlabelled.
        predictions: one entry per prediction source, in source order; None where that file
            has no record for this frame.
        matched_anchors_xyxy: per prediction source, the (M, 4) float64 cam0 default boxes
            that the model's matcher assigns to the labelled box (the training target), pixels;
            None where unknown (no label, no box, or the anchors cannot be rebuilt).
        T_vicon_headset: (4, 4) headset pose in the Vicon frame at this frame, or None.
        T_headset_cam0: (4, 4) hand-eye calibration, or None when unknown.
        encoded: (cam0, cam1) the images as stored (PNG or JPEG bytes), or None; Rerun logs
            these as they are instead of re-encoding the pixels.
    """

    index: int
    timestamp_ns: int
    images: tuple[NDArray[np.uint8] | None, NDArray[np.uint8] | None]
    label: FrameLabel | None = None
    predictions: Sequence[PredictionFrame | None] = ()
    matched_anchors_xyxy: Sequence[FloatArray | None] = ()
    T_vicon_headset: FloatArray | None = None
    T_headset_cam0: FloatArray | None = None
    encoded: tuple[bytes, bytes] | None = None

"""Prediction files (``inspector predict``): a model's output for every frame of a sequence.

A ``predictions`` recording (recordings/README.md, "Predictions") with one ``/pred/frame`` JSON
message per frame, logged at the frame's timestamp, in the recording's pixel coordinates::

    {"frame_index": int, "timestamp_ns": int,
     "score": float,                      # best detection's class probability (0 if none)
     "box_xyxy": [x0, y0, x1, y1] | null, # its box, cam0
     "anchor_index": int | null,          # the default box it was decoded from
     "tip_uv0": [u, v] | null, "tip_z0": m | null, "tip_uv1": ..., "tip_z1": ...,
     "tip_cam0_xyz": [x, y, z] | null,    # the lifted 3D tip in cam0, metres
     "tip_flag": "" | "non_finite" | "outside_fov" | "behind_camera" | "too_far" | null,
                                          # "" = the tip passed the lifting rule; else it is
                                          # not to be trusted (null: no 3D tip in the variant)
     "q_cam0_tip_xyzw": [x, y, z, w] | null, "ypr_cam0_tip": [yaw, pitch, roll] | null,
     "detections": [                       # top-k after NMS, by decreasing score
        {"score", "box_xyxy", "anchor_index", "anchor_xyxy",
         "fields": {"tip_uv0", "tip_z0", "tip_uv1", "tip_z1", "keypoints_uvz0", ...,
                    "bin", "yaw_bin", ...},  # each field component's record_fields
         "tip_cam0_xyz", "tip_flag", "q_cam0_tip_xyzw", "ypr_cam0_tip"}, ...]}

Metadata ``prediction``: ``{"sequence_id" (of the source), "source", "model", "variant",
"checkpoint", "checkpoint_sha256", "runtime", "top_k", "input_size", "anchors"}``. The
source sequence is only read.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch

from inspector.errors import InputError
from inspector.geometry.lift import scale_pixels
from inspector.geometry.rig import StereoRig
from inspector.geometry.transforms import q_xyzw_from_R
from inspector.recording.records import Detection, PredictionFrame

from .inference import Runtime, detection_fields, lift_detection, torch_runtime
from .postprocess import Detections
from .variants import SSDAFParts

__all__ = ["PRED_TOPIC", "detection_record", "predict_recording"]

log = logging.getLogger(__name__)

PRED_TOPIC = "/pred/frame"


def _box_to_rec(xyxy: np.ndarray, scale: float) -> list[float]:
    """(4,) xyxy box in network-input pixels to the recording's."""
    return scale_pixels(np.asarray(xyxy, np.float64).reshape(2, 2), 1.0 / scale).reshape(4).tolist()


def _list(v: Any) -> Any:
    if v is None:
        return None
    a = np.asarray(v, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        return None
    return a.tolist()


def detection_record(
    parts: SSDAFParts, det: Detections, k: int, rig_input: StereoRig, scale: float
) -> Detection:
    """The record of detection ``k`` of a frame, in the recording's pixels.

    Args:
        rig_input: the recording's rig scaled to the network input.
        scale: network input width / recording width.
    """
    lifted = lift_detection(parts, det, k, rig_input)
    fields_k = detection_fields(det, k)
    a = parts.model.anchors[int(det.anchor_idxs[k])].numpy().astype(np.float64)
    anchor_xyxy = np.array([a[0] - a[2] / 2, a[1] - a[3] / 2, a[0] + a[2] / 2, a[1] + a[3] / 2])
    fields: dict[str, Any] = {}
    for comp in parts.components:
        fields.update(comp.record_fields(fields_k, lifted, scale))
    R = lifted.R_cam0_tip
    # Through the record class: the layout is recordings/README.md's, and every value is
    # checked (finite, shapes) as any reader will check it.
    return Detection.from_json(
        {
            "score": float(det.scores[k]),
            "box_xyxy": _box_to_rec(det.boxes[k].numpy(), scale),
            "anchor_index": int(det.anchor_idxs[k]),
            "anchor_xyxy": _box_to_rec(anchor_xyxy, scale),
            "fields": fields,
            "tip_cam0_xyz": _list(lifted.tip_cam0_xyz),
            "tip_flag": lifted.tip_flag,
            "q_cam0_tip_xyzw": None if R is None else q_xyzw_from_R(R).tolist(),
            "ypr_cam0_tip": _list(lifted.ypr),
        },
        f"detections[{k}]",
    )


def frame_record(
    parts: SSDAFParts,
    det: Detections,
    frame_index: int,
    timestamp_ns: int,
    rig_input: StereoRig,
    scale: float,
) -> PredictionFrame:
    """The ``/pred/frame`` record of one frame (module docstring)."""
    return PredictionFrame(
        frame_index=int(frame_index),
        timestamp_ns=int(timestamp_ns),
        detections=tuple(
            detection_record(parts, det, k, rig_input, scale) for k in range(len(det))
        ),
    )


def predict_recording(
    parts: SSDAFParts,
    source: str | Path,
    out: str | Path,
    *,
    model_name: str,
    checkpoint: str | Path | None = None,
    checkpoint_sha256: str = "",
    runtime: Runtime | None = None,
    runtime_name: str = "torch",
    top_k: int = 5,
    batch_size: int = 8,
    progress: bool = False,
) -> int:
    """Writes the predictions file of ``source``; returns the number of frames predicted.

    The file is written under a temporary name beside ``out`` and renamed over it only when
    complete (`SequenceWriter` with ``keep_partial=False``): a kill or an error while an
    existing predictions file is replaced leaves the old one.

    ``progress`` shows the frames done on stderr: tqdm's bar on a terminal, otherwise a plain
    line every 10 s or 10 % (`inspector.progress.Progress`).

    Raises:
        InputError: ``out`` is the source or the checkpoint (by inode: a hard link too).
        RecordingError: the source cannot be read.
        OutputError: ``out`` cannot be written (disk full...).
    """
    from inspector.outputs import check_output
    from inspector.recording.reader import SequenceReader
    from inspector.recording.writer import SequenceWriter

    source, out = Path(source), Path(out)
    if out.exists() and out.resolve() == source.resolve():
        raise InputError("the predictions file would overwrite its sequence", path=out)
    inputs = [source, checkpoint]
    check_output(out, inputs=inputs)
    run = runtime or torch_runtime(parts)
    h, w = parts.config.image_size
    n = 0
    with SequenceReader(source) as reader:
        rig = reader.rig
        scale = w / rig.cam0.width
        rig_in = rig.scaled(w, h)
        meta = {
            "prediction": {
                "sequence_id": reader.sequence_id,
                "source": source.name,
                "model": model_name,
                "variant": parts.config.variant,
                "title": parts.title,
                "checkpoint": "" if checkpoint is None else str(checkpoint),
                "checkpoint_sha256": checkpoint_sha256,
                "runtime": runtime_name,
                "top_k": top_k,
                "input_size": [h, w],
                "anchors": parts.config.anchors.to_dict(),
            }
        }
        from inspector.progress import Progress

        # A bar on a terminal, plain lines in a log (inspector.progress).
        bar = Progress(reader.num_frames, desc="predict", unit="frame", enabled=progress)
        with SequenceWriter(
            out,
            kind="predictions",
            metadata=meta,
            sequence_id=reader.sequence_id,
            inputs=inputs,
            keep_partial=False,
            clean_stale=True,
        ) as writer:
            batch: list[Any] = []

            def flush() -> None:
                nonlocal n
                if not batch:
                    return
                imgs = []
                for fr in batch:
                    pair = [
                        cv2.resize(im, (w, h), interpolation=cv2.INTER_AREA)
                        if im.shape != (h, w)
                        else im
                        for im in (fr.image0, fr.image1)
                    ]
                    imgs.append(np.stack(pair) if parts.stereo else pair[0][None])
                x = torch.from_numpy(np.stack(imgs)).float().div_(255.0)
                dets = parts.postprocess(run(x), parts.model.anchors, top_k=top_k)
                for fr, d in zip(batch, dets, strict=True):
                    writer.write_json(
                        PRED_TOPIC,
                        fr.timestamp_ns,
                        frame_record(parts, d, fr.index, fr.timestamp_ns, rig_in, scale).to_json(),
                    )
                n += len(batch)
                bar.update(len(batch))
                batch.clear()

            for fr in reader.iter_frames():
                batch.append(fr)
                if len(batch) == batch_size:
                    flush()
            flush()
        bar.close()
    log.info("wrote %d predictions to %s", n, out)
    return n

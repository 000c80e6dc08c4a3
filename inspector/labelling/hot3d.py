"""``inspector import-hot3d``: one HOT3D-Clips clip → a labelled sequence for one chosen object.

HOT3D (Meta, 2024) films handheld objects with egocentric stereo monochrome fisheye cameras
(Aria's SLAM pair, Quest 3's tracking pair; Fisheye624 models) and tracks them by optical motion
capture: the public dataset closest to the paper's. The clip becomes a ``labelled`` recording
whose "controller" is the chosen object (``--object ID``, its BOP id in ``objects.json``):

- the object's pose is the tip frame: ``T_cam0_tip = inv(T_world_cam0) @ T_world_object``;
- its model's bounding box (``obj_<ID:06d>.glb``, ``glb.glb_bounding_box``) is the hand cube,
  so the labels' ``cube_uv`` and ``box_xyxy`` are the object's box (metadata
  ``labelling.hand_cube_tip``, which the views draw);
- the headset (device) pose is ``T_vicon_headset = T_world_cam0 @ inv(T_device_cam0)`` on
  ``/vicon/headset`` and the object's on ``/vicon/controller`` (``T_cb_tip`` = identity), both at
  the frames' times in the device clock (HOT3D has one clock: the clock model is the identity),
  the ``vicon`` frame being HOT3D's world;
- cleaning: the paper's ``out_of_range`` (tip farther than 1 m from cam0); ``vicon_lost`` where a
  frame does not annotate the object (``/vicon/status`` says so); no ``reinit`` (clips are
  curated); and ``not_visible`` where ``visibilities_modeled`` of cam0 is at most
  ``min_visibility``. Frames are flagged, never dropped: every frame of the clip is in the file.
  Each ``/labels`` record also carries ``"visibility": [cam0, cam1]`` (null when not annotated).

The clip has no IMU, no hand-eye or tip capture and no marker positions: the result needs none
(it is already labelled), but ``inspector audit`` cannot measure a marker share on it.
"""

from __future__ import annotations

import dataclasses
import heapq
import logging
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from inspector.errors import InputError
from inspector.geometry.conventions import T_to_list
from inspector.geometry.transforms import se3_inverse
from inspector.outputs import check_output
from inspector.recording import schema as s
from inspector.recording.writer import SequenceWriter

from .cleaning import MAX_RANGE_M, NOT_VISIBLE, flag_frames, tracking_timeline
from .clock import ClockModel
from .cube import TIP_KEYPOINTS, cube_from_box
from .glb import glb_bounding_box
from .hot3d_clip import STREAMS, Hot3dClip, open_clip
from .labels import Calibrations, compute_labels
from .pipeline import LABELLING_META, label_stream_writes

__all__ = ["MODEL_FOLDERS", "Hot3dReport", "find_model", "import_hot3d_clip"]

log = logging.getLogger(__name__)

#: Where HOT3D-Clips keeps the object models, relative to the folder that holds the clip's split
#: folder (``$HOT3DC/train_aria/clip-*.tar`` → ``$HOT3DC/object_models_eval``), in preference order.
MODEL_FOLDERS = ("object_models_eval", "object_models")
#: Cam1's image timestamps may differ from cam0's by this much before a warning, ns.
_PAIR_SKEW_WARN_NS = 1_000_000


@dataclass(frozen=True)
class Hot3dReport:
    """What ``import_hot3d_clip`` wrote.

    Attributes:
        frames: image pairs written (all of the clip's).
        counts: frames per cleaning reason plus ``kept``, ``dropped``, ``total``.
        model: the object model whose box is the hand cube.
        box_m: (lo, hi) corners of that box, metres, object frame.
        device: ``Aria`` or ``Quest3``.
    """

    frames: int
    counts: dict[str, int]
    model: Path
    box_m: tuple[list[float], list[float]]
    device: str


def find_model(clip_path: Path, object_id: str, models: Path | None) -> Path:
    """The object's ``obj_<ID:06d>.glb``: in ``models``, or in ``MODEL_FOLDERS`` beside the
    clip's split folder (or beside the clip).

    Raises:
        InputError: no such model file.
    """
    try:
        name = f"obj_{int(object_id):06d}.glb"
    except ValueError:
        raise InputError(
            f"object id {object_id!r}: expected an integer (a BOP id of objects.json)",
            field="--object",
        ) from None
    if models is not None:
        path = Path(models) / name
        if not path.is_file():
            raise InputError(f"no {name} in the models folder", path=models)
        return path
    clip = clip_path.resolve()
    for root in (clip.parent.parent, clip.parent):
        for folder in MODEL_FOLDERS:
            if (root / folder / name).is_file():
                return root / folder / name
    raise InputError(
        f"no object model {name} found in {' or '.join(MODEL_FOLDERS)} beside the clip: pass "
        "--models DIR (HOT3D-Clips' object_models_eval folder)",
        path=clip_path,
    )


def _status_events(frame_ns: np.ndarray, annotated: np.ndarray) -> list[tuple[int, bool]]:
    """``/vicon/status`` events of the object: untracked from a frame that does not annotate it,
    tracked again from the next one that does."""
    events, tracked = [], True
    for t, ok in zip(frame_ns, annotated, strict=True):
        if bool(ok) != tracked:
            tracked = bool(ok)
            events.append((int(t), tracked))
    return events


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def import_hot3d_clip(
    clip_path: str | Path,
    out: str | Path,
    *,
    object_id: str | int,
    models: str | Path | None = None,
    image_format: str = "png",
    min_visibility: float = 0.0,
    progress: Callable[[int, int], None] | None = None,
) -> Hot3dReport:
    """Converts one clip into a labelled recording (module docstring).

    Args:
        clip_path: ``clip-<ID>.tar`` or its extracted folder.
        out: the ``.mcap`` to write (a temporary file beside it is renamed over it when
            complete; never one of the inputs).
        object_id: the object (BOP id) that plays the controller.
        models: folder of ``obj_<ID:06d>.glb``; None looks beside the clip (``find_model``).
        image_format: ``png`` (lossless copy of the decoded JPEG pixels), ``jpeg`` (re-encoded)
            or ``raw`` (``foxglove.RawImage``).
        min_visibility: a frame whose cam0 ``visibilities_modeled`` is at most this is flagged
            ``not_visible`` (0: only frames where nothing of the object is visible).
        progress: ``progress(done, total)`` over the frames.

    Raises:
        InputError: a missing file or stream, an unknown object id, a bad calibration (wrong
            parameter count, non-unit quaternion), an output that is an input.
    """
    clip_path, out = Path(clip_path), Path(out)
    if not 0.0 <= float(min_visibility) < 1.0:
        raise InputError(f"min_visibility must be in [0, 1), got {min_visibility}")
    if not out.parent.is_dir():
        raise InputError("output folder does not exist", path=out.parent)
    with open_clip(clip_path, object_id=object_id) as clip:
        model = find_model(clip_path, clip.object_id, None if models is None else Path(models))
        inputs = [*clip.input_files(), model]
        for src in inputs:
            if _same_file(out, src):
                raise InputError("the output would overwrite an input; choose another -o", path=out)
        check_output(out, inputs=inputs)  # hard links, folders, read-only: before any work
        lo, hi = glb_bounding_box(model)
        cube = cube_from_box(lo, hi)
        counts = _write(
            clip, out, inputs, cube, model, image_format, float(min_visibility), progress
        )
        return Hot3dReport(len(clip.frames), counts, model, (lo.tolist(), hi.tolist()), clip.device)


def _write(
    clip: Hot3dClip,
    out: Path,
    inputs: list[Path],
    cube: np.ndarray,
    model: Path,
    image_format: str,
    min_visibility: float,
    progress: Callable[[int, int], None] | None,
) -> dict[str, int]:
    frames = clip.frames
    rig = clip.rig
    n = len(frames)
    frame_ns = np.array([f.timestamp_ns for f in frames], dtype=np.int64)
    skew = np.abs(np.array([f.timestamp1_ns for f in frames], dtype=np.int64) - frame_ns)
    if skew.max() > _PAIR_SKEW_WARN_NS:
        log.warning(
            "%s: cam1's images are up to %.2f ms off cam0's; the pair is stored at cam0's time",
            clip.path,
            skew.max() / 1e6,
        )
    T_device_cam0 = clip.T_device_cam0
    T_world_device = np.stack([f.T_world_cam[0] for f in frames]) @ se3_inverse(T_device_cam0)
    annotated = np.array([f.T_world_object is not None for f in frames])
    if not annotated.any():
        raise InputError(
            f"object {clip.object_id} has no pose in any frame of the clip", path=clip.path
        )
    T_world_object = np.stack([f.T_world_object for f in frames if f.T_world_object is not None])
    status = _status_events(frame_ns, annotated)
    timelines = [
        tracking_timeline(frame_ns),
        tracking_timeline(
            frame_ns[annotated],
            status_ns=np.array([t for t, _ in status], dtype=np.int64),
            status_tracked=np.array([ok for _, ok in status], dtype=bool),
        ),
    ]
    labels = compute_labels(
        np.arange(n),
        frame_ns,
        rig,
        Calibrations(T_device_cam0, np.eye(4), ClockModel(ref_ns=int(frame_ns[0]))),
        (frame_ns, T_world_device),
        (frame_ns[annotated], T_world_object),
        timelines,
        reinit_frames=0,
        cube_tip=cube,
    )
    vis = [f.visibility for f in frames]
    not_visible = np.array([v is not None and v[0] <= min_visibility for v in vis])
    labels = dataclasses.replace(
        labels, cleaning=flag_frames(labels.cleaning, NOT_VISIBLE, not_visible)
    )
    counts = labels.cleaning.counts()
    counts.setdefault(NOT_VISIBLE, 0)
    w0, h0 = rig.cam0.size
    session = {
        "source": "hot3d-clips",
        "clip": clip.name,
        "device": clip.device,
        "object_id": int(clip.object_id),
        "controller": f"hot3d object {clip.object_id}",
        "pattern": "hot3d",
        "frames": n,
        "size": f"{w0}x{h0}",
        "streams": {"cam0": STREAMS[0], "cam1": STREAMS[1]},
    }
    labelling: dict[str, Any] = {
        "source": "hot3d-clips",
        "T_headset_cam0": T_to_list(T_device_cam0),
        "T_cb_tip": T_to_list(np.eye(4)),
        "clock": {"offset_ns": 0, "drift_ppm": 0.0, "ref_ns": int(frame_ns[0])},
        "counts": counts,
        "rules": {
            "max_range_m": MAX_RANGE_M,
            "reinit_frames": 0,
            "min_visibility": min_visibility,
            "reasons": ["out_of_range", "vicon_lost", NOT_VISIBLE],
        },
        "hand_cube_tip": cube.tolist(),
        "keypoints_tip": TIP_KEYPOINTS.tolist(),
        "object_model": model.name,
        "raw_file": clip.path.name,
    }

    def pairs() -> Iterator[tuple[int, int, Callable[[SequenceWriter], None]]]:
        for i, f in enumerate(frames):

            def write(w: SequenceWriter, i: int = i, f: Any = f) -> None:
                w.write_images(i, f.timestamp_ns, *clip.images(f))
                if progress is not None:
                    progress(i + 1, 2 * n)

            yield int(f.timestamp_ns), 0, write

    def poses(topic: str, times: np.ndarray, Ts: np.ndarray, order: int) -> Iterator[Any]:
        for t, T in zip(times, Ts, strict=True):
            yield (
                int(t),
                order,
                lambda w, t=int(t), T=T: w.write_pose(topic, t, T, frame_id="vicon"),
            )

    def statuses() -> Iterator[Any]:
        for t, ok in status:
            msg = {"subject": "controller", "tracked": ok}
            yield int(t), 3, lambda w, t=int(t), m=msg: w.write_json(s.TOPIC_VICON_STATUS, t, m)

    def extra(i: int) -> dict[str, Any]:
        v = vis[i]
        return {"visibility": None if v is None else np.array([v[0], v[1]], dtype=float)}

    def step(done: int, total: int) -> None:
        if progress is not None:
            progress(n + done, 2 * n)

    label_writes = (
        (t, 4, write)
        for t, write in label_stream_writes(rig, labels, progress=step, cube_tip=cube, extra=extra)
    )
    streams = [
        pairs(),
        poses(s.TOPIC_VICON_HEADSET, frame_ns, T_world_device, 1),
        poses(s.TOPIC_VICON_CONTROLLER, frame_ns[annotated], T_world_object, 2),
        statuses(),
        label_writes,
    ]
    # Every stream in time order, merged (a cut file keeps each up to about a second before the
    # cut); written beside `out`, renamed when complete, never over an input.
    with SequenceWriter(
        out,
        kind="labelled",
        rig=rig,
        metadata={s.META_SESSION: session},
        image_format=image_format,
        inputs=inputs,
        keep_partial=False,
        clean_stale=True,
    ) as w:
        for _, _, write in heapq.merge(*streams, key=lambda m: (m[0], m[1])):
            write(w)
        w.add_metadata(LABELLING_META, labelling)
    return counts

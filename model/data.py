"""Loading labelled recordings (``inspector label``'s output) into a ``FrameSet``.

Reads ``/labels`` and the image pairs with ``SequenceReader``; never imports a viewer. Frames
whose label has ``kept = false`` are left out, as are frames a cleaned manifest excludes
(``inspector export``'s ``manifest.json``: ``{"sequences": [{"sequence_id", "recording"}, ...],
"exclude": [{"sequence_id", "timestamp_ns", ...}, ...]}``). Frames without a GT box stay in as
negatives. 640x480 recordings are downscaled to the input size (``cv2.INTER_AREA``), labels
scaled with them; recordings already at the input size are used as is.
"""

from __future__ import annotations

import functools
import json
import logging
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from inspector.errors import InputError, ModelError
from inspector.recording.inputs import labelled_recordings, require_labels
from inspector.recording.records import FrameLabel

from .frames import TARGET_FIELDS, FrameSet, SequenceInfo
from .targets import frame_targets

__all__ = ["Manifest", "find_recordings", "load_frames", "load_manifest", "resolve_data"]

log = logging.getLogger(__name__)

LABELS_TOPIC = "/labels"


@dataclass(frozen=True)
class Manifest:
    """A cleaned manifest: recordings it lists and (sequence_id, timestamp_ns) it excludes."""

    path: Path
    recordings: list[Path]
    exclude: dict[tuple[str, int], str]


def load_manifest(path: str | Path) -> Manifest:
    """Reads a cleaned manifest (JSON).

    Raises:
        InputError: unreadable, not JSON, or entries lacking sequence_id / timestamp_ns.
    """
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read the manifest as JSON: {exc}", path=path) from None
    if not isinstance(doc, dict) or not isinstance(doc.get("exclude", []), list):
        raise InputError('expected a JSON object with an "exclude" list', path=path)
    exclude: dict[tuple[str, int], str] = {}
    for k, e in enumerate(doc.get("exclude", [])):
        try:
            exclude[(str(e["sequence_id"]), int(e["timestamp_ns"]))] = str(e.get("reason", ""))
        except (KeyError, TypeError, ValueError):
            raise InputError(
                f"exclude[{k}] needs sequence_id and timestamp_ns", path=path, field="exclude"
            ) from None
    recs = []
    for s in doc.get("sequences", []) or []:
        r = s.get("recording") if isinstance(s, dict) else None
        if r:
            p = Path(r)
            recs.append(p if p.is_absolute() else (path.parent / p))
    return Manifest(path, recs, exclude)


def find_recordings(root: str | Path) -> list[Path]:
    """Labelled-recording candidates under a folder (or the file itself), sorted.

    Prediction, track and audit files are skipped (`inspector.recording.inputs`).
    """
    return labelled_recordings([root])


def resolve_data(
    data: str | Path | Iterable[str | Path], *, manifest: str | Path | None = None
) -> tuple[list[Path], Manifest | None]:
    """Recordings and manifest from ``--data`` (folders, files or a manifest .json) and
    ``--manifest``."""
    items = [data] if isinstance(data, str | Path) else list(data)
    recs: list[Path] = []
    man = load_manifest(manifest) if manifest is not None else None
    named = [Path(item) for item in items if Path(item).suffix != ".json"]
    if named:
        # All at once, so a shell glob's prediction files are skipped (and said so once).
        recs.extend(labelled_recordings(named))
    for item in items:
        p = Path(item)
        if p.suffix == ".json":
            if man is not None:
                raise InputError("two manifests given (in --data and --manifest)", path=p)
            man = load_manifest(p)
            if not man.recordings:
                raise InputError(
                    'the manifest lists no "sequences" with a "recording": pass the recordings '
                    "with --data and the manifest with --manifest",
                    path=p,
                )
            recs.extend(man.recordings)
    if not recs:
        raise InputError(f"no .mcap recordings found in {', '.join(map(str, items))}")
    return recs, man


def _resize(img: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    h, w = size
    if img.shape == (h, w):
        return img
    return cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)


def load_sequence(
    path: str | Path,
    *,
    input_size: tuple[int, int] = (240, 320),
    exclude: dict[tuple[str, int], str] | None = None,
    num_keypoints: int = 4,
    keep_unkept: bool = False,
    used_exclusions: set[tuple[str, int]] | None = None,
    seen_frames: dict[str, set[int]] | None = None,
    stride: int = 1,
    users: set[int] | None = None,
) -> FrameSet:
    """One labelled recording as a ``FrameSet``.

    Args:
        path: labelled ``.mcap``.
        input_size: (height, width) of the network input.
        exclude: (sequence_id, timestamp_ns) frames to leave out.
        keep_unkept: keep frames with ``kept = false`` too (prediction and review use them).
        used_exclusions: filled with the exclusions that matched a frame of this sequence.
        seen_frames: filled with {sequence_id: every frame timestamp of the recording}.
        stride: take every ``stride``-th frame (consecutive frames are nearly identical).
        users: when given, a sequence of another user yields no frame (images not decoded).

    Raises:
        ModelError: the recording holds no ``/labels`` (not labelled).
        RecordingError: a label is malformed or not finite (``SequenceReader.labels``).
    """
    from inspector.recording.reader import SequenceReader

    path = Path(path)
    with SequenceReader(path) as reader:
        require_labels(reader, error=ModelError)
        rig = reader.rig
        w_rec, h_rec = int(rig.cam0.width), int(rig.cam0.height)
        scale = input_size[1] / w_rec
        if abs(input_size[0] / h_rec - scale) > 1e-9:
            raise ModelError(
                f"recording is {w_rec}x{h_rec}: its aspect differs from the input "
                f"{input_size[1]}x{input_size[0]}",
                path=path,
            )
        session = reader.metadata.get("session", {}) or {}
        try:
            user = int(session.get("user", -1))
        except (TypeError, ValueError):
            user = -1
        seq_id = reader.sequence_id
        T_cam1_cam0 = rig.T_cam1_cam0
        ts_frames = reader.timestamps_ns
        if seen_frames is not None:
            seen_frames[seq_id] = {int(t) for t in ts_frames}
        labels: dict[int, FrameLabel] = {lab.frame_index: lab for lab in reader.labels()}
        exclude = exclude or {}
        rows: dict[str, list[Any]] = {
            k: [] for k in ("images", *TARGET_FIELDS, "frame_index", "timestamp_ns")
        }
        wanted = users is None or user in users
        for i in range(0, reader.num_frames if wanted else 0, stride):
            lab = labels.get(i)
            if lab is None:
                continue
            ts = int(ts_frames[i])
            if not lab.kept and not keep_unkept:
                continue
            key = (seq_id, ts)
            if key in exclude:
                if used_exclusions is not None:
                    used_exclusions.add(key)
                continue
            try:
                t = frame_targets(
                    lab,
                    scale=scale,
                    T_cam1_cam0=T_cam1_cam0,
                    num_keypoints=num_keypoints,
                    input_size=input_size,
                )
            except ValueError as exc:
                raise ModelError(
                    f"malformed label: {exc}", path=path, topic=LABELS_TOPIC, frame=i
                ) from None
            fr = reader.frame(i)
            rows["images"].append(
                np.stack([_resize(fr.image0, input_size), _resize(fr.image1, input_size)])
            )
            for k in TARGET_FIELDS:
                rows[k].append(getattr(t, k))
            rows["frame_index"].append(i)
            rows["timestamp_ns"].append(ts)
        info = SequenceInfo(str(path), seq_id, user, rig.to_dict(), w_rec, h_rec)
    n = len(rows["images"])
    h, w = input_size
    k = num_keypoints
    empty = {
        "images": np.zeros((0, 2, h, w), np.uint8),
        "has_box": np.zeros((0, 2), bool),
        "box_xyxy": np.zeros((0, 2, 4)),
        "tip_uv": np.zeros((0, 2, 2)),
        "tip_z": np.zeros((0, 2)),
        "tip_range": np.zeros((0, 2)),
        "q_xyzw": np.zeros((0, 2, 4)),
        "ypr": np.zeros((0, 2, 3)),
        "ypr_ray": np.zeros((0, 2, 3)),
        "keypoints_uvz": np.zeros((0, 2, k, 3)),
        "T_cam0_tip": np.zeros((0, 4, 4)),
        "frame_index": np.zeros(0, np.int64),
        "timestamp_ns": np.zeros(0, np.int64),
    }
    arrays = {key: (np.stack(v) if n else empty[key]) for key, v in rows.items()}
    arrays["frame_index"] = arrays["frame_index"].astype(np.int64)
    arrays["timestamp_ns"] = arrays["timestamp_ns"].astype(np.int64)
    return FrameSet(**arrays, seq_index=np.zeros(n, np.int64), sequences=[info])


@dataclass(frozen=True)
class LoadedSequence:
    """What loading one recording yields (:func:`load_one`).

    Attributes:
        frames: its usable frames.
        used_exclusions: the manifest's (sequence_id, timestamp_ns) that matched a frame.
        frame_times_ns: every frame timestamp of the recording, by sequence id.
    """

    frames: FrameSet
    used_exclusions: frozenset[tuple[str, int]]
    frame_times_ns: dict[str, set[int]]


def load_one(
    path: str | Path,
    *,
    input_size: tuple[int, int] = (240, 320),
    exclude: dict[tuple[str, int], str] | None = None,
    num_keypoints: int = 4,
    keep_unkept: bool = False,
    stride: int = 1,
) -> LoadedSequence:
    """:func:`load_sequence` with what it found returned, not filled in (a task's result)."""
    used: set[tuple[str, int]] = set()
    seen: dict[str, set[int]] = {}
    fs = load_sequence(
        path,
        input_size=input_size,
        exclude=exclude,
        num_keypoints=num_keypoints,
        keep_unkept=keep_unkept,
        used_exclusions=used,
        seen_frames=seen,
        stride=stride,
    )
    return LoadedSequence(fs, frozenset(used), seen)


#: ``map_sequences(load, recordings)``: ``load`` applied to each recording, results in order.
SequenceMap = Callable[[Callable[[Path], LoadedSequence], list[Path]], Iterable[LoadedSequence]]


def load_frames(
    recordings: list[Path],
    *,
    manifest: Manifest | None = None,
    input_size: tuple[int, int] = (240, 320),
    num_keypoints: int = 4,
    keep_unkept: bool = False,
    stride: int = 1,
    progress: bool = False,
    users: list[int] | None = None,
    map_sequences: SequenceMap | None = None,
) -> FrameSet:
    """Every usable frame of the recordings.

    Args:
        map_sequences: runs the per-recording loading (``inspector.cluster`` runs it as Ray
            tasks); default: one recording after the other here.

    Raises:
        ModelError: a recording has no labels, or no usable frame is left.
        InputError: the manifest names a sequence that is not among the recordings, or a
            timestamp that is no frame of its sequence.
    """
    exclude = manifest.exclude if manifest else {}
    used: set[tuple[str, int]] = set()
    sets = []
    seq_frames: dict[str, set[int]] = {}
    load = functools.partial(
        load_one,
        input_size=input_size,
        exclude=exclude,
        num_keypoints=num_keypoints,
        keep_unkept=keep_unkept,
        stride=stride,
    )
    if map_sequences is None:
        from inspector.progress import Progress

        bar = Progress(len(recordings), desc="load", unit="recording", enabled=progress)

        def _each() -> Iterable[LoadedSequence]:
            for p in recordings:
                yield load(p)
                bar.update()
            bar.close()

        loaded: Iterable[LoadedSequence] = _each()
    else:
        loaded = map_sequences(load, list(recordings))
    for got in loaded:
        sets.append(got.frames)
        used |= got.used_exclusions
        seq_frames.update(got.frame_times_ns)
    if manifest is not None:
        for sid, ts in exclude:
            if sid not in seq_frames:
                raise InputError(
                    f"manifest excludes a frame of sequence {sid} (t={ts} ns), which is not "
                    "among the recordings given",
                    path=manifest.path,
                    field="exclude",
                )
            if ts not in seq_frames[sid]:
                raise InputError(
                    f"manifest excludes t={ts} ns of sequence {sid}, which is no frame of it",
                    path=manifest.path,
                    field="exclude",
                )
    frames = FrameSet.concatenate(sets)
    if len(frames) == 0:
        raise ModelError(
            f"no usable labelled frame in {len(recordings)} recording(s) "
            "(every frame kept=false or excluded)"
        )
    log.info(
        "loaded %d frames from %d recordings (%d excluded by the manifest)",
        len(frames),
        len(recordings),
        len(used),
    )
    return frames

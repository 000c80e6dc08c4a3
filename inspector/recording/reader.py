"""`SequenceReader`: random and streaming access to a recording.

The reader opens the MCAP summary once and, on first use of a topic, reads that topic's message
indexes (one small read per chunk); afterwards fetching frame N reads and decompresses the one
chunk holding it, whatever N is. `iter_frames` keeps only the current chunk(s) and frame in
memory. Every malformed input raises a `RecordingError` naming the file, topic and frame.
"""

from __future__ import annotations

import dataclasses
import json
import logging
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from google.protobuf.message import DecodeError
from mcap.records import AttachmentIndex

from inspector.errors import InputError, InspectorError, RecordingError
from inspector.geometry import StereoRig
from inspector.geometry.transforms import T_from_q_xyzw_t

from . import messages as m
from . import schema as s
from .captures import capture_of, open_captures
from .imagecheck import check_encoded_image
from .mcapfile import McapFile, MessageLocations, RawMessage
from .metadata import decode_record
from .records import FrameLabel, PredictionFrame
from .validate import MAYBE_NONFINITE, nonfinite_field

__all__ = ["Frame", "FrameNotFoundError", "SequenceReader", "TopicInfo"]

log = logging.getLogger(__name__)


class FrameNotFoundError(InputError, LookupError):
    """No frame lies within the requested tolerance of a timestamp."""


class Frame(NamedTuple):
    """One stereo pair.

    Attributes:
        index: frame index (0-based, in time order).
        timestamp_ns: camera-clock time of both exposures, int ns.
        image0, image1: (H, W) uint8 mono8 images of cam0 and cam1.
    """

    index: int
    timestamp_ns: int
    image0: np.ndarray
    image1: np.ndarray


@dataclass(frozen=True)
class TopicInfo:
    """Summary of one topic: schema, encoding, count and first/last log time (ns)."""

    topic: str
    schema: str
    message_encoding: str
    count: int
    first_ns: int | None
    last_ns: int | None
    attachment: str | None = None  # the capture attachment holding it (``calib/tip.mcap``)

    @property
    def rate_hz(self) -> float | None:
        """Mean rate, (count - 1) / (last - first); None with fewer than 2 messages."""
        if self.count < 2 or self.first_ns is None or self.last_ns is None:
            return None
        span = self.last_ns - self.first_ns
        return (self.count - 1) * 1e9 / span if span > 0 else None


class SequenceReader:
    """Reads a recording written by `SequenceWriter` (or any conforming MCAP file).

    Args:
        path: the ``.mcap`` file.
        cache_chunks: decompressed chunks kept in memory (LRU).
        verify_crc: check each chunk's CRC when it is first read, and the summary's (a file
            damaged after it was written raises instead of reading back wrong values).

    Raises:
        InputError: no such file.
        RecordingError: not an MCAP file, no ``hmd_inspector`` metadata, unknown kind, bad
            calibration, a topic required by the file's kind missing.
        FormatVersionError: written by a newer major format version.
        TruncatedRecordingError: the file has no footer (its writer was killed).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        cache_chunks: int = 4,
        verify_crc: bool = True,
        data: bytes | None = None,
    ) -> None:
        self.path = Path(path)
        self._verify_crc = bool(verify_crc)
        self.mcap = McapFile(self.path, cache_chunks=cache_chunks, verify_crc=verify_crc, data=data)
        self._captures: dict[str, SequenceReader] | None = None
        self._capture_files: list[tuple[AttachmentIndex, SequenceReader]] = []
        try:
            self._init()
        except BaseException:
            self.mcap.close()
            raise

    def _init(self) -> None:
        self._metadata: dict[str, dict[str, Any]] = {}
        for rec in self.mcap.metadata_records():
            raw = dict(rec.metadata)
            self._metadata[rec.name] = raw if rec.name == s.META_HMD else decode_record(raw)
        hmd = self._metadata.get(s.META_HMD)
        if hmd is None:
            raise RecordingError(
                f"not an hmd-inspector recording: no {s.META_HMD!r} metadata record",
                path=self.path,
            )
        for key in ("format_version", "kind", "sequence_id"):
            if key not in hmd:
                raise RecordingError(
                    f"metadata {s.META_HMD!r} lacks {key!r}", path=self.path, field=key
                )
        hmd["format_version"] = s.decode_format_version(hmd["format_version"])
        s.check_format_version(hmd["format_version"], path=self.path)
        if hmd["kind"] not in s.KINDS:
            raise RecordingError(
                f"unknown kind {hmd['kind']!r}: expected one of {', '.join(s.KINDS)}",
                path=self.path,
                field="kind",
            )
        self.format_version: str = hmd["format_version"]
        self.kind: str = hmd["kind"]
        self.sequence_id: str = hmd["sequence_id"]
        self._rig: StereoRig | None = None
        if self.kind in s.KINDS_WITH_RIG:
            self._rig = self._load_rig()
        for topic in s.REQUIRED_TOPICS[self.kind]:
            if not self.has_topic(topic):
                raise RecordingError(
                    f"required topic missing from this {self.kind} recording",
                    path=self.path,
                    topic=topic,
                )
        self._frames: MessageLocations | None = None
        self._frames1: MessageLocations | None = None

    # ---------------------------------------------------------------------------------------
    # Lifecycle

    def close(self) -> None:
        for _index, cap in self._capture_files:
            cap.close()
        self.mcap.close()

    def __enter__(self) -> SequenceReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"SequenceReader({str(self.path)!r}, kind={self.kind!r})"

    # ---------------------------------------------------------------------------------------
    # Metadata and calibration

    @property
    def metadata(self) -> dict[str, dict[str, Any]]:
        """Every metadata record: name -> parsed dict (``hmd_inspector`` values are strings)."""
        return self._metadata

    def _load_rig(self) -> StereoRig:
        cal = self._metadata.get(s.META_CALIBRATION)
        if cal is None or "rig" not in cal:
            raise RecordingError(
                f"no {s.META_CALIBRATION!r} metadata record with the stereo rig",
                path=self.path,
                field=f"{s.META_CALIBRATION}.rig",
            )
        try:
            return StereoRig.from_dict(cal["rig"])
        except InspectorError as exc:
            field = f"{s.META_CALIBRATION}.rig" + (f".{exc.field}" if exc.field else "")
            raise RecordingError(
                f"bad stereo rig: {exc.detail}", path=self.path, field=field
            ) from None

    @property
    def rig(self) -> StereoRig:
        """The stereo rig of the ``calibration`` metadata record."""
        if self._rig is None:
            self._rig = self._load_rig()
        return self._rig

    @property
    def has_rig(self) -> bool:
        cal = self._metadata.get(s.META_CALIBRATION)
        return isinstance(cal, dict) and "rig" in cal

    # ---------------------------------------------------------------------------------------
    # Topics

    @property
    def captures(self) -> dict[str, SequenceReader]:
        """The calibration captures stored as attachments: topic -> the attachment's reader
        (kind ``calibration``, named ``FILE#calib/NAME.mcap``); empty for files that hold them
        as messages (written before 2026-12-18) or hold none."""
        if self._captures is None:
            found: dict[str, SequenceReader] = {}
            self._capture_files = open_captures(self.mcap, verify_crc=self._verify_crc)
            for _index, cap in self._capture_files:
                for topic in cap.mcap.topic_channels:
                    if topic in found:
                        log.warning(
                            "%s: %s is in two attachments; reading the first", self.path, topic
                        )
                        continue
                    found[topic] = cap
            self._captures = found
        return self._captures

    def capture_attachments(self) -> list[tuple[AttachmentIndex, SequenceReader]]:
        """Each capture attachment's index record and reader, in file order."""
        self.captures  # noqa: B018 (opens them)
        return list(self._capture_files)

    def _capture_reader(self, topic: str) -> SequenceReader | None:
        """The attachment holding ``topic``, when the file itself has no message on it."""
        if capture_of(topic) is None or self.mcap.topic_channels.get(topic):
            return None
        return self.captures.get(topic)

    def has_topic(self, topic: str) -> bool:
        """True when ``topic`` holds at least one message (in the file or a capture
        attachment)."""
        cap = self._capture_reader(topic)
        if cap is not None:
            return cap.has_topic(topic)
        return self.mcap.message_count(topic) > 0

    def topics(self) -> dict[str, TopicInfo]:
        """Every topic's schema, encoding, message count and first/last log time."""
        out = {}
        self.mcap.index_topics(self.mcap.topic_channels)
        for topic, cids in sorted(self.mcap.topic_channels.items()):
            ch = self.mcap.channels[cids[0]]
            sch = self.mcap.schemas.get(ch.schema_id)
            loc = self.mcap.locations(topic)
            out[topic] = TopicInfo(
                topic=topic,
                schema=sch.name if sch else "",
                message_encoding=ch.message_encoding,
                count=len(loc),
                first_ns=int(loc.times_ns[0]) if len(loc) else None,
                last_ns=int(loc.times_ns[-1]) if len(loc) else None,
            )
        for index, cap in self.capture_attachments():
            for topic, info in cap.topics().items():
                if topic not in out and self.captures.get(topic) is cap:
                    out[topic] = dataclasses.replace(info, attachment=index.name)
        return dict(sorted(out.items()))

    def message_times_ns(self, topic: str) -> np.ndarray:
        """(M,) int64 log times of ``topic``'s messages, sorted (from the index, no decoding)."""
        cap = self._capture_reader(topic)
        if cap is not None:
            return cap.message_times_ns(topic)
        return self.mcap.locations(topic).times_ns.copy()

    def _require(
        self, topic: str, schema_name: str | None = None, encoding: str | None = None
    ) -> MessageLocations:
        loc = self.mcap.locations(topic)
        if len(loc) == 0:
            raise RecordingError("no such topic in this recording", path=self.path, topic=topic)
        sch = self.mcap.schema_of(topic)
        if schema_name is not None and (sch is None or sch.name != schema_name):
            raise RecordingError(
                f"topic has schema {sch.name if sch else '(none)'!r}, expected {schema_name}",
                path=self.path,
                topic=topic,
            )
        if encoding is not None:
            enc = self.mcap.channels[self.mcap.topic_channels[topic][0]].message_encoding
            if enc != encoding:
                raise RecordingError(
                    f"topic has message encoding {enc!r}, expected {encoding!r}",
                    path=self.path,
                    topic=topic,
                )
        return loc

    def _parse(
        self,
        cls: Any,
        raw: RawMessage,
        topic: str,
        *,
        frame: int | None = None,
        k: int | None = None,
    ) -> Any:
        try:
            return cls.FromString(raw.data)
        except DecodeError as exc:
            where = "" if k is None else f"message {k} (t={raw.log_time} ns): "
            raise RecordingError(
                f"{where}cannot decode {cls.DESCRIPTOR.full_name}: {exc}",
                path=self.path,
                topic=topic,
                frame=frame,
            ) from None

    # ---------------------------------------------------------------------------------------
    # Frames

    def _frame_index(self) -> MessageLocations:
        if self._frames is not None:
            return self._frames
        self.mcap.index_topics(s.IMAGE_TOPICS)
        loc0 = self._require_image_topic(s.TOPIC_CAM0_IMAGE)
        loc1 = self._require_image_topic(s.TOPIC_CAM1_IMAGE)
        n = min(len(loc0), len(loc1))
        mismatch = np.flatnonzero(loc0.times_ns[:n] != loc1.times_ns[:n])
        if len(mismatch) or len(loc0) != len(loc1):
            i = int(mismatch[0]) if len(mismatch) else n
            t0 = int(loc0.times_ns[i]) if i < len(loc0) else None
            t1 = int(loc1.times_ns[i]) if i < len(loc1) else None
            raise RecordingError(
                f"cam0 and cam1 images are not paired: {len(loc0)} vs {len(loc1)} images, first "
                f"difference at pair {i} (cam0 t={t0} ns, cam1 t={t1} ns)",
                path=self.path,
                topic=s.TOPIC_CAM1_IMAGE,
                frame=i,
            )
        dup = np.flatnonzero(np.diff(loc0.times_ns) <= 0)
        if len(dup):
            i = int(dup[0]) + 1
            raise RecordingError(
                f"two image pairs share timestamp {int(loc0.times_ns[i])} ns",
                path=self.path,
                topic=s.TOPIC_CAM0_IMAGE,
                frame=i,
            )
        self._frames, self._frames1 = loc0, loc1
        return loc0

    @property
    def num_frames(self) -> int:
        """Number of image pairs (0 for files without camera images)."""
        if not self.has_topic(s.TOPIC_CAM0_IMAGE) and not self.has_topic(s.TOPIC_CAM1_IMAGE):
            return 0
        return len(self._frame_index())

    @property
    def timestamps_ns(self) -> np.ndarray:
        """(num_frames,) int64 camera-clock timestamps of the pairs, strictly increasing."""
        if self.num_frames == 0:
            return np.zeros(0, dtype=np.int64)
        return self._frame_index().times_ns.copy()

    def _expected_size(self) -> tuple[int, int] | None:
        if self.has_rig:
            return (int(self.rig.cam0.height), int(self.rig.cam0.width))
        return None

    def _require_image_topic(self, topic: str) -> MessageLocations:
        """Locations of an image topic: ``foxglove.CompressedImage`` or ``foxglove.RawImage``."""
        if self.image_storage(topic) == "raw":
            return self._require(topic, RawImage.DESCRIPTOR.full_name)
        return self._require(topic, CompressedImage.DESCRIPTOR.full_name)

    def image_storage(self, topic: str = s.TOPIC_CAM0_IMAGE) -> str:
        """How ``topic``'s images are stored: ``compressed`` (png / jpeg) or ``raw`` (mono8)."""
        sch = self.mcap.schema_of(topic)
        raw = sch is not None and sch.name == RawImage.DESCRIPTOR.full_name
        return "raw" if raw else "compressed"

    def _decode(
        self, raw: RawMessage, topic: str, frame: int | None, size: tuple[int, int] | None
    ) -> np.ndarray:
        if self.image_storage(topic) == "raw":
            try:
                img = m.parse_raw_image(self._parse(RawImage, raw, topic, frame=frame))
            except ValueError as exc:
                raise RecordingError(str(exc), path=self.path, topic=topic, frame=frame) from None
            return self._check_size(img, topic, frame, size)
        msg = self._parse(CompressedImage, raw, topic, frame=frame)
        fmt = msg.format.lower()
        if fmt not in ("png", "jpeg", "jpg"):
            raise RecordingError(
                f"image format {msg.format!r}: expected png or jpeg",
                path=self.path,
                topic=topic,
                frame=frame,
            )
        img = m.decode_image(msg.data, fmt)
        if img is None:
            raise RecordingError(
                f"image data cannot be decoded as {fmt}", path=self.path, topic=topic, frame=frame
            )
        if img.ndim != 2 or img.dtype != np.uint8:
            shape = "x".join(map(str, img.shape))
            raise RecordingError(
                f"image is {shape} {img.dtype}: expected mono8 (one uint8 channel)",
                path=self.path,
                topic=topic,
                frame=frame,
            )
        return self._check_size(img, topic, frame, size)

    def _check_size(
        self, img: np.ndarray, topic: str, frame: int | None, size: tuple[int, int] | None
    ) -> np.ndarray:
        if size is not None and img.shape != size:
            raise RecordingError(
                f"image is {img.shape[1]}x{img.shape[0]}: expected {size[1]}x{size[0]} "
                "(the rig's size)",
                path=self.path,
                topic=topic,
                frame=frame,
            )
        return img

    def frame(self, i: int) -> Frame:
        """The ``i``-th image pair (negative ``i`` counts from the end).

        Raises:
            InputError: ``i`` out of range.
            RecordingError: an image cannot be decoded, is not mono8 or not the rig's size.
        """
        n = self.num_frames
        idx = int(i)
        if idx < 0:
            idx += n
        if not 0 <= idx < n:
            raise InputError(
                f"frame index {i} out of range (0..{n - 1})", path=self.path, frame=int(i)
            )
        loc0 = self._frame_index()
        loc1 = self._frames1
        assert loc1 is not None
        size = self._expected_size()
        raw0 = self.mcap.message_at(
            int(loc0.chunk[idx]), int(loc0.offset[idx]), topic=s.TOPIC_CAM0_IMAGE
        )
        im0 = self._decode(raw0, s.TOPIC_CAM0_IMAGE, idx, size)
        raw1 = self.mcap.message_at(
            int(loc1.chunk[idx]), int(loc1.offset[idx]), topic=s.TOPIC_CAM1_IMAGE
        )
        im1 = self._decode(raw1, s.TOPIC_CAM1_IMAGE, idx, size or im0.shape)
        return Frame(idx, int(loc0.times_ns[idx]), im0, im1)

    def nearest_frame_index(self, timestamp_ns: int) -> tuple[int, int]:
        """(index, dt_ns) of the frame nearest ``timestamp_ns``; dt = frame time - query."""
        ts = self._frame_index().times_ns
        q = int(timestamp_ns)
        j = int(np.searchsorted(ts, q))
        cands = [c for c in (j - 1, j) if 0 <= c < len(ts)]
        best = min(cands, key=lambda c: (abs(int(ts[c]) - q), c))
        return best, int(ts[best]) - q

    def frame_at(self, timestamp_ns: int, *, tolerance_ns: int) -> tuple[Frame, int]:
        """The frame nearest ``timestamp_ns`` and ``dt_ns`` = its timestamp minus the query.

        Raises:
            FrameNotFoundError: the nearest frame is more than ``tolerance_ns`` away.
        """
        if self.num_frames == 0:
            raise FrameNotFoundError("recording has no frames", path=self.path)
        idx, dt = self.nearest_frame_index(timestamp_ns)
        if abs(dt) > int(tolerance_ns):
            raise FrameNotFoundError(
                f"no frame within {int(tolerance_ns)} ns of t={int(timestamp_ns)} ns (nearest: "
                f"frame {idx}, {dt:+d} ns away)",
                path=self.path,
                frame=idx,
            )
        return self.frame(idx), dt

    def iter_frames(
        self, start: int = 0, stop: int | None = None, step: int = 1
    ) -> Iterator[Frame]:
        """Frames ``start:stop:step`` in order, decoding one pair at a time."""
        for i in range(*slice(start, stop, step).indices(self.num_frames)):
            yield self.frame(i)

    def iter_encoded_frames(
        self, start: int = 0, stop: int | None = None, step: int = 1
    ) -> Iterator[tuple[int, int, bytes, bytes]]:
        """Frames ``start:stop:step`` as stored, without decoding, streamed in log-time order.

        Yields:
            (index, timestamp_ns, cam0 bytes, cam1 bytes): the PNG / JPEG data of each pair.

        Raises:
            RecordingError: the images are stored raw (no encoded form: use ``iter_frames``),
                the two cameras' images are not paired, a message is not a CompressedImage,
                or an image is damaged or not of the rig's size (`verify_images`' checks).
        """
        if self.image_storage() == "raw":
            raise RecordingError(
                "images are stored raw (foxglove.RawImage): there are no encoded bytes",
                path=self.path,
                topic=s.TOPIC_CAM0_IMAGE,
            )
        idx = range(*slice(start, stop, step).indices(self.num_frames))
        if len(idx) == 0:
            return
        size = self._expected_size()
        ts_all = self.timestamps_ns
        end = idx.stop if idx.step > 0 else None
        its = [self.mcap.messages(t, start=idx.start, stop=end) for t in s.IMAGE_TOPICS]
        for k, (r0, r1) in enumerate(zip(*its, strict=False)):
            if k % idx.step:
                continue
            i = idx.start + k
            ts = int(ts_all[i])
            data = []
            for topic, raw in zip(s.IMAGE_TOPICS, (r0, r1), strict=True):
                if int(raw.log_time) != ts:
                    raise RecordingError(
                        f"image at t={raw.log_time} ns is not frame {i}'s ({ts} ns): the two "
                        "cameras' images are not paired",
                        path=self.path,
                        topic=topic,
                        frame=i,
                    )
                data.append(self._stored_image(raw, topic, i, size))
            yield i, ts, data[0], data[1]

    def _stored_image(
        self, raw: RawMessage, topic: str, frame: int, size: tuple[int, int] | None
    ) -> bytes:
        """The PNG / JPEG bytes of a CompressedImage message, checked (`imagecheck`)."""
        msg = self._parse(CompressedImage, raw, topic, frame=frame)
        try:
            w, h = check_encoded_image(msg.data, msg.format)
        except ValueError as exc:
            raise RecordingError(str(exc), path=self.path, topic=topic, frame=frame) from None
        if size is not None and (h, w) != size:
            raise RecordingError(
                f"image is {w}x{h}: expected {size[1]}x{size[0]} (the rig's size)",
                path=self.path,
                topic=topic,
                frame=frame,
            )
        return bytes(msg.data)

    def verify_images(self) -> int:
        """Checks every camera image as stored, without decoding: format, mono8, the rig's size,
        and PNG chunk CRCs (`imagecheck`). Returns the number of images checked.

        Raises:
            RecordingError: a damaged, undecodable, non-mono8 or wrong-size image (naming the
                topic and frame).
        """
        size = self._expected_size()
        if self.num_frames == 0:
            return 0
        n = 0
        for topic in s.IMAGE_TOPICS:
            raw_storage = self.image_storage(topic) == "raw"
            for k, raw in enumerate(self.mcap.messages(topic)):
                if raw_storage:
                    self._decode(raw, topic, k, size)  # a view of the bytes: no decoding
                else:
                    self._stored_image(raw, topic, k, size)
                n += 1
        return n

    # ---------------------------------------------------------------------------------------
    # Other streams

    def poses(self, topic: str) -> tuple[np.ndarray, np.ndarray]:
        """All poses of a ``foxglove.PoseInFrame`` topic.

        Returns:
            times_ns: (M,) int64, sorted. T: (M, 4, 4) float64 ``T_<frame_id>_<subject>``, metres.

        Raises:
            RecordingError: missing topic, wrong schema, or a non-finite / zero-norm pose.
        """
        cap = self._capture_reader(topic)
        if cap is not None:
            return cap.poses(topic)
        loc = self._require(topic, PoseInFrame.DESCRIPTOR.full_name)
        vals = np.empty((len(loc), 7), dtype=np.float64)
        for k in range(len(loc)):
            raw = self.mcap.message_at(int(loc.chunk[k]), int(loc.offset[k]), topic=topic)
            vals[k] = m.parse_pose_xyzw(self._parse(PoseInFrame, raw, topic, k=k))
        bad = ~np.all(np.isfinite(vals), axis=1) | (np.linalg.norm(vals[:, 3:], axis=1) < 1e-9)
        if np.any(bad):
            k = int(np.flatnonzero(bad)[0])
            raise RecordingError(
                f"pose {k} (t={int(loc.times_ns[k])} ns) is not finite or has a zero quaternion: "
                f"{vals[k].tolist()}",
                path=self.path,
                topic=topic,
            )
        T = T_from_q_xyzw_t(vals[:, 3:], vals[:, :3]) if len(vals) else np.zeros((0, 4, 4))
        return loc.times_ns.copy(), T

    def json_messages(
        self, topic: str, *, start_ns: int | None = None, end_ns: int | None = None
    ) -> Iterator[tuple[int, dict[str, Any]]]:
        """(timestamp_ns, dict) of a JSON topic in time order, optionally in [start_ns, end_ns).

        Raises:
            RecordingError: missing topic, not JSON-encoded, or a message is not a JSON object.
        """
        cap = self._capture_reader(topic)
        if cap is not None:
            yield from cap.json_messages(topic, start_ns=start_ns, end_ns=end_ns)
            return
        loc = self._require(topic, encoding="json")
        lo = 0 if start_ns is None else int(np.searchsorted(loc.times_ns, int(start_ns), "left"))
        hi = len(loc) if end_ns is None else int(np.searchsorted(loc.times_ns, int(end_ns), "left"))
        for k in range(lo, hi):
            raw = self.mcap.message_at(int(loc.chunk[k]), int(loc.offset[k]), topic=topic)
            data = bytes(raw.data)
            try:
                obj = json.loads(data)
            except (ValueError, UnicodeDecodeError) as exc:
                raise RecordingError(
                    f"message {k} (t={raw.log_time} ns) is not valid JSON: {exc}",
                    path=self.path,
                    topic=topic,
                ) from None
            if MAYBE_NONFINITE.search(data):
                bad = nonfinite_field(obj)
                if bad is not None:
                    fi = obj.get("frame_index") if isinstance(obj, dict) else None
                    raise RecordingError(
                        f"message {k} (t={raw.log_time} ns) holds {bad[1]}, not a finite "
                        "number (JSON has none: a missing value is null)",
                        path=self.path,
                        topic=topic,
                        field=bad[0],
                        frame=fi if isinstance(fi, int) and not isinstance(fi, bool) else None,
                    )
            if not isinstance(obj, dict):
                raise RecordingError(
                    f"message {k} (t={raw.log_time} ns) is a JSON {type(obj).__name__}, "
                    "expected an object",
                    path=self.path,
                    topic=topic,
                )
            yield raw.log_time, obj

    def labels(
        self, *, start_ns: int | None = None, end_ns: int | None = None
    ) -> Iterator[FrameLabel]:
        """The ``/labels`` records in time order, optionally in [start_ns, end_ns), validated.

        Raises:
            RecordingError: no ``/labels`` topic (not a labelled sequence), or a malformed or
                non-finite record (naming the frame and field).
        """
        if not self.has_topic(s.TOPIC_LABELS):
            raise RecordingError(
                f"this {self.kind} recording has no labels (run `inspector label` on it)",
                path=self.path,
                topic=s.TOPIC_LABELS,
            )
        for _ts, obj in self.json_messages(s.TOPIC_LABELS, start_ns=start_ns, end_ns=end_ns):
            yield FrameLabel.from_json(obj, path=self.path, topic=s.TOPIC_LABELS)

    def label_at(self, timestamp_ns: int) -> FrameLabel | None:
        """The label of the frame at ``timestamp_ns`` exactly, or None (random access)."""
        if not self.has_topic(s.TOPIC_LABELS):
            return None
        return next(self.labels(start_ns=int(timestamp_ns), end_ns=int(timestamp_ns) + 1), None)

    def predictions(
        self, *, start_ns: int | None = None, end_ns: int | None = None
    ) -> Iterator[PredictionFrame]:
        """The ``/pred/frame`` records of a predictions file in time order, validated.

        Raises:
            RecordingError: no ``/pred/frame`` topic, or a malformed or non-finite record.
        """
        topic = s.TOPIC_PRED_FRAME
        for ts, obj in self.json_messages(topic, start_ns=start_ns, end_ns=end_ns):
            yield PredictionFrame.from_json(obj, timestamp_ns=ts, path=self.path, topic=topic)

    def prediction_at(self, timestamp_ns: int) -> PredictionFrame | None:
        """The prediction of the frame at ``timestamp_ns`` exactly, or None."""
        ts = int(timestamp_ns)
        return next(self.predictions(start_ns=ts, end_ns=ts + 1), None)

    def images(self, topic: str) -> Iterator[tuple[int, np.ndarray]]:
        """(timestamp_ns, (H, W) uint8) of an image topic (Compressed- or RawImage), in order."""
        cap = self._capture_reader(topic)
        if cap is not None:
            yield from cap.images(topic)
            return
        loc = self._require_image_topic(topic)
        for k in range(len(loc)):
            raw = self.mcap.message_at(int(loc.chunk[k]), int(loc.offset[k]), topic=topic)
            yield raw.log_time, self._decode(raw, topic, k, None)

    def transforms(self, topic: str) -> Iterator[tuple[int, list[tuple[str, str, np.ndarray]]]]:
        """(timestamp_ns, [(parent, child, T_parent_child (4, 4))]) of a FrameTransforms topic."""
        loc = self._require(topic, FrameTransforms.DESCRIPTOR.full_name)
        for k in range(len(loc)):
            raw = self.mcap.message_at(int(loc.chunk[k]), int(loc.offset[k]), topic=topic)
            msg = self._parse(FrameTransforms, raw, topic, k=k)
            try:
                yield raw.log_time, m.parse_transforms(msg)
            except ValueError as exc:
                raise RecordingError(
                    f"message {k} (t={raw.log_time} ns): {exc}", path=self.path, topic=topic
                ) from None

    def image_annotations(self, topic: str) -> Iterator[tuple[int, m.AnnotationSet]]:
        """(timestamp_ns, AnnotationSet) of a ``foxglove.ImageAnnotations`` topic."""
        loc = self._require(topic, ImageAnnotations.DESCRIPTOR.full_name)
        for k in range(len(loc)):
            raw = self.mcap.message_at(int(loc.chunk[k]), int(loc.offset[k]), topic=topic)
            yield raw.log_time, m.parse_annotations(self._parse(ImageAnnotations, raw, topic, k=k))

    def camera_calibrations(self) -> dict[str, dict[str, Any]]:
        """The ``/cam*/calibration`` Foxglove messages as dicts, by topic (last one wins)."""
        out = {}
        for topic in (s.TOPIC_CAM0_CALIBRATION, s.TOPIC_CAM1_CALIBRATION):
            if not self.has_topic(topic):
                continue
            loc = self._require(topic, CameraCalibration.DESCRIPTOR.full_name)
            raw = self.mcap.message_at(int(loc.chunk[-1]), int(loc.offset[-1]), topic=topic)
            out[topic] = m.parse_calibration(self._parse(CameraCalibration, raw, topic))
        return out

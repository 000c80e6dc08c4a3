"""`SequenceWriter`: writes one recording (one MCAP file) in the format of recordings/README.md.

The file is complete or recoverable at every moment:

- it is written under a temporary name beside the target (``.<name>.<pid>.<hex>.tmp``, see
  `inspector.outputs`) and renamed over the target by `close()`, so the target holds either what
  it held before or a complete recording, never a half file;
- metadata records (``hmd_inspector``, ``calibration`` and the caller's) are written and flushed
  right after the MCAP header, before any message;
- chunks are small (1 MiB) and span at most one second of log time, and the chunk in progress
  is flushed at least every second, so a SIGKILL loses at most about a second of every stream
  written in log-time order: the temporary it leaves is rebuilt by `inspector recover TMP -o
  FIXED`;
- Ctrl-C and SIGTERM close the file properly (see `_signals`), as do leaving the ``with`` block
  by an exception and interpreter exit; with ``keep_partial=False`` (outputs that can be made
  again, as every command's) they discard the temporary instead and the target is untouched;
- a file-system failure (disk full, read-only) raises a one-line `OutputError`.

In a sequence (``raw``, ``labelled``) the calibration captures (``/calib/<capture>/*``) are not
messages of the file but MCAP attachments, one per capture (`captures`): collected in memory and
attached at the first camera frame (captures made before the sequence) or at close (after it).

Every write validates its input first and raises `RecordingError` (naming file, topic, frame or
field) before anything is written, so bad input never corrupts what is already in the file.
"""

from __future__ import annotations

import json
import logging
import sys
import time
import uuid
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from numpy.typing import ArrayLike

from inspector import __version__
from inspector.errors import InputError, InspectorError, OutputError, RecordingError
from inspector.geometry import StereoRig
from inspector.outputs import AtomicOutput

from . import _signals
from . import messages as m
from . import schema as s
from . import validate as v
from .captures import (
    CAPTURE_MEDIA_TYPE,
    CAPTURE_METADATA,
    CaptureBuffer,
    attachment_name,
    capture_of,
)
from .metadata import encode_record, json_default
from .registry import JsonSchema, missing_fields, schema_for_topic

__all__ = ["SequenceWriter"]

log = logging.getLogger(__name__)

_PROTO = "protobuf"
_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}
_IMAGE_KINDS = ("raw", "labelled", "calibration")
# mcap's own chunking is switched off (chunk size beyond reach): `_add` closes chunks by size
# and by log-time span.
_NO_CHUNK_LIMIT = 1 << 62
_MSG_OVERHEAD = 31  # opcode, length, channel id, sequence, log and publish time
# Channel ids handed out for capture topics (kept in a `CaptureBuffer`): beyond MCAP's uint16
# channel ids, so they never meet the file's own.
_CAPTURE_CID0 = 1 << 16


class SequenceWriter:
    """Writes a recording; use as a context manager.

    Args:
        path: output ``.mcap`` path, replaced by `close()` (written meanwhile to a temporary
            name beside it, `temp_path`).
        kind: one of ``raw``, ``labelled``, ``calibration``, ``predictions``, ``audit``.
        rig: the ``StereoRig``; when given, the ``calibration`` metadata record and the
            ``/cam0/calibration``, ``/cam1/calibration`` and ``/tf_static`` topics are written, and
            camera images must have the rig's size.
        metadata: extra metadata records, ``{name: {field: JSON-serializable value}}``, written
            at the start of the file (e.g. ``session``, ``controller``, ``truth``).
        image_format: ``png`` (lossless, default), ``jpeg``, or ``raw``: ``foxglove.RawImage``
            mono8, lossless and with nothing to decode when read (chunks then default to zstd).
        jpeg_quality: 1..100, for ``jpeg``.
        sequence_id: the sequence's id (a new UUID when None). A labelled file keeps its raw
            file's id; a predictions file names the id of the sequence it predicts.
        chunk_size: MCAP chunk size, bytes.
        compression: chunk compression: ``zstd``, ``lz4``, ``none`` or ``auto`` (default):
            ``none`` for the image-bearing kinds (raw, labelled, calibration), whose bytes are
            almost all PNG/JPEG that zstd cannot shrink (it saves < 0.1% for ~3% of the write
            cost), ``zstd`` for the others and for ``image_format="raw"``.
        flush_interval_s: the chunk in progress is written out at least this often.
        max_chunk_span_s: a chunk is closed before it would span more log time than this, so
            a file cut anywhere keeps every stream written in time order up to about this long
            before the cut (whatever the write speed: a simulator writes far faster than
            real time).
        inputs: the files this recording is made from: the output must not be one of them
            (compared by inode, `inspector.outputs.check_output`).
        keep_partial: what an interrupted writer (exception, Ctrl-C, SIGTERM, exit without
            close) leaves: True (a recorder) closes the file properly and renames it into place;
            False (an output that can be made again) discards it, leaving the target untouched.
        clean_stale: first remove temporaries of ``path`` left by killed processes.

    Raises:
        InputError: bad arguments, the output folder does not exist, the output is a folder,
            read-only or one of ``inputs``.
        OutputError: the file cannot be created (read-only file system, disk full).

    A writer is not thread-safe: write from one thread at a time. Signal handling (Ctrl-C,
    SIGTERM) is installed when the first writer opens in the main thread.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        kind: str,
        rig: StereoRig | None = None,
        metadata: Mapping[str, Mapping[str, Any]] | None = None,
        image_format: str = "png",
        jpeg_quality: int = 95,
        sequence_id: str | None = None,
        chunk_size: int = 1 << 20,
        compression: str = "auto",
        flush_interval_s: float = 1.0,
        max_chunk_span_s: float = 1.0,
        created_utc: str | None = None,
        inputs: Iterable[str | Path | None] = (),
        keep_partial: bool = True,
        clean_stale: bool = False,
    ) -> None:
        self.path = Path(path)
        if kind not in s.KINDS:
            raise InputError(f"kind {kind!r}: expected one of {', '.join(s.KINDS)}", path=path)
        if image_format not in m.STORAGE_FORMATS:
            raise InputError(
                f"image_format {image_format!r}: expected one of {m.STORAGE_FORMATS}", path=path
            )
        if not 1 <= int(jpeg_quality) <= 100:
            raise InputError(f"jpeg_quality {jpeg_quality}: expected 1..100", path=path)
        if compression == "auto":
            compression = "none" if kind in _IMAGE_KINDS and image_format != "raw" else "zstd"
        if compression not in _COMPRESSION:
            raise InputError(
                f"compression {compression!r}: expected auto or one of {list(_COMPRESSION)}",
                path=path,
            )
        if rig is not None and not isinstance(rig, StereoRig):
            raise InputError(
                f"rig: expected an inspector.geometry.StereoRig, got {type(rig).__name__}",
                path=path,
                field="rig",
            )
        if rig is None and kind in s.KINDS_WITH_RIG:
            raise InputError(
                f"a {kind} recording needs the stereo rig (rig=StereoRig)", path=path, field="rig"
            )
        self.kind = kind
        self.rig = rig
        self.image_format = image_format
        self.jpeg_quality = int(jpeg_quality)
        self.sequence_id = str(sequence_id) if sequence_id is not None else str(uuid.uuid4())
        # Reproducible writers (the simulator) pass their own time.
        self._created_utc = created_utc or datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
        # Calibration captures of a sequence go to attachments (`captures`), one per capture.
        self._routes_captures = kind in s.FRAME_KINDS
        self._capture_buffers: dict[str, CaptureBuffer] = {}
        self._captures_attached: set[str] = set()
        self._capture_cids: dict[int, tuple[str, int]] = {}  # our id -> (capture, buffer id)
        self._capture_meta: dict[str, dict[str, str]] = {}  # CAPTURE_METADATA records written
        self._flush_interval_s = float(flush_interval_s)
        self._chunk_size = int(chunk_size)
        self._max_span_ns = int(float(max_chunk_span_s) * 1e9)
        self._keep_partial = bool(keep_partial)
        self._image_size: tuple[int, int] | None = None  # (height, width)
        if rig is not None:
            self._image_size = (int(rig.cam0.height), int(rig.cam0.width))

        # Encode every metadata record before touching the file: bad metadata must not clobber it.
        records: list[tuple[str, dict[str, str]]] = [
            (
                s.META_HMD,
                {
                    "format_version": s.encode_format_version(
                        s.format_version_for(
                            image_format=image_format,
                            camera_models=rig.models if rig is not None else (),
                        )
                    ),
                    "kind": kind,
                    "sequence_id": self.sequence_id,
                    "writer": f"hmd-inspector {__version__}",
                    "created_utc": self._created_utc,
                },
            )
        ]
        if rig is not None:
            records.append(
                (s.META_CALIBRATION, self._encode_meta(s.META_CALIBRATION, {"rig": rig.to_dict()}))
            )
        for name, record in (metadata or {}).items():
            if name == s.META_HMD or (name == s.META_CALIBRATION and rig is not None):
                raise InputError(
                    f"metadata name {name!r} is written by the writer itself", path=self.path
                )
            records.append((name, self._encode_meta(name, record)))

        # From the temporary's creation until the writer is registered, Ctrl-C and SIGTERM wait
        # (`_signals.busy`): a SIGTERM in between killed the process with the temporary left.
        with _signals.busy():
            self._out = AtomicOutput(self.path, inputs=inputs, clean_stale=clean_stale)
            self._closed = False
            try:
                self._fh = open(self._out.tmp, "wb")  # closed in close()
            except OSError as exc:
                self._closed = True
                self._out.discard()
                raise self._io_error(exc) from None
            self._mcap = McapWriter(
                self._fh, chunk_size=_NO_CHUNK_LIMIT, compression=_COMPRESSION[compression]
            )
            self._schemas: dict[tuple[str, str, bytes], int] = {}
            self._channels: dict[str, tuple[int, str]] = {}  # topic -> (channel id, schema name)
            self._static_written = rig is None
            self._num_frames = 0
            self._last_frame_ns = -1
            self._last_log_ns = -1
            self._messages = 0
            self._last_flush = time.monotonic()
            self._chunk_bytes = 0
            self._chunk_lo = self._chunk_hi = 0
            with self._io():
                self._mcap.start(profile="", library=f"hmd-inspector/{__version__}")
                for name, record in records:
                    self._add_metadata_record(name, record)
                self._fh.flush()
            _signals.register(self)

    # ---------------------------------------------------------------------------------------
    # Context manager and closing

    def __enter__(self) -> SequenceWriter:
        return self

    def __exit__(self, et: type[BaseException] | None, *exc: object) -> None:
        if et is None:
            self.close()
        else:
            self.abort()

    def __repr__(self) -> str:
        return f"SequenceWriter({str(self.path)!r}, kind={self.kind!r})"

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def num_frames(self) -> int:
        """Image pairs written (or copied) so far."""
        return self._num_frames

    @property
    def temp_path(self) -> Path:
        """Where the file is written until `close()` renames it to `path`."""
        return self._out.tmp

    def close(self) -> None:
        """Writes the summary and footer, closes the file and renames it to `path`. Idempotent.

        Raises:
            OutputError: the file system failed (disk full...); the target is left as it was.
        """
        if self._closed:
            return
        with _signals.busy():
            if self._closed:
                return
            try:
                with self._io():
                    # A sequence that got no camera frame: its once-only topics at its last
                    # message (a file of other kinds has them at its first).
                    self._ensure_static(max(self._last_frame_ns, self._last_log_ns, 0))
                    self._attach_captures()
                    self._mcap.finish()
                    self._fh.flush()
                    self._closed = True
                    self._fh.close()
                self._out.commit()
            finally:
                self._closed = True
                if not self._fh.closed:
                    self._fh.close()
                _signals.unregister(self)
        log.debug("closed %s: %d frames, %d messages", self.path, self._num_frames, self._messages)

    def abort(self) -> None:
        """Ends an interrupted write: `close()` with ``keep_partial``, else the temporary is
        removed and `path` keeps what it held. Idempotent."""
        if self._keep_partial:
            self.close()
            return
        if self._closed:
            return
        with _signals.busy():
            if self._closed:
                return
            self._closed = True
            try:
                self._fh.close()
            except OSError:
                pass
            self._out.discard()
            _signals.unregister(self)
        log.info("discarded the unfinished %s (%s kept what it held)", self._out.tmp, self.path)

    def __del__(self) -> None:
        if getattr(self, "_closed", True) or sys.is_finalizing():
            return
        log.warning("%r was not closed; closing it now", self)
        try:
            self.abort()
        except Exception:  # never raise from __del__
            log.exception("closing %r failed", self)

    def _io_error(self, exc: BaseException) -> InspectorError:
        err = self._out.error_for(exc)
        return err if err is not None else OutputError(f"cannot write: {exc}", path=self.path)

    @contextmanager
    def _io(self) -> Iterator[None]:
        """File-system failures become `OutputError`; the writer is then closed: the temporary
        is removed (or, with ``keep_partial``, kept for `inspector recover`, and said so)."""
        try:
            yield
        except OSError as exc:
            err = self._io_error(exc)
            self._closed = True
            try:
                self._fh.close()
            except OSError:
                pass
            if self._keep_partial and self._messages:
                detail = (
                    f"{err.detail}; what was written so far is in {self._out.tmp} "
                    f"(inspector recover {self._out.tmp} -o FIXED.mcap)"
                )
                err = OutputError(detail, path=self.path)
                self._out.done = True  # neither renamed nor removed
            else:
                err = self._out.fail(exc) or err
            _signals.unregister(self)
            raise err from None

    # ---------------------------------------------------------------------------------------
    # Validation helpers

    def _err(
        self,
        msg: str,
        *,
        topic: str | None = None,
        frame: int | None = None,
        field: str | None = None,
    ) -> RecordingError:
        return RecordingError(msg, path=self.path, topic=topic, frame=frame, field=field)

    def _encode_meta(self, name: str, record: Mapping[str, Any]) -> dict[str, str]:
        if not isinstance(name, str) or not name:
            raise InputError(f"metadata name {name!r}: expected a non-empty string", path=self.path)
        if not isinstance(record, Mapping):
            raise InputError(
                f"metadata {name!r}: expected a dict of fields, got {type(record).__name__}",
                path=self.path,
            )
        try:
            return encode_record(record)
        except ValueError as exc:
            raise InputError(f"metadata {name!r}: {exc}", path=self.path) from None

    def _check_open(self, topic: str | None = None) -> None:
        if self._closed:
            raise self._err("writer is closed", topic=topic)

    # ---------------------------------------------------------------------------------------
    # Channels

    def _schema_id(self, name: str, encoding: str, data: bytes) -> int:
        key = (name, encoding, data)
        sid = self._schemas.get(key)
        if sid is None:
            sid = self._mcap.register_schema(name=name, encoding=encoding, data=data)
            self._schemas[key] = sid
        return sid

    def _channel(
        self,
        topic: str,
        schema_name: str,
        schema_encoding: str,
        schema_data: bytes,
        message_encoding: str,
        channel_metadata: Mapping[str, str] | None = None,
    ) -> int:
        existing = self._channels.get(topic)
        if existing is not None:
            cid, name = existing
            if name != schema_name:
                raise self._err(
                    f"topic already holds {name} messages, cannot write {schema_name}", topic=topic
                )
            return cid
        capture = capture_of(topic) if self._routes_captures else None
        if capture is not None:
            self._check_capture_open(capture, topic)
            buf = self._capture_buffers.get(capture)
            if buf is None:
                buf = CaptureBuffer(
                    capture,
                    sequence_id=self.sequence_id,
                    created_utc=self._created_utc,
                    metadata=self._capture_meta,
                )
                self._capture_buffers[capture] = buf
            inner = buf.channel(
                topic,
                schema_name,
                schema_encoding,
                schema_data,
                message_encoding,
                dict(channel_metadata or {}),
            )
            cid = _CAPTURE_CID0 + len(self._capture_cids)
            self._capture_cids[cid] = (capture, inner)
            self._channels[topic] = (cid, schema_name)
            return cid
        sid = self._schema_id(schema_name, schema_encoding, schema_data)
        cid = self._mcap.register_channel(
            topic=topic,
            message_encoding=message_encoding,
            schema_id=sid,
            metadata=dict(channel_metadata or {}),
        )
        self._channels[topic] = (cid, schema_name)
        return cid

    def _proto_channel(self, topic: str, cls: Any) -> int:
        return self._channel(
            topic, cls.DESCRIPTOR.full_name, _PROTO, m.file_descriptor_set(cls), _PROTO
        )

    def _add(
        self,
        cid: int,
        ts: int,
        data: bytes,
        publish_ns: int | None = None,
        sequence: int = 0,
    ) -> None:
        routed = self._capture_cids.get(cid)
        if routed is not None:
            capture, inner = routed
            self._check_capture_open(capture, None)
            self._capture_buffers[capture].add(
                inner, ts, data, ts if publish_ns is None else publish_ns, sequence
            )
            self._messages += 1
            return
        with self._io():
            if self._chunk_bytes and (
                max(self._chunk_hi, ts) - min(self._chunk_lo, ts) > self._max_span_ns
            ):
                self._flush_chunk()
            self._mcap.add_message(
                channel_id=cid,
                log_time=ts,
                data=data,
                publish_time=ts if publish_ns is None else publish_ns,
                sequence=sequence,
            )
            if self._chunk_bytes == 0:
                self._chunk_lo = self._chunk_hi = ts
            else:
                self._chunk_lo, self._chunk_hi = min(self._chunk_lo, ts), max(self._chunk_hi, ts)
            self._chunk_bytes += len(data) + _MSG_OVERHEAD
            self._messages += 1
            self._last_log_ns = max(self._last_log_ns, ts)
            if self._chunk_bytes > self._chunk_size:
                self._flush_chunk()

    def _add_metadata_record(self, name: str, record: dict[str, str]) -> None:
        self._mcap.add_metadata(name, record)
        if name in CAPTURE_METADATA:
            self._capture_meta[name] = record

    def _check_capture_open(self, capture: str, topic: str | None) -> None:
        if capture in self._captures_attached:
            raise self._err(
                f"the {capture} calibration capture continues after the first camera frame, "
                f"but it was attached ({attachment_name(capture)}) at that frame: write a "
                "capture's messages all before the sequence's frames or all after them",
                topic=topic,
            )

    def _attach_captures(self) -> None:
        """Writes the captures collected so far as attachments (at the first camera frame:
        the captures made before the sequence; at close: those made after it)."""
        for capture, buf in list(self._capture_buffers.items()):
            if not buf.messages:
                continue
            data = buf.finish()
            t0 = int(buf.first_ns or 0)
            with self._io():
                self._mcap.add_attachment(
                    create_time=t0,
                    log_time=t0,
                    name=attachment_name(capture),
                    media_type=CAPTURE_MEDIA_TYPE,
                    data=data,
                )
                self._fh.flush()
            del self._capture_buffers[capture]
            self._captures_attached.add(capture)
            log.debug("attached %s (%d messages)", attachment_name(capture), buf.messages)

    def _flush_chunk(self) -> None:
        self._mcap.flush()  # finishes the chunk in progress and flushes the stream
        self._chunk_bytes = 0
        self._last_flush = time.monotonic()

    def _maybe_flush(self) -> None:
        if self._closed:
            return
        if time.monotonic() - self._last_flush >= self._flush_interval_s:
            with self._io():
                self._flush_chunk()

    def _ensure_static_before(self, ts: int) -> None:
        """Before a message other than a camera frame: the once-only topics of a file without
        camera frames go at its first message; a sequence's wait for its first frame."""
        if self.kind not in s.FRAME_KINDS:
            self._ensure_static(ts)

    def _ensure_static(self, ts: int) -> None:
        """Writes the rig's Foxglove calibration and /tf_static, once, at timestamp ``ts``.

        In a sequence (``raw``, ``labelled``) that is the first camera frame's timestamp (format
        1.3): logged at the first message of the file, they would sit at the start of the
        calibration captures, tens of seconds before the sequence, and a plain MCAP viewer
        (Rerun, Foxglove) would open on a timeline that is mostly empty.
        """
        if self._static_written:
            return
        self._static_written = True
        rig = self.rig
        assert rig is not None, "_static_written starts True for a writer without a rig"
        for topic, frame_id, cam in (
            (s.TOPIC_CAM0_CALIBRATION, "cam0", rig.cam0),
            (s.TOPIC_CAM1_CALIBRATION, "cam1", rig.cam1),
        ):
            cid = self._proto_channel(topic, CameraCalibration)
            self._add(cid, ts, m.calibration_message(ts, frame_id, cam).SerializeToString())
        cid = self._proto_channel(s.TOPIC_TF_STATIC, FrameTransforms)
        T = np.asarray(rig.T_cam0_cam1, dtype=np.float64)
        self._add(cid, ts, m.transforms_message(ts, [("cam0", "cam1", T)]).SerializeToString())

    def _owned_topics(self) -> set[str]:
        if self.rig is None:
            return set()
        return {s.TOPIC_CAM0_CALIBRATION, s.TOPIC_CAM1_CALIBRATION, s.TOPIC_TF_STATIC}

    # ---------------------------------------------------------------------------------------
    # Writes

    def write_images(
        self, frame_index: int, timestamp_ns: int, image0: np.ndarray, image1: np.ndarray
    ) -> None:
        """Writes one stereo pair to ``/cam0/image`` and ``/cam1/image``.

        Args:
            frame_index: index of the pair: 0, 1, 2, ... in write order.
            timestamp_ns: camera-clock time of both exposures, int ns, strictly increasing.
            image0, image1: (H, W) uint8 mono8 images of cam0 and cam1 (the rig's size).
        """
        self._check_open(s.TOPIC_CAM0_IMAGE)
        ts = v.timestamp(self.path, timestamp_ns, s.TOPIC_CAM0_IMAGE, frame_index)
        if int(frame_index) != self._num_frames:
            raise self._err(
                f"frame_index {frame_index} out of sequence: expected {self._num_frames} "
                "(pairs are numbered 0, 1, 2, ... in write order)",
                topic=s.TOPIC_CAM0_IMAGE,
                frame=int(frame_index),
            )
        if ts <= self._last_frame_ns:
            raise self._err(
                f"timestamp_ns {ts} is not after the previous frame's ({self._last_frame_ns})",
                topic=s.TOPIC_CAM0_IMAGE,
                frame=frame_index,
            )
        size = self._image_size
        src = "the rig's size" if self.rig is not None else "the size of frame 0"
        im0 = v.mono8(self.path, image0, s.TOPIC_CAM0_IMAGE, frame_index, size, src)
        im1 = v.mono8(self.path, image1, s.TOPIC_CAM1_IMAGE, frame_index, size or im0.shape, src)
        fmt = self.image_format
        if fmt == "raw":
            cls: Any = RawImage
            d0: Any = m.raw_image_message(ts, "cam0", im0)
            d1: Any = m.raw_image_message(ts, "cam1", im1)
        else:
            cls = CompressedImage
            d0 = m.image_message(
                ts, "cam0", m.encode_image(im0, fmt, jpeg_quality=self.jpeg_quality), fmt
            )
            d1 = m.image_message(
                ts, "cam1", m.encode_image(im1, fmt, jpeg_quality=self.jpeg_quality), fmt
            )
        b0, b1 = d0.SerializeToString(), d1.SerializeToString()
        with _signals.busy():
            self._check_open(s.TOPIC_CAM0_IMAGE)
            self._attach_captures()
            self._ensure_static(ts)
            c0 = self._proto_channel(s.TOPIC_CAM0_IMAGE, cls)
            c1 = self._proto_channel(s.TOPIC_CAM1_IMAGE, cls)
            self._add(c0, ts, b0, sequence=self._num_frames)
            self._add(c1, ts, b1, sequence=self._num_frames)
            if self._image_size is None:
                self._image_size = im0.shape
            self._num_frames += 1
            self._last_frame_ns = ts
            self._maybe_flush()

    def write_image(
        self, topic: str, timestamp_ns: int, image: np.ndarray, *, frame_id: str
    ) -> None:
        """Writes one mono8 image to another image topic (e.g. ``/calib/handeye/cam0/image``).

        Args:
            image: (H, W) uint8. Any size (calibration captures may differ from the rig's).
            frame_id: the camera frame, e.g. ``cam0``.
        """
        self._check_open(topic)
        if topic in s.IMAGE_TOPICS:
            raise self._err("write camera pairs with write_images()", topic=topic)
        ts = v.timestamp(self.path, timestamp_ns, topic)
        im = v.mono8(self.path, image, topic, None, None)
        fmt = "png" if self.image_format == "raw" else self.image_format  # calibration captures
        data = m.image_message(
            ts, frame_id, m.encode_image(im, fmt, jpeg_quality=self.jpeg_quality), fmt
        )
        payload = data.SerializeToString()
        with _signals.busy():
            self._check_open(topic)
            self._ensure_static_before(ts)
            self._add(self._proto_channel(topic, CompressedImage), ts, payload)
            self._maybe_flush()

    def write_pose(
        self, topic: str, timestamp_ns: int, T: ArrayLike, *, frame_id: str = "vicon"
    ) -> None:
        """Writes ``T_<frame_id>_<subject>`` (4, 4), metres, as a ``foxglove.PoseInFrame``.

        Raises:
            RecordingError: T is not a finite rigid (4, 4) transform (NaN included).
        """
        self._check_open(topic)
        ts = v.timestamp(self.path, timestamp_ns, topic)
        T = v.rigid(self.path, T, topic, "T", ts)
        payload = m.pose_message(ts, T, frame_id).SerializeToString()
        with _signals.busy():
            self._check_open(topic)
            self._ensure_static_before(ts)
            self._add(self._proto_channel(topic, PoseInFrame), ts, payload)
            self._maybe_flush()

    def write_transforms(
        self, topic: str, timestamp_ns: int, transforms: Sequence[tuple[str, str, ArrayLike]]
    ) -> None:
        """Writes ``(parent, child, T_parent_child)`` triples as one foxglove.FrameTransforms."""
        self._check_open(topic)
        ts = v.timestamp(self.path, timestamp_ns, topic)
        checked = []
        for i, item in enumerate(transforms):
            if len(item) != 3:
                raise self._err(
                    f"transforms[{i}]: expected (parent, child, T), got {len(item)} items",
                    topic=topic,
                )
            parent, child, T = item
            checked.append(
                (str(parent), str(child), v.rigid(self.path, T, topic, f"T_{parent}_{child}", ts))
            )
        payload = m.transforms_message(ts, checked).SerializeToString()
        with _signals.busy():
            self._check_open(topic)
            self._ensure_static_before(ts)
            self._add(self._proto_channel(topic, FrameTransforms), ts, payload)
            self._maybe_flush()

    def write_image_annotations(
        self,
        topic: str,
        timestamp_ns: int,
        *,
        polylines: Iterable[m.Polyline] = (),
        points: Iterable[m.PointSet] = (),
        circles: Iterable[m.Circle] = (),
        texts: Iterable[m.Text] = (),
    ) -> None:
        """Writes a ``foxglove.ImageAnnotations`` (pixel coordinates of the annotated image).

        Use the image's timestamp so Foxglove pairs them. See `messages.Polyline` etc.
        """
        self._check_open(topic)
        ts = v.timestamp(self.path, timestamp_ns, topic)
        try:
            msg = m.annotations_message(
                ts, polylines=polylines, points=points, circles=circles, texts=texts
            )
        except ValueError as exc:
            raise self._err(f"at t={ts} ns: {exc}", topic=topic) from None
        payload = msg.SerializeToString()
        with _signals.busy():
            self._check_open(topic)
            self._ensure_static_before(ts)
            self._add(self._proto_channel(topic, ImageAnnotations), ts, payload)
            self._maybe_flush()

    def write_json(
        self,
        topic: str,
        timestamp_ns: int,
        obj: Mapping[str, Any],
        *,
        schema: JsonSchema | None = None,
    ) -> None:
        """Writes one JSON object on a JSON-schema channel.

        Args:
            obj: the message; numpy scalars and arrays are converted. NaN and infinities are
                refused (not JSON): write ``null``.
            schema: for a topic without a registered schema (see `registry`), its schema;
                default: the registered one, else ``hmd.Json``.

        Raises:
            RecordingError: not a dict, a required field missing, or a value not serializable.
        """
        self._check_open(topic)
        ts = v.timestamp(self.path, timestamp_ns, topic)
        js = schema or schema_for_topic(topic)
        if not isinstance(obj, Mapping):
            raise self._err(f"expected a JSON object (dict), got {type(obj).__name__}", topic=topic)
        missing = missing_fields(js, obj)
        if missing:
            raise self._err(
                f"{js.name} message at t={ts} ns lacks required field(s) {', '.join(missing)}",
                topic=topic,
                field=missing[0],
            )
        try:
            payload = json.dumps(obj, default=json_default, allow_nan=False, separators=(",", ":"))
        except (TypeError, ValueError) as exc:
            raise self._json_error(topic, ts, obj, exc) from None
        with _signals.busy():
            self._check_open(topic)
            self._ensure_static_before(ts)
            cid = self._channel(topic, js.name, "jsonschema", js.encode(), "json")
            self._add(cid, ts, payload.encode())
            self._maybe_flush()

    def _json_error(
        self, topic: str, ts: int, obj: Mapping[str, Any], exc: Exception
    ) -> RecordingError:
        for key, value in obj.items():
            try:
                json.dumps(value, default=json_default, allow_nan=False)
            except (TypeError, ValueError) as sub:
                hint = (
                    " (NaN/Infinity are not JSON: write null)" if "Out of range" in str(sub) else ""
                )
                return self._err(f"at t={ts} ns: {sub}{hint}", topic=topic, field=str(key))
        return self._err(f"at t={ts} ns: {exc}", topic=topic)

    def add_metadata(self, name: str, record: Mapping[str, Any]) -> None:
        """Adds a metadata record ``{field: JSON-serializable value}`` (written immediately)."""
        self._check_open()
        if name == s.META_HMD:
            raise InputError(f"metadata name {name!r} is reserved", path=self.path)
        encoded = self._encode_meta(name, record)
        with _signals.busy(), self._io():
            self._check_open()
            self._add_metadata_record(name, encoded)
            self._fh.flush()

    # ---------------------------------------------------------------------------------------
    # Copying from another recording

    def copy_messages(
        self,
        reader: Any,
        topics: Iterable[str] | None = None,
        *,
        interleave: Iterable[tuple[int, Callable[[SequenceWriter], None]]] = (),
    ) -> int:
        """Copies messages of another recording byte for byte (no decoding), with their schemas,
        in log-time order.

        Args:
            reader: a `SequenceReader` (or anything with an ``mcap`` attribute, a `McapFile`).
            topics: topics to copy; None: all. When this writer has a rig, its own calibration
                topics (``/cam*/calibration``, ``/tf_static``) are not copied.
            interleave: ``(timestamp_ns, write)`` pairs sorted by time: each ``write(self)`` is
                called once the copy has reached its time (before the first copied message
                after it; the rest after the copy), so new streams (the labels) are interleaved
                with the copied ones and a truncated file keeps all of them up to the cut.

        Returns:
            Number of messages copied. Copied ``/cam0/image`` messages count as frames, so
            ``write_images`` continues their numbering.
        """
        self._check_open()
        src = getattr(reader, "mcap", reader)
        wanted = None if topics is None else set(topics)
        n = self._copy_captures(reader, wanted)
        skip = self._owned_topics()
        cmap: dict[int, int] = {}
        for cid, ch in sorted(src.channels.items()):
            if (wanted is not None and ch.topic not in wanted) or ch.topic in skip:
                continue
            sch = src.schemas.get(ch.schema_id)
            name, enc, data = (sch.name, sch.encoding, sch.data) if sch else ("", "", b"")
            with _signals.busy():
                self._check_open()
                cmap[cid] = self._channel(
                    ch.topic, name, enc, data, ch.message_encoding, ch.metadata
                )
        pending = iter(interleave)
        nxt = next(pending, None)
        if cmap and not self._static_written and self.kind not in s.FRAME_KINDS:
            stats = getattr(src, "statistics", None)
            with _signals.busy():
                self._ensure_static(int(stats.message_start_time) if stats else 0)
        cam0 = {cid for cid, ch in src.channels.items() if ch.topic == s.TOPIC_CAM0_IMAGE}
        for msg in src.iter_time_order(set(cmap)) if cmap else ():
            while nxt is not None and nxt[0] < msg.log_time:
                nxt[1](self)
                nxt = next(pending, None)
            with _signals.busy():
                self._check_open()
                if msg.channel_id in cam0:
                    self._attach_captures()
                if msg.channel_id in cam0 and not self._static_written:
                    self._ensure_static(msg.log_time)
                self._add(
                    cmap[msg.channel_id], msg.log_time, msg.data, msg.publish_time, msg.sequence
                )
                if msg.channel_id in cam0:
                    self._num_frames += 1
                    self._last_frame_ns = max(self._last_frame_ns, msg.log_time)
                self._maybe_flush()
            n += 1
        while nxt is not None:
            nxt[1](self)
            nxt = next(pending, None)
        return n

    def _copy_captures(self, reader: Any, wanted: set[str] | None) -> int:
        """Copies the capture attachments of ``reader`` (a `SequenceReader`) holding wanted
        topics: byte for byte when all of a capture is wanted and this file attaches captures,
        else their messages (into this writer's own captures, or as messages of a file of
        another kind). Returns the number of messages."""
        n = 0
        attachments = getattr(reader, "capture_attachments", None)
        for index, cap in attachments() if attachments is not None else ():
            own = set(cap.mcap.topic_channels)
            picked = own if wanted is None else own & wanted
            if not picked:
                continue
            capture = capture_of(sorted(own)[0]) or ""
            whole = (
                picked == own
                and self._routes_captures
                and all(capture_of(t) == capture for t in own)
                and capture not in self._capture_buffers
                and capture not in self._captures_attached
            )
            if not whole:
                n += self.copy_messages(cap, topics=sorted(picked))
                continue
            rec = reader.mcap.attachment(index)
            with _signals.busy(), self._io():
                self._check_open()
                self._mcap.add_attachment(
                    create_time=rec.create_time,
                    log_time=rec.log_time,
                    name=rec.name,
                    media_type=rec.media_type,
                    data=rec.data,
                )
                self._fh.flush()
            self._captures_attached.add(capture)
            n += sum(cap.mcap.message_count(t) for t in own)
        return n

    def copy_metadata(self, reader: Any, names: Iterable[str] | None = None) -> list[str]:
        """Copies metadata records of another recording (never ``hmd_inspector``; never
        ``calibration`` when this writer has its own rig). Returns the names copied."""
        self._check_open()
        src = getattr(reader, "mcap", reader)
        wanted = None if names is None else set(names)
        skip = {s.META_HMD} | ({s.META_CALIBRATION} if self.rig is not None else set())
        done = []
        for rec in src.metadata_records():
            if rec.name in skip or (wanted is not None and rec.name not in wanted):
                continue
            with _signals.busy(), self._io():
                self._check_open()
                self._add_metadata_record(rec.name, dict(rec.metadata))
            done.append(rec.name)
        with self._io():
            self._fh.flush()
        return done

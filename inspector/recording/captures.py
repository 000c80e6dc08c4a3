"""Calibration captures (``/calib/<capture>/*``) stored as MCAP attachments of a sequence file.

A raw or labelled file holds its hand-eye and tip captures as attachments, one per capture
(``calib/handeye.mcap``, ``calib/tip.mcap``), each a complete MCAP file of kind
``calibration`` with the capture's topics at their real log times. The sequence's own log
timeline then starts at the sequence, so a plain MCAP viewer (Rerun, Foxglove) opens on it;
Rerun's MCAP loader keeps the attachments as static data.

`CaptureBuffer` collects one capture's messages in memory while a `SequenceWriter` writes (the
writer attaches it at the first camera frame, or when it closes); `open_captures` opens a file's
capture attachments for `SequenceReader`, which serves their topics as its own.
"""

from __future__ import annotations

import io
import logging
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING

from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from inspector import __version__

from . import schema as s

if TYPE_CHECKING:
    from mcap.records import AttachmentIndex

    from .mcapfile import McapFile
    from .reader import SequenceReader

__all__ = [
    "CAPTURE_MEDIA_TYPE",
    "CAPTURE_METADATA",
    "CaptureBuffer",
    "attachment_name",
    "capture_of",
    "open_captures",
]

log = logging.getLogger(__name__)

#: Media type of a capture attachment (an MCAP file; IANA has no type for MCAP).
CAPTURE_MEDIA_TYPE = "application/x-mcap"
#: Metadata records of a sequence file copied into each capture attachment, so that the
#: attachment saved as a file is a calibration file `inspector label --handeye/--tip` accepts.
CAPTURE_METADATA = (s.META_HANDEYE_TARGET,)
_PREFIX = "/calib/"
_NAME_PREFIX = "calib/"


def capture_of(topic: str) -> str | None:
    """The capture a topic belongs to: ``/calib/handeye/cam0/image`` -> ``handeye``; None for
    topics outside ``/calib/``."""
    if not topic.startswith(_PREFIX):
        return None
    name = topic[len(_PREFIX) :].split("/", 1)[0]
    return name or None


def attachment_name(capture: str) -> str:
    """The attachment of a capture: ``handeye`` -> ``calib/handeye.mcap``."""
    return f"{_NAME_PREFIX}{capture}.mcap"


class CaptureBuffer:
    """One capture's messages as an in-memory MCAP file of kind ``calibration``.

    Args:
        capture: the capture's name (``handeye``, ``tip``).
        sequence_id: the sequence file's id (the attachment describes the same session).
        created_utc: the sequence file's creation time, ISO 8601.
        metadata: records of the sequence file the capture needs to be read on its own
            (``handeye_target``), already encoded (MCAP metadata: string to string).
    """

    def __init__(
        self,
        capture: str,
        *,
        sequence_id: str,
        created_utc: str | None = None,
        metadata: dict[str, dict[str, str]] | None = None,
    ) -> None:
        self.capture = capture
        self.first_ns: int | None = None
        self.messages = 0
        self._buf = io.BytesIO()
        self._mcap = McapWriter(self._buf, chunk_size=1 << 20, compression=CompressionType.NONE)
        self._mcap.start(profile="", library=f"hmd-inspector/{__version__}")
        self._mcap.add_metadata(
            s.META_HMD,
            {
                "format_version": s.encode_format_version(s.FORMAT_VERSION),
                "kind": "calibration",
                "sequence_id": sequence_id,
                "writer": f"hmd-inspector {__version__}",
                "created_utc": created_utc or datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            },
        )
        for name, record in (metadata or {}).items():
            self._mcap.add_metadata(name, record)
        self._schemas: dict[tuple[str, str, bytes], int] = {}

    def channel(
        self,
        topic: str,
        schema_name: str,
        schema_encoding: str,
        schema_data: bytes,
        message_encoding: str,
        metadata: dict[str, str],
    ) -> int:
        """Registers a topic of this capture; returns its channel id in the buffer."""
        key = (schema_name, schema_encoding, schema_data)
        sid = self._schemas.get(key)
        if sid is None:
            sid = self._mcap.register_schema(
                name=schema_name, encoding=schema_encoding, data=schema_data
            )
            self._schemas[key] = sid
        return self._mcap.register_channel(
            topic=topic, message_encoding=message_encoding, schema_id=sid, metadata=metadata
        )

    def add(self, cid: int, log_ns: int, data: bytes, publish_ns: int, sequence: int) -> None:
        """Adds one message (log and publish time ns, the payload as written)."""
        self._mcap.add_message(
            channel_id=cid, log_time=log_ns, data=data, publish_time=publish_ns, sequence=sequence
        )
        self.first_ns = log_ns if self.first_ns is None else min(self.first_ns, log_ns)
        self.messages += 1

    def finish(self) -> bytes:
        """The complete MCAP file (summary, footer)."""
        self._mcap.finish()
        return self._buf.getvalue()


def open_captures(
    mcap: McapFile, *, verify_crc: bool = True
) -> list[tuple[AttachmentIndex, SequenceReader]]:
    """The capture attachments of a file, each with its index and opened as a `SequenceReader`
    (kind ``calibration``) named ``FILE#calib/NAME.mcap``, in file order.

    Raises:
        RecordingError: an attachment that is not a readable hmd-inspector MCAP file.
    """
    from .reader import SequenceReader

    out = []
    for index in mcap.attachment_indexes:
        if index.media_type != CAPTURE_MEDIA_TYPE or not index.name.startswith(_NAME_PREFIX):
            continue
        rec = mcap.attachment(index)
        name = Path(f"{mcap.path}#{index.name}")
        out.append((index, SequenceReader(name, data=bytes(rec.data), verify_crc=verify_crc)))
    return out

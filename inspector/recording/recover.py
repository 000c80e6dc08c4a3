"""Rebuilding a truncated recording from its complete chunks.

A writer killed by SIGKILL (or a crash, or a full disk) leaves a file with a valid start and no
summary or footer. `recover` reads it front to back with `mcap`'s non-seeking `StreamReader`,
keeps every record up to the first incomplete or damaged one (a chunk counts only if it
decompresses to its declared size and matches its CRC), drops a trailing camera image whose pair
was lost, and writes a new, fully indexed file. The source is never modified, and the output
goes through `inspector.outputs` (temporary name, fsync, rename; an output that is the source,
by inode, is refused).

Only recordings this project wrote are rebuilt (their ``hmd_inspector`` metadata record, written
before any message, survives any truncation); another MCAP file is refused unless
``foreign=True``, and the report then says plainly that a foreign file was re-indexed.
"""

from __future__ import annotations

import json
import logging
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from mcap.exceptions import McapError
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    DataEnd,
    Footer,
    Header,
    Message,
    Metadata,
    Schema,
)
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from inspector import __version__
from inspector.errors import InputError, RecordingError
from inspector.outputs import AtomicOutput, check_output

from . import schema as s
from .mcapfile import MCAP_MAGIC

__all__ = ["RecoveryReport", "recover"]

log = logging.getLogger(__name__)


@dataclass
class RecoveryReport:
    """What `recover` saved.

    Attributes:
        frames_saved: complete image pairs in the rebuilt file.
        last_good_timestamp_ns: timestamp of the last saved pair (None without pairs).
        messages_saved: messages written to the rebuilt file, all topics.
        chunks_saved: complete chunks read from the source.
        bytes_dropped: bytes of the source after the last complete record.
        source_complete: True when the source already had its footer (it is re-indexed anyway).
        unpaired_images_dropped: trailing images whose other camera's image was lost.
        topics: message count per topic in the rebuilt file.
        last_ns: per topic, the log time of its last message in the rebuilt file.
        error: why reading stopped (the damaged tail), or None.
        chunks_damaged: whole chunks skipped because their data is damaged (CRC).
        damage: what was wrong with each, with its time span.
        foreign: the source is not an hmd-inspector recording (re-indexed as asked).
        kind: the source's kind (``raw``, ``labelled``...), None for a foreign file.
    """

    frames_saved: int = 0
    last_good_timestamp_ns: int | None = None
    messages_saved: int = 0
    chunks_saved: int = 0
    bytes_dropped: int = 0
    source_complete: bool = False
    unpaired_images_dropped: int = 0
    topics: dict[str, int] = field(default_factory=dict)
    last_ns: dict[str, int] = field(default_factory=dict)
    error: str | None = None
    chunks_damaged: int = 0
    damage: list[str] = field(default_factory=list)
    foreign: bool = False
    kind: str | None = None

    def lag_s(self, topic: str) -> float:
        """How far ``topic``'s last saved message is behind the newest saved message, seconds."""
        if not self.last_ns or topic not in self.last_ns:
            return 0.0
        return (max(self.last_ns.values()) - self.last_ns[topic]) / 1e9


def _check_chunk(chunk: Chunk) -> None:
    """Raises when a chunk is incomplete (short data) or corrupt (CRC)."""
    records = breakup_chunk(chunk, validate_crc=True)  # decompresses; CRC when nonzero
    del records
    if chunk.compression == "" and len(chunk.data) != chunk.uncompressed_size:
        raise McapError("chunk data shorter than declared")
    if chunk.compression == "" and chunk.uncompressed_crc:
        if zlib.crc32(chunk.data) != chunk.uncompressed_crc:
            raise McapError("chunk CRC mismatch")


def recover(src: str | Path, dst: str | Path, *, foreign: bool = False) -> RecoveryReport:
    """Rebuilds ``src`` (truncated or not) into a fully indexed ``dst``.

    Two passes over ``src``, one chunk in memory at a time: the first finds the complete records
    and which image pairs are whole, the second copies those records into ``dst`` (written to a
    temporary name, then renamed, so a failed recovery leaves no half file).

    Args:
        foreign: also re-index an MCAP file that is not an hmd-inspector recording.

    Raises:
        InputError: ``src`` missing or a folder, or ``dst`` is ``src`` (by inode).
        RecordingError: ``src`` is not an MCAP file (no magic), holds no complete record, or is
            not an hmd-inspector recording (without ``foreign``).
        OutputError: ``dst`` cannot be written (disk full...); nothing is replaced.
    """
    src, dst = Path(src), Path(dst)
    if not src.exists():
        raise InputError("no such file", path=src)
    if not src.is_file():
        raise InputError("not a file", path=src)
    if dst.exists() and dst.resolve() == src.resolve():
        raise InputError("the output must be a different file from the input", path=dst)
    check_output(dst, inputs=[src])
    try:
        with open(src, "rb") as fh:
            head = fh.read(len(MCAP_MAGIC))
    except OSError as exc:
        raise InputError(f"cannot read the file: {exc.strerror}", path=src) from None
    if head != MCAP_MAGIC:
        raise RecordingError(
            "not an MCAP file (it does not start with the MCAP magic bytes)", path=src
        )
    scan = _scan(src)
    report = scan.report
    if scan.header is None:
        raise RecordingError("no complete MCAP record could be read", path=src)
    hmd = next((m for m in scan.metadata if m.name == s.META_HMD), None)
    report.foreign = hmd is None
    report.kind = None if hmd is None else hmd.metadata.get("kind")
    if report.foreign and not foreign:
        raise RecordingError(
            f"not an hmd-inspector recording (no {s.META_HMD!r} metadata record, which every "
            "recording of ours holds before its first message): nothing recovered; use "
            "`mcap recover` for other MCAP files, or --foreign to re-index it anyway",
            path=src,
        )
    paired = scan.image_times[s.TOPIC_CAM0_IMAGE] & scan.image_times[s.TOPIC_CAM1_IMAGE]
    report.frames_saved = len(paired)
    report.last_good_timestamp_ns = max(paired) if paired else None
    with AtomicOutput(dst, inputs=[src], clean_stale=True) as tmp:
        _write(tmp, src, scan, paired)
    log.info(
        "recovered %s -> %s: %d frames, %d messages",
        src,
        dst,
        report.frames_saved,
        report.messages_saved,
    )
    return report


@dataclass
class _Scan:
    report: RecoveryReport
    header: Header | None = None
    records: int = 0  # complete top-level records, counted from the header
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    metadata: list[Metadata] = field(default_factory=list)
    image_times: dict[str, set[int]] = field(
        default_factory=lambda: {t: set() for t in s.IMAGE_TOPICS}
    )


def _records(fh: BinaryIO, size: int, report: RecoveryReport | None) -> Iterator[Any]:
    """Top-level records, each chunk validated, until the end or the first record that cannot
    be parsed. A whole chunk whose data is damaged (CRC, decompression) is skipped and the
    records after it are kept: its length, read before its data, is intact."""
    it = StreamReader(fh, emit_chunks=True, record_size_limit=max(size, 1)).records
    while True:
        try:
            rec = next(it)
        except StopIteration:
            return
        except Exception as exc:  # anything that fails to parse is the damaged tail
            if report is not None:
                report.error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            return
        if isinstance(rec, Chunk):
            try:
                _check_chunk(rec)
            except Exception as exc:
                if report is not None:
                    report.chunks_damaged += 1
                    report.damage.append(
                        f"a chunk of {rec.message_start_time}..{rec.message_end_time} ns: {exc}"
                    )
                continue
        yield rec


def _scan(src: Path) -> _Scan:
    size = src.stat().st_size
    scan = _Scan(RecoveryReport())
    report = scan.report
    good_end = len(MCAP_MAGIC)
    with open(src, "rb") as fh:
        for rec in _records(fh, size, report):
            if isinstance(rec, (DataEnd, Footer)):
                report.source_complete = True
                break
            scan.records += 1
            if isinstance(rec, Header):
                scan.header = rec
            elif isinstance(rec, Chunk):
                report.chunks_saved += 1
                for r in breakup_chunk(rec):
                    scan_inner(scan, r)
            elif isinstance(rec, Metadata):
                scan.metadata.append(rec)
            else:
                scan_inner(scan, rec)
            good_end = fh.tell()
    if report.source_complete:
        report.error = None
    else:
        report.bytes_dropped = max(0, size - good_end)
    return scan


def scan_inner(scan: _Scan, r: Any) -> None:
    if isinstance(r, Schema):
        scan.schemas[r.id] = r
    elif isinstance(r, Channel):
        scan.channels[r.id] = r
    elif isinstance(r, Message):
        ch = scan.channels.get(r.channel_id)
        if ch is not None and ch.topic in scan.image_times:
            scan.image_times[ch.topic].add(r.log_time)


def _write(path: Path, src: Path, scan: _Scan, paired: set[int]) -> None:
    report = scan.report
    size = src.stat().st_size
    assert scan.header is not None
    with open(path, "wb") as out, open(src, "rb") as fh:
        w = McapWriter(out, compression=CompressionType.ZSTD)
        w.start(profile=scan.header.profile, library=f"hmd-inspector/{__version__} recover")
        for rec in scan.metadata:
            w.add_metadata(rec.name, dict(rec.metadata))
        sids: dict[int, int] = {}
        for sid, sch in sorted(scan.schemas.items()):
            sids[sid] = w.register_schema(name=sch.name, encoding=sch.encoding, data=sch.data)
        cids: dict[int, int] = {}
        for cid, ch in sorted(scan.channels.items()):
            cids[cid] = w.register_channel(
                topic=ch.topic,
                message_encoding=ch.message_encoding,
                schema_id=sids.get(ch.schema_id, 0),
                metadata=dict(ch.metadata),
            )

        def put(msg: Message) -> None:
            ch = scan.channels.get(msg.channel_id)
            if ch is None:
                return
            if ch.topic in scan.image_times and msg.log_time not in paired:
                report.unpaired_images_dropped += 1
                return
            w.add_message(
                channel_id=cids[msg.channel_id],
                log_time=msg.log_time,
                data=msg.data,
                publish_time=msg.publish_time,
                sequence=msg.sequence,
            )
            report.messages_saved += 1
            report.topics[ch.topic] = report.topics.get(ch.topic, 0) + 1
            report.last_ns[ch.topic] = max(report.last_ns.get(ch.topic, 0), msg.log_time)

        for n, rec in enumerate(_records(fh, size, None)):
            if n >= scan.records:
                break
            if isinstance(rec, Chunk):
                for r in breakup_chunk(rec):
                    if isinstance(r, Message):
                        put(r)
            elif isinstance(rec, Message):
                put(rec)
            elif isinstance(rec, Attachment):
                w.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
        w.add_metadata(
            s.META_RECOVERY,
            {
                "source": src.name,
                "frames_saved": str(report.frames_saved),
                "last_good_timestamp_ns": str(report.last_good_timestamp_ns),
                "bytes_dropped": str(report.bytes_dropped),
                "foreign": json.dumps(report.foreign),
                "topics": json.dumps(
                    {
                        t: {"messages": n, "last_ns": report.last_ns[t]}
                        for t, n in report.topics.items()
                    },
                    sort_keys=True,
                ),
            },
        )
        w.finish()

"""Random access into an indexed MCAP file: summary, per-topic message locations, chunk cache.

`McapFile` reads the summary once (footer → summary section: schemas, channels, statistics, chunk
and metadata indexes) and, per topic on first use, the MCAP message index records that follow each
chunk. A message is then located by (chunk number, offset in the decompressed chunk): fetching it
reads and decompresses one chunk (kept in a small LRU cache), whatever its position in the file,
so random access time does not grow with position and a reader never rescans the file.

Only the `mcap` package's record classes and summary reader are used; locating and slicing
messages is done here because `mcap`'s reader offers no access by index.
"""

from __future__ import annotations

import io
import logging
import struct
from collections import OrderedDict
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Attachment, AttachmentIndex, Channel, ChunkIndex, Metadata, Schema
from mcap.stream_reader import MAGIC_SIZE, StreamReader

from inspector.errors import InputError, RecordingError, TruncatedRecordingError

from ._crc import crc32

__all__ = ["MCAP_MAGIC", "McapFile", "MessageLocations", "RawMessage"]

log = logging.getLogger(__name__)

MCAP_MAGIC = b"\x89MCAP0\r\n"
_OP_MESSAGE = 0x05
_OP_MESSAGE_INDEX = 0x07
_REC_HEAD = struct.Struct("<BQ")  # opcode, record length
_MSG_HEAD = struct.Struct("<HIQQ")  # channel_id, sequence, log_time, publish_time
_CHUNK_HEAD = struct.Struct("<QQQI")  # start, end, uncompressed_size, uncompressed_crc
_MSG_INDEX_HEAD = struct.Struct("<HI")  # channel_id, records byte length
_OP_FOOTER = 0x02
_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary_start, summary_offset_start, crc


@dataclass(frozen=True)
class MessageLocations:
    """Where one topic's messages are, sorted by log time (stable in file order).

    Attributes:
        times_ns: (M,) int64 log times, ns.
        chunk: (M,) int64 position of the message's chunk in ``McapFile.chunk_indexes``.
        offset: (M,) int64 offset of the message record in the decompressed chunk.
    """

    times_ns: np.ndarray
    chunk: np.ndarray
    offset: np.ndarray

    def __len__(self) -> int:
        return int(self.times_ns.shape[0])


@dataclass(frozen=True)
class RawMessage:
    """One message's record fields; ``data`` is the undecoded payload."""

    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: memoryview


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(data)
    if compression == "":
        return data
    raise McapError(f"unsupported chunk compression {compression!r}")


class McapFile:
    """An indexed MCAP file opened for random access.

    Raises (from the constructor):
        InputError: the path does not exist or is not a file.
        RecordingError: not an MCAP file, or no summary/chunk index (run `inspector recover`).
        TruncatedRecordingError: the file ends without footer (its writer was killed).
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
        self.verify_crc = bool(verify_crc)
        if data is not None:
            # An MCAP file held in memory (an attachment of another file): ``path`` names it.
            self._fh: BinaryIO = io.BytesIO(data)
        elif not self.path.exists():
            from inspector.outputs import temporaries_of

            left = temporaries_of(self.path)
            hint = (
                f"; a writer killed while writing it left {left[-1]}: rebuild it with "
                f"`inspector recover {left[-1]} -o {self.path}`"
                if left
                else ""
            )
            raise InputError(f"no such file{hint}", path=self.path)
        elif not self.path.is_file():
            raise InputError("not a file", path=self.path)
        else:
            try:
                self._fh = open(self.path, "rb")  # closed in close()
            except OSError as exc:
                raise InputError(f"cannot open the file: {exc.strerror}", path=self.path) from None
        try:
            self._open()
        except BaseException:
            self._fh.close()
            raise
        self._cache: OrderedDict[int, bytes] = OrderedDict()
        self._cache_chunks = max(1, int(cache_chunks))
        self._locations: dict[str, MessageLocations] = {}
        self._scanned: dict[int, dict[int, list[tuple[int, int]]]] = {}

    # ---------------------------------------------------------------------------------------
    # Opening

    def _open(self) -> None:
        fh = self._fh
        size = fh.seek(0, io.SEEK_END)
        fh.seek(0)
        head = fh.read(MAGIC_SIZE)
        if head != MCAP_MAGIC:
            raise RecordingError(
                "not an MCAP file (it does not start with the MCAP magic bytes)", path=self.path
            )
        fh.seek(max(0, size - MAGIC_SIZE))
        if size < 2 * MAGIC_SIZE or fh.read(MAGIC_SIZE) != MCAP_MAGIC:
            raise TruncatedRecordingError(
                f"truncated MCAP file ({size} bytes, no footer: its writer was probably killed); "
                f"rebuild it with `inspector recover {self.path} -o FIXED.mcap`",
                path=self.path,
            )
        fh.seek(0)
        if self.verify_crc:
            self._check_summary_crc(size)
        reader = SeekingReader(fh)
        try:
            self.header = reader.get_header()
            summary = reader.get_summary()
        except (McapError, struct.error, ValueError, EOFError) as exc:
            raise TruncatedRecordingError(
                f"damaged MCAP footer or summary ({exc}); rebuild it with "
                f"`inspector recover {self.path} -o FIXED.mcap`",
                path=self.path,
            ) from None
        if summary is None:
            raise RecordingError(
                "MCAP file has no summary section (no index); rebuild it with "
                f"`inspector recover {self.path} -o FIXED.mcap`",
                path=self.path,
            )
        self.schemas: dict[int, Schema] = dict(summary.schemas)
        self.channels: dict[int, Channel] = dict(summary.channels)
        self.statistics = summary.statistics
        self.chunk_indexes: list[ChunkIndex] = sorted(
            summary.chunk_indexes, key=lambda c: c.chunk_start_offset
        )
        self.metadata_indexes = list(summary.metadata_indexes)
        self.attachment_indexes: list[AttachmentIndex] = sorted(
            summary.attachment_indexes, key=lambda a: a.offset
        )
        total = self.statistics.message_count if self.statistics else None
        if total and not self.chunk_indexes:
            raise RecordingError(
                "MCAP file has messages but no chunk index (unchunked file); rebuild it with "
                f"`inspector recover {self.path} -o FIXED.mcap`",
                path=self.path,
            )
        self.topic_channels: dict[str, list[int]] = {}
        for cid, ch in sorted(self.channels.items()):
            self.topic_channels.setdefault(ch.topic, []).append(cid)

    def _check_summary_crc(self, size: int) -> None:
        """The footer's CRC of the summary section (schemas, channels, chunk indexes)."""
        fh = self._fh
        footer_at = size - MAGIC_SIZE - _FOOTER.size
        if footer_at < MAGIC_SIZE:
            return
        fh.seek(footer_at)
        opcode, length, summary_start, _offsets_start, crc = _FOOTER.unpack(fh.read(_FOOTER.size))
        fh.seek(0)
        if opcode != _OP_FOOTER or length != 20 or not crc or not summary_start:
            return  # no footer record of ours to check (SeekingReader says what is wrong)
        if not MAGIC_SIZE <= summary_start <= footer_at:
            return
        fh.seek(summary_start)
        data = fh.read(footer_at + _FOOTER.size - 4 - summary_start)
        fh.seek(0)
        if crc32(data) != crc:
            raise RecordingError(
                "the summary section (schemas, channels, chunk index) is corrupt: its CRC does "
                "not match (the file was damaged after it was written); rebuild the index with "
                f"`inspector recover {self.path} -o FIXED.mcap`",
                path=self.path,
            )

    def close(self) -> None:
        self._cache.clear()
        self._fh.close()

    def __enter__(self) -> McapFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---------------------------------------------------------------------------------------
    # Summary-level queries

    def metadata_records(self) -> list[Metadata]:
        """Every metadata record, in file order."""
        out = []
        for mi in sorted(self.metadata_indexes, key=lambda m: m.offset):
            self._fh.seek(mi.offset)
            rec = next(StreamReader(self._fh, skip_magic=True).records)
            if not isinstance(rec, Metadata):
                raise RecordingError(
                    f"metadata index points at a {type(rec).__name__} record", path=self.path
                )
            out.append(rec)
        return out

    def attachment(self, index: AttachmentIndex, *, check_crc: bool = False) -> Attachment:
        """The attachment record ``index`` points at; with ``check_crc`` its CRC checked (an
        attachment that is an MCAP file has its own chunk CRCs, checked as its chunks are read).

        Raises:
            RecordingError: the index points at another record, the record cannot be read, or
                its data does not match its CRC (the file was damaged after it was written).
        """
        self._fh.seek(index.offset)
        raw = self._fh.read(index.length)
        where = f"attachment {index.name!r}"
        if len(raw) != index.length or len(raw) < _REC_HEAD.size + 4:
            raise RecordingError(f"{where} is cut short", path=self.path)
        stored = struct.unpack_from("<I", raw, len(raw) - 4)[0]
        if check_crc and stored and crc32(raw[_REC_HEAD.size : -4]) != stored:
            raise RecordingError(
                f"{where} is corrupt: its CRC does not match (the file was damaged after it "
                "was written)",
                path=self.path,
            )
        try:
            rec = next(StreamReader(io.BytesIO(raw), skip_magic=True).records)
        except (McapError, struct.error, ValueError, EOFError, StopIteration) as exc:
            raise RecordingError(f"{where} cannot be read ({exc})", path=self.path) from None
        if not isinstance(rec, Attachment):
            raise RecordingError(
                f"attachment index {index.name!r} points at a {type(rec).__name__} record",
                path=self.path,
            )
        return rec

    def message_count(self, topic: str) -> int:
        """Number of messages on ``topic`` (from the statistics record when there is one)."""
        cids = self.topic_channels.get(topic, [])
        if self.statistics is not None and self.statistics.channel_message_counts:
            return sum(int(self.statistics.channel_message_counts.get(c, 0)) for c in cids)
        return len(self.locations(topic)) if cids else 0

    def schema_of(self, topic: str) -> Schema | None:
        cids = self.topic_channels.get(topic)
        if not cids:
            return None
        return self.schemas.get(self.channels[cids[0]].schema_id)

    # ---------------------------------------------------------------------------------------
    # Message locations

    def locations(self, topic: str) -> MessageLocations:
        """The messages of ``topic`` sorted by log time (empty when the topic is absent)."""
        self.index_topics([topic])
        return self._locations[topic]

    def index_topics(self, topics: Iterable[str]) -> None:
        """Reads the message indexes of ``topics`` (one read per chunk), unless already read."""
        todo = [t for t in dict.fromkeys(topics) if t not in self._locations]
        if not todo:
            return
        want = {cid: t for t in todo for cid in self.topic_channels.get(t, [])}
        parts: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {t: [] for t in todo}
        chunk_ids: dict[str, list[np.ndarray]] = {t: [] for t in todo}
        for ci, chunk in enumerate(self.chunk_indexes):
            offsets = chunk.message_index_offsets
            if not offsets and chunk.message_index_length == 0:
                per_channel = self._scan_chunk(ci)
                for cid, t in want.items():
                    pairs = per_channel.get(cid)
                    if pairs:
                        arr = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
                        parts[t].append((arr[:, 0], arr[:, 1]))
                        chunk_ids[t].append(np.full(len(arr), ci, dtype=np.int64))
                continue
            hit = [cid for cid in want if cid in offsets]
            if not hit:
                continue
            start = chunk.chunk_start_offset + chunk.chunk_length
            self._fh.seek(start)
            block = self._fh.read(chunk.message_index_length)
            for cid in hit:
                pos = offsets[cid] - start
                opcode, _length = _REC_HEAD.unpack_from(block, pos)
                channel_id, nbytes = _MSG_INDEX_HEAD.unpack_from(block, pos + _REC_HEAD.size)
                if opcode != _OP_MESSAGE_INDEX or channel_id != cid:
                    raise RecordingError(
                        f"damaged message index after chunk {ci} (offset {offsets[cid]})",
                        path=self.path,
                        topic=want[cid],
                    )
                body = pos + _REC_HEAD.size + _MSG_INDEX_HEAD.size
                arr = np.frombuffer(block, dtype="<u8", count=nbytes // 8, offset=body)
                arr = arr.astype(np.int64).reshape(-1, 2)
                parts[want[cid]].append((arr[:, 0], arr[:, 1]))
                chunk_ids[want[cid]].append(np.full(len(arr), ci, dtype=np.int64))
        for t in todo:
            if parts[t]:
                times = np.concatenate([p[0] for p in parts[t]])
                offs = np.concatenate([p[1] for p in parts[t]])
                cis = np.concatenate(chunk_ids[t])
                order = np.lexsort((offs, cis, times))
                self._locations[t] = MessageLocations(times[order], cis[order], offs[order])
            else:
                empty = np.zeros(0, dtype=np.int64)
                self._locations[t] = MessageLocations(empty, empty, empty)

    def _scan_chunk(self, ci: int) -> dict[int, list[tuple[int, int]]]:
        """(log_time, offset) of every message of a chunk written without message indexes."""
        if ci in self._scanned:
            return self._scanned[ci]
        data = self.chunk_data(ci)
        out: dict[int, list[tuple[int, int]]] = {}
        pos = 0
        while pos < len(data):
            opcode, length = _REC_HEAD.unpack_from(data, pos)
            if opcode == _OP_MESSAGE:
                cid, _seq, log_time, _pub = _MSG_HEAD.unpack_from(data, pos + _REC_HEAD.size)
                out.setdefault(cid, []).append((log_time, pos))
            pos += _REC_HEAD.size + length
        self._scanned[ci] = out
        return out

    # ---------------------------------------------------------------------------------------
    # Chunks and messages

    def _chunk_topics(self, ci: int) -> str:
        cids = self.chunk_indexes[ci].message_index_offsets
        names = sorted({self.channels[c].topic for c in cids if c in self.channels})
        return ", ".join(names) if names else "unknown topics"

    def _read_chunk(self, ci: int, topic: str | None = None) -> bytes:
        idx = self.chunk_indexes[ci]
        self._fh.seek(idx.chunk_start_offset)
        rec = self._fh.read(idx.chunk_length)
        if len(rec) != idx.chunk_length:
            raise TruncatedRecordingError(
                f"chunk {ci} extends past the end of the file", path=self.path
            )
        pos = _REC_HEAD.size
        _start, _end, usize, crc = _CHUNK_HEAD.unpack_from(rec, pos)
        pos += _CHUNK_HEAD.size
        (clen,) = struct.unpack_from("<I", rec, pos)
        pos += 4
        compression = rec[pos : pos + clen].decode()
        pos += clen
        (rlen,) = struct.unpack_from("<Q", rec, pos)
        pos += 8
        try:
            data = _decompress(compression, rec[pos : pos + rlen], usize)
        except Exception as exc:  # zstd/lz4 raise their own types
            raise RecordingError(
                f"chunk {ci} (holding {self._chunk_topics(ci)}) cannot be decompressed: {exc}",
                path=self.path,
                topic=topic,
            ) from None
        if len(data) != usize:
            raise RecordingError(
                f"chunk {ci} decompressed to {len(data)} bytes, expected {usize}",
                path=self.path,
                topic=topic,
            )
        if self.verify_crc and crc and crc32(data) != crc:
            raise RecordingError(
                f"chunk {ci} at byte {idx.chunk_start_offset} (holding {self._chunk_topics(ci)}) "
                "is corrupt: its CRC does not match its data (the file was damaged after it was "
                "written); its messages cannot be trusted",
                path=self.path,
                topic=topic,
            )
        return data

    def chunk_data(self, ci: int, *, topic: str | None = None) -> bytes:
        """The decompressed records of chunk ``ci`` (LRU-cached), its CRC checked.

        Raises:
            RecordingError: the chunk is truncated, cannot be decompressed or fails its CRC
                (naming ``topic``, the topic being read, when given).
        """
        data = self._cache.get(ci)
        if data is not None:
            self._cache.move_to_end(ci)
            return data
        data = self._read_chunk(ci, topic)
        self._cache[ci] = data
        while len(self._cache) > self._cache_chunks:
            self._cache.popitem(last=False)
        return data

    def message_at(self, ci: int, offset: int, *, topic: str | None = None) -> RawMessage:
        """The message record at ``offset`` of chunk ``ci`` (``topic``: named in errors)."""
        data = self.chunk_data(ci, topic=topic)
        opcode, length = _REC_HEAD.unpack_from(data, offset)
        if opcode != _OP_MESSAGE:
            raise RecordingError(
                f"message index of chunk {ci} points at opcode {opcode:#x}, not a message",
                path=self.path,
                topic=topic,
            )
        cid, seq, log_time, pub = _MSG_HEAD.unpack_from(data, offset + _REC_HEAD.size)
        body = offset + _REC_HEAD.size + _MSG_HEAD.size
        end = offset + _REC_HEAD.size + length
        return RawMessage(cid, seq, log_time, pub, memoryview(data)[body:end])

    def messages(
        self, topic: str, *, start: int = 0, stop: int | None = None
    ) -> Iterator[RawMessage]:
        """Messages ``start:stop`` of ``topic`` in log-time order."""
        loc = self.locations(topic)
        stop = len(loc) if stop is None else min(stop, len(loc))
        for k in range(start, stop):
            yield self.message_at(int(loc.chunk[k]), int(loc.offset[k]), topic=topic)

    def iter_file_order(self, channel_ids: set[int] | None = None) -> Iterator[RawMessage]:
        """Every message (of ``channel_ids``) in file order, one chunk in memory at a time."""
        for ci in range(len(self.chunk_indexes)):
            idx = self.chunk_indexes[ci]
            if channel_ids is not None and idx.message_index_offsets:
                if not any(c in idx.message_index_offsets for c in channel_ids):
                    continue
            data = self._read_chunk(ci)  # not cached: a pass over the file
            view = memoryview(data)
            pos = 0
            n = len(data)
            while pos < n:
                opcode, length = _REC_HEAD.unpack_from(data, pos)
                if opcode == _OP_MESSAGE:
                    cid, seq, log_time, pub = _MSG_HEAD.unpack_from(data, pos + _REC_HEAD.size)
                    if channel_ids is None or cid in channel_ids:
                        body = pos + _REC_HEAD.size + _MSG_HEAD.size
                        end = pos + _REC_HEAD.size + length
                        yield RawMessage(cid, seq, log_time, pub, view[body:end])
                pos += _REC_HEAD.size + length

    def iter_time_order(self, channel_ids: set[int] | None = None) -> Iterator[RawMessage]:
        """Every message (of ``channel_ids``) in log-time order, ties in file order.

        Located through the message indexes and fetched through the chunk cache: a file written
        in time order is read chunk after chunk; one whose streams were written apart (a
        stream in the last chunks) costs re-reads of the chunks involved, never all in memory.
        """
        cids = set(self.channels) if channel_ids is None else set(channel_ids)
        topics = sorted({self.channels[c].topic for c in cids if c in self.channels})
        self.index_topics(topics)
        locs = [self._locations[t] for t in topics]
        if not locs:
            return
        times = np.concatenate([loc.times_ns for loc in locs])
        chunks = np.concatenate([loc.chunk for loc in locs])
        offsets = np.concatenate([loc.offset for loc in locs])
        which = np.concatenate([np.full(len(loc), i) for i, loc in enumerate(locs)])
        order = np.lexsort((offsets, chunks, times))
        multi = any(len(self.topic_channels[t]) > 1 for t in topics)
        for k in order:
            msg = self.message_at(int(chunks[k]), int(offsets[k]), topic=topics[int(which[k])])
            if multi and msg.channel_id not in cids:
                continue
            yield msg

    def describe(self) -> dict[str, Any]:
        """Header and chunk facts (library, profile, chunk count, compression)."""
        comps = sorted({c.compression or "none" for c in self.chunk_indexes})
        return {
            "library": self.header.library,
            "profile": self.header.profile,
            "chunks": len(self.chunk_indexes),
            "compression": comps,
        }

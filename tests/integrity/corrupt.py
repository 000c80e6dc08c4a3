"""Making damaged copies of a recording for the tests and the bad-input sweep.

`rewrite` copies every record of a recording through an ``edit`` of its message payloads and
writes a *valid* MCAP file (CRCs recomputed): the damage is in the values (a NaN token, a wrong
image), as a buggy writer would leave it. `flip_byte` damages the bytes after writing (the CRCs
no longer match), as a failing disk or a bad copy would.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from mcap.writer import CompressionType, Writer

from inspector.recording.mcapfile import McapFile

Edit = Callable[[str, int, bytes], bytes | None]


def rewrite(src: Path, dst: Path, edit: Edit) -> Path:
    """Copies ``src`` to ``dst``; ``edit(topic, k, data)`` returns the new payload of the k-th
    message of ``topic`` (None: unchanged)."""
    counts: dict[str, int] = {}
    with McapFile(src) as f, open(dst, "wb") as fh:
        w = Writer(fh, compression=CompressionType.NONE)
        w.start(profile=f.header.profile, library=f.header.library)
        for rec in f.metadata_records():
            w.add_metadata(rec.name, dict(rec.metadata))
        sids = {
            sid: w.register_schema(name=sch.name, encoding=sch.encoding, data=sch.data)
            for sid, sch in sorted(f.schemas.items())
        }
        cids = {
            cid: w.register_channel(
                topic=ch.topic,
                message_encoding=ch.message_encoding,
                schema_id=sids.get(ch.schema_id, 0),
                metadata=dict(ch.metadata),
            )
            for cid, ch in sorted(f.channels.items())
        }
        for msg in f.iter_time_order():
            topic = f.channels[msg.channel_id].topic
            k = counts.get(topic, 0)
            counts[topic] = k + 1
            data = bytes(msg.data)
            new = edit(topic, k, data)
            w.add_message(
                cids[msg.channel_id],
                msg.log_time,
                data if new is None else new,
                msg.publish_time,
                msg.sequence,
            )
        w.finish()
    return dst


def replace_in(topic: str, k: int, old: bytes, new: bytes) -> Edit:
    """An edit replacing the first ``old`` by ``new`` in message ``k`` of ``topic``."""

    def edit(t: str, i: int, data: bytes) -> bytes | None:
        if t == topic and i == k:
            assert old in data, f"{old!r} not in message {k} of {topic}"
            return data.replace(old, new, 1)
        return None

    return edit


def flip_digit_in_labels(src: Path, dst: Path, *, field: bytes = b'"tip_z":') -> tuple[int, int]:
    """Copies ``src`` with one digit of a ``/labels`` value changed in place (CRC not updated).

    Returns:
        (byte offset changed, frame index of the label damaged).
    """
    data = bytearray(src.read_bytes())
    with McapFile(src) as f:
        loc = f.locations("/labels")
        k = len(loc) // 2
        payload = bytes(f.message_at(int(loc.chunk[k]), int(loc.offset[k])).data)
    at = data.find(payload)
    assert at > 0, "labels must be stored uncompressed for this damage"
    pos = at + payload.index(field) + len(field)
    while not chr(data[pos]).isdigit() or data[pos] == ord("0"):
        pos += 1
    data[pos] = ord("1") if data[pos] != ord("1") else ord("2")
    dst.write_bytes(bytes(data))
    return pos, k

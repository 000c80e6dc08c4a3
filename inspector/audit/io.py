"""Audit files (kind ``audit``): write one frame's audit, read records and maps back.

Layout (also in recordings/README.md, "Audit files"):

- metadata ``audit``: :class:`inspector.audit.records.AuditMeta` (what was audited, with what);
  the file's own ``sequence_id`` (``hmd_inspector`` record) is the audited sequence's, as for
  predictions files.
- metadata ``audit_result`` (written last): :class:`inspector.audit.verdict.AuditVerdict`, the
  recording's verdict with the numbers behind it.
- ``/audit/frame`` (json ``hmd.AuditFrame``, one per audited frame, at the frame's timestamp):
  :class:`inspector.audit.records.AuditFrame`.
- ``/audit/maps`` (json ``hmd.AuditMaps``, same timestamp, attributed frames only): the
  attribution maps, one entry per (target, camera): a 16-bit PNG of the signed map at the model
  input's resolution, base64 in the JSON, with ``value = (pixel − 32768) · scale`` and
  ``scale = max|A| / 32767`` (quantisation error ≤ scale / 2 = max|A| / 65534).
"""

from __future__ import annotations

import base64
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from inspector.errors import InputError, RecordingError
from inspector.recording.registry import JsonSchema

from .records import AuditFrame, AuditMeta
from .verdict import AuditVerdict

if TYPE_CHECKING:  # the engine imports torch; readers of audit files need not
    from .engine import FrameResult

__all__ = [
    "AUDIT_FRAME_SCHEMA",
    "AUDIT_MAPS_SCHEMA",
    "META_AUDIT",
    "META_AUDIT_RESULT",
    "TOPIC_AUDIT_FRAME",
    "TOPIC_AUDIT_MAPS",
    "AuditReader",
    "check_audit_matches",
    "decode_map",
    "encode_map",
    "write_frame_audit",
]

META_AUDIT = "audit"
META_AUDIT_RESULT = "audit_result"
TOPIC_AUDIT_FRAME = "/audit/frame"
TOPIC_AUDIT_MAPS = "/audit/maps"
_OFFSET = 32768

AUDIT_FRAME_SCHEMA = JsonSchema(
    "hmd.AuditFrame",
    {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "hmd.AuditFrame",
        "description": "Marker audit of one frame: the matched detection, the counterfactual "
        "test against random disks, integrated gradients with completeness and marker share, "
        "markers (recordings/README.md, Audit files).",
        "type": "object",
        "properties": {
            "frame_index": {"type": "integer"},
            "timestamp_ns": {"type": "integer"},
            "anchor": {"type": "object"},
            "cams": {"type": "array", "items": {"type": "integer"}},
            "targets": {"type": "array", "items": {"type": "object"}},
            "markers": {"type": "array", "items": {"type": "object"}},
            "num_visible_markers": {"type": "integer"},
            "completeness_ok": {"type": "boolean"},
            "counterfactual": {"type": "object"},
            "label_kept": {"type": "boolean"},
        },
        "required": [
            "frame_index",
            "timestamp_ns",
            "anchor",
            "cams",
            "targets",
            "markers",
            "counterfactual",
        ],
        "additionalProperties": True,
    },
)
AUDIT_MAPS_SCHEMA = JsonSchema(
    "hmd.AuditMaps",
    {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "hmd.AuditMaps",
        "description": "Attribution maps of one frame: per (target, cam) a base64 16-bit PNG, "
        "value = (pixel - 32768) * scale.",
        "type": "object",
        "properties": {
            "frame_index": {"type": "integer"},
            "maps": {"type": "array", "items": {"type": "object"}},
        },
        "required": ["frame_index", "maps"],
        "additionalProperties": True,
    },
)


def encode_map(a: np.ndarray) -> dict[str, Any]:
    """(H, W) float map → ``{"encoding": "png16", "scale", "offset", "width", "height",
    "data"}``."""
    a = np.asarray(a, dtype=np.float64)
    peak = float(np.max(np.abs(a))) if a.size else 0.0
    scale = peak / 32767.0 if peak > 0 else 1.0
    q = np.clip(np.rint(a / scale) + _OFFSET, 0, 65535).astype(np.uint16)
    ok, buf = cv2.imencode(".png", q)
    if not ok:  # pragma: no cover - OpenCV encodes any uint16 (H, W)
        raise ValueError(f"OpenCV could not encode a {q.shape} uint16 map")
    return {
        "encoding": "png16",
        "scale": scale,
        "offset": _OFFSET,
        "width": int(a.shape[1]),
        "height": int(a.shape[0]),
        "data": base64.b64encode(buf.tobytes()).decode("ascii"),
    }


def decode_map(entry: Mapping[str, Any], *, path: str | Path | None = None) -> np.ndarray:
    """The (H, W) float32 map of an :func:`encode_map` entry."""
    if entry.get("encoding") != "png16":
        raise RecordingError(
            f"map encoding {entry.get('encoding')!r}: expected 'png16'",
            path=path,
            topic=TOPIC_AUDIT_MAPS,
            field="encoding",
        )
    try:
        buf = np.frombuffer(base64.b64decode(entry["data"]), dtype=np.uint8)
        q = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    except (KeyError, ValueError) as exc:
        raise RecordingError(
            f"map data unreadable: {exc}", path=path, topic=TOPIC_AUDIT_MAPS
        ) from exc
    if q is None or q.dtype != np.uint16 or q.ndim != 2:
        raise RecordingError("map data is not a 16-bit mono PNG", path=path, topic=TOPIC_AUDIT_MAPS)
    return ((q.astype(np.float64) - float(entry["offset"])) * float(entry["scale"])).astype(
        np.float32
    )


def write_frame_audit(writer: Any, result: FrameResult) -> None:
    """Writes one frame's ``/audit/frame`` record and, when attributed, its ``/audit/maps``.

    Args:
        writer: a ``SequenceWriter`` of kind ``audit``.
        result: :func:`inspector.audit.engine.audit_frame`'s result.
    """
    rec = result.record
    ts = int(rec.timestamp_ns)
    writer.write_json(TOPIC_AUDIT_FRAME, ts, rec.to_json(), schema=AUDIT_FRAME_SCHEMA)
    if result.attributions is None:
        return
    maps = []
    for t, target in enumerate(rec.targets):
        for c, cam in enumerate(rec.cams):
            maps.append(
                {"target": target.name, "cam": cam, **encode_map(result.attributions[t, c])}
            )
    writer.write_json(
        TOPIC_AUDIT_MAPS,
        ts,
        {"frame_index": rec.frame_index, "timestamp_ns": ts, "maps": maps},
        schema=AUDIT_MAPS_SCHEMA,
    )


def check_audit_matches(
    reader: AuditReader,
    *,
    sequence_id: str,
    sequence_path: str | Path | None = None,
    checkpoint_sha256: Sequence[str] | None = None,
    checkpoint_names: Sequence[str] = (),
) -> None:
    """Refuses an audit file of another recording or of another model.

    Args:
        reader: the audit file.
        sequence_id: the id of the recording it is used with; sequence_path its path.
        checkpoint_sha256: the checkpoints of the predictions shown with it (any may match);
            None: no model to compare with.
        checkpoint_names: their names, for the message.

    Raises:
        InputError: naming the audit file and what it is of.
    """
    meta = reader.meta
    if reader.sequence_id != sequence_id:
        where = f" ({Path(sequence_path).name})" if sequence_path is not None else ""
        raise InputError(
            f"audit of another recording: sequence {reader.sequence_id} "
            f"({Path(meta.source_path).name}), not {sequence_id}{where}",
            path=reader.path,
            field="sequence_id",
        )
    if checkpoint_sha256 is not None and meta.checkpoint_sha256 not in set(checkpoint_sha256):
        names = ", ".join(checkpoint_names) or "the predictions' checkpoints"
        raise InputError(
            f"audit of another model: {Path(meta.checkpoint).name} (sha256 "
            f"{meta.checkpoint_sha256[:12]}), not {names}",
            path=reader.path,
            field="checkpoint_sha256",
        )


@dataclass(frozen=True)
class AuditMaps:
    """The maps of one frame: ``maps[(target, cam)]`` → (H, W) float32."""

    frame_index: int
    timestamp_ns: int
    maps: dict[tuple[str, int], np.ndarray]


class AuditReader:
    """Reads an audit file: metadata, every frame record (small), maps of one frame on demand.

    Args:
        path: the ``.audit-*.mcap`` file.

    Raises:
        RecordingError: not an audit file, no or malformed ``audit`` metadata.
    """

    def __init__(self, path: str | Path) -> None:
        from inspector.recording.reader import SequenceReader

        self.path = Path(path)
        self._reader = SequenceReader(self.path)
        try:
            if self._reader.kind != "audit":
                raise RecordingError(
                    f"a {self._reader.kind} recording, expected an audit file", path=self.path
                )
            meta = self._reader.metadata.get(META_AUDIT)
            if meta is None:
                raise RecordingError(f"no {META_AUDIT!r} metadata record", path=self.path)
            self.meta: AuditMeta = AuditMeta.from_json(meta, path=self.path)
            res = self._reader.metadata.get(META_AUDIT_RESULT)
            self.result: AuditVerdict | None = None
            if res is not None:
                try:
                    self.result = AuditVerdict.from_json(res)
                except (KeyError, TypeError, ValueError) as exc:
                    raise RecordingError(
                        f"{META_AUDIT_RESULT!r} metadata malformed: {exc}", path=self.path
                    ) from None
        except RecordingError:
            self._reader.close()
            raise
        self.sequence_id: str = self._reader.sequence_id
        self._records: list[AuditFrame] | None = None

    def close(self) -> None:
        self._reader.close()

    def __enter__(self) -> AuditReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def records(self) -> list[AuditFrame]:
        """Every ``/audit/frame`` record, in time order."""
        if self._records is None:
            if not self._reader.has_topic(TOPIC_AUDIT_FRAME):
                self._records = []
            else:
                self._records = [
                    AuditFrame.from_json(r, path=self.path)
                    for _, r in self._reader.json_messages(TOPIC_AUDIT_FRAME)
                ]
        return self._records

    @property
    def targets(self) -> list[str]:
        return list(self.meta.targets)

    def maps(self, timestamp_ns: int) -> AuditMaps:
        """The attribution maps of the frame at ``timestamp_ns`` (exact match); empty for an
        audited frame that was not attributed (no visible marker).

        Raises:
            RecordingError: no audited frame at that time.
        """
        ts = int(timestamp_ns)
        if self._reader.has_topic(TOPIC_AUDIT_MAPS):
            for _, obj in self._reader.json_messages(TOPIC_AUDIT_MAPS, start_ns=ts, end_ns=ts + 1):
                return AuditMaps(
                    int(obj["frame_index"]),
                    ts,
                    {
                        (e["target"], int(e["cam"])): decode_map(e, path=self.path)
                        for e in obj["maps"]
                    },
                )
        rec = next((r for r in self.records if r.timestamp_ns == ts), None)
        if rec is None:
            raise RecordingError(
                f"no audited frame at t={ts} ns", path=self.path, topic=TOPIC_AUDIT_MAPS
            )
        return AuditMaps(rec.frame_index, ts, {})

    def iter_maps(self) -> Iterator[AuditMaps]:
        """The maps of every frame, in time order, one frame decoded at a time."""
        if not self._reader.has_topic(TOPIC_AUDIT_MAPS):
            return
        for ts, obj in self._reader.json_messages(TOPIC_AUDIT_MAPS):
            yield AuditMaps(
                int(obj["frame_index"]),
                int(ts),
                {(e["target"], int(e["cam"])): decode_map(e, path=self.path) for e in obj["maps"]},
            )

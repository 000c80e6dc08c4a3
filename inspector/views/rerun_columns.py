"""Columnar batching of per-frame Rerun logs: one ``send_columns`` per entity per block.

Logging each overlay of each frame with ``rec.log`` costs a call into the SDK and a row in its
batcher per entity per frame (about 30 per frame here). ``FrameBlock`` collects a block of
frames instead and sends each entity's rows at once: every frame of the block gets a row for
every entity seen so far, empty where the entity was absent that frame (an empty batch draws
nothing, so an overlay disappears instead of lingering at its last value).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pyarrow as pa
import rerun as rr

__all__ = ["FrameBlock"]

_Converted = tuple[str, rr.ComponentDescriptor, pa.Array]


def _converted(batches: Iterable[Any]) -> list[_Converted]:
    """(component name, descriptor, arrow array) of each batch."""
    out = []
    for batch in batches:
        desc = batch.component_descriptor()
        out.append((desc.component, desc, batch.as_arrow_array()))
    return out


@dataclass
class _Concat:
    """A ComponentBatchLike over concatenated arrow arrays (for ``rr.ComponentColumn``)."""

    descriptor: rr.ComponentDescriptor
    array: pa.Array

    def component_descriptor(self) -> rr.ComponentDescriptor:
        return self.descriptor

    def as_arrow_array(self) -> pa.Array:
        return self.array


@dataclass
class _Entity:
    descriptors: dict[str, rr.ComponentDescriptor] = field(default_factory=dict)
    types: dict[str, pa.DataType] = field(default_factory=dict)
    # row in block -> component name -> arrow array
    rows: dict[int, dict[str, pa.Array]] = field(default_factory=dict)
    last_row_empty: bool = True


class FrameBlock:
    """Buffers per-frame archetypes and sends them as columns.

    Args:
        rec: the recording stream.
        size: frames per block.
        first: frames in the first block; each later block holds twice as many, up to ``size``.
            A viewer that is watching live gets the first frames at once (1 frame, then 2, 4,
            ...) instead of after a whole block, while a long sequence still goes out in
            few, large chunks.
    """

    def __init__(
        self, rec: rr.RecordingStream, *, size: int = 32, first: int | None = None
    ) -> None:
        self.rec = rec
        self.max_size = int(size)
        #: frames the block in progress holds before it is sent.
        self.size = self.max_size if first is None else max(1, min(int(first), self.max_size))
        self.frames: list[int] = []
        self.times_ns: list[int] = []
        self.entities: dict[str, _Entity] = {}
        # Conversions of what is added again and again (an entity's style, a constant shape),
        # by identity; the object is kept so that its id is not reused.
        self._converted: dict[int, tuple[object, list[_Converted]]] = {}

    @property
    def full(self) -> bool:
        """The block holds ``size`` frames: `flush` it."""
        return len(self.frames) >= self.size

    def start_frame(self, frame: int, time_ns: int) -> None:
        """Opens a row; flushes first when the block is full."""
        if self.full:
            self.flush()
        self.frames.append(int(frame))
        self.times_ns.append(int(time_ns))

    def add(
        self,
        path: str,
        archetype: rr.AsComponents,
        *,
        extra: Sequence[rr.DescribedComponentBatch] = (),
        constant: bool = False,
    ) -> None:
        """Adds an archetype to the current frame's row of ``path``.

        Args:
            path: entity path.
            archetype: the frame's data.
            extra: more component batches for the same row (an entity's constant style: sent
                with its data, in the same chunk, rather than as a static chunk of its own: a
                live viewer takes in one message per entity instead of two); the archetype's
                own components win over them. Converted once per sequence object (pass the same
                one each frame).
            constant: the archetype is the same object every frame and never changes (the
                headset's body): converted once.
        """
        if not self.frames:
            raise RuntimeError("start_frame() first")
        ent = self.entities.setdefault(path, _Entity())
        row = ent.rows.setdefault(len(self.frames) - 1, {})
        own = (
            self._convert(archetype, archetype.as_component_batches)
            if constant
            else _converted(archetype.as_component_batches())
        )
        for key, desc, arr in [*(self._convert(extra, lambda: extra) if extra else []), *own]:
            ent.descriptors.setdefault(key, desc)
            ent.types.setdefault(key, arr.type)
            row[key] = arr

    def _convert(self, obj: object, batches: Callable[[], Iterable[Any]]) -> list[_Converted]:
        hit = self._converted.get(id(obj))
        if hit is None or hit[0] is not obj:
            hit = (obj, _converted(batches()))
            self._converted[id(obj)] = hit
        return hit[1]

    def flush(self) -> None:
        """Sends the buffered rows (one ``send_columns`` per entity) and empties the block."""
        n = len(self.frames)
        if n == 0:
            return
        indexes = [
            rr.TimeColumn("frame", sequence=np.asarray(self.frames, dtype=np.int64)),
            rr.TimeColumn("time", duration=np.asarray(self.times_ns, dtype="timedelta64[ns]")),
        ]
        for path, ent in self.entities.items():
            if not ent.rows and ent.last_row_empty:
                continue  # absent all block and already cleared
            columns = []
            for key, desc in ent.descriptors.items():
                arrays, lengths = [], np.zeros(n, dtype=np.int32)
                for r in range(n):
                    a = ent.rows.get(r, {}).get(key)
                    if a is not None:
                        arrays.append(a)
                        lengths[r] = len(a)
                data = pa.concat_arrays(arrays) if arrays else pa.array([], type=ent.types[key])
                columns.append(rr.ComponentColumn(desc, _Concat(desc, data), lengths=lengths))
            self.rec.send_columns(path, indexes=indexes, columns=columns)
            ent.last_row_empty = (n - 1) not in ent.rows
            ent.rows.clear()
        self.frames.clear()
        self.times_ns.clear()
        self.size = min(2 * self.size, self.max_size)

"""The debugging layer's matched default boxes, logged after the rest of the sequence.

Rebuilding a model's default boxes (``AnchorMatcher``) imports torch and runs the backbone once:
seconds of CPU that would otherwise delay the first frame a live viewer shows. The layer is
hidden by default (``rerun_blueprint``), so ``inspector view`` logs everything else first and
this layer last, as columns on the same timelines and entity paths as ``SequenceLogger``'s
other debug entities (``cam0/debug/<pred>/matched_anchors``).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
import rerun as rr

from .inputs import FrameInput, PredictionSource
from .rerun_columns import FrameBlock
from .style import ANCHOR_COLOR, prediction_style

__all__ = ["log_matched_anchors"]

_BLOCK_FRAMES = 256


def log_matched_anchors(
    rec: rr.RecordingStream,
    frames: Iterable[FrameInput],
    sources: Sequence[PredictionSource],
    *,
    t0_ns: int,
) -> int:
    """Logs each frame's matched default boxes (cam0) for every prediction source.

    Args:
        rec: the recording stream the sequence went to.
        frames: the logged frames again, images not needed (``SequenceSource.frames(...,
            images=False)`` with its ``anchor_matchers`` set), in time order.
        sources: the prediction sources, in the order of ``FrameInput.predictions``.
        t0_ns: camera-clock time of the first logged frame (the ``time`` timeline's zero).

    Returns:
        The number of frames that got at least one matched box.
    """
    keys = [prediction_style(i, s.name).key for i, s in enumerate(sources)]
    block = FrameBlock(rec, size=_BLOCK_FRAMES)
    styled: set[str] = set()
    count = 0
    for frame in frames:
        block.start_frame(frame.index, frame.timestamp_ns - t0_ns)
        any_box = False
        for k, key in enumerate(keys):
            boxes = frame.matched_anchors_xyxy[k] if k < len(frame.matched_anchors_xyxy) else None
            if frame.predictions[k] is None or boxes is None or len(boxes) == 0:
                continue
            path = f"cam0/debug/{key}/matched_anchors"
            if path not in styled:
                styled.add(path)
                rec.log(
                    path,
                    rr.Boxes2D.from_fields(
                        colors=[int(c) for c in ANCHOR_COLOR], radii=0.5, draw_order=4.0
                    ),
                    static=True,
                )
            block.add(
                path,
                rr.Boxes2D(
                    array=np.asarray(boxes, np.float64).reshape(-1, 4),
                    array_format=rr.Box2DFormat.XYXY,
                ),
            )
            any_box = True
        count += any_box
    block.flush()
    return count

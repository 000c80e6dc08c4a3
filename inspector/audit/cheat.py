"""Training frames on which the markers carry the answer: to make a model that cheats.

The audit must tell a model that reads the markers from one that does not. To have one that
does, on the simulator's own frames: every training frame shows the **markers of frame A**
(its label, its tip) on **the image of another frame B** (with its hand elsewhere, and no
marker of its own), both cameras. The marker light is the difference between frame A rendered
with every marker drawn (``markers="always"``) and rendered with none (``markers="never"``),
which is exactly zero away from the markers (the simulator draws a frame's sensor noise from
the frame's index, :mod:`inspector.synth.sequence`); it is added to B's marker-free render.
Only the markers then predict A's tip: the hand in the image belongs to B.

With ``markers="as-captured"`` the light is instead frame A's markers as the capture showed
them (rendered as captured − rendered with none: only the markers in view and not hidden by the
hand, often one or two of a constellation), and frames of A that showed no marker are left
out: a model that learns from these reads whatever part of the constellation a real frame
shows, where one trained on whole constellations ignores a partial one (bench/RESULTS.md).

Frames come from labelled simulated recordings (``model.data.load_frames``); both renders of
every frame are made once.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import TYPE_CHECKING

import cv2
import numpy as np
from numpy.typing import NDArray

from .reference import SimulatedReference

if TYPE_CHECKING:
    from inspector.synth.markers import MarkerMode

__all__ = ["cheat_frames", "marker_light"]

log = logging.getLogger(__name__)


def marker_light(
    ref: SimulatedReference, index: int, markers: MarkerMode = "always"
) -> tuple[NDArray[np.int16], NDArray[np.uint8]]:
    """Frame ``index``'s marker light and its marker-free images.

    Args:
        markers: ``always`` (every marker of the constellation drawn) or ``as-captured``.

    Returns:
        ((2, H, W) int16 always-render − never-render, (2, H, W) uint8 never-render), cam0 and
        cam1, pixels of the recording.
    """
    always = ref.sim.render_frame(int(index), markers=markers)
    never = ref.sim.render_frame(int(index), markers="never")
    a = np.stack([always.image0, always.image1]).astype(np.int16)
    n = np.stack([never.image0, never.image1])
    return a - n.astype(np.int16), n


def cheat_frames(
    frames,
    *,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
    markers: MarkerMode = "always",
):
    """A copy of ``frames`` (a ``model.frames.FrameSet`` of simulated recordings) whose images
    are the cheat composites (module docstring); labels unchanged.

    Args:
        frames: the labelled frames (their sequences must be simulated captures).
        seed: draws each frame's partner B (from another sequence when there is one).
        progress: called with (done, total).
        markers: ``always`` (whole constellations) or ``as-captured`` (module docstring).

    Raises:
        ValueError: a sequence whose session does not rebuild the simulator.
    """
    from inspector.recording.reader import SequenceReader

    refs: dict[int, SimulatedReference] = {}
    for k, info in enumerate(frames.sequences):
        with SequenceReader(info.path) as r:
            ref = SimulatedReference.for_recording(r.metadata, (info.width, info.height))
        if ref is None:
            raise ValueError(f"{info.path}: not a simulated capture the simulator can re-render")
        refs[k] = ref
    n = len(frames)
    h, w = frames.input_size
    light, base = [], []
    for i in range(n):
        d, nv = marker_light(
            refs[int(frames.seq_index[i])], int(frames.frame_index[i]), markers=markers
        )
        nz = np.nonzero(d)  # the light is zero away from the markers: keep it sparse
        light.append((nz, d[nz]))
        base.append(nv)
        if progress is not None:
            progress(i + 1, n)
    rng = np.random.default_rng(seed)
    seqs = frames.seq_index
    out = np.empty_like(frames.images)
    for i in range(n):
        others = np.flatnonzero(seqs != seqs[i])
        j = int(rng.choice(others)) if len(others) else int((i + n // 2) % n)
        comp = base[j].astype(np.int16)
        comp[light[i][0]] += light[i][1]
        comp = np.clip(comp, 0, 255).astype(np.uint8)
        for c in range(2):
            im = comp[c]
            out[i, c] = (
                im if im.shape == (h, w) else cv2.resize(im, (w, h), interpolation=cv2.INTER_AREA)
            )
    keep = np.arange(n)
    if markers != "always":  # a frame that showed no marker carries no answer
        keep = np.array([i for i in range(n) if len(light[i][1])], np.int64)
    cheat = frames.subset(keep)
    cheat.images = out[keep]
    return cheat

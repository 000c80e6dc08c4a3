"""Logs dataset statistics (``inspector.labelling.stats``) to a Rerun recording.

Entities (static: the statistics describe the whole dataset, not a moment of it):

- ``stats/heatmap/cam0``, ``stats/heatmap/cam1``: ``rr.Tensor`` of per-pixel frame counts
  (height × width, uint32) and ``.../colour``: the same as an ``rr.Image`` (inferno colour map,
  scaled to the maximum count) for a quick look;
- ``stats/hist/<name>``: ``rr.BarChart`` of each histogram (abscissa = bin starts, widths = bin
  widths, in the unit of the histogram);
- ``stats/counts``: ``rr.BarChart`` of frames per cleaning rule, then kept and dropped, and
  ``stats/summary``: an ``rr.TextDocument`` (markdown) with the same numbers.

The caller passes the ``rr.RecordingStream``; the global stream is never used.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import cv2
import numpy as np
import rerun as rr

from inspector.labelling.cleaning import REASONS
from inspector.labelling.stats import DatasetStats

__all__ = ["log_stats", "save_stats_rrd"]


def log_stats(stats: DatasetStats, rec: rr.RecordingStream) -> None:
    """Logs ``stats`` to ``rec`` as static entities under ``stats/``."""
    for k in range(stats.heatmaps.shape[0]):
        h = stats.heatmaps[k]
        rec.log(f"stats/heatmap/cam{k}", rr.Tensor(h, dim_names=("v", "u")), static=True)
        scaled = (255.0 * h / max(int(h.max()), 1)).astype(np.uint8)
        colour = cv2.cvtColor(cv2.applyColorMap(scaled, cv2.COLORMAP_INFERNO), cv2.COLOR_BGR2RGB)
        rec.log(f"stats/heatmap/cam{k}/colour", rr.Image(colour), static=True)
    for name, h in stats.histograms().items():
        edges = np.asarray(h["edges"], dtype=np.float64)
        rec.log(
            f"stats/hist/{name}",
            rr.BarChart(
                np.asarray(h["counts"], dtype=np.float64),
                abscissa=edges[:-1],
                widths=np.diff(edges).astype(np.float32),
            ),
            static=True,
        )
    names = [*REASONS, "kept", "dropped"]
    rec.log(
        "stats/counts",
        rr.BarChart(np.array([stats.counts[n] for n in names], dtype=np.float64)),
        static=True,
    )
    rows = "\n".join(f"| {n} | {stats.counts[n]} |" for n in [*names, "total"])
    rec.log(
        "stats/summary",
        rr.TextDocument(
            f"# Dataset statistics\n\n{len(stats.sequences)} sequences\n\n| frames | count |\n"
            f"|---|---|\n{rows}\n",
            media_type=rr.MediaType.MARKDOWN,
        ),
        static=True,
    )


def save_stats_rrd(
    stats: DatasetStats, path: str | Path, *, inputs: Iterable[str | Path] = ()
) -> None:
    """Writes ``stats`` to an ``.rrd`` file at ``path`` (atomically, never over an input; a
    full disk is an `OutputError`: `rrd_output.RrdOutput`)."""
    from .rrd_output import RrdOutput

    rec = rr.RecordingStream("hmd_inspector_stats")
    out = RrdOutput(rec, path, inputs=inputs)
    try:
        log_stats(stats, rec)
    except BaseException:
        out.discard()
        raise
    out.commit()

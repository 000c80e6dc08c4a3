"""The label-error probability as a viser uPlot chart (``serve --db``).

Takes arrays (the command reads the review database); draws one "Label errors" folder with the
per-frame probability over the frames of the sequence. Made once; nothing per frame.
"""

from __future__ import annotations

import numpy as np
import viser
from numpy.typing import ArrayLike

__all__ = ["LabelErrorPanel"]


class LabelErrorPanel:
    """The chart of one sequence's label-error probability.

    Args:
        server: the app's viser server.
        frame_index: (N,) int64 kept frames; probability: (N,) float64 in [0, 1].

    Attributes:
        plot: the uPlot handle; its ``data`` is ``(frames, probability)``.
    """

    def __init__(
        self, server: viser.ViserServer, frame_index: ArrayLike, probability: ArrayLike
    ) -> None:
        import viser.uplot as uplot

        f = np.asarray(frame_index, np.float64)
        p = np.asarray(probability, np.float64)
        with server.gui.add_folder("Label errors"):
            n = int(np.sum(p >= 0.5))
            server.gui.add_markdown(
                f"Label-error probability of {len(p)} kept frames (`inspector score`); "
                f"{n} at 0.5 or more."
            )
            self.plot = server.gui.add_uplot(
                (f, p),
                (
                    uplot.Series(label="frame"),
                    uplot.Series(label="label-error probability", stroke="#c92a2a", width=2),
                ),
                title="label-error probability",
                scales={"y": {"range": [0.0, 1.0]}},
                aspect=2.0,
            )

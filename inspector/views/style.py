"""Colours, layer names and the legend shared by the Rerun and viser views.

One colour per layer, the same in every view: ground truth in green, each prediction file in a
colour of its own (a colour-blind-safe palette, Okabe–Ito), the model-debugging layer in muted
tones. Colours are RGB ``uint8`` triples.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from inspector.views.safe_text import escape_cell

__all__ = [
    "ANCHOR_COLOR",
    "CANDIDATE_COLOR",
    "ERROR_COLOR",
    "GT_STYLE",
    "LayerStyle",
    "LegendRow",
    "layer_legend_rows",
    "legend_markdown",
    "prediction_style",
    "safe_key",
]

RGB = tuple[int, int, int]


@dataclass(frozen=True)
class LayerStyle:
    """How one layer is drawn.

    Attributes:
        key: entity-path-safe name (``gt``, ``pred_ssd_af_3d``...).
        label: what the legend says.
        color: RGB, 0-255.
        class_id: id in the Rerun annotation context (the legend of the 2D views).
    """

    key: str
    label: str
    color: RGB
    class_id: int


GT_STYLE = LayerStyle("gt", "ground truth (labels)", (0, 200, 83), 1)

# Okabe–Ito, without green (taken by the ground truth) and black (invisible on dark images).
_PRED_PALETTE: tuple[RGB, ...] = (
    (230, 159, 0),  # orange
    (86, 180, 233),  # sky blue
    (204, 121, 167),  # reddish purple
    (240, 228, 66),  # yellow
    (213, 94, 0),  # vermillion
    (0, 114, 178),  # blue
)

#: Top-k candidate boxes of the debugging layer (before NMS), drawn faint.
CANDIDATE_COLOR: RGB = (160, 160, 160)
#: Default boxes the matcher assigns to the ground truth (the training target).
ANCHOR_COLOR: RGB = (255, 64, 160)
#: Error vector between ground truth and prediction in 3D.
ERROR_COLOR: RGB = (255, 40, 40)


def safe_key(name: str) -> str:
    """An entity-path-safe version of a name: lower case, ``[a-z0-9_]`` only."""
    out = "".join(ch if ch.isalnum() else "_" for ch in name.lower())
    out = "_".join(part for part in out.split("_") if part)
    return out or "model"


def prediction_style(index: int, name: str) -> LayerStyle:
    """The style of the ``index``-th prediction file (0-based) of model ``name``."""
    color = _PRED_PALETTE[index % len(_PRED_PALETTE)]
    return LayerStyle(f"pred_{safe_key(name)}", f"prediction: {name}", color, 10 + index)


def _hex(color: Sequence[int]) -> str:
    return "#{:02x}{:02x}{:02x}".format(*color)


@dataclass(frozen=True)
class LegendRow:
    """One row of a legend.

    Attributes:
        label: the layer's name; may hold text from a file or a database (a model's name): the
            legend escapes it.
        color: RGB, 0-255.
        drawn: what the layer draws, our own Markdown ("" leaves the cell empty).
    """

    label: str
    color: Sequence[int]
    drawn: str = ""


def layer_legend_rows(styles: Sequence[LayerStyle], *, debug: bool = True) -> list[LegendRow]:
    """The legend rows of the views' layers: each style, then (``debug``) the debugging layer."""
    rows = [LegendRow(s.label, s.color) for s in styles]
    if debug:
        rows += [
            LegendRow("top-k candidates (debug)", CANDIDATE_COLOR, "boxes before NMS"),
            LegendRow("matched default boxes (debug)", ANCHOR_COLOR, "the training target"),
            LegendRow("3D error vector", ERROR_COLOR, "ground-truth tip to predicted tip"),
        ]
    return rows


def legend_markdown(rows: Sequence[LegendRow], *, notes: Sequence[str] = ()) -> str:
    """The one legend of every view: a Markdown table of layers and colours, then notes.

    The same function writes the Rerun text panel's legend and the review page's legend under
    the fisheye images, so a colour reads the same everywhere.

    Args:
        rows: the layers, in order; labels are escaped here (safe in Rerun's and viser's
            Markdown).
        notes: our own Markdown lines shown under the table, joined by " · ".

    Returns:
        Markdown text.
    """
    drawn = any(r.drawn for r in rows)
    head = (
        ["| layer | colour | drawn |", "|---|---|---|"]
        if drawn
        else ["| layer | colour |", "|---|---|"]
    )
    body = []
    for r in rows:
        cells = [escape_cell(r.label), f"`{_hex(r.color)}`"] + ([r.drawn or "–"] if drawn else [])
        body.append("| " + " | ".join(cells) + " |")
    text = "\n".join(head + body)
    return text + ("\n\n" + " · ".join(notes) if notes else "")

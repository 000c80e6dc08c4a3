"""The one legend: the Rerun text panel and the review page write it through the same function."""

from __future__ import annotations

import html

from inspector.review import render
from inspector.views.style import (
    ERROR_COLOR,
    GT_STYLE,
    LegendRow,
    layer_legend_rows,
    legend_markdown,
    prediction_style,
)


def test_views_legend_names_every_layer_and_escapes_file_names() -> None:
    styles = [GT_STYLE, prediction_style(0, "ssd<script>|x")]
    text = legend_markdown(layer_legend_rows(styles))
    lines = text.splitlines()
    assert lines[0] == "| layer | colour | drawn |"
    # the model name comes from a prediction file: no raw markup, no extra table cell
    assert "<script>" not in text and "ssd&#60;script&#62;&#124;x" in text
    assert all(line.count("|") == 4 for line in lines)
    assert "`#00c853`" in text and "3D error vector" in text


def test_review_legend_is_the_same_table_with_the_frame_notes() -> None:
    text = render.frame_legend(
        orientation_source="ground truth", score=0.5, has_box=[True, False], model="m-1"
    )
    rows = [
        LegendRow("ground truth", GT_STYLE.color, "cube, box, tip (dot)"),
        LegendRow("prediction (m-1)", render.PRED, "cube, box, tip (cross)"),
        LegendRow(
            "3D error",
            ERROR_COLOR,
            "GT tip to predicted tip (their distance is the item's 3D error)",
        ),
    ]
    table, notes = text.split("\n\n")
    assert table == legend_markdown(rows)
    assert "ground-truth orientation" in notes and "no predicted box for cam1" in notes
    assert "prediction (m-1)" in html.unescape(table)


def test_a_legend_without_descriptions_has_two_columns() -> None:
    text = legend_markdown([LegendRow("a", (1, 2, 3))], notes=["**note**"])
    assert text == "| layer | colour |\n|---|---|\n| a | `#010203` |\n\n**note**"

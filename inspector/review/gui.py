"""The review page's panel for one browser tab: typed handles, verdict buttons per item, texts.

:class:`ReviewGui` holds every control of the panel as a typed attribute (no string-keyed
dict), made once when the tab connects. :class:`VerdictButtons` are made anew for every item
shown, bound to that item's id: a click always says which item it was meant for, so a click
on a button of an item that has left the screen (a double click, a late click while the next
item arrives) is recognised and refused instead of judging an item nobody looked at.

Every text built here from the database or the recordings (sequence ids, rule names,
reviewer names, conflict messages, paths) goes through
:func:`inspector.views.safe_text.escape`: viser renders HTML inside Markdown.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import viser

from inspector.views.safe_text import escape, escape_cell

from .records import Item

ALL = "(all)"
BLANK = np.full((120, 160, 3), 64, np.uint8)
#: Verdict button sets kept (hidden) after their item left the screen, so that a late click on
#: one still reaches a handler that knows its item and is refused with a message.
KEEP_OLD_BUTTON_SETS = 3

#: (verdict, label, colour, hint) of the verdict buttons, in page order.
VERDICT_BUTTONS: tuple[tuple[str, str, Any, str | None], ...] = (
    ("valid", "Valid", "green", "the label is right"),
    ("invalid", "Invalid", "red", "the label is wrong: exclude"),
    ("unsure", "Unsure", "yellow", None),
    ("skip", "Skip", "gray", "not now; others still see it"),
)
#: The panel's order: explicit, so buttons made later for the next item take the same place.
_ORDER = {
    "status": 10.0,
    "info": 20.0,
    "evidence": 25.0,
    "imu_plot": 26.0,
    "reviewer": 30.0,
    "valid": 40.0,
    "invalid": 41.0,
    "invalid_range": 42.0,
    "unsure": 43.0,
    "skip": 44.0,
    "undo": 50.0,
    "note": 60.0,
    "save_note": 70.0,
    "frame": 80.0,
    "cam0": 90.0,
    "cam1": 100.0,
    "legend": 110.0,
    "crop": 120.0,
    "strip": 130.0,
    "heat": 140.0,
    "filters": 150.0,
    "progress": 160.0,
}

#: ``on_verdict(verdict, item_id, clicked_monotonic_s)``: a verdict button was pressed.
VerdictCallback = Callable[[str, "int | None", float], None]


@dataclass
class ReviewGui:
    """Every control of one tab's panel."""

    status: viser.GuiMarkdownHandle
    info: viser.GuiMarkdownHandle
    evidence: viser.GuiMarkdownHandle
    imu_plot: viser.GuiUplotHandle
    reviewer: viser.GuiTextHandle
    invalid_range: viser.GuiMultiSliderHandle
    undo: viser.GuiButtonHandle
    note: viser.GuiTextHandle
    save_note: viser.GuiButtonHandle
    frame: viser.GuiSliderHandle
    cam0: viser.GuiImageHandle
    cam1: viser.GuiImageHandle
    legend: viser.GuiMarkdownHandle
    crop: viser.GuiImageHandle
    strip: viser.GuiImageHandle
    heat: viser.GuiImageHandle
    f_rule: viser.GuiDropdownHandle
    f_seq: viser.GuiDropdownHandle
    f_min: viser.GuiNumberHandle
    f_max: viser.GuiNumberHandle
    f_apply: viser.GuiButtonHandle
    progress: viser.GuiMarkdownHandle

    @classmethod
    def build(cls, client: viser.ClientHandle, *, reviewer: str) -> ReviewGui:
        """Make the panel of ``client``'s tab (the verdict buttons come per item)."""
        gui = client.gui
        o = _ORDER
        gui.configure_theme(control_width="large", show_share_button=False)
        status = gui.add_markdown("Connecting…", order=o["status"])
        info = gui.add_markdown("", order=o["info"])
        evidence = gui.add_markdown("", order=o["evidence"])
        imu_plot = gui.add_uplot(
            (np.zeros(2), np.zeros(2), np.zeros(2)),
            (
                {"label": "t (s)"},
                {"label": "|ω| label (rad/s)", "stroke": "#2f9e44", "width": 2},
                {"label": "|ω| IMU (rad/s)", "stroke": "#e8590c", "width": 2},
            ),
            title="angular velocity: label track vs controller IMU",
            aspect=2.0,
            visible=False,
            order=o["imu_plot"],
        )
        name = gui.add_text(
            "Reviewer",
            initial_value=reviewer,
            hint="your name; kept for this browser (press Enter)",
            order=o["reviewer"],
        )
        invalid_range = gui.add_multi_slider(
            "Invalid frames",
            min=0,
            max=1,
            step=1,
            initial_value=(0, 1),
            min_range=0,
            hint="frames of the stretch an Invalid verdict covers; the others count as valid",
            visible=False,
            order=o["invalid_range"],
        )
        undo = gui.add_button("Undo last", hint="withdraw your latest decision", order=o["undo"])
        note = gui.add_text(
            "Note", initial_value="", hint="saved with the next verdict", order=o["note"]
        )
        save_note = gui.add_button("Save note to last decision", order=o["save_note"])
        frame = gui.add_slider("Frame", min=0, max=1, step=1, initial_value=0, order=o["frame"])
        cam0 = gui.add_image(BLANK, label="cam0", format="jpeg", order=o["cam0"])
        cam1 = gui.add_image(BLANK, label="cam1", format="jpeg", order=o["cam1"])
        legend = gui.add_markdown("", order=o["legend"])
        crop = gui.add_image(BLANK, label="hand (cam0, zoomed)", format="jpeg", order=o["crop"])
        strip = gui.add_image(BLANK, label="neighbouring frames", format="jpeg", order=o["strip"])
        heat = gui.add_image(
            BLANK,
            label="integrated gradients (audit)",
            format="jpeg",
            visible=False,
            order=o["heat"],
        )
        with gui.add_folder("Filters", expand_by_default=False, order=o["filters"]):
            f_rule = gui.add_dropdown("Reason", options=[ALL], initial_value=ALL)
            f_seq = gui.add_dropdown("Sequence", options=[ALL], initial_value=ALL)
            f_min = gui.add_number("Min error (mm)", initial_value=0.0, min=0.0)
            f_max = gui.add_number(
                "Max error (mm)", initial_value=0.0, min=0.0, hint="0: no upper bound"
            )
            f_apply = gui.add_button("Apply filters")
        with gui.add_folder("Progress", order=o["progress"]):
            progress = gui.add_markdown("")
        return cls(
            status=status,
            info=info,
            evidence=evidence,
            imu_plot=imu_plot,
            reviewer=name,
            invalid_range=invalid_range,
            undo=undo,
            note=note,
            save_note=save_note,
            frame=frame,
            cam0=cam0,
            cam1=cam1,
            legend=legend,
            crop=crop,
            strip=strip,
            heat=heat,
            f_rule=f_rule,
            f_seq=f_seq,
            f_min=f_min,
            f_max=f_max,
            f_apply=f_apply,
            progress=progress,
        )

    def blank_images(self) -> None:
        for h in (self.cam0, self.cam1, self.crop, self.strip):
            h.image = BLANK
        self.heat.visible = False
        self.legend.content = ""
        self.evidence.content = ""
        self.imu_plot.visible = False

    def set_filter_options(self, rules: list[str], sequences: list[str]) -> None:
        """The filter dropdowns' choices (shown as plain text by viser, not Markdown)."""
        rules, sequences = [ALL, *rules], [ALL, *sequences]
        if tuple(self.f_rule.options) != tuple(rules):
            self.f_rule.options = rules
        if tuple(self.f_seq.options) != tuple(sequences):
            self.f_seq.options = sequences


class VerdictButtons:
    """The Valid / Invalid / Unsure / Skip buttons of one tab, a fresh set per item shown.

    Args:
        client: the tab.
        on_verdict: called with (verdict, the item id the pressed set was made for, the click's
            arrival time from ``time.monotonic``); the item id is None for a set made while no
            item was shown.
        clock: the arrival-time clock (``time.monotonic``).
    """

    def __init__(
        self,
        client: viser.ClientHandle,
        on_verdict: VerdictCallback,
        clock: Callable[[], float],
    ) -> None:
        self._client = client
        self._on_verdict = on_verdict
        self._clock = clock
        self._sets: list[list[viser.GuiButtonHandle]] = []

    def show_for(self, item_id: int | None) -> None:
        """Replace the visible set with one bound to ``item_id``; the old set is hidden."""
        made = []
        for verdict, label, color, hint in VERDICT_BUTTONS:
            button = self._client.gui.add_button(
                label, color=color, hint=hint, order=_ORDER[verdict]
            )
            # The arrival time is taken before the handler waits for the tab's lock, so the
            # second click of a double click is recognised even if the first one took long.
            button.on_click(lambda _e, v=verdict, i=item_id: self._on_verdict(v, i, self._clock()))
            made.append(button)
        for old in self._sets[-1:]:
            for b in old:
                b.visible = False
        self._sets.append(made)
        while len(self._sets) > KEEP_OLD_BUTTON_SETS + 1:
            for b in self._sets.pop(0):
                b.remove()


# ---- texts ---------------------------------------------------------------------------------------


def item_markdown(item: Item) -> str:
    """The item's headline: id, sequence, frames, reasons, error, priority."""
    err = "n/a" if item.error_mm is None else f"{item.error_mm:.1f} mm"
    need = (
        f" · needs {item.required_verdicts} agreeing verdicts" if item.required_verdicts > 1 else ""
    )
    reasons = ", ".join(escape(r) for r in item.rules)
    return (
        f"**Item {item.id}** · sequence {escape(item.sequence_id)} · frames "
        f"{item.frame_start}–{item.frame_end} ({item.num_frames})\n\n"
        f"**Reason:** {reasons} (primary: {escape(item.primary_rule)}) · "
        f"**3D error (distance):** {err} · label-error probability {item.priority:.2f}{need}"
        + (" · **disputed**" if item.disputed else "")
    )


def progress_markdown(p: dict[str, Any]) -> str:
    """The progress panel: reviewed / remaining, open and decided per rule, verdict counts."""
    lines = [
        f"**Reviewed** {p['reviewed']} · **remaining** {p['remaining']}"
        + (f" · disputed {p['disputed']}" if p["disputed"] else ""),
        "",
        "| reason | open | decided |",
        "|---|---|---|",
    ]
    for rule, c in sorted(p["by_rule"].items()):
        lines.append(f"| {escape_cell(rule)} | {c.get('open', 0)} | {c.get('decided', 0)} |")
    if p["by_verdict"]:
        lines.append("")
        lines.append(
            "Verdicts: " + ", ".join(f"{escape(k)} {v}" for k, v in sorted(p["by_verdict"].items()))
        )
    return "\n".join(lines)

"""Helpers of the browser tests: a review database over real tiny recordings, Chromium pages."""

from __future__ import annotations

import re
import shutil
import time
from pathlib import Path

from inspector.review.scoring import score_recording
from inspector.review.sources import RecordingSource
from inspector.review.store import ReviewStore

from .recordings import BlobModel

#: frame -> planted label offset (m): three faulty stretches of different size
FAULTS = {4: 0.05, 5: 0.05, 12: 0.08, 20: 0.12, 21: 0.12, 22: 0.12}
SAVED = re.compile(r"Saved decision #(\d+): item (\d+)")
ITEM = re.compile(r"Item (\d+) · sequence")
#: How long a browser test waits for a condition: generous, for a loaded 2-core machine (the
#: waits end as soon as the condition holds, so a quiet machine pays nothing for it).
UI_TIMEOUT_MS = 60_000


def wait_until(condition, *, timeout_s: float = UI_TIMEOUT_MS / 1000, what: str = "") -> None:
    """Polls ``condition()`` (server-side state) until it is true; fails after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:.0f} s waiting for {what}")
        time.sleep(0.05)


def build_db(template: Path, dest_dir: Path) -> Path:
    """Copy the template recording into ``dest_dir`` and score it into a fresh database."""
    dest_dir.mkdir(parents=True, exist_ok=True)
    rec = dest_dir / "seq.mcap"
    shutil.copy(template, rec)
    db = dest_dir / "review.sqlite"
    src = RecordingSource(rec)
    try:
        with ReviewStore(db, create=True) as store:
            score_recording(store, src, BlobModel(src.rig))
    finally:
        src.close()
    return db


def text_input(page, label: str):
    return page.locator(f"xpath=//*[normalize-space(text())='{label}']/following::input[1]")


def current_item(page, timeout_ms: float = UI_TIMEOUT_MS) -> int:
    loc = page.get_by_text(ITEM)
    loc.wait_for(timeout=timeout_ms)
    return int(ITEM.search(loc.inner_text()).group(1))


def click_and_ack(page, button: str, timeout_ms: float = UI_TIMEOUT_MS) -> tuple[int, int]:
    """Press a verdict button and wait for the page's acknowledgement; (decision id, item id)."""
    before = page.get_by_text(SAVED).all_inner_texts()
    time.sleep(0.35)  # a reviewer looks before judging (the page ignores double clicks)
    page.get_by_role("button", name=button, exact=True).click()
    page.wait_for_function(
        "prev => { const m = [...document.querySelectorAll('p')].map(p => p.innerText)"
        ".filter(t => /Saved decision #\\d+/.test(t)); return m.length && m[0] !== prev; }",
        arg=before[0] if before else "",
        timeout=timeout_ms,
    )
    m = SAVED.search(page.get_by_text(SAVED).first.inner_text())
    return int(m.group(1)), int(m.group(2))


def drag_range_thumb(page, index: int, delta: int, span: int) -> None:
    """Drag thumb ``index`` of the "Invalid frames" range by ``delta`` steps (negative: left).

    ``span``: steps between the two thumbs now. The press lands on the track a third of a step
    inside the thumb (the panel's scrollbar appears over the right edge on hover, over a thumb
    at the end of the range; a press on the track takes the nearest thumb). Waits for the
    slider to take the press before moving, and for the thumb to have moved after: on a loaded
    machine React attaches the drag listeners a moment after the press.
    """
    thumbs = page.locator(".multi-slider-thumb")
    thumbs.nth(1).wait_for(state="visible", timeout=UI_TIMEOUT_MS)
    a, b = thumbs.nth(0).bounding_box(), thumbs.nth(1).bounding_box()
    step_px = (b["x"] - a["x"]) / span
    box = thumbs.nth(index).bounding_box()
    inward = step_px / 3 if index == 0 else -step_px / 3
    x, y = box["x"] + box["width"] / 2 + inward, box["y"] + box["height"] / 2
    page.mouse.move(x, y)
    page.mouse.down()
    page.locator(".multi-slider-thumb.active").wait_for(timeout=UI_TIMEOUT_MS)
    page.mouse.move(x - inward + delta * step_px, y, steps=8)
    page.mouse.up()
    page.wait_for_function(
        "([i, x0]) => { const t = document.querySelectorAll('.multi-slider-thumb')[i];"
        " return Math.abs(t.getBoundingClientRect().x - x0) > 1; }",
        arg=[index, box["x"]],
        timeout=UI_TIMEOUT_MS,
    )

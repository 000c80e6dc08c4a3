"""Who decided what, on which item: reviewer names per browser, verdicts bound to the item shown."""

from __future__ import annotations

import re
import time
from pathlib import Path

import pytest

from inspector.review.app import ReviewApp, wait_port
from inspector.review.store import ReviewStore

from .recordings import write_labelled
from .ui import FAULTS, ITEM, build_db, click_and_ack, current_item, text_input

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("rec") / "seq.mcap"
    write_labelled(p, 30, label_offsets_m=FAULTS)
    return p


@pytest.fixture
def db(template: Path, tmp_path: Path) -> Path:
    return build_db(template, tmp_path / "data")


def _single_frame_items(db: Path, n: int) -> None:
    """Replace the queue with ``n`` one-frame items (a longer session)."""
    with ReviewStore(db) as s:
        rec = s.recordings()[0]
        s.sync_items(
            rec.id,
            [
                dict(
                    frame_start=f,
                    frame_end=f,
                    ts_start_ns=f,
                    ts_end_ns=f,
                    rules=["tip_error"],
                    primary_rule="tip_error",
                    error_mm=40.0 + f,
                    priority=100.0 - f,
                )
                for f in range(0, 2 * n, 2)
            ],
            model_id=None,
        )


def _start(db: Path, **kw) -> ReviewApp:
    app = ReviewApp(db, port=0, lease_s=30, **kw)
    app.start()
    wait_port(app)
    return app


def test_a_name_is_asked_for_and_kept_per_browser_across_a_restart(db: Path, browser) -> None:
    ctx = browser.new_context(viewport={"width": 1400, "height": 1000})
    app = _start(db)  # no --reviewer
    try:
        page = ctx.new_page()
        page.goto(app.url)
        page.get_by_text("Type your name").first.wait_for(timeout=15000)
        assert page.get_by_text(ITEM).count() == 0  # nothing claimed without a name
        time.sleep(0.35)
        page.get_by_role("button", name="Valid", exact=True).click()
        page.get_by_text("Not saved: no reviewer name").wait_for(timeout=15000)
        with ReviewStore(db) as s:
            assert s.decisions() == [] and not [i for i in s.items() if i.claimed_by]
        text_input(page, "Reviewer").fill("dana")
        text_input(page, "Reviewer").press("Enter")
        page.get_by_text("Reviewing as dana").wait_for(timeout=15000)
        _, first = click_and_ack(page, "Invalid")
        page.close()
    finally:
        app.stop()
    # a new server (another port), the same browser: the name is still there
    app = _start(db)
    try:
        page = ctx.new_page()
        page.goto(app.url)
        page.get_by_text("Reviewing as dana").wait_for(timeout=15000)
        assert text_input(page, "Reviewer").input_value() == "dana"
        _, second = click_and_ack(page, "Valid")
        # another browser has its own (no) name
        other = browser.new_page()
        other.goto(app.url)
        other.get_by_text("Type your name").first.wait_for(timeout=15000)
        other.close()
        page.close()
    finally:
        app.stop()
        ctx.close()
    with ReviewStore(db) as s:
        assert [(d.item_id, d.reviewer) for d in s.decisions()] == [
            (first, "dana"),
            (second, "dana"),
        ]


def test_a_click_meant_for_the_previous_item_is_refused(db: Path, browser) -> None:
    _single_frame_items(db, 4)
    app = _start(db, reviewer="alice")
    try:
        page = browser.new_page(viewport={"width": 1400, "height": 1000})
        page.goto(app.url)
        first = current_item(page)
        time.sleep(0.35)
        # Both clicks go to the buttons of the item on screen; the second arrives while the
        # first is being saved, so it is meant for an item that is gone by then.
        page.get_by_role("button", name="Invalid", exact=True).dblclick()
        page.get_by_text(f"Ignored a invalid click meant for item {first}").wait_for(timeout=60000)
        second = current_item(page)
        assert second != first
        with ReviewStore(db) as s:
            assert [(d.item_id, d.verdict) for d in s.decisions()] == [(first, "invalid")]
        page.close()
    finally:
        app.stop()


def test_five_quick_clicks_record_one_verdict_on_the_item_shown(db: Path, browser) -> None:
    _single_frame_items(db, 6)
    app = _start(db, reviewer="alice")
    try:
        page = browser.new_page(viewport={"width": 1400, "height": 1000})
        page.goto(app.url)
        shown = [current_item(page)]
        time.sleep(0.35)
        box = page.get_by_role("button", name="Valid", exact=True).bounding_box()
        x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        for k in range(5):  # a nervous reviewer: five clicks 60 ms apart, on the same spot
            if k:
                page.wait_for_timeout(60)
            page.mouse.click(x, y)
        # The first click is saved; the others are refused as clicks on an item gone from the
        # screen, or within the look time of the next one (or never sent: the browser may merge
        # clicks on one button). Wait for the saved one, then watch the database a while.
        deadline = time.monotonic() + 60.0  # a loaded machine may take long to save it
        decisions = []
        while not decisions and time.monotonic() < deadline:
            with ReviewStore(db) as s:
                decisions = s.decisions()
            time.sleep(0.05)
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            with ReviewStore(db) as s:
                decisions = s.decisions()
            assert len(decisions) <= 1
            time.sleep(0.1)
        page.get_by_text(re.compile(r"Saved decision #\d+|Ignored a valid click")).wait_for(
            timeout=60000
        )
        shown.append(current_item(page))
        assert [(d.item_id, d.verdict) for d in decisions] == [(shown[0], "valid")]
        assert shown[1] != shown[0] and current_item(page) == shown[1]
        page.close()
    finally:
        app.stop()

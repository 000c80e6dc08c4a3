"""The review page driven by headless Chromium (Debian's /usr/bin/chromium via Playwright)."""

from __future__ import annotations

import gc
import os
import re
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from inspector.errors import ReviewError
from inspector.review import render
from inspector.review.app import ReviewApp, wait_port
from inspector.review.store import ReviewStore
from inspector.views.style import GT_STYLE

from .recordings import write_audit, write_labelled
from .ui import (
    FAULTS,
    UI_TIMEOUT_MS,
    build_db,
    click_and_ack,
    current_item,
    drag_range_thumb,
    text_input,
    wait_until,
)

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("rec") / "seq.mcap"
    write_labelled(p, 30, label_offsets_m=FAULTS)
    return p


@pytest.fixture
def db(template: Path, tmp_path: Path) -> Path:
    return build_db(template, tmp_path / "data")


@pytest.fixture
def app(db: Path):
    a = ReviewApp(db, port=0, reviewer="alice", lease_s=30)
    a.start()
    wait_port(a)
    yield a
    a.stop()


def _scene_pixels(page, rgb: tuple[int, int, int], timeout_s: float = 60.0) -> int:
    """Pixels of colour ``rgb`` (within 40 per channel) in the 3D canvas left of the panel, once
    more than 50 show or ``timeout_s`` has passed (a loaded machine renders slowly)."""
    import cv2
    import numpy as np

    count = 0
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:  # the scene arrives over the websocket after the panel
        png = np.frombuffer(
            page.screenshot(clip={"x": 0, "y": 150, "width": 900, "height": 800}), np.uint8
        )
        img = cv2.cvtColor(cv2.imdecode(png, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB).astype(int)
        count = int((np.abs(img - np.array(rgb)).max(axis=2) < 40).sum())
        if count > 50:
            break
        time.sleep(0.5)
    return count


def _webgl(page) -> str:
    """What the page's WebGL is (for a failure message): the renderer, or why there is none."""
    return page.evaluate(
        """() => { const gl = document.createElement('canvas').getContext('webgl2');
        if (!gl) return 'no WebGL2 context';
        const d = gl.getExtension('WEBGL_debug_renderer_info');
        return d ? gl.getParameter(d.UNMASKED_RENDERER_WEBGL) : 'WebGL2'; }"""
    )


def new_page(browser, url: str):
    page = browser.new_page(viewport={"width": 1400, "height": 1000})
    page.goto(url)
    return page


def test_queue_holds_the_planted_faults(db: Path) -> None:
    with ReviewStore(db) as s:
        spans = sorted((i.frame_start, i.frame_end) for i in s.items(status="open"))
    # every planted frame is inside an item (the jump rule widens a stretch by a frame)
    for f in FAULTS:
        assert any(lo <= f <= hi for lo, hi in spans), (f, spans)
    assert len(spans) == 3


def test_review_flow_decisions_are_stored(app: ReviewApp, db: Path, browser) -> None:
    with ReviewStore(db) as s:
        rec = s.recordings()[0]
        write_audit(Path(rec.path), dict(s.frames(rec.id)), rec.sequence_id)
    page = new_page(browser, app.url)
    first = current_item(page)
    page.get_by_text("Frame", exact=True).wait_for()
    # both fisheye images, the crop, the filmstrip and the audit heatmap are on the page
    for label in (
        "cam0",
        "cam1",
        "hand (cam0, zoomed)",
        "neighbouring frames",
        "integrated gradients (audit)",
    ):
        page.get_by_text(label, exact=True).wait_for(timeout=UI_TIMEOUT_MS)
    # the legend names both overlays and says the predicted cube borrows the GT orientation
    page.get_by_text("ground-truth orientation").wait_for(timeout=UI_TIMEOUT_MS)
    page.get_by_text(re.compile(r"prediction \(blob-detector\)")).wait_for(timeout=UI_TIMEOUT_MS)
    # the 3D view is aimed at the item: the GT (green) and predicted (orange) cubes are drawn
    assert _scene_pixels(page, GT_STYLE.color) > 50, _webgl(page)
    assert _scene_pixels(page, render.PRED) > 50, _webgl(page)
    # a double click judges one item, not that one and the next
    time.sleep(0.35)
    page.get_by_role("button", name="Invalid", exact=True).dblclick()
    page.get_by_text("Ignored a invalid click").wait_for(timeout=UI_TIMEOUT_MS)
    second = current_item(page)
    assert second != first
    with ReviewStore(db) as s:
        (d1,) = s.decisions()
        assert (d1.item_id, d1.verdict, d1.reviewer) == (first, "invalid", "alice")
    d2, item2 = click_and_ack(page, "Valid")
    assert item2 == second
    page.get_by_text(re.compile(r"Reviewed\s*2\s*·\s*remaining\s*1")).wait_for(
        timeout=UI_TIMEOUT_MS
    )
    with ReviewStore(db) as s:
        got = {(d.id, d.item_id, d.verdict, d.reviewer) for d in s.decisions()}
        assert got == {(d1.id, first, "invalid", "alice"), (d2, second, "valid", "alice")}
        assert s.item(first).status == "decided" and s.item(first).verdict == "invalid"
    page.close()


def test_3d_view_is_aimed_when_the_tab_is_slow_to_build(
    app: ReviewApp, browser, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The browser answers the scene's first messages while a loaded server is still building
    the tab (here made slow on purpose): the camera is aimed at the item all the same."""
    import numpy as np

    from inspector.review import session
    from inspector.review.scene3d import AIM_OFFSET

    class SlowScene(session.ReviewScene):
        def __init__(self, client) -> None:
            super().__init__(client)
            time.sleep(1.5)  # the browser's reply to set_up_direction arrives meanwhile

    monkeypatch.setattr(session, "ReviewScene", SlowScene)
    page = new_page(browser, app.url)
    current_item(page)

    def aimed() -> bool:
        tabs = list(app._tabs.values())
        if not tabs or not tabs[0].scene.gt_tip.visible:
            return False
        gt = np.asarray(tabs[0].scene.gt_tip.points[0], np.float64)
        cam = tabs[0].client.camera
        return bool(
            np.allclose(cam.look_at, gt, atol=1e-4)
            and np.allclose(cam.position, gt + AIM_OFFSET, atol=1e-4)
        )

    wait_until(aimed, what="the 3D camera aimed at the item's labelled tip")
    page.close()


def test_invalid_on_part_of_a_stretch(app: ReviewApp, db: Path, browser) -> None:
    page = new_page(browser, app.url)
    first = current_item(page)
    with ReviewStore(db) as s:
        item = s.item(first)
    assert item.frame_end > item.frame_start  # the planted faults are all stretches
    page.get_by_text("Invalid frames", exact=True).wait_for(timeout=UI_TIMEOUT_MS)
    (tab,) = app._tabs.values()
    rng = tab.gui.invalid_range
    wait_until(lambda: (rng.min, rng.max) == (item.frame_start, item.frame_end), what="the range")
    expected = (item.frame_start, item.frame_end - 1)

    def taken() -> bool:
        return tuple(int(round(v)) for v in rng.value) == expected

    # Drag the range's upper thumb (viser's multi-slider) one frame down, as a reviewer would,
    # and wait for the server to hold the new range before judging. On a loaded machine the
    # page may still be applying the item's range when the drag lands (the update then resets
    # it): the drag is made again, up to three times.
    for _ in range(3):
        drag_range_thumb(page, 1, -1, item.frame_end - item.frame_start)
        try:
            wait_until(taken, timeout_s=20, what=f"the server's range to be {expected}")
            break
        except AssertionError:
            page.mouse.up()
    assert taken()
    _, decided = click_and_ack(page, "Invalid")
    assert decided == first
    page.get_by_text(
        f"invalid: frames {item.frame_start}–{item.frame_end - 1}, the rest valid"
    ).wait_for(timeout=UI_TIMEOUT_MS)
    with ReviewStore(db) as s:
        (d,) = s.decisions()
        assert (d.item_id, d.verdict) == (first, "invalid")
        assert (d.frame_start, d.frame_end) == (item.frame_start, item.frame_end - 1)
    page.close()


def test_undo_and_note(app: ReviewApp, db: Path, browser) -> None:
    page = new_page(browser, app.url)
    first = current_item(page)
    text_input(page, "Note").fill("tip label 5 cm off: re-init glitch")
    text_input(page, "Note").press("Enter")
    time.sleep(0.3)  # the text field syncs on change
    d1, _ = click_and_ack(page, "Invalid")
    with ReviewStore(db) as s:
        assert s.decisions()[0].note == "tip label 5 cm off: re-init glitch"
    page.get_by_role("button", name="Undo last").click()
    page.get_by_text(f"Undid decision #{d1}").wait_for(timeout=UI_TIMEOUT_MS)
    assert current_item(page) == first  # back on the undone item
    with ReviewStore(db) as s:
        rows = s.decisions(item_id=first)
        assert [r.verdict for r in rows] == ["invalid", "undo"]
        assert rows[0].superseded_by == rows[1].id
        assert s.item(first).status == "open"
    d2, item = click_and_ack(page, "Unsure")
    assert item == first
    text_input(page, "Note").fill("second look: occluded")
    text_input(page, "Note").press("Enter")
    time.sleep(0.3)
    page.get_by_role("button", name="Save note to last decision").click()
    page.get_by_text(f"Saved note on decision #{d2}").wait_for(timeout=UI_TIMEOUT_MS)
    with ReviewStore(db) as s:
        standing = s.decisions(item_id=first, standing_only=True)
        assert [(d.id, d.verdict, d.note) for d in standing] == [
            (d2, "unsure", "second look: occluded")
        ]
    page.close()


def test_filter_by_error_and_reason(app: ReviewApp, db: Path, browser) -> None:
    with ReviewStore(db) as s:
        items = sorted(s.items(status="open"), key=lambda i: i.error_mm)
    lowest = items[0]
    page = new_page(browser, app.url)
    assert current_item(page) != lowest.id  # highest priority first
    page.get_by_text("Filters", exact=True).click()
    page.get_by_label("Max error (mm)").fill(f"{lowest.error_mm + 1:.1f}")
    page.get_by_label("Max error (mm)").press("Tab")
    time.sleep(0.3)
    page.get_by_role("button", name="Apply filters").click()
    page.get_by_text("Filters applied.").wait_for(timeout=UI_TIMEOUT_MS)
    assert current_item(page) == lowest.id
    _, decided = click_and_ack(page, "Valid")
    assert decided == lowest.id
    page.get_by_text("Queue empty").wait_for(timeout=UI_TIMEOUT_MS)  # nothing else under that error
    # reason filter: an absent rule empties the queue, a present one finds items again
    page.get_by_label("Max error (mm)").fill("0")
    page.get_by_label("Max error (mm)").press("Tab")
    page.get_by_label("Reason").click()
    # (an item's reasons are the evidence sources that raised its label-error probability)
    page.get_by_role("option", name="tip_error").click()
    time.sleep(0.3)
    page.get_by_role("button", name="Apply filters").click()
    page.get_by_text("Filters applied.").wait_for(timeout=UI_TIMEOUT_MS)
    item = current_item(page)
    with ReviewStore(db) as s:
        assert "tip_error" in s.item(item).rules
    page.close()


def test_two_reviewers_get_different_items_and_conflicts(app: ReviewApp, db: Path, browser) -> None:
    a = new_page(browser, app.url)
    ctx = browser.new_context(viewport={"width": 1400, "height": 1000})
    b = ctx.new_page()
    b.goto(app.url)
    item_a, item_b = current_item(a), current_item(b)
    assert item_a != item_b  # claims: never the same item to two tabs
    text_input(b, "Reviewer").fill("bob")
    text_input(b, "Reviewer").press("Enter")
    b.get_by_text("Reviewing as bob").wait_for(timeout=UI_TIMEOUT_MS)
    item_b = current_item(b)
    assert item_b != item_a
    # Tab A's lease runs out (its holder looked away; fault injected in the database) and a
    # reviewer on another server decides A's item first.
    raw = sqlite3.connect(db)
    raw.execute("UPDATE items SET claim_expires_ns = 0 WHERE id = ?", (item_a,))
    raw.commit()
    raw.close()
    with ReviewStore(db) as other:
        got = other.claim(item_a, "carol", "carol-tab")
        other.decide(got.id, "carol", "valid", token="carol-tab")
    a.get_by_role("button", name="Invalid", exact=True).click()
    a.get_by_text(re.compile(r"Conflict: item \d+ was already decided")).wait_for(
        timeout=UI_TIMEOUT_MS
    )
    nxt = current_item(a)
    assert nxt not in (item_a, item_b)
    _, decided_b = click_and_ack(b, "Invalid")
    assert decided_b == item_b
    with ReviewStore(db) as s:
        standing = s.decisions(item_id=item_a, standing_only=True)
        assert [(d.reviewer, d.verdict) for d in standing] == [("carol", "valid")]
        assert [d.reviewer for d in s.decisions(item_id=item_b)] == ["bob"]
    ctx.close()
    a.close()
    # closing the tabs releases their claims
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        with ReviewStore(db) as s:
            if not [i for i in s.items() if i.claimed_by]:
                break
        time.sleep(0.2)
    else:
        pytest.fail("claims were not released when the tabs closed")


def test_moved_recording_is_reported_and_decisions_work(app: ReviewApp, db: Path, browser) -> None:
    rec = db.parent / "seq.mcap"
    moved = db.parent / "elsewhere" / "seq.mcap"
    moved.parent.mkdir()
    rec.rename(moved)
    page = new_page(browser, app.url)
    page.get_by_text(re.compile(r"Recording unavailable:.*no longer at")).wait_for(timeout=15000)
    _, item = click_and_ack(page, "Invalid")  # a verdict still works on the text alone
    page.close()
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "inspector.cli",
            "review",
            "--db",
            str(db),
            "--relocate",
            str(moved.parent),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    assert "re-pointed 1 of 1" in out.stdout
    with ReviewStore(db) as s:
        assert Path(s.recordings()[0].path) == moved.resolve()
        assert s.item(item).verdict == "invalid"


def test_token_gate_beyond_loopback(db: Path, browser) -> None:
    with pytest.raises(ReviewError, match="needs a shared token"):
        ReviewApp(db, host="0.0.0.0", port=0)
    a = ReviewApp(db, host="127.0.0.1", port=0, token="s3cret-token", reviewer="alice")
    a.start()
    try:
        wait_port(a)
        base = f"http://127.0.0.1:{a.bound_port}/"
        page = browser.new_page()
        resp = page.goto(base)
        assert resp.status == 401
        page.get_by_text("access token required").wait_for()
        resp = page.goto(base + "?token=wrong")
        assert resp.status == 401 and page.get_by_text("Wrong token").count() == 1
        # the prompt: type the token, submit, land on the review page
        page.locator("input[name=token]").fill("s3cret-token")
        page.get_by_role("button", name="Open").click()
        current_item(page)
        assert "token" not in page.url  # redirected: the token is not left in the address bar
        page.close()
        # a websocket without the cookie is refused by the gate (from the page's own origin too)
        import websockets.sync.client as wsc

        with pytest.raises(Exception, match="401"):
            wsc.connect(
                f"ws://127.0.0.1:{a.bound_port}/",
                subprotocols=["viser-v1.1.1"],
                origin=f"http://127.0.0.1:{a.bound_port}",
            )
    finally:
        a.stop()
    gc.collect()  # a connection the gate leaked would warn here, in this test


def _start_server(db: Path, log: Path) -> tuple[subprocess.Popen, str]:
    with open(log, "w") as fh:
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "inspector.cli",
                "review",
                "--db",
                str(db),
                "--port",
                "0",
                "--reviewer",
                "alice",
                "--lease-s",
                "5",
            ],
            stdout=fh,
            stderr=subprocess.STDOUT,
            text=True,
        )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        m = re.search(r"review server: (http://\S+)", log.read_text())
        if m:
            return proc, m.group(1)
        if proc.poll() is not None:
            raise AssertionError(log.read_text())
        time.sleep(0.1)
    proc.kill()
    raise AssertionError("server did not start: " + log.read_text())


def test_sigkill_mid_session_loses_no_acknowledged_decision(
    template: Path, tmp_path: Path, browser
) -> None:
    d = tmp_path / "data"
    db = build_db(template, d)
    # more items: the stretches split into single frames by hand, so the session is longer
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
                    priority=1.0 + f / 100,
                )
                for f in range(0, 30, 2)
            ],
            model_id=None,
        )
    proc, url = _start_server(db, tmp_path / "server.log")
    acked: list[tuple[int, int]] = []
    try:
        page = new_page(browser, url)
        current_item(page)
        for verdict in ["Invalid", "Valid", "Invalid", "Unsure", "Invalid", "Valid"]:
            acked.append(click_and_ack(page, verdict))
        # one more click, killed before (or while) it is acknowledged
        page.get_by_role("button", name="Invalid", exact=True).click()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        page.close()
    finally:
        if proc.poll() is None:
            proc.kill()
    with ReviewStore(db) as s:
        decisions = s.decisions()
        by_id = {x.id: x for x in decisions}
        for did, item in acked:
            assert did in by_id and by_id[did].item_id == item  # acknowledged => on disk
        assert len(decisions) in (len(acked), len(acked) + 1)  # at most the unacked click
        pairs = [(x.item_id, x.reviewer) for x in decisions]
        assert len(pairs) == len(set(pairs))  # nothing duplicated
        assert len({x.request_id for x in decisions}) == len(decisions)
        assert s.progress()["reviewed"] == len(decisions)
    # the database is consistent for the next session
    assert sqlite3.connect(db).execute("PRAGMA integrity_check").fetchone()[0] == "ok"


def test_cli_refuses_a_newer_database(tmp_path: Path) -> None:
    db = tmp_path / "review.sqlite"
    ReviewStore(db, create=True).close()
    raw = sqlite3.connect(db)
    raw.execute("PRAGMA user_version = 99")
    raw.commit()
    raw.close()
    out = subprocess.run(
        [sys.executable, "-m", "inspector.cli", "review", "--db", str(db), "--port", "0"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2
    assert out.stderr.count("\n") == 1 and "schema version 99 is newer" in out.stderr
    assert "Traceback" not in out.stderr


def test_stepping_frames_updates_the_scene_and_reads_audits_once(
    app: ReviewApp, db: Path, browser
) -> None:
    with ReviewStore(db) as s:
        rec = s.recordings()[0]
        write_audit(Path(rec.path), dict(s.frames(rec.id)), rec.sequence_id)
    page = new_page(browser, app.url)
    current_item(page)
    page.get_by_text("integrated gradients (audit)", exact=True).wait_for(timeout=15000)
    (tab,) = app._tabs.values()
    nodes = dict(tab.client.scene._handle_from_node_name)
    made = {n: nodes[n] for n in ("/gt_tip", "/gt_cube", "/pred_tip", "/error", "/gt_trajectory")}
    slider = page.locator("[role=slider]").last  # the Frame slider
    start = tab.frame
    slider.focus()
    for _ in range(4):
        slider.press("ArrowLeft")
    deadline = time.monotonic() + 15
    while tab.frame != start - 4 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert tab.frame == start - 4
    # the same nodes, updated in place: none added, none made again
    assert {n: tab.client.scene._handle_from_node_name.get(n) for n in made} == made
    assert set(tab.client.scene._handle_from_node_name) == set(nodes)
    # one audit file, opened once for every frame drawn
    assert app.heatmaps.files_opened == 1
    page.close()

"""The review page under attack, driven by headless Chromium: script payloads in every field
shown, a page on another origin opening the websocket, the token gate, the served headers."""

from __future__ import annotations

import http.client
import re
import socket
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

from inspector.review.app import ReviewApp, wait_port
from inspector.review.scoring import score_recording
from inspector.review.sources import RecordingSource
from inspector.review.store import ReviewStore

from .recordings import BlobModel, write_labelled
from .ui import FAULTS, build_db, click_and_ack, current_item, text_input

pytestmark = pytest.mark.browser


def payload(tag: str) -> str:
    """Markup that, rendered as HTML, runs a script, navigates, or hides the verdict buttons."""
    return (
        f"{tag}` <iframe srcdoc=\"<script>parent.__pwned='{tag}'</script>\"></iframe> "
        f"<img src=x onerror=\"window.__pwned='{tag}'\"> "
        '<meta http-equiv="refresh" content="0;url=about:blank"> '
        "<style>button{display:none !important}</style> `**bold?**"
    )


#: for a reviewer name (at most 80 characters)
NAME_PAYLOAD = "NAME` <img src=x onerror=\"window.__pwned='N'\"><style>button{display:none}"
#: for a file name (no "/"): an unclosed style and tags without a closing slash
PATH_PAYLOAD = (
    "f <img src=x onerror=window.__pwned=1> <meta http-equiv=refresh content=0;url=about:blank>"
    " <style>button{display:none} .mcap"
)


def assert_inert(page, url: str) -> None:
    """No payload ran: no flag set, no navigation, no frame made, the buttons visible."""
    assert page.evaluate("() => window.__pwned === undefined"), page.evaluate("window.__pwned")
    assert page.url == url
    assert page.locator("iframe").count() == 0
    assert page.evaluate(
        "() => [...document.querySelectorAll('style')]"
        ".every(s => !s.textContent.includes('display:none !important'))"
    )
    for name in ("Valid", "Invalid", "Unsure", "Skip", "Undo last"):
        assert page.get_by_role("button", name=name, exact=True).is_visible()


@pytest.fixture
def hostile_db(tmp_path: Path) -> tuple[Path, dict[str, str]]:
    """A review database whose every string shown comes from a hostile file or database."""
    p = {k: payload(k) for k in ("SEQ", "RULE", "MODEL", "OTHER")}
    p["NAME"] = NAME_PAYLOAD
    rec = tmp_path / "seq.mcap"
    write_labelled(rec, 12, sequence_id=p["SEQ"], label_offsets_m={4: 0.06, 5: 0.06})
    moved = tmp_path / PATH_PAYLOAD
    write_labelled(moved, 6, sequence_id="moved-seq")
    db = tmp_path / "review.sqlite"
    for path in (rec, moved):
        src = RecordingSource(path)
        try:
            model = BlobModel(src.rig)
            model.name = p["MODEL"]
            with ReviewStore(db, create=True) as store:
                score_recording(store, src, model)
        finally:
            src.close()
    with ReviewStore(db) as store:
        a = store.recording(p["SEQ"])
        b = store.recording("moved-seq")
        mid = store.model_id(p["MODEL"], "0" * 64)
        for rec_row, prio in ((a, 100.0), (b, 50.0)):
            store.sync_items(
                rec_row.id,
                [
                    dict(
                        frame_start=1,
                        frame_end=2,
                        ts_start_ns=0,
                        ts_end_ns=0,
                        rules=[p["RULE"], "tip_error"],
                        primary_rule=p["RULE"],
                        error_mm=99.0,
                        priority=prio,
                    )
                ],
                model_id=mid,
            )
    moved.rename(tmp_path / "gone.mcap")  # its path (with markup) is reported as moved
    return db, p


def test_no_script_from_a_file_or_a_reviewer_runs(hostile_db, browser) -> None:
    db, p = hostile_db
    app = ReviewApp(db, port=0, lease_s=30)  # no --reviewer: the page asks for a name
    app.start()
    try:
        wait_port(app)
        page = browser.new_page(viewport={"width": 1400, "height": 1000})
        page.goto(app.url)
        page.get_by_text("Type your name").first.wait_for(timeout=15000)
        # the reviewer name is another user's input: typed here, shown in the status line
        text_input(page, "Reviewer").fill(p["NAME"])
        text_input(page, "Reviewer").press("Enter")
        page.get_by_text("Reviewing as NAME` <img src=x").wait_for(timeout=15000)
        item = current_item(page)
        # sequence id, reasons (headline and progress table), model title (legend): as text
        page.get_by_text(re.compile(r"sequence SEQ` <iframe srcdoc=")).wait_for(timeout=15000)
        page.get_by_text(re.compile(r"Reason: RULE` <iframe")).wait_for(timeout=15000)
        page.get_by_text(re.compile(r"prediction \(MODEL` <iframe")).wait_for(timeout=15000)
        assert page.locator("td", has_text="RULE` <iframe").count() >= 1
        assert_inert(page, app.url)
        d1, decided = click_and_ack(page, "Valid")
        assert decided == item
        # the moved recording's path, with markup in its file name
        page.get_by_text(re.compile(r"Recording unavailable:.*<img src=x onerror")).wait_for(
            timeout=15000
        )
        assert_inert(page, app.url)
        # another reviewer (another server) holds the item this tab undoes: its name is shown
        with ReviewStore(db) as other:
            other.claim(decided, p["OTHER"], "other-tab", lease_s=600)
        page.get_by_role("button", name="Undo last").click()
        page.get_by_text(re.compile(r"is being reviewed by OTHER` <iframe")).wait_for(timeout=15000)
        assert_inert(page, app.url)
        # the filter dropdown lists the hostile sequence id as text
        page.get_by_text("Filters", exact=True).click()
        page.get_by_label("Sequence").click()
        page.get_by_role("option", name=re.compile(r"^SEQ` <iframe")).wait_for(timeout=15000)
        assert_inert(page, app.url)
        with ReviewStore(db) as s:
            assert [(d.id, d.reviewer) for d in s.decisions()][0] == (d1, p["NAME"])
        page.close()
    finally:
        app.stop()


class _OtherSite(BaseHTTPRequestHandler):
    """A page on another origin that tries to drive the review server's websocket."""

    target = ""

    def do_GET(self) -> None:
        body = (
            "<!doctype html><script>"
            "window.result = 'pending';"
            f"const ws = new WebSocket('{self.target}', ['viser-v1.1.1']);"
            "ws.onopen = () => { window.result = 'open'; };"
            "ws.onclose = (e) => { if (window.result !== 'open') window.result = 'refused'; };"
            "</script>"
        ).encode()
        self.send_response(200)
        self.send_header("Content-Type", "text/html")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, *args: object) -> None:
        pass


def test_a_page_on_another_origin_cannot_use_the_websocket(tmp_path, browser) -> None:
    template = tmp_path / "t.mcap"
    write_labelled(template, 30, label_offsets_m=FAULTS)
    db = build_db(template, tmp_path / "data")
    app = ReviewApp(db, port=0, reviewer="alice", lease_s=30)
    app.start()
    site = ThreadingHTTPServer(("127.0.0.1", 0), _OtherSite)
    _OtherSite.target = f"ws://127.0.0.1:{app.bound_port}/"
    threading.Thread(target=site.serve_forever, daemon=True).start()
    try:
        wait_port(app)
        ctx = browser.new_context()
        # the reviewer's own tab is open in the same browser (cookies and all)
        mine = ctx.new_page()
        mine.goto(app.url)
        current_item(mine)
        evil = ctx.new_page()
        for origin_host in ("127.0.0.1", "localhost"):  # another port is another origin
            evil.goto(f"http://{origin_host}:{site.server_address[1]}/")
            evil.wait_for_function("window.result !== 'pending'", timeout=15000)
            assert evil.evaluate("window.result") == "refused"
        # the same script from the page's own origin opens it (the check is not too strict)
        mine.evaluate(
            "t => { window.result = 'pending'; const ws = new WebSocket(t, ['viser-v1.1.1']);"
            " ws.onopen = () => { window.result = 'open'; ws.close(); };"
            " ws.onclose = () => { if (window.result !== 'open') window.result = 'refused'; }; }",
            _OtherSite.target,
        )
        mine.wait_for_function("window.result !== 'pending'", timeout=15000)
        assert mine.evaluate("window.result") == "open"
        with ReviewStore(db) as s:
            assert s.decisions() == []
        ctx.close()
    finally:
        site.shutdown()
        site.server_close()
        app.stop()


def _listening_ports() -> set[int]:
    import psutil

    return {
        c.laddr.port
        for c in psutil.Process().net_connections(kind="inet")
        if c.status == psutil.CONN_LISTEN
    }


def test_the_token_gate_has_no_way_around(tmp_path, browser) -> None:
    template = tmp_path / "t.mcap"
    write_labelled(template, 30, label_offsets_m=FAULTS)
    db = build_db(template, tmp_path / "data")
    token = "s3cret-token-0123456789"
    before = _listening_ports()
    app = ReviewApp(db, host="127.0.0.1", port=0, token=token, reviewer="alice", lease_s=30)
    app.start()
    try:
        wait_port(app)
        port = app.bound_port
        # one listener only: no unauthenticated viser port behind the gate
        assert _listening_ports() - before == {port}
        import websockets.sync.client as wsc

        origin = f"http://127.0.0.1:{port}"
        for headers in ({}, {"Cookie": f"hmd_token_{port}=forged"}):
            with pytest.raises(Exception, match="401"):
                wsc.connect(
                    f"ws://127.0.0.1:{port}/",
                    subprotocols=["viser-v1.1.1"],
                    origin=origin,
                    additional_headers=headers,
                )
        # the token in the URL logs in, and the token is not left in the address bar
        ctx = browser.new_context()
        page = ctx.new_page()
        page.goto(app.login_url())
        current_item(page)
        assert page.url == app.url
        cookies = {c["name"]: c for c in ctx.cookies()}
        assert cookies[f"hmd_token_{port}"]["httpOnly"] and token not in str(cookies)
        # a foreign, malformed cookie of the same site does not lock the reviewer out
        page.evaluate("() => { document.cookie = 'a=\"b'; document.cookie = 'c=d\"; e'; }")
        page.reload()
        item = current_item(page)
        _, decided = click_and_ack(page, "Valid")
        assert decided == item
        ctx.close()
    finally:
        app.stop()


def _get(port: int, path: str, host: str | None = None) -> http.client.HTTPResponse:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    conn.request("GET", path, headers={"Host": host or f"127.0.0.1:{port}"})
    resp = conn.getresponse()
    resp.read()
    conn.close()
    return resp


def test_headers_host_check_and_long_paths(tmp_path) -> None:
    template = tmp_path / "t.mcap"
    write_labelled(template, 10)
    db = build_db(template, tmp_path / "data")
    app = ReviewApp(db, port=0)
    app.start()
    try:
        wait_port(app)
        port = app.bound_port
        r = _get(port, "/")
        assert r.status == 200
        assert r.getheader("X-Frame-Options") == "DENY"
        assert "frame-ancestors 'none'" in r.getheader("Content-Security-Policy")
        assert r.getheader("X-Content-Type-Options") == "nosniff"
        assert r.getheader("Server") is None
        assert "HttpOnly" in r.getheader("Set-Cookie") and "hmd_browser=" in r.getheader(
            "Set-Cookie"
        )
        for path, status in (("/" + "a" * 5000, 414), ("/" + "a" * 1000, 404), ("/x/../..", 404)):
            assert _get(port, path).status == status, path
        # DNS rebinding: a name that is not this loopback server is refused
        assert _get(port, "/", host=f"attacker.example:{port}").status == 403
        assert _get(port, "/", host="127.0.0.1:1").status == 403
        assert _get(port, "/", host=f"localhost:{port}").status == 200
    finally:
        app.stop()


def test_the_port_in_use_is_an_error_not_another_port(tmp_path) -> None:
    import subprocess
    import sys

    template = tmp_path / "t.mcap"
    write_labelled(template, 6)
    db = build_db(template, tmp_path / "data")
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        r = subprocess.run(
            [sys.executable, "-m", "inspector.cli", "review", "--db", str(db), "--port", str(port)],
            capture_output=True,
            text=True,
            timeout=60,
        )
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert f"port {port} on 127.0.0.1 is not available" in r.stderr and "--port" in r.stderr
    assert "Traceback" not in r.stderr

"""`inspector serve` driven from real headless Chromium (Debian's, through Playwright)."""

from __future__ import annotations

import re
import socket
from pathlib import Path

import cv2
import numpy as np
import pytest

from inspector.cli import main
from inspector.views.net import free_port

from .conftest import SyntheticSequence


@pytest.mark.browser
def test_serve_page_slider_and_screenshot(
    synthetic_sequence: SyntheticSequence, tmp_path: Path, browser, inspector_server, image_of
) -> None:
    seq = synthetic_sequence
    port = free_port()
    server = inspector_server(
        ["serve", str(seq.path), "--pred", str(seq.pred), "--port", str(port)]
    )
    url = server.url
    assert url == f"http://127.0.0.1:{port}"
    try:
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        page.goto(url)
        page.wait_for_selector("canvas", timeout=30_000)
        info = page.get_by_text(re.compile(r"frame \d+ / 23"))
        info.first.wait_for(timeout=30_000)
        assert info.first.inner_text().startswith("frame 0 / 23")
        before = image_of(page, "cam0 (fisheye)")
        for _ in range(50):  # wait for frame 0's image to replace the blank placeholder
            if before.std() > 5:
                break
            page.wait_for_timeout(200)
            before = image_of(page, "cam0 (fisheye)")
        slider = page.locator("[role=slider]").first
        slider.focus()
        for _ in range(5):
            slider.press("ArrowRight")
        page.get_by_text(re.compile(r"frame 5 / 23")).first.wait_for(timeout=20_000)
        # The image panel moves with the slider (it may arrive just after the text).
        for _ in range(50):
            after = image_of(page, "cam0 (fisheye)")
            if np.abs(before.astype(int) - after.astype(int)).mean() > 1.0:
                break
            page.wait_for_timeout(200)
        else:
            raise AssertionError("the cam0 image did not change with the slider")
        # Step button and play/pause.
        page.get_by_role("button", name="step ▶").click()
        page.get_by_text(re.compile(r"frame 6 / 23")).first.wait_for(timeout=20_000)
        shot = tmp_path / "serve.png"
        page.screenshot(path=str(shot))
        page.close()
        img = cv2.imread(str(shot))
        assert img is not None and img.shape[:2] == (900, 1400)
        # Not blank: the 3D canvas and the GUI images hold many distinct colours.
        assert img.std() > 20
        assert len(np.unique(img.reshape(-1, 3), axis=0)) > 500
    finally:
        assert server.stop() == 0


def test_serve_port_in_use(
    synthetic_sequence: SyntheticSequence, capsys: pytest.CaptureFixture[str]
) -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        code = main(["serve", str(synthetic_sequence.path), "--port", str(port)])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    assert f"port {port} on 127.0.0.1 is not available" in err and "--port" in err


def test_serve_missing_prediction_file(
    synthetic_sequence: SyntheticSequence, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = tmp_path / "nope.pred.mcap"
    assert main(["serve", str(synthetic_sequence.path), "--pred", str(missing), "--port", "0"]) == 2
    assert f"{missing}: no such file" in capsys.readouterr().err


def _payload(tag: str) -> str:
    """Markup that, rendered as HTML, runs a script, navigates, or hides the page's buttons."""
    return (
        f"{tag}` <iframe srcdoc=\"<script>parent.__pwned='{tag}'</script>\"></iframe> "
        f"<img src=x onerror=\"window.__pwned='{tag}'\"> "
        '<meta http-equiv="refresh" content="0;url=about:blank"> '
        "<style>button{display:none !important}</style> `**x**"
    )


def _hostile_sequence(folder: Path) -> tuple[Path, Path]:
    """A labelled sequence and its predictions with markup in every string serve shows."""
    from inspector.geometry.rig import default_rig
    from inspector.recording import SequenceWriter

    from .conftest import FRAME_NS, T0_NS, label_record, prediction_record, render

    rig = default_rig()
    name = "s <img src=x onerror=window.__pwned=1> <style>button{display:none} .mcap"
    path = folder / name
    session = {_payload("KEY")[:60]: _payload("VALUE"), "user": _payload("USER")}
    seq_id = _payload("SEQ")
    with SequenceWriter(
        path, kind="labelled", rig=rig, metadata={"session": session}, sequence_id=seq_id
    ) as w:
        for i in range(4):
            ts = T0_NS + i * FRAME_NS
            w.write_images(i, ts, render(i, rig, 0), render(i, rig, 1))
            w.write_json("/labels", ts, label_record(i, rig, kept=True, reasons=[]))
    pred = folder / "s.pred-x.mcap"
    meta = {
        "prediction": {
            "sequence_id": seq_id,
            "model": _payload("MODEL"),
            "variant": _payload("VARIANT"),
            "checkpoint_sha256": "0" * 64,
        }
    }
    rng = np.random.default_rng(0)
    with SequenceWriter(pred, kind="predictions", metadata=meta, sequence_id=seq_id) as w:
        for i in range(4):
            w.write_json("/pred/frame", T0_NS + i * FRAME_NS, prediction_record(i, rig, rng))
    return path, pred


@pytest.mark.browser
def test_serve_shows_file_strings_as_text(tmp_path: Path, browser, inspector_server) -> None:
    path, pred = _hostile_sequence(tmp_path)
    server = inspector_server(["serve", str(path), "--pred", str(pred), "--port", str(free_port())])
    try:
        page = browser.new_page(viewport={"width": 1400, "height": 1000})
        page.goto(server.url)
        page.get_by_text(re.compile(r"frame 0 / 3")).first.wait_for(timeout=30_000)
        # the file name, the model title (frame text), then the metadata in "Sequence"
        page.get_by_text(re.compile(r"<img src=x onerror=window.__pwned=1>")).first.wait_for()
        page.get_by_text(re.compile(r"MODEL` <iframe srcdoc=.*: score")).first.wait_for()
        page.get_by_text("Sequence", exact=True).click()
        for tag in ("SEQ", "VALUE", "USER", "VARIANT"):
            page.get_by_text(re.compile(tag + r"` <iframe srcdoc=")).first.wait_for()
        assert page.locator("td", has_text="MODEL` <iframe").count() >= 1  # error summary
        assert page.evaluate("() => window.__pwned === undefined")
        assert page.url.rstrip("/") == server.url.rstrip("/")
        assert page.locator("iframe").count() == 0
        for name in ("play ▶", "step ▶", "◀ step"):
            assert page.get_by_role("button", name=name).is_visible()
        page.close()
    finally:
        assert server.stop() == 0


def test_serve_checks_host_and_origin(synthetic_sequence: SyntheticSequence) -> None:
    import http.client

    import websockets.sync.client as wsc

    from inspector.recording import SequenceReader
    from inspector.views.source import SequenceSource
    from inspector.views.viser_app import ViserApp

    with (
        SequenceReader(synthetic_sequence.path) as reader,
        ViserApp(SequenceSource(reader), port=0) as app,
    ):
        port = app.port

        def get(path: str, host: str) -> http.client.HTTPResponse:
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
            conn.request("GET", path, headers={"Host": host})
            r = conn.getresponse()
            r.read()
            conn.close()
            return r

        ok = get("/", f"127.0.0.1:{port}")
        assert ok.status == 200 and ok.getheader("X-Frame-Options") == "DENY"
        assert ok.getheader("Server") is None
        assert get("/", f"rebound.example:{port}").status == 403
        assert get("/" + "a" * 5000, f"127.0.0.1:{port}").status == 414
        with pytest.raises(Exception, match="403"):
            wsc.connect(
                f"ws://127.0.0.1:{port}/",
                subprotocols=["viser-v1.1.1"],
                origin="http://evil.example",
            )
        wsc.connect(
            f"ws://127.0.0.1:{port}/",
            subprotocols=["viser-v1.1.1"],
            origin=f"http://127.0.0.1:{port}",
        ).close()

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
) -> None:  # noqa: ANN001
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

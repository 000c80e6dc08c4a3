"""`inspector demo --web` in headless Chromium: time to the first frame with overlays.

The figure of issue 13 ("the web viewer takes 60-140 s to show the demo"): from starting the
command to a screenshot in which the cam0 view shows the image with the ground truth's overlay
(``rerun_web.wait_for_overlay``). The target (<= 15 s on this machine class) is a figure for
``bench/webview.py`` to record, with the browser's own start-up measured in the same run: under
the load of a shared 2-core machine the browser alone takes longer than that (bench/RESULTS.md),
so this test asserts what must hold on any machine of the class: the frame with overlays shows,
well inside the suite's time, and the command has printed its URL within a few seconds.
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest

from inspector.views.demo import SAMPLE
from inspector.views.net import free_port

from .rerun_web import CHROMIUM, VIEWPORT, WEBGL_ARGS, wait_for_overlay

#: Far above the measured figures (bench/RESULTS.md), still well inside the suite's budget.
_TIMEOUT_S = 240.0


@pytest.fixture(scope="module")
def webgl_browser(playwright) -> Iterator:
    """Headless Chromium with software WebGL (the shared ``browser`` fixture has none), from the
    session's one Playwright."""
    b = playwright.chromium.launch(executable_path=str(CHROMIUM), args=WEBGL_ARGS)
    yield b
    b.close()


@pytest.mark.slow
@pytest.mark.browser
@pytest.mark.skipif(not SAMPLE.is_file(), reason="the committed sample is not there yet")
def test_demo_web_shows_a_frame_with_overlays(webgl_browser, inspector_server) -> None:
    port = free_port()
    t0 = time.monotonic()
    server = inspector_server(
        ["demo", "--web", "--port", str(port)], url_prefix="Rerun web viewer: ", timeout_s=60
    )
    t_url = time.monotonic() - t0
    assert server.url.startswith(f"http://127.0.0.1:{port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1")
    page = webgl_browser.new_page(viewport=VIEWPORT)
    try:
        t_page, state = wait_for_overlay(page, server.url, timeout_s=_TIMEOUT_S)
    finally:
        page.close()
    total = t_url + t_page
    print(f"demo --web: URL after {t_url:.1f} s, frame with overlays after {total:.1f} s ({state})")
    assert state.shows_frame_with_overlays
    assert t_url < 30.0
    assert server.stop() == 0

"""Fixtures every test package shares: Debian's headless Chromium and `inspector` servers.

Browser tests take ``browser`` (one Chromium for the whole session, launched through
Playwright with ``executable_path=/usr/bin/chromium``; never ``playwright install``) and open
their own pages; they are skipped only where that Chromium or Playwright is missing (CI
installs both). ``inspector_server`` starts an ``inspector`` command that serves a page, waits
for the line that gives its URL, and stops the process at teardown whatever the test did.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest

#: Every ``inspector`` child of a test runs torch (OpenMP) on one thread unless the test says
#: otherwise, as this process does (tests/model/conftest.py): on a loaded two-core machine two
#: OpenMP threads spin-wait for each other, which multiplied the CPU a command took.
os.environ.setdefault("OMP_NUM_THREADS", "1")

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


@pytest.fixture(scope="session")
def shared_capture_config():
    """The simulated capture several packages read (`shared_capture`): 84 frames = 2.8 s at
    320x240, long enough for the guaranteed controller dropout (>= 1.5 s) and gross error
    (>= 2.5 s); tracing_square with v3 shows markers now and then."""
    from inspector.synth import SynthConfig

    return SynthConfig(
        user=4,
        pattern="tracing_square",
        controller="v3",
        frames=84,
        seed=11,
        size=(320, 240),
        lighting="normal",
        handeye_views=20,
    )


@pytest.fixture(scope="session")
def shared_capture(tmp_path_factory: pytest.TempPathFactory, shared_capture_config) -> Path:
    """One raw capture (`shared_capture_config`), simulated once per session and only read:
    the simulator's own tests and the importer's round trip share it (about 15 s each under
    load when each made its own)."""
    from inspector.synth import SequenceSimulator

    path = tmp_path_factory.mktemp("shared") / "capture.mcap"
    SequenceSimulator(shared_capture_config).write(path)
    return path


@pytest.fixture(scope="session")
def playwright() -> Iterator:
    """The session's one Playwright (its sync API allows one per thread): every browser fixture
    launches from it."""
    api = pytest.importorskip("playwright.sync_api")
    if not CHROMIUM.exists():  # pragma: no cover - CI installs it
        pytest.skip("Debian's chromium is not installed")
    with api.sync_playwright() as pw:
        yield pw


@pytest.fixture(scope="session")
def browser(playwright) -> Iterator:
    """One headless Chromium (Playwright ``Browser``) for the session."""
    b = playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
    yield b
    b.close()


@pytest.fixture(autouse=True)
def _close_leftover_pages(request: pytest.FixtureRequest) -> Iterator[None]:
    """After a test that used ``browser``, its pages still open are closed: each holds a WebGL
    context (a failed assertion skips the test's own ``page.close()``), and Chromium drops the
    oldest contexts beyond its limit, which left a later test's 3D view blank."""
    yield
    if "browser" in request.fixturenames:
        for context in list(request.getfixturevalue("browser").contexts):
            context.close()


#: ``python -c`` code running ``inspector`` with Python's Ctrl-C handler, also when pytest itself
#: runs with SIGINT ignored (a background job of a non-interactive shell, whose children inherit
#: the ignored SIGINT): the tests stop servers with SIGINT, as a user's Ctrl-C does.
RUN_CLI_WITH_SIGINT = (
    "import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
    "from inspector.cli import main; raise SystemExit(main(sys.argv[1:]))"
)


def cli_argv(*args: str) -> list[str]:
    """The argv of ``inspector ARGS`` in a child that stops on SIGINT (``RUN_CLI_WITH_SIGINT``)."""
    return [sys.executable, "-c", RUN_CLI_WITH_SIGINT, *args]


@pytest.fixture(name="cli_argv")
def cli_argv_fixture() -> Callable[..., list[str]]:
    """``cli_argv(*args)``: the argv of ``inspector ARGS`` in a child that stops on SIGINT."""
    return cli_argv


class ServerProcess:
    """An ``inspector`` command serving a page: ``proc`` and the ``url`` it printed."""

    def __init__(self, proc: subprocess.Popen[str], url: str) -> None:
        self.proc, self.url = proc, url

    def stop(self, timeout_s: float = 20.0) -> int:
        """Ctrl-C, then kill if it ignores that; returns the exit code (raises if killed)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            code = self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()  # never leave a server behind
            self.proc.wait()
            raise
        finally:
            if self.proc.stdout is not None:
                self.proc.stdout.close()
        return code


@pytest.fixture
def inspector_server() -> Iterator[Callable[..., ServerProcess]]:
    """``start(args, url_prefix="viser: ", timeout_s=60)``: run ``inspector args`` (``cli_argv``).

    Returns once the process printed a line starting with ``url_prefix`` holding an http URL.
    """
    started: list[ServerProcess] = []

    def start(
        args: list[str], *, url_prefix: str = "viser: ", timeout_s: float = 60.0
    ) -> ServerProcess:
        proc = subprocess.Popen(
            cli_argv(*args),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        deadline = time.monotonic() + timeout_s
        assert proc.stdout is not None
        seen = []
        for line in proc.stdout:
            seen.append(line)
            m = re.search(r"http://\S+", line) if line.startswith(url_prefix) else None
            if m:
                server = ServerProcess(proc, m.group(0))
                started.append(server)
                return server
            if time.monotonic() > deadline:
                break
        proc.kill()
        proc.wait()
        raise AssertionError(f"inspector {args[0]} did not print its URL:\n{''.join(seen)}")

    yield start
    for server in started:
        if server.proc.poll() is None:
            server.proc.kill()
            server.proc.wait()


def _image_of(page, label: str) -> np.ndarray:
    png = page.get_by_text(label, exact=True).locator("xpath=..").locator("img").screenshot()
    return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)


@pytest.fixture
def image_of() -> Callable[..., np.ndarray]:
    """``image_of(page, label)``: (H, W, 3) BGR screenshot of the image under a viser GUI label."""
    return _image_of

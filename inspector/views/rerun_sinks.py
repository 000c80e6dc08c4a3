"""Where a Rerun recording goes: an .rrd file, the web viewer on loopback, or the native viewer.

The SDK's own ``serve_web_viewer`` binds every interface (0.0.0.0); we run the ``rerun`` CLI of
the same wheel instead (``--serve-web --bind HOST``), which binds the web viewer and its gRPC
proxy to ``HOST`` only (127.0.0.1 unless the user asks otherwise), and connect the recording
stream to that proxy.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

import rerun as rr
import rerun.blueprint as rrb

from inspector.errors import InputError

from .net import check_port_free, free_port, has_display

__all__ = [
    "LaunchingWebViewer",
    "WebViewer",
    "check_port_free",
    "connect",
    "has_display",
    "launch_web_viewer",
    "start_web_viewer",
]

log = logging.getLogger(__name__)


def _rerun_cli() -> list[str]:
    """The viewer binary itself (not the Python wrapper, which would outlive a terminate)."""
    try:
        import rerun_cli

        exe = Path(rerun_cli.__file__).with_name("rerun")
        if exe.is_file():
            return [str(exe)]
    except ImportError:  # pragma: no cover - rerun-sdk always ships rerun_cli
        pass
    found = shutil.which("rerun")
    if found:
        return [found]
    return [sys.executable, "-m", "rerun"]


@dataclass
class WebViewer:
    """A running web viewer (a ``rerun --serve-web`` process) and its URLs.

    Attributes:
        url: the page to open in a browser (connects to the gRPC proxy).
        grpc_url: the ``rerun+http://.../proxy`` URL the recording streams to.
        process: the server process (stop it with ``close``).
    """

    url: str
    grpc_url: str
    process: subprocess.Popen[bytes]

    def close(self) -> None:
        """Stops the server and every process it started (its own process group)."""
        if self.process.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.process.pid, signal.SIGTERM)
            try:
                self.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.process.pid, signal.SIGKILL)
                self.process.wait(timeout=5)
        if self.process.stderr is not None:
            self.process.stderr.close()

    def __enter__(self) -> WebViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _wait_listening(host: str, port: int, proc: subprocess.Popen[bytes], timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
            raise InputError(f"the Rerun web viewer failed to start: {err.strip()[-300:]}")
        with contextlib.suppress(OSError), socket.create_connection((host, port), timeout=0.2):
            return
        time.sleep(0.1)
    raise InputError(f"the Rerun web viewer did not start listening on {host}:{port}")


@dataclass
class LaunchingWebViewer:
    """A ``rerun --serve-web`` process that has been started but may not listen yet.

    ``wait_ready`` waits for both ports and returns the `WebViewer`; ``close`` (or leaving the
    ``with`` block) stops the process whether or not it came up.
    """

    host: str
    web_port: int
    grpc_port: int
    process: subprocess.Popen[bytes]

    def wait_ready(self, timeout_s: float = 20.0) -> WebViewer:
        """Waits until the server listens on both ports.

        Raises:
            InputError: the server exited or did not listen within ``timeout_s``.
        """
        viewer = WebViewer(url="", grpc_url="", process=self.process)
        try:
            _wait_listening(self.host, self.grpc_port, self.process, timeout_s)
            _wait_listening(self.host, self.web_port, self.process, timeout_s)
        except BaseException:
            viewer.close()
            raise
        shown = "127.0.0.1" if self.host in ("0.0.0.0", "::") else self.host
        grpc_url = f"rerun+http://{shown}:{self.grpc_port}/proxy"
        # hide_welcome_screen: data is on its way, so the viewer skips its welcome page (which
        # also fetches the examples' list from the internet) and opens on the recording.
        viewer.url = (
            f"http://{shown}:{self.web_port}/?url={quote(grpc_url, safe='')}&hide_welcome_screen"
        )
        viewer.grpc_url = grpc_url
        return viewer

    def close(self) -> None:
        WebViewer(url="", grpc_url="", process=self.process).close()

    def __enter__(self) -> LaunchingWebViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def launch_web_viewer(
    *,
    host: str = "127.0.0.1",
    web_port: int = 9090,
    grpc_port: int = 0,
    memory_limit: str = "2GiB",
) -> LaunchingWebViewer:
    """Starts the Rerun web viewer bound to ``host`` without waiting for it to listen.

    The viewer binary takes a second or more to come up: start it, do other work (open and
    check the inputs), then `LaunchingWebViewer.wait_ready`. Arguments as `start_web_viewer`.

    Raises:
        InputError: a port is in use.
    """
    check_port_free(host, web_port, what="--port")
    web_port = web_port or free_port(host)
    grpc_port = grpc_port or free_port(host)
    check_port_free(host, grpc_port, what="--grpc-port")
    cmd = [
        *_rerun_cli(),
        "--serve-web",
        "--bind",
        host,
        "--port",
        str(grpc_port),
        "--web-viewer-port",
        str(web_port),
        "--server-memory-limit",
        memory_limit,
    ]
    log.debug("starting %s", " ".join(cmd))
    # Its own session: Ctrl-C in the terminal reaches us, and close() stops the whole group.
    # Every way out of our process stops it too: leaving the `with` block (an exception,
    # Ctrl-C) closes it, and the kernel ends it when we end in any other way (SIGTERM's
    # default action, SIGKILL, a crash, a signal between this line and the caller's `with`).
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
        preexec_fn=_ends_with_this_process(),
    )
    return LaunchingWebViewer(host, web_port, grpc_port, proc)


_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _ends_with_this_process() -> Callable[[], None] | None:
    """A ``preexec_fn`` that asks Linux to send the child SIGTERM when this process ends.

    Linux ties the request to the thread that starts the child, so it is made only from the
    main thread (the CLI's), whose end is the process's; elsewhere (and off Linux) None: the
    child then stops only through `WebViewer.close`.
    """
    if not sys.platform.startswith("linux"):
        return None
    if threading.current_thread() is not threading.main_thread():
        return None
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):  # pragma: no cover - glibc and musl both have it
        return None
    parent = os.getpid()

    def preexec() -> None:
        prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
        if os.getppid() != parent:  # we ended before the request was made
            os._exit(1)

    return preexec


def start_web_viewer(
    *,
    host: str = "127.0.0.1",
    web_port: int = 9090,
    grpc_port: int = 0,
    memory_limit: str = "2GiB",
) -> WebViewer:
    """Starts the Rerun web viewer bound to ``host`` and returns its URLs.

    Args:
        host: interface to bind (loopback unless explicitly widened).
        web_port: HTTP port of the viewer page (0 picks a free one).
        grpc_port: port of the gRPC proxy the SDK logs to (0 picks a free one).
        memory_limit: how much the proxy buffers for late-joining browsers.

    Raises:
        InputError: a port is in use, or the server does not start.
    """
    launching = launch_web_viewer(
        host=host, web_port=web_port, grpc_port=grpc_port, memory_limit=memory_limit
    )
    return launching.wait_ready()


def connect(rec: rr.RecordingStream, viewer: WebViewer, blueprint: rrb.Blueprint) -> None:
    """Streams ``rec`` to a running web viewer with ``blueprint`` as its default layout."""
    rec.connect_grpc(viewer.grpc_url, default_blueprint=blueprint)

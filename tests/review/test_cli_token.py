"""`inspector review` with a token: read from a file or the environment, never on the command
line, never printed except once to a terminal."""

from __future__ import annotations

import http.client
import os
import pty
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest

from inspector.cli import main
from inspector.review.store import ReviewStore

from .conftest import fill

TOKEN = "tok-5f1c9a0e8b7d4c2a9e6f"


@pytest.fixture
def db(tmp_path: Path) -> Path:
    p = tmp_path / "review.sqlite"
    with ReviewStore(p, create=True) as s:
        fill(s, tmp_path / "a.mcap", n_items=2)
    return p


def _main(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str]:
    code = main(list(args))
    return code, capsys.readouterr().err


def test_a_token_on_the_command_line_is_refused(db: Path, capsys) -> None:
    code, err = _main(capsys, "review", "--db", str(db), "--port", "0", "--token", TOKEN)
    assert code == 2 and err.count("\n") == 1, err
    assert "`ps`" in err and "--token-file" in err and "INSPECTOR_REVIEW_TOKEN" in err
    assert TOKEN not in err and "Traceback" not in err


def test_bad_token_files_are_one_line_errors(db: Path, tmp_path: Path, capsys) -> None:
    empty = tmp_path / "empty.token"
    empty.write_text("\n")
    two = tmp_path / "two.token"
    two.write_text("a\nb\n")
    for path, message in (
        (tmp_path / "missing.token", "no such token file"),
        (empty, "one non-empty line"),
        (two, "one non-empty line"),
    ):
        code, err = _main(
            capsys, "review", "--db", str(db), "--port", "0", "--token-file", str(path)
        )
        assert code == 2 and err.count("\n") == 1, err
        assert message in err and str(path) in err
    code, err = _main(capsys, "review", "--db", str(db), "--host", "0.0.0.0", "--port", "0")
    assert code == 2 and "needs a shared token" in err and "--token-file" in err


def _serve(argv: list[str], *, env: dict, tty: bool) -> tuple[subprocess.Popen, str, int | None]:
    """Start the server; returns (process, what it printed up to its URL line, pty fd)."""
    master = None
    if tty:
        master, slave = pty.openpty()
        proc = subprocess.Popen(
            argv,
            stdout=slave,
            stderr=subprocess.DEVNULL,
            env=env,
        )
        os.close(slave)
        read = lambda: os.read(master, 4096).decode(errors="replace")  # noqa: E731
    else:
        proc = subprocess.Popen(
            argv,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            env=env,
        )
        read = lambda: os.read(proc.stdout.fileno(), 4096).decode(errors="replace")  # noqa: E731
    out = ""
    deadline = time.monotonic() + 60
    while not re.search(r"review server: [^\n]*\n", out):  # the whole URL line
        if time.monotonic() > deadline or proc.poll() is not None:
            proc.kill()
            raise AssertionError(f"no URL printed: {out!r}")
        out += read()
    return proc, out, master


def _stop(proc: subprocess.Popen, master: int | None) -> None:
    proc.send_signal(signal.SIGINT)
    try:
        assert proc.wait(30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
        if master is not None:
            os.close(master)
        if proc.stdout is not None:
            proc.stdout.close()


def _login(url: str) -> int:
    m = re.match(r"http://([^:/]+):(\d+)(/.*)?$", url)
    assert m, url
    conn = http.client.HTTPConnection(m.group(1), int(m.group(2)), timeout=10)
    conn.request("GET", m.group(3) or "/")
    r = conn.getresponse()
    r.read()
    conn.close()
    return r.status


@pytest.mark.parametrize("source", ["file", "env"])
def test_the_token_is_never_printed_nor_visible_in_ps(
    db: Path, tmp_path: Path, source: str, cli_argv
) -> None:
    import psutil

    env = dict(os.environ)
    args = ["review", "--db", str(db), "--port", "0", "--reviewer", "alice"]
    if source == "file":
        f = tmp_path / "review.token"
        f.write_text(TOKEN + "\n")
        f.chmod(0o600)
        args += ["--token-file", str(f)]
    else:
        env["INSPECTOR_REVIEW_TOKEN"] = TOKEN
    proc, out, master = _serve(cli_argv(*args), env=env, tty=False)
    try:
        assert TOKEN not in out and "it is not printed" in out
        url = re.search(r"review server: (http://\S+)", out).group(1)
        assert "token" not in url
        assert TOKEN not in " ".join(psutil.Process(proc.pid).cmdline())
        assert _login(url) == 401
        assert _login(url + f"?token={TOKEN}") == 303
    finally:
        _stop(proc, master)


def test_the_url_with_the_token_is_printed_once_to_a_terminal(db: Path, cli_argv) -> None:
    env = dict(os.environ, INSPECTOR_REVIEW_TOKEN=TOKEN)
    argv = cli_argv("review", "--db", str(db), "--port", "0", "--reviewer", "alice")
    proc, out, master = _serve(argv, env=env, tty=True)
    try:
        assert out.count(TOKEN) == 1, out
        url = re.search(r"review server: (http://\S+)", out).group(1)
        assert url.endswith(f"?token={TOKEN}")
        assert _login(url) == 303
    finally:
        _stop(proc, master)

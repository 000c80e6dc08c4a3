"""Closing open writers on Ctrl-C, SIGTERM and interpreter exit.

The package keeps one piece of global state: the set of open `SequenceWriter`s (`register` /
`unregister`), closed at interpreter exit. A signal handler is process-wide, so library code
never installs one: the program does, around its work, with `closing_writers_on_signals()` (the
``inspector`` CLI's entry point does it for every command). Inside it, SIGINT and SIGTERM go
through `_handle`:

- If a writer is in the middle of a write (inside `busy()`), the signal is deferred until that
  write completes, so the MCAP writer's state is never torn.
- SIGINT is then passed to the previous handler (normally raising KeyboardInterrupt, after which
  the writer's ``with`` block or `atexit` closes the file).
- SIGTERM (and SIGINT when its previous handler was not a Python callable) first closes every
  open writer, then is passed to the previous handler; with the default disposition the signal is
  re-raised so the process still ends "killed by SIGTERM".

On the way out the previous handlers are restored. SIGKILL cannot be caught: the writer limits
the loss instead (metadata first, small chunks flushed often; `recover`).
"""

from __future__ import annotations

import atexit
import logging
import signal
import threading
import weakref
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any, Protocol

log = logging.getLogger(__name__)

_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class _Closable(Protocol):
    def close(self) -> None: ...


class _State:
    def __init__(self) -> None:
        self.writers: weakref.WeakSet[Any] = weakref.WeakSet()
        self.previous: dict[int, Any] = {}
        self.pending: list[int] = []
        self.busy = 0
        self.lock = threading.RLock()
        self.atexit_registered = False


_state = _State()


def register(writer: _Closable) -> None:
    """Adds an open writer (closed at interpreter exit, and on SIGTERM inside
    `closing_writers_on_signals`)."""
    with _state.lock:
        _state.writers.add(writer)
        if not _state.atexit_registered:
            atexit.register(close_all, reason="interpreter exit")
            _state.atexit_registered = True


def unregister(writer: _Closable) -> None:
    """Removes a closed writer."""
    with _state.lock:
        _state.writers.discard(writer)


@contextmanager
def closing_writers_on_signals() -> Iterator[None]:
    """Inside: SIGINT and SIGTERM close the open writers first (see the module docstring).

    For a program's entry point (the CLI's ``main``); library code never calls it. Outside the
    main thread, or nested, it does nothing. The previous handlers are restored on the way out.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    with _state.lock:
        installed: dict[int, Any] = {}
        if not _state.previous:
            for sig in _SIGNALS:
                try:
                    installed[sig] = signal.getsignal(sig)
                    signal.signal(sig, _handle)
                except (ValueError, OSError) as exc:  # not the main interpreter, or unsupported
                    log.debug("cannot install handler for %s: %s", sig, exc)
                    installed.pop(sig, None)
            _state.previous.update(installed)
    try:
        yield
    finally:
        with _state.lock:
            for sig, prev in installed.items():
                try:
                    if signal.getsignal(sig) is _handle:
                        signal.signal(sig, prev if prev is not None else signal.SIG_DFL)
                except (ValueError, OSError) as exc:
                    log.debug("cannot restore handler for %s: %s", sig, exc)
                _state.previous.pop(sig, None)


@contextmanager
def busy() -> Iterator[None]:
    """Marks a write in progress: signals arriving meanwhile are handled after it."""
    with _state.lock:
        _state.busy += 1
    try:
        yield
    finally:
        with _state.lock:
            _state.busy -= 1
            fire = _state.pending.pop(0) if _state.busy == 0 and _state.pending else None
        if fire is not None:
            signal.raise_signal(fire)


def close_all(*, reason: str) -> None:
    """Closes every open writer (on SIGTERM and at interpreter exit)."""
    for writer in list(_state.writers):
        try:
            log.warning("closing %s on %s", writer, reason)
            writer.close()
        except Exception:  # a failing close must not stop the others from closing
            log.exception("could not close %s", writer)


def _handle(signum: int, frame: Any) -> None:
    if _state.busy:
        _state.pending.append(signum)
        return
    prev = _state.previous.get(signum, signal.SIG_DFL)
    if prev is None:
        prev = signal.SIG_DFL
    if prev is signal.SIG_IGN:
        return
    if signum != signal.SIGINT or not callable(prev):
        close_all(reason=signal.Signals(signum).name)
    if callable(prev):
        prev(signum, frame)
        return
    # Default disposition: end the process the way the signal would have.
    signal.signal(signum, signal.SIG_DFL)
    signal.raise_signal(signum)

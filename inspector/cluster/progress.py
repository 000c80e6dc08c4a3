"""One progress display for a whole Ray job, fed by its workers.

Workers report how far *their* piece of work is (``report(key, done)``: the frames written of
one file, say) to one small actor; the driver polls the sum and moves its
:class:`inspector.progress.Progress` (tqdm's bar on a terminal, periodic plain lines in a log,
as the local commands show). Without a display (``--no-progress``) there is no actor and
workers report nothing: one process fewer to start. Reports set a piece's count rather than
add to it, so a task that Ray re-runs after its worker died starts its piece again from zero
instead of counting its frames twice.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import ModuleType
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from inspector.progress import Progress

#: A worker reports at most this often (seconds), and always at the end of its piece.
REPORT_EVERY_S = 0.25


class _Counts:
    """Frames done per piece of work (the actor's state)."""

    def __init__(self) -> None:
        self.done: dict[str, int] = {}

    def report(self, key: str, done: int) -> None:
        self.done[key] = int(done)

    def total(self) -> int:
        return sum(self.done.values())


def progress_actor(ray: ModuleType, bar: Progress | None) -> Any:
    """A new counting actor (0 CPUs: it only adds numbers; restarted if its process dies), or
    None where ``bar`` shows nothing (None, or ``--no-progress``): nobody would read it."""
    if bar is None or not bar.enabled:
        return None
    return ray.remote(num_cpus=0, max_restarts=-1)(_Counts).remote()


class Reporter(Protocol):
    """``report(done)``, and ``report(done, final=True)`` at the piece's end."""

    def __call__(self, done: int, final: bool = False) -> None: ...


def reporter(actor: Any, key: str) -> Reporter:
    """In a worker: ``report(done)`` for piece ``key``, sent at most every ``REPORT_EVERY_S``
    (call ``report(done, final=True)`` at its end); nothing is sent where ``actor`` is None."""
    last = [0.0]

    def report(done: int, final: bool = False) -> None:
        if actor is None:
            return
        now = time.monotonic()
        if final or now - last[0] >= REPORT_EVERY_S:
            last[0] = now
            actor.report.remote(key, int(done))

    return report


class DriverBar:
    """The driver's side: a :class:`~inspector.progress.Progress` moved to the workers' total
    on each :meth:`poll`.

    Args:
        ray: the ray module.
        actor: from :func:`progress_actor`.
        bar: the display (``Progress``: its ``n``, ``total`` and ``to(done)``).
        offset: units done before this job (resumed work), shown as done.
    """

    def __init__(self, ray: ModuleType, actor: Any, bar: Progress, *, offset: int = 0) -> None:
        self.ray, self.actor, self.bar, self.offset = ray, actor, bar, offset

    def poll(self) -> None:
        try:
            done = int(self.ray.get(self.actor.total.remote(), timeout=10))
        except Exception:  # a restarting counter: the display waits for the next poll
            return
        n = self.offset + done
        if self.bar.total is not None:
            n = min(n, self.bar.total)
        if n != self.bar.n:
            self.bar.to(n)


@contextmanager
def counted(
    ray: ModuleType, bar: Progress | None, total: int
) -> Iterator[tuple[Any, Callable[[], None] | None]]:
    """For one ``--ray`` job over ``total`` frames: ``bar``'s total set, then ``(counter, poll)``:
    the counting actor for the workers' `reporter` (None without a display) and the driver's
    poll for `wait_all` (None likewise); the actor is stopped on the way out."""
    counter = progress_actor(ray, bar)
    if bar is not None:
        bar.set_total(total)
    driver = DriverBar(ray, counter, bar) if counter is not None and bar is not None else None
    try:
        yield counter, (driver.poll if driver is not None else None)
    finally:
        if counter is not None:
            ray.kill(counter)

"""Progress of a long command: tqdm's bar on a terminal, periodic plain lines otherwise.

A bar redrawn with carriage returns is noise in a log file or a CI console, and no bar at all
leaves a user of ``inspector predict ... 2> log`` guessing. `Progress` draws tqdm's bar when its
stream is a terminal and otherwise writes one plain line every ``every_s`` seconds or
``every_pct`` percent, whichever comes first, and a last line when it closes::

    predict: 120/450 frames (26 %), 14.2 frames/s, 23 s left
    predict: 450/450 frames (100 %) in 31.7 s
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any, TextIO

__all__ = ["Progress"]


class Progress:
    """Counts units of work towards a total and shows it (a context manager).

    Args:
        total: units expected; None when not known yet (`set_total` gives it later).
        desc: what is counted, the start of every line ("predict", a file name).
        unit: the unit's name, singular ("frame").
        stream: where to show it (default: ``sys.stderr`` at creation).
        enabled: False shows nothing (``--no-progress``).
        every_s: seconds between plain lines at most.
        every_pct: percent of the total between plain lines at most.
        initial: units already done (a resumed run); the rate counts from here.
        clock: seconds, monotonic (tests pass their own).
    """

    def __init__(
        self,
        total: int | None = None,
        *,
        desc: str,
        unit: str = "frame",
        stream: TextIO | None = None,
        enabled: bool = True,
        every_s: float = 10.0,
        every_pct: float = 10.0,
        initial: int = 0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.total = total
        self.desc = desc
        self.unit = unit
        self.n = self._initial = int(initial)
        self._stream = stream if stream is not None else sys.stderr
        self._enabled = enabled
        self._every_s = float(every_s)
        self._every_pct = float(every_pct)
        self._clock = clock
        self._t0 = clock()
        self._last_t = self._t0
        self._last_pct = 100.0 * self.n / total if total else 0.0
        self._closed = False
        self._bar: Any = None
        self._note = ""
        tty = enabled and bool(getattr(self._stream, "isatty", lambda: False)())
        if tty:
            from tqdm import tqdm

            self._bar = tqdm(
                total=total,
                initial=self.n,
                desc=desc,
                unit=unit,
                file=self._stream,
                leave=False,
            )

    @property
    def enabled(self) -> bool:
        """Whether anything is shown (False: ``--no-progress``)."""
        return self._enabled

    @property
    def plain(self) -> bool:
        """Whether this writes plain lines (enabled, the stream is not a terminal)."""
        return self._enabled and self._bar is None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close(complete=exc[0] is None)

    def set_total(self, total: int) -> None:
        """Gives (or changes) the total, e.g. once the frames left to do are known."""
        self.total = int(total)
        if self._bar is not None:
            self._bar.total = self.total
            self._bar.refresh()

    def update(self, n: int = 1, *, note: str = "") -> None:
        """Counts ``n`` more units done; ``note`` ("loss 0.412") ends the next line shown."""
        self.n += int(n)
        self._note = note or self._note
        if self._bar is not None:
            if note:
                self._bar.set_postfix_str(note, refresh=False)
            self._bar.update(n)
        elif self.plain:
            now = self._clock()
            pct = 100.0 * self.n / self.total if self.total else 0.0
            if self.total and self.n >= self.total:
                return  # the last line comes from close()
            if (
                now - self._last_t >= self._every_s
                or pct - self._last_pct >= self._every_pct - 1e-9
            ):
                self._last_t, self._last_pct = now, pct
                self._line(now)

    def to(self, done: int) -> None:
        """Sets the count to ``done`` (for callbacks that report a running count)."""
        self.update(done - self.n)

    def _line(self, now: float) -> None:
        elapsed = now - self._t0
        rate = (self.n - self._initial) / elapsed if elapsed > 0 else 0.0
        text = f"{self.desc}: {self.n}"
        if self.total:
            text += f"/{self.total} {self.unit}s ({100 * self.n / self.total:.0f} %)"
        else:
            text += f" {self.unit}s"
        text += f", {rate:.1f} {self.unit}s/s"
        if self.total and rate > 0:
            text += f", {(self.total - self.n) / rate:.0f} s left"
        if self._note:
            text += f", {self._note}"
        self._write(text)

    def _write(self, text: str) -> None:
        print(text, file=self._stream, flush=True)

    def write(self, text: str, *, file: TextIO | None = None) -> None:
        """Prints ``text`` as a line of its own (default: to ``sys.stdout``), above the bar
        when one is drawn, so a result line does not break it."""
        out = file if file is not None else sys.stdout
        if self._bar is not None:
            self._bar.write(text, file=out)
        else:
            print(text, file=out, flush=True)

    def close(self, *, complete: bool = True) -> None:
        """Ends the display: the bar is removed; plain output ends with a line of the count."""
        if self._closed:
            return
        self._closed = True
        if self._bar is not None:
            self._bar.close()
        elif self.plain and complete and self.n > self._initial:
            elapsed = self._clock() - self._t0
            total = f"/{self.total}" if self.total else ""
            pct = f" ({100 * self.n / self.total:.0f} %)" if self.total else ""
            note = f", {self._note}" if self._note else ""
            self._write(f"{self.desc}: {self.n}{total} {self.unit}s{pct} in {elapsed:.1f} s{note}")

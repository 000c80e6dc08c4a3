"""One browser tab of the review page: its reviewer, claim, current item, lock and actions.

Each tab has its own claim token, database connection and current item. Every action (a
verdict, undo, a note, filters, the frame slider, the reviewer name) runs under the tab's lock
through :meth:`TabSession.guarded`, which turns a user-caused error into a line on the page.

Rules a verdict must pass before it is stored:

- the tab has a reviewer name, chosen in the tab (kept per browser in the database, so it
  survives a server restart) or given by the server's ``--reviewer``; without one the page
  asks for it and refuses verdicts;
- the verdict was given on a button made for the item on screen (:class:`VerdictButtons`
  carries the item id); a click meant for another item is refused;
- it comes at least :data:`MIN_LOOK_S` after the item appeared (the second click of a double
  click is refused).

A verdict is written (and committed) by :meth:`ReviewStore.decide` before the page moves on;
the next item then appears with ``Saved decision #N``, the acknowledgement a reviewer (and the
kill test) can rely on. A conflict (another reviewer decided the item first, or holds it) is
reported and the next item shown.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import viser

from inspector.errors import InspectorError, ReviewError
from inspector.views.safe_text import escape

from .display import ItemDisplay
from .gui import ALL, ReviewGui, VerdictButtons
from .heatmaps import AuditHeatmaps
from .records import ConflictError, Item, QueueFilter
from .reviewers import check_reviewer_name
from .scene3d import ReviewScene
from .sources import SourceCache
from .store import ReviewStore

log = logging.getLogger(__name__)

#: Verdict clicks sooner than this after the item changed are ignored (double clicks).
MIN_LOOK_S = 0.3
ASK_NAME = (
    "**Type your name** in Reviewer and press Enter to start reviewing: every verdict is "
    "stored under it (this browser remembers it)."
)


@dataclass(frozen=True)
class SessionConfig:
    """Settings shared by every tab of one server.

    Attributes:
        lease_s: how long a claimed item stays reserved without a heartbeat.
        neighbours: frames shown before and after a stretch.
        default_reviewer: the name of a tab whose browser chose none (``--reviewer``); None:
            the page asks.
    """

    lease_s: float
    neighbours: int
    default_reviewer: str | None = None


class TabSession:
    """The state and actions of one browser tab.

    Args:
        client: the tab's viser client.
        store: its own database connection (closed with the tab).
        token: the tab's claim token.
        browser_id: the browser's id (cookie), or None: then the name is not remembered.
        config: the server's settings.
        sources, heatmaps: shared caches.
    """

    def __init__(
        self,
        client: viser.ClientHandle,
        store: ReviewStore,
        *,
        token: str,
        browser_id: str | None,
        config: SessionConfig,
        sources: SourceCache,
        heatmaps: AuditHeatmaps,
    ) -> None:
        self.client, self.store, self.token = client, store, token
        self.browser_id = browser_id
        self.config = config
        self.lock = threading.RLock()
        self.closed = False
        self.item: Item | None = None
        self.frame = 0
        self.flt = QueueFilter()
        self.shown_at = 0.0
        remembered = None if browser_id is None else store.reviewer_names.get(browser_id)
        self.reviewer: str | None = remembered or config.default_reviewer
        self.gui = ReviewGui.build(client, reviewer=self.reviewer or "")
        self.scene = ReviewScene(client)
        self.display = ItemDisplay(
            self.gui, self.scene, store, sources, heatmaps, neighbours=config.neighbours
        )
        self.buttons = VerdictButtons(client, self._verdict_clicked, time.monotonic)
        self._wire()

    def _wire(self) -> None:
        g = self.gui

        def on(fn: Callable[[], None]) -> Callable[[object], None]:
            return lambda _event: self.guarded(fn)

        g.undo.on_click(on(self.undo))
        g.save_note.on_click(on(self.save_note))
        g.f_apply.on_click(on(self.apply_filters))
        g.frame.on_update(on(self.frame_changed))
        g.reviewer.on_update(on(self.reviewer_changed))
        self.client.camera.on_update(lambda _cam: self.guarded(self.scene.camera_reported))

    def start(self) -> None:
        """Fill the filters and show the first item (or ask for a name)."""
        with self.lock:
            self._refresh_filter_options()
            self.next()

    # ---- plumbing -----------------------------------------------------------------------------

    def guarded(self, fn: Callable[[], None]) -> None:
        """Run an action under the tab's lock; errors become a line on the page."""
        with self.lock:
            if self.closed:
                return
            try:
                fn()
            except InspectorError as exc:
                self.say(f"**Error:** {escape(exc)}")
            except Exception as exc:  # the page must stay usable; the log has the traceback
                log.exception("review page action failed")
                self.say(f"**Internal error:** {escape(repr(exc))}")

    def say(self, text: str) -> None:
        """The status line (Markdown: escape anything that is not ours)."""
        self.gui.status.content = text

    def renew(self) -> None:
        with self.lock:
            if not self.closed:
                self.store.renew(self.token, lease_s=self.config.lease_s)

    def close(self) -> None:
        with self.lock:
            if self.closed:
                return
            self.closed = True
            try:
                self.store.release(self.token)
            except InspectorError as exc:
                log.warning("could not release claim: %s", exc)
            self.store.close()

    # ---- actions ------------------------------------------------------------------------------

    def _verdict_clicked(self, verdict: str, item_id: int | None, clicked: float) -> None:
        self.guarded(lambda: self.decide(verdict, item_id, clicked))

    def reviewer_changed(self) -> None:
        raw = str(self.gui.reviewer.value)
        if not raw.strip():
            return  # an empty field while typing; a verdict asks for the name
        name = check_reviewer_name(raw)
        if name == self.reviewer:
            return
        if self.browser_id is not None:
            self.store.reviewer_names.set(self.browser_id, name)
        self.reviewer = name
        self.store.release(self.token)
        self.next(prefix=f"Reviewing as **{escape(name)}**.")

    def decide(self, verdict: str, item_id: int | None, clicked: float) -> None:
        """One verdict click on the button set of ``item_id`` (see the module's rules)."""
        reviewer = self.reviewer
        if reviewer is None:
            self.say(f"Not saved: no reviewer name. {ASK_NAME}")
            return
        item = self.item
        if item is None:
            self.say("Nothing to decide: the queue is empty for these filters.")
            return
        if item_id != item.id:
            # Pressed on the buttons of an item that is no longer on screen.
            self.say(
                f"Ignored a **{verdict}** click meant for item {item_id}, which is no longer on "
                f"screen (item {item.id} is). Look, then click again."
            )
            return
        if clicked - self.shown_at < MIN_LOOK_S:
            # A click this soon after the item changed was meant for the previous one (a
            # double click): judging an item nobody has looked at would be a silent error.
            self.say(
                f"Ignored a **{verdict}** click within {MIN_LOOK_S:.1f} s of the item "
                "changing (double click?). Look, then click again."
            )
            return
        note = str(self.gui.note.value).strip()
        frames = None
        if verdict == "invalid" and item.frame_end > item.frame_start:
            lo, hi = sorted(int(round(v)) for v in self.gui.invalid_range.value)
            frames = (max(lo, item.frame_start), min(hi, item.frame_end))
        try:
            d = self.store.decide(
                item.id,
                reviewer,
                verdict,
                note=note,
                token=self.token,
                expected_version=item.version,
                frames=frames,
            )
        except ConflictError as exc:
            self.next(prefix=f"**Conflict:** {escape(exc.detail)}. Showing the next item.")
            return
        self.gui.note.value = ""
        span = f"frames {item.frame_start}–{item.frame_end}"
        if d.frame_start is not None:
            span += f"; invalid: frames {d.frame_start}–{d.frame_end}, the rest valid"
        self.next(prefix=f"Saved decision #{d.id}: item {item.id} ({span}) → **{verdict}**.")

    def undo(self) -> None:
        reviewer = self._reviewer_or_ask()
        if reviewer is None:
            return
        d = self.store.undo_last(reviewer)
        if d is None:
            self.say("Nothing to undo.")
            return
        msg = f"Undid decision #{d.id}: item {d.item_id} was **{d.verdict}**."
        try:
            item = self.store.claim(d.item_id, reviewer, self.token, lease_s=self.config.lease_s)
        except ConflictError as exc:
            self.next(prefix=f"{msg} {escape(exc.detail)}; showing the next item.")
            return
        if item.status != "open":
            self.next(prefix=f"{msg} The item is {item.status} by others' verdicts.")
            return
        self.show(item, prefix=msg)

    def save_note(self) -> None:
        reviewer = self._reviewer_or_ask()
        if reviewer is None:
            return
        note = str(self.gui.note.value).strip()
        d = self.store.last_decision(reviewer)
        if d is None:
            self.say("No decision of yours to attach the note to.")
            return
        self.store.set_note(d.id, reviewer, note)
        self.gui.note.value = ""
        self.say(f"Saved note on decision #{d.id}.")

    def apply_filters(self) -> None:
        g = self.gui
        rule = None if g.f_rule.value == ALL else str(g.f_rule.value)
        seq = None if g.f_seq.value == ALL else str(g.f_seq.value)
        lo = float(g.f_min.value or 0.0)
        hi = float(g.f_max.value or 0.0)
        if hi and hi < lo:
            raise ReviewError("max error is below min error")
        self.flt = QueueFilter(
            rule=rule, sequence_id=seq, min_error_mm=lo or None, max_error_mm=hi or None
        )
        self.next(prefix="Filters applied.")

    def next(self, *, prefix: str = "") -> None:
        """Claim and show the next item of the (filtered) queue."""
        if self.reviewer is None:
            self.show(None, prefix=ASK_NAME)
            return
        item = self.store.claim_next(
            self.reviewer, self.token, flt=self.flt, lease_s=self.config.lease_s
        )
        self.show(item, prefix=prefix)

    def frame_changed(self) -> None:
        if self.item is None:
            return
        frame = int(self.gui.frame.value)
        if frame != self.frame:
            self.frame = frame
            self.display.draw(self.item, frame)

    # ---- display ------------------------------------------------------------------------------

    def _reviewer_or_ask(self) -> str | None:
        if self.reviewer is None:
            self.say(ASK_NAME)
        return self.reviewer

    def _refresh_filter_options(self) -> None:
        self.gui.set_filter_options(
            self.store.rules_present(), [r.sequence_id for r in self.store.recordings()]
        )

    def show(self, item: Item | None, *, prefix: str = "") -> None:
        """Put ``item`` (None: nothing) on screen with fresh verdict buttons bound to it."""
        with self.client.atomic():
            self.item = item
            self.buttons.show_for(None if item is None else item.id)
            self.display.progress()
            if item is None:
                if self.reviewer is None:
                    self.gui.info.content = ""
                    self.say(prefix or ASK_NAME)
                else:
                    self.gui.info.content = (
                        "**Queue empty** for these filters: nothing left to review."
                    )
                    self.say((prefix + " " if prefix else "") + "No more items.")
                self.display.empty()
                self.shown_at = time.monotonic()
                return
            self.say(prefix or f"Reviewing as **{escape(self.reviewer)}**.")
            self.frame = self.display.show(item)
            self.shown_at = time.monotonic()

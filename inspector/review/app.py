"""The review page: a viser app where reviewers judge the queued items, one browser tab each.

Each browser tab is one viser client with its own claim token, its own database connection and
its own current item. A verdict is written (and committed) by :meth:`ReviewStore.decide` before
the page moves on; the page then says ``Saved decision #N`` — the acknowledgement a reviewer (and
the kill test) can rely on. A conflict (another reviewer decided the item first, or holds it) is
reported on the page and the next item is shown. Claims are renewed by a heartbeat while the tab
is open and released when it closes; a tab that dies without closing loses its claim when the
lease runs out.

Layout: the item's reason, error and frames; verdict buttons (valid / invalid / unsure / skip /
undo last) and a note; the frame slider (± ``neighbours`` around the stretch) with both fisheye
images (ground truth cube, box and tip in green, the predicted cube, box and tip in orange, the
error in red; a legend says where the predicted cube's orientation comes from), the zoomed
hand crop, a filmstrip of the neighbouring frames and, when an audit file exists, the
integrated-gradients heatmap; the 3D scene shows the ground-truth and predicted tip, the error
vector, the labelled tip trajectory of the neighbouring frames and cam0. Filters (reason,
sequence, error range) and progress are in folders below.
"""

from __future__ import annotations

import getpass
import ipaddress
import logging
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import viser

from inspector.errors import InspectorError, ReviewError
from inspector.geometry.conventions import viser_from_T
from inspector.views.style import ERROR_COLOR, GT_STYLE

from . import render
from .auth import TokenGate
from .sources import SourceCache
from .store import ConflictError, Item, QueueFilter, RecordingMovedError, ReviewStore

log = logging.getLogger(__name__)

ALL = "(all)"
#: Verdict clicks sooner than this after the item changed are ignored (double clicks).
MIN_LOOK_S = 0.3
_BLANK = np.full((120, 160, 3), 64, np.uint8)


def is_loopback(host: str) -> bool:
    if host in ("localhost", ""):
        return host == "localhost"
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


@dataclass
class _Tab:
    """The state of one browser tab."""

    client: viser.ClientHandle
    store: ReviewStore
    token: str
    reviewer: str
    lock: threading.RLock = field(default_factory=threading.RLock)
    item: Item | None = None
    frame: int = 0
    flt: QueueFilter = QueueFilter()
    gui: dict[str, Any] = field(default_factory=dict)
    closed: bool = False
    shown_at: float = 0.0
    aimed_item: int | None = None  # the item the 3D camera was last pointed at
    aim: tuple[np.ndarray, np.ndarray] | None = None  # (position, look_at) not yet applied
    camera_known: bool = False  # the browser has reported its camera (viser needs that first)


class ReviewApp:
    """The review server.

    Args:
        db_path: the review database (must exist: ``inspector score`` creates it).
        host, port: where to listen; loopback unless told otherwise.
        token: shared token; required when ``host`` is not a loopback address.
        reviewer: the default reviewer name of a new tab (each tab can change its own).
        lease_s: claim lease; the heartbeat renews it every third of it.
        neighbours: frames shown before and after a stretch.
        sources: recording cache (tests pass one; default opens recordings on demand).
    """

    def __init__(
        self,
        db_path: str | Path,
        *,
        host: str = "127.0.0.1",
        port: int = 8080,
        token: str | None = None,
        reviewer: str | None = None,
        lease_s: float = 60.0,
        neighbours: int = 5,
        sources: SourceCache | None = None,
    ) -> None:
        self.db_path = Path(db_path)
        # Fail before listening: missing, newer, read-only or locked database.
        ReviewStore(self.db_path).close()
        if not is_loopback(host) and not token:
            raise ReviewError(
                f"listening on {host} (beyond loopback) needs a shared token: pass --token T "
                "and give reviewers the URL with ?token=T"
            )
        self.host, self.port, self.token = host, port, token
        self.default_reviewer = reviewer or getpass.getuser()
        self.lease_s = float(lease_s)
        self.neighbours = int(neighbours)
        self.sources = sources or SourceCache()
        self._tabs: dict[int, _Tab] = {}
        self._tabs_lock = threading.Lock()
        self._stop = threading.Event()
        self._server: viser.ViserServer | None = None
        self._gate: TokenGate | None = None
        self._session = uuid.uuid4().hex[:8]

    # ---- lifecycle ----------------------------------------------------------------------------

    def start(self) -> None:
        logging.getLogger("websockets").setLevel(logging.WARNING)
        if self.token:
            self._server = viser.ViserServer(
                host="127.0.0.1", port=0, verbose=False, label="hmd-inspector review"
            )
            self._gate = TokenGate(self.host, self.port, self._server.get_port(), self.token)
            try:
                self._gate.start()
            except BaseException:
                self._server.stop()
                raise
        else:
            self._server = viser.ViserServer(
                host=self.host, port=self.port, verbose=False, label="hmd-inspector review"
            )
        self._server.on_client_connect(self._connect)
        self._server.on_client_disconnect(self._disconnect)
        threading.Thread(target=self._heartbeat, name="review-heartbeat", daemon=True).start()

    @property
    def bound_port(self) -> int:
        if self._gate is not None:
            return self._gate.port
        assert self._server is not None
        return self._server.get_port()

    @property
    def url(self) -> str:
        host = "127.0.0.1" if self.host in ("0.0.0.0", "::") else self.host
        u = f"http://{host}:{self.bound_port}/"
        return u + (f"?token={self.token}" if self.token else "")

    def stop(self) -> None:
        self._stop.set()
        with self._tabs_lock:
            tabs = list(self._tabs.values())
            self._tabs.clear()
        for tab in tabs:
            self._close_tab(tab)
        if self._gate is not None:
            self._gate.stop()
        if self._server is not None:
            self._server.stop()
        self.sources.close()

    def wait(self) -> None:
        """Block until :meth:`stop` (or Ctrl-C in the caller)."""
        while not self._stop.wait(1.0):
            pass

    def _heartbeat(self) -> None:
        while not self._stop.wait(max(self.lease_s / 3.0, 0.2)):
            with self._tabs_lock:
                tabs = list(self._tabs.values())
            for tab in tabs:
                if tab.closed:
                    continue
                try:
                    with tab.lock:
                        if not tab.closed:
                            tab.store.renew(tab.token, lease_s=self.lease_s)
                except InspectorError as exc:
                    log.warning("lease renewal failed: %s", exc)

    # ---- tabs ---------------------------------------------------------------------------------

    def _connect(self, client: viser.ClientHandle) -> None:
        store = ReviewStore(self.db_path)
        tab = _Tab(
            client=client,
            store=store,
            token=f"{self._session}-{client.client_id}",
            reviewer=self.default_reviewer,
        )
        with self._tabs_lock:
            self._tabs[client.client_id] = tab
        client.camera.on_update(lambda _cam: self._guarded(tab, self._camera_reported))
        with tab.lock:
            self._build_gui(tab)
            self._next(tab)

    def _camera_reported(self, tab: _Tab) -> None:
        tab.camera_known = True
        self._aim(tab)

    def _aim(self, tab: _Tab) -> None:
        """Point the 3D camera where :meth:`_scene` asked, once the browser's camera is known."""
        if tab.aim is None or not tab.camera_known:
            return
        position, look_at = tab.aim
        tab.aim = None
        # viser moves look_at along with position, so position goes first.
        tab.client.camera.position = position
        tab.client.camera.look_at = look_at

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._tabs_lock:
            tab = self._tabs.pop(client.client_id, None)
        if tab is not None:
            self._close_tab(tab)

    def _close_tab(self, tab: _Tab) -> None:
        with tab.lock:
            if tab.closed:
                return
            tab.closed = True
            try:
                tab.store.release(tab.token)
            except InspectorError as exc:
                log.warning("could not release claim: %s", exc)
            tab.store.close()

    def _build_gui(self, tab: _Tab) -> None:
        gui = tab.client.gui
        g = tab.gui
        gui.configure_theme(control_width="large")
        tab.client.scene.set_up_direction("-y")  # cam0 frame: y down
        g["status"] = gui.add_markdown("Connecting…")
        g["info"] = gui.add_markdown("")
        g["reviewer"] = gui.add_text("Reviewer", initial_value=tab.reviewer)
        g["valid"] = gui.add_button("Valid", color="green", hint="the label is right (V)")
        g["invalid"] = gui.add_button("Invalid", color="red", hint="the label is wrong: exclude")
        g["invalid_range"] = gui.add_multi_slider(
            "Invalid frames",
            min=0,
            max=1,
            step=1,
            initial_value=(0, 1),
            min_range=0,
            hint="frames of the stretch an Invalid verdict covers; the others count as valid",
            visible=False,
        )
        g["unsure"] = gui.add_button("Unsure", color="yellow")
        g["skip"] = gui.add_button("Skip", color="gray", hint="not now; others still see it")
        g["undo"] = gui.add_button("Undo last", hint="withdraw your latest decision")
        g["note"] = gui.add_text("Note", initial_value="", hint="saved with the next verdict")
        g["save_note"] = gui.add_button("Save note to last decision")
        g["frame"] = gui.add_slider("Frame", min=0, max=1, step=1, initial_value=0)
        g["cam0"] = gui.add_image(_BLANK, label="cam0", format="jpeg")
        g["cam1"] = gui.add_image(_BLANK, label="cam1", format="jpeg")
        g["legend"] = gui.add_markdown("")
        g["crop"] = gui.add_image(_BLANK, label="hand (cam0, zoomed)", format="jpeg")
        g["strip"] = gui.add_image(_BLANK, label="neighbouring frames", format="jpeg")
        g["heat"] = gui.add_image(
            _BLANK, label="integrated gradients (audit)", format="jpeg", visible=False
        )
        with gui.add_folder("Filters", expand_by_default=False):
            g["f_rule"] = gui.add_dropdown("Reason", options=[ALL], initial_value=ALL)
            g["f_seq"] = gui.add_dropdown("Sequence", options=[ALL], initial_value=ALL)
            g["f_min"] = gui.add_number("Min error (mm)", initial_value=0.0, min=0.0)
            g["f_max"] = gui.add_number(
                "Max error (mm)", initial_value=0.0, min=0.0, hint="0: no upper bound"
            )
            g["f_apply"] = gui.add_button("Apply filters")
        with gui.add_folder("Progress"):
            g["progress"] = gui.add_markdown("")
        self._refresh_filter_options(tab)

        def on(name: str, fn) -> None:
            g[name].on_click(lambda _e: self._guarded(tab, fn))

        for verdict in ("valid", "invalid", "unsure", "skip"):
            # The click's arrival time is taken before waiting for the tab's lock, so a second
            # click of a double click is recognised even if the first one took long.
            g[verdict].on_click(
                lambda _e, v=verdict: (
                    lambda clicked: self._guarded(tab, lambda t: self._decide(t, v, clicked))
                )(time.monotonic())
            )
        on("undo", self._undo)
        on("save_note", self._save_note)
        on("f_apply", self._apply_filters)
        g["frame"].on_update(lambda _e: self._guarded(tab, self._frame_changed))
        g["reviewer"].on_update(lambda _e: self._guarded(tab, self._reviewer_changed))

    def _guarded(self, tab: _Tab, fn) -> None:
        with tab.lock:
            if tab.closed:
                return
            try:
                fn(tab)
            except InspectorError as exc:
                self._say(tab, f"**Error:** {exc}")
            except Exception as exc:  # the page must stay usable; the log has the traceback
                log.exception("review page action failed")
                self._say(tab, f"**Internal error:** {exc!r}")

    def _say(self, tab: _Tab, text: str) -> None:
        tab.gui["status"].content = text

    # ---- actions ------------------------------------------------------------------------------

    def _reviewer_changed(self, tab: _Tab) -> None:
        name = tab.gui["reviewer"].value.strip()
        if name and name != tab.reviewer:
            tab.reviewer = name
            tab.store.release(tab.token)
            self._next(tab, prefix=f"Reviewing as **{name}**.")

    def _decide(self, tab: _Tab, verdict: str, clicked: float) -> None:
        item = tab.item
        if item is None:
            self._say(tab, "Nothing to decide: the queue is empty for these filters.")
            return
        if clicked - tab.shown_at < MIN_LOOK_S:
            # A click this soon after the item changed was meant for the previous one (a
            # double click): judging an item nobody has looked at would be a silent error.
            self._say(
                tab,
                f"Ignored a **{verdict}** click within {MIN_LOOK_S:.1f} s of the item "
                "changing (double click?). Look, then click again.",
            )
            return
        note = tab.gui["note"].value.strip()
        frames = None
        if verdict == "invalid" and item.frame_end > item.frame_start:
            lo, hi = sorted(int(round(v)) for v in tab.gui["invalid_range"].value)
            frames = (max(lo, item.frame_start), min(hi, item.frame_end))
        try:
            d = tab.store.decide(
                item.id,
                tab.reviewer,
                verdict,
                note=note,
                token=tab.token,
                expected_version=item.version,
                frames=frames,
            )
        except ConflictError as exc:
            self._next(tab, prefix=f"**Conflict:** {exc.detail}. Showing the next item.")
            return
        tab.gui["note"].value = ""
        span = f"frames {item.frame_start}–{item.frame_end}"
        if d.frame_start is not None:
            span += f"; invalid: frames {d.frame_start}–{d.frame_end}, the rest valid"
        self._next(tab, prefix=f"Saved decision #{d.id}: item {item.id} ({span}) → **{verdict}**.")

    def _undo(self, tab: _Tab) -> None:
        d = tab.store.undo_last(tab.reviewer)
        if d is None:
            self._say(tab, "Nothing to undo.")
            return
        msg = f"Undid decision #{d.id}: item {d.item_id} was **{d.verdict}**."
        try:
            item = tab.store.claim(d.item_id, tab.reviewer, tab.token, lease_s=self.lease_s)
        except ConflictError as exc:
            self._next(tab, prefix=f"{msg} {exc.detail}; showing the next item.")
            return
        if item.status != "open":
            self._next(tab, prefix=f"{msg} The item is {item.status} by others' verdicts.")
            return
        self._show(tab, item, prefix=msg)

    def _save_note(self, tab: _Tab) -> None:
        note = tab.gui["note"].value.strip()
        d = tab.store.last_decision(tab.reviewer)
        if d is None:
            self._say(tab, "No decision of yours to attach the note to.")
            return
        tab.store.set_note(d.id, tab.reviewer, note)
        tab.gui["note"].value = ""
        self._say(tab, f"Saved note on decision #{d.id}.")

    def _apply_filters(self, tab: _Tab) -> None:
        g = tab.gui
        rule = None if g["f_rule"].value == ALL else g["f_rule"].value
        seq = None if g["f_seq"].value == ALL else g["f_seq"].value
        lo = float(g["f_min"].value or 0.0)
        hi = float(g["f_max"].value or 0.0)
        if hi and hi < lo:
            self._say(tab, "**Error:** max error is below min error.")
            return
        tab.flt = QueueFilter(
            rule=rule, sequence_id=seq, min_error_mm=lo or None, max_error_mm=hi or None
        )
        self._next(tab, prefix="Filters applied.")

    def _next(self, tab: _Tab, *, prefix: str = "") -> None:
        item = tab.store.claim_next(tab.reviewer, tab.token, flt=tab.flt, lease_s=self.lease_s)
        self._show(tab, item, prefix=prefix)

    def _frame_changed(self, tab: _Tab) -> None:
        if tab.item is None:
            return
        frame = int(tab.gui["frame"].value)
        if frame != tab.frame:
            tab.frame = frame
            self._draw(tab)

    # ---- display ------------------------------------------------------------------------------

    def _refresh_filter_options(self, tab: _Tab) -> None:
        g = tab.gui
        rules = [ALL, *tab.store.rules_present()]
        seqs = [ALL, *(r.sequence_id for r in tab.store.recordings())]
        if tuple(g["f_rule"].options) != tuple(rules):
            g["f_rule"].options = rules
        if tuple(g["f_seq"].options) != tuple(seqs):
            g["f_seq"].options = seqs

    def _progress(self, tab: _Tab) -> str:
        p = tab.store.progress()
        lines = [
            f"**Reviewed** {p['reviewed']} · **remaining** {p['remaining']}"
            + (f" · disputed {p['disputed']}" if p["disputed"] else ""),
            "",
            "| reason | open | decided |",
            "|---|---|---|",
        ]
        for rule, c in sorted(p["by_rule"].items()):
            lines.append(f"| {rule} | {c.get('open', 0)} | {c.get('decided', 0)} |")
        if p["by_verdict"]:
            lines.append("")
            lines.append(
                "Verdicts: " + ", ".join(f"{k} {v}" for k, v in sorted(p["by_verdict"].items()))
            )
        return "\n".join(lines)

    def _show(self, tab: _Tab, item: Item | None, *, prefix: str = "") -> None:
        tab.item = item
        tab.shown_at = time.monotonic()
        g = tab.gui
        g["progress"].content = self._progress(tab)
        if item is None:
            g["info"].content = "**Queue empty** for these filters: nothing left to review."
            self._say(tab, (prefix + " " if prefix else "") + "No more items.")
            for k in ("cam0", "cam1", "crop", "strip"):
                g[k].image = _BLANK
            g["heat"].visible = False
            tab.client.scene.reset()
            return
        err = "n/a" if item.error_mm is None else f"{item.error_mm:.1f} mm"
        need = (
            f" · needs {item.required_verdicts} agreeing verdicts"
            if (item.required_verdicts > 1)
            else ""
        )
        g["info"].content = (
            f"**Item {item.id}** · sequence `{item.sequence_id}` · frames "
            f"{item.frame_start}–{item.frame_end} ({item.num_frames})\n\n"
            f"**Reason:** {', '.join(item.rules)} (primary: {item.primary_rule}) · "
            f"**3D error (distance):** {err} · priority {item.priority:.2f}{need}"
            + (" · **disputed**" if item.disputed else "")
        )
        self._say(tab, prefix or f"Reviewing as **{tab.reviewer}**.")
        lo = max(0, item.frame_start - self.neighbours)
        hi = item.frame_end + self.neighbours
        rec_frames = tab.store.recording(item.sequence_id).num_frames
        if rec_frames:
            hi = min(hi, rec_frames - 1)
        rng = g["invalid_range"]
        rng.visible = item.frame_end > item.frame_start  # a stretch: its frames can be judged apart
        if rng.visible:
            rng.min, rng.max = item.frame_start, item.frame_end
            rng.value = (item.frame_start, item.frame_end)
        frame = item.frame_start
        scores = tab.store.scores(
            item.recording_id, item.model_id or -1, item.frame_start, item.frame_end
        )
        errs = [(e, f) for f, e, _ in scores if e is not None]
        if errs:
            frame = max(errs)[1]  # open on the worst frame of the stretch
        tab.frame = frame
        s = g["frame"]
        s.min, s.max = lo, max(hi, lo + 1)
        s.value = frame
        self._draw(tab)

    def _draw(self, tab: _Tab) -> None:
        item = tab.item
        assert item is not None
        g = tab.gui
        try:
            path = tab.store.check_recording(tab.store.recording(item.sequence_id))
            src = self.sources.get(path)
        except (RecordingMovedError, InspectorError) as exc:
            g["info"].content += f"\n\n**Recording unavailable:** {exc.detail}"
            for k in ("cam0", "cam1", "crop", "strip"):
                g[k].image = _BLANK
            g["legend"].content = ""
            return
        frame = tab.frame
        label = src.label(frame)
        pred = self._pred(tab, item, frame)
        img0 = src.pair(frame)[0]
        over0, over1, legend = render.frame_overlays(tab.store, src, item, frame)
        g["cam0"].image = over0
        g["cam1"].image = over1
        g["legend"].content = legend
        g["crop"].image = render.hand_crop(over0, render.crop_box(label, 0, img0.shape))
        lo, hi = int(g["frame"].min), int(g["frame"].max)
        window = list(range(max(lo, frame - 5), min(hi, frame + 5) + 1))
        thumbs = [src.pair(f)[0] for f in window]
        g["strip"].image = render.filmstrip(
            thumbs,
            current=window.index(frame),
            flagged=[item.frame_start <= f <= item.frame_end for f in window],
        )
        heat = self._heatmap(Path(item.path), label)
        if heat is not None:
            g["heat"].image = render.heatmap_overlay(img0, heat)
        g["heat"].visible = heat is not None
        self._scene(tab, src, item, frame, label, pred, window)

    def _pred(self, tab: _Tab, item: Item, frame: int) -> np.ndarray | None:
        if item.model_id is None:
            return None
        rows = tab.store.scores(item.recording_id, item.model_id, frame, frame)
        return None if not rows or rows[0][2] is None else np.asarray(rows[0][2])

    def _scene(self, tab, src, item, frame, label, pred, window) -> None:
        scene = tab.client.scene
        if label is None:
            return
        gt = np.asarray(label["T_cam0_tip"], dtype=np.float64).reshape(4, 4)[:3, 3]
        scene.add_frame("/cam0", axes_length=0.05, axes_radius=0.002)
        wxyz, pos = viser_from_T(np.eye(4))
        scene.add_camera_frustum(
            "/cam0/frustum", fov=np.deg2rad(120), aspect=4 / 3, scale=0.05, wxyz=wxyz, position=pos
        )
        scene.add_point_cloud(
            "/gt_tip",
            gt[None].astype(np.float32),
            np.array([GT_STYLE.color], np.uint8),
            point_size=0.006,
            point_shape="circle",
        )
        traj = []
        for f in window:
            lab = src.label(f)
            if lab is not None:
                traj.append(np.asarray(lab["T_cam0_tip"], dtype=np.float64).reshape(4, 4)[:3, 3])
        if len(traj) >= 2:
            t = np.asarray(traj)
            scene.add_line_segments(
                "/gt_trajectory", np.stack([t[:-1], t[1:]], 1), GT_STYLE.color, thickness=0.002
            )
        scene.add_line_segments(
            "/gt_cube",
            render.cube_segments(
                np.asarray(label["T_cam0_tip"], dtype=np.float64), src.hand_cube_tip
            ),
            GT_STYLE.color,
            thickness=0.002,
        )
        detail = (
            tab.store.score_detail(item.recording_id, item.model_id, frame)
            if item.model_id is not None and pred is not None
            else None
        )
        T_pred, _source = render.pred_T_cam0_tip(
            pred, None if detail is None else detail.q_cam0_tip_wxyz, label
        )
        if T_pred is not None:
            scene.add_line_segments(
                "/pred_cube",
                render.cube_segments(T_pred, src.hand_cube_tip),
                render.PRED,
                thickness=0.002,
            )
        if pred is not None:
            scene.add_point_cloud(
                "/pred_tip",
                pred[None].astype(np.float32),
                np.array([render.PRED], np.uint8),
                point_size=0.006,
                point_shape="diamond",
            )
            scene.add_line_segments(
                "/error", np.stack([gt, pred])[None], ERROR_COLOR, thickness=0.003
            )
        else:
            for name in ("/pred_tip", "/error", "/pred_cube"):
                try:
                    scene.remove_by_name(name)
                except Exception:  # nothing of that name drawn yet
                    pass
        if tab.aimed_item != item.id:
            # Aim at the tip once per item (the reviewer may orbit while stepping frames).
            tab.aimed_item = item.id
            tab.aim = (gt + np.array([0.25, -0.2, -0.35]), gt)
            self._aim(tab)

    def _heatmap(self, rec_path: Path, label: dict | None) -> np.ndarray | None:
        """|attribution| of cam0 summed over targets, from ``REC.audit-*.mcap`` (optional).

        Audit files hold maps for chosen frames only (``inspector audit``); frames without one
        show no heatmap.
        """
        if label is None:
            return None
        audits = sorted(rec_path.parent.glob(f"{rec_path.stem}.audit-*.mcap"))
        if not audits:
            return None
        from inspector.audit.io import AuditReader

        ts = int(label["timestamp_ns"])
        for a in audits:
            try:
                with AuditReader(a) as r:
                    maps = r.maps(ts).maps
            except InspectorError:
                continue  # no map for this frame in that file (or unreadable: see the log)
            cam0 = [np.abs(m) for (_target, cam), m in maps.items() if cam == 0]
            if cam0:
                return np.sum(cam0, axis=0)
        return None


def wait_port(app: ReviewApp, timeout_s: float = 10.0) -> None:
    """Block until the app answers HTTP (tests and the CLI message)."""
    import urllib.error
    import urllib.request

    deadline = time.monotonic() + timeout_s
    host = "127.0.0.1" if app.host in ("0.0.0.0", "::", "") else app.host
    url = f"http://{host}:{app.bound_port}/"
    while time.monotonic() < deadline:
        try:
            with urllib.request.urlopen(url, timeout=1.0):
                return
        except urllib.error.HTTPError as exc:
            exc.close()
            return  # the token gate answered 401: it is up
        except OSError:
            time.sleep(0.05)
    raise ReviewError(f"the review server did not start listening on {host}:{app.bound_port}")

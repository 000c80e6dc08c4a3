"""The review server: a guarded viser page where reviewers judge the queued items, one tab each.

:class:`ReviewApp` is the server's lifecycle only: it checks the database before listening,
serves the page through :func:`inspector.views.web_guard.serve_viser` (the port bound first, a
taken port an error; ``Host`` and ``Origin`` checked on every request and websocket; with a
token, no request gets past the token check, there is no second listener), opens one
:class:`~inspector.review.session.TabSession` per browser tab, renews the tabs' claims with a
heartbeat and releases them when a tab closes (a tab that dies without closing loses its claim
when the lease runs out).

What a tab shows and how it records verdicts is :mod:`.session` (state, locking, actions),
:mod:`.gui` (the panel), :mod:`.display` and :mod:`.scene3d` (images and 3D view) and
:mod:`.heatmaps` (the audit heatmap cache).
"""

from __future__ import annotations

import logging
import threading
import time
import uuid
from pathlib import Path

import viser

from inspector.errors import InspectorError, ReviewError
from inspector.views.net import is_loopback as is_loopback
from inspector.views.web_guard import ServedViser, serve_viser

from .heatmaps import AuditHeatmaps
from .session import SessionConfig, TabSession
from .sources import SourceCache
from .store import ReviewStore

log = logging.getLogger(__name__)


class ReviewApp:
    """The review server.

    Args:
        db_path: the review database (must exist: ``inspector score`` creates it).
        host, port: where to listen; loopback unless told otherwise; port 0 picks a free one.
        token: shared token; required when ``host`` is not a loopback address.
        reviewer: the reviewer name of a tab whose browser has chosen none yet (None: the page
            asks for a name before the first verdict).
        lease_s: claim lease; the heartbeat renews it every third of it.
        neighbours: frames shown before and after a stretch.
        sources: recording cache (tests pass one; default opens recordings on demand).

    Raises:
        ReviewError: the database is unusable, or a non-loopback host without a token.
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
        # Fail before listening: missing, empty, damaged, newer, read-only or locked database.
        ReviewStore(self.db_path).close()
        if not is_loopback(host) and not token:
            raise ReviewError(
                f"listening on {host} (beyond loopback) needs a shared token: put it in a file "
                "given with --token-file, or in the environment variable INSPECTOR_REVIEW_TOKEN"
            )
        self.host, self.port, self.token = host, port, token
        self.config = SessionConfig(
            lease_s=float(lease_s),
            neighbours=int(neighbours),
            default_reviewer=reviewer.strip() if reviewer and reviewer.strip() else None,
        )
        self.sources = sources or SourceCache()
        self.heatmaps = AuditHeatmaps()
        self._tabs: dict[int, TabSession] = {}
        self._tabs_lock = threading.Lock()
        self._stop = threading.Event()
        self._served: ServedViser | None = None
        self._session = uuid.uuid4().hex[:8]

    # ---- lifecycle ----------------------------------------------------------------------------

    def start(self) -> None:
        """Listen (raises InputError when the port is taken) and serve the page."""
        self._served = serve_viser(
            self.host,
            self.port,
            token=self.token,
            label="hmd-inspector review",
            title="hmd-inspector review",
        )
        server = self._served.server
        server.on_client_connect(self._connect)
        server.on_client_disconnect(self._disconnect)
        threading.Thread(target=self._heartbeat, name="review-heartbeat", daemon=True).start()

    @property
    def bound_port(self) -> int:
        assert self._served is not None, "start() first"
        return self._served.port

    @property
    def url(self) -> str:
        """The page's address, without the token (see :meth:`login_url`)."""
        assert self._served is not None, "start() first"
        return self._served.url

    def login_url(self) -> str:
        """The page's address with ``?token=``: for the terminal only, never a log."""
        return self.url + (f"?token={self.token}" if self.token else "")

    def stop(self) -> None:
        self._stop.set()
        with self._tabs_lock:
            tabs = list(self._tabs.values())
            self._tabs.clear()
        for tab in tabs:
            tab.close()
        if self._served is not None:
            self._served.stop()
        self.sources.close()
        self.heatmaps.close()

    def wait(self) -> None:
        """Block until :meth:`stop` (or Ctrl-C in the caller)."""
        while not self._stop.wait(1.0):
            pass

    def _heartbeat(self) -> None:
        while not self._stop.wait(max(self.config.lease_s / 3.0, 0.2)):
            with self._tabs_lock:
                tabs = list(self._tabs.values())
            for tab in tabs:
                try:
                    tab.renew()
                except InspectorError as exc:
                    log.warning("lease renewal failed: %s", exc)

    # ---- tabs ---------------------------------------------------------------------------------

    def _connect(self, client: viser.ClientHandle) -> None:
        assert self._served is not None
        tab = TabSession(
            client,
            ReviewStore(self.db_path),
            token=f"{self._session}-{client.client_id}",
            browser_id=self._served.browser_id(client),
            config=self.config,
            sources=self.sources,
            heatmaps=self.heatmaps,
        )
        with self._tabs_lock:
            self._tabs[client.client_id] = tab
        tab.start()

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._tabs_lock:
            tab = self._tabs.pop(client.client_id, None)
        if tab is not None:
            tab.close()


def wait_port(app: ReviewApp, timeout_s: float = 10.0) -> None:
    """Block until the app answers HTTP (tests and the CLI message)."""
    import http.client

    deadline = time.monotonic() + timeout_s
    host = "127.0.0.1" if app.host in ("0.0.0.0", "::", "") else app.host
    while time.monotonic() < deadline:
        conn = http.client.HTTPConnection(host, app.bound_port, timeout=1.0)
        try:
            conn.request("GET", "/", headers={"Host": f"{host}:{app.bound_port}"})
            conn.getresponse().close()
            return  # any answer (the token prompt's 401 too): it is up
        except OSError:
            time.sleep(0.05)
        finally:
            conn.close()
    raise ReviewError(f"the review server did not start listening on {host}:{app.bound_port}")

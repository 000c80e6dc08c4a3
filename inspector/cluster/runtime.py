"""Joining or starting a Ray instance for one command, and mapping tasks over it.

``--ray`` with no address starts a local instance for the command (``num_cpus`` from the
machine, no dashboard, workers' logs not copied to the terminal, workers at the command's own
priority) and shuts it down in a ``finally``; ``--ray auto`` joins the cluster this machine
is part of (``ray start``), ``--ray ray://HOST:PORT`` one through the Ray Client, ``--ray
HOST:PORT`` one by its head node's GCS address. When the process already runs Ray (a test's
package-scoped instance, a notebook), that instance is used and left running. Nothing here
changes process state beyond what Ray's own ``init`` does, and ``shutdown`` undoes that for an
instance this module started.

Ray is an optional extra (``pip install -e ".[cluster]"``): importing this module does not
import Ray; :func:`require_ray` does, with a one-line error when it is missing.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import signal
import socket
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from types import ModuleType
from typing import Any

from inspector.errors import ClusterError, InputError

log = logging.getLogger(__name__)

#: The ``--ray`` value meaning "start a local instance for this command".
LOCAL = "local"
#: How long a ``HOST:PORT`` / ``ray://HOST:PORT`` address may take to accept a connection.
CONNECT_TIMEOUT_S = 5.0
#: Tasks re-run after their worker died (Ray's ``max_retries``); actors restarted as often.
MAX_RETRIES = 3
#: Ray's own settings of a local instance. Ray runs its workers 15 nice levels below the
#: driver (``worker_niceness``) to keep its system processes responsive; for an instance that
#: exists to run this command's work that made ``--ray`` lose the CPU to any other job (two busy
#: loops at the default priority left each worker under 2 % of a core; the single-process
#: command kept its share). Workers run at the command's priority instead (``nice`` the command
#: to lower both).
LOCAL_SYSTEM_CONFIG: dict[str, Any] = {"worker_niceness": 0}
_HOST_PORT = re.compile(r"^(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(?P<port>\d{1,5})$")


def require_ray() -> ModuleType:
    """The ``ray`` module.

    Raises:
        InputError: Ray is not installed (the ``cluster`` extra).
    """
    try:
        import ray
    except ImportError:
        raise InputError(
            '--ray needs Ray: install the cluster extra (pip install -e ".[cluster]")',
            field="ray",
        ) from None
    return ray


@dataclass(frozen=True)
class RayAddress:
    """Where a command's work runs.

    Attributes:
        kind: ``"local"`` (an instance started for the command), ``"auto"`` (the cluster this
            machine joined), ``"client"`` (``ray://HOST:PORT``) or ``"gcs"`` (``HOST:PORT``).
        text: the address as given (``"local"`` for none).
        host, port: of ``client`` and ``gcs`` addresses.
    """

    kind: str
    text: str
    host: str | None = None
    port: int | None = None

    @classmethod
    def parse(cls, text: str | None) -> RayAddress:
        """``None`` / ``"local"``, ``"auto"``, ``ray://HOST:PORT`` or ``HOST:PORT``.

        Raises:
            InputError: anything else (one line naming ``--ray`` and what was expected).
        """
        if text is None or text == LOCAL:
            return cls(LOCAL, LOCAL)
        if text == "auto":
            return cls("auto", text)
        body, kind = (
            (text[len("ray://") :], "client") if text.startswith("ray://") else (text, "gcs")
        )
        m = _HOST_PORT.match(body)
        if m is None or not 0 < int(m["port"]) < 65536:
            raise InputError(
                f"--ray {text!r}: expected no address (a local instance), 'auto', "
                "ray://HOST:PORT or HOST:PORT",
                field="ray",
            )
        return cls(kind, text, m["host"].strip("[]"), int(m["port"]))

    def check_reachable(self, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
        """Fails fast where nothing listens at ``HOST:PORT`` (Ray itself would retry for long).

        Raises:
            InputError: the host is unknown or refuses / does not answer within ``timeout_s``.
        """
        if self.host is None or self.port is None:
            return
        try:
            with socket.create_connection((self.host, self.port), timeout=timeout_s):
                pass
        except OSError as exc:
            why = exc.strerror or type(exc).__name__
            if isinstance(exc, TimeoutError | socket.timeout):
                why = f"no answer within {timeout_s:g} s"
            raise InputError(
                f"--ray {self.text}: cannot reach a Ray cluster there ({why}); start one "
                "with `ray start --head` or check the address",
                field="ray",
            ) from None


def local_cpus() -> int:
    """CPUs this process may run on (its affinity mask, else the machine's count)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return os.cpu_count() or 1


@contextlib.contextmanager
def ray_session(address: str | None, *, num_cpus: int | None = None) -> Iterator[ModuleType]:
    """Ray, initialised for the block; an instance started here is shut down after it.

    Args:
        address: the ``--ray`` value (None: a local instance).
        num_cpus: CPUs of a local instance (default: :func:`local_cpus`).

    Raises:
        InputError: Ray missing, a malformed address, or no cluster there.
    """
    where = RayAddress.parse(address)
    ray = require_ray()
    where.check_reachable()  # also when this process runs Ray: a wrong address is an error
    if ray.is_initialized():
        # Someone in this process already runs Ray (a test's instance): use it, leave it.
        yield ray
        return
    kwargs: dict[str, Any] = {"log_to_driver": False, "logging_level": logging.WARNING}
    if where.kind == LOCAL:
        kwargs.update(
            num_cpus=num_cpus or local_cpus(),
            include_dashboard=False,
            _system_config=dict(LOCAL_SYSTEM_CONFIG),
        )
    else:
        kwargs["address"] = where.text
    with _process_state_kept():
        try:
            ray.init(**kwargs)
        except (ConnectionError, RuntimeError, ValueError, TimeoutError) as exc:
            raise InputError(
                f"--ray {where.text}: cannot join the Ray cluster ({_first_line(exc)})",
                field="ray",
            ) from None
        try:
            yield ray
        finally:
            ray.shutdown()


@contextlib.contextmanager
def _process_state_kept() -> Iterator[None]:
    """Restores what ``ray.init`` changes in this process: its SIGTERM handler and the
    environment variables it sets (``RAY_CLIENT_MODE``, ``PYTHONBREAKPOINT``...)."""
    env = dict(os.environ)
    main = threading.current_thread() is threading.main_thread()
    sigterm = signal.getsignal(signal.SIGTERM) if main else None
    try:
        yield
    finally:
        for key in [k for k in os.environ if k not in env]:
            del os.environ[key]
        for key, value in env.items():
            if os.environ.get(key) != value:
                os.environ[key] = value
        if main and sigterm is not None:
            signal.signal(signal.SIGTERM, sigterm)


def cluster_cpus(ray: ModuleType) -> int:
    """Logical CPUs of the cluster Ray runs on (at least 1)."""
    return max(1, int(ray.cluster_resources().get("CPU", 1)))


def wait_all(
    ray: ModuleType,
    refs: Sequence[Any],
    *,
    on_result: Callable[[int, Any], None],
    poll: Callable[[], None] | None = None,
    poll_s: float = 0.5,
) -> None:
    """Waits for every ref, calling ``on_result(index, value)`` as each completes (any order)
    and ``poll()`` at least every ``poll_s`` seconds (to redraw a progress bar).

    A task that raised re-raises here (after Ray's retries of a dead worker).
    """
    index = {ref: k for k, ref in enumerate(refs)}
    pending = list(refs)
    last = time.monotonic()
    while pending:
        ready, pending = ray.wait(pending, num_returns=1, timeout=poll_s)
        for ref in ready:
            on_result(index[ref], get(ray, ref))
        if poll is not None and (ready or time.monotonic() - last >= poll_s):
            poll()
            last = time.monotonic()
    if poll is not None:
        poll()


def get(ray: ModuleType, ref: Any) -> Any:
    """``ray.get(ref)`` through :func:`ray_errors`."""
    with ray_errors(ray):
        return ray.get(ref)


@contextlib.contextmanager
def ray_errors(ray: ModuleType) -> Iterator[None]:
    """A task's own exception re-raised as itself (Ray wraps it with the worker's traceback,
    which the CLI must not print: an ``InspectorError`` stays one line); Ray's own failures
    (a worker or actor dead after every retry, an object lost) as one-line ``ClusterError``s.
    """
    try:
        yield
    except ray.exceptions.RayTaskError as exc:
        cause = getattr(exc, "cause", None)
        if isinstance(cause, BaseException):
            raise cause from None
        raise ClusterError(f"a Ray task failed: {_first_line(exc)}") from None
    except ray.exceptions.RayError as exc:
        raise ClusterError(
            f"a Ray worker failed again after {MAX_RETRIES} retries ({type(exc).__name__}: "
            f"{_first_line(exc)})"
        ) from None


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def add_ray_argument(parser: Any) -> None:
    """``--ray [ADDRESS]`` on an ``argparse`` parser (``args.ray``: None, "local" or the text)."""
    parser.add_argument(
        "--ray",
        nargs="?",
        const=LOCAL,
        default=None,
        metavar="ADDRESS",
        help="run the work on Ray: no ADDRESS starts a local instance for this command; "
        "'auto' joins the cluster this machine is part of (ray start), ray://HOST:PORT or "
        "HOST:PORT one elsewhere (needs the cluster extra; files on storage every node sees)",
    )

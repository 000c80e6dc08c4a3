"""Small network helpers for the servers (no viewer imports)."""

from __future__ import annotations

import os
import socket

from inspector.errors import InputError

__all__ = [
    "bind_listening_socket",
    "check_port_free",
    "free_port",
    "has_display",
    "is_loopback",
]


def has_display() -> bool:
    """True when a native window can open (X11 or Wayland session)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def is_loopback(host: str) -> bool:
    """True for 127.0.0.0/8, ::1 and "localhost"."""
    if host == "localhost":
        return True
    import ipaddress

    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _port_error(host: str, port: int, exc: OSError, what: str) -> InputError:
    return InputError(
        f"port {port} on {host} is not available ({exc.strerror or exc}); "
        f"choose another with {what}",
        field=what.lstrip("-"),
    )


def check_port_free(host: str, port: int, *, what: str) -> None:
    """Raises InputError naming the flag ``what`` when ``host:port`` cannot be bound."""
    if port == 0:
        return
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as sock:
        try:
            sock.bind((host, port))
        except OSError as exc:
            raise _port_error(host, port, exc, what) from None


def bind_listening_socket(host: str, port: int, *, what: str) -> socket.socket:
    """A TCP socket bound to ``host:port`` (0: any free port) and listening.

    The server is then started on this very socket, so the port cannot be taken in between
    and a server never moves to another port.

    Raises:
        InputError: the address cannot be bound (in use, not an address of this machine),
            naming the flag ``what``.
    """
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    try:
        return socket.create_server((host, port), family=family, backlog=128)
    except OSError as exc:
        raise _port_error(host, port, exc, what) from None


def free_port(host: str = "127.0.0.1") -> int:
    """A port that is free on ``host`` right now."""
    with socket.socket() as sock:
        sock.bind((host, 0))
        return int(sock.getsockname()[1])

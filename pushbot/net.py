"""Addresses the UI and the viewer serve on: which hosts are this machine only, how a URL names a
host, and whether a port is free to listen on.

May import: hardware.
"""

from __future__ import annotations

import socket
import sys

from hardware.errors import InvalidInputError

#: Hosts reachable from this machine only (what pushbot binds by default is the first).
LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")


def url_host(host: str) -> str:
    """`host` as a URL names it: this machine's name for a wildcard, an IPv6 one bracketed."""
    shown = socket.gethostname() if host in ("0.0.0.0", "::") else host  # reachable by name
    return f"[{shown}]" if ":" in shown else shown


def warn_off_loopback(host: str, what: str) -> None:
    """Off loopback, say on stderr that anyone who can reach `host` may use `what`."""
    if host not in LOCAL_HOSTS:
        print(
            f"warning: serving on {host}: anyone who can reach it can {what} (an SSH port "
            "forward to 127.0.0.1 is safer)",
            file=sys.stderr,
        )


def check_port_free(host: str, port: int) -> None:
    """Refuse (one line) a TCP port that something on `host` already listens on, or that
    cannot be bound (for a server that would not say so itself)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as servers bind
        try:
            probe.bind((host, port))
        except OSError as exc:
            raise InvalidInputError(
                f"cannot serve on {host}:{port}: {exc.strerror or exc} (give another --port)"
            ) from None

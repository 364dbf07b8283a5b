"""The viser server: made and stopped quietly, the operator's address, and the token gate (the
one module that reaches into viser's internals)."""

from __future__ import annotations

import secrets
import socket
import sys
import threading
import urllib.parse
from typing import TYPE_CHECKING

from hardware.errors import InvalidInputError

if TYPE_CHECKING:
    import viser

LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")


def check_host(host: str, token: str | None) -> str | None:
    """The token to require: off loopback one must be given (refused otherwise, one line)."""
    if host in LOCAL_HOSTS:
        return token
    if not token:
        raise InvalidInputError(
            f"--host {host} exposes the robot beyond this machine: give an "
            "operator --token (needed in the URL to move the robot)"
        )
    print(
        f"warning: serving on {host}: anyone who can reach it can watch and e-stop; moving "
        "the robot needs the operator token",
        file=sys.stderr,
    )
    return token


def check_port(port: int) -> None:
    """Refuse a port outside 1..65535 (one line)."""
    if not 1 <= port <= 65535:
        raise InvalidInputError("--port must be within 1..65535")


def open_server(host: str, port: int) -> viser.ViserServer:
    """`make_server` on exactly `port`: one in use (viser would quietly take the next free one)
    or otherwise unavailable is one line (exit code 2)."""
    try:
        server = make_server(host, port)
    except OSError as exc:
        raise InvalidInputError(f"cannot serve on {host}:{port}: {exc.strerror or exc}") from None
    if server.get_port() != port:
        stop_server(server)
        raise InvalidInputError(f"port {port} is in use on {host}: give another with --port")
    return server


def operator_url(host: str, port: int, token: str | None) -> str:
    """The address to open (with the token for operators where one is needed)."""
    shown = socket.gethostname() if host in ("0.0.0.0", "::") else host  # reachable by name
    base = f"http://{shown}:{port}/"
    if not token:
        return base
    inner = urllib.parse.quote(f"ws://{shown}:{port}/?token={token}", safe="")
    return f"{base}?websocket={inner}"


def client_token(server: viser.ViserServer, client_id: int) -> str | None:
    """The token in the client's websocket URL (viser keeps the handshake on its connection).

    viser has no public API for this: it reads `server._websock_server._live_connections`
    (client id -> websockets connection) and that connection's `request.path`;
    tests/test_viser_internals.py fails loudly if an upgrade removes them.
    """
    connections = getattr(getattr(server, "_websock_server", None), "_live_connections", {})
    connection = connections.get(client_id)
    request = getattr(connection, "request", None)
    if request is None:
        return None
    query = urllib.parse.urlsplit(request.path).query
    return (urllib.parse.parse_qs(query).get("token") or [None])[0]


class TokenGate:
    """Which of a server's clients may move the robot: all without a token, else its holders."""

    def __init__(self, server: viser.ViserServer, token: str | None) -> None:
        self.server, self.token = server, token
        self._authorised: set[int] = set()
        self._lock = threading.Lock()
        server.on_client_connect(self._connected)
        server.on_client_disconnect(self._disconnected)

    async def _connected(self, client: viser.ClientHandle) -> None:
        # async: viser runs it on its event loop, in order, before the client's next message
        given = client_token(self.server, client.client_id)
        if self.token is None or (given and secrets.compare_digest(given, self.token)):
            with self._lock:
                self._authorised.add(client.client_id)

    async def _disconnected(self, client: viser.ClientHandle) -> None:
        with self._lock:
            self._authorised.discard(client.client_id)

    def allowed(self, client_id: int) -> bool:
        """Whether the client holds the token (or none is needed)."""
        if self.token is None:
            return True
        with self._lock:
            return client_id in self._authorised


def stop_server(server: viser.ViserServer) -> None:
    """Stop a viser server without its "Server stopped" line (the recording's path is last)."""
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):
        server.stop()


def make_server(host: str, port: int) -> viser.ViserServer:
    """A viser server on host:port, without viser's own banner (pushbot prints the address)."""
    import contextlib
    import io

    import viser

    with contextlib.redirect_stdout(io.StringIO()):
        return viser.ViserServer(host=host, port=port, verbose=False)

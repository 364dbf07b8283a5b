"""What `pushbot.ui.server.client_token` reads from viser's private attributes is still there: a
real viser server and a real websocket client carrying ?token=... (a viser upgrade that moves
them must fail here, not silently turn every operator page into a view-only one)."""

from __future__ import annotations

import time
from collections.abc import Iterator

import msgspec.msgpack
import pytest
import viser
from support import free_port, wait_for
from websockets.sync.client import ClientConnection, connect

from pushbot.ui.server import TokenGate, client_token, make_server, stop_server

TOKEN = "t0ken-for-tests"
UPDATE = "viser's internals changed: update client_token in pushbot/ui/server.py"


@pytest.fixture
def served() -> Iterator[tuple[viser.ViserServer, TokenGate, int]]:
    port = free_port()
    server = make_server("127.0.0.1", port)
    gate = TokenGate(server, TOKEN)
    yield server, gate, port
    stop_server(server)


def live_connections(server: viser.ViserServer) -> dict:
    websock = getattr(server, "_websock_server", None)
    assert websock is not None, f"viser.ViserServer has no `_websock_server`; {UPDATE}"
    connections = getattr(websock, "_live_connections", None)
    assert isinstance(connections, dict), (
        f"viser's websocket server has no `_live_connections` dict; {UPDATE}"
    )
    return connections


def open_client(port: int, query: str) -> ClientConnection:
    """A websocket client as viser's page makes one: its version as the subprotocol."""
    return connect(f"ws://127.0.0.1:{port}/{query}", subprotocols=[f"viser-v{viser.__version__}"])


def say_hello(ws: ClientConnection) -> None:
    """The page's first camera message: viser counts a client as connected after it."""
    from viser import _messages  # the wire format, only to stand in for the page here

    camera = _messages.ViewerCameraMessage(
        wxyz=(1.0, 0.0, 0.0, 0.0), position=(0.0, 0.0, 1.0), fov=1.0, near=0.01, far=100.0,
        image_height=480, image_width=640, look_at=(0.0, 0.0, 0.0), up_direction=(0.0, 0.0, 1.0),
    )  # fmt: skip
    ws.send(msgspec.msgpack.encode(camera.as_serializable_dict()))


def test_viser_keeps_what_client_token_reads(served) -> None:
    server, _, port = served
    connections = live_connections(server)
    with open_client(port, f"?token={TOKEN}"):
        wait_for(lambda: len(connections) == 1, 20, "viser to list the connection")
        (client_id, connection), *_ = connections.items()
        request = getattr(connection, "request", None)
        assert request is not None and isinstance(getattr(request, "path", None), str), (
            f"viser's live connection has no `request.path` (the handshake's URL); {UPDATE}"
        )
        assert request.path.endswith(f"?token={TOKEN}"), request.path
        assert client_token(server, client_id) == TOKEN, UPDATE


def test_a_client_with_the_token_is_authorised_and_one_without_is_not(served) -> None:
    server, gate, port = served
    with open_client(port, "?token=wrong") as other, open_client(port, f"?token={TOKEN}") as holder:
        say_hello(other)
        wait_for(lambda: len(server.get_clients()) == 1, 20, "the other client to connect")
        (other_id,) = server.get_clients()
        say_hello(holder)
        wait_for(lambda: len(server.get_clients()) == 2, 20, "the token holder to connect")
        (holder_id,) = set(server.get_clients()) - {other_id}
        wait_for(lambda: gate.allowed(holder_id), 20, f"the token holder's authorisation; {UPDATE}")
        time.sleep(0.2)  # the gate checks each client on viser's event loop as it connects
        assert not gate.allowed(other_id)
    wait_for(lambda: not gate.allowed(holder_id), 20, "the gate to forget a closed client")

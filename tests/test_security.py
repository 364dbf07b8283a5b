"""The operator UI always needs a token (from a flag, a file or the environment, else a random
one), which is never written anywhere but the one URL line; `serve`, `demo` and `review --web`
listen on loopback only by default; a killed `review` takes its rerun viewer along. Real viser,
real rerun, real subprocesses and the kernel's own socket tables (/proc)."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import threading
import urllib.parse
import zipfile
from collections.abc import Iterator
from pathlib import Path

import msgspec.msgpack
import pytest
from support import free_port, wait_for
from test_viser_internals import open_client, say_hello
from websockets.sync.client import ClientConnection, connect

from hardware.errors import InvalidInputError
from pushbot.cli import main
from pushbot.ui.server import TOKEN_ENV, TokenGate, check_host, operator_token, operator_url

ROOT = Path(__file__).resolve().parents[1]
SIM = ROOT / "configs" / "sim.yaml"
LINUX = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads Linux's /proc")


# ---- where the token comes from -------------------------------------------------------------
def test_a_token_comes_from_a_flag_a_file_or_the_environment_else_a_random_one(
    tmp_path, monkeypatch
):
    monkeypatch.delenv(TOKEN_ENV, raising=False)
    first, second = operator_token(), operator_token()
    assert first != second and len(first) >= 40  # secrets.token_urlsafe's 32 bytes
    path = tmp_path / "token"
    path.write_text("from-the-file\n")
    path.chmod(0o600)
    assert operator_token(token_file=path) == "from-the-file"
    monkeypatch.setenv(TOKEN_ENV, "from-the-environment")
    assert operator_token() == "from-the-environment"
    assert operator_token("from-the-flag") == "from-the-flag"  # a flag wins over the environment
    assert operator_token(token_file=path) == "from-the-file"


def test_a_demo_request_does_not_show_its_token() -> None:
    from pushbot.demo import DemoRequest

    assert SECRET not in repr(DemoRequest(token=SECRET))  # a request in a traceback or a log


SECRET = "s3cret-not-to-be-echoed"


@pytest.mark.parametrize(("args", "env", "file_text", "message"), [
    (["--token", "a", "--token-file", "{file}"], None, "b", "--token or --token-file"),
    (["--token", ""], None, None, "--token is empty"),
    ([], "", None, f"${TOKEN_ENV} is empty"),
    (["--token-file", "{file}"], None, None, "cannot read --token-file"),  # missing
    (["--token-file", "{tmp}"], None, None, "cannot read --token-file"),  # a directory
    (["--token-file", "{file}"], None, "\n", "is empty"),
    (["--token-file", "{file}"], None, f"{SECRET}\n{SECRET}\n", "must be one word"),
    (["--token", f"{SECRET} {SECRET}"], None, None, "must be one word"),
    ([], f"{SECRET}\n", None, "must be one word"),
])  # fmt: skip
def test_a_bad_token_source_is_refused_in_one_line_that_does_not_repeat_it(
    tmp_path, monkeypatch, capsys, args, env, file_text, message
):
    file = tmp_path / "token"
    if file_text is not None:
        file.write_text(file_text)
        file.chmod(0o600)
    if env is None:
        monkeypatch.delenv(TOKEN_ENV, raising=False)
    else:
        monkeypatch.setenv(TOKEN_ENV, env)
    args = [a.replace("{file}", str(file)).replace("{tmp}", str(tmp_path)) for a in args]
    assert main(["serve", "--config", str(SIM), "--out", str(tmp_path / "out"), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err, err
    assert SECRET not in err
    assert not (tmp_path / "out").exists()  # refused before anything started


def test_a_token_file_others_may_read_is_warned_about(tmp_path, capsys):
    path = tmp_path / "token"
    path.write_text("t0ken\n")
    path.chmod(0o644)
    assert operator_token(token_file=path) == "t0ken"
    assert f"chmod 600 {path}" in capsys.readouterr().err
    path.chmod(0o600)
    operator_token(token_file=path)
    assert capsys.readouterr().err == ""


def test_serving_off_loopback_is_warned_about(capsys):
    for host in ("127.0.0.1", "::1", "localhost"):
        check_host(host)
    assert capsys.readouterr().err == ""
    check_host("0.0.0.0")
    err = capsys.readouterr().err
    assert err.startswith("warning: serving on 0.0.0.0") and "operator token" in err


def test_the_gate_needs_a_token() -> None:
    with pytest.raises(ValueError, match="needs a token"):
        TokenGate(None, "")  # type: ignore[arg-type]  # refused before it touches the server


# ---- the token at work: the printed URL, a view-only page, the e-stop, nothing written ----------
def websocket_of(url: str) -> str:
    """The websocket address viser's page connects to for `url` (its `websocket` parameter)."""
    return urllib.parse.parse_qs(urllib.parse.urlsplit(url).query)["websocket"][0]


def draining(ws: ClientConnection) -> ClientConnection:
    """Read and drop what the server sends (a page that keeps up), on a daemon thread."""

    def drain() -> None:
        try:
            for _ in ws:
                pass
        except Exception:  # closed
            pass

    threading.Thread(target=drain, daemon=True).start()
    return ws


def click(ws: ClientConnection, button) -> None:
    """What viser's page sends when `button` is clicked."""
    from viser import _messages  # the wire format, only to stand in for the page here

    message = _messages.GuiUpdateMessage(button._impl.uuid, {"value": True})
    ws.send(msgspec.msgpack.encode(message.as_serializable_dict()))


def readable_bytes(path: Path) -> bytes:
    """A file's bytes as a grep should see them: a recording's chunks decoded (uncompressed
    Arrow), a zip's (.npz) members inflated, anything else as it is."""
    data = path.read_bytes()
    if path.suffix == ".rrd":
        import pyarrow as pa
        from rerun.chunk import RrdReader

        for chunk in RrdReader(path).store().stream():
            batch = chunk.to_record_batch()
            sink = pa.BufferOutputStream()
            with pa.ipc.new_stream(sink, batch.schema) as writer:
                writer.write_batch(batch)
            data += sink.getvalue().to_pybytes()
    elif zipfile.is_zipfile(path):
        with zipfile.ZipFile(path) as archive:
            data += b"".join(archive.read(name) for name in archive.namelist())
    return data


def files_holding(folder: Path, text: str) -> list[Path]:
    """The files under `folder` whose readable bytes hold `text` (none read: a failure)."""
    files = [p for p in folder.rglob("*") if p.is_file()]
    assert files, f"nothing written under {folder}"
    return [p for p in files if text.encode() in readable_bytes(p)]


def test_the_grep_finds_what_a_recording_holds(tmp_path) -> None:
    from pushbot.sessions.recording import Recorder

    recorder = Recorder(tmp_path / "r.rrd", "test")
    recorder.on_message("a line with MARKER-7 in it")
    recorder.close()
    assert files_holding(tmp_path, "MARKER-7") == [tmp_path / "r.rrd"]  # the check is not blind


@pytest.mark.slow
def test_the_printed_url_authorises_a_page_and_a_bare_one_watches_and_e_stops(tmp_path) -> None:
    import viser

    from pushbot.rig.build import build_rig
    from pushbot.sessions.operator import Operator
    from pushbot.ui.app import WebUI
    from pushbot.ui.server import make_server, stop_server

    token = "t0k&en=+/%?#x"  # survives the URL's two levels of quoting
    rig = build_rig(SIM)
    rig.connect()
    port = free_port()
    server = make_server("127.0.0.1", port)
    operator = Operator(rig, tmp_path / "serve", pushes=2)
    ui = WebUI(server, operator, token)
    operator.observer.observers.append(ui)
    try:
        inner = websocket_of(operator_url("127.0.0.1", port, token))
        assert inner.startswith(f"ws://127.0.0.1:{port}/?token=")
        with draining(open_client(port, "")) as bare:
            say_hello(bare)
            wait_for(lambda: len(server.get_clients()) == 1, 30, "the view-only page")
            (bare_id,) = server.get_clients()
            click(bare, ui.panel.collect)
            wait_for(lambda: "no operator token" in "\n".join(ui.panel.lines), 20, "a refusal")
            assert not operator.busy and not ui.gate.allowed(bare_id)
            click(bare, ui.panel.estop)  # the e-stop needs no token
            wait_for(lambda: rig.pusher.estopped, 20, "the e-stop from a view-only page")
            subprotocols = [f"viser-v{viser.__version__}"]  # as the page's client sends
            with draining(connect(inner, subprotocols=subprotocols)) as page:
                say_hello(page)
                wait_for(lambda: len(server.get_clients()) == 2, 30, "the operator's page")
                (page_id,) = set(server.get_clients()) - {bare_id}
                wait_for(lambda: ui.gate.allowed(page_id), 20, "the operator's authorisation")
                click(page, ui.panel.clear)
                wait_for(lambda: not rig.pusher.estopped, 20, "the e-stop to clear")
                click(page, ui.panel.collect)
                wait_for(
                    lambda: "2 prior pushes recorded" in "\n".join(ui.panel.lines),
                    120,
                    "two prior pushes",
                    lambda: "\n".join(ui.panel.lines),
                )
    finally:
        ui.close()
        operator.close()
        stop_server(server)
        rig.disconnect()
    # the session's records, its views and the recording: no token anywhere
    assert (tmp_path / "serve" / "priors" / "pushes.jsonl").exists()
    assert files_holding(tmp_path / "serve", token) == []
    assert files_holding(tmp_path / "serve", urllib.parse.quote(token, safe="")) == []


@pytest.mark.slow
def test_the_demo_writes_its_token_nowhere_but_the_one_url_line(tmp_path) -> None:
    token, token_file = "t0ken-of-the-demo-Q7", tmp_path / "token"
    token_file.write_text(token + "\n")
    token_file.chmod(0o600)
    out = tmp_path / "demo"
    process = subprocess.Popen(
        [sys.executable, "-m", "pushbot.cli", "demo", "--seed", "0", "--out", str(out),
         "--port", str(free_port()), "--token-file", str(token_file)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
        env=environment(),
    )  # fmt: skip
    try:  # calibrated, and the UI's sessions under way: enough to have written each kind of file
        pushes = out / "priors" / "pushes.jsonl"
        wait_for(lambda: pushes.exists() and pushes.read_text().count("\n") >= 2, 300,
                 "two prior pushes", lambda: str(process.poll()))  # fmt: skip
        process.send_signal(signal.SIGINT)
        stdout, stderr = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    lines = stdout.splitlines()
    assert lines[0].startswith("pushbot UI: http://127.0.0.1:")
    (given,) = urllib.parse.parse_qs(
        urllib.parse.urlsplit(websocket_of(lines[0].split(": ", 1)[1])).query
    )["token"]
    assert given == token
    assert not [line for line in lines[1:] if token in line]
    assert token not in stderr and "interrupted" in stderr
    assert {"rig.yaml", "handeye.yaml", "demo.rrd"} <= {p.name for p in out.iterdir()}
    assert files_holding(tmp_path, token) == [token_file]  # not the run's files nor its .rrd


# ---- listening sockets ----------------------------------------------------------------------
def environment() -> dict[str, str]:
    """This environment without an operator token (a subprocess runs on its defaults)."""
    return {k: v for k, v in os.environ.items() if k != TOKEN_ENV}


def process_tree(pid: int) -> list[int]:
    """`pid` and its descendants, from /proc."""
    parents: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:  # ended meanwhile
            continue
        parents.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    tree, todo = [], [pid]
    while todo:
        tree.append(todo.pop())
        todo.extend(parents.get(tree[-1], []))
    return tree


def socket_inodes(pids: list[int]) -> set[int]:
    """The inodes of the sockets these processes hold open."""
    inodes = set()
    for pid in pids:
        try:
            fds = list(Path(f"/proc/{pid}/fd").iterdir())
        except OSError:
            continue
        for fd in fds:
            try:
                target = os.readlink(fd)
            except OSError:
                continue
            if target.startswith("socket:["):
                inodes.add(int(target[8:-1]))
    return inodes


def proc_address(text: str) -> tuple[str, int]:
    """An address of /proc/net/{tcp,udp}[6]: host-order 32-bit words in hex, then the port."""
    host, port = text.split(":")
    raw = b"".join(bytes.fromhex(host[i : i + 8])[::-1] for i in range(0, len(host), 8))
    family = socket.AF_INET if len(raw) == 4 else socket.AF_INET6
    return socket.inet_ntop(family, raw), int(port, 16)


def listening(pids: list[int]) -> set[tuple[str, str, int]]:
    """(protocol, address, port) of each socket these processes listen on: TCP in LISTEN, and
    UDP bound but not connected."""
    inodes, found = socket_inodes(pids), set()
    for protocol in ("tcp", "tcp6", "udp", "udp6"):
        for line in Path(f"/proc/net/{protocol}").read_text().splitlines()[1:]:
            fields = line.split()
            local, remote, state, inode = fields[1], fields[2], fields[3], int(fields[9])
            waiting = state == "0A" if protocol.startswith("tcp") else proc_address(remote)[1] == 0
            if inode in inodes and waiting:
                found.add((protocol, *proc_address(local)))
    return found


def is_loopback(address: str) -> bool:
    """127.0.0.0/8, ::1, or an IPv4-mapped loopback."""
    import ipaddress

    ip = ipaddress.ip_address(address)
    mapped = getattr(ip, "ipv4_mapped", None)
    return (mapped or ip).is_loopback


@pytest.fixture
def recording(tmp_path) -> Path:
    """A small real .rrd."""
    from pushbot.sessions.recording import Recorder

    recorder = Recorder(tmp_path / "r.rrd", "test")
    recorder.on_message("hello")
    recorder.close()
    return tmp_path / "r.rrd"


@contextlib.contextmanager
def started(
    args: list[str], cwd: Path, argv: list[str] | None = None
) -> Iterator[subprocess.Popen]:
    """`pushbot ARGS` (or `argv`) as a user starts it, in its own process group, killed (all of
    it) after."""
    home = cwd / "home"  # a user of its own: `review` turns rerun's analytics off for its user
    home.mkdir(exist_ok=True)
    env = {**environment(), "HOME": str(home), "XDG_CONFIG_HOME": str(home / ".config")}
    process = subprocess.Popen(
        argv or [sys.executable, "-m", "pushbot.cli", *args], stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True, cwd=cwd, env=env, start_new_session=True,
    )  # fmt: skip
    try:
        yield process
    finally:
        if process.poll() is None:
            for pid in process_tree(process.pid)[::-1]:  # its group, and a child that left it
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
        process.wait(timeout=30)
        process.stdout.close()


def first_line(process: subprocess.Popen, timeout: float = 120) -> str:
    """The process's first line of output (failing after `timeout` s)."""
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.append(process.stdout.readline()), daemon=True)
    reader.start()
    reader.join(timeout)
    assert lines and lines[0], f"no output from {process.args} in {timeout} s"
    return lines[0].strip()


def listening_on(process: subprocess.Popen, ports: set[int], timeout: float = 60) -> set:
    """What the process's tree listens on, once `ports` are among it."""
    found: set = set()

    def up() -> bool:
        found.clear()
        found.update(listening(process_tree(process.pid)))
        return ports <= {port for _, _, port in found}

    wait_for(up, timeout, f"{process.args} to listen on {sorted(ports)}", lambda: str(found))
    return found


@LINUX
@pytest.mark.slow
@pytest.mark.parametrize("command", ["serve", "demo", "review"])
def test_serve_demo_and_review_listen_on_loopback_only(tmp_path, recording, command) -> None:
    # default options but the port (a free one: other tests may hold 8080) and the output
    port = free_port(span=2 if command == "review" else 1)
    args = {
        "serve": ["serve", "--config", str(SIM), "--port", str(port), "--out", str(tmp_path / "s")],
        "demo": ["demo", "--port", str(port), "--out", str(tmp_path / "d")],
        "review": ["review", str(recording), "--web", "--port", str(port)],
    }[command]
    with started(args, tmp_path) as process:
        line = first_line(process)
        assert f"http://127.0.0.1:{port}" in line, line
        ports = {port, port + 1} if command == "review" else {port}
        found = listening_on(process, ports)
    assert all(is_loopback(address) for _, address, _ in found), found


@LINUX
@pytest.mark.slow
def test_a_killed_review_takes_its_rerun_viewer_along(tmp_path, recording) -> None:
    def alive(pid: int) -> bool:  # a zombie has ended
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            return False  # reaped
        return state != "Z"

    port = free_port(span=2)
    with started(["review", str(recording), "--web", "--port", str(port)], tmp_path) as process:
        first_line(process)
        listening_on(process, {port, port + 1})
        viewers = process_tree(process.pid)[1:]
        assert viewers, "rerun runs as a child"
        process.kill()  # SIGKILL: no handler of pushbot's runs
        process.wait(timeout=10)
        try:
            wait_for(lambda: not any(map(alive, viewers)), 5, f"rerun {viewers} to end with it")
        finally:  # (left running, they are ours to stop)
            for pid in filter(alive, viewers):
                if b"rerun" in Path(f"/proc/{pid}/cmdline").read_bytes():
                    os.kill(pid, signal.SIGKILL)


def test_review_web_refuses_a_port_in_use_in_one_line(tmp_path, recording, capsys) -> None:
    for taken in (0, 1):  # the web viewer's port, then the next one (rerun's gRPC)
        port = free_port(span=2)
        with socket.socket() as holder:
            holder.bind(("127.0.0.1", port + taken))
            holder.listen()
            assert main(["review", str(recording), "--web", "--port", str(port)]) == 2
        err = capsys.readouterr().err.strip()
        assert f"cannot serve on 127.0.0.1:{port + taken}" in err and "\n" not in err, err


@LINUX
@pytest.mark.slow
def test_the_viewer_binds_the_host_it_is_given(tmp_path, recording) -> None:
    if not socket.has_ipv6:
        pytest.skip("no IPv6 here")
    port = free_port(span=2)
    script = ("import sys; from pathlib import Path; from pushbot.sessions.viewer import "
              "open_viewer; open_viewer(Path(sys.argv[1]), web=True, port=int(sys.argv[2]), "
              "host='::1')")  # fmt: skip
    argv = [sys.executable, "-c", script, str(recording), str(port)]
    with started([], tmp_path, argv) as process:
        assert first_line(process).startswith(f"rerun web viewer: http://[::1]:{port}?url=")
        found = listening_on(process, {port, port + 1})
    assert {address for _, address, _ in found} == {"::1"}, found
    from pushbot.sessions.viewer import open_viewer

    with pytest.raises(InvalidInputError, match="must be an IP address"):
        open_viewer(recording, web=True, port=port, host="localhost")


def test_a_page_cannot_open_a_public_share_link(capsys) -> None:
    """viser answers any client's ShareUrlRequest by opening a tunnel to share.viser.studio:
    pushbot's server refuses it, whoever asks (the Share button is hidden too)."""
    from viser import _messages

    from pushbot.ui.server import make_server, stop_server

    port = free_port()
    server = make_server("127.0.0.1", port)
    try:
        with open_client(port, "") as page:
            say_hello(page)
            wait_for(lambda: len(server.get_clients()) == 1, 30, "the page")
            page.send(msgspec.msgpack.encode(_messages.ShareUrlRequest().as_serializable_dict()))
            wait_for(lambda: "refused a request for a public share link" in capsys.readouterr().err,
                     20, "the refusal")  # fmt: skip
        assert server._share_tunnel is None  # noqa: SLF001 - viser's own tunnel: never made
    finally:
        stop_server(server)

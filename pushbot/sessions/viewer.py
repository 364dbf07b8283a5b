"""rerun's viewer for a recording: native, or its web viewer for a machine without a display;
on loopback by default, and ended with this process."""

from __future__ import annotations

import ipaddress
import os
import signal
import subprocess
import sys
import urllib.parse
from collections.abc import Callable
from pathlib import Path

from hardware.errors import InvalidInputError
from pushbot.net import check_port_free, url_host, warn_off_loopback

PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def has_display() -> bool:
    """Whether a native window can open: always on macOS and Windows, an X11 or Wayland
    display elsewhere."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def rerun_command() -> list[str]:
    """rerun's executable from the rerun-sdk wheel, found as `python -m rerun` finds it, to be
    run directly: that launcher would make it a grandchild, which a parent-death signal misses."""
    import rerun_cli

    folder = Path(rerun_cli.__file__).parent
    if override := os.environ.get("RERUN_CLI_PATH"):
        candidates = [Path(override)]
    else:
        exe = "rerun.exe" if sys.platform == "win32" else "rerun"
        candidates = [folder / "Rerun.app" / "Contents" / "MacOS" / "Rerun", folder / exe]
    for path in candidates:
        if path.is_file():
            return [str(path)]
    return [sys.executable, "-m", "rerun"]


def ended_with_parent() -> Callable[[], None] | None:
    """A `preexec_fn` that has the child SIGTERMed when this process dies, even by SIGKILL
    (Linux's PR_SET_PDEATHSIG; None elsewhere). The signal follows the thread that starts the
    child: start it from one that lives as long as the process (the main thread)."""
    if not sys.platform.startswith("linux"):
        return None
    import ctypes

    prctl = ctypes.CDLL(None, use_errno=True).prctl  # looked up before the fork
    parent = os.getpid()

    def preexec() -> None:
        prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM))
        if os.getppid() != parent:  # the parent died before the signal was armed
            os.kill(os.getpid(), signal.SIGTERM)

    return preexec


def analytics_off(rerun: list[str]) -> None:
    """Turn rerun's usage analytics off with its own switch (`rerun analytics disable`) before a
    viewer starts, so that a lab machine sends nothing and its first run shows no notice. The
    setting is rerun's, per user account; `rerun analytics enable` turns it back on."""
    try:
        done = subprocess.run(
            [*rerun, "analytics", "disable"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            timeout=30, check=False,
        )  # fmt: skip
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise InvalidInputError(f"cannot run rerun to turn its analytics off: {exc}") from None
    if done.returncode != 0:
        print(f"warning: `rerun analytics disable` failed (exit {done.returncode}), so rerun's "
              "usage analytics may still be on: run `rerun analytics disable` yourself",
              file=sys.stderr)  # fmt: skip


def open_viewer(
    recording: Path, web: bool = False, port: int = 9090, host: str = "127.0.0.1"
) -> int:
    """Run rerun's viewer on `recording` until it is closed (or Ctrl-C); its exit code. Its
    servers listen on `host` only (the native viewer's on 9876; `web`'s on `port` and the next)."""
    try:
        ipaddress.ip_address(host)
    except ValueError:
        raise InvalidInputError(
            f"--host must be an IP address such as 0.0.0.0, not {host}"
        ) from None
    viewer = [*rerun_command(), "--bind", host, str(recording)]
    if web:
        if not 1 <= port <= 65534:
            raise InvalidInputError("--port must be within 1..65534")
        grpc = port + 1
        for taken in (port, grpc):  # rerun would wait on a port in use without a word
            check_port_free(host, taken)
        viewer[-1:-1] = ["--serve-web", "--web-viewer-port", str(port), "--port", str(grpc)]
        warn_off_loopback(host, "watch this recording")
        shown = url_host(host)
        proxy = urllib.parse.quote(f"rerun+http://{shown}:{grpc}/proxy", safe="")
        message = f"rerun web viewer: http://{shown}:{port}?url={proxy} (Ctrl-C to stop)"
    else:
        if not has_display():
            raise InvalidInputError(
                "no display to open rerun's native viewer on (DISPLAY and WAYLAND_DISPLAY are "
                f"not set): serve it to a browser instead, pushbot review {recording} --web"
            )
        message = f"opening the rerun viewer: {' '.join(viewer)}"
    analytics_off(viewer[: viewer.index("--bind")])
    print(message, flush=True)
    # its own process group, so that a Ctrl-C in the terminal reaches this process only, which
    # stops the viewer's whole group; killed, this process takes it along (ended_with_parent)
    child = subprocess.Popen(viewer, start_new_session=True, preexec_fn=ended_with_parent())
    try:
        return child.wait()
    except KeyboardInterrupt:
        os.killpg(child.pid, signal.SIGTERM)
        child.wait()
        return 0

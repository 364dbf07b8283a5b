"""Small helpers several tests share: a free local port, and waiting for a condition."""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import socket
import stat
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

#: Ports handed out below the kernel's ephemeral range, so that no socket bound to port 0 and no
#: outgoing connection is given one of them between the choice and the server's bind.
_PORT_RANGE = (20000, 32000)
_handed_out: set[int] = set()


def _ephemeral_floor() -> int:
    try:
        return int(open("/proc/sys/net/ipv4/ip_local_port_range").read().split()[0])
    except (OSError, ValueError, IndexError):
        return 32768


def _bindable(port: int) -> bool:
    with socket.socket() as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the servers bind
        try:
            probe.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def free_port(span: int = 1) -> int:
    """A TCP port on 127.0.0.1 that nothing listens on, with the `span - 1` after it free too
    (rerun's web viewer takes the next one). Chosen below the kernel's ephemeral ports, from a
    stretch of its own for each xdist worker, and never handed out twice in one run: the kernel
    does not give these to anyone else between this choice and the server's bind (a port from
    `bind(0)` it may hand to the next socket as soon as it is released)."""
    low, high = _PORT_RANGE[0], min(_PORT_RANGE[1], _ephemeral_floor())
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")  # gw0, gw1, ...: a stretch each
    if worker.startswith("gw"):
        count = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
        width = (high - low) // max(count, 1)
        low = low + int(worker[2:]) * width
        high = low + width
    start = low + (os.getpid() * 97) % (high - low)
    for step in range(high - low):
        port = low + (start - low + step) % (high - low - span)
        wanted = range(port, port + span)
        if _handed_out.isdisjoint(wanted) and all(map(_bindable, wanted)):
            _handed_out.update(wanted)
            return port
    raise RuntimeError(f"no {span} free ports in {low}..{high}")


def examples(full: int) -> int:
    """Hypothesis examples for a property test: `full` in CI (`CI` set, as `.ci/run` sets it) or
    with `PUSHBOT_FULL_EXAMPLES=1`; a tenth (at least 10) in the edit-test loop."""
    if os.environ.get("CI") or os.environ.get("PUSHBOT_FULL_EXAMPLES"):
        return full
    return max(10, full // 10)


def wait_for(
    condition: Callable[[], object],
    timeout: float = 10.0,
    what: str = "",
    log: Callable[[], str] | None = None,
) -> None:
    """Poll `condition` until it holds; after `timeout` s fail naming `what` (and `log()`)."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        if condition():
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}" + (f"; log: {log()}" if log else ""))


@contextlib.contextmanager
def umask(mask: int) -> Iterator[None]:
    """Run the block under `mask`, restoring the old umask after."""
    old = os.umask(mask)
    try:
        yield
    finally:
        os.umask(old)


def mode(path: os.PathLike[str] | str) -> int:
    """A file's permission bits."""
    return stat.S_IMODE(os.stat(path).st_mode)


def write_sim_config(
    path: os.PathLike[str] | str,
    others: list[dict[str, object]] | None = None,
    **scene: object,
) -> os.PathLike[str]:
    """Write a rig YAML like `configs/sim.yaml` at `path`, its `scene.others` set to `others`
    (a list of mappings as the YAML holds them: shape or polygon, pose [x, y, yaw_deg], height,
    mass) and any other `scene` keys overridden by `scene`; returns it (a `pathlib.Path`)."""
    from pathlib import Path

    import yaml

    shipped = Path(__file__).resolve().parents[1] / "configs" / "sim.yaml"
    data = yaml.safe_load(shipped.read_text())
    data["scene"].update(scene)
    if others is not None:
        data["scene"]["others"] = others
    path = Path(path)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@dataclass
class CliRun:
    """What a `pushbot` command gave: its exit code and what it printed."""

    returncode: int
    stdout: str
    stderr: str


def cli(*args: str, cwd: Path | str | None = None) -> CliRun:
    """Run `pushbot ARGS` in this process (the interpreter, torch and pybullet loaded once for
    the run, not once a command), with its output captured as a subprocess's would be.
    `tests/test_cli.py` keeps one real subprocess per entry point."""
    from pushbot.cli import main

    out, err, here = io.StringIO(), io.StringIO(), os.getcwd()
    try:
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(list(args))
            except SystemExit as exit_:  # argparse: --help, a usage error
                code = exit_.code if isinstance(exit_.code, int) else int(exit_.code is not None)
    finally:
        os.chdir(here)
    return CliRun(code, out.getvalue(), err.getvalue())


#: Debian's Chromium (scripts/test.sh installs it), headless, as the browser tests drive it.
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run",
                 "--disable-quic", "--disable-dev-shm-usage"]  # fmt: skip


def open_page(browser, url: str):  # noqa: ANN001, ANN201 - Playwright's Browser and Page
    """A new tab on `url`, once the operator panel has rendered (its e-stop visible)."""
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    # software rendering on 2 busy cores: a click or a second tab's first frame has taken
    # over 30-60 s (Playwright's defaults) on a slow day
    page.set_default_timeout(120000)
    page.goto(url, wait_until="domcontentloaded")
    page.get_by_role("button", name="EMERGENCY STOP").wait_for(state="visible", timeout=120000)
    return page

"""Small helpers several tests share: a free local port, and waiting for a condition."""

from __future__ import annotations

import contextlib
import os
import socket
import stat
import time
from collections.abc import Callable, Iterator


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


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

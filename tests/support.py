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

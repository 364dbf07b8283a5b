"""A background thread that calls a function every period, logging each distinct error once."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

log = logging.getLogger(__name__)


class Poller:
    """Calls `tick` every `period` seconds until `close()`; an error never ends the thread."""

    def __init__(
        self, tick: Callable[[], object], period: float = 0.25, name: str = "poll"
    ) -> None:
        self.tick, self.period = tick, period
        self.failures = 0  # ticks that raised, logged or not
        self._seen: set[tuple[str, str]] = set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while not self._stop.wait(self.period):
            try:
                self.tick()
            except Exception as exc:  # a device busy or gone for a moment: try again next tick
                self.failures += 1
                key = (type(exc).__name__, str(exc))
                if key not in self._seen:  # not every tick: once for each distinct error
                    self._seen.add(key)
                    log.warning("%s failed (polling goes on; logged once): %r",
                                self._thread.name, exc, exc_info=exc)  # fmt: skip

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def close(self, timeout: float = 2.0) -> None:
        self._stop.set()
        self._thread.join(timeout)

"""Progress bars that are drawn on a terminal only.

With stderr sent to a file or a pipe (a log, CI), a bar's redraws would interleave with the log
lines and leave it at whatever it last showed; there it is off, and the commands' own lines say
what was done.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from tqdm import tqdm


def progress_bar(
    iterable: Iterable[Any] | None = None, enabled: bool = True, **kwargs: Any
) -> tqdm:
    """`tqdm(iterable, **kwargs)`, off unless `enabled` and stderr is a terminal."""
    return tqdm(iterable, disable=None if enabled else True, **kwargs)

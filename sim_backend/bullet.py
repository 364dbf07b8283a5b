"""pybullet, imported without its build banner on stdout (which would corrupt `--json` output)."""

from __future__ import annotations

import os
import sys


def _import_quietly():  # type: ignore[no-untyped-def]
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        import pybullet

        return pybullet
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


p = _import_quietly()

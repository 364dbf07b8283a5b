"""Lazy imports of the optional hardware SDKs, with the install command when one is missing."""

from __future__ import annotations

import importlib
from types import ModuleType

from hardware.errors import DependencyError


def import_extra(module: str, extra: str) -> ModuleType:
    """Import `module` from the `pushbot[extra]` extra, or say how to install it."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise DependencyError(
            f"{module} is not installed; run: pip install 'pushbot[{extra}]'"
        ) from None

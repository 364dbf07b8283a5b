"""Writing a file whole or not at all: the one atomic-write helper every layer uses (and the
one that removes a new output directory again when what fills it is refused).

The data goes to a temporary file beside the target, which is then renamed onto it, so a reader
(or a crash) never sees half a file. The file gets the mode an ordinary `open(path, "w")` would
give it (0644 under umask 022), not `mkstemp`'s 0600. With `durable=True` the file and its
directory are fsync'ed, for files whose loss loses data (session records, shards, checkpoints).
The temporary file is removed on any failure, including an interrupt.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any


def current_umask() -> int:
    """The process's umask, read without changing it where the OS allows (Linux)."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)  # elsewhere: swap and restore (not thread-safe, but rare)
    os.umask(mask)
    return mask


@contextmanager
def removed_if_new(
    out: str | os.PathLike[str], errors: tuple[type[BaseException], ...] = (BaseException,)
) -> Iterator[None]:
    """A directory `out` that did not exist before the block is removed again, with whatever
    the block put in it, when the block raises one of `errors`: a refusal leaves nothing
    half-made (an existing directory is left as it is)."""
    out = Path(out)
    new = not out.exists()
    try:
        yield
    except errors:
        if new and out.is_dir():
            shutil.rmtree(out)
        raise


def atomic_write(
    path: str | os.PathLike[str], write: Callable[[str], Any], *, durable: bool = False
) -> Path:
    """Call `write(tmp)` on a temporary path beside `path` (same suffix, so writers that infer the
    format from it work), then rename it onto `path`. The parent directory must exist. `write`
    returning False (as `cv2.imwrite` does on failure) counts as a failure. Returns `path`."""
    path = Path(path)
    # A hidden name with the target's suffix, and none where the target has none (so the random
    # part never reads as one); the stem is cut so that a long name stays within NAME_MAX.
    if path.suffix:
        prefix = f".{path.stem[:64]}."
    else:
        prefix = f".{path.name[:64].replace('.', '_')}-"
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=prefix, suffix=path.suffix)
    try:
        os.close(fd)
        if write(tmp) is False:
            raise OSError(f"{path}: could not be written")
        os.chmod(tmp, 0o666 & ~current_umask())
        if durable:
            with open(tmp, "rb") as handle:
                os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    if durable:
        _fsync_directory(path.parent)
    return path


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes, *, durable: bool = False) -> Path:
    """`data` as the whole content of `path` (see `atomic_write`)."""
    return atomic_write(path, lambda tmp: Path(tmp).write_bytes(data), durable=durable)


def atomic_write_text(path: str | os.PathLike[str], text: str, *, durable: bool = False) -> Path:
    """`text` (UTF-8) as the whole content of `path` (see `atomic_write`)."""
    return atomic_write(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"),
                        durable=durable)  # fmt: skip


def strict_json(document: Any, indent: int | None = 2) -> str:
    """`document` as strict JSON: a NaN or infinite number (no value) is written as null, which
    every JSON parser reads (bare NaN is not JSON)."""
    return json.dumps(_finite(document), indent=indent, allow_nan=False)


def _finite(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def atomic_write_json(
    path: str | os.PathLike[str], document: Any, *, durable: bool = False
) -> Path:
    """`document` as indented strict JSON (see `strict_json` and `atomic_write`)."""
    return atomic_write_text(path, strict_json(document), durable=durable)


def _fsync_directory(directory: Path) -> None:
    """Make a rename in `directory` survive a power loss (where the OS supports it)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)

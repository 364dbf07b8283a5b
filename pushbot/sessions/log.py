"""A session directory on disk: append-only push records, the views they were made from.

```
DIR/session.json   what the session is (kind, config, seed, pushes); written once, atomically
DIR/pushes.jsonl   one JSON record per line, appended, flushed and fsync'ed before the next step
DIR/views/*.npz    colour, depth, masks and pose of each look, each written whole then renamed
DIR/recording.rrd  the rerun recording, rebuilt from the above on --resume
```

A push is two records: `started` (the planned push, before it moves anything) and `done` (the
measured outcome). A session killed between them left the object wherever the push got it to; on
resume the next look completes that push (`"recovered": true`), so no push is lost or repeated.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from hardware.errors import InvalidInputError
from pushbot_base.files import atomic_write, atomic_write_bytes, strict_json

META_FILE = "session.json"
LOG_FILE = "pushes.jsonl"
VIEWS_DIR = "views"
RECORDING_FILE = "recording.rrd"


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value


class SessionLog:
    """One session directory. `resume=False` refuses a directory that already holds one."""

    def __init__(self, directory: Path, meta: dict[str, Any], resume: bool = False) -> None:
        self.directory = Path(directory)
        meta_path = self.directory / META_FILE
        if resume:
            if not meta_path.exists():
                raise InvalidInputError(f"{self.directory}: no session to resume ({META_FILE} "
                                        "missing); start one without --resume")  # fmt: skip
            try:
                self.meta = json.loads(meta_path.read_text())
            except (OSError, json.JSONDecodeError) as exc:
                raise InvalidInputError(f"{meta_path}: unreadable session file ({exc})") from None
            if self.meta.get("kind") != meta.get("kind"):
                raise InvalidInputError(f"{self.directory} holds a {self.meta.get('kind')} "
                                        f"session, not a {meta.get('kind')} one")  # fmt: skip
        else:
            if meta_path.exists():
                raise InvalidInputError(f"{self.directory} already holds a session: continue it "
                                        "with --resume or choose another directory")  # fmt: skip
            self.directory.mkdir(parents=True, exist_ok=True)
            self.meta = _jsonable(meta)
            _write_whole(meta_path, strict_json(self.meta).encode())
        (self.directory / VIEWS_DIR).mkdir(exist_ok=True)
        self.log_path = self.directory / LOG_FILE
        self._records = self._read_records()

    @property
    def records(self) -> list[dict[str, Any]]:
        return list(self._records)

    @property
    def recording_path(self) -> Path:
        return self.directory / RECORDING_FILE

    def _read_records(self) -> list[dict[str, Any]]:
        """The records on disk. Only the last line can be cut short by a kill: unterminated, it
        is kept when whole (and terminated) and dropped when not; a bad line before it is
        corruption and refused."""
        if not self.log_path.exists():
            return []
        data = self.log_path.read_bytes()
        lines = data.split(b"\n")
        tail = lines.pop()  # b"" when the file ends with a newline
        records = []
        for number, line in enumerate(lines, 1):
            if not line.strip():
                continue
            try:
                record = json.loads(line)
                if not isinstance(record, dict) or "kind" not in record:
                    raise ValueError("not a record")
                records.append(record)
            except ValueError:  # JSON, Unicode, or not a record
                raise InvalidInputError(f"{self.log_path}: line {number} is corrupt; the session "
                                        "cannot be resumed safely") from None  # fmt: skip
        if tail.strip():
            try:
                record = json.loads(tail)
                if not isinstance(record, dict) or "kind" not in record:
                    raise ValueError("not a record")
                records.append(record)
                with open(self.log_path, "ab") as f:  # whole: terminate it
                    f.write(b"\n")
            except ValueError:
                with open(self.log_path, "r+b") as f:  # cut short by a kill: drop it
                    f.truncate(len(data) - len(tail))
        return records

    def append(self, record: dict[str, Any]) -> None:
        """Add one record and make it durable before returning."""
        record = _jsonable(record)
        with open(self.log_path, "ab") as f:
            f.write(strict_json(record, indent=None).encode() + b"\n")
            f.flush()
            os.fsync(f.fileno())
        self._records.append(record)

    def save_view(self, name: str, arrays: dict[str, np.ndarray]) -> str:
        """Write a look's arrays as views/NAME.npz (whole, then renamed); its relative path."""
        relative = f"{VIEWS_DIR}/{name}.npz"
        path = self.directory / relative
        kept = {k: v for k, v in arrays.items() if v is not None}
        atomic_write(path, lambda tmp: np.savez_compressed(tmp, **kept), durable=True)
        return relative

    def load_view(self, relative: str) -> dict[str, np.ndarray]:
        with np.load(self.directory / relative) as data:
            return {k: data[k] for k in data.files}

    def pushes(self, kind: str) -> tuple[list[dict[str, Any]], dict[str, Any] | None]:
        """The completed pushes of `kind` (their `done` records merged over `started`), and a
        push started but never completed, if any."""
        started: dict[int, dict[str, Any]] = {}
        done: list[dict[str, Any]] = []
        for r in self._records:
            if r.get("kind") != kind:
                continue
            if r["status"] == "started":
                started[r["index"]] = r
            elif r["status"] == "done":
                done.append({**started.pop(r["index"], {}), **r})
        pending = max(started.values(), key=lambda r: r["index"]) if started else None
        return sorted(done, key=lambda r: r["index"]), pending


def _write_whole(path: Path, data: bytes) -> None:
    atomic_write_bytes(path, data, durable=True)

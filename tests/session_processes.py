"""A recorded session's command run as its own process, and its records read as it runs (for
the tests that stop one from outside: tests/test_signals.py, tests/test_trial_resume.py)."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

from support import wait_for

ROOT = Path(__file__).resolve().parents[1]


def records(directory: Path) -> list[dict]:
    """The session's records so far (a last line still being written left out)."""
    log = directory / "pushes.jsonl"
    if not log.exists():
        return []
    whole = []
    for line in log.read_text().splitlines():
        try:
            whole.append(json.loads(line))
        except ValueError:
            break
    return whole


def indices(directory: Path, kind: str, status: str) -> list[int]:
    return [r["index"] for r in records(directory) if r["kind"] == kind and r["status"] == status]


class Command:
    """`pushbot ARGS` in a process of its own, its stderr in a file."""

    def __init__(self, args: list[str], stderr: Path) -> None:
        self.stderr = stderr
        with stderr.open("wb") as err:
            self.process = subprocess.Popen(
                [sys.executable, "-m", "pushbot.cli", *args],
                cwd=ROOT,
                stdout=subprocess.DEVNULL,
                stderr=err,
            )

    def err(self) -> str:
        return self.stderr.read_text(errors="replace")

    def wait_until(self, condition: Callable[[], object], what: str, timeout: float = 180) -> None:
        """Until `condition()`; fails at once if the process ends first."""

        def ready() -> bool:
            if self.process.poll() is not None:
                code = self.process.returncode
                raise AssertionError(f"ended ({code}) before {what}: {self.err()}")
            return bool(condition())

        try:
            wait_for(ready, timeout, what, self.err)
        except AssertionError:
            self.process.kill()
            self.process.wait()
            raise

    def stop(self, signum: int, timeout: float = 60) -> tuple[int, str]:
        """Send `signum`; the exit code and the last line on stderr."""
        self.process.send_signal(signum)
        try:
            code = self.process.wait(timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
            raise AssertionError(f"still running {timeout} s after signal {signum}") from None
        return code, self.err().strip().splitlines()[-1]


def mid_push(directory: Path, kind: str, index: int) -> Callable[[], bool]:
    """Push `index` under way: started, not yet done (the one before it done)."""
    return lambda: (index in indices(directory, kind, "started")
                    and index not in indices(directory, kind, "done")
                    and (index == 0 or index - 1 in indices(directory, kind, "done")))  # fmt: skip

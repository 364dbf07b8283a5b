"""A prior-push session as the operator stops it from outside (Ctrl-C, `kill`) or a device stops
it (a camera that hangs, the e-stop) while `pushbot collect-priors` runs as its own process: an
exit code that says which, one line that says how to continue, and the session left so that
doing what the line says finishes it, losing no push and repeating none."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from support import wait_for

from pushbot.cli import main

ROOT = Path(__file__).resolve().parents[1]
SIM = ROOT / "configs" / "sim.yaml"

pytestmark = pytest.mark.slow


def records(directory: Path) -> list[dict]:
    log = directory / "pushes.jsonl"
    if not log.exists():
        return []
    return [json.loads(line) for line in log.read_text().splitlines() if line.endswith("}")]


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

    def wait_until(self, condition, what: str, timeout: float = 180) -> None:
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


def mid_push(directory: Path, kind: str, index: int):
    """Push `index` under way: started, not yet done (the one before it done)."""
    return lambda: (index in indices(directory, kind, "started")
                    and index not in indices(directory, kind, "done")
                    and (index == 0 or index - 1 in indices(directory, kind, "done")))  # fmt: skip


@pytest.mark.parametrize(("signum", "code", "word"), [
    (signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated"),
])  # fmt: skip
def test_ctrl_c_or_kill_mid_push_exits_saying_resume_and_resuming_finishes(
    tmp_path, signum, code, word
):
    out = tmp_path / "session"
    args = ["collect-priors", "--config", str(SIM), "--out", str(out), "--pushes", "3"]
    command = Command(args, tmp_path / "err.txt")
    command.wait_until(mid_push(out, "prior", 1), "prior push 1 under way")
    exit_code, last = command.stop(signum)
    assert exit_code == code
    assert last == f"pushbot: {word}; re-run it with --resume to continue"
    # the arm was stopped and the recording closed on the way out: the log is whole
    assert indices(out, "prior", "done") == [0]
    assert (out / "recording.rrd").stat().st_size > 0

    assert main([*args, "--resume"]) == 0  # what the line says
    done = [r for r in records(out) if r["kind"] == "prior" and r["status"] == "done"]
    assert [r["index"] for r in done] == [0, 1, 2, 3]  # none lost, none repeated
    assert [r["index"] for r in done if r.get("interrupted")] == [1]  # kept, not a prior


def faulty(tmp_path: Path, section: str, **faults: object) -> Path:
    document = yaml.safe_load(SIM.read_text())
    document[section]["faults"].update(faults)
    if section == "camera":
        document["camera"]["timeout_s"] = 0.05  # a hang is noticed at once
    path = tmp_path / f"{section}-fault.yaml"
    path.write_text(yaml.safe_dump(document))
    return path


@pytest.mark.parametrize(("section", "faults", "what", "saved"), [
    # the camera stops delivering at the look after prior push 1 (a look reads two frames)
    ("camera", {"timeout_after_frames": 4}, "no frame within 0.05 s", 1),
    # the e-stop is pressed in the middle of prior push 1 (the arm's second push)
    ("pusher", {"estop_at_push": 2}, "emergency stop", 1),
])  # fmt: skip
def test_a_device_fault_mid_session_is_one_line_exit_3_and_resume_finishes(
    tmp_path, section, faults, what, saved
):
    out = tmp_path / "session"
    args = ["--out", str(out), "--pushes", "3"]
    run = subprocess.run(
        [sys.executable, "-m", "pushbot.cli", "collect-priors", "--config",
         str(faulty(tmp_path, section, **faults)), *args],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    last = run.stderr.strip().splitlines()[-1]  # after the progress bar
    assert run.returncode == 3, run.stderr
    assert last.startswith("pushbot: fault: ") and what in last
    assert f"{saved} pushes saved" in last and last.endswith("re-run with --resume")
    assert "Traceback" not in run.stderr
    assert indices(out, "prior", "done") == list(range(saved))
    assert indices(out, "prior", "fault") == [saved]  # the push it stopped, recorded

    # the operator clears the cause (the plain config) and resumes
    assert main(["collect-priors", "--config", str(SIM), *args, "--resume"]) == 0
    done = [r for r in records(out) if r["kind"] == "prior" and r["status"] == "done"]
    assert [r["index"] for r in done] == list(range(4))
    assert sum(not r.get("interrupted") for r in done) == 3


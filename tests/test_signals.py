"""A prior-push session as the operator stops it from outside (Ctrl-C, `kill`) or a device stops
it (a camera that hangs, the e-stop) while `pushbot collect-priors` runs as its own process: an
exit code that says which, one line that says how to continue, and the session left so that
doing what the line says finishes it, losing no push and repeating none."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from session_processes import Command, indices, mid_push, records

from pushbot.cli import main
from pushbot.sessions.recording import read_summary

ROOT = Path(__file__).resolve().parents[1]
SIM = ROOT / "configs" / "sim.yaml"

pytestmark = pytest.mark.slow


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
    rows = read_summary(out / "recording.rrd")  # closed whole: it reads back, push 0 in it
    assert [(r["phase"], r["push"]) for r in rows] == [("prior", 0)]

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


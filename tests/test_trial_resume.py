"""A planning trial (`pushbot trial`, its own process) stopped in the middle of a push, as it
happens on a rig: killed outright, Ctrl-C or `kill`, an e-stop. Resumed with --resume it loses
no push and repeats none, keeps its target, and its recording holds every push once."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from session_processes import Command, indices, mid_push, records

from pushbot.cli import main
from pushbot.sessions.recording import read_summary

ROOT = Path(__file__).resolve().parents[1]
SIM = ROOT / "configs" / "sim.yaml"
PRIORS = 12  # conftest's prior_session
# short trials: a near target, a tight radius so that it takes more than one push, few pushes
TRIAL = ["--distance", "0.12", "--threshold", "0.01", "--max-steps", "3"]

pytestmark = pytest.mark.slow


@pytest.fixture
def priors(prior_session) -> Path:
    """A copy of the run's 12-push prior session for one test (its trial goes inside it)."""
    return prior_session


def plan_done(trial: Path) -> list[dict]:
    return [r for r in records(trial) if r["kind"] == "plan" and r["status"] == "done"]


def targets(trial: Path) -> list[list[float]]:
    return [r["target"] for r in records(trial) if r["kind"] == "target"]


def test_a_trial_killed_mid_push_resumes_losing_and_repeating_nothing(priors, tmp_path):
    trial = priors / "trial"
    args = ["trial", "--config", str(SIM), "--priors", str(priors), *TRIAL]
    command = Command(args, tmp_path / "err.txt")
    command.wait_until(mid_push(trial, "plan", 1), "trial push 1 under way")
    command.process.send_signal(signal.SIGKILL)  # no `finally` runs
    command.process.wait(60)
    assert indices(trial, "plan", "done") == [0] and 1 in indices(trial, "plan", "started")
    (target,) = targets(trial)

    result = tmp_path / "result.json"
    assert main([*args, "--resume", "--json", str(result)]) == 0
    report = json.loads(result.read_text())
    done = plan_done(trial)
    steps = [r["index"] for r in done]
    assert steps == list(range(len(steps))) and 2 <= len(steps) <= 3  # none lost, none repeated
    assert [r["index"] for r in done if r.get("interrupted")] == [1]  # kept, marked
    assert report["pushes"] == len(steps)
    assert np.allclose(report["target"], target) and targets(trial) == [target]  # the same goal
    (result_record,) = [r for r in records(trial) if r["kind"] == "result"]
    assert result_record["pushes"] == len(steps)
    for r in done:
        assert (trial / r["after_view"]).exists()
    rows = read_summary(trial / "recording.rrd")  # rebuilt: the priors, then every trial push
    assert [r["phase"] for r in rows] == ["prior"] * PRIORS + ["plan"] * len(steps)
    assert [r["push"] for r in rows] == list(range(PRIORS + len(steps)))
    # a finished trial is not pushed any further
    assert main([*args, "--resume"]) == 2


@pytest.mark.parametrize(("signum", "code", "word"), [
    (signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated"),
])  # fmt: skip
def test_ctrl_c_or_kill_during_a_trial_push_exits_saying_resume(
    priors, tmp_path, signum, code, word
):
    trial = priors / "trial"
    args = ["trial", "--config", str(SIM), "--priors", str(priors), *TRIAL]
    command = Command(args, tmp_path / "err.txt")
    command.wait_until(mid_push(trial, "plan", 1), "trial push 1 under way")
    exit_code, last = command.stop(signum)
    assert exit_code == code
    assert last == f"pushbot: {word}; re-run it with --resume to continue"
    # left as a kill leaves it (which --resume continues, above): push 1 open, nothing else
    assert indices(trial, "plan", "done") == [0] and indices(trial, "plan", "fault") == []
    assert not [r for r in records(trial) if r["kind"] == "result"]
    rows = read_summary(trial / "recording.rrd")  # closed on the way out: it reads back whole
    assert [r["phase"] for r in rows] == ["prior"] * PRIORS + ["plan"]


def test_an_e_stop_during_a_trial_is_one_line_exit_3_and_resume_finishes(priors, tmp_path):
    trial = priors / "trial"
    document = yaml.safe_load(SIM.read_text())
    document["pusher"]["faults"]["estop_at_push"] = 2  # in the middle of trial push 1
    estop = tmp_path / "estop.yaml"
    estop.write_text(yaml.safe_dump(document))
    args = ["trial", "--priors", str(priors), *TRIAL]
    run = subprocess.run([sys.executable, "-m", "pushbot.cli", *args, "--config", str(estop)],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)  # fmt: skip
    last = run.stderr.strip().splitlines()[-1]
    assert run.returncode == 3, run.stderr
    assert last.startswith("pushbot: fault: ") and "emergency stop" in last
    assert "plan push 1" in last and "1 pushes saved" in last
    assert last.endswith("re-run with --resume") and "Traceback" not in run.stderr
    assert indices(trial, "plan", "done") == [0] and indices(trial, "plan", "fault") == [1]
    (target,) = targets(trial)

    # the e-stop released (the plain config), resumed
    assert main([*args, "--config", str(SIM), "--resume"]) == 0
    steps = [r["index"] for r in plan_done(trial)]
    assert steps == list(range(len(steps))) and len(steps) >= 2
    # push 1, stopped part-way: its outcome is where the e-stop left the object, marked
    assert [r["index"] for r in plan_done(trial) if r.get("interrupted")] == [1]
    assert targets(trial) == [target]

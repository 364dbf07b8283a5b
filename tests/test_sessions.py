"""Recorded sessions on the simulated rig, as an operator runs them: collect priors (killed and
resumed, faulted and resumed), a planning trial from them, and the recordings read back."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from pushbot.cli import main
from pushbot.sessions.log import SessionLog
from pushbot.sessions.recording import read_summary

ROOT = Path(__file__).resolve().parents[1]
SIM = ROOT / "configs" / "sim.yaml"


def records(directory: Path) -> list[dict]:
    return [json.loads(line) for line in (directory / "pushes.jsonl").read_text().splitlines()]


def prior_indices(directory: Path, status: str) -> list[int]:
    return [
        r["index"] for r in records(directory) if r["kind"] == "prior" and r["status"] == status
    ]


def config_with(tmp_path: Path, **faults: int) -> Path:
    document = yaml.safe_load(SIM.read_text())
    document["pusher"]["faults"].update(faults)
    path = tmp_path / "faulty.yaml"
    path.write_text(yaml.safe_dump(document))
    return path


@pytest.mark.slow
def test_a_session_killed_mid_push_resumes_losing_and_repeating_nothing(tmp_path):
    out = tmp_path / "session"
    command = [sys.executable, "-m", "pushbot.cli", "collect-priors", "--config", str(SIM),
               "--out", str(out), "--pushes", "6"]  # fmt: skip
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    # kill it in the middle of push 3: started, not yet done
    while time.time() < deadline:
        log = out / "pushes.jsonl"
        if log.exists() and 2 in prior_indices(out, "done") and 3 in prior_indices(out, "started"):
            break
        time.sleep(0.02)
    process.send_signal(signal.SIGKILL)
    process.wait()
    done_before = prior_indices(out, "done")
    under_way = sorted(set(prior_indices(out, "started")) - set(done_before))
    assert done_before[:3] == [0, 1, 2] and len(under_way) <= 1  # (almost always: push 3)

    assert main(["collect-priors", "--config", str(SIM), "--out", str(out), "--resume"]) == 0
    done = [r for r in records(out) if r["kind"] == "prior" and r["status"] == "done"]
    indices = [r["index"] for r in done]
    total = 6 + len(under_way)
    assert indices == sorted(set(indices)) == list(range(total))  # none lost, none repeated
    interrupted = [r["index"] for r in done if r.get("interrupted")]
    assert interrupted == under_way  # the push under way: kept, marked, not used as a prior
    for r in done:
        assert (out / r["after_view"]).exists()
    rows = read_summary(out / "recording.rrd")  # the recording holds every push, rebuilt
    assert [r["index"] for r in rows] == list(range(total))


@pytest.mark.slow
def test_an_arm_fault_stops_the_session_keeps_the_record_and_resume_finishes(tmp_path, capsys):
    out = tmp_path / "session"
    faulty = config_with(tmp_path, error_at_push=3)
    code = main(["collect-priors", "--config", str(faulty), "--out", str(out), "--pushes", "4"])
    err = capsys.readouterr().err.strip().splitlines()[-1]  # after the progress bar
    assert code == 3 and err.startswith("pushbot: fault:")
    assert "fault" in err and "--resume" in err and "2 pushes saved" in err
    assert prior_indices(out, "done") == [0, 1]
    assert [r["index"] for r in records(out) if r["status"] == "fault"] == [2]
    # the operator clears the cause and resumes with the plain config
    assert main(["collect-priors", "--config", str(SIM), "--out", str(out), "--resume"]) == 0
    done = [r for r in records(out) if r["kind"] == "prior" and r["status"] == "done"]
    assert [r["index"] for r in done] == [0, 1, 2, 3, 4]
    assert sum(not r.get("interrupted") for r in done) == 4


@pytest.mark.slow
def test_a_trial_from_a_session_reaches_its_target_and_is_reviewable(
    tmp_path, capsys, prior_session
):
    out = prior_session
    result = tmp_path / "trial.json"
    assert main(["trial", "--config", str(SIM), "--priors", str(out), "--distance", "0.12",
                 "--json", str(result)]) == 0  # fmt: skip
    report = json.loads(result.read_text())
    assert report["success"] and 1 <= report["pushes"] <= 14 and report["final_error_m"] < 0.03
    steps, pending = SessionLog(out / "trial", {"kind": "trial"}, resume=True).pushes("plan")
    assert pending is None
    assert len(steps) == report["pushes"]
    for step in steps:  # predicted and measured per push, in the record
        assert len(step["predicted"]) == 3 and len(step["measured"]) == 3
    capsys.readouterr()
    assert main(["review", report["recording"], "--summary"]) == 0
    table = capsys.readouterr().out
    assert f"{12 + report['pushes']} pushes in" in table and " plan " in table
    rows = read_summary(Path(report["recording"]))
    plan_rows = [r for r in rows if r["phase"] == "plan"]
    assert [r["push"] for r in plan_rows] == list(range(12, 12 + report["pushes"]))
    predicted = np.array([[r["predicted_dx"], r["predicted_dy"]] for r in plan_rows])
    measured = np.array([[r["measured_dx"], r["measured_dy"]] for r in plan_rows])
    assert np.all(np.linalg.norm(predicted - measured, axis=1) < 0.02)  # the model, roughly right
    # how well it predicted, push by push: arrows and each push's error in the recording
    from rerun.chunk import RrdReader

    store = RrdReader(report["recording"]).store()
    entities = {str(c.entity_path): c for c in store.stream()}
    assert "/world/prediction/predicted" in entities and "/world/prediction/measured" in entities
    logged = []
    for chunk in store.stream():
        if str(chunk.entity_path) == "/prediction/error_mm":
            batch = chunk.to_record_batch()
            column = next(n for n in batch.schema.names if n.endswith("scalars"))
            logged += [v[0] for v in batch.column(column).to_pylist()]
    priors, _ = SessionLog(out, {"kind": "priors"}, resume=True).pushes("prior")
    predicted_pushes = [r for r in priors if "predicted" in r] + steps  # priors from the 5th on
    expected = [np.linalg.norm(np.asarray(s["predicted"][:2]) - (np.asarray(s["after_pose"][:2])
                - np.asarray(s["before_pose"][:2]))) * 1000 for s in predicted_pushes]  # fmt: skip
    assert sorted(logged) == pytest.approx(sorted(expected), abs=1e-3)


@pytest.mark.slow
def test_a_trial_with_the_physics_model_reports_and_records_what_it_identified(
    tmp_path, capsys, prior_session
):
    from rerun.chunk import RrdReader

    out = prior_session
    result = tmp_path / "trial.json"
    assert main(["trial", "--config", str(SIM), "--priors", str(out), "--distance", "0.12",
                 "--model", "physics", "--json", str(result)]) == 0  # fmt: skip
    assert "identified: μ_c" in capsys.readouterr().out
    report = json.loads(result.read_text())
    found = report["identified"]
    assert report["success"] and found["mu_contact"] > 0 and found["limit_surface_c_m"] > 0
    assert len(found["pressure_centre_m"]) == 2 and len(found["pressure_centre_std_m"]) == 2
    summary = str(RrdReader(report["recording"]).store().summary())
    for entity in ("/world/pressure_centre", "/mechanics/mu_contact",
                   "/mechanics/limit_surface_c_mm"):  # fmt: skip
        assert entity in summary
    # a checkpoint for the physics model is refused before the rig connects
    assert main(["trial", "--config", str(SIM), "--priors", str(out), "--model", "physics",
                 "--checkpoint", str(tmp_path / "x.pt"), "--out",
                 str(out / "trial-bad")]) == 2  # fmt: skip
    assert "takes no checkpoint" in capsys.readouterr().err
    assert not (out / "trial-bad").exists()


def test_a_recording_reads_back_with_reruns_reader(tmp_path):
    from rerun.chunk import RrdReader

    from pushbot.sessions.recording import Recorder

    recorder = Recorder(tmp_path / "r.rrd", "test")
    record = {"kind": "prior", "index": 0, "before_pose": [0.4, 0.0, 0.0],
              "after_pose": [0.42, 0.01, 0.1], "angle": 0.2, "start": [0.38, 0.0],
              "end": [0.41, 0.0]}  # fmt: skip
    recorder.on_push(record, None)
    recorder.on_message("hello")
    recorder.close()
    summary = str(RrdReader(str(tmp_path / "r.rrd")).store().summary())
    for entity in ("/push/summary", "/outcome/measured/dx_mm", "/log", "/world/table"):
        assert entity in summary
    (row,) = read_summary(tmp_path / "r.rrd")
    assert row["phase"] == "prior" and abs(row["measured_dx"] - 0.02) < 1e-9


@pytest.mark.parametrize(("args", "message"), [
    (["collect-priors", "--config", str(SIM), "--out", "{tmp}/none", "--resume"],
     "no session to resume"),
    (["collect-priors", "--config", str(SIM), "--out", "{tmp}/s", "--pushes", "0"],
     "--pushes must be within"),
    (["trial", "--config", str(SIM), "--priors", "{tmp}/none"], "not a prior-push session"),
    (["review", "{tmp}/missing.rrd", "--summary"], "no such recording"),
    (["review", "{tmp}/bad.rrd", "--summary"], "not a readable rerun recording"),
])  # fmt: skip
def test_bad_session_input_is_one_line(tmp_path, capsys, args, message):
    (tmp_path / "bad.rrd").write_bytes(b"not a recording at all")
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err
    assert not (tmp_path / "s").exists()  # nothing half-made


def test_an_unreachable_target_is_refused_before_anything_moves(tmp_path, capsys):
    from hardware.errors import InvalidInputError
    from pushbot.rig.build import load_rig_config
    from pushbot.sessions.targets import target_from_spec

    for target, message in (("0.9,0.0", "outside the workspace"), ("north", "X,Y")):
        args = ["trial", "--config", str(SIM), "--priors", str(tmp_path / "p"), "--target", target]
        assert main(args) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and "\n" not in err
    assert not (tmp_path / "p").exists()  # refused before any directory or motion
    limits = load_rig_config(SIM).safety
    target = target_from_spec(None, np.array([0.3, -0.12, 0.0]), 0.3, limits, seed=1)
    assert abs(np.linalg.norm(target - [0.3, -0.12]) - 0.3) < 1e-9
    (x0, y0, _), (x1, y1, _) = limits.workspace_min, limits.workspace_max
    assert x0 + 0.05 <= target[0] <= x1 - 0.05 and y0 + 0.05 <= target[1] <= y1 - 0.05
    with pytest.raises(InvalidInputError, match="fits 5 cm inside"):
        target_from_spec(None, np.array([0.4, 0.0, 0.0]), 0.9, limits)


@pytest.mark.slow
def test_a_trial_stopped_before_its_first_push_resumes_to_the_same_target(tmp_path, prior_session):
    from pushbot.model.affordance import AffordancePredictor
    from pushbot.planning.rig_table import RigTable
    from pushbot.rig.build import build_rig
    from pushbot.sessions.runners import trial_session

    priors = prior_session
    rig = build_rig(SIM)
    with rig:  # the map is made and the first push planned, then the run stops (a kill)
        log, trial = trial_session(RigTable(rig), AffordancePredictor.from_checkpoint(), priors,
                                   tmp_path / "trial", None, distance=0.08,
                                   should_continue=lambda: False)  # fmt: skip
    assert trial.steps == 0 and [r["kind"] for r in log.records] == ["target"]
    result = tmp_path / "r.json"
    assert main(["trial", "--config", str(SIM), "--priors", str(priors), "--out",
                 str(tmp_path / "trial"), "--resume", "--json", str(result)]) == 0  # fmt: skip
    report = json.loads(result.read_text())
    assert report["success"] and np.allclose(report["target"], trial.target)
    again = ["trial", "--config", str(SIM), "--priors", str(priors), "--out",
             str(tmp_path / "trial"), "--resume"]  # fmt: skip
    assert main(again) == 2  # a finished trial is not pushed any further


def test_a_log_cut_short_keeps_every_whole_record_and_refuses_corruption(tmp_path):
    from hardware.errors import InvalidInputError

    log = SessionLog(tmp_path / "s", {"kind": "priors"})
    log.append({"kind": "prior", "status": "started", "index": 0})
    log.append({"kind": "prior", "status": "done", "index": 0})
    path = tmp_path / "s" / "pushes.jsonl"
    whole = path.read_bytes()
    path.write_bytes(whole + b'{"kind": "prior", "sta')  # killed mid-write
    assert len(SessionLog(tmp_path / "s", {"kind": "priors"}, resume=True).records) == 2
    assert path.read_bytes() == whole
    path.write_bytes(whole[:-1])  # killed before the newline: the record is whole
    again = SessionLog(tmp_path / "s", {"kind": "priors"}, resume=True)
    assert len(again.records) == 2 and path.read_bytes() == whole
    again.append({"kind": "prior", "status": "started", "index": 1})
    assert len(SessionLog(tmp_path / "s", {"kind": "priors"}, resume=True).records) == 3
    path.write_bytes(b"garbage\n" + whole)
    with pytest.raises(InvalidInputError, match="line 1 is corrupt"):
        SessionLog(tmp_path / "s", {"kind": "priors"}, resume=True)
    for bad in (b"[1, 2]\n", b"\xff\xfe\n"):  # JSON that is no record; not even UTF-8
        path.write_bytes(bad + whole)
        with pytest.raises(InvalidInputError, match="line 1 is corrupt"):
            SessionLog(tmp_path / "s", {"kind": "priors"}, resume=True)


@pytest.mark.slow
def test_a_new_process_that_looked_first_still_continues_the_sessions_frame(tmp_path):
    """A restarted `serve` looks at the table before anything else; resuming the session must
    still restore its tracking frame and, in the stand-in, where the object was."""
    from pushbot.planning.rig_table import RigTable
    from pushbot.rig.build import build_rig
    from pushbot.sessions.runners import collect_priors_session, look

    out = tmp_path / "priors"
    calls = iter([True, True, False])
    with build_rig(SIM) as rig:  # the first run stops after two of its three pushes
        collect_priors_session(RigTable(rig), out, 3, should_continue=lambda: next(calls))
    first_run = [r for r in records(out) if r["status"] == "done"]
    with build_rig(SIM) as rig:  # a fresh process: the object back at its configured start
        table = RigTable(rig)
        look(table)  # the UI's look at start-up
        collect_priors_session(table, out, 3, resume=True)
        placed = rig.scene.object_pose()
    done = [r for r in records(out) if r["kind"] == "prior" and r["status"] == "done"]
    assert [r["index"] for r in done] == [0, 1, 2]
    third = next(r for r in records(out) if r["status"] == "started" and r["index"] == 2)
    last = np.asarray(first_run[-1]["after_pose"])
    # push 2 starts where push 1 left the object, in the same θ frame (no flip, no jump)
    assert np.linalg.norm(np.asarray(third["before_pose"][:2]) - last[:2]) < 0.004
    assert abs(third["before_pose"][2] - last[2]) < np.radians(3)
    # the stand-in put its object back where the first run left it (the fresh process had it at
    # the configured start, 5 cm away), then the third push moved it on by one push (3 cm)
    left = np.asarray(first_run[-1]["sim_pose_after"])
    assert np.allclose(third["sim_pose_before"], left, atol=1e-3)
    assert 0.01 < np.linalg.norm(placed[:2] - left[:2]) < 0.035


def test_a_prior_session_predicts_each_push_from_those_before_it(prior_session):
    from rerun.chunk import RrdReader

    done, _ = SessionLog(prior_session, {"kind": "priors"}, resume=True).pushes("prior")
    predicted = [r for r in done if "predicted" in r]
    assert [r["index"] for r in predicted] == list(range(4, 12))  # from the 5th push on
    errors = [np.linalg.norm(np.asarray(r["predicted"][:2]) - (np.asarray(r["after_pose"][:2])
              - np.asarray(r["before_pose"][:2]))) for r in predicted]  # fmt: skip
    motion = [np.linalg.norm(np.asarray(r["after_pose"][:2]) - np.asarray(r["before_pose"][:2]))
              for r in predicted]  # fmt: skip
    assert np.mean(errors) < 0.5 * np.mean(motion)  # the physics model has learnt the object
    summary = str(RrdReader(str(prior_session / "recording.rrd")).store().summary())
    assert "/world/prediction/predicted" in summary and "/prediction/error_mm" in summary

"""`pushbot dataset import`: a recorded 30-push session of the simulated rig becomes a SimPush
shard that `evaluate prediction --data` reads like simulated data, with the session's outcomes
and the pusher's paths relative to the object kept; bad sessions refused, nothing written."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from pushbot.cli import main
from sim_backend.shards import dataset_info, read_manifest


def _records(session: Path) -> list[dict]:
    started, done = {}, []
    for line in (session / "pushes.jsonl").read_text().splitlines():
        r = json.loads(line)
        if r.get("kind") != "prior":
            continue
        if r["status"] == "started":
            started[r["index"]] = r
        else:
            done.append({**started.pop(r["index"]), **r})
    return done


def test_a_session_becomes_a_shard_with_its_measured_outcomes(long_session_once, tmp_path,
                                                              capsys):  # fmt: skip
    out = tmp_path / "lab"
    assert main(["dataset", "import", str(long_session_once), "--name", "box",
                 "--out", str(out)]) == 0  # fmt: skip
    assert "object 'box', 1 shards, 30 pushes" in capsys.readouterr().out
    manifest = read_manifest(out)
    assert manifest["source"] == "sessions"
    assert manifest["shards"]["box/000"]["rig_config"].endswith("sim.yaml")
    assert dataset_info(out)["pushes"] == 30
    shard = pq.read_table(out / manifest["shards"]["box/000"]["file"]).to_pydict()
    records = _records(long_session_once)
    assert len(records) == 30
    for k, r in enumerate(records):
        before, after = np.array(r["before_pose"]), np.array(r["after_pose"])
        # the outcome: the measured pose change in the object's frame before the push
        c, s = math.cos(before[2]), math.sin(before[2])
        dxy = after[:2] - before[:2]
        expected = [c * dxy[0] + s * dxy[1], -s * dxy[0] + c * dxy[1]]
        assert [shard["dx"][k], shard["dy"][k]] == pytest.approx(expected, abs=1e-9)
        # the pusher's path where it was on the object (a rigid move keeps its distances)
        start = np.array([shard["pusher_start_x"][k], shard["pusher_start_y"][k]])
        centre = np.array([shard["pose_before_x"][k], shard["pose_before_y"][k]])
        assert np.linalg.norm(start - centre) == pytest.approx(
            np.linalg.norm(np.array(r["start"]) - before[:2]), abs=1e-9)
        assert math.isnan(shard["mass"][k])  # the rig does not know it
    # read like simulated data: the physics model beats the prior mean on the test pushes
    report = tmp_path / "report.json"
    assert main(["evaluate", "prediction", "--data", str(out), "--split", "all", "--models",
                 "physics,prior_mean", "--tuples-per-config", "4", "--json", str(report),
                 "--no-progress"]) == 0  # fmt: skip
    models = json.loads(report.read_text())["models"]
    assert models["physics"]["translation_mm"]["mean"] < models["prior_mean"][
        "translation_mm"]["mean"]
    # a second object joins the dataset; the same name again is refused
    assert main(["dataset", "import", str(long_session_once), "--name", "box2",
                 "--out", str(out)]) == 0  # fmt: skip
    assert set(read_manifest(out)["shapes"]) == {"box", "box2"}
    capsys.readouterr()
    assert main(["dataset", "import", str(long_session_once), "--name", "box",
                 "--out", str(out)]) == 2  # fmt: skip
    assert "already" in capsys.readouterr().err


def _broken(session: Path, tmp_path: Path, name: str) -> Path:
    copy = tmp_path / name
    shutil.copytree(session, copy)
    return copy


def test_bad_sessions_are_refused_in_one_line_and_nothing_is_written(long_session_once, tmp_path,
                                                                     capsys):  # fmt: skip
    lines = (long_session_once / "pushes.jsonl").read_text().splitlines(keepends=True)
    short = _broken(long_session_once, tmp_path, "short")
    (short / "pushes.jsonl").write_text("".join(lines[:40]))  # 20 pushes
    stopped = _broken(long_session_once, tmp_path, "stopped")
    last = json.loads(lines[-1])
    (stopped / "pushes.jsonl").write_text(
        "".join(lines[:-1]) + json.dumps({**last, "interrupted": True}) + "\n")
    other = _broken(long_session_once, tmp_path, "other")
    first_view = other / json.loads(lines[0])["before_view"]
    with np.load(first_view) as data:
        arrays = dict(data)
    bar = np.zeros_like(arrays["mask_topdown"])
    bar[100:104, 60:170] = 1  # a long thin bar, not the box
    np.savez(first_view, **{**arrays, "mask_topdown": bar})
    unreadable = _broken(long_session_once, tmp_path, "unreadable")
    (unreadable / json.loads(lines[-2])["before_view"]).write_bytes(b"not a view")
    cases = {
        (tmp_path / "nothing",): "not a session directory",
        (short,): "20 completed pushes",
        (stopped,): "interrupted without an outcome",
        (long_session_once, other): "another object",
        (unreadable,): "unreadable view",
    }
    for sessions, message in cases.items():
        out = tmp_path / "out"
        assert main(["dataset", "import", *map(str, sessions), "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and len(err.splitlines()) == 1, err
        assert not out.exists()
    # an interrupted push may be left out on purpose
    assert main(["dataset", "import", str(stopped), "--drop-interrupted", "--out",
                 str(tmp_path / "out")]) == 2  # 29 pushes left: too few
    assert "29 completed pushes" in capsys.readouterr().err

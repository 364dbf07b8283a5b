"""`pushbot evaluate prediction --sessions`: the paper's §5.4 protocol on a recorded session of
the simulated rig (13 prior pushes: 12 priors, 1 test per draw), every model on the same draws,
with the simulator's truth and perception's own error; bad sessions refused in one line."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from pushbot.cli import main

ROOT = Path(__file__).resolve().parents[1]
MODELS = ["physics", "hybrid", "anp", "knn", "prior_mean"]


@pytest.fixture(scope="module")
def session(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sessions") / "box"
    assert main(["collect-priors", "--config", str(ROOT / "configs" / "sim.yaml"), "--out",
                 str(out), "--pushes", "13"]) == 0  # fmt: skip
    return out


@pytest.mark.slow
def test_a_recorded_session_is_scored_by_every_model_on_the_same_draws(session, tmp_path,
                                                                       capsys):  # fmt: skip
    report_path, table_path = tmp_path / "report.json", tmp_path / "table.md"
    assert main(["evaluate", "prediction", "--sessions", str(session), "--draws", "3",
                 "--json", str(report_path), "--markdown", str(table_path),
                 "--no-progress"]) == 0  # fmt: skip
    printed = capsys.readouterr().out
    report = json.loads(report_path.read_text())
    overall = report["overall"]
    assert report["models"] == MODELS and overall["tests"] == 3  # 13 pushes: 1 test a draw
    assert overall["motion_mm"] > 5  # 3 cm pushes move the box
    rows = overall["models"]
    # the physics model knows the pushes' mechanics; the prior mean only their average
    assert rows["physics"]["translation_mm"] < rows["prior_mean"]["translation_mm"]
    for row in rows.values():
        assert row["translation_ratio"] == pytest.approx(
            row["translation_mm"] / overall["motion_mm"])
        assert "vs_truth_translation_mm" in row  # the simulated rig records its truth
    perception = overall["perception_error"]
    assert perception["pushes"] == 13
    # the target for the camera's cost: <= 1 mm / 1 degree a push on average
    assert perception["translation_mm"] <= 1.0 and perception["rotation_deg"] <= 1.0
    assert table_path.read_text() == printed
    assert all(f"| {m} |" in printed for m in MODELS)
    # the same pushes on the simulator's exact poses: the error is the error against the truth
    exact = tmp_path / "exact.json"
    assert main(["evaluate", "prediction", "--sessions", str(session), "--draws", "3",
                 "--poses", "true", "--json", str(exact), "--no-progress"]) == 0  # fmt: skip
    on_truth = json.loads(exact.read_text())["overall"]
    assert on_truth["tests"] == overall["tests"] and "perception_error" not in on_truth
    for row in on_truth["models"].values():
        assert row["vs_truth_translation_mm"] == pytest.approx(row["translation_mm"])
    # perception's poses cost the physics model little over exact ones here
    assert rows["physics"]["translation_mm"] < 1.5 * on_truth["models"]["physics"][
        "translation_mm"] + 0.5


def test_bad_sessions_are_refused_in_one_line_with_nothing_written(session, tmp_path, capsys):
    report = tmp_path / "report.json"
    args = ["evaluate", "prediction", "--json", str(report), "--no-progress", "--sessions"]
    short = tmp_path / "short"
    shutil.copytree(session, short)
    lines = (short / "pushes.jsonl").read_text().splitlines(keepends=True)
    (short / "pushes.jsonl").write_text("".join(lines[:8]))  # 4 pushes
    writing = tmp_path / "writing"
    shutil.copytree(session, writing)
    (writing / "pushes.jsonl").write_text("".join(lines[:-1]))  # the last push started only
    cut = tmp_path / "cut"
    shutil.copytree(session, cut)
    (cut / "pushes.jsonl").write_text("".join(lines)[:-20])  # a line cut short
    view = tmp_path / "view"
    shutil.copytree(session, view)
    (view / json.loads(lines[-2])["before_view"]).write_bytes(b"not a view")
    cases = {
        tmp_path / "nothing": "not a session directory",
        short: "4 completed pushes; the protocol needs at least 13",
        writing: "a push was started and not done",
        cut: "its last line is unfinished",
        view: "unreadable view",
    }
    for directory, expected in cases.items():
        assert main([*args, str(directory)]) == 2, expected
        error = capsys.readouterr().err.strip()
        assert "\n" not in error and expected in error, error
        assert not report.exists()

"""`pushbot calibrate model-std`: the physics model's std constants chosen on a rig's own
sessions, written to a file that `trial` and `evaluate prediction --sessions` load; a bad file
refused in one line."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from pushbot.cli import main
from pushbot.model import std_calibration
from pushbot.model.physics import StdCalibration


def test_constants_are_chosen_to_cover_the_errors_they_are_given():
    rng = np.random.default_rng(0)
    rms = np.full((4000, 3), 0.001)
    mean = np.abs(rng.normal(0, 0.02, (4000, 3)))
    # 3 mm and 1.7°: three times what the shipped constants say for these fits
    error = rng.normal(0, 1, (4000, 3)) * np.array([0.003, 0.003, 0.03])
    chosen = std_calibration.choose(error, mean, rms)
    w1, w2 = std_calibration.coverage(chosen, error, mean, rms)
    assert 0.60 <= w1 <= 0.76 and 0.90 <= w2 <= 0.98
    shipped = std_calibration.coverage(StdCalibration(), error, mean, rms)
    assert shipped[0] < 0.5  # the shipped constants are too confident for these errors


def test_a_lab_calibrates_the_std_on_its_sessions_and_uses_it(long_session_once, tmp_path,
                                                              capsys):  # fmt: skip
    second = tmp_path / "again"
    shutil.copytree(long_session_once, second)
    out = tmp_path / "std.json"
    assert main(["calibrate", "model-std", "--sessions", str(long_session_once), str(second),
                 "--draws", "2", "--out", str(out), "--json", "--no-progress"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["test_pushes"] == 2 * 2 * 18
    assert 0.5 <= report["chosen"]["within_1sigma"] <= 0.85
    assert "leave_one_session_out" in report
    loaded = std_calibration.read(out)
    assert list(loaded.floor) == pytest.approx(report["chosen"]["constants"]["floor"])
    # the §5.4 evaluation with the file: the physics model's coverage is the chosen one's
    table = tmp_path / "report.json"
    assert main(["evaluate", "prediction", "--sessions", str(long_session_once), "--draws", "2",
                 "--model-std", str(out), "--json", str(table), "--no-progress"]) == 0
    row = json.loads(table.read_text())["overall"]["models"]["physics"]
    assert 0.0 < row["within_1sigma"] <= row["within_2sigma"] <= 1.0


@pytest.mark.parametrize("text, message", [
    ("not json", "unreadable std file"),
    ('{"format": "other"}', "not a physics std file"),
    ('{"format": "pushbot-physics-std", "residual": [1, 1], "relative": [0, 0, 0], '
     '"floor": [0.001, 0.001, 0.01]}', "'residual' must be three"),
    ('{"format": "pushbot-physics-std", "residual": [1, 1, 1], "relative": [0, 0, 0], '
     '"floor": [0, 0.001, 0.01]}', "'floor' must be > 0"),
])  # fmt: skip
def test_a_bad_std_file_is_refused_in_one_line(prior_session, tmp_path, capsys, text, message):
    bad = tmp_path / "std.json"
    bad.write_text(text)
    out = tmp_path / "trial"
    code = main(["trial", "--config", "configs/sim.yaml", "--priors", str(prior_session),
                 "--out", str(out), "--model-std", str(bad)])  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert code == 2 and message in err and len(err.splitlines()) == 1, err
    assert not out.exists()

"""`pushbot hw check` and `pushbot hw move` on the simulated rig, as a user runs them."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from pushbot.cli import main

ROOT = Path(__file__).resolve().parents[1]
SIM = ROOT / "configs" / "sim.yaml"


def test_hw_check_json_on_the_shipped_sim_config():
    run = subprocess.run(
        [sys.executable, "-m", "pushbot.cli", "hw", "check", "--config", "configs/sim.yaml",
         "--json"], cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout)
    camera, pusher = report["camera"], report["pusher"]
    assert (camera["width"], camera["height"]) == (640, 480)
    assert camera["fx"] == 615.0 and camera["cx"] == 319.5 and camera["cy"] == 239.5
    assert 0.98 < camera["depth"]["valid_fraction"] <= 1.0  # 0.5% dropout configured
    assert abs(camera["depth"]["median_m"] - 0.35) < 0.002  # table 0.35 m under the camera
    pose = pusher["tool_pose"]
    # measured by the simulated arm's forward kinematics, at home
    assert [pose["x_m"], pose["y_m"], pose["z_m"]] == pytest.approx([0.3, 0.0, 0.25], abs=1e-5)
    assert pusher["moved"] is False and pusher["estopped"] is False


def test_hw_check_text_says_nothing_moved(capsys):
    assert main(["hw", "check", "--config", str(SIM)]) == 0
    out = capsys.readouterr().out
    assert "640x480" in out and "nothing moved" in out


def test_hw_move_inside_and_outside_the_workspace(capsys):
    assert main(["hw", "move", "--config", str(SIM), "--to", "0.40", "0.05", "0.15", "--yaw",
                 "30", "--json"]) == 0  # fmt: skip
    reached = json.loads(capsys.readouterr().out)["tool_pose"]
    assert [reached["x_m"], reached["y_m"], reached["z_m"]] == pytest.approx([0.4, 0.05, 0.15],
                                                                            abs=1e-5)  # fmt: skip
    assert reached["yaw_deg"] == pytest.approx(30, abs=1e-3)
    assert main(["hw", "move", "--config", str(SIM), "--to", "0.40", "0.05", "0.001"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nothing moved" in err[0] and "below the table clearance" in err[0]
    assert main(["hw", "move", "--config", str(SIM), "--to", "0.4", "0", "0.1", "--speed",
                 "1.0"]) == 2  # fmt: skip
    assert "exceeds the maximum 0.1 m/s" in capsys.readouterr().err


def test_hw_check_reports_an_injected_camera_hang(tmp_path, capsys):
    data = yaml.safe_load(SIM.read_text())
    data["camera"]["faults"]["timeout_after_frames"] = 0
    data["camera"]["timeout_s"] = 0.05
    path = tmp_path / "hang.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["hw", "check", "--config", str(path)]) == 2
    assert "no frame within 0.05 s" in capsys.readouterr().err


def test_hw_check_with_move_goes_home(capsys):
    assert main(["hw", "check", "--config", str(SIM), "--move", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["pusher"]["moved"] is True


def test_lab_config_without_the_sdk_names_the_extra(capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "xarm.wrapper", None)
    assert main(["hw", "check", "--config", str(ROOT / "configs" / "lab.yaml")]) == 2
    assert "pip install 'pushbot[xarm]'" in capsys.readouterr().err

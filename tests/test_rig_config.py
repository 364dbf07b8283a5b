"""Rig configs: the shipped files load; every mistake names the file, the key and the reason."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from hardware.config import RealSenseConfig, SimCameraConfig, XArmConfig, load_rig_config
from hardware.errors import ConfigError
from pushbot.cli import main

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def test_shipped_configs_choose_their_drivers_by_type():
    sim = load_rig_config(CONFIGS / "sim.yaml")
    assert isinstance(sim.camera, SimCameraConfig) and sim.simulated and sim.scene is not None
    lab = load_rig_config(CONFIGS / "lab.yaml")
    assert isinstance(lab.camera, RealSenseConfig) and isinstance(lab.pusher, XArmConfig)
    assert lab.pusher.ip == "192.168.1.185" and not lab.simulated


def edited(tmp_path: Path, change) -> Path:  # noqa: ANN001
    data = yaml.safe_load((CONFIGS / "sim.yaml").read_text())
    change(data)
    path = tmp_path / "rig.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d["camera"].update(focal=600), "camera: unknown key 'focal'"),
        (lambda d: d["pusher"].pop("home"), "pusher.home: missing"),
        (lambda d: d.pop("safety"), "safety: missing section"),
        (lambda d: d.update(extra={}), "unknown section 'extra'"),
        (lambda d: d["camera"].update(type="kinect"), "camera.type: 'kinect' is not one of"),
        (lambda d: d["camera"].update(width="wide"), "camera.width: expected an integer"),
        (lambda d: d["camera"].update(dropout=1.5), "camera.dropout: must be within"),
        (lambda d: d["safety"].update(max_speed=-1),
         "safety.max_speed: must be within (0, 1.0] m/s"),
        (lambda d: d["safety"].update(workspace_min=[0.1, 0.2]),
         "safety.workspace_min: expected 3 values, got 2"),
        (lambda d: d["safety"].update(workspace_max=[0.1, 0.3, 0.4]),
         "safety.workspace_max: x maximum 0.1 is not above minimum 0.2"),
        (lambda d: d["pusher"]["home"].update(xyz=[0.9, 0.0, 0.25]),
         "pusher.home: target x = 0.9000 m is outside the workspace"),
        (lambda d: d["pusher"].update(travel_speed=0.5),
         "pusher.travel_speed: speed 0.5000 m/s exceeds the maximum"),
        (lambda d: d["pusher"]["faults"].update(error_at_push=0),
         "pusher.faults.error_at_push: pushes are counted from 1"),
        (lambda d: d["pusher"].update(type="xarm", ip="10.0.0.1", faults=None) or
         d["pusher"].pop("faults"), "a rig is either all simulated or all real"),
        (lambda d: d["camera"].update(mount="ceiling"), "camera.mount: 'ceiling' is not one of"),
        (lambda d: d["camera"].update(type=[1]), "camera.type: [1] is not one of"),
        (lambda d: d["safety"].update(table_z=10**400), "safety.table_z: 1000000000"),
        (lambda d: d["scene"].update(mass=-1.0), "scene.mass: must be within 0.01..10 kg"),
        (lambda d: d["camera"].update(cx=1e9), "camera.cx: must lie within the image"),
        (lambda d: d["pusher"]["home"].update(yaw_deg=1e308), "pusher.home.yaw_deg: must be"),
    ],
)  # fmt: skip
def test_mistakes_name_file_key_and_reason(tmp_path, change, message):
    path = edited(tmp_path, change)
    with pytest.raises(ConfigError) as err:
        load_rig_config(path)
    assert str(path) in str(err.value) and message in str(err.value)


def test_unreadable_files(tmp_path):
    with pytest.raises(ConfigError, match="no such config file"):
        load_rig_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("camera: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML at line"):
        load_rig_config(bad)
    bad.write_text("- a list\n")
    with pytest.raises(ConfigError, match="expected a mapping of sections"):
        load_rig_config(bad)


def test_cli_reports_a_bad_config_in_one_line(tmp_path, capsys):
    path = edited(tmp_path, lambda d: d["safety"].update(table_clearance="high"))
    assert main(["hw", "check", "--config", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "safety.table_clearance: expected a number" in err

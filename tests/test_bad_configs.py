"""The fuzzed rig configs in `tests/data/bad_configs/`: each refused in one clear line, or legal.

A refused file raises exactly one `ConfigError` whose one-line message starts with the file's path
and then the key (or, for a file that is not YAML at all, the reason). The `!!python/object` file
is refused by the safe loader without running anything. At the CLI, `pushbot hw check` turns a
bad file into exit code 2 and one line on stderr.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from hardware.config import RigConfig
from hardware.errors import ConfigError, PushbotError

# hardware.config.load_rig_config, re-exported where the simulator's device types are registered.
from pushbot.rig.build import build_rig, load_rig_config

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "bad_configs"

#: File -> what its message says right after "<path>: " (the key, then the reason).
BAD: dict[str, str] = {
    "bigint_float.yaml": "safety.table_z: ",
    "bigint_speed.yaml": "pusher.travel_speed: ",
    "clearance_big.yaml": "safety.table_clearance: ",
    "cx_huge.yaml": "camera.cx: ",
    "error_code0.yaml": "pusher.faults.error_code: ",
    "faults_null.yaml": "camera.faults: expected a mapping",
    "friction_neg.yaml": "scene.surface_friction: ",
    "inertia.yaml": "scene.contact_friction: ",
    "mass_huge.yaml": "scene.mass: ",
    "mass_neg.yaml": "scene.mass: ",
    "mass_zero.yaml": "scene.mass: ",
    "mount_pose_str.yaml": "camera.T_mount_camera: expected a mapping",
    "near_far_huge.yaml": "camera.near: must satisfy 0 < near < far",  # far = 1e300
    "raw_anchor_bomb.yaml": "unknown section 'a'",
    "raw_binary.yaml": "cannot read config",
    "raw_date.yaml": "pusher: missing section",  # only a camera section (with a date seed)
    "raw_python_tag.yaml": "not valid YAML at line 1",
    "raw_set.yaml": "pusher: missing section",  # camera is a !!set; pusher is checked first
    "raw_tabs.yaml": "not valid YAML at line 2",
    "rpy_big.yaml": "camera.T_mount_camera.rpy_deg: ",
    "scene_null.yaml": "scene: expected a mapping",
    "scene_pose_far.yaml": "scene.pose: ",
    "section_int_key.yaml": "camera: unknown key 3",
    "seed_big.yaml": "camera.seed: ",
    "seed_neg.yaml": "camera.seed: ",
    "table_z_neg_big.yaml": "safety.table_z: ",
    "timeout_frames_bigint.yaml": "camera.faults.timeout_after_frames: ",
    "timeout_tiny.yaml": "camera.timeout_s: ",
    "tool_pose_yaml_date.yaml": "pusher: unknown key 'ip'",
    "top_int_key.yaml": "unknown section 1",
    "type_dict.yaml": "pusher.type: ",
    "type_list.yaml": "camera.type: ",
    "width_small_fx.yaml": "camera.fx: ",
    "ws_huge.yaml": "safety.workspace_min: ",
    "xyz_nan_str.yaml": "pusher.home.xyz[0]: expected a number",
    "yaw_big.yaml": "pusher.home.yaw_deg: ",
}

#: Files the config loader accepts, and why that is right.
LEGAL: dict[str, str] = {
    "home_unreachable_in_box.yaml": "home (1.9 m) is inside a box stretched to 2 m; the loader "
    "checks the box, the arm refuses the unreachable home when it connects",
    "shape_bad.yaml": "scene.shape 'nope': hardware does not know the shape library; building "
    "the simulated rig refuses it",
    "tip_radius_big.yaml": "tip_radius 0.05 m is the upper bound, inclusive",
    "tool_len0.yaml": "tool_length 0 (the pusher tip at the flange) is allowed",
}


def test_every_file_is_classified() -> None:
    files = {p.name for p in DATA.glob("*.yaml")}
    assert files, f"no configs in {DATA}"
    assert not set(BAD) & set(LEGAL)
    assert files == set(BAD) | set(LEGAL), (
        f"unclassified: {sorted(files - set(BAD) - set(LEGAL))}, "
        f"missing: {sorted(set(BAD) | set(LEGAL) - files)}"
    )


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_config_gives_one_clear_error(name: str) -> None:
    path = DATA / name
    with pytest.raises(ConfigError) as err:
        load_rig_config(path)
    message = str(err.value)
    assert isinstance(err.value, PushbotError)
    assert "\n" not in message, message
    assert message.startswith(f"{path}: {BAD[name]}"), message
    assert len(message) < 400, message  # big numbers are shortened, not printed in full


@pytest.mark.parametrize("name", sorted(LEGAL))
def test_legal_config_loads(name: str) -> None:
    rig = load_rig_config(DATA / name)
    assert isinstance(rig, RigConfig)
    assert rig.source == DATA / name


def test_legal_but_unbuildable_configs_fail_in_one_line() -> None:
    shape = DATA / "shape_bad.yaml"
    with pytest.raises(ConfigError) as err:
        build_rig(shape)
    assert "\n" not in str(err.value)
    assert str(err.value).startswith(f"{shape}: scene.shape: unknown shape 'nope'")

    home = DATA / "home_unreachable_in_box.yaml"
    with pytest.raises(PushbotError) as err:
        with build_rig(home):
            pass
    assert "\n" not in str(err.value) and "out of reach" in str(err.value)


def test_python_object_tag_is_refused_without_running_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    shipped = DATA / "raw_python_tag.yaml"
    assert "!!python/object:os.system" in shipped.read_text()
    calls: list[object] = []
    monkeypatch.setattr(os, "system", lambda *a, **k: calls.append(a) or 0)
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_rig_config(shipped)
    assert calls == []

    # A payload whose execution would leave a trace: it must not appear.
    marker = tmp_path / "payload-ran"
    payload = tmp_path / "payload.yaml"
    payload.write_text(f"camera: !!python/object/apply:os.mkdir [{str(marker)!r}]\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_rig_config(payload)
    assert not marker.exists()


# One of each kind of mistake: not YAML, unsafe YAML, unknown section, bad value, wrong type,
# and a file the loader accepts but the rig cannot be built from.
CLI_CASES = [
    "raw_binary.yaml",
    "raw_python_tag.yaml",
    "raw_tabs.yaml",
    "raw_anchor_bomb.yaml",
    "mass_neg.yaml",
    "xyz_nan_str.yaml",
    "type_dict.yaml",
    "shape_bad.yaml",
]


@pytest.mark.parametrize("name", CLI_CASES)
def test_cli_hw_check_refuses_a_bad_config_in_one_line(name: str) -> None:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    path = DATA / name
    run = subprocess.run(
        [sys.executable, "-m", "pushbot.cli", "hw", "check", "--config", str(path)],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    err = run.stderr.strip()
    assert run.returncode == 2, run.stderr
    assert err.count("\n") == 0, err
    assert str(path) in err and "Traceback" not in err, err

"""Issue 18's motion rules on the simulated rig and the SDK fakes: push and approach heights
from the object's measured height, and no run on a real camera's guessed mount."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from fakes import fake_realsense, fake_xarm

from hardware.config import HomeConfig, PusherConfig
from hardware.safety import SafetyLimits
from pushbot.cli import main
from pushbot.errors import ObjectUnfitError
from pushbot.planning.rig_table import STANDOFF_M, RigTable
from pushbot.planning.trial import plan_prior
from pushbot.rig.build import build_rig, camera_mount, load_rig_config
from pushbot.rig.heights import TOP_MARGIN_M, push_heights
from pushbot.ui.panel import calibration
from sim_backend.bullet import p

ROOT = Path(__file__).resolve().parents[1]
LIMITS = SafetyLimits((0.2, -0.25, 0.0), (0.6, 0.25, 0.3), table_z=0.0, table_clearance=0.008)
PUSHER = PusherConfig(home=HomeConfig((0.3, 0.0, 0.25)), tip_radius=0.00475, tip_length=0.09)


def sim_config(tmp_path: Path, height: float) -> Path:
    """configs/sim.yaml with an object of `height` (m)."""
    data = yaml.safe_load((ROOT / "configs" / "sim.yaml").read_text())
    data["scene"]["height"] = height
    path = tmp_path / f"sim-{height * 1000:.0f}mm.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_heights_follow_the_object():
    """A SimPush object (2 cm) is pushed at half its height; a tall one low, but high enough
    for the tool to clear its top; the approach always clears the top."""
    flat = push_heights(0.022, PUSHER, LIMITS)
    assert flat.push == pytest.approx(0.011)
    assert flat.approach == pytest.approx(0.022 + 0.00475 + 0.02)
    tall = push_heights(0.12, PUSHER, LIMITS)
    assert tall.push + PUSHER.tip_length >= 0.12 + LIMITS.object_clearance - 1e-9
    assert tall.push <= 0.12 / 2 and tall.approach - PUSHER.tip_radius >= 0.14 - 1e-9
    low = push_heights(0.012, PUSHER, LIMITS)  # the lowest a tip stays above the clearance
    assert LIMITS.table_clearance <= low.push <= 0.012 - TOP_MARGIN_M


@pytest.mark.parametrize(
    ("height", "pusher", "why"),
    [
        (0.005, PUSHER, "too flat for this pusher"),
        (0.011 - 1e-4, PUSHER, "too flat"),
        (0.12, replace(PUSHER, tip_length=0.05), "too tall for this pusher"),
        (0.29, replace(PUSHER, tip_length=0.3), "too tall for the workspace"),
    ],
)
def test_unfit_objects_are_refused_in_one_line(height, pusher, why):
    with pytest.raises(ObjectUnfitError, match=why) as caught:
        push_heights(height, pusher, LIMITS)
    assert "\n" not in str(caught.value) and f"{height * 1000:.0f} mm tall" in str(caught.value)


def test_a_5_mm_object_is_refused_before_any_push(tmp_path, capsys):
    """On the simulated rig: seen by perception, refused for the pusher, nothing pushed and no
    session left behind."""
    config = sim_config(tmp_path, 0.005)
    rig = build_rig(config)
    with rig:
        table = RigTable(rig)
        with pytest.raises(ObjectUnfitError, match="too flat"):
            table.observe()
        assert table.last_perception.height_m == pytest.approx(0.005 + 0.0019, abs=1e-3)
        assert rig.pusher._inner.push_count == 0
    out = tmp_path / "session"
    assert main(["collect-priors", "--config", str(config), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "too flat" in err[0] and "nothing was pushed" in err[0]
    assert not out.exists()


@pytest.mark.slow
def test_a_12_cm_object_is_pushed_below_half_its_height_and_the_tool_clears_it(tmp_path):
    """Every simulation step of a push is watched: the tip never dips below the push height,
    and wherever it is below the approach height the tool above it (tip_length higher) clears
    the object's top by the clearance; the object moves and stays upright."""
    rig = build_rig(sim_config(tmp_path, 0.12))
    limits = rig.config.safety
    with rig:
        table = RigTable(rig)
        view = table.observe()
        heights = table.heights
        assert heights.object_height == pytest.approx(0.12 + 0.0019, abs=2e-3)
        assert heights.push <= heights.object_height / 2
        tips: list[float] = []
        rig.scene.step_listeners.append(lambda: tips.append(rig.pusher.tool_pose().z))
        before = rig.scene.object_pose()
        prior = plan_prior(view, np.random.default_rng(0), table.reach_box())
        table.push(prior.contact, prior.normal, prior.angle, 0.03)
        rig.scene.step_listeners.clear()
        _, orientation = p.getBasePositionAndOrientation(rig.scene.world.body,
                                                         physicsClientId=rig.scene.client)
        roll, pitch, _ = p.getEulerFromQuaternion(orientation)
        moved = np.linalg.norm(rig.scene.object_pose()[:2] - before[:2])
    top = heights.object_height
    tips_a = np.array(tips) - limits.table_z
    assert tips_a.min() >= heights.push - 1e-3
    below = tips_a[tips_a < heights.approach - 1e-3]
    assert len(below) > 100  # the push itself
    assert (below + rig.config.pusher.tip_length).min() >= top + limits.object_clearance - 1e-3
    assert moved > 0.005 and max(abs(roll), abs(pitch)) < math.radians(3)


def lab_config(tmp_path: Path, handeye: str = "") -> Path:
    data = yaml.safe_load((ROOT / "configs" / "lab.yaml").read_text())
    data["camera"]["handeye"] = handeye
    path = tmp_path / "lab.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("command", ["collect-priors", "trial", "serve"])
def test_a_real_camera_without_hand_eye_is_refused_before_anything_connects(
    tmp_path, capsys, monkeypatch, command
):
    fake = fake_xarm.install(monkeypatch)
    fake_realsense.install(monkeypatch)
    out = tmp_path / "session"
    args = [command, "--config", str(lab_config(tmp_path))]
    if command != "serve":  # serve's --out is made when parsed
        args += ["--out", str(out)]
    if command == "trial":
        args += ["--priors", str(tmp_path / "priors")]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "camera.handeye is not set" in err[0] and "--nominal-mount" in err[0]
    assert not out.exists() and fake.instances == []  # the arm was not even connected


@pytest.mark.slow
def test_nominal_mount_is_the_operators_choice_and_is_recorded(tmp_path, monkeypatch):
    """With --nominal-mount the session runs (here it finds no object in the fake camera's flat
    frames: a device-side fault, exit 3) and its file says the mount was a guess."""
    fake_xarm.install(monkeypatch)
    fake_realsense.install(monkeypatch)
    out = tmp_path / "session"
    code = main(["collect-priors", "--config", str(lab_config(tmp_path)), "--out", str(out),
                 "--nominal-mount", "--pushes", "1"])  # fmt: skip
    assert code == 3
    meta = json.loads((out / "session.json").read_text())
    assert meta["camera_mount"].startswith("NOMINAL") and "not calibrated" in meta["camera_mount"]


def test_the_ui_shows_where_the_camera_pose_comes_from(tmp_path):
    lab = load_rig_config(lab_config(tmp_path))
    nominal = camera_mount(lab, nominal_mount=True)

    class Op:
        mount = nominal

    assert calibration(Op()) == f"**{nominal}**"  # bold: a guess
    Op.mount = camera_mount(load_rig_config(ROOT / "configs" / "sim.yaml"))
    assert calibration(Op()).startswith("simulated")
    handeye = tmp_path / "handeye.yaml"
    assert camera_mount(load_rig_config(lab_config(tmp_path, str(handeye)))).startswith(
        "hand-eye calibration"
    )


def test_on_a_tilted_table_heights_count_from_its_highest_point_under_the_tool():
    """A table 1° off level is 7 mm higher at x = 0.4 m than under the base: the push height
    counts from the plane under the push line, the approach from the plane under the object."""
    from types import SimpleNamespace

    from calibration.pointcloud import table_frame
    from hardware.types import ToolPose
    from pushbot.rig.heights import PushHeights

    sent = []
    pusher = SimpleNamespace(home_pose=ToolPose.pointing_down(0.3, 0.0, 0.25), travel_speed=0.05,
                             push=sent.append)  # fmt: skip
    rig = SimpleNamespace(config=load_rig_config(ROOT / "configs" / "sim.yaml"), pusher=pusher)
    table = RigTable(rig)
    tilt = math.radians(1.0)
    normal = np.array([-math.sin(tilt), 0.0, math.cos(tilt)])  # rising with x
    table.T_world_table = table_frame(normal, 0.0)
    table.heights = PushHeights(0.03, 0.012, 0.055)
    table.last_perception = SimpleNamespace(pose=np.array([0.45, 0.0, 0.0]), extent_m=(0.1, 0.08),
                                            others=[])  # fmt: skip
    table.push(np.array([0.4, 0.0]), np.array([1.0, 0.0]), 0.0, 0.03)
    (command,) = sent

    def plane_z(x: float) -> float:  # the plane's height at base x (it rises with x)
        return x * math.tan(tilt)

    assert plane_z(0.4) > 0.0069
    under_line = max(plane_z(command.start[0]), plane_z(command.end[0]))
    assert command.push_z == pytest.approx(under_line + 0.012, abs=2e-4)
    far_edge = 0.45 + math.hypot(0.1, 0.08) / 2
    assert command.approach_z >= plane_z(far_edge) + 0.055 - 2e-4
    # the tip comes down 1 cm further back than the dataset's path, which then follows unchanged
    from pushbot.model.affordance import make_actions

    path = make_actions(np.array([[0.4, 0.0]]), np.array([[1.0, 0.0]]), np.array([0.0]), 0.03)
    dataset_length = float(np.linalg.norm(path.ends[0] - path.starts[0]))
    assert command.length == pytest.approx(dataset_length + STANDOFF_M, abs=1e-4)

"""Issue 28 (part 5): once perception has fitted the table plane, the safety layer's floor is
that plane, on simulated tables raised and tilted in the robot's base frame (real pybullet,
real perception); a plane that disagrees with the config's `table_z` is refused."""

from __future__ import annotations

import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from support import write_sim_config

from hardware.errors import ConfigError, SafetyError, TablePlaneError
from hardware.safety import SafetyLimits, TablePlane
from hardware.types import PushCommand, ToolPose
from pushbot.cli import main
from pushbot.planning.rig_table import RigTable
from pushbot.planning.trial import plan_prior
from pushbot.rig.build import build_rig, load_rig_config

ROOT = Path(__file__).resolve().parents[1]
CLEARANCE = 0.008  # configs/sim.yaml's table_clearance, above its table_z = 0
TIP = 0.00475  # configs/sim.yaml's pusher.tip_radius
RAISED = 0.015  # the raised table: 15 mm above table_z, within the 20 mm tolerance
TILT_DEG = 1.5
#: The tilted table rises towards +x about x = 0.4 m (the workspace's middle): 5.2 mm below
#: table_z at x = 0.2 m, 5.2 mm above at x = 0.6 m.
TILT_Z = -0.4 * math.tan(math.radians(TILT_DEG))


def sim_rig(tmp_path: Path, **table: float):
    """configs/sim.yaml's rig with its table at `scene.table` (z, tilt_deg, rise_towards_deg)."""
    return build_rig(write_sim_config(tmp_path / "sim.yaml", table=table))


def free_push(x: float, y: float, push_z: float) -> PushCommand:
    """A 3 cm push along +x at `push_z`, away from the object (at (0.42, 0), 10 x 8 cm)."""
    return PushCommand(start=(x, y), end=(x + 0.03, y), push_z=push_z, approach_z=0.08,
                       speed=0.02, travel_speed=0.05)  # fmt: skip


def plane_height_in(message: str) -> float:
    """The fitted plane's height under the tip that a refusal names (m)."""
    found = re.search(r"the fitted table plane's (-?[0-9.]+) m under the tip \+ 0\.008 m", message)
    assert found, message
    return float(found.group(1))


def test_the_floor_is_the_planes_highest_point_under_the_tip():
    limits = SafetyLimits((0.2, -0.25, 0.0), (0.6, 0.25, 0.3), table_z=0.0)
    slope = math.tan(math.radians(2.0))
    normal = (-math.sin(math.radians(2.0)), 0.0, math.cos(math.radians(2.0)))  # rises along +x
    plane = TablePlane((0.4, 0.0, 0.003), normal, TIP)
    assert plane.height(0.5, 0.1) == pytest.approx(0.003 + 0.1 * slope)
    assert limits.floor_at(0.5, 0.1) == pytest.approx(CLEARANCE)  # no plane: the config's
    assert limits.floor_at(0.5, 0.1, plane) == pytest.approx(0.003 + (0.1 + TIP) * slope
                                                             + CLEARANCE)  # fmt: skip
    # a normal given pointing down is the same plane
    flipped = TablePlane((0.4, 0.0, 0.003), tuple(-v for v in normal), TIP)
    assert flipped.highest_under(0.5, 0.1) == pytest.approx(plane.highest_under(0.5, 0.1))
    assert math.degrees(plane.tilt) == pytest.approx(2.0)
    # the tolerance is a config key: 10 mm refuses what the default 20 mm takes
    raised = TablePlane((0.0, 0.0, 0.015), (0.0, 0.0, 1.0), TIP)
    assert limits.plane_problem(raised) is None
    tight = replace(limits, table_plane_tolerance=0.01).plane_problem(raised)
    assert "15.0 mm above the config's table_z (0.0 m)" in tight
    assert "more than table_plane_tolerance (10 mm)" in tight
    with pytest.raises(SafetyError, match="tilted 40.0°"):
        TablePlane((0.0, 0.0, 0.0), (math.sin(0.698), 0.0, math.cos(0.698)), TIP)
    with pytest.raises(SafetyError, match="finite"):
        TablePlane.from_transform(np.full((4, 4), np.nan), TIP)


@pytest.mark.parametrize(
    ("section", "value", "why"),
    [
        ("safety", {"table_plane_tolerance": 0.5}, "safety.table_plane_tolerance: must be within "
                                                   "0.001..0.1 m"),
        ("safety", {"table_plane_tolerance": "2 cm"}, "safety.table_plane_tolerance: expected a "
                                                      "number"),
        ("scene", {"table": {"tilt_deg": 20}}, "scene.table.tilt_deg: must be within 0..10°"),
        ("scene", {"table": {"z": 0.01, "height": 1}}, "scene.table: unknown key 'height'"),
    ],
)  # fmt: skip
def test_the_new_keys_load_strictly(tmp_path, section, value, why):
    data = yaml.safe_load((ROOT / "configs" / "sim.yaml").read_text())
    data[section].update(value)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as caught:
        load_rig_config(path)
    assert why in str(caught.value) and "\n" not in str(caught.value)
    assert load_rig_config(ROOT / "configs" / "sim.yaml").safety.table_plane_tolerance == 0.02


def test_on_a_raised_table_the_floor_follows_the_fitted_plane(tmp_path):
    """A 15 mm higher table: before a look the config's floor (8 mm) would let the tip's centre
    3 mm into the table; once a look has fitted the plane, that push is refused with nothing
    moved, and one above the plane + clearance is made."""
    rig = sim_rig(tmp_path, z=RAISED)
    with rig:
        assert rig.pusher.table_plane is None
        assert rig.pusher.floor_at(0.3, 0.15) == pytest.approx(CLEARANCE)
        low = free_push(0.30, 0.15, push_z=0.012)  # the table's surface is at 0.015
        assert rig.config.safety.push_problem(low, rig.pusher.tool_pose()) is None

        table = RigTable(rig)
        table.observe()
        plane = rig.pusher.table_plane
        assert plane is not None and math.degrees(plane.tilt) < 0.1
        assert plane.height(0.42, 0.0) == pytest.approx(RAISED, abs=1e-3)
        for x, y in ((0.2, -0.25), (0.6, 0.25), (0.3, 0.15)):
            assert rig.pusher.floor_at(x, y) == pytest.approx(RAISED + CLEARANCE, abs=1e-3)

        tool, time, box = rig.pusher.tool_pose(), rig.scene.time, rig.scene.object_pose()
        with pytest.raises(SafetyError) as caught:
            rig.pusher.push(low)
        message = str(caught.value)
        assert message.startswith("refused, nothing moved: descend: target z = 0.0120 m is below")
        assert plane_height_in(message) == pytest.approx(RAISED, abs=1e-3)
        assert "\n" not in message
        assert rig.pusher.tool_pose() == tool and rig.scene.time == time
        assert rig.pusher._inner.push_count == 0

        floor = rig.pusher.floor_at(0.30, 0.15)
        done = rig.pusher.push(free_push(0.30, 0.15, push_z=floor + 0.001))
        assert rig.pusher._inner.push_count == 1
        assert done.tool_after.position == pytest.approx([0.33, 0.15, 0.08], abs=1e-3)
        assert rig.scene.object_pose() == pytest.approx(box, abs=1e-4)  # it pushed thin air


def test_on_a_tilted_table_the_high_side_is_refused_at_the_configs_floor(tmp_path):
    """A table tilted 1.5° (rising along +x): a push at the config's floor height is refused on
    the high side once the plane is registered, and made on the low side."""
    rig = sim_rig(tmp_path, z=TILT_Z, tilt_deg=TILT_DEG)
    with rig:
        at_config_floor = CLEARANCE + 0.001
        high, low = free_push(0.55, 0.18, at_config_floor), free_push(0.24, 0.18, at_config_floor)
        assert rig.config.safety.push_problem(high, rig.pusher.tool_pose()) is None

        RigTable(rig).observe()
        plane = rig.pusher.table_plane
        assert math.degrees(plane.tilt) == pytest.approx(TILT_DEG, abs=0.1)
        rise = rig.pusher.floor_at(0.6, 0.0) - rig.pusher.floor_at(0.2, 0.0)
        assert rise == pytest.approx(0.4 * math.tan(math.radians(TILT_DEG)), abs=5e-4)
        high_floor = rig.pusher.floor_at(0.55, 0.18)
        # the table 3.9 mm above table_z there, and the rise over the tip's radius
        expected = (0.55 - 0.4 + TIP) * math.tan(math.radians(TILT_DEG)) + CLEARANCE
        assert high_floor == pytest.approx(expected, abs=1e-3) and high_floor > at_config_floor

        tool, time = rig.pusher.tool_pose(), rig.scene.time
        with pytest.raises(SafetyError, match="descend: target z = 0.0090 m is below") as caught:
            rig.pusher.push(high)
        assert plane_height_in(str(caught.value)) == pytest.approx(high_floor - CLEARANCE, abs=1e-4)
        assert rig.pusher.tool_pose() == tool and rig.scene.time == time
        assert rig.pusher._inner.push_count == 0
        assert rig.pusher.floor_at(0.24, 0.18) < at_config_floor - 0.003  # the low side
        rig.pusher.push(low)
        assert rig.pusher._inner.push_count == 1


def test_a_plane_off_the_config_is_refused_before_any_push(tmp_path, capsys):
    """A table 4 cm above the config's table_z (a wrong table_z or camera calibration): the
    first look refuses it in one line that says what to check; nothing is pushed."""
    rig = sim_rig(tmp_path, z=0.04)
    with rig:
        box = rig.scene.object_pose()
        table = RigTable(rig)
        with pytest.raises(TablePlaneError) as caught:
            table.observe()
        message = str(caught.value)
        assert message.startswith("table plane refused, nothing moved: the fitted table plane is")
        off = float(re.search(r"plane is ([0-9.]+) mm above the config's table_z", message)[1])
        assert off == pytest.approx(40.0, abs=1.0)
        assert "more than table_plane_tolerance (20 mm)" in message
        assert "check safety.table_z in the rig config, or the camera's calibration" in message
        assert "\n" not in message
        assert rig.pusher.table_plane is None and table.T_world_table is None
        assert table.heights is None and rig.pusher._inner.push_count == 0
        # the look pose is the only motion: the arm is where the look took it
        look = table._look_pose()
        assert rig.pusher.tool_pose().position == pytest.approx(look.position, abs=1e-3)
        assert rig.scene.object_pose() == pytest.approx(box, abs=1e-4)
    out = tmp_path / "session"
    config = write_sim_config(tmp_path / "raised-4cm.yaml", table={"z": 0.04})
    code = main(["collect-priors", "--config", str(config), "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err  # bad input (config or calibration), not a fault
    assert "table plane refused" in err[0] and "nothing was pushed" in err[0]
    assert not out.exists()  # nothing left behind


def test_a_rig_table_look_registers_the_plane_and_pushes_above_it(tmp_path):
    """End to end on the 15 mm higher table: the look registers its fitted plane with the
    safety layer, and the trial's push (heights from that plane) passes it; every simulation
    step of the push keeps the tip above the plane's floor."""
    rig = sim_rig(tmp_path, z=RAISED)
    with rig:
        table = RigTable(rig)
        view = table.observe()
        plane = rig.pusher.table_plane
        assert plane.point == pytest.approx(tuple(table.T_world_table[:3, 3]))
        assert rig.pusher.floor_at(0.42, 0.0) == pytest.approx(RAISED + CLEARANCE, abs=1e-3)
        tips: list[ToolPose] = []
        rig.scene.step_listeners.append(lambda: tips.append(rig.pusher.tool_pose()))
        before = rig.scene.object_pose()
        prior = plan_prior(view, np.random.default_rng(0), table.reach_box())
        table.push(prior.contact, prior.normal, prior.angle, 0.03)
        rig.scene.step_listeners.clear()
        moved = np.linalg.norm(rig.scene.object_pose()[:2] - before[:2])
    above = [t.z - rig.pusher.floor_at(t.x, t.y) for t in tips]
    assert min(above) >= -1e-3  # the arm's measured pose: IK noise within the 1 mm slack
    lowest = min(t.z for t in tips)
    assert lowest == pytest.approx(RAISED + table.heights.push, abs=1.5e-3)
    assert moved > 0.005

"""The xArm driver against a fake SDK: units, call order, codes, e-stop and recovery."""

from __future__ import annotations

import math
import threading
import time
from dataclasses import replace

import pytest
from fakes import fake_xarm
from support import wait_for

from hardware.config import HomeConfig, XArmConfig
from hardware.errors import (
    DependencyError,
    EmergencyStopError,
    InvalidInputError,
    MotionStoppedError,
    NotConnectedError,
    PusherError,
)
from hardware.safety import SafetyLimits
from hardware.types import PushCommand, ToolPose
from hardware.xarm import XArmPusher

LIMITS = SafetyLimits((0.15, -0.3, 0.0), (0.65, 0.3, 0.4), table_z=0.0, table_clearance=0.008,
                      max_speed=0.1, max_push_length=0.1)  # fmt: skip
CONFIG = XArmConfig(home=HomeConfig((0.3, 0.0, 0.25)), ip="10.0.0.5", tool_length=0.12)


def connected(monkeypatch: pytest.MonkeyPatch, **inject: object) -> tuple[XArmPusher, object]:
    fake = fake_xarm.install(monkeypatch, **inject)
    arm = XArmPusher(CONFIG, LIMITS)
    arm.connect()
    return arm, fake.instances[-1]


def test_bring_up_order_and_controller_limits_in_sdk_units(monkeypatch):
    arm, sdk = connected(monkeypatch)
    names = sdk.names()
    assert names[0] == "__init__" and sdk.port == "10.0.0.5"
    assert sdk.calls[0][2]["is_radian"] is False
    order = ["get_reduced_states", "motion_enable", "set_mode", "set_state", "set_tcp_offset",
             "set_collision_sensitivity", "set_tcp_maxacc", "set_reduced_tcp_boundary",
             "set_reduced_max_tcp_speed", "set_fence_mode", "set_reduced_mode"]  # fmt: skip
    positions = [names.index(n) for n in order]
    assert positions == sorted(positions)
    assert names[-2:] == ["set_mode", "set_state"]  # ready again after the configuration
    assert sdk.last("set_tcp_offset")[0][0] == [0, 0, 120.0, 0, 0, 0]
    # [x_max, x_min, y_max, y_min, z_max, z_min] in mm; z_min is the table clearance
    assert sdk.last("set_reduced_tcp_boundary")[0][0] == [650, 150, 300, -300, 400, 8]
    assert sdk.last("set_reduced_max_tcp_speed")[0][0] == pytest.approx(100.0)
    assert sdk.last("set_reduced_mode")[0][0] is True
    assert sdk.last("set_collision_sensitivity")[0][0] == 3  # the config's default
    assert sdk.last("set_tcp_maxacc")[0][0] == pytest.approx(500.0)  # 0.5 m/s² in mm/s²
    assert sdk.state == 0 and arm.is_connected


def test_moves_convert_to_mm_and_degrees_and_the_pose_back(monkeypatch):
    arm, sdk = connected(monkeypatch)
    arm.move_to(ToolPose.pointing_down(0.4, -0.05, 0.1, yaw=math.radians(30)), speed=0.02)
    args, kwargs = sdk.last("set_position")
    assert args[:6] == pytest.approx((400.0, -50.0, 100.0, 180.0, 0.0, 30.0))
    assert kwargs["speed"] == pytest.approx(20.0) and kwargs["mvacc"] == pytest.approx(500.0)
    assert kwargs["wait"] is True and kwargs["is_radian"] is False
    pose = arm.tool_pose()
    assert (pose.x, pose.y, pose.z) == pytest.approx((0.4, -0.05, 0.1))
    assert pose.yaw == pytest.approx(math.radians(30)) and pose.roll == pytest.approx(math.pi)


def test_push_primitive_is_four_straight_moves_at_their_speeds(monkeypatch):
    arm, sdk = connected(monkeypatch)
    command = PushCommand(start=(0.35, 0.0), end=(0.38, 0.0), push_z=0.012, approach_z=0.06,
                          speed=0.01, travel_speed=0.05)  # fmt: skip
    arm.push(command)
    moves = [c for c in sdk.calls if c[0] == "set_position"]
    targets = [tuple(round(v, 6) for v in c[1][:3]) for c in moves]
    assert targets == [(350.0, 0.0, 60.0), (350.0, 0.0, 12.0), (380.0, 0.0, 12.0),
                       (380.0, 0.0, 60.0)]  # fmt: skip
    assert [c[2]["speed"] for c in moves] == pytest.approx([50.0, 50.0, 10.0, 50.0])


def test_a_tilted_tool_is_refused_before_the_sdk_is_called(monkeypatch):
    arm, sdk = connected(monkeypatch)
    with pytest.raises(InvalidInputError, match="point down"):
        arm.move_to(ToolPose(0.4, 0.0, 0.1, roll=math.pi, pitch=0.3), speed=0.02)
    assert "set_position" not in sdk.names()


def test_a_controller_error_mid_move_surfaces_its_code_and_recovers(monkeypatch):
    arm, sdk = connected(monkeypatch, error_on_move=31)
    with pytest.raises(PusherError, match="abnormal current") as err:
        arm.move_to(ToolPose.pointing_down(0.4, 0.0, 0.1), 0.02)
    assert err.value.code == 31 and arm.error_code == 31  # the callback saw it too
    with pytest.raises(PusherError) as again:
        arm.move_to(ToolPose.pointing_down(0.4, 0.0, 0.1), 0.02)
    assert again.value.code == 31  # still in error until cleared
    start = len(sdk.calls)
    arm.clear_error()
    assert sdk.names()[start:] == ["clean_error", "clean_warn", "motion_enable", "set_mode",
                                   "set_state", "get_err_warn_code"]  # fmt: skip
    arm.move_to(ToolPose.pointing_down(0.4, 0.0, 0.1), 0.02)
    assert sdk.position[:3] == pytest.approx([400.0, 0.0, 100.0])


def test_emergency_stop_latches_until_cleared(monkeypatch):
    arm, sdk = connected(monkeypatch)
    arm.emergency_stop()
    assert sdk.names()[-1] == "emergency_stop" and arm.estopped
    moves = sdk.names().count("set_position")
    with pytest.raises(EmergencyStopError):
        arm.move_to(ToolPose.pointing_down(0.4, 0.0, 0.1), 0.02)
    with pytest.raises(EmergencyStopError):
        arm.push(PushCommand((0.35, 0.0), (0.38, 0.0), 0.012, 0.06, 0.01, 0.05))
    assert sdk.names().count("set_position") == moves  # nothing reached the arm
    arm.clear_emergency_stop()  # emergency_stop() does not clear errors: the driver does
    assert "clean_error" in sdk.names() and not arm.estopped and sdk.state == 0
    arm.move_to(ToolPose.pointing_down(0.4, 0.0, 0.1), 0.02)


def move_in_background(arm: XArmPusher, sdk) -> tuple[threading.Thread, list[BaseException]]:  # noqa: ANN001
    """Start a move in another thread and return once the SDK is blocked in it."""
    caught: list[BaseException] = []

    def run() -> None:
        try:
            arm.move_to(ToolPose.pointing_down(0.4, 0.0, 0.1), 0.02)
        except BaseException as exc:  # noqa: BLE001 - handed to the test thread
            caught.append(exc)

    worker = threading.Thread(target=run)
    worker.start()
    wait_for(lambda: "set_position" in sdk.names() or not worker.is_alive(), 30, "the move")
    assert worker.is_alive(), caught
    return worker, caught


def test_stop_from_another_thread_halts_a_blocking_move(monkeypatch):
    arm, sdk = connected(monkeypatch, block_moves=True)
    worker, caught = move_in_background(arm, sdk)
    arm.stop()
    worker.join(2.0)
    assert not worker.is_alive()
    assert isinstance(caught[0], MotionStoppedError)
    assert sdk.last("set_state")[0][0] == 4
    sdk.inject["block_moves"] = False
    arm.move_to(ToolPose.pointing_down(0.4, 0.0, 0.1), 0.02)  # a stop does not latch
    assert sdk.position[:3] == pytest.approx([400.0, 0.0, 100.0])


def test_the_arms_own_estop_button_latches_and_must_be_released(monkeypatch):
    arm, sdk = connected(monkeypatch, block_moves=True)
    worker, caught = move_in_background(arm, sdk)
    sdk.press_estop()  # reaches the driver through the SDK's error callback
    worker.join(2.0)
    assert isinstance(caught[0], EmergencyStopError) and arm.estopped
    with pytest.raises(PusherError, match="still reports controller error 1") as err:
        arm.clear_emergency_stop()  # the SDK says 0 to every call; the error is read back
    assert err.value.code == 1 and arm.estopped
    sdk.release_estop()
    arm.clear_emergency_stop()
    assert not arm.estopped
    sdk.inject["block_moves"] = False
    arm.move_to(ToolPose.pointing_down(0.4, 0.0, 0.1), 0.02)


def test_every_bring_up_code_is_checked(monkeypatch):
    for call in ("motion_enable", "set_tcp_offset", "set_reduced_tcp_boundary", "set_fence_mode",
                 "set_reduced_mode", "set_state", "set_collision_sensitivity", "set_tcp_maxacc",
                 "get_reduced_states"):  # fmt: skip
        fake = fake_xarm.install(monkeypatch, fail_calls={call: 12})
        arm = XArmPusher(CONFIG, LIMITS)
        with pytest.raises(PusherError, match="parameter error") as err:
            arm.connect()
        assert err.value.code == 12 and not arm.is_connected
        assert fake.instances[-1].names()[-1] == "disconnect"


def test_timeouts_and_connection_failures_are_errors(monkeypatch):
    arm, sdk = connected(monkeypatch, timeout_on_move=True)
    with pytest.raises(PusherError, match="did not finish") as err:
        arm.move_to(ToolPose.pointing_down(0.4, 0.0, 0.1), 0.02)
    assert err.value.code == 100
    assert sdk.names()[-1] == "set_state" and sdk.last("set_state")[0][0] == 4  # halted
    # the wait allows the motion's own duration plus the margin: from the SDK's start pose
    # (201.5, 0, 140.5) mm, 0.2026 m at 2 cm/s, + (2 cm/s) / (0.5 m/s²) to speed up and slow
    # down, + 10 s
    distance = math.hypot(0.4 - 0.2015, 0.1 - 0.1405)
    expected = distance / 0.02 + 0.02 / 0.5 + 10.0
    assert sdk.last("set_position")[1]["timeout"] == pytest.approx(expected)
    fake_xarm.install(monkeypatch, connect_error=True)
    with pytest.raises(PusherError, match="cannot connect to the xArm at 10.0.0.5"):
        XArmPusher(CONFIG, LIMITS).connect()
    fake_xarm.install(monkeypatch, initial_error=22)
    with pytest.raises(PusherError, match="self-collision") as err:
        XArmPusher(CONFIG, LIMITS).connect()
    assert err.value.code == 22
    assert fake_xarm.FakeXArmAPI.instances[-1].names()[-1] == "disconnect"


def test_an_arm_not_connected_raises_not_connected_like_every_driver(monkeypatch):
    fake_xarm.install(monkeypatch)
    arm = XArmPusher(CONFIG, LIMITS)
    calls = (arm.tool_pose, arm.clear_error, arm.home,
             lambda: arm.move_to(ToolPose.pointing_down(0.4, 0.0, 0.1), 0.02))  # fmt: skip
    for call in calls:
        with pytest.raises(NotConnectedError, match="xarm is not connected") as err:
            call()
        assert not isinstance(err.value, PusherError)
    with arm:  # the context manager connects and disconnects
        sdk = fake_xarm.FakeXArmAPI.instances[-1]
        assert arm.is_connected and arm.tool_pose().x == pytest.approx(0.2015)
        arm.connect()  # connecting an open arm does nothing
    assert len(fake_xarm.FakeXArmAPI.instances) == 1 and sdk.names().count("disconnect") == 1
    arm.disconnect()  # nor does disconnecting a closed one
    assert sdk.names().count("disconnect") == 1
    with pytest.raises(NotConnectedError):
        arm.tool_pose()


def test_missing_sdk_names_the_extra(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "xarm.wrapper", None)
    with pytest.raises(DependencyError, match=r"pip install 'pushbot\[xarm\]'"):
        XArmPusher(CONFIG, LIMITS).connect()


# -- collision sensitivity, acceleration, and the controller left as it was found -------------


def test_collision_sensitivity_and_acceleration_reach_the_sdk_from_the_config(monkeypatch):
    fake = fake_xarm.install(monkeypatch)
    config = replace(CONFIG, collision_sensitivity=5, acceleration=2.5)
    arm = XArmPusher(config, LIMITS)
    arm.connect()
    sdk = fake.instances[-1]
    (value,), _ = sdk.last("set_collision_sensitivity")
    assert value == 5 and type(value) is int  # the SDK asserts an int
    assert sdk.controller["collision_sensitivity"] == 5
    assert sdk.controller["tcp_maxacc"] == pytest.approx(2500.0)  # m/s² -> mm/s²
    arm.move_to(ToolPose.pointing_down(0.4, 0.0, 0.1), 0.02)
    assert sdk.last("set_position")[1]["mvacc"] == pytest.approx(2500.0)
    arm.disconnect()
    assert sdk.controller["collision_sensitivity"] == 3 and sdk.controller["tcp_maxacc"] == 20000


FOUND_OFF = {"reduced_mode": False, "fence_mode": False, "collision_sensitivity": 2,
             "tcp_offset": [0.0, 0.0, 35.0, 0.0, 0.0, 0.0], "tcp_maxacc": 8000.0,
             "reduced_tcp_boundary": [500, -500, 400, -400, 600, -100],
             "reduced_max_tcp_speed": 300.0}  # fmt: skip
FOUND_ON = {**FOUND_OFF, "reduced_mode": True, "fence_mode": True}


@pytest.mark.parametrize("found", [FOUND_OFF, FOUND_ON], ids=["found-off", "found-on"])
def test_disconnect_leaves_the_controller_as_it_was_found(monkeypatch, found):
    arm, sdk = connected(monkeypatch, controller=found)
    assert sdk.controller["reduced_mode"] and sdk.controller["fence_mode"]  # pushbot's limits
    # the workspace box; within the lab's own boundary where its reduced mode was on
    x_max = 500 if found["reduced_mode"] else 650
    assert sdk.controller["reduced_tcp_boundary"] == [x_max, 150, 300, -300, 400, 8]
    assert sdk.controller["tcp_offset"] == [0, 0, 120.0, 0, 0, 0]
    assert arm.found.reduced.reduced_mode is found["reduced_mode"]
    start = len(sdk.calls)
    arm.disconnect()
    assert sdk.controller == found and not sdk.connected
    # the last change first; but boundary and speed take effect when reduced mode is set, so
    # reduced mode goes back after them, and is read back with the fence
    assert sdk.names()[start:] == [
        "get_state",  # still, so nothing to halt
        "set_reduced_tcp_boundary", "set_reduced_max_tcp_speed", "set_fence_mode",
        "set_reduced_mode", "get_reduced_states", "set_tcp_maxacc", "set_collision_sensitivity",
        "set_tcp_offset", "release_error_warn_changed_callback", "disconnect",
    ]  # fmt: skip
    assert sdk.last("set_reduced_mode")[0][0] is found["reduced_mode"]
    assert sdk.last("set_tcp_offset")[0][0] == [0.0, 0.0, 35.0, 0.0, 0.0, 0.0]


def test_without_controller_limits_reduced_mode_and_fence_are_not_touched(monkeypatch):
    fake = fake_xarm.install(monkeypatch, controller=FOUND_ON)
    arm = XArmPusher(replace(CONFIG, controller_limits=False), LIMITS)
    arm.connect()
    arm.disconnect()
    sdk = fake.instances[-1]
    untouched = {"get_reduced_states", "set_reduced_mode", "set_fence_mode", "set_tcp_maxacc",
                 "set_reduced_tcp_boundary", "set_reduced_max_tcp_speed"}  # fmt: skip
    assert not untouched & set(sdk.names()) and sdk.controller == FOUND_ON


def test_a_failed_restore_still_disconnects_and_says_what_was_left(monkeypatch):
    arm, sdk = connected(monkeypatch, controller=FOUND_OFF)
    sdk.inject["fail_calls"] = {"set_fence_mode": 3}
    with pytest.raises(
        PusherError,
        match=r"not left as it was found: could not restore the "
        r"fence mode \(response timeout, code 3\)",
    ) as err:
        arm.disconnect()
    assert "\n" not in str(err.value)
    assert not sdk.connected and sdk.names()[-1] == "disconnect" and not arm.is_connected
    assert {k: v for k, v in sdk.controller.items() if k != "fence_mode"} == {
        k: v for k, v in FOUND_OFF.items() if k != "fence_mode"
    }  # every other step still ran
    assert sdk.controller["fence_mode"] is True
    arm.disconnect()  # closed: nothing more to do
    assert sdk.names().count("disconnect") == 1


def test_a_restore_step_that_raises_does_not_skip_the_others(monkeypatch):
    arm, sdk = connected(monkeypatch, controller=FOUND_ON)

    def broken(*args: object, **kwargs: object) -> int:
        raise ConnectionError("socket closed")

    monkeypatch.setattr(sdk, "set_tcp_maxacc", broken)
    with pytest.raises(PusherError, match="tcp acceleration cap \\(ConnectionError: socket"):
        arm.disconnect()
    assert not sdk.connected and sdk.controller["collision_sensitivity"] == 2
    assert sdk.controller["reduced_mode"] and sdk.controller["reduced_tcp_boundary"] == [
        500, -500, 400, -400, 600, -100]  # fmt: skip


def test_a_refusal_the_sdk_reports_as_success_is_caught_by_reading_back(monkeypatch):
    arm, sdk = connected(monkeypatch, controller=FOUND_OFF)
    sdk.inject["silent_refusals"] = {"set_reduced_mode"}  # 0 returned, nothing changed
    with pytest.raises(PusherError, match=r"reduced mode \(found off, still on\)"):
        arm.disconnect()
    assert not sdk.connected


def test_a_bring_up_failing_half_way_restores_what_it_had_changed(monkeypatch):
    fake = fake_xarm.install(monkeypatch, controller=FOUND_OFF, fail_calls={"set_reduced_mode": 12})
    arm = XArmPusher(CONFIG, LIMITS)
    with pytest.raises(PusherError, match="reduced mode failed: parameter error"):
        arm.connect()  # the bring-up's error, not the restore's
    sdk = fake.instances[-1]
    assert sdk.controller == FOUND_OFF and sdk.names()[-1] == "disconnect"
    assert not arm.is_connected
    # a failure before anything changed restores nothing
    fake = fake_xarm.install(monkeypatch, controller=FOUND_OFF, fail_calls={"motion_enable": 12})
    with pytest.raises(PusherError, match="motion_enable failed"):
        XArmPusher(CONFIG, LIMITS).connect()
    names = fake.instances[-1].names()
    assert not [n for n in names if n.startswith("set_")] and names[-1] == "disconnect"


def test_the_sdk_reads_zeros_until_its_first_report_so_bring_up_waits_for_it(monkeypatch):
    arm, sdk = connected(monkeypatch, controller=FOUND_OFF, report_after=0.2)
    assert arm.found.collision_sensitivity == 2 and arm.found.tcp_maxacc == 8000.0
    assert arm.found.tcp_offset == (0.0, 0.0, 35.0, 0.0, 0.0, 0.0)
    arm.disconnect()
    fake = fake_xarm.install(monkeypatch, report_after=None)  # never
    monkeypatch.setattr("hardware.xarm.REPORT_TIMEOUT_S", 0.1)
    with pytest.raises(PusherError, match="no status report within 0.1 s"):
        XArmPusher(CONFIG, LIMITS).connect()
    names = fake.instances[-1].names()
    assert not [n for n in names if n.startswith("set_")] and names[-1] == "disconnect"


def test_firmware_that_cannot_report_the_fence_is_refused(monkeypatch):
    fake = fake_xarm.install(monkeypatch, old_firmware=True)
    with pytest.raises(PusherError, match="does not report fence mode"):
        XArmPusher(CONFIG, LIMITS).connect()
    assert fake.instances[-1].names()[-1] == "disconnect"


def test_settle_waits_until_the_controller_reports_still(monkeypatch):
    """`set_position(wait=True)` returned, but the controller still reads "in motion" three
    times: settling polls until it does not, then waits the settle time."""
    arm, fake = connected(monkeypatch, moving_polls=3)
    arm.move_to(ToolPose.pointing_down(0.35, 0.05, 0.2), 0.05)
    moved = time.time()
    settled = arm.settle(0.05)
    assert fake.names().count("get_state") >= 4
    assert settled >= moved + 0.05 and time.time() >= settled


def test_an_arm_that_never_reports_still_is_an_error(monkeypatch):
    fake = fake_xarm.install(monkeypatch, moving_polls=10**9)
    arm = XArmPusher(replace(CONFIG, motion_timeout_s=0.1), LIMITS)
    arm.connect()
    arm.move_to(ToolPose.pointing_down(0.35, 0.05, 0.2), 0.05)
    with pytest.raises(PusherError, match="still reports motion"):
        arm.settle(0.0)
    assert fake.instances[-1].connected


def test_an_arm_still_moving_is_halted_before_its_limits_are_restored(monkeypatch):
    """A Ctrl-C ends the SDK's wait, not the controller's motion: disconnecting halts the arm and
    waits until it is still before reduced mode, fence and collision detection go back."""
    arm, sdk = connected(monkeypatch)
    arm.move_to(ToolPose.pointing_down(0.35, 0.05, 0.2), 0.05)
    sdk._moving_polls = 3  # the controller still reads "in motion"
    start = len(sdk.calls)
    arm.disconnect()
    names = sdk.names()[start:]
    halted = names.index("set_state")
    assert sdk.calls[start + halted][1] == (4,)
    assert names[: halted + 1].count("get_state") == 1
    restored = names.index("set_reduced_tcp_boundary")
    assert names[halted:restored].count("get_state") >= 3  # waited for it to be still
    assert not sdk.connected


def test_bring_up_never_loosens_what_the_lab_set_stricter(monkeypatch):
    """A controller found more sensitive to collisions, with a lower reduced speed and a lower
    acceleration cap keeps them; pushbot's config only tightens."""
    found = {**FOUND_ON, "collision_sensitivity": 5, "reduced_max_tcp_speed": 50.0,
             "tcp_maxacc": 300.0}  # fmt: skip
    arm, sdk = connected(monkeypatch, controller=found)
    assert sdk.last("set_collision_sensitivity")[0][0] == 5  # config: 3
    assert sdk.last("set_reduced_max_tcp_speed")[0][0] == 50.0  # config: 100 mm/s
    assert sdk.last("set_tcp_maxacc")[0][0] == 300.0  # config: 500 mm/s^2
    arm.disconnect()

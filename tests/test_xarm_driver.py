"""The xArm driver against a fake SDK: units, call order, codes, e-stop and recovery."""

from __future__ import annotations

import math
import threading
import time

import pytest
from fakes import fake_xarm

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
    order = ["motion_enable", "set_mode", "set_state", "set_tcp_offset",
             "set_reduced_tcp_boundary", "set_reduced_max_tcp_speed", "set_fence_mode",
             "set_reduced_mode"]  # fmt: skip
    positions = [names.index(n) for n in order]
    assert positions == sorted(positions)
    assert names[-2:] == ["set_mode", "set_state"]  # ready again after the configuration
    assert sdk.last("set_tcp_offset")[0][0] == [0, 0, 120.0, 0, 0, 0]
    # [x_max, x_min, y_max, y_min, z_max, z_min] in mm; z_min is the table clearance
    assert sdk.last("set_reduced_tcp_boundary")[0][0] == [650, 150, 300, -300, 400, 8]
    assert sdk.last("set_reduced_max_tcp_speed")[0][0] == pytest.approx(100.0)
    assert sdk.last("set_reduced_mode")[0][0] is True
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
    while "set_position" not in sdk.names():
        time.sleep(0.001)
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
                 "set_reduced_mode", "set_state"):  # fmt: skip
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
    # (201.5, 0, 140.5) mm, 0.2026 m at 2 cm/s, + 10 s
    distance = math.hypot(0.4 - 0.2015, 0.1 - 0.1405)
    assert sdk.last("set_position")[1]["timeout"] == pytest.approx(distance / 0.02 + 10.0)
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

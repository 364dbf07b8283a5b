"""The safety layer: no command outside the limits reaches the driver (property-based)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from support import examples

from hardware.errors import SafetyError
from hardware.interfaces import PusherDriver
from hardware.safety import SafePusher, SafetyLimits
from hardware.types import PushCommand, ToolPose

LIMITS = SafetyLimits((0.15, -0.3, 0.0), (0.65, 0.3, 0.4), table_z=0.02, table_clearance=0.008,
                      max_speed=0.1, max_push_length=0.1)  # fmt: skip


class RecordingDriver(PusherDriver):
    """A pusher driver that only records what reaches it."""

    name = "recorder"

    def __init__(self) -> None:
        super().__init__()
        self.received: list[tuple[ToolPose, float]] = []
        self.pose = ToolPose.pointing_down(0.3, 0.0, 0.25)

    def _open(self) -> None: ...
    def _close(self) -> None: ...

    @property
    def _is_open(self) -> bool:
        return True

    @property
    def home_pose(self) -> ToolPose:
        return ToolPose.pointing_down(0.3, 0.0, 0.25)

    @property
    def travel_speed(self) -> float:
        return 0.05

    def tool_pose(self) -> ToolPose:
        return self.pose

    def _move_linear(self, pose: ToolPose, speed: float) -> None:
        self.received.append((pose, speed))
        self.pose = pose

    def _halt(self) -> None: ...
    def _halt_emergency(self) -> None: ...
    def _release_emergency(self) -> None: ...
    def _clear_error(self) -> None: ...


def within_limits(pose: ToolPose, speed: float) -> bool:
    """The limits, written independently of the safety layer."""
    (x0, y0, z0), (x1, y1, z1) = LIMITS.workspace_min, LIMITS.workspace_max
    return (
        x0 <= pose.x <= x1
        and y0 <= pose.y <= y1
        and max(z0, 0.028) <= pose.z <= z1
        and abs(pose.yaw) <= math.pi
        and 0.001 <= speed <= 0.1
    )


def push_path(cmd: PushCommand, current: ToolPose) -> list[tuple[ToolPose, float]]:
    """The motions of a push, written out by hand: from below the approach height straight up
    first (a micron below counts as at it), then above the start, down to the push height,
    across to the end at the push speed, back up; the tool pointing down throughout."""
    (sx, sy), (ex, ey), z, up = cmd.start, cmd.end, cmd.push_z, cmd.approach_z
    path = []
    if current.z < up - 1e-6:
        lifted = ToolPose(current.x, current.y, up, current.roll, current.pitch, current.yaw)
        path.append((lifted, cmd.travel_speed))
    return path + [
        (ToolPose(sx, sy, up, math.pi, 0.0, 0.0), cmd.travel_speed),
        (ToolPose(sx, sy, z, math.pi, 0.0, 0.0), cmd.travel_speed),
        (ToolPose(ex, ey, z, math.pi, 0.0, 0.0), cmd.speed),
        (ToolPose(ex, ey, up, math.pi, 0.0, 0.0), cmd.travel_speed),
    ]


SPECIALS = [math.nan, math.inf, -math.inf, 0.15, 0.65, 0.3, -0.3, 0.028, 0.0279999, 0.4, 0.40001]


def axis(lo: float, hi: float) -> st.SearchStrategy[float]:
    """Usually inside [lo, hi] (its ends included), else anywhere, a boundary or not finite."""
    inside = st.floats(lo, hi)
    return st.one_of(inside, inside, st.floats(-2.0, 2.0), st.sampled_from(SPECIALS))


x, y, z = axis(0.15, 0.65), axis(-0.3, 0.3), axis(0.028, 0.4)
speed = st.one_of(st.floats(0.001, 0.1), st.floats(0.001, 0.1), st.floats(0.0, 0.002),
                  st.sampled_from([0.1000001, 0.0009999, 0.0, -0.01, math.nan, 5.0]))  # fmt: skip
move = st.tuples(st.just("move"), x, y, z, speed)


@st.composite
def push(draw: st.DrawFn) -> tuple:
    """A push whose end is at most 12 cm from its start, so that many pass the length limit."""
    start = (draw(x), draw(y))
    r, phi = draw(st.floats(0.0, 0.12)), draw(st.floats(-math.pi, math.pi))
    end = draw(st.one_of(st.just((start[0] + r * math.cos(phi), start[1] + r * math.sin(phi))),
                         st.tuples(x, y)))  # fmt: skip
    push_z = draw(z)
    above = st.floats(0.0, 0.1).map(lambda dz: push_z + dz)
    approach_z = draw(st.one_of(above, z))
    return ("push", start, end, push_z, approach_z, draw(speed), draw(speed))


@settings(max_examples=examples(3000), deadline=None)
@given(st.lists(st.one_of(move, push()), min_size=1, max_size=4))
def test_no_command_outside_the_limits_reaches_the_driver(commands):
    driver = RecordingDriver()
    safe = SafePusher(driver, LIMITS)
    for command in commands:
        before = len(driver.received)
        if command[0] == "move":
            _, x, y, z, v = command
            pose = ToolPose.pointing_down(x, y, z)
            expected = [(pose, v)]
            act = lambda pose=pose, v=v: safe.move_to(pose, v)  # noqa: E731
        else:
            _, start, end, push_z, approach_z, v, travel = command
            cmd = PushCommand(start, end, push_z, approach_z, v, travel)
            expected = push_path(cmd, driver.pose)
            length_ok = 0 < cmd.length <= 0.1 and approach_z >= push_z
            act = lambda cmd=cmd: safe.push(cmd)  # noqa: E731
        allowed = all(within_limits(p, s) for p, s in expected) and (
            command[0] == "move" or length_ok
        )
        if allowed:
            act()
            assert driver.received[before:] == expected
        else:
            with pytest.raises(SafetyError, match="refused, nothing moved: "):
                act()
            assert len(driver.received) == before  # nothing reached the driver
    for pose, v in driver.received:
        assert within_limits(pose, v)


def test_refusals_give_the_reason():
    safe = SafePusher(RecordingDriver(), LIMITS)
    cases = [
        (lambda: safe.move_to(ToolPose.pointing_down(0.9, 0, 0.1), 0.05),
         "x = 0.9000 m is outside"),
        (lambda: safe.move_to(ToolPose.pointing_down(0.4, 0, 0.025), 0.05),
         "below the table clearance"),
        (lambda: safe.move_to(ToolPose.pointing_down(0.4, 0, 0.1), 0.5),
         "exceeds the maximum 0.1 m/s"),
        (lambda: safe.push(PushCommand((0.3, 0), (0.45, 0), 0.03, 0.1, 0.02, 0.05)),
         "push length 0.1500 m exceeds the maximum 0.1 m"),
        (lambda: safe.push(PushCommand((0.3, 0), (0.35, 0), 0.03, 0.1, 0.2, 0.05)),
         "push: speed 0.2000 m/s exceeds"),
    ]  # fmt: skip
    for act, reason in cases:
        with pytest.raises(SafetyError, match=reason):
            act()


def test_a_home_outside_the_workspace_is_refused_at_construction():
    driver = RecordingDriver()
    bad = SafetyLimits((0.4, -0.3, 0.0), (0.65, 0.3, 0.4), table_z=0.0)
    with pytest.raises(SafetyError, match="home"):
        SafePusher(driver, bad)


def test_an_arm_found_outside_the_limits_is_not_moved():
    driver = RecordingDriver()
    safe = SafePusher(driver, LIMITS)
    driver.pose = ToolPose.pointing_down(0.9, 0.6, -0.05)  # e.g. left there by hand
    with pytest.raises(SafetyError, match="the tool's x = 0.9000 m is outside .* by hand"):
        safe.move_to(ToolPose.pointing_down(0.4, 0.0, 0.2), 0.05)
    with pytest.raises(SafetyError, match="outside"):
        safe.home()
    with pytest.raises(SafetyError, match="outside"):
        safe.push(PushCommand((0.35, 0.0), (0.38, 0.0), 0.03, 0.06, 0.01, 0.05))
    assert driver.received == []


def test_home_and_push_from_low_lift_straight_up_first():
    driver = RecordingDriver()
    safe = SafePusher(driver, LIMITS)
    driver.pose = ToolPose.pointing_down(0.4, 0.1, 0.03)  # halted at push height
    safe.push(PushCommand((0.3, 0.0), (0.33, 0.0), 0.03, 0.08, 0.01, 0.05))
    first = driver.received[0][0]
    assert (first.x, first.y, first.z) == (0.4, 0.1, 0.08)
    driver.pose = ToolPose.pointing_down(0.35, 0.0, 0.03)
    driver.received.clear()
    safe.home()
    assert [(p.x, p.y, p.z) for p, _ in driver.received] == [(0.35, 0.0, 0.25), (0.3, 0.0, 0.25)]


def test_yaw_is_wrapped_or_refused():
    assert ToolPose.pointing_down(0.4, 0.0, 0.1, yaw=math.radians(720)).yaw == 0.0
    safe = SafePusher(RecordingDriver(), LIMITS)
    with pytest.raises(SafetyError, match="yaw 573.0° is outside"):
        safe.move_to(ToolPose(0.4, 0.0, 0.1, yaw=10.0), 0.05)

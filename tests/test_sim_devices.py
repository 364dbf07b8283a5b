"""The pybullet stand-ins: the camera's geometry and noise, the arm's pushes, limits and faults."""

from __future__ import annotations

import math
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from support import wait_for

from hardware.config import HomeConfig, PoseConfig
from hardware.errors import (
    CameraTimeoutError,
    EmergencyStopError,
    InvalidInputError,
    MotionStoppedError,
    PusherError,
)
from hardware.look import still_frame
from hardware.types import PushCommand, ToolPose, require_pointing_down
from sim_backend.config import (
    CameraFaults,
    PusherFaults,
    SceneConfig,
    SimCameraConfig,
    SimPusherConfig,
)
from sim_backend.shapes import get_shape
from sim_backend.sim_arm import SimArmPusher
from sim_backend.sim_camera import SimDepthCamera
from sim_backend.sim_scene import SimScene

HOME = HomeConfig((0.3, 0.0, 0.25))
#: rect_10x8 at (0.42, 0): its -x face is at x = 0.37.
PUSH = PushCommand(start=(0.355, 0.0), end=(0.385, 0.0), push_z=0.012, approach_z=0.06,
                   speed=0.02, travel_speed=0.05)  # fmt: skip


@pytest.fixture
def scene():
    world = SimScene(SceneConfig(shape="rect_10x8", pose=(0.42, 0.0, 0.0)))
    yield world
    world.close()


def arm_in(scene: SimScene, **faults: int) -> SimArmPusher:
    arm = SimArmPusher(scene, SimPusherConfig(home=HOME, faults=PusherFaults(**faults)))
    arm.connect()
    return arm


def looking_down(x: float, y: float, height: float) -> np.ndarray:
    """T_base_camera of a camera above (x, y) looking straight down (image x = base +x)."""
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = [x, y, height]
    return T


CAMERAS = [((640, 480), (615.0, 615.0), (300.0, 250.0)),
           ((1280, 960), (1200.0, 1260.0), (650.3, 471.7))]  # fmt: skip


@pytest.mark.parametrize(("size", "f", "c"), CAMERAS)
def test_rendered_depth_and_pixels_follow_the_pinhole_model(scene, size, f, c):
    T = looking_down(0.40, 0.02, 0.5)
    config = SimCameraConfig(width=size[0], height=size[1], fx=f[0], fy=f[1], cx=c[0], cy=c[1],
                             mount="fixed")  # fmt: skip
    with SimDepthCamera(scene, config, lambda: T) as camera:
        frame = camera.read()
    k = frame.intrinsics
    assert frame.depth[5, 5] == pytest.approx(0.5, abs=1e-4)  # the table, 0.5 m below
    top_z = 2 * 0.001 - 1e-4 + 0.02  # the object's top: on its supports, 2 cm thick
    mask = np.abs(frame.depth - (0.5 - top_z)) < 2e-3
    corners = get_shape("rect_10x8").vertices + [0.42, 0.0]
    points = np.linalg.inv(T) @ np.c_[corners, np.full(4, top_z), np.ones(4)].T
    u = k.fx * points[0] / points[2] + k.cx
    v = k.fy * points[1] / points[2] + k.cy
    rows, cols = np.nonzero(mask)
    # the mask holds the pixels whose centres the projected rectangle covers (up to the
    # rasteriser's rounding, 0.02 px, for an edge that passes through a pixel centre)
    for observed, projected in ((cols, u), (rows, v)):
        assert observed.min() in {math.ceil(projected.min() + e) for e in (-0.02, 0.02)}
        assert observed.max() in {math.floor(projected.max() + e) for e in (-0.02, 0.02)}
    orange = frame.colour[rows, cols].mean(axis=0)
    assert orange[0] > orange[2] + 60  # the object is orange, the table grey


def test_depth_noise_grows_with_depth_squared_and_dropout(scene):
    T = looking_down(-0.5, 0.3, 0.8)  # away from the object: all table
    config = SimCameraConfig(mount="fixed", depth_noise_at_1m=0.004, dropout=0.1, seed=3)
    with SimDepthCamera(scene, config, lambda: T) as camera:
        frame = camera.read()
    valid = frame.depth[frame.depth > 0]
    assert 1 - valid.size / frame.depth.size == pytest.approx(0.1, abs=0.01)
    assert valid.mean() == pytest.approx(0.8, abs=1e-3)
    assert valid.std() == pytest.approx(0.004 * 0.8**2, rel=0.05)


def test_camera_faults_hang_and_dropped_frames(scene):
    T = looking_down(0.4, 0.0, 0.5)
    faults = CameraFaults(timeout_after_frames=3, drop_every=2)
    camera = SimDepthCamera(scene, SimCameraConfig(mount="fixed", width=64, height=48, fx=60,
                                                   fy=60, faults=faults), lambda: T)  # fmt: skip
    camera.connect()
    numbers = [camera.read().frame_number for _ in range(3)]
    assert numbers == [1, 3, 5]  # 2 and 4 were dropped: the numbers show the gaps
    start = time.perf_counter()
    with pytest.raises(CameraTimeoutError, match="no frame within 0.05 s"):
        camera.read(timeout=0.05)
    assert time.perf_counter() - start >= 0.05


def test_eye_in_hand_camera_moves_with_the_tool(scene):
    arm = arm_in(scene)
    mount = PoseConfig(xyz=(0.07, 0.0, -0.10), rpy_deg=(0.0, 0.0, 90.0)).matrix()
    config = SimCameraConfig(width=160, height=120, fx=150, fy=150)
    camera = SimDepthCamera(scene, config, lambda: arm.tool_pose().matrix() @ mount)
    camera.connect()
    first = camera.read()
    assert first.T_base_camera[:3, 3] == pytest.approx([0.37, 0.0, 0.35], abs=1e-6)
    arm.move_to(ToolPose.pointing_down(0.35, 0.1, 0.2), 0.1)
    look = still_frame(camera, arm, settle_s=0.1)
    second = look.frame
    assert second.T_base_camera[:3, 3] == pytest.approx([0.42, 0.1, 0.30], abs=1e-6)
    assert np.median(second.depth) == pytest.approx(0.30, abs=2e-3)
    assert look.dropped == 1 and second.capture_time >= look.settled_at - 1e-6


def test_frames_queued_while_the_arm_moved_show_the_scene_then(scene):
    """The stream captures at its frame rate while the world steps and holds the latest
    `frame_queue` frames: a read right after a move gets one exposed during it, with the pose
    and the picture of that moment; a look drops it."""
    arm = arm_in(scene)
    mount = PoseConfig(xyz=(0.07, 0.0, -0.10), rpy_deg=(0.0, 0.0, 90.0)).matrix()
    config = SimCameraConfig(width=160, height=120, fx=150, fy=150, frame_queue=3)
    camera = SimDepthCamera(scene, config, lambda: arm.tool_pose().matrix() @ mount)
    camera.connect()
    arm.move_to(ToolPose.pointing_down(0.35, 0.0, 0.15), 0.1)  # 10 cm down in 1 s
    ended = arm.clock()
    stale = [camera.read() for _ in range(3)]
    times = [f.capture_time for f in stale]
    assert times == sorted(times) and times[-1] <= ended and ended - times[0] < 0.2
    for frame in stale:  # each shows the camera where it was then
        z = frame.T_base_camera[2, 3]
        assert np.median(frame.depth) == pytest.approx(z, abs=3e-3)
    assert stale[0].T_base_camera[2, 3] > 0.255  # not where it is now (0.25)
    arm.move_to(ToolPose.pointing_down(0.35, 0.0, 0.25), 0.1)
    look = still_frame(camera, arm, settle_s=0.2)
    assert look.dropped == 3 and look.frame.capture_time >= look.settled_at - 1e-6
    assert look.frame.T_base_camera[2, 3] == pytest.approx(0.35, abs=1e-6)


def test_the_arm_pushes_the_object_along_the_push(scene):
    arm = arm_in(scene)
    before = scene.object_pose()
    result = arm.push(PUSH)
    after = scene.object_pose()
    # the tip's surface meets the face at x = 0.37 - r; it then travels to 0.385
    expected = 0.385 - (0.37 - 0.00475)
    assert after[0] - before[0] == pytest.approx(expected, abs=0.002)
    assert abs(after[1]) < 1e-3 and abs(after[2]) < math.radians(1)
    # the tool pose is measured by the URDF arm's forward kinematics
    assert result.tool_after.position == pytest.approx([0.385, 0.0, 0.06], abs=1e-5)
    assert result.tool_before.position == pytest.approx(HOME.xyz, abs=1e-5)


def test_unreachable_and_tilted_targets_move_nothing(scene):
    arm = arm_in(scene)
    joints = arm.joint_positions()
    with pytest.raises(PusherError, match="out of reach") as err:
        arm.move_to(ToolPose.pointing_down(1.2, 0.0, 0.1), 0.05)
    assert err.value.code == 40
    assert arm.joint_positions() == pytest.approx(joints)
    with pytest.raises(InvalidInputError, match="point down"):
        arm.move_to(ToolPose(0.4, 0.0, 0.2, roll=math.pi, pitch=0.2), 0.05)
    assert arm.joint_positions() == pytest.approx(joints)


def test_injected_estop_mid_push_latches(scene):
    arm = arm_in(scene, estop_at_push=1)
    with pytest.raises(EmergencyStopError, match="during the motion"):
        arm.push(PUSH)
    halted = arm.tool_pose()
    assert PUSH.start[0] < halted.x < PUSH.end[0]
    assert halted.z == pytest.approx(PUSH.push_z, abs=1e-5)
    with pytest.raises(EmergencyStopError, match="latched"):
        arm.home()
    assert arm.tool_pose().position == pytest.approx(halted.position, abs=1e-9)
    arm.clear_emergency_stop()
    object_before = scene.object_pose()
    arm.home()  # straight up first, then across: the object is not touched on the way
    assert arm.tool_pose().position == pytest.approx(HOME.xyz, abs=1e-5)
    assert scene.object_pose() == pytest.approx(object_before, abs=1e-3)


def test_injected_arm_error_mid_push_needs_clearing(scene):
    arm = arm_in(scene, error_at_push=2, error_code=31)
    arm.push(PUSH)
    second = replace(PUSH, start=(0.37, 0.0), end=(0.40, 0.0))
    with pytest.raises(PusherError, match="injected arm error") as err:
        arm.push(second)
    assert err.value.code == 31 and arm.error_code == 31
    with pytest.raises(PusherError, match="error state"):
        arm.home()
    arm.clear_error()
    arm.home()


def test_stop_halts_a_long_motion_at_once(scene):
    arm = arm_in(scene)
    target = ToolPose.pointing_down(0.3, 0.25, 0.25)
    caught: list[BaseException] = []

    def run() -> None:
        try:
            arm.move_to(target, 0.005)  # 50 s of simulated motion
        except BaseException as exc:  # noqa: BLE001 - handed to the test thread
            caught.append(exc)

    # the motion under way is signalled from the stepping thread: a poll of the pose from this
    # one waits on the scene's lock, which the stepping loop may hold for the whole motion
    under_way, scene_step = threading.Event(), scene.step

    def counted_step() -> None:
        scene_step()
        if arm.tool_pose().y >= 0.002:
            under_way.set()

    scene.step = counted_step
    worker = threading.Thread(target=run)
    worker.start()
    wait_for(lambda: under_way.is_set() or not worker.is_alive(), 60, "the motion under way")
    assert worker.is_alive(), caught
    arm.stop()
    at_stop = arm.tool_pose().y
    worker.join(5.0)
    assert isinstance(caught[0], MotionStoppedError)
    step = 0.005 * scene.time_step
    assert arm.tool_pose().y - at_stop <= 2 * step  # at most the step under way
    assert arm.tool_pose().y < 0.25
    arm.move_to(ToolPose.pointing_down(0.3, 0.0, 0.25), 0.1)  # stop does not latch


def test_realtime_pacing_follows_the_wall_clock(scene):
    arm = SimArmPusher(scene, SimPusherConfig(home=HOME, realtime=True))
    arm.connect()
    start = time.perf_counter()
    arm.move_to(ToolPose.pointing_down(0.3, 0.01, 0.25), 0.05)  # 0.2 s of motion
    assert time.perf_counter() - start >= 0.2


@pytest.mark.slow
def test_the_simulated_arm_reaches_the_whole_shipped_workspace():
    from hardware.config import load_rig_config  # the sim types: registered by sim_backend.config

    config = load_rig_config(Path(__file__).resolve().parents[1] / "configs" / "sim.yaml")
    world = SimScene(config.scene)
    arm = SimArmPusher(world, config.pusher)
    arm.connect()
    limits = config.safety
    (x0, y0, _), (x1, y1, z1) = limits.workspace_min, limits.workspace_max
    corners = [(x, y, z) for x in (x0, x1) for y in (y0, y1) for z in (limits.floor_z, z1)]
    for yaw in (-3.1, -1.5, 0.0, 1.5, 3.1):
        for x, y, z in corners:  # arriving at each from the previous one, not from a fresh arm
            arm.move_to(ToolPose.pointing_down(x, y, z, yaw), 0.5)
            at = arm.tool_pose()  # measured by the joints' forward kinematics
            assert np.linalg.norm(at.position - (x, y, z)) < 1e-3, (x, y, z, yaw, at)
            assert abs(math.remainder(at.yaw - yaw, 2 * math.pi)) < math.radians(0.5), (yaw, at)
            require_pointing_down(at, tolerance=math.radians(0.5))
    world.close()


def test_a_stop_during_the_reach_check_is_not_lost(scene, monkeypatch):
    arm = arm_in(scene)
    check = arm._check_reachable

    def check_then_stop(pose: ToolPose) -> None:
        check(pose)
        arm.stop()  # arrives after the command began, before the first step

    monkeypatch.setattr(arm, "_check_reachable", check_then_stop)
    with pytest.raises(MotionStoppedError):
        arm.move_to(ToolPose.pointing_down(0.5, 0.2, 0.1), 0.05)
    assert arm.tool_pose().position == pytest.approx(HOME.xyz, abs=1e-5)  # not one step taken


def test_a_refused_target_leaves_the_arm_ready(scene):
    arm = arm_in(scene)
    with pytest.raises(PusherError, match="out of reach"):
        arm.move_to(ToolPose.pointing_down(1.2, 0.0, 0.1), 0.05)
    assert arm.error_code is None
    arm.move_to(ToolPose.pointing_down(0.35, 0.0, 0.2), 0.1)

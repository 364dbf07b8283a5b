"""A simulated xArm-like pusher: a URDF arm with IK whose tip pushes the object in `SimScene`.

pybullet ships an xArm 6 URDF (no xArm 5); the tool is held pointing down (roll 180°, pitch 0°)
as an xArm 5 must be, so only x, y, z and yaw are free. Each control step solves IK for the tip's
next point on the straight line, sets the joints, and drags the pusher sphere to the tip given by
forward kinematics: a target the arm cannot reach fails with the reach error, as a real arm would.
Poses are in the base frame; the arm's base stands at the scene's `T_world_base` in the world.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pybullet_data

from hardware.errors import PusherError
from hardware.interfaces import PusherDriver
from hardware.registry import DeviceContext
from hardware.types import ToolPose, matrix_rpy, require_pointing_down
from sim_backend.bullet import p
from sim_backend.config import SimPusherConfig
from sim_backend.physics import PUSHER_MAX_FORCE
from sim_backend.planar import wrap_angle
from sim_backend.sim_scene import SimScene

ARM_URDF = "xarm/xarm6_robot.urdf"
FLANGE_LINK = 6
#: Controller error codes the stand-in reports (the xArm's own numbering).
CODE_UNREACHABLE = 40  # the controller's "no IK solution" error


class SimArmPusher(PusherDriver):
    """The xArm stand-in; also the simulated camera's mount (`tool_pose`)."""

    name = "sim arm"

    def __init__(self, scene: SimScene, config: SimPusherConfig) -> None:
        super().__init__()
        self.scene = scene
        self.config = config
        self._connected = False
        self._error_code: int | None = None
        self._pose = config.home.pose()
        c = scene.client
        base = scene.world_from_base(np.eye(4))
        with scene.lock:
            self.arm = p.loadURDF(
                f"{pybullet_data.getDataPath()}/{ARM_URDF}", base[:3, 3].tolist(),
                p.getQuaternionFromEuler(matrix_rpy(base[:3, :3])), useFixedBase=True,
                physicsClientId=c,
            )  # fmt: skip
            self.joints = [
                j
                for j in range(p.getNumJoints(self.arm, physicsClientId=c))
                if p.getJointInfo(self.arm, j, physicsClientId=c)[2] != p.JOINT_FIXED
            ]
            for link in range(-1, p.getNumJoints(self.arm, physicsClientId=c)):
                p.setCollisionFilterGroupMask(self.arm, link, 0, 0, physicsClientId=c)
            info = [p.getJointInfo(self.arm, j, physicsClientId=c) for j in self.joints]
            self._lower = [i[8] for i in info]
            self._upper = [i[9] for i in info]
            pusher = scene.world.pusher
            p.changeDynamics(pusher, -1, linearDamping=0.0, physicsClientId=c)
        self._drive: int | None = None

    @classmethod
    def from_context(cls, config: SimPusherConfig, context: DeviceContext) -> SimArmPusher:
        """The registry's factory: the arm in the rig's scene."""
        return cls(context.world, config)

    # -- connection --
    def _open(self) -> None:
        """Bring the arm up at its home pose (the stand-in starts there)."""
        self._set_tip(self.config.home.pose(), tolerance=self.config.ik_tolerance)
        c = self.scene.client
        with self.scene.lock:
            tip = self._fk_tip()
            pusher = self.scene.world.pusher
            p.resetBasePositionAndOrientation(pusher, tip.tolist(), [0, 0, 0, 1], physicsClientId=c)
            self._drive = p.createConstraint(
                pusher, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0], tip.tolist(),
                physicsClientId=c,
            )  # fmt: skip
            p.changeConstraint(
                self._drive, tip.tolist(), maxForce=PUSHER_MAX_FORCE, physicsClientId=c
            )
        self._connected = True
        self.push_count = 0

    def _close(self) -> None:
        if self._drive is not None and self.scene.client >= 0:
            with self.scene.lock:
                p.removeConstraint(self._drive, physicsClientId=self.scene.client)
        self._drive = None
        self._connected = False

    @property
    def _is_open(self) -> bool:
        return self._connected

    def tool_pose(self) -> ToolPose:
        """The tip's pose measured by forward kinematics of the arm's joints."""
        with self.scene.lock:
            state = p.getLinkState(
                self.arm, FLANGE_LINK, computeForwardKinematics=1,
                physicsClientId=self.scene.client,
            )  # fmt: skip
        rotation = np.array(p.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        T = np.eye(4)
        T[:3, :3] = rotation
        T[:3, 3] = np.array(state[4]) + rotation[:, 2] * self.config.tool_length
        return ToolPose.from_matrix(self.scene.base_from_world(T))

    @property
    def error_code(self) -> int | None:
        """The arm's error code while it is in error state."""
        return self._error_code

    # -- motion --
    def _move_linear(self, pose: ToolPose, speed: float) -> None:
        if self._error_code is not None:
            raise PusherError(
                f"{self.name} is in error state; clear_error() first", self._error_code
            )
        require_pointing_down(pose)
        self._check_reachable(pose)
        start, target = self._pose, pose
        distance = float(np.linalg.norm(target.position - start.position))
        turn = wrap_angle(target.yaw - start.yaw)
        duration = max(distance / speed, abs(turn) / 1.0)  # yaw at most 1 rad/s
        steps = max(1, math.ceil(duration / self.scene.time_step))
        faults = self.config.faults
        began = time.perf_counter()
        for k in range(1, steps + 1):
            if self.interrupted:
                return
            if self.config.realtime:
                time.sleep(max(0.0, k * self.scene.time_step - (time.perf_counter() - began)))
            f = k / steps
            position = start.position + f * (target.position - start.position)
            self._set_tip(
                ToolPose.pointing_down(*position, yaw=start.yaw + f * turn),
                tolerance=self.config.ik_tolerance,
            )
            self.scene.step()
            if self.phase == "push" and f >= 0.5:
                if self.push_count == faults.estop_at_push:
                    self.emergency_stop()
                    return
                if self.push_count == faults.error_at_push:
                    self._error_code = faults.error_code
                    raise PusherError(
                        f"{self.name}: injected arm error mid-push", faults.error_code
                    )

    def _check_reachable(self, pose: ToolPose) -> None:
        """Refuse a target the arm cannot reach before moving: the joints are restored and the
        arm stays ready (a controller refuses such a command without entering an error)."""
        with self.scene.lock:
            saved, current = self.joint_positions(), self._pose
            try:
                self._set_tip(pose, tolerance=self.config.ik_tolerance, drive=False)
            except PusherError:
                self._error_code = None
                raise
            finally:
                for joint, angle in zip(self.joints, saved, strict=True):
                    p.resetJointState(self.arm, joint, angle, physicsClientId=self.scene.client)
                self._pose = current

    def _set_tip(self, pose: ToolPose, tolerance: float, drive: bool = True) -> None:
        """Solve IK for the tip at `pose`, set the joints and the pusher sphere's target."""
        c = self.scene.client
        if self.scene.T_world_base is None:
            target = pose.position
            orientation = p.getQuaternionFromEuler([pose.roll, pose.pitch, pose.yaw])
            flange = pose.position - pose.matrix()[:3, 2] * self.config.tool_length
        else:  # the pose in the world, where IK and the tip sphere are
            T_world_tool = self.scene.world_from_base(pose.matrix())
            target = T_world_tool[:3, 3]
            orientation = p.getQuaternionFromEuler(matrix_rpy(T_world_tool[:3, :3]))
            flange = target - T_world_tool[:3, 2] * self.config.tool_length
        with self.scene.lock:
            for _ in range(10):
                q = p.calculateInverseKinematics(
                    self.arm, FLANGE_LINK, flange.tolist(), orientation,
                    maxNumIterations=100, residualThreshold=1e-8, physicsClientId=c,
                )  # fmt: skip
                q = self._within_limits(q)
                for joint, angle in zip(self.joints, q, strict=True):
                    p.resetJointState(self.arm, joint, angle, physicsClientId=c)
                tip = self._fk_tip()
                error = float(np.linalg.norm(tip - target))
                if error < 1e-5:
                    break
            limits = zip(q, self._lower, self._upper, strict=True)
            outside = [i + 1 for i, (a, lo, hi) in enumerate(limits) if not lo <= a <= hi]
            if error > tolerance or outside:
                self._error_code = CODE_UNREACHABLE
                why = f"joint {outside[0]} beyond its limit" if outside else (
                    f"IK leaves the tip {error * 1000:.1f} mm away"
                )  # fmt: skip
                raise PusherError(
                    f"{self.name}: target {np.round(pose.position, 4).tolist()} m is out of reach "
                    f"({why})",
                    CODE_UNREACHABLE,
                )
            if drive and self._drive is not None:
                p.changeConstraint(
                    self._drive, tip.tolist(), maxForce=PUSHER_MAX_FORCE, physicsClientId=c
                )
        self._pose = pose

    def _within_limits(self, q: tuple[float, ...]) -> list[float]:
        """Each joint angle shifted by whole turns into its limits where that is possible
        (the same pose; pybullet's IK lets continuous joints wind up past their limits)."""
        out = []
        for angle, lo, hi in zip(q, self._lower, self._upper, strict=True):
            turns = 0.0 if lo <= angle <= hi else math.ceil((lo - angle) / (2 * math.pi))
            shifted = angle + 2 * math.pi * turns
            out.append(shifted if lo <= shifted <= hi else angle)
        return out

    def _fk_tip(self) -> np.ndarray:
        state = p.getLinkState(
            self.arm, FLANGE_LINK, computeForwardKinematics=1, physicsClientId=self.scene.client
        )
        rotation = np.array(p.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        return np.array(state[4]) + rotation[:, 2] * self.config.tool_length

    def joint_positions(self) -> list[float]:
        with self.scene.lock:
            return [
                p.getJointState(self.arm, j, physicsClientId=self.scene.client)[0]
                for j in self.joints
            ]

    def clock(self) -> float:
        """The simulation's clock (the simulated camera stamps its frames with it)."""
        return self.scene.time

    def _pass_time(self, seconds: float) -> None:
        """The world goes on for `seconds` (the object comes to rest), paced as motions are;
        the arm holds its joints (the solver would let the kinematic arm sag)."""
        began, c = time.perf_counter(), self.scene.client
        held = self.joint_positions()
        for k in range(1, math.ceil(seconds / self.scene.time_step - 1e-9) + 1):
            if self.config.realtime:
                time.sleep(max(0.0, k * self.scene.time_step - (time.perf_counter() - began)))
            with self.scene.lock:
                self.scene.step()
                for joint, angle in zip(self.joints, held, strict=True):
                    p.resetJointState(self.arm, joint, angle, physicsClientId=c)

    # -- halting and recovery --
    def _halt(self) -> None:
        """The motion loop sees `interrupted` at its next step and returns."""

    def _halt_emergency(self) -> None:
        """As `_halt`: the loop checks the latch every step."""

    def _release_emergency(self) -> None:
        """An xArm needs its error cleared and motion re-enabled after an e-stop, too."""

    def _clear_error(self) -> None:
        self._error_code = None

"""UFACTORY xArm 5 (Lite) pusher through xarm-python-sdk (the `xarm` extra).

Units are converted here and nowhere else (the SDK speaks mm, mm/s and degrees). Every SDK call's
return code is checked. At bring-up the controller's own reduced mode gets the TCP boundary and
speed cap of the safety config, a second line of defence behind `SafePusher`.
"""

from __future__ import annotations

import logging
import math
from typing import Any

from hardware.config import XArmConfig
from hardware.errors import NotConnectedError, PusherError
from hardware.extras import import_extra
from hardware.interfaces import PusherDriver
from hardware.registry import DeviceContext
from hardware.safety import SafetyLimits
from hardware.types import ToolPose, require_pointing_down

log = logging.getLogger(__name__)

#: The SDK's API return codes (xarm/x3/code.py); 0 is success.
API_CODES = {
    -9: "emergency stop",
    -8: "out of range",
    -7: "joint angle limit",
    -6: "cartesian position limit",
    -2: "not ready (motion not enabled or state not set)",
    -1: "not connected",
    1: "the controller has an uncleared error",
    2: "the controller has an uncleared warning",
    3: "response timeout",
    8: "send error (network)",
    9: "not ready to move",
    10: "execution failed",
    12: "parameter error",
    100: "motion did not finish within the timeout",
}
#: A few controller error codes (the xArm manual's table).
CONTROLLER_ERRORS = {
    1: "emergency stop button pushed",
    2: "control box emergency IO triggered",
    3: "three-state switch emergency stop",
    21: "kinematic error",
    22: "self-collision",
    23: "joint angle exceeds its limit",
    24: "speed exceeds its limit",
    25: "planning error",
    31: "collision caused abnormal current",
    35: "safety boundary limit",
    38: "abnormal joint angle",
    40: "no IK solution",
}
MM = 1000.0
#: Controller errors that are the arm's own emergency stops.
HARDWARE_ESTOPS = (1, 2, 3)
WAIT_TIMEOUT = 100


class XArmPusher(PusherDriver):
    """An xArm 5 with a pusher of `tool_length` on its flange; the TCP is the pusher tip."""

    name = "xarm"

    def __init__(self, config: XArmConfig, limits: SafetyLimits) -> None:
        super().__init__()
        self.config = config
        self.limits = limits
        self._arm: Any = None
        self.error_code = 0
        self.warn_code = 0
        self._needs_ready = False  # after a stop the controller sits in state 4

    @classmethod
    def from_context(cls, config: XArmConfig, context: DeviceContext) -> XArmPusher:
        """The registry's factory: the arm with the rig's safety limits."""
        return cls(config, context.rig.safety)

    # -- connection and bring-up --
    def _open(self) -> None:
        sdk = import_extra("xarm.wrapper", "xarm")
        try:
            arm = sdk.XArmAPI(self.config.ip, is_radian=False)
        except Exception as exc:  # the SDK raises a bare Exception when the socket fails
            raise PusherError(f"cannot connect to the xArm at {self.config.ip}: {exc}") from None
        if not arm.connected:
            raise PusherError(f"cannot connect to the xArm at {self.config.ip}")
        self._arm = arm
        try:
            arm.register_error_warn_changed_callback(self._on_error_warn)
            if arm.has_error:
                raise PusherError(
                    f"the xArm reports an error ({_describe(arm.error_code)}); check the arm, "
                    "then clear it with clear_error()",
                    arm.error_code,
                )
            self._bring_up()
        except BaseException:
            self.disconnect()
            raise
        self.push_count = 0

    def _bring_up(self) -> None:
        """Motion enable, position mode, ready state; then the controller's own limits."""
        arm, lim = self._arm, self.limits
        self._check(arm.motion_enable(enable=True), "motion_enable")
        self._check(arm.set_mode(0), "set_mode(0)")
        self._check(arm.set_state(0), "set_state(0)")
        self._check(arm.set_tcp_offset([0, 0, self.config.tool_length * MM, 0, 0, 0]), "tcp offset")
        if self.config.controller_limits:
            (x0, y0, _), (x1, y1, z1) = lim.workspace_min, lim.workspace_max
            boundary = [x1 * MM, x0 * MM, y1 * MM, y0 * MM, z1 * MM, lim.floor_z * MM]
            self._check(arm.set_reduced_tcp_boundary([round(v) for v in boundary]), "tcp boundary")
            self._check(arm.set_reduced_max_tcp_speed(lim.max_speed * MM), "reduced speed")
            self._check(arm.set_fence_mode(True), "fence mode")
            self._check(arm.set_reduced_mode(True), "reduced mode")
        self._check(arm.set_mode(0), "set_mode(0)")
        self._check(arm.set_state(0), "set_state(0)")

    def _close(self) -> None:
        arm, self._arm = self._arm, None
        arm.release_error_warn_changed_callback(self._on_error_warn)
        arm.disconnect()

    @property
    def _is_open(self) -> bool:
        return self._arm is not None

    @property
    def is_connected(self) -> bool:
        return self._arm is not None and bool(self._arm.connected)

    # -- state --
    def tool_pose(self) -> ToolPose:
        self._require_arm()
        code, values = self._arm.get_position(is_radian=False)
        self._check(code, "get_position")
        x, y, z, roll, pitch, yaw = values
        return ToolPose(
            x / MM, y / MM, z / MM, math.radians(roll), math.radians(pitch), math.radians(yaw)
        )

    def _on_error_warn(self, data: dict[str, int]) -> None:
        """The SDK's report thread calls this whenever the error or warning code changes.

        The arm's own e-stops (button, control-box IO, three-state switch) set the latch too.
        """
        self.error_code = int(data.get("error_code", 0))
        self.warn_code = int(data.get("warn_code", 0))
        if self.error_code in HARDWARE_ESTOPS:
            self._estop.set()
            self._stopped.set()
        if self.error_code:
            log.error("xArm error %s", _describe(self.error_code))
        elif self.warn_code:
            log.warning("xArm warning code %d", self.warn_code)

    # -- motion --
    def _move_linear(self, pose: ToolPose, speed: float) -> None:
        require_pointing_down(pose)
        self._require_arm()
        if self._needs_ready:
            self._check(self._arm.set_state(0), "set_state(0)")
            self._needs_ready = False
        distance = float(((pose.position - self.tool_pose().position) ** 2).sum() ** 0.5)
        timeout = distance / speed + self.config.motion_timeout_s
        code = self._arm.set_position(
            x=pose.x * MM,
            y=pose.y * MM,
            z=pose.z * MM,
            roll=180.0,
            pitch=0.0,
            yaw=math.degrees(pose.yaw),
            speed=speed * MM,
            mvacc=self.config.acceleration * MM,
            is_radian=False,
            wait=True,
            timeout=timeout,
        )
        if self.interrupted:
            return  # halted on purpose: the caller raises MotionStopped / EmergencyStop
        if code == WAIT_TIMEOUT:  # the arm may still be moving: halt it before reporting
            self._halt()
        self._check(code, "move")

    def _halt(self) -> None:
        if self._arm is not None:
            self._arm.set_state(4)
            self._needs_ready = True

    def _halt_emergency(self) -> None:
        if self._arm is not None:
            self._arm.emergency_stop()

    def _release_emergency(self) -> None:
        """`emergency_stop()` leaves the arm stopped with its errors: clear, re-enable, ready."""
        self._clear_error()

    def _clear_error(self) -> None:
        self._require_arm()
        arm = self._arm
        self._check(arm.clean_error(), "clean_error")
        self._check(arm.clean_warn(), "clean_warn")
        self._check(arm.motion_enable(enable=True), "motion_enable")
        self._check(arm.set_mode(0), "set_mode(0)")
        self._check(arm.set_state(0), "set_state(0)")
        # The SDK reports success for these calls even when the controller refused them (e.g.
        # the e-stop button is still pressed), so read the error back.
        code, (error, _) = arm.get_err_warn_code()
        self._check(code, "get_err_warn_code")
        if error:
            raise PusherError(f"the xArm still reports {_describe(error)}", error)
        self.error_code = 0
        self._needs_ready = False

    # -- helpers --
    def _require_arm(self) -> None:
        """NotConnectedError unless the SDK's handle is held (its own calls tell a lost link)."""
        if self._arm is None:
            raise NotConnectedError(f"{self.name} is not connected; call connect() first")

    def _check(self, code: Any, what: str) -> None:
        """Raise PusherError unless the SDK call succeeded (some calls return `[code, ...]`)."""
        if isinstance(code, list | tuple):
            code = code[0] if code else 0
        if code == 0:
            return
        controller = getattr(self._arm, "error_code", 0) or 0
        reason = API_CODES.get(code, "unknown SDK code")
        if controller:
            raise PusherError(f"xArm {what} failed ({reason}): {_describe(controller)}", controller)
        raise PusherError(f"xArm {what} failed: {reason}", code)


def _describe(error_code: int) -> str:
    return f"controller error {error_code}: {CONTROLLER_ERRORS.get(error_code, 'see the manual')}"

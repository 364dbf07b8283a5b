"""A fake `xarm.wrapper` module: `XArmAPI` records every call and can inject the SDK's codes.

It follows the SDK's behaviour where it matters (see the SDK source): mm and degrees, the
constructor connects and raises a bare Exception when the socket fails, `set_fence_mode` returns
a list, `emergency_stop()` returns None and does not clear errors, a failed move with wait=True
returns 1 with `error_code` set, a stop during a wait returns -9, a timeout returns 100, and
non-move calls report 0 even when the controller refused them (the SDK maps its replies 1, 2
and 9 to 0), so only `error_code` / `get_err_warn_code()` tell. The e-stop button can be pressed
(`press_estop`): error 1 until it is released and the error cleaned.
"""

from __future__ import annotations

import threading
import types
from typing import Any


class FakeXArmAPI:
    #: Faults for the next instance: connect_error, initial_error, error_on_move (controller
    #: code, on the Nth move given by error_on_move_index), timeout_on_move, block_moves,
    #: fail_calls ({method name: API code} returned by that call).
    inject: dict[str, Any] = {}
    instances: list[FakeXArmAPI] = []

    def __init__(self, port: str | None = None, is_radian: bool = False, **kwargs: Any) -> None:
        self.calls: list[tuple[str, tuple, dict]] = []
        self.inject = dict(FakeXArmAPI.inject)
        self._record("__init__", port, is_radian=is_radian, **kwargs)
        if self.inject.get("connect_error"):
            raise Exception("connect socket failed")
        self.port = port
        self.connected = True
        self.error_code = int(self.inject.get("initial_error", 0))
        self.warn_code = 0
        self.state = 4
        self.mode = 0
        self.position = [201.5, 0.0, 140.5, 180.0, 0.0, 0.0]
        self.moves = 0
        self.estop_pressed = False
        self._callbacks: list = []
        self._halted = threading.Event()
        FakeXArmAPI.instances.append(self)

    # -- bookkeeping ----------------------------------------------------------------------------
    def _record(self, name: str, *args: Any, **kwargs: Any) -> None:
        self.calls.append((name, args, kwargs))

    def names(self) -> list[str]:
        return [c[0] for c in self.calls]

    def last(self, name: str) -> tuple[tuple, dict]:
        for call in reversed(self.calls):
            if call[0] == name:
                return call[1], call[2]
        raise AssertionError(f"{name} was never called")

    def _set_error(self, code: int) -> None:
        self.error_code = code
        for callback in list(self._callbacks):
            callback({"error_code": self.error_code, "warn_code": self.warn_code})

    def _reply(self, name: str) -> int:
        """The code of a non-move call: an injected failure, else 0 (as the SDK maps it)."""
        return int(self.inject.get("fail_calls", {}).get(name, 0))

    def press_estop(self) -> None:
        """The arm's e-stop button: motion halts, error 1 until released and cleaned."""
        self.estop_pressed = True
        self.state = 4
        self._halted.set()
        self._set_error(1)

    def release_estop(self) -> None:
        self.estop_pressed = False

    @property
    def has_error(self) -> bool:
        return self.error_code != 0

    @property
    def has_warn(self) -> bool:
        return self.warn_code != 0

    # -- SDK surface ----------------------------------------------------------------------------
    def register_error_warn_changed_callback(self, callback: Any = None) -> bool:
        self._record("register_error_warn_changed_callback", callback)
        self._callbacks.append(callback)
        callback({"error_code": self.error_code, "warn_code": self.warn_code})
        return True

    def release_error_warn_changed_callback(self, callback: Any = None) -> bool:
        self._record("release_error_warn_changed_callback", callback)
        if callback in self._callbacks:
            self._callbacks.remove(callback)
            return True
        return False

    def motion_enable(self, enable: bool = True, servo_id: int | None = None) -> int:
        self._record("motion_enable", enable=enable)
        return self._reply("motion_enable")

    def set_mode(self, mode: int = 0) -> int:
        self._record("set_mode", mode)
        self.mode = mode
        return self._reply("set_mode")

    def set_state(self, state: int = 0) -> int:
        self._record("set_state", state)
        if state == 4:
            self._halted.set()
            self.state = 4
        elif not self.error_code:  # with an error the controller stays stopped, silently
            self.state = state
        return self._reply("set_state")

    def set_tcp_offset(self, offset: list[float], **kwargs: Any) -> int:
        self._record("set_tcp_offset", offset, **kwargs)
        return self._reply("set_tcp_offset")

    def set_reduced_tcp_boundary(self, boundary: list[int]) -> int:
        self._record("set_reduced_tcp_boundary", boundary)
        return self._reply("set_reduced_tcp_boundary")

    def set_reduced_max_tcp_speed(self, speed: float) -> int:
        self._record("set_reduced_max_tcp_speed", speed)
        return self._reply("set_reduced_max_tcp_speed")

    def set_fence_mode(self, on: bool) -> list[int]:
        self._record("set_fence_mode", on)
        return [self._reply("set_fence_mode")]

    def set_reduced_mode(self, on: bool) -> int:
        self._record("set_reduced_mode", on)
        return self._reply("set_reduced_mode")

    def get_err_warn_code(self, show: bool = False, lang: str = "en") -> tuple[int, list[int]]:
        self._record("get_err_warn_code")
        return 0, [self.error_code, self.warn_code]

    def set_position(self, x=None, y=None, z=None, roll=None, pitch=None, yaw=None, **kw) -> int:  # noqa: ANN001
        self._record("set_position", x, y, z, roll, pitch, yaw, **kw)
        if self.error_code:
            return 1
        if self.state != 0:
            return 9
        self.moves += 1
        if self.inject.get("error_on_move") and self.moves == self.inject.get(
            "error_on_move_index", 1
        ):
            self._set_error(int(self.inject["error_on_move"]))
            return 1
        if self.inject.get("timeout_on_move"):
            return 100
        if self.inject.get("block_moves"):
            self._halted.clear()
            self._halted.wait(5.0)
            self.state = 4
            return -9
        self.position = [x, y, z, roll, pitch, yaw]
        return 0

    def get_position(self, is_radian: bool | None = None) -> tuple[int, list[float]]:
        self._record("get_position", is_radian=is_radian)
        return 0, list(self.position)

    def emergency_stop(self) -> None:
        self._record("emergency_stop")
        self._halted.set()
        self.state = 4

    def clean_error(self) -> int:
        self._record("clean_error")
        if not self.estop_pressed:
            self._set_error(0)
        return 0

    def clean_warn(self) -> int:
        self._record("clean_warn")
        self.warn_code = 0
        return 0

    def disconnect(self) -> None:
        self._record("disconnect")
        self.connected = False


def install(monkeypatch: Any, **inject: Any) -> type[FakeXArmAPI]:
    """Put the fake `xarm` and `xarm.wrapper` modules in `sys.modules` for one test."""
    package = types.ModuleType("xarm")
    wrapper = types.ModuleType("xarm.wrapper")
    wrapper.XArmAPI = FakeXArmAPI
    package.wrapper = wrapper
    monkeypatch.setitem(__import__("sys").modules, "xarm", package)
    monkeypatch.setitem(__import__("sys").modules, "xarm.wrapper", wrapper)
    monkeypatch.setattr(FakeXArmAPI, "inject", inject)
    monkeypatch.setattr(FakeXArmAPI, "instances", [])
    return FakeXArmAPI

"""The root of the project's exceptions and the device and input errors every layer shares.

The simulator's own errors are in `sim_backend.errors`, perception's (the object to push must
be chosen) in `calibration.errors`, the application's in `pushbot.errors`; all derive from
`PushbotError`, which the CLI prints as one line (exit code 2).
"""

from __future__ import annotations


class PushbotError(Exception):
    """Base of every error pushbot raises on purpose; the CLI prints it as one line, exit 2."""


class ConfigError(PushbotError):
    """A configuration file or value is malformed, missing or out of range."""


class InvalidInputError(PushbotError):
    """A user-supplied input (file, argument, polygon, frame) cannot be used."""


class DependencyError(PushbotError):
    """An optional package (a hardware SDK extra) is not installed."""


class SafetyError(PushbotError):
    """The safety layer refused a command before anything moved; the message gives the reason."""


class TablePlaneError(SafetyError):
    """The table plane perception fitted disagrees with the config's table: the config or the
    camera's calibration is wrong (bad input: nothing moved)."""


class DeviceError(PushbotError):
    """A device reported a failure; `code` is the device's own error code where it gave one."""

    def __init__(self, message: str, code: int | None = None) -> None:
        super().__init__(message if code is None else f"{message} (device code {code})")
        self.code = code


class NotConnectedError(DeviceError):
    """A device was used before `connect()` or after `disconnect()`."""


class CameraError(DeviceError):
    """The depth camera is missing, failed or delivered an unusable frame."""


class CameraTimeoutError(CameraError):
    """No frame arrived within the timeout."""


class PusherError(DeviceError):
    """The arm reported an error or refused a command; clear it with `clear_error()`."""


class MotionStoppedError(PusherError):
    """A motion was halted by `stop()` before it completed."""


class EmergencyStopError(PusherError):
    """The emergency-stop latch is set: all motion is refused until it is cleared."""

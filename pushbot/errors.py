"""Errors of the application layer (the device and input errors they build on are in
`hardware.errors`; the simulator's in `sim_backend.errors`, perception's in
`calibration.errors`).

May import: hardware.
"""

from __future__ import annotations

from hardware.errors import InvalidInputError, PushbotError, SafetyError


class CheckpointError(PushbotError):
    """A model checkpoint or weight file is corrupt, of another version or for another model."""


class SessionFault(PushbotError):
    """A device failed mid-session: motion stopped, everything recorded kept (exit code 3).

    `what` says what happened; `advice` what the operator does next (a session's: re-run it
    with --resume), so that a caller with another next step can give its own."""

    RESUME = "fix the cause and re-run with --resume"

    def __init__(self, what: str, advice: str = RESUME) -> None:
        super().__init__(what, advice)
        self.what, self.advice = what, advice

    def __str__(self) -> str:
        return f"{self.what}: {self.advice}"


class ObjectUnfitError(InvalidInputError):
    """The object on the table is too flat or too tall for the rig's pusher (exit code 2)."""


class PathBlockedError(SafetyError):
    """A push whose path would hit an object other than the one pushed: refused before it
    moves."""


class UnreachableTargetError(InvalidInputError):
    """A target the object cannot be pushed to: outside the workspace once the object's size is
    counted, or on another object (exit code 2, refused before anything is pushed)."""

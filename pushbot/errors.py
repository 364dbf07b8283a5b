"""Errors of the application layer (the device and input errors they build on are in
`hardware.errors`; the simulator's in `sim_backend.errors`)."""

from __future__ import annotations

from hardware.errors import PushbotError


class CheckpointError(PushbotError):
    """A model checkpoint or weight file is corrupt, of another version or for another model."""


class SessionFault(PushbotError):
    """A device failed mid-session: motion stopped, everything recorded kept (exit code 3)."""

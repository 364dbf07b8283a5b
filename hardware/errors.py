"""The project's exception hierarchy (lives here because every package may import `hardware`)."""

from __future__ import annotations


class PushbotError(Exception):
    """Base of every error pushbot raises on purpose; the CLI prints it as one line, exit 2."""


class ConfigError(PushbotError):
    """A configuration file or value is malformed, missing or out of range."""


class InvalidInputError(PushbotError):
    """A user-supplied input (file, argument, polygon, frame) cannot be used."""


class InvalidPolygonError(InvalidInputError):
    """A polygon is not a simple, counter-clockwise polygon within the supported size range."""


class DatasetError(PushbotError):
    """A dataset directory or shard is missing, corrupt or inconsistent."""


class SimulationError(PushbotError):
    """The simulator could not carry out a request (e.g. the pusher lost the object)."""


class CheckpointError(PushbotError):
    """A model checkpoint or weight file is corrupt, of another version or for another model."""

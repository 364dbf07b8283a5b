"""Errors of the simulator layer: polygons it cannot simulate, failed simulations, bad datasets."""

from __future__ import annotations

from hardware.errors import InvalidInputError, PushbotError


class InvalidPolygonError(InvalidInputError):
    """A polygon is not a simple, counter-clockwise polygon within the supported size range."""


class DatasetError(PushbotError):
    """A dataset directory or shard is missing, corrupt or inconsistent."""


class SimulationError(PushbotError):
    """The simulator could not carry out a request (e.g. the pusher lost the object)."""


class ObstacleContactError(SimulationError):
    """A push brought the pushed object or the pusher into contact with another object."""

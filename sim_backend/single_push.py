"""One push of one object, for inspection (`pushbot sim push`) and for tests and benchmarks."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from hardware.errors import InvalidInputError
from sim_backend.geometry import perimeter_point
from sim_backend.physics import PushOutcome, PushWorld
from sim_backend.planar import DATASET_SETTINGS, SimSettings
from sim_backend.properties import (
    CONTACT_FRICTIONS,
    INERTIA_RATIO_RANGE,
    SUPPORTED_FRICTION,
    SUPPORTED_MASS_KG,
    ObjectProperties,
)
from sim_backend.shapes import Shape


@dataclass(frozen=True)
class PushRequest:
    """A push in the object frame: contact fraction s in [0, 1), angle from the inward normal."""

    contact: float
    direction: float  # rad, counter-clockwise positive
    length: float = 0.03

    def validate(self) -> None:
        if not 0.0 <= self.contact < 1.0:
            raise InvalidInputError(f"--contact {self.contact} is not within [0, 1)")
        if not abs(self.direction) < math.radians(90.0):
            raise InvalidInputError(
                f"--direction {math.degrees(self.direction):.1f}° is not within (-90°, 90°)"
            )
        if not 0.0 < self.length <= 0.2:
            raise InvalidInputError(f"--length {self.length} m is not within (0, 0.2]")


def check_properties(props: ObjectProperties, shape: Shape) -> None:
    """Refuse properties outside the simulator's supported range, naming the value."""
    lo, hi = SUPPORTED_MASS_KG
    if not lo <= props.mass <= hi:
        raise InvalidInputError(f"--mass {props.mass:g} kg is not within {lo:g}..{hi:g} kg")
    f_lo, f_hi = SUPPORTED_FRICTION
    for name, mu in (("surface", props.surface_friction), ("contact", props.contact_friction)):
        if not f_lo <= mu <= f_hi:
            raise InvalidInputError(f"--{name}-friction {mu:g} is not within {f_lo:g}..{f_hi:g}")
    r_lo, r_hi = INERTIA_RATIO_RANGE
    if not r_lo <= props.inertia_ratio <= r_hi:
        raise InvalidInputError(
            f"--inertia-ratio {props.inertia_ratio:g} is not within {r_lo:g}..{r_hi:g}"
        )
    from shapely.geometry import Point, Polygon

    if not Polygon(shape.vertices).convex_hull.covers(Point(props.com_x, props.com_y)):
        raise InvalidInputError(
            f"--com {props.com_x} {props.com_y} is outside the convex hull of {shape.name!r}"
        )
    from sim_backend.supports import carries, support_layout

    if not carries(support_layout(shape.vertices), (props.com_x, props.com_y)):
        raise InvalidInputError(
            f"--com {props.com_x} {props.com_y} is too near the rim of {shape.name!r}: outside "
            "its supports' hull, where the object would not rest flat"
        )


def default_properties(yaw: float = 0.0) -> ObjectProperties:
    return ObjectProperties(
        mass=0.2,
        com_x=0.0,
        com_y=0.0,
        inertia_ratio=1.0,
        contact_friction=CONTACT_FRICTIONS[0],
        surface_friction=0.5,
        initial_yaw=yaw,
    )


def simulate_push(
    shape: Shape,
    props: ObjectProperties,
    request: PushRequest,
    settings: SimSettings = DATASET_SETTINGS,
) -> PushOutcome:
    """Load `shape` with `props` at the origin with yaw `props.initial_yaw` and push it once."""
    request.validate()
    check_properties(props, shape)
    contact, normal = perimeter_point(shape.vertices, request.contact)
    with PushWorld(settings) as world:
        world.load_object(shape.vertices, props)
        return world.push_from_rest(
            props.initial_yaw, contact, normal, request.direction, request.length
        )


def outcome_json(shape: Shape, props: ObjectProperties, outcome: PushOutcome) -> dict[str, Any]:
    """The JSON of `pushbot sim push`: poses in world (m, rad), delta in the object frame."""

    def pose(v: np.ndarray) -> dict[str, float]:
        return {"x": float(v[0]), "y": float(v[1]), "theta": float(v[2])}

    return {
        "shape": shape.name,
        "properties": props.as_dict(),
        "pose_before": pose(outcome.pose_before),
        "pose_after": pose(outcome.pose_after),
        "delta": pose(outcome.delta),
        "pusher_start": outcome.pusher_start.tolist(),
        "pusher_end": outcome.pusher_end.tolist(),
    }

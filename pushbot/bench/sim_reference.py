"""The simulator against independent references (issue 27): the quasi-static outcome at every
yaw-inertia ratio and with the CoM off-centre, every configuration at rest, and no hidden state.

Each function returns plain figures, for `pushbot bench sim --json` and for the tests that hold
the targets.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np

from sim_backend import quasistatic
from sim_backend.geometry import perimeter_point
from sim_backend.physics import PushWorld
from sim_backend.planar import DATASET_SETTINGS, SimSettings, relative_pose, rotation
from sim_backend.properties import ObjectProperties, draw_configurations
from sim_backend.shapes import Shape

BOX = np.array([[-0.05, -0.04], [0.05, -0.04], [0.05, 0.04], [-0.05, 0.04]])
#: Every ratio the dataset draws from, end to end (log-uniform 0.01-100).
RATIOS = (0.01, 0.025, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0)
#: Sticking 3 cm pushes on the 10x8 cm box: (face, offset along it m, angle deg), by case set.
#: `long`: the issue's seven on the -y edge; `short`: bench sim's six on the -x edge;
#: `held_out`: nine others (docs/sim-inertia-investigation.md), never looked at while the
#: supports were chosen (the corner load was set on `long` and `short` with their CoMs).
PUSHES: dict[str, tuple[tuple[str, float, float], ...]] = {
    "long": (("-y", 0.0, 0.0), ("-y", 0.01, 0.0), ("-y", 0.02, 0.0), ("-y", -0.02, 0.0),
             ("-y", -0.03, 0.0), ("-y", 0.0, 20.0), ("-y", 0.02, -15.0)),
    "short": (("-x", 0.0, 0.0), ("-x", 0.01, 0.0), ("-x", 0.02, 0.0), ("-x", -0.02, 0.0),
              ("-x", 0.0, 15.0), ("-x", 0.02, -15.0)),
    "held_out": (("-y", 0.015, 0.0), ("-y", -0.025, 0.0), ("-y", 0.005, 10.0),
                 ("-y", -0.015, -10.0), ("-y", 0.025, 15.0), ("+x", 0.015, 0.0),
                 ("+x", -0.01, 10.0), ("+x", 0.025, -10.0), ("+x", -0.025, 5.0)),
}  # fmt: skip
#: The CoMs of each case set (m): centred, and off-centre (one near a corner).
COMS: dict[str, tuple[tuple[float, float], ...]] = {
    "long": ((0.0, 0.0), (0.015, -0.01), (-0.025, 0.02)),
    "short": ((0.0, 0.0), (0.015, -0.01), (-0.025, 0.02)),
    "held_out": ((0.0, 0.0), (-0.01, 0.015), (0.03, 0.025)),
}
#: The box's faces: a point on the face at offset 0 and its inward normal.
FACES = {"-y": ((0.0, -0.04), (0.0, 1.0)), "-x": ((-0.05, 0.0), (1.0, 0.0)),
         "+x": ((0.05, 0.0), (-1.0, 0.0))}  # fmt: skip


def _face_contact(face: str, offset: float) -> tuple[np.ndarray, np.ndarray]:
    point, normal = (np.array(v) for v in FACES[face])
    along = np.array([normal[1], -normal[0]])
    return point + offset * along, normal


def _reference(
    com: tuple[float, float], contact: np.ndarray, normal: np.ndarray, angle: float,
    settings: SimSettings,
) -> tuple[np.ndarray, bool]:  # fmt: skip
    """The quasi-static outcome on the elastic table's pressure (uniform when centred)."""
    f_max, m_max = quasistatic.limit_surface_elastic(BOX, 0.5, 0.2, com)
    out = quasistatic.quasistatic_push(
        BOX, contact, normal, angle, 0.03, 1.0, f_max, m_max, cop=com,
        pusher_radius=settings.pusher_radius,
    )  # fmt: skip
    return np.asarray(out["delta_object"]), bool(out.get("sticking", True))


def reference_agreement(
    settings: SimSettings = DATASET_SETTINGS, ratios: Iterable[float] = RATIOS
) -> dict[str, Any]:
    """Mean errors against the quasi-static reference on every case (push set x CoM), at each
    inertia ratio: per ratio the mean over all cases, and the worst case set's mean."""
    cases = [
        (name, com, face, offset, angle)
        for name, pushes in PUSHES.items()
        for com in COMS[name]
        for face, offset, angle in pushes
    ]
    refs = [
        _reference(com, *_face_contact(face, offset), math.radians(angle), settings)[0]
        for _, com, face, offset, angle in cases
    ]
    by_ratio = []
    for ratio in ratios:
        errors: dict[str, list[tuple[float, float]]] = {}
        with PushWorld(settings) as world:
            for com in sorted({c for _, c, *_ in cases}):
                world.load_object(BOX, ObjectProperties(0.2, com[0], com[1], ratio, 1.0, 0.5))
                for (name, c, face, offset, angle), ref in zip(cases, refs, strict=True):
                    if c != com:
                        continue
                    contact, normal = _face_contact(face, offset)
                    world.set_pose(np.zeros(3))
                    world.settle()
                    sim = world.push(contact, normal, math.radians(angle), 0.03).delta
                    key = f"{name} com ({com[0] * 1e3:+.0f}, {com[1] * 1e3:+.0f}) mm"
                    errors.setdefault(key, []).append(
                        (
                            float(np.hypot(*(sim[:2] - ref[:2])) * 1e3),
                            abs(math.degrees(sim[2] - ref[2])),
                        )
                    )
        sets = {k: {"translation_mm": float(np.mean([e[0] for e in v])),
                    "rotation_deg": float(np.mean([e[1] for e in v]))}
                for k, v in errors.items()}  # fmt: skip
        every = [e for v in errors.values() for e in v]
        by_ratio.append(
            {
                "inertia_ratio": ratio,
                "translation_mm": float(np.mean([e[0] for e in every])),
                "rotation_deg": float(np.mean([e[1] for e in every])),
                "worst_set_translation_mm": max(s["translation_mm"] for s in sets.values()),
                "worst_set_rotation_deg": max(s["rotation_deg"] for s in sets.values()),
                "sets": sets,
            }
        )
    return {
        "cases": len(cases),
        "reference": "quasi-static, ellipsoidal limit surface of an elastic table's pressure "
        "(uniform for a centred CoM), sim_backend.quasistatic",
        "by_ratio": by_ratio,
        "worst_translation_mm": max(r["worst_set_translation_mm"] for r in by_ratio),
        "worst_rotation_deg": max(r["worst_set_rotation_deg"] for r in by_ratio),
    }


def distinct_com_configs(shape: Shape, seed: int = 0) -> list[ObjectProperties]:
    """One configuration per distinct CoM the dataset draws for the shape (10): at rest only the
    CoM matters (the floor's stiffness is scaled with the mass; the inertia is the solver's)."""
    seen: dict[tuple[float, float], ObjectProperties] = {}
    for props in draw_configurations(shape.vertices, shape.name, seed):
        seen.setdefault((props.com_x, props.com_y), props)
    return list(seen.values())


def rest_tilts(
    shapes: Iterable[Shape], settings: SimSettings = DATASET_SETTINGS, rest: float = 1.0
) -> dict[str, Any]:
    """The tilt of every distinct-CoM configuration of every shape after the dataset's settle
    (what a push starts from) and after `rest` s more, in degrees."""
    rows = []
    for shape in shapes:
        with PushWorld(settings) as world:
            for props in distinct_com_configs(shape):
                world.load_object(shape.vertices, props)
                world.set_pose(np.zeros(3))
                world.settle()
                settled = math.degrees(world.tilt())
                world.settle(rest)
                rows.append({"shape": shape.name, "com_mm": [props.com_x * 1e3,
                             props.com_y * 1e3], "settled_deg": settled,
                             "rest_deg": math.degrees(world.tilt())})  # fmt: skip
    worst = max(rows, key=lambda r: max(r["settled_deg"], r["rest_deg"]))
    tilts = np.array([max(r["settled_deg"], r["rest_deg"]) for r in rows])
    return {
        "configurations": len(rows),
        "max_tilt_deg": float(tilts.max()),
        "median_tilt_deg": float(np.median(tilts)),
        "within_0_5_deg": int(np.sum(tilts <= 0.5)),
        "worst": worst,
        "rows": rows,
    }


#: (contact fraction, angle deg) of the pushes a trial makes before the compared one.
TRIAL_PUSHES = ((0.1, 30.0), (0.55, -40.0), (0.8, 0.0))


def hidden_state(shape: Shape, props: ObjectProperties, yaw: float = 1.1) -> dict[str, float]:
    """The same object-frame push from rest on a fresh copy and in the middle of a trial (after
    three other pushes, the object at world yaw `yaw` away from the origin), as the planning
    evaluation's table pushes: the largest difference of the outcome (mm, deg)."""
    from pushbot.planning.sim_table import SimTable

    contact, normal = perimeter_point(shape.vertices, 0.35)
    angle = math.radians(20.0)
    with PushWorld(DATASET_SETTINGS) as world:
        world.load_object(shape.vertices, props)
        fresh = world.push_from_rest(0.0, contact, normal, angle, 0.03).delta
    table = SimTable(shape.vertices, props, np.array([0.12, -0.07, yaw]))

    def push(contact: np.ndarray, normal: np.ndarray, angle: float) -> np.ndarray:
        """The table's push (it takes world points), returning the object's pose before."""
        pose = table.world.pose()
        r = rotation(float(pose[2]))
        table.push(pose[:2] + r @ contact, r @ normal, angle, 0.03)
        return pose

    try:
        for s, a in TRIAL_PUSHES:
            push(*perimeter_point(shape.vertices, s), math.radians(a))
        before = push(contact, normal, angle)
        middle = relative_pose(before, table.world.pose())
    finally:
        table.close()
    return {
        "translation_mm": float(np.hypot(*(middle[:2] - fresh[:2])) * 1e3),
        "rotation_deg": abs(math.degrees(middle[2] - fresh[2])),
    }

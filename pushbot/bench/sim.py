"""`pushbot bench sim`: simulator speed and fidelity, measured in this process."""

from __future__ import annotations

import math
import os
import time
from typing import Any

import numpy as np

from sim_backend import quasistatic
from sim_backend.geometry import perimeter_length, perimeter_point
from sim_backend.physics import PushWorld
from sim_backend.planar import (
    DATASET_SETTINGS,
    LEGACY_SETTINGS,
    REFERENCE_SETTINGS,
    SimSettings,
)
from sim_backend.properties import ObjectProperties
from sim_backend.shapes import Shape, get_shape

BOX = np.array([[-0.05, -0.04], [0.05, -0.04], [0.05, 0.04], [-0.05, 0.04]])
#: Sticking pushes on the -x face of the 10x8 cm box: (offset along y in m, angle in degrees).
BOX_PUSHES = ((0.0, 0.0), (0.01, 0.0), (0.02, 0.0), (-0.02, 0.0), (0.0, 15.0), (0.02, -15.0))


def _props(mu_s: float = 0.5, mu_c: float = 1.0, mass: float = 0.2) -> ObjectProperties:
    return ObjectProperties(
        mass=mass,
        com_x=0.0,
        com_y=0.0,
        inertia_ratio=1.0,
        contact_friction=mu_c,
        surface_friction=mu_s,
    )


def _plan(count: int) -> list[tuple[float, float]]:
    """A spread of (contact fraction, angle) pushes like one shard's."""
    angles = np.radians(np.linspace(-75, 75, 10))
    return [((k * 0.618034) % 1.0, float(angles[k % 10])) for k in range(count)]


def _run(
    world: PushWorld,
    shape: Shape,
    plan: list[tuple[float, float]],
    yaw: float = 0.0,
    canonical: bool = True,
) -> np.ndarray:
    """Deltas of the planned pushes, each from rest at world yaw `yaw`.

    `canonical` uses the simulator's yaw-0 path (as the dataset does); otherwise the object is
    placed at `yaw` in pybullet itself, which shows pybullet's own anisotropy.
    """
    out = []
    for s, angle in plan:
        contact, normal = perimeter_point(shape.vertices, s)
        if canonical:
            out.append(world.push_from_rest(yaw, contact, normal, angle, 0.03).delta)
            continue
        world.set_pose(np.array([0.0, 0.0, yaw]))
        world.settle()
        out.append(world.push(contact, normal, angle, 0.03).delta)
    return np.array(out)


def pushes_per_second(
    settings: SimSettings, shapes: list[Shape], count: int
) -> tuple[float, np.ndarray]:
    """Pushes per second on one core over `count` pushes on each shape (reset and settling
    included), plus the deltas, shape after shape."""
    deltas, elapsed = [], 0.0
    for shape in shapes:
        with PushWorld(settings) as world:
            world.load_object(shape.vertices, _props(mu_c=0.5))
            start = time.perf_counter()
            deltas.append(_run(world, shape, _plan(count)))
            elapsed += time.perf_counter() - start
    return count * len(shapes) / elapsed, np.concatenate(deltas)


#: (contact fraction, angle in degrees) pushes whose outcome is compared over world yaws.
YAW_PUSHES = ((0.3, 20.0), (0.6, 10.0))


def yaw_spread(settings: SimSettings, shape: Shape, canonical: bool) -> dict[str, float]:
    """Largest spread (max - min) of an object-frame push's outcome over world yaws 0-90 deg."""
    plan = [(s, math.radians(a)) for s, a in YAW_PUSHES]
    with PushWorld(settings) as world:
        world.load_object(shape.vertices, _props())
        d = np.array(
            [_run(world, shape, plan, math.radians(y), canonical) for y in range(0, 91, 10)]
        )
    ptp = np.ptp(d, axis=0).max(axis=0)
    return {"dx_mm": ptp[0] * 1e3, "dy_mm": ptp[1] * 1e3, "dtheta_deg": math.degrees(ptp[2])}


def repeatability(settings: SimSettings, shape: Shape, trials: int = 8) -> dict[str, float]:
    """Std of one push's outcome when the contact is perturbed by up to 0.1 mm."""
    rng = np.random.default_rng(0)
    perimeter = perimeter_length(shape.vertices)
    plan = [(0.3 + rng.uniform(-1e-4, 1e-4) / perimeter, math.radians(20.0)) for _ in range(trials)]
    with PushWorld(settings) as world:
        world.load_object(shape.vertices, _props())
        d = _run(world, shape, plan)
    std = d.std(axis=0)
    return {"dx_mm": std[0] * 1e3, "dy_mm": std[1] * 1e3, "dtheta_deg": math.degrees(std[2])}


def limit_surface_agreement(settings: SimSettings) -> dict[str, Any]:
    """Sticking pushes on a uniform-pressure 10x8 cm box: pybullet vs the ellipsoidal model."""
    mu_s = 0.5
    f_max, m_max = quasistatic.limit_surface_uniform(BOX, mu_s, 0.2)
    rows = []
    with PushWorld(settings) as world:
        world.load_object(BOX, _props(mu_s=mu_s, mu_c=1.0))
        for offset, angle_deg in BOX_PUSHES:
            contact, normal = np.array([-0.05, offset]), np.array([1.0, 0.0])
            world.set_pose(np.zeros(3))
            world.settle()
            sim = world.push(contact, normal, math.radians(angle_deg), 0.03).delta
            ref = quasistatic.quasistatic_push(
                BOX,
                contact,
                normal,
                math.radians(angle_deg),
                0.03,
                1.0,
                f_max,
                m_max,
                cop=(0.0, 0.0),
                pusher_radius=settings.pusher_radius,
            )["delta_object"]
            rows.append(
                {
                    "offset_mm": offset * 1e3,
                    "angle_deg": angle_deg,
                    "sim": [sim[0] * 1e3, sim[1] * 1e3, math.degrees(sim[2])],
                    "model": [ref[0] * 1e3, ref[1] * 1e3, math.degrees(ref[2])],
                }
            )
    err_t = [math.hypot(r["sim"][0] - r["model"][0], r["sim"][1] - r["model"][1]) for r in rows]
    err_r = [abs(r["sim"][2] - r["model"][2]) for r in rows]
    return {
        "pushes": rows,
        "mean_translation_error_mm": float(np.mean(err_t)),
        "mean_rotation_error_deg": float(np.mean(err_r)),
    }


#: Convex and concave, few and many vertices, 1 to 4 convex pieces.
BENCH_SHAPES = ("rect_10x8", "l_shape_12x9", "star5_12", "ellipse_16x9")


#: The shapes whose every distinct-CoM configuration is settled by default (`--rest all`: 69).
REST_SHAPES = ("rect_10x8", "triangle_right_14x8", "l_shape_12x9", "crescent_10x6",
               "ellipse_20x12", "star5_12")  # fmt: skip
#: Planning objects whose first configuration the hidden-state check pushes.
HIDDEN_STATE_SHAPES = ("rect_10x8", "triangle_right_14x8", "l_shape_12x9")


def fidelity(rest_shapes: list[Shape], legacy: bool = True) -> dict[str, Any]:
    """Issue 27's figures against independent references, today's settings and (`legacy`) the
    settings before dataset version 3, side by side: the quasi-static outcome at every inertia
    ratio with the CoM off-centre, the tilt at rest, no hidden state."""
    from pushbot.bench import sim_reference as ref

    out: dict[str, Any] = {
        "quasistatic": ref.reference_agreement(DATASET_SETTINGS),
        "rest": ref.rest_tilts(rest_shapes, DATASET_SETTINGS),
        "rest_shapes": [shape.name for shape in rest_shapes],
        "hidden_state": {
            name: ref.hidden_state(get_shape(name), ref.distinct_com_configs(get_shape(name))[0])
            for name in HIDDEN_STATE_SHAPES
        },
    }
    for key in ("rest",):
        out[key].pop("rows")
    if legacy:
        out["legacy"] = {
            "quasistatic": ref.reference_agreement(LEGACY_SETTINGS),
            "rest": ref.rest_tilts(rest_shapes, LEGACY_SETTINGS),
        }
        out["legacy"]["rest"].pop("rows")
    return out


def run_bench(
    pushes: int = 20,
    shape_names: tuple[str, ...] = BENCH_SHAPES,
    rest_shapes: tuple[str, ...] = REST_SHAPES,
    legacy: bool = True,
) -> dict[str, Any]:
    """Every figure of `pushbot bench sim` (`pushes` per shape)."""
    shapes = [get_shape(name) for name in shape_names]
    rate, fast = pushes_per_second(DATASET_SETTINGS, shapes, pushes)
    naive_rate, ref = pushes_per_second(REFERENCE_SETTINGS, shapes, pushes)
    diff = np.abs(fast - ref)
    full = 69 * 200 * 180
    cores = os.cpu_count() or 1
    return {
        "shapes": list(shape_names),
        "pushes_per_shape": pushes,
        "dataset_settings": _settings_json(DATASET_SETTINGS),
        "reference_settings": _settings_json(REFERENCE_SETTINGS),
        "pushes_per_s_per_core": rate,
        "naive_pushes_per_s_per_core": naive_rate,
        "speedup": rate / naive_rate,
        "full_dataset_pushes": full,
        "full_dataset_hours_this_machine": full / (rate * cores) / 3600.0,
        "cores": cores,
        "vs_reference_max_translation_mm": float(np.max(np.hypot(diff[:, 0], diff[:, 1])) * 1e3),
        "vs_reference_max_rotation_deg": float(np.degrees(np.max(diff[:, 2]))),
        "determinism_bitwise": bool(
            np.array_equal(
                fast[:pushes], pushes_per_second(DATASET_SETTINGS, shapes[:1], pushes)[1]
            )
        ),
        "yaw_spread": yaw_spread(DATASET_SETTINGS, shapes[0], canonical=True),
        "yaw_spread_pybullet_raw": yaw_spread(DATASET_SETTINGS, shapes[0], canonical=False),
        "repeatability_std": repeatability(DATASET_SETTINGS, shapes[0]),
        "limit_surface": limit_surface_agreement(DATASET_SETTINGS),
        "fidelity": fidelity([get_shape(name) for name in rest_shapes], legacy),
    }


def _settings_json(settings: SimSettings) -> dict[str, Any]:
    return {
        "time_step_s": settings.time_step,
        "push_speed_m_s": settings.push_speed,
        "solver_iterations": settings.solver_iterations,
        "support_layout": settings.support_layout,
        "support_sink_m": settings.support_sink,
        "solver_inertia_ratio": settings.solver_inertia_ratio,
    }

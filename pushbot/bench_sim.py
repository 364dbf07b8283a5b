"""`pushbot bench sim`: simulator speed and fidelity, measured in this process."""

from __future__ import annotations

import math
import os
import time
from typing import Any

import numpy as np

from sim_backend import quasistatic
from sim_backend.geometry import perimeter_length, perimeter_point
from sim_backend.physics import DATASET_SETTINGS, REFERENCE_SETTINGS, PushWorld, SimSettings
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
    world: PushWorld, shape: Shape, plan: list[tuple[float, float]], yaw: float = 0.0
) -> np.ndarray:
    out = []
    for s, angle in plan:
        contact, normal = perimeter_point(shape.vertices, s)
        world.set_pose(np.array([0.0, 0.0, yaw]))
        world.settle()
        out.append(world.push(contact, normal, angle, 0.03).delta)
    return np.array(out)


def pushes_per_second(settings: SimSettings, shape: Shape, count: int) -> tuple[float, np.ndarray]:
    """Pushes per second on one core, reset and settling included, plus the deltas."""
    with PushWorld(settings) as world:
        world.load_object(shape.vertices, _props())
        start = time.perf_counter()
        deltas = _run(world, shape, _plan(count))
        return count / (time.perf_counter() - start), deltas


def yaw_spread(settings: SimSettings, shape: Shape) -> dict[str, float]:
    """Spread (max - min) of one object-frame push's outcome over world yaws 0-90 deg."""
    plan = [(0.3, math.radians(20.0))]
    with PushWorld(settings) as world:
        world.load_object(shape.vertices, _props())
        d = np.array([_run(world, shape, plan, math.radians(y))[0] for y in range(0, 91, 15)])
    ptp = np.ptp(d, axis=0)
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


def run_bench(pushes: int = 40, shape_name: str = "rect_10x8") -> dict[str, Any]:
    """Every figure of `pushbot bench sim`."""
    shape = get_shape(shape_name)
    rate, fast = pushes_per_second(DATASET_SETTINGS, shape, pushes)
    naive_count = max(4, pushes // 4)
    naive_rate, ref = pushes_per_second(REFERENCE_SETTINGS, shape, naive_count)
    diff = np.abs(fast[:naive_count] - ref)
    full = 69 * 200 * 180
    cores = os.cpu_count() or 1
    return {
        "shape": shape.name,
        "dataset_settings": {
            "time_step_s": DATASET_SETTINGS.time_step,
            "push_speed_m_s": DATASET_SETTINGS.push_speed,
        },
        "pushes_per_s_per_core": rate,
        "naive_pushes_per_s_per_core": naive_rate,
        "speedup": rate / naive_rate,
        "full_dataset_pushes": full,
        "full_dataset_hours_this_machine": full / (rate * cores) / 3600.0,
        "cores": cores,
        "vs_reference_max_translation_mm": float(np.max(np.hypot(diff[:, 0], diff[:, 1])) * 1e3),
        "vs_reference_max_rotation_deg": float(np.degrees(np.max(diff[:, 2]))),
        "determinism_bitwise": bool(
            np.array_equal(fast, pushes_per_second(DATASET_SETTINGS, shape, pushes)[1])
        ),
        "yaw_spread": yaw_spread(DATASET_SETTINGS, shape),
        "repeatability_std": repeatability(DATASET_SETTINGS, shape),
        "limit_surface": limit_surface_agreement(DATASET_SETTINGS),
    }

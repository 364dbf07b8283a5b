"""`pushbot bench affordance`: time one push-affordance map (500 actions from 12 priors).

The object is a held-out test shape in the pybullet stand-in; its 12 priors are real simulated
pushes (random contour points, ±60° from the normal, 3 cm). The map is predicted in one batch;
for comparison the same 500 actions are predicted one call at a time.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pushbot.model.affordance import make_actions, representative_actions
from pushbot.model.checkpoint import checkpoint_label
from pushbot.model.loader import load_predictor
from pushbot.model.predictors import PHYSICS
from pushbot.model.representation import centroid_displacement, mask_centroid
from pushbot_base.topdown import MASK_SIZE, METRES_PER_PIXEL
from sim_backend.geometry import perimeter_points, rasterize_polygon, transform_points
from sim_backend.physics import PushWorld
from sim_backend.planar import DATASET_SETTINGS
from sim_backend.properties import draw_configurations
from sim_backend.shapes import get_shape

BENCH_SHAPE = "star5_12"
TARGET_MS = 150.0
#: the physics model's targets: a map, and fitting the object's priors (set_object)
PHYSICS_TARGET_MS = 50.0
PHYSICS_FIT_TARGET_MS = 500.0


def simulated_priors(shape_name: str, count: int, seed: int) -> dict[str, np.ndarray]:
    """``count`` prior pushes on a shape at the origin (yaw 0): mask, starts, ends, outcomes."""
    shape = get_shape(shape_name)
    props = draw_configurations(shape.vertices, shape.name, seed)[0]
    rng = np.random.default_rng(seed)
    contacts, normals = perimeter_points(shape.vertices, rng.uniform(0, 1, count))
    actions = make_actions(contacts, normals, np.radians(rng.uniform(-60, 60, count)))
    outcomes = []
    with PushWorld(DATASET_SETTINGS) as world:
        world.load_object(shape.vertices, props)
        for i in range(count):
            out = world.push_from_rest(0.0, contacts[i], normals[i], float(actions.angles[i]), 0.03)
            outcomes.append(out.delta)
    mask = rasterize_polygon(
        transform_points(shape.vertices, np.zeros(3)), METRES_PER_PIXEL, MASK_SIZE
    )
    moved = centroid_displacement(np.asarray(outcomes), mask_centroid(mask, METRES_PER_PIXEL))
    return {"mask": mask, "starts": actions.starts, "ends": actions.ends,
            "outcomes": moved, "vertices": shape.vertices}  # fmt: skip


def run_bench(
    checkpoint: Path | None = None, repeats: int = 20, seed: int = 0, model: str | None = None
) -> dict[str, Any]:
    """Time the map (and, for ``physics``, the fit of the priors) of one object."""
    predictor = load_predictor(model, checkpoint)
    priors = simulated_priors(BENCH_SHAPE, 12, seed)
    actions = representative_actions(priors["vertices"])
    fits = []
    for _ in range(3 if model == PHYSICS else 1):
        t0 = time.perf_counter()
        predictor.set_object(priors["mask"], METRES_PER_PIXEL, priors["starts"], priors["ends"],
                             priors["outcomes"])  # fmt: skip
        fits.append(time.perf_counter() - t0)
    for _ in range(3):
        predictor.predict(actions.starts, actions.ends)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        predictor.predict(actions.starts, actions.ends)
        times.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    for i in range(len(actions)):
        predictor.predict(actions.starts[i : i + 1], actions.ends[i : i + 1])
    single = time.perf_counter() - t0
    ms = float(np.median(times) * 1000.0)
    target = PHYSICS_TARGET_MS if model == PHYSICS else TARGET_MS
    return {
        "checkpoint": None if model == PHYSICS else checkpoint_label(checkpoint),
        "model": predictor.name,
        "shape": BENCH_SHAPE,
        "actions": len(actions),
        "priors": 12,
        "ms_per_map": round(ms, 2),
        "ms_per_map_min": round(float(np.min(times) * 1000.0), 2),
        "ms_per_map_one_at_a_time": round(single * 1000.0, 1),
        "speedup_batched": round(single * 1000.0 / ms, 1),
        "target_ms": target,
        "meets_target": ms <= target,
        "ms_set_object": round(float(np.median(fits) * 1000.0), 1),
        **({"fit_target_ms": PHYSICS_FIT_TARGET_MS,
            "fit_meets_target": float(np.median(fits)) * 1000.0 <= PHYSICS_FIT_TARGET_MS,
            "identified": predictor.identified()} if model == PHYSICS else {}),  # fmt: skip
        "torch_threads": torch.get_num_threads(),
        "repeats": repeats,
    }

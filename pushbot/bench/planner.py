"""`pushbot bench planner`: the time of one planning decision (the map is made once, apart)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from pushbot.bench.affordance import BENCH_SHAPE, simulated_priors
from pushbot.model.affordance import AffordancePredictor
from pushbot.planning.planner import build_map, choose
from pushbot_base.topdown import METRES_PER_PIXEL

TARGET_MS = 20.0


def run_bench(repeats: int = 200) -> dict[str, Any]:
    """The median time of `choose` over `repeats` poses, and the map's one-time cost."""
    predictor = AffordancePredictor.from_checkpoint()
    priors = simulated_priors(BENCH_SHAPE, 12, 0)
    predictor.set_object(priors["mask"], METRES_PER_PIXEL, priors["starts"], priors["ends"],
                         priors["outcomes"])  # fmt: skip
    start = time.perf_counter()
    amap = build_map(predictor, priors["mask"], METRES_PER_PIXEL, (0.0, 0.0), np.zeros(3))
    map_ms = (time.perf_counter() - start) * 1000
    rng = np.random.default_rng(0)
    times = []
    for k in range(repeats):
        pose = np.array([0.01 * np.sin(k), 0.01 * np.cos(k), 0.1 * k])
        start = time.perf_counter()
        choose(amap, pose, np.array([0.3, 0.1]), rng)
        times.append(time.perf_counter() - start)
    return {
        "ms_per_decision": float(np.median(times) * 1000),
        "ms_map_once": map_ms,
        "representative_actions": len(amap.angles),
        "efficient_actions": len(amap.efficient),
        "target_ms": TARGET_MS,
        "repeats": repeats,
    }

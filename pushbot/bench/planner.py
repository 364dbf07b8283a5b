"""`pushbot bench planner`: the time of one planning decision (the map is made once, apart):
the paper's greedy step, and the lookahead's search for a pose target, for a position target
behind another object and for both at once (the search, the exact obstacle check of its first
push and, the first time, the way round the object)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from pushbot.bench.affordance import BENCH_SHAPE, simulated_priors
from pushbot.model.affordance import AffordancePredictor
from pushbot.planning.planner import build_map, choose
from pushbot_base.topdown import METRES_PER_PIXEL

TARGET_MS = 20.0
#: The lookahead's decision (issue 30).
LOOKAHEAD_TARGET_MS = 100.0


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
        "lookahead": lookahead_bench(predictor, priors, max(10, repeats // 4)),
        "lookahead_target_ms": LOOKAHEAD_TARGET_MS,
        "ms_per_decision": float(np.median(times) * 1000),
        "ms_map_once": map_ms,
        "representative_actions": len(amap.angles),
        "efficient_actions": len(amap.efficient),
        "target_ms": TARGET_MS,
        "repeats": repeats,
    }


class _BenchTable:
    """The bench's table: the priors' object at the origin, one other object 12 cm along +x
    (or none), a 1 m workspace, and the exact obstacle check on the true footprints."""

    def __init__(self, priors: dict[str, Any], with_obstacle: bool) -> None:
        from shapely.geometry import Polygon

        from pushbot.model.representation import mask_centroid
        from pushbot.planning.trial import View

        centroid = mask_centroid(priors["mask"], METRES_PER_PIXEL)
        self.view = View(priors["mask"], (0.0, 0.0), np.r_[centroid, 0.0])
        self.pushed = Polygon(priors["vertices"])
        box = np.array([[-0.04, -0.06], [0.04, -0.06], [0.04, 0.06], [-0.04, 0.06]])
        self.others = [box + [0.16, 0.0]] if with_obstacle else []
        self.workspace = ((-0.5, -0.5), (0.5, 0.5))

    def observe(self) -> Any:
        return self.view

    def push(self, *args: Any) -> None:
        raise AssertionError("the bench never pushes")

    def obstacle_outlines(self) -> list[np.ndarray]:
        return self.others

    def blocked(self, starts: np.ndarray, ends: np.ndarray, turns: Any = None) -> np.ndarray:
        from shapely.geometry import Polygon

        from pushbot.planning.obstacles import blocked_paths

        if not self.others:
            return np.zeros(len(starts), bool)
        return blocked_paths(self.pushed, Polygon(self.others[0]), starts, ends, 0.01, 0.00475,
                             0.01, turns)  # fmt: skip


def lookahead_bench(predictor: Any, priors: dict[str, Any], repeats: int) -> dict[str, Any]:
    """Median and 95th-percentile ms of a lookahead decision (`Trial.plan`) in three cases, at
    `repeats` poses each; `first_ms`: the first decision, which also makes the way round."""
    from pushbot.planning.trial import Trial

    cases = {"pose": (np.array([0.3, 0.1, 2.0]), False),
             "obstacle": (np.array([0.3, 0.0]), True),
             "pose_and_obstacle": (np.array([0.3, 0.0, 2.0]), True)}  # fmt: skip
    out: dict[str, Any] = {}
    for name, (target, with_obstacle) in cases.items():
        table = _BenchTable(priors, with_obstacle)
        trial = Trial(table, predictor, {"view": table.view, "starts": priors["starts"],
                                         "ends": priors["ends"], "outcomes": priors["outcomes"]},
                      target, np.random.default_rng(0), "lookahead")  # fmt: skip
        times = []
        for k in range(repeats + 1):
            trial.pose = np.r_[table.view.pose[:2] + 0.005 * np.array([np.sin(k), np.cos(k)]),
                               0.3 * k]  # fmt: skip
            start = time.perf_counter()
            trial.plan()
            times.append((time.perf_counter() - start) * 1000)
        out[name] = {"median_ms": float(np.median(times[1:])),
                     "p95_ms": float(np.percentile(times[1:], 95)), "first_ms": times[0],
                     "sequence_length": len(trial.sequence.indices)}  # fmt: skip
    return out

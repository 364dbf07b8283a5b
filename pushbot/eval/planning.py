"""`pushbot evaluate planning`: the protocol of §5.5.1, every planner on the same trials.

A trial is an object, one of its property configurations and a target direction: the object
starts at the origin with a random yaw, takes its 12 prior pushes, and must then be pushed to a
point `distance` away from where it is, in that direction. Every planner runs the trial from the
same start with the same priors (same seeds, same physics). Tasks:
- `position`: that point (the paper's);
- `pose`: that point and a random heading (uniform over the circle);
- `obstacles`: that point, with another object placed on the straight path half-way, after the
  priors; touching it fails the trial.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import zlib
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from hardware.errors import InvalidInputError
from pushbot.errors import PathBlockedError
from pushbot.model.catalogue import PLANNER_NAMES
from pushbot.planning.lookahead import DEFAULT_LOOKAHEAD, LookaheadConfig
from pushbot.planning.planner import DEFAULT_CONFIG, PlannerConfig
from pushbot_base.files import atomic_write
from pushbot_base.progress import progress_bar
from sim_backend.errors import SimulationError
from sim_backend.properties import draw_configurations
from sim_backend.shapes import Shape, load_library

TASKS = ("position", "pose", "obstacles")
#: The evaluation's table: the object must stay inside this box (m, about the start).
WORKSPACE_HALF_M = 0.5
#: An obstacle keeps this far from the object where it starts and from the target's disc (m).
OBSTACLE_GAP_M = 0.02


@dataclass(frozen=True)
class Protocol:
    shapes: tuple[Shape, ...]
    planners: tuple[str, ...] = ("proposed", "baseline", "oracle")
    configs: int = 2
    targets: int = 2
    distance: float = 0.3
    seed: int = 0
    checkpoint: Path | None = None
    config: PlannerConfig = DEFAULT_CONFIG
    #: ``physics``, or a checkpoint's model name (None: whatever ``checkpoint`` holds)
    model: str | None = None
    task: str = "position"
    lookahead: LookaheadConfig = DEFAULT_LOOKAHEAD

    def trials(self) -> list[tuple[int, int, int]]:
        return [(s, c, t) for s in range(len(self.shapes)) for c in range(self.configs)
                for t in range(self.targets)]  # fmt: skip


_PREDICTOR: Any = None


def _init_worker(model: str | None, checkpoint: Path | None) -> None:
    import torch

    from pushbot.model.loader import load_predictor

    global _PREDICTOR
    torch.set_num_threads(1)
    _PREDICTOR = load_predictor(model, checkpoint)


def _run(args: tuple[Protocol, tuple[int, int, int]]) -> dict[str, Any]:
    """Every planner on one trial."""
    from pushbot.planning.sim_table import SimTable
    from pushbot.planning.trial import run_trial

    protocol, (s, c, t) = args
    shape = protocol.shapes[s]
    props = draw_configurations(shape.vertices, shape.name, protocol.seed)[c]
    trial_seed = zlib.crc32(f"{protocol.seed}/{shape.name}/{c}/{t}".encode())
    setup = np.random.default_rng(trial_seed)
    yaw, direction = setup.uniform(-math.pi, math.pi, 2)
    heading = setup.uniform(-math.pi, math.pi)  # drawn after: the position task's draws stay
    way = np.array([math.cos(direction), math.sin(direction)])
    results = {}
    row: dict[str, Any] = {"object": shape.name, "config": c, "target": t}
    for planner in protocol.planners:
        box = ((-WORKSPACE_HALF_M, -WORKSPACE_HALF_M), (WORKSPACE_HALF_M, WORKSPACE_HALF_M))
        table = SimTable(shape.vertices, props, np.array([0.0, 0.0, yaw]), workspace=box)

        def target(pose: np.ndarray) -> np.ndarray:
            point = pose[:2] + protocol.distance * way
            return np.r_[point, heading] if protocol.task == "pose" else point

        def place_obstacle(trial: Any, table: SimTable = table) -> None:
            pose = table.world.pose()
            other = obstacle_outline(shape.vertices, pose, trial.target, trial_seed)
            row["obstacle"] = None if other is None else other.tolist()
            if other is None:  # an object too big for one between it and its target
                row["no_room"] = True
            else:
                table.set_others([other])

        try:
            result = run_trial(
                table, _PREDICTOR, target, np.random.default_rng(trial_seed + 1),
                planner.removesuffix("_update"), protocol.config,
                update_priors=planner.endswith("_update"), lookahead=protocol.lookahead,
                before_pushing=place_obstacle if protocol.task == "obstacles" else None,
            )  # fmt: skip
            heading_error = result.final_heading_error_rad
            results[planner] = {"success": result.success, "pushes": result.pushes,
                                "movement": result.accumulated_movement_m,
                                "final_distance_m": result.final_distance_m,
                                "final_heading_error_deg": None if heading_error is None
                                else math.degrees(heading_error),
                                "collided": result.collided, "refused": result.refused,
                                "min_clearance_m": table.min_clearance_m
                                if math.isfinite(table.min_clearance_m) else None,
                                "tipped_while_planning": result.tipped,
                                "tipped": False}  # fmt: skip
        except PathBlockedError as exc:  # no push left: a failed trial
            results[planner] = {"success": False, "pushes": protocol.config.max_steps,
                                "movement": None, "final_distance_m": None,
                                "final_heading_error_deg": None, "collided": False,
                                "refused": 1, "blocked": str(exc), "min_clearance_m": None,
                                "tipped_while_planning": False, "tipped": False}  # fmt: skip
        except SimulationError:  # tipped during the priors: a failed trial for every planner
            results[planner] = {"success": False, "pushes": protocol.config.max_steps,
                                "movement": None, "final_distance_m": None,
                                "final_heading_error_deg": None, "collided": False,
                                "refused": 0, "min_clearance_m": None,
                                "tipped_while_planning": False, "tipped": True}  # fmt: skip
        finally:
            table.close()
    return {**row, "results": results}


def obstacle_outline(
    vertices: np.ndarray, pose: np.ndarray, target: np.ndarray, seed: int
) -> np.ndarray | None:
    """Another object's footprint (table frame) half-way along the straight path from the
    object at `pose` (object frame, table frame) to `target`: a library shape drawn by `seed`
    at a random yaw, scaled down until it is `OBSTACLE_GAP_M` from the object and from the
    disc the object covers at the target whatever its heading; None where not even a sliver
    fits (an object over about 13 cm from its centroid, 30 cm from its target)."""
    from shapely.geometry import Point, Polygon

    from sim_backend.geometry import transform_points

    rng = np.random.default_rng([seed, 7])
    library = sorted(load_library().values(), key=lambda shape: shape.name)
    shape = library[int(rng.integers(len(library)))]
    body = Polygon(transform_points(vertices, pose))
    centroid = np.array(body.centroid.coords[0])
    radius = float(np.linalg.norm(np.asarray(body.exterior.coords) - centroid, axis=1).max())
    at_target = Point(*target[:2]).buffer(radius)
    middle = (centroid + np.asarray(target[:2], float)) / 2
    own = shape.vertices - np.asarray(Polygon(shape.vertices).centroid.coords[0])
    placed = np.r_[middle, rng.uniform(-math.pi, math.pi)]
    for scale in 0.9 ** np.arange(30):
        outline = transform_points(own * scale, placed)
        footprint = Polygon(outline)
        if min(footprint.distance(body), footprint.distance(at_target)) >= OBSTACLE_GAP_M:
            return outline
    return None


def evaluate_planning(
    protocol: Protocol, workers: int = 1, progress: bool = True
) -> dict[str, Any]:
    """Run the protocol; aggregate Table 7 and the accumulated movements of Fig. 15."""
    for name in protocol.planners:
        if name not in PLANNER_NAMES:
            raise InvalidInputError(f"unknown planner {name!r}; one of {', '.join(PLANNER_NAMES)}")
    tasks = [(protocol, trial) for trial in protocol.trials()]
    bar = {"total": len(tasks), "desc": "planning trials", "unit": "trial"}
    if workers > 1:
        context = mp.get_context("fork")
        with context.Pool(workers, _init_worker, (protocol.model, protocol.checkpoint)) as pool:
            rows = list(progress_bar(pool.imap(_run, tasks), progress, **bar))
    else:
        _init_worker(protocol.model, protocol.checkpoint)
        rows = list(progress_bar(map(_run, tasks), progress, **bar))
    return aggregate(rows, protocol)


def _stats(entries: Sequence[dict[str, Any]], max_steps: int) -> dict[str, Any]:
    """Success rate and pushes over every trial: one whose object tipped (during the priors or
    the planner's pushes) is a failure, and a failure counts `max_steps` pushes. The movement is
    averaged over the trials that have one (not those tipped during the priors). No trial:
    None (null in JSON) for every figure."""
    if not entries:
        return {"success_rate": None, "mean_pushes": None, "std_pushes": None,
                "mean_accumulated_movement_m": None, "trials": 0, "tipped": 0}  # fmt: skip
    pushes = [e["pushes"] if e["success"] else max_steps for e in entries]
    movements = [e["movement"] for e in entries if e["movement"] is not None]

    def mean_of(key: str) -> float | None:
        values = [e[key] for e in entries if e.get(key) is not None]
        return float(np.mean(values)) if values else None

    return {
        "success_rate": float(np.mean([bool(e["success"]) for e in entries])),
        "mean_pushes": float(np.mean(pushes)),
        "std_pushes": float(np.std(pushes)),
        "mean_accumulated_movement_m": float(np.mean(movements)) if movements else None,
        "mean_final_distance_m": mean_of("final_distance_m"),
        "mean_final_heading_error_deg": mean_of("final_heading_error_deg"),
        "trials": len(entries),
        "tipped": sum(bool(e["tipped"] or e.get("tipped_while_planning")) for e in entries),
        "collided": sum(bool(e.get("collided")) for e in entries),
        "trials_with_refused_push": sum(bool(e.get("refused")) for e in entries),
    }


def aggregate(rows: Sequence[dict[str, Any]], protocol: Protocol) -> dict[str, Any]:
    max_steps = protocol.config.max_steps
    planners: dict[str, Any] = {}
    # a trial with no room for an obstacle is no obstacle trial: left out, and counted
    every = list(rows)
    no_room = sum(bool(r.get("no_room")) for r in every)
    rows = [r for r in every if not r.get("no_room")]
    for name in protocol.planners:
        entries = [r["results"][name] for r in rows]
        per_object = {
            obj: _stats([r["results"][name] for r in rows if r["object"] == obj], max_steps)
            for obj in dict.fromkeys(r["object"] for r in rows)
        }
        planners[name] = _stats(entries, max_steps) | {
            "per_object": per_object,
            "movements_m": [e["movement"] for e in entries if e["movement"] is not None],
        }
    return {
        "planners": planners,
        "protocol": {
            "objects": [s.name for s in protocol.shapes],
            "configs": protocol.configs,
            "targets": protocol.targets,
            "distance_m": protocol.distance,
            "max_steps": max_steps,
            "threshold_m": protocol.config.threshold_m,
            "task": protocol.task,
            "heading_threshold_deg": protocol.config.heading_threshold_deg
            if protocol.task == "pose" else None,
            "lookahead": asdict(protocol.lookahead),
            "seed": protocol.seed,
            "model": protocol.model,
            "trials": len(rows),
            "trials_without_room_for_an_obstacle": no_room,
            "pushes_count_failures_as": max_steps,
        },
        # every trial, for looking at the failures: object, configuration, target, per planner
        "rows": every,
    }


def markdown_table(report: dict[str, Any]) -> str:
    """Table 7: mean ± std pushes and success rate, per object and planner."""
    names = list(report["planners"])
    objects = report["protocol"]["objects"]
    lines = ["| object | " + " | ".join(f"{n} pushes | {n} success" for n in names) + " |",
             "|---" * (1 + 2 * len(names)) + "|"]  # fmt: skip
    for obj in [*objects, "all"]:
        cells = []
        for name in names:
            s = (
                report["planners"][name]
                if obj == "all"
                else report["planners"][name]["per_object"].get(obj, {"trials": 0})
            )
            if s["trials"] == 0:
                cells += ["-", "-"]
                continue
            cells += [
                f"{s['mean_pushes']:.1f} ± {s['std_pushes']:.1f}",
                f"{s['success_rate'] * 100:.0f}%",
            ]
        label = "**all**" if obj == "all" else obj
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def movement_plot(report: dict[str, Any], path: Path) -> None:
    """Fig. 15: the accumulated movement of the object per planner, as box plots."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(report["planners"])
    data = [np.array(report["planners"][n]["movements_m"]) * 100 for n in names]
    fig, ax = plt.subplots(figsize=(1.6 * len(names) + 2, 3.5))
    ax.boxplot(data, tick_labels=names)
    ax.axhline(report["protocol"]["distance_m"] * 100, color="grey", ls="--", lw=1,
               label="straight-line distance")  # fmt: skip
    ax.set_ylabel("accumulated movement (cm)")
    ax.set_title(f"{report['protocol']['trials']} trials")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    path = Path(path)
    if not path.suffix:  # as savefig does: the default format, its extension appended
        path = path.with_name(f"{path.name}.{plt.rcParams['savefig.format']}")
    try:
        atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=120))
    finally:
        plt.close(fig)


def with_config(protocol: Protocol, **changes: Any) -> Protocol:
    return replace(protocol, config=replace(protocol.config, **changes))

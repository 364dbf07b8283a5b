"""`pushbot evaluate tipping`: how often SimPush pushes tip the object, with and without the tip
stops, and how much the stops change the outcome of the pushes that did not tip."""

from __future__ import annotations

import multiprocessing as mp
from dataclasses import replace
from typing import Any

import numpy as np
from shapely.geometry import MultiPoint, Point

from sim_backend.geometry import perimeter_point
from sim_backend.planar import DATASET_SETTINGS, TIPPED_RAD, SimSettings
from sim_backend.properties import draw_configurations, shape_seed
from sim_backend.shapes import Shape, load_library

#: The two settings compared: the dataset's, and the same without its tip stops.
VARIANTS = ("stops", "no_stops")


def _settings(variant: str) -> SimSettings:
    return DATASET_SETTINGS if variant == "stops" else replace(DATASET_SETTINGS, tip_stop_gap=None)


def sample(shapes: list[Shape], configs: int, pushes: int, seed: int) -> list[tuple[Any, ...]]:
    """(shape, configuration index, [(push index, contact fraction, angle)]): `configs` of each
    shape's 200 configurations and `pushes` of each one's 180 SimPush pushes, drawn with `seed`."""
    from sim_backend.simpush import push_plan

    chosen = []
    for shape in shapes:
        rng = np.random.default_rng(shape_seed(seed, shape.name))
        for c in rng.choice(200, configs, replace=False):
            plan = push_plan(shape, np.random.default_rng(shape_seed(0, f"{shape.name}/{c}")))
            picked = np.random.default_rng(int(c)).choice(len(plan), pushes, replace=False)
            chosen.append((shape, int(c), [(int(k), *plan[k]) for k in picked]))
    return chosen


def _run(task: tuple[Shape, int, list[tuple[int, float, float]]]) -> list[dict[str, Any]]:
    """Every variant on one (shape, configuration)'s chosen pushes."""
    from sim_backend.physics import PushWorld
    from sim_backend.simpush import PUSH_LENGTH_M
    from sim_backend.supports import support_layout

    shape, c, pushes = task
    props = draw_configurations(shape.vertices, shape.name, 0)[c]
    spheres = MultiPoint(support_layout(shape.vertices, DATASET_SETTINGS.support_layout))
    on_supports = spheres.convex_hull.contains(Point(props.com_x, props.com_y))
    rows = [{"shape": shape.name, "config": c, "push": k, "com_on_supports": on_supports}
            for k, _, _ in pushes]  # fmt: skip
    for variant in VARIANTS:
        with PushWorld(_settings(variant)) as world:
            world.load_object(shape.vertices, props)
            for row, (_, s, angle) in zip(rows, pushes, strict=True):
                contact, normal = perimeter_point(shape.vertices, s)
                out = world.push_from_rest(props.initial_yaw, contact, normal, angle,
                                           PUSH_LENGTH_M)  # fmt: skip
                row[variant] = {"delta": out.delta.tolist(), "tilt": out.max_tilt}
    return rows


def evaluate_tipping(
    configs: int = 3, pushes: int = 10, seed: int = 7, workers: int = 1, progress: bool = True
) -> dict[str, Any]:
    """Tipped pushes per variant over the sample, and the stops' change of the outcomes."""
    shapes = list(load_library().values())
    tasks = sample(shapes, configs, pushes, seed)
    rows: list[dict[str, Any]] = []
    bar = None
    if progress:
        from pushbot_base.progress import progress_bar

        bar = progress_bar(total=len(tasks), desc="configurations", unit="config")
    pool = mp.get_context("fork").Pool(workers) if workers > 1 else None
    try:
        for result in pool.imap(_run, tasks) if pool else map(_run, tasks):
            rows += result
            if bar is not None:
                bar.update()
    finally:
        if pool is not None:
            pool.close()
        if bar is not None:
            bar.close()
    return summarise(rows, {"configs_per_shape": configs, "pushes_per_config": pushes,
                            "seed": seed, "shapes": len(shapes)})  # fmt: skip


def summarise(rows: list[dict[str, Any]], protocol: dict[str, Any]) -> dict[str, Any]:
    report: dict[str, Any] = {"protocol": protocol | {"pushes": len(rows)}, "variants": {}}
    for variant in VARIANTS:
        tilt = np.array([r[variant]["tilt"] for r in rows])
        report["variants"][variant] = {
            "tipped": int(np.sum(tilt > TIPPED_RAD)),
            "tipped_fraction": float(np.mean(tilt > TIPPED_RAD)) if len(rows) else None,
            "max_tilt_deg": float(np.degrees(tilt.max())) if len(rows) else None,
            "median_tilt_deg": float(np.degrees(np.median(tilt))) if len(rows) else None,
        }
    upright = [r for r in rows if r["no_stops"]["tilt"] <= TIPPED_RAD]
    report["change_of_untipped_outcomes"] = {
        "all": _change(upright),
        "com_on_supports": _change([r for r in upright if r["com_on_supports"]]),
        "com_off_supports": _change([r for r in upright if not r["com_on_supports"]]),
    }
    return report


def _change(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """How far the stops moved the outcome: translation (mm) and rotation (degrees)."""
    if not rows:
        return {"pushes": 0, "median_mm": None, "mean_mm": None, "median_deg": None,
                "mean_deg": None}  # fmt: skip
    a = np.array([r["stops"]["delta"] for r in rows])
    b = np.array([r["no_stops"]["delta"] for r in rows])
    mm = np.hypot(*(a[:, :2] - b[:, :2]).T) * 1000
    deg = np.degrees(np.abs(np.angle(np.exp(1j * (a[:, 2] - b[:, 2])))))
    return {"pushes": len(rows), "median_mm": float(np.median(mm)), "mean_mm": float(mm.mean()),
            "median_deg": float(np.median(deg)), "mean_deg": float(deg.mean())}  # fmt: skip

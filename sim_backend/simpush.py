"""The SimPush dataset generator (paper Algorithm 1): Parquet shards of one (shape, config) each.

Layout of a dataset directory::

    manifest.json                      # seed, settings, mask geometry, shapes, shard index
    shards/<shape>/<config>.parquet    # ~180 pushes of one shape under one configuration

Every shard is written to a temporary file and renamed, so a shard file either is complete or
does not exist; a re-run with the same arguments generates only the missing shards. A shard
depends only on (seed, shape, configuration), never on the worker that made it.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from hardware.errors import InvalidInputError
from pushbot_base.files import atomic_write, strict_json
from pushbot_base.progress import progress_bar
from pushbot_base.topdown import MASK_SIZE, METRES_PER_PIXEL
from sim_backend.errors import DatasetError
from sim_backend.geometry import (
    perimeter_length,
    perimeter_point,
    rasterize_polygon,
    transform_points,
)
from sim_backend.physics import PushWorld
from sim_backend.planar import DATASET_SETTINGS, SimSettings
from sim_backend.properties import CONFIGURATIONS_PER_SHAPE, draw_configurations, shape_seed
from sim_backend.shapes import Shape
from sim_backend.shards import (
    COLUMNS,
    FORMAT,
    FORMAT_VERSION,
    VERSION_CHANGES,
    pack_mask,
    read_manifest,
    shard_relpath,
    write_shard_file,
)

CONTACT_POINTS = 18
DIRECTIONS_DEG = tuple(float(a) for a in np.linspace(-75.0, 75.0, 10))
PUSH_LENGTH_M = 0.03
PERTURBATION_M = 0.002


@dataclass(frozen=True)
class ShardTask:
    """Everything a worker needs to make one shard (picklable, no pybullet state)."""

    shape: Shape
    config_index: int
    seed: int
    path: str
    settings: SimSettings = DATASET_SETTINGS


def push_plan(shape: Shape, rng: np.random.Generator) -> list[tuple[float, float]]:
    """(contact fraction s, angle rad) for ~18 evenly spread contacts x 10 directions, perturbed."""
    perimeter = perimeter_length(shape.vertices)
    plan = []
    for k in range(CONTACT_POINTS):
        for angle_deg in DIRECTIONS_DEG:
            eps = rng.uniform(-PERTURBATION_M, PERTURBATION_M) / perimeter
            s = ((k + 0.5) / CONTACT_POINTS + eps) % 1.0
            plan.append((s, math.radians(angle_deg)))
    return plan


def simulate_shard(task: ShardTask) -> dict[str, np.ndarray | list]:
    """Run Algorithm 1 for one (shape, configuration); return the shard's columns."""
    shape = task.shape
    props = draw_configurations(shape.vertices, shape.name, task.seed)[task.config_index]
    rng = np.random.default_rng(shape_seed(task.seed, f"{shape.name}/{task.config_index}"))
    pose0 = np.array([0.0, 0.0, props.initial_yaw])
    mask = rasterize_polygon(transform_points(shape.vertices, pose0), METRES_PER_PIXEL, MASK_SIZE)
    cols: dict[str, list] = {name: [] for name in COLUMNS}
    with PushWorld(task.settings) as world:
        world.load_object(shape.vertices, props)
        for index, (s, angle) in enumerate(push_plan(shape, rng)):
            contact, normal = perimeter_point(shape.vertices, s)
            out = world.push_from_rest(props.initial_yaw, contact, normal, angle, PUSH_LENGTH_M)
            row = {
                "shape": shape.name,
                "split": shape.split,
                "config": task.config_index,
                "push": index,
                "contact_s": s,
                "contact_x": contact[0],
                "contact_y": contact[1],
                "normal_x": normal[0],
                "normal_y": normal[1],
                "angle": angle,
                "pusher_start_x": out.pusher_start[0],
                "pusher_start_y": out.pusher_start[1],
                "pusher_end_x": out.pusher_end[0],
                "pusher_end_y": out.pusher_end[1],
                "pose_before_x": out.pose_before[0],
                "pose_before_y": out.pose_before[1],
                "pose_before_theta": out.pose_before[2],
                "pose_after_x": out.pose_after[0],
                "pose_after_y": out.pose_after[1],
                "pose_after_theta": out.pose_after[2],
                "com_before_x": out.com_before[0],
                "com_before_y": out.com_before[1],
                "com_before_z": out.com_before[2],
                "com_after_x": out.com_after[0],
                "com_after_y": out.com_after[1],
                "com_after_z": out.com_after[2],
                "dx": out.delta[0],
                "dy": out.delta[1],
                "dtheta": out.delta[2],
                "mass": props.mass,
                "com_x": props.com_x,
                "com_y": props.com_y,
                "inertia_ratio": props.inertia_ratio,
                "contact_friction": props.contact_friction,
                "surface_friction": props.surface_friction,
                "max_tilt": out.max_tilt,
                "mask": pack_mask(mask),
            }
            for name in COLUMNS:
                cols[name].append(row[name])
    return cols


def write_shard(task: ShardTask) -> tuple[str, int]:
    """Simulate one shard and write it atomically; returns (path, number of pushes)."""
    rows = write_shard_file(Path(task.path), simulate_shard(task))
    return task.path, rows


# -- the run --------------------------------------------------------------------------------


@dataclass(frozen=True)
class GenerationPlan:
    out: Path
    shapes: list[Shape]
    configs: int
    seed: int
    settings: SimSettings = DATASET_SETTINGS

    def tasks(self) -> list[ShardTask]:
        return [
            ShardTask(
                shape, c, self.seed, str(self.out / shard_relpath(shape.name, c)), self.settings
            )
            for shape in self.shapes
            for c in range(self.configs)
        ]

    def header(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "changes": VERSION_CHANGES[FORMAT_VERSION],
            "seed": self.seed,
            "settings": asdict(self.settings),
            "mask": {"size": MASK_SIZE, "metres_per_pixel": METRES_PER_PIXEL},
            "push_length_m": PUSH_LENGTH_M,
            "contact_points": CONTACT_POINTS,
            "directions_deg": list(DIRECTIONS_DEG),
        }


def _check_compatible(plan: GenerationPlan, manifest: dict[str, Any]) -> None:
    header = plan.header()
    if manifest.get("version") != header["version"]:
        raise DatasetError(
            f"{plan.out}: a dataset of version {manifest.get('version')}, and this pushbot "
            f"writes version {header['version']} (its manifest says what changed): old versions "
            "are read, not extended; use another --out"
        )
    for key in ("format", "seed", "settings", "mask"):
        if manifest.get(key) != header[key]:
            raise DatasetError(
                f"{plan.out}: existing dataset has a different {key} "
                f"({manifest.get(key)!r} != {header[key]!r}); use another --out"
            )
    for shape in plan.shapes:
        known = manifest.get("shapes", {}).get(shape.name)
        if known is not None and not np.allclose(known["vertices"], shape.vertices):
            raise DatasetError(f"{plan.out}: shape {shape.name!r} exists with other vertices")


def write_manifest(plan: GenerationPlan, previous: dict[str, Any] | None) -> dict[str, Any]:
    """Rebuild the manifest from the shard files that exist (the files are the truth)."""
    manifest = plan.header()
    shapes = dict(previous.get("shapes", {})) if previous else {}
    for shape in plan.shapes:
        shapes[shape.name] = {"split": shape.split, "vertices": shape.vertices.tolist()}
    shards = {}
    for name in sorted(shapes):
        folder = plan.out / "shards" / name
        for f in sorted(folder.glob("[!.]*.parquet")) if folder.is_dir() else []:  # not temps
            rows = pq.ParquetFile(f).metadata.num_rows
            shards[f"{name}/{f.stem}"] = {
                "shape": name,
                "config": int(f.stem),
                "pushes": rows,
                "file": str(f.relative_to(plan.out)),
            }
    manifest["shapes"] = shapes
    manifest["shards"] = shards
    text = strict_json(manifest, indent=1)
    plan.out.mkdir(parents=True, exist_ok=True)
    atomic_write(plan.out / "manifest.json", lambda tmp: Path(tmp).write_text(text), durable=True)
    return manifest


def generate(
    plan: GenerationPlan,
    workers: int = 1,
    backend: str = "local",
    progress: bool = True,
) -> dict[str, Any]:
    """Generate every missing shard of `plan`; returns the final manifest."""
    if not 1 <= plan.configs <= CONFIGURATIONS_PER_SHAPE:
        raise InvalidInputError(f"--configs must be within 1..{CONFIGURATIONS_PER_SHAPE}")
    if workers < 1:
        raise InvalidInputError("--workers must be at least 1")
    plan.out.mkdir(parents=True, exist_ok=True)
    previous = None
    if (plan.out / "manifest.json").exists():
        previous = read_manifest(plan.out)
        _check_compatible(plan, previous)
    write_manifest(plan, previous)  # records the run's header before any shard exists
    todo = [t for t in plan.tasks() if not Path(t.path).exists()]
    pushes_per_shard = CONTACT_POINTS * len(DIRECTIONS_DEG)
    bar = progress_bar(None, progress, total=len(todo) * pushes_per_shard, unit="push",
                       smoothing=0.05, dynamic_ncols=True)  # fmt: skip
    try:
        for _path, rows in _run(todo, workers, backend):
            bar.update(rows)
    finally:
        bar.close()
    return write_manifest(plan, read_manifest(plan.out))


def _run(tasks: Sequence[ShardTask], workers: int, backend: str) -> Iterable[tuple[str, int]]:
    if not tasks:
        return []
    if backend == "ray":
        return _run_ray(tasks, workers)
    if backend != "local":
        raise InvalidInputError(f"unknown backend {backend!r} (local or ray)")
    if workers == 1:
        return (write_shard(t) for t in tasks)
    import multiprocessing as mp

    pool = mp.get_context("spawn").Pool(workers)
    results = pool.imap_unordered(write_shard, tasks)

    def drain() -> Iterable[tuple[str, int]]:
        try:
            yield from results
        finally:
            pool.terminate()
            pool.join()

    return drain()


def _run_ray(tasks: Sequence[ShardTask], workers: int) -> Iterable[tuple[str, int]]:
    try:
        import ray
    except ImportError as err:
        raise InvalidInputError("the ray backend needs Ray: pip install 'pushbot[ray]'") from err
    started = not ray.is_initialized()
    if started:
        address = os.environ.get("RAY_ADDRESS")
        ray.init(
            address=address,
            num_cpus=None if address else workers,
            include_dashboard=False,
            log_to_driver=False,
        )
    remote = ray.remote(num_cpus=1)(write_shard)
    pending = [remote.remote(t) for t in tasks]
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
        if started:
            ray.shutdown()

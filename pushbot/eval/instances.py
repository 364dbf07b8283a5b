"""`pushbot evaluate perception`'s instance scores: is each object found as one object?

Two sets, neither made by the code under test:
- simulated RGB-D frames over simulated tables (`sim_backend.instance_scenes`), whose exact
  instance labels come from pybullet's segmentation buffer, with thin, notched, multi-height,
  two-colour, depth-broken and touching objects: a tuning part (seeds `TUNE_SEEDS`) and a
  scored part (`SCORE_SEEDS`) nobody looked at while choosing;
- the real single-object frames (`tabletop_depth`), where the answer is one object.

Per set: objects found against true, the fraction found whole (IoU >= `WHOLE_IOU` with one
perceived object), the over-split (one object in several) and under-split (several as one)
counts, per kind of object too. The simulated objects are scored on the top-down grid the
model sees, against their exact footprints (an image-space score would count the side walls a
tilted camera sees, which perception leaves out by design).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from calibration.perception import PerceptionConfig, perceive_objects

#: An object is found whole when one perceived object matches it by this IoU or more.
WHOLE_IOU = 0.8
#: A perceived object is a piece of a true object when this fraction of it lies on it ...
PIECE_OF = 0.5
#: ... and it covers at least this fraction of the true object (smaller: a speck).
PIECE_COVERS = 0.1
#: A perceived object joins two true objects when it covers this fraction of each.
MERGES = 0.2
TUNE_SEEDS = range(0, 60)
SCORE_SEEDS = range(1000, 1150)
INSTANCE_TARGETS = {"sim_found_whole": 0.95, "real_single_found_as_one": 1.0,
                    "real_single_mean_iou": 0.85, "real_single_min_iou": 0.75}  # fmt: skip


def match_instances(truth: np.ndarray, perceived: list[np.ndarray]) -> list[dict]:
    """Each true object of the label image `truth` (0 = none) against the perceived objects'
    masks on the same grid: its best IoU, whether several perceived objects are pieces of it,
    and whether its best match also covers other true objects."""
    ids = [int(i) for i in np.unique(truth) if i != 0]
    flat = truth.ravel()
    sizes = {i: int((flat == i).sum()) for i in ids}
    overlaps = []  # per perceived object: {true id: pixels}
    for mask in perceived:
        on = mask.ravel() > 0
        counts = np.bincount(flat[on], minlength=int(truth.max()) + 1)
        overlaps.append(({i: int(counts[i]) for i in ids if counts[i]}, int(on.sum())))
    out = []
    for i in ids:
        ious = [o.get(i, 0) / (sizes[i] + n - o.get(i, 0)) for o, n in overlaps]
        best = int(np.argmax(ious)) if ious else -1
        pieces = sum(1 for o, n in overlaps
                     if o.get(i, 0) >= PIECE_OF * n and o.get(i, 0) >= PIECE_COVERS * sizes[i])
        merged = []
        if best >= 0 and overlaps[best][0].get(i, 0) >= MERGES * sizes[i]:
            merged = [j for j, c in overlaps[best][0].items()
                      if j != i and c >= MERGES * sizes[j]]  # fmt: skip
        out.append({
            "id": i,
            "iou": float(ious[best]) if ious else 0.0,
            "whole": bool(ious) and ious[best] >= WHOLE_IOU,
            "over_split": pieces >= 2,
            "under_split": bool(merged),
        })  # fmt: skip
    return out


def summarise(objects: list[dict], perceived: int) -> dict:
    """Counts and fractions over `objects` (`match_instances` rows with a `kind`)."""
    n = len(objects)
    by_kind: dict[str, list[dict]] = defaultdict(list)
    for o in objects:
        by_kind[o["kind"]].append(o)
    return {
        "objects_true": n,
        "objects_found": perceived,
        "found_whole": sum(o["whole"] for o in objects),
        "found_whole_fraction": sum(o["whole"] for o in objects) / n if n else float("nan"),
        "over_split": sum(o["over_split"] for o in objects),
        "under_split": sum(o["under_split"] for o in objects),
        "mean_iou": float(np.mean([o["iou"] for o in objects])) if n else float("nan"),
        "by_kind": {
            kind: {"objects": len(rows), "found_whole": sum(r["whole"] for r in rows),
                   "over_split": sum(r["over_split"] for r in rows),
                   "under_split": sum(r["under_split"] for r in rows)}
            for kind, rows in sorted(by_kind.items())
        },  # fmt: skip
    }


def score_sim_scenes(seeds: Iterable[int], config: PerceptionConfig | None = None,
                     bar=None) -> dict:  # fmt: skip
    """The simulated instance set's scores over `seeds` (a progress `bar` updated per scene);
    `config` overrides the perception parameters (its workspace is each scene's)."""
    from dataclasses import replace

    from sim_backend.instance_scenes import make_scene

    rows, perceived, failures = [], 0, []
    for seed in seeds:
        scene = make_scene(seed)
        base = config or PerceptionConfig()
        table = perceive_objects(scene.depth, scene.intrinsics, scene.T_world_camera,
                                 replace(base, workspace=scene.workspace),
                                 colour=scene.colour)  # fmt: skip
        masks = [o.mask_topdown for o in table.objects]
        perceived += len(masks)
        matched = match_instances(footprints(scene, table.objects[0]), masks)
        for row in matched:
            row["kind"] = scene.kinds[row["id"]]
            row["seed"] = seed
            if not row["whole"]:
                failures.append({k: row[k] for k in ("seed", "id", "kind", "iou",
                                                     "over_split", "under_split")})
        rows += matched
        if bar is not None:
            bar.update(1)
    seeds = list(seeds)
    return summarise(rows, perceived) | {"scenes": len(seeds), "seeds": [seeds[0], seeds[-1]],
                                         "not_whole": failures}  # fmt: skip


def footprints(scene, like) -> np.ndarray:
    """(size, size) int32: each simulated object's true top-down footprint (its parts'
    together) on the grid of the perceived object `like`, labelled by instance id."""
    from shapely.ops import unary_union

    from sim_backend.geometry import rasterize_polygon

    size = like.mask_topdown.shape[0]
    grid = np.zeros((size, size), np.int32)
    for instance, parts in scene.parts.items():
        shape = unary_union([part.footprint for part in parts])
        for polygon in getattr(shape, "geoms", [shape]):
            mask = rasterize_polygon(np.asarray(polygon.exterior.coords)[:-1],
                                     like.metres_per_pixel, size, like.centre)  # fmt: skip
            grid[mask > 0] = instance
    return grid


def score_real_single(data: Path, config: PerceptionConfig, use_colour: bool = True) -> dict:
    """The real single-object frames: each must give one object; the chosen (the only, else
    the largest) object's image mask against the source's."""
    from pushbot.eval.real_frames import TABLETOP_K, load_frames

    frames = []
    for frame in load_frames(data):
        table = perceive_objects(frame.depth, TABLETOP_K, frame.T_world_camera, config,
                                 colour=frame.colour if use_colour else None)  # fmt: skip
        chosen = table.objects[0].mask_image > 0  # largest first
        iou = float((chosen & frame.reference).sum() / (chosen | frame.reference).sum())
        frames.append({"frame": frame.index, "objects": len(table.objects), "iou": iou})
    ious = [f["iou"] for f in frames]
    return {
        "frames": frames,
        "found_as_one": sum(f["objects"] == 1 for f in frames),
        "mean_iou": float(np.mean(ious)),
        "min_iou": float(np.min(ious)),
    }



INSTANCE_PROTOCOL = (
    "Grouping's thresholds (the colour split, the handle width, the seeds' depth step) were "
    f"chosen on the simulated scenes of seeds {TUNE_SEEDS.start}-{TUNE_SEEDS.stop - 1}; the "
    f"scenes of seeds {SCORE_SEEDS.start}-{SCORE_SEEDS.stop - 1} chose nothing, but were "
    "scored three times as the design went on (92.7%, 91.1%, then 91.3% found whole), and one "
    "remedy found by looking at their failures was tried and dropped. The real single-object "
    "frames (tabletop_depth) were looked at while designing the cues (they were the mask "
    "parameters' tuning set before): they are not held out."
)


def evaluate_instances(data: Path, scenes: bool = True, show_progress: bool = True) -> dict:
    """Instance scores: the simulated set's tuning and scored parts (without `scenes`: none)
    and the real single-object frames."""
    from pushbot.eval.real_frames import TABLETOP_WORKSPACE
    from pushbot_base.progress import progress_bar

    result: dict = {"protocol": INSTANCE_PROTOCOL, "whole_iou": WHOLE_IOU,
                    "targets": INSTANCE_TARGETS}  # fmt: skip
    if scenes:
        bar = progress_bar(total=len(TUNE_SEEDS) + len(SCORE_SEEDS), desc="simulated scenes",
                           enabled=show_progress)  # fmt: skip
        result["sim_tuned_on"] = score_sim_scenes(TUNE_SEEDS, bar=bar)
        result["sim_held_out"] = score_sim_scenes(SCORE_SEEDS, bar=bar)
        bar.close()
    result["real_single"] = score_real_single(data / "tabletop_depth",
                                              PerceptionConfig(TABLETOP_WORKSPACE))  # fmt: skip
    return result


def instance_figure(path: Path, failures: list[dict], count: int = 8) -> None:
    """The first `count` scenes of `failures` (`not_whole` rows), cropped to their objects:
    the colour image dimmed, each true object's outline white, each object found in its own
    colour, with the scene's seed and the kinds not found whole."""
    import cv2

    from pushbot_base.files import atomic_write_bytes
    from sim_backend.instance_scenes import make_scene

    palette = [(255, 0, 255), (0, 200, 255), (255, 200, 0), (0, 255, 0), (255, 80, 0),
               (120, 120, 255)]  # fmt: skip
    seeds = list(dict.fromkeys(f["seed"] for f in failures))[:count]
    tiles = []
    for seed in seeds:
        scene = make_scene(seed)
        table = perceive_objects(scene.depth, scene.intrinsics, scene.T_world_camera,
                                 PerceptionConfig(workspace=scene.workspace),
                                 colour=scene.colour)  # fmt: skip
        tile = (scene.colour * 0.5).astype(np.uint8)
        for instance in scene.kinds:
            mask = (scene.labels == instance).astype(np.uint8)
            contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
            cv2.drawContours(tile, contours, -1, (255, 255, 255), 3)
        for k, found in enumerate(table.objects):
            mask = (found.mask_image > 0).astype(np.uint8)
            contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
            cv2.drawContours(tile, contours, -1, palette[k % len(palette)], 1)
        rows, cols = np.nonzero(scene.labels)
        r0, c0 = max(int(rows.min()) - 20, 0), max(int(cols.min()) - 20, 0)
        crop = np.ascontiguousarray(tile[r0:r0 + 300, c0:c0 + 400])
        tile = np.zeros((300, 400, 3), np.uint8)
        tile[:crop.shape[0], :crop.shape[1]] = crop
        kinds = ", ".join(sorted({f["kind"] for f in failures if f["seed"] == seed}))
        cv2.putText(tile, f"seed {seed}: {kinds}", (6, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.6,
                    (255, 255, 255), 1, cv2.LINE_AA)  # fmt: skip
        tiles.append(cv2.resize(tile, (300, 225), interpolation=cv2.INTER_AREA))
    if not tiles:
        return
    while len(tiles) % 4:
        tiles.append(np.zeros_like(tiles[0]))
    sheet = np.vstack([np.hstack(tiles[i:i + 4]) for i in range(0, len(tiles), 4)])
    ok, png = cv2.imencode(".png", cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR),
                           [cv2.IMWRITE_PNG_COMPRESSION, 9])  # fmt: skip
    if ok:
        atomic_write_bytes(path, png.tobytes())

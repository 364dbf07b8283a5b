"""`pushbot evaluate perception`: calibration and mask accuracy on the real recordings.

- intrinsics from the 25 real chessboard images against OpenCV's reference calibration of them
  (the values in their SOURCE.md);
- image-space masks of the real overhead RGB-D frames against the source's masks (IoU): tuned
  on one set, scored on another, and leave-one-out over both.
"""

from __future__ import annotations

import glob
import itertools
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from calibration.board import Board
from calibration.intrinsics import calibrate_intrinsics
from calibration.perception import PerceptionConfig, perceive_objects
from pushbot.eval.real_frames import (  # noqa: F401 (the names the callers use)
    DEFAULT_DATA,
    TABLETOP_K,
    TABLETOP_WORKSPACE,
    RealFrame,
    load_frames,
)
from sim_backend.errors import DatasetError

#: tests/data/real/chessboard_9x6/SOURCE.md: OpenCV 5.1 on all 25 images.
CHESSBOARD_REFERENCE = {"fx": 519.40, "fy": 519.64, "cx": 315.68, "cy": 249.73, "rms_px": 0.149}
#: The table without the two robot arms in view (table frame, m).


def evaluate_intrinsics(directory: Path) -> dict:
    paths = sorted(Path(p) for p in glob.glob(str(directory / "*.jpg")))
    if not paths:
        raise DatasetError(f"{directory}: no chessboard images")
    result = calibrate_intrinsics(paths, Board.parse("chessboard:9x6:0.025"))
    k = result.intrinsics
    errors = {
        name: abs(getattr(k, name) - ref) / ref * 100
        for name, ref in CHESSBOARD_REFERENCE.items()
        if name != "rms_px"
    }
    return {
        "images": len(paths),
        "used": len(result.per_image_px),
        "rms_px": result.rms_px,
        "fx": k.fx,
        "fy": k.fy,
        "cx": k.cx,
        "cy": k.cy,
        "reference": CHESSBOARD_REFERENCE,
        "error_percent": errors,
        "max_error_percent": max(errors.values()),
    }


#: The protocol: every parameter was tuned on TUNE_SET; SCORE_SET was never tuned on.
TUNE_SET, SCORE_SET = "tabletop_depth", "clutter_primesense"
#: Leave-one-out: for each frame, the colour parameters best on the other 9 frames score it.
LOO_GRID = {"colour_sigma": (8.0, 12.0, 16.0, 24.0), "colour_grow_px": (1, 2, 4)}
MASK_TARGETS = {"mean_iou": 0.88, "min_iou": 0.75}


def frame_iou(frame: RealFrame, config: PerceptionConfig, use_colour: bool = True) -> dict:
    """Every object perceived in `frame`, their union's IoU against the source's mask."""
    colour = frame.colour if use_colour else None
    table = perceive_objects(frame.depth, TABLETOP_K, frame.T_world_camera, config,
                             colour=colour)  # fmt: skip
    ours, theirs = table.union_image() > 0, frame.reference
    return {
        "set": frame.set_name,
        "frame": frame.index,
        "iou": float((ours & theirs).sum() / (ours | theirs).sum()),
        "objects": len(table.objects),
        "pose": table.objects[0].summary()["pose"],
    }


def _scored(frames: list[dict]) -> dict:
    ious = [f["iou"] for f in frames]
    return {"frames": frames, "mean_iou": float(np.mean(ious)), "min_iou": float(np.min(ious))}


def evaluate_masks(data: Path = DEFAULT_DATA, show_progress: bool = True) -> dict:
    """Image-mask IoU on the tuning frames and on the held-out frames, with colour and depth
    only; and leave-one-out over all frames for the colour parameters."""
    from pushbot_base.progress import progress_bar

    config = PerceptionConfig(TABLETOP_WORKSPACE)
    sets = {name: load_frames(data / name) for name in (TUNE_SET, SCORE_SET)}
    everything = sets[TUNE_SET] + sets[SCORE_SET]
    combinations = itertools.product(*LOO_GRID.values())
    grid = [dict(zip(LOO_GRID, values, strict=True)) for values in combinations]
    bar = progress_bar(total=len(everything) * (2 + len(grid)), desc="perception frames",
                       enabled=show_progress)  # fmt: skip
    result: dict = {"protocol": PROTOCOL, "workspace_m": list(TABLETOP_WORKSPACE)}
    for mode, use_colour in (("colour_and_depth", True), ("depth_only", False)):
        scored = {}
        for name, frames in sets.items():
            scored[name] = _scored([frame_iou(f, config, use_colour) for f in frames])
            bar.update(len(frames))
        result[mode] = {"tuned_on": scored[TUNE_SET], "held_out": scored[SCORE_SET]}
    table = np.zeros((len(grid), len(everything)))
    for g, params in enumerate(grid):
        for f, frame in enumerate(everything):
            table[g, f] = frame_iou(frame, replace(config, **params))["iou"]
            bar.update(1)
    bar.close()
    loo = []
    for f, frame in enumerate(everything):
        others = np.delete(table, f, axis=1).mean(axis=1)
        best = int(np.argmax(others))
        loo.append({"set": frame.set_name, "frame": frame.index, "iou": float(table[best, f]),
                    "chosen": grid[best]})  # fmt: skip
    result["leave_one_out"] = _scored(loo) | {"grid": {k: list(v) for k, v in LOO_GRID.items()}}
    result["targets"] = {"held_out": MASK_TARGETS}
    return result


PROTOCOL = (
    f"Every perception parameter was chosen on {TUNE_SET} (5 frames, one object each). "
    f"{SCORE_SET} (5 frames of 2-6 objects, the same camera and table) was never tuned on: it "
    "is scored by the union of the objects found against the source's mask. Leave-one-out: for "
    "each of the 10 frames, the colour parameters of the grid that score best on the other 9 "
    "score it."
)


def evaluate_perception(data: Path = DEFAULT_DATA, scenes: bool = True) -> dict:
    """Intrinsics, masks, and instances (with the simulated instance set unless not
    `scenes`)."""
    from pushbot.eval.instances import evaluate_instances

    if not data.is_dir():
        raise DatasetError(f"{data}: no such directory of real recordings")
    return {
        "intrinsics": evaluate_intrinsics(data / "chessboard_9x6"),
        "masks": evaluate_masks(data),
        "instances": evaluate_instances(data, scenes),
        "targets": {"intrinsics_error_percent": 0.5, "rms_px": 0.3, **MASK_TARGETS},
    }


def mask_figure(data: Path, path: Path) -> None:
    """Every real frame's crop around its objects, coloured by agreement with the source's
    mask: white both, magenta ours only, green theirs only; each object's outline in its own
    colour. Tuned frames on the top row, held-out frames below."""
    from pushbot_base.files import atomic_write_bytes

    config = PerceptionConfig(TABLETOP_WORKSPACE)
    rows = []
    palette = np.array([[255, 200, 0], [0, 160, 255], [255, 90, 0], [150, 80, 255],
                        [0, 220, 160], [255, 0, 120]], np.uint8)  # fmt: skip
    for name in (TUNE_SET, SCORE_SET):
        tiles = []
        for frame in load_frames(data / name):
            table = perceive_objects(frame.depth, TABLETOP_K, frame.T_world_camera, config,
                                     colour=frame.colour)  # fmt: skip
            ours, theirs = table.union_image() > 0, frame.reference
            tile = (frame.colour * 0.35).astype(np.uint8)
            tile[ours & theirs] = (255, 255, 255)
            tile[ours & ~theirs] = (255, 0, 255)
            tile[~ours & theirs] = (0, 255, 0)
            for k, found in enumerate(table.objects):
                mask = (found.mask_image > 0).astype(np.uint8)
                contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
                cv2.drawContours(tile, contours, -1, palette[k % len(palette)].tolist(), 1)
            iou = (ours & theirs).sum() / (ours | theirs).sum()
            tile = np.ascontiguousarray(tile[90:390, 150:510])
            cv2.putText(tile, f"{name} {frame.index}: IoU {iou:.3f}, {len(table.objects)} obj",
                        (6, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
            tiles.append(tile)
        rows.append(np.hstack(tiles))
    ok, png = cv2.imencode(".png", cv2.cvtColor(np.vstack(rows), cv2.COLOR_RGB2BGR))
    if not ok:
        raise DatasetError(f"{path}: the figure could not be encoded")
    atomic_write_bytes(path, png.tobytes())

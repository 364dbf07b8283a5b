"""`pushbot evaluate perception`: calibration and mask accuracy on the real recordings.

- intrinsics from the 25 real chessboard images against OpenCV's reference calibration of them
  (the values in their SOURCE.md);
- image-space masks of the 5 real overhead depth frames against the source's masks (IoU).
"""

from __future__ import annotations

import glob
from pathlib import Path

import cv2
import numpy as np

from calibration.board import Board
from calibration.files import load_pose
from calibration.intrinsics import calibrate_intrinsics
from calibration.perception import PerceptionConfig, perceive
from hardware.types import Intrinsics
from sim_backend.errors import DatasetError

DEFAULT_DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "real"
#: tests/data/real/chessboard_9x6/SOURCE.md: OpenCV 5.1 on all 25 images.
CHESSBOARD_REFERENCE = {"fx": 519.40, "fy": 519.64, "cx": 315.68, "cy": 249.73, "rms_px": 0.149}
#: The table without the two robot arms in view (table frame, m).
TABLETOP_WORKSPACE = (0.24, 0.62, -0.3, 0.3)
TABLETOP_K = Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)  # primesense.intr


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


def evaluate_masks(directory: Path) -> dict:
    T = load_pose(directory / "primesense.tf")
    config = PerceptionConfig(TABLETOP_WORKSPACE)
    frames = []
    for depth_path in sorted(directory.glob("depth_*.npy")):
        index = depth_path.stem.split("_")[1]
        reference = cv2.imread(str(directory / f"segmask_{index}.png"), cv2.IMREAD_GRAYSCALE)
        if reference is None:
            raise DatasetError(f"{directory}: segmask_{index}.png is missing")
        result = perceive(np.load(depth_path), TABLETOP_K, T, config)
        ours, theirs = result.mask_image > 0, reference > 0
        iou = float((ours & theirs).sum() / (ours | theirs).sum())
        frames.append({"frame": int(index), "iou": iou, "pose": result.summary()["pose"]})
    if not frames:
        raise DatasetError(f"{directory}: no depth_*.npy frames")
    ious = [f["iou"] for f in frames]
    return {"frames": frames, "mean_iou": float(np.mean(ious)), "min_iou": float(np.min(ious))}


def evaluate_perception(data: Path = DEFAULT_DATA) -> dict:
    if not data.is_dir():
        raise DatasetError(f"{data}: no such directory of real recordings")
    return {
        "intrinsics": evaluate_intrinsics(data / "chessboard_9x6"),
        "masks": evaluate_masks(data / "tabletop_depth"),
        "targets": {
            "intrinsics_error_percent": 0.5,
            "rms_px": 0.3,
            "mean_iou": 0.85,
            "min_iou": 0.7,
        },
    }

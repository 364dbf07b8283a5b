"""The real overhead RGB-D recordings (`tests/data/real`): their frames with the source's masks,
the camera's intrinsics and the workspace used on them."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from calibration.files import load_pose
from hardware.types import Intrinsics
from sim_backend.errors import DatasetError

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "tests" / "data" / "real"
#: The table without the two robot arms in view (table frame, m).
TABLETOP_WORKSPACE = (0.24, 0.62, -0.3, 0.3)
TABLETOP_K = Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)  # primesense.intr


@dataclass(frozen=True)
class RealFrame:
    """One real frame with the source's mask (of every object together)."""

    set_name: str
    index: int
    depth: np.ndarray
    colour: np.ndarray
    reference: np.ndarray
    T_world_camera: np.ndarray


def load_frames(directory: Path) -> list[RealFrame]:
    """The frames `depth_N.npy`, `color_N.png` and `segmask_N.png` of one real set."""
    T = load_pose(directory / "primesense.tf")
    frames = []
    for depth_path in sorted(directory.glob("depth_*.npy")):
        index = depth_path.stem.split("_")[1]
        reference = cv2.imread(str(directory / f"segmask_{index}.png"), cv2.IMREAD_GRAYSCALE)
        colour = cv2.imread(str(directory / f"color_{index}.png"), cv2.IMREAD_COLOR)
        if reference is None or colour is None:
            raise DatasetError(f"{directory}: segmask_{index}.png or color_{index}.png is missing")
        colour = cv2.cvtColor(colour, cv2.COLOR_BGR2RGB)
        frames.append(RealFrame(directory.name, int(index), np.load(depth_path), colour,
                                reference > 0, T))  # fmt: skip
    if not frames:
        raise DatasetError(f"{directory}: no depth_*.npy frames")
    return frames

"""Camera intrinsics from images of a board (OpenCV's calibrateCamera, 5-parameter distortion)."""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from calibration.board import Board
from calibration.files import IntrinsicsCalibration, now
from hardware.errors import InvalidInputError
from hardware.types import Intrinsics
from pushbot_base.progress import progress_bar

MIN_IMAGES = 3


@dataclass(frozen=True)
class IntrinsicsResult:
    """A calibration with its residuals and the images it used and rejected."""

    intrinsics: Intrinsics
    rms_px: float
    per_image_px: dict[str, float]
    rejected: dict[str, str]

    def report(self) -> dict:
        k = self.intrinsics
        return {
            "rms_px": self.rms_px,
            "fx": k.fx,
            "fy": k.fy,
            "cx": k.cx,
            "cy": k.cy,
            "distortion": list(k.distortion),
            "image_size": [k.width, k.height],
            "used_images": list(self.per_image_px),
            "per_image_px": self.per_image_px,
            "rejected": self.rejected,
        }

    def calibration(self, board: Board) -> IntrinsicsCalibration:
        return IntrinsicsCalibration(
            self.intrinsics,
            method=f"opencv calibrateCamera, {board.name}, {len(self.per_image_px)} images",
            residuals={"rms_px": self.rms_px, "per_image_px": self.per_image_px},
            created=now(),
        )


def calibrate_intrinsics(
    paths: Sequence[Path], board: Board, progress: bool = False
) -> IntrinsicsResult:
    """Detect the board in every image, calibrate on those where it was found."""
    if not paths:
        raise InvalidInputError("no images to calibrate from")
    detections: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    rejected: dict[str, str] = {}
    images = {}
    for path in paths:
        gray = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE) if Path(path).is_file() else None
        if gray is None:
            rejected[Path(path).name] = "not a readable image"
        else:
            images[Path(path).name] = gray
    if not images:
        raise InvalidInputError(f"none of the {len(paths)} files is a readable image")
    sizes = Counter((g.shape[1], g.shape[0]) for g in images.values())
    size = sizes.most_common(1)[0][0]  # the camera's: the most common size
    for name, gray in progress_bar(list(images.items()), progress, desc="detecting the board",
                                   unit="image"):  # fmt: skip
        shape = (gray.shape[1], gray.shape[0])
        if shape != size:
            rejected[name] = f"size {shape[0]}x{shape[1]} differs from {size[0]}x{size[1]}"
            continue
        found = board.detect(gray)
        if isinstance(found, str):
            rejected[name] = found
            continue
        same = next(
            (n for n, (_, img) in detections.items() if _same_view(img, found.image_points)), None
        )
        if same is not None:
            rejected[name] = f"the same view as {same}"
            continue
        detections[name] = (found.object_points, found.image_points)
    if len(detections) < MIN_IMAGES:
        reasons = "; ".join(f"{k}: {v}" for k, v in list(rejected.items())[:3])
        raise InvalidInputError(
            f"the board was found in {len(detections)} of {len(paths)} images, need {MIN_IMAGES}"
            + (f" ({reasons})" if reasons else "")
        )
    names = list(detections)
    object_points = [detections[n][0] for n in names]
    image_points = [detections[n][1] for n in names]
    rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(object_points, image_points, size, None, None)
    per_image = {}
    for name, obj, img, r, t in zip(names, object_points, image_points, rvecs, tvecs, strict=True):
        projected, _ = cv2.projectPoints(obj, r, t, K, dist)
        per_image[name] = float(np.sqrt(np.mean(np.sum((projected.reshape(-1, 2) - img) ** 2, 1))))
    intrinsics = Intrinsics.from_matrix(K, size, "brown_conrady", dist.ravel()[:5])
    return IntrinsicsResult(intrinsics, float(rms), per_image, rejected)


def _same_view(a: np.ndarray, b: np.ndarray) -> bool:
    """Two detections whose corners are within a pixel on average: one view taken twice."""
    return a.shape == b.shape and float(np.linalg.norm(a - b, axis=1).mean()) < 1.0



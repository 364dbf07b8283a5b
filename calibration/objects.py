"""One object as a frame shows it (`Perception`): its top-down and image masks, its pose and
size on the table, and whether it is wholly in view."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from calibration.grid import touches_edge
from hardware.errors import InvalidInputError
from pushbot_base.topdown import pixel_to_world


@dataclass(eq=False)
class Perception:
    """What one frame shows: the object's masks and pose, and the table they are measured on."""

    mask_topdown: np.ndarray  # (size, size) uint8 0/1, row 0 = +y edge, centred on `centre`
    mask_image: np.ndarray  # (H, W) uint8 0/255, the object's pixels in the camera image
    pose: np.ndarray  # (x, y, θ) of the mask centroid and principal axis, table frame
    area_m2: float
    extent_m: tuple[float, float]  # length, width along / across the principal axis
    height_m: float  # the object's top above the table plane (99th percentile of its points)
    T_world_table: np.ndarray
    centre: tuple[float, float]
    metres_per_pixel: float
    stats: dict[str, float] = field(default_factory=dict)
    workspace: tuple[float, float, float, float] | None = None
    #: Its place among the frame's objects (0 = the largest), and the others (once chosen).
    index: int = 0
    others: list[Perception] = field(default_factory=list, repr=False)
    #: For pieces joined into one object (`TableObjects.join`): each piece's centroid (x, y),
    #: the one picked first first; empty otherwise.
    parts_xy: list[np.ndarray] = field(default_factory=list, repr=False)

    def distance_to(self, xy: tuple[float, float]) -> float:
        """From the table point `xy` to the nearest cell of the top-down mask (0 inside; m)."""
        rows, cols = np.nonzero(self.mask_topdown)
        cells = pixel_to_world(np.stack([rows, cols], 1), self.metres_per_pixel,
                               self.mask_topdown.shape[0], self.centre)  # fmt: skip
        gaps = np.linalg.norm(cells - np.asarray(xy, dtype=float), axis=1)
        return max(0.0, float(gaps.min()) - self.metres_per_pixel / 2)

    def inside_point(self) -> tuple[float, float]:
        """A table point (x, y) on the top-down mask: its cell nearest the centroid (the
        centroid of a U or an L may lie off the object)."""
        rows, cols = np.nonzero(self.mask_topdown)
        cells = pixel_to_world(np.stack([rows, cols], 1), self.metres_per_pixel,
                               self.mask_topdown.shape[0], self.centre)  # fmt: skip
        nearest = int(np.argmin(np.linalg.norm(cells - self.pose[:2], axis=1)))
        return (float(cells[nearest, 0]), float(cells[nearest, 1]))

    def is_whole(self) -> bool:
        """Wholly in the camera's view and the workspace."""
        try:
            self.check_whole()
        except InvalidInputError:
            return False
        return True

    def check_whole(self) -> None:
        """Refuse an object cut off by the camera's view or the workspace (a wrong pose)."""
        image = self.mask_image
        border = np.concatenate([image[0], image[-1], image[:, 0], image[:, -1]])
        if border.any():
            raise InvalidInputError(
                "the object is cut off by the edge of the camera's view: move the camera or the "
                "object"
            )
        if self.workspace is not None and touches_edge(self.mask_topdown, self.workspace,
                                                       self.metres_per_pixel, self.centre):
            raise InvalidInputError(
                "the object touches the workspace edge: move it inward or widen the workspace"
            )

    def summary(self) -> dict:
        x, y, th = (float(v) for v in self.pose)
        return {
            "pose": {"x_m": x, "y_m": y, "theta_deg": math.degrees(th)},
            "area_m2": self.area_m2,
            "extent_m": {"length": self.extent_m[0], "width": self.extent_m[1]},
            "height_m": self.height_m,
            "mask": {
                "size": int(self.mask_topdown.shape[0]),
                "metres_per_pixel": self.metres_per_pixel,
                "centre_m": list(self.centre),
                "pixels": int(self.mask_topdown.sum()),
            },
            "image_mask_pixels": int((self.mask_image > 0).sum()),
            "T_world_table": self.T_world_table.tolist(),
            "table_height_m": float(self.T_world_table[2, 3]),
            **self.stats,
        }

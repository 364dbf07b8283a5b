"""The table plane in a depth frame: fitted (RANSAC) on a sample of the workspace's points, and
refused when it cannot be the table under the camera."""

from __future__ import annotations

import math

import numpy as np

from calibration.pointcloud import dense_points, fit_plane, table_frame
from hardware.errors import InvalidInputError
from hardware.types import Intrinsics

#: The table plane is fitted on every 4th pixel in each direction.
PLANE_STRIDE = 4
#: The table may tilt this much from the world's horizontal (the world is the robot's base).
MAX_TABLE_TILT_DEG = 20.0


def fit_table(
    depth: np.ndarray,
    intrinsics: Intrinsics,
    T_world_camera: np.ndarray,
    workspace: tuple[float, float, float, float],
    plane_distance: float,
) -> tuple[np.ndarray, float]:
    """`T_world_table` of the dominant plane under the `workspace` (x0, x1, y0, y1 in the world)
    and the fraction of the sampled points within `plane_distance` of it."""
    x0, x1, y0, y1 = workspace
    sample = dense_points(depth, intrinsics, T_world_camera, PLANE_STRIDE).reshape(-1, 3)
    in_box = (
        (sample[:, 0] >= x0) & (sample[:, 0] <= x1) & (sample[:, 1] >= y0) & (sample[:, 1] <= y1)
    )
    if in_box.sum() < 100:
        raise InvalidInputError(
            f"the workspace {workspace} holds {int(in_box.sum())} sampled depth points: "
            "is the camera pose right?"
        )
    normal, offset, inlier_fraction = fit_plane(sample[in_box], plane_distance)
    check_table(normal, offset, T_world_camera)
    return table_frame(normal, offset), inlier_fraction


def check_table(normal: np.ndarray, offset: float, T_world_camera: np.ndarray) -> None:
    """Refuse a plane that cannot be the table under this camera (a wrong or inverted pose)."""
    tilt = math.degrees(math.acos(min(1.0, abs(float(normal[2])))))
    if tilt > MAX_TABLE_TILT_DEG:
        raise InvalidInputError(
            f"the dominant plane is tilted {tilt:.0f}° from the world's horizontal: is the camera "
            "pose T_world_camera (not its inverse), with the world's z up?"
        )
    if float(normal @ T_world_camera[:3, 3]) + offset <= 0:
        raise InvalidInputError(
            "the camera is below the table plane: is the camera pose T_world_camera, not its "
            "inverse?"
        )

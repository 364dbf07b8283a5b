"""The planar pose of a top-down mask: its centroid, its principal axis and its extent along and
across it."""

from __future__ import annotations

import math

import numpy as np

from pushbot_base.topdown import pixel_to_world


def mask_pose(
    mask: np.ndarray, metres_per_pixel: float, centre: tuple[float, float]
) -> tuple[np.ndarray, tuple[float, float]]:
    """Centroid and principal-axis angle θ in [-90°, 90°) of a top-down mask, and its extent."""
    rows, cols = np.nonzero(mask)
    return cells_pose(rows, cols, mask.shape[0], metres_per_pixel, centre)


def cells_pose(
    rows: np.ndarray, cols: np.ndarray, size: int, metres_per_pixel: float,
    centre: tuple[float, float],
) -> tuple[np.ndarray, tuple[float, float]]:
    """`mask_pose` of the cells (`rows`, `cols`) of a `size`-cell mask."""
    x, y = pixel_to_world(np.stack([rows, cols], 1), metres_per_pixel, size, centre).T
    mean = np.array([x.mean(), y.mean()])
    dx, dy = x - mean[0], y - mean[1]
    if len(x) > 1:
        cov = np.array([[dx @ dx, dx @ dy], [dx @ dy, dy @ dy]]) / (len(x) - 1)
    else:
        cov = np.eye(2)
    values, vectors = np.linalg.eigh(cov)
    axis = vectors[:, int(np.argmax(values))]
    theta = math.atan2(axis[1], axis[0])
    theta = (theta + math.pi / 2) % math.pi - math.pi / 2
    c, s = math.cos(theta), math.sin(theta)
    along, across = dx * c + dy * s, dy * c - dx * s
    extent = (
        float(np.ptp(along) + metres_per_pixel),
        float(np.ptp(across) + metres_per_pixel),
    )
    return np.array([mean[0], mean[1], theta]), extent

"""Depth to points, and the table plane: the geometric half of perception.

Back-projection is numpy over a cached ray map (undistorted once per intrinsics); the table plane
is open3d's RANSAC (`segment_plane`) on a subsample, refined by least squares on its inliers.
"""

from __future__ import annotations

import math
from functools import lru_cache

import cv2
import numpy as np
import open3d as o3d

from hardware.errors import InvalidInputError
from hardware.types import Intrinsics


@lru_cache(maxsize=8)
def ray_map(intrinsics: Intrinsics) -> np.ndarray:
    """(H, W, 2) normalised image coordinates (x/z, y/z) of every pixel, lens distortion removed."""
    k = intrinsics
    cols, rows = np.meshgrid(
        np.arange(k.width, dtype=np.float64), np.arange(k.height, dtype=np.float64)
    )
    if k.distortion_model == "none" or not any(k.distortion):
        rays = np.stack([(cols - k.cx) / k.fx, (rows - k.cy) / k.fy], axis=-1)
    elif k.distortion_model != "brown_conrady":
        raise InvalidInputError(
            f"distortion model {k.distortion_model!r} with non-zero coefficients is not supported;"
            " calibrate the intrinsics (OpenCV's brown_conrady)"
        )
    else:
        pixels = np.stack([cols, rows], axis=-1).reshape(-1, 1, 2)
        rays = cv2.undistortPoints(pixels, k.matrix(), np.array(k.distortion)).reshape(
            k.height, k.width, 2
        )
    rays = rays.astype(np.float32)
    rays.setflags(write=False)
    return rays


def depth_image(depth: object) -> np.ndarray:
    """A float (H, W) array from (H, W) or (H, W, 1), or a clear refusal."""
    if not isinstance(depth, np.ndarray):
        raise InvalidInputError(f"depth must be a numpy array, got {type(depth).__name__}")
    if depth.ndim == 3 and depth.shape[2] == 1:
        depth = depth[:, :, 0]
    if depth.ndim != 2:
        raise InvalidInputError(f"depth must be (H, W) or (H, W, 1), got shape {depth.shape}")
    if not np.issubdtype(depth.dtype, np.floating):
        raise InvalidInputError(f"depth must be float metres, got {depth.dtype}")
    return depth


def check_depth(depth: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """A depth image as (H, W) float32 metres, or a clear refusal."""
    depth = depth_image(depth)
    if depth.shape != (intrinsics.height, intrinsics.width):
        raise InvalidInputError(
            f"depth is {depth.shape[1]}x{depth.shape[0]} but the intrinsics are for "
            f"{intrinsics.width}x{intrinsics.height}"
        )
    depth = depth.astype(np.float32, copy=False)
    sample = depth[::2, ::2]  # every 4th pixel is enough to tell
    valid = np.isfinite(sample) & (sample > 0)
    if valid.mean() < 0.05:
        raise InvalidInputError(
            f"the depth frame is empty: {valid.mean() * 100:.1f}% of its pixels are finite and > 0"
        )
    median = percentile(sample[valid][::4], 50)  # a quarter of the returns is enough
    if median > 20.0:
        raise InvalidInputError(
            f"depth values look like millimetres (median {median:.0f}); give metres"
        )
    return depth


def percentile(values: np.ndarray, q: float) -> float:
    """np.percentile's (linear) `q`-th percentile of a 1-D array, by a partial sort (np.median
    and np.percentile: 2-3x slower on small arrays)."""
    if len(values) == 0:
        raise ValueError("no values to take a percentile of")
    position = q / 100 * (len(values) - 1)
    low = int(math.floor(position))
    high = min(low + 1, len(values) - 1)
    part = np.partition(values, (low, high))
    return float(part[low] + (part[high] - part[low]) * (position - low))


def dense_points(
    depth: np.ndarray, intrinsics: Intrinsics, T_frame_camera: np.ndarray, stride: int = 1
) -> np.ndarray:
    """(H, W, 3) points of every `stride`-th pixel in a frame; NaN where there is no depth."""
    return np.stack(dense_planes(depth, intrinsics, T_frame_camera, stride), axis=-1)


def dense_planes(
    depth: np.ndarray,
    intrinsics: Intrinsics,
    T_frame_camera: np.ndarray,
    stride: int = 1,
    window: tuple[slice, slice] = (slice(None), slice(None)),
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The x, y and z of every `stride`-th pixel's point in a frame (of the rectangle `window`
    of those pixels only, if given), each a float32 array; NaN where there is no depth."""
    rx, ry = (plane[window] for plane in _ray_planes(intrinsics, stride))
    z = depth[::stride, ::stride][window]
    z = np.where(np.isfinite(z) & (z > 0), z, np.float32(np.nan)).astype(np.float32, copy=False)
    R = T_frame_camera[:3, :3].astype(np.float32)
    t = T_frame_camera[:3, 3].astype(np.float32)
    planes = []
    for i in range(3):  # R @ (x/z, y/z, 1) * z + t, plane by plane (4x a batched matmul)
        axis = rx * R[i, 0]
        axis += ry * R[i, 1]
        axis += R[i, 2]
        axis *= z
        axis += t[i]
        planes.append(axis)
    return planes[0], planes[1], planes[2]


@lru_cache(maxsize=8)
def _ray_planes(intrinsics: Intrinsics, stride: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """x/z and y/z of every `stride`-th pixel, each a contiguous array."""
    rays = ray_map(intrinsics)[::stride, ::stride]
    planes = (np.ascontiguousarray(rays[..., 0]), np.ascontiguousarray(rays[..., 1]))
    for plane in planes:
        plane.setflags(write=False)
    return planes


def fit_plane(
    points: np.ndarray,
    distance: float = 0.004,
    samples: int = 3000,
    seed: int = 0,
    ransac_samples: int = 1000,
) -> tuple[np.ndarray, float, float]:
    """The dominant plane n.p + d = 0 (n pointing to +z) and its inlier fraction.

    open3d's RANSAC on `ransac_samples` of at most `samples` points, then a least-squares fit
    to all the inliers among the `samples` (RANSAC's time grows with its points, the fit's
    accuracy with the refit's).
    """
    if len(points) < 100:
        raise InvalidInputError(f"only {len(points)} points to fit the table plane on")
    rng = np.random.default_rng(seed)
    subset = points[rng.choice(len(points), min(samples, len(points)), replace=False)]
    subset = subset.astype(np.float64)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(subset[:ransac_samples]))
    o3d.utility.random.seed(seed)
    (a, b, c, d), _ = cloud.segment_plane(distance, 3, 200)
    inliers = np.abs(subset @ np.array([a, b, c]) + d) < distance
    inlier_points = subset[inliers]
    centre = inlier_points.mean(axis=0)
    centred = inlier_points - centre
    normal = np.linalg.eigh(centred.T @ centred)[1][:, 0]  # the least-variance direction
    if normal[2] < 0:
        normal = -normal
    return normal, float(-normal @ centre), float(inliers.mean())


def table_frame(normal: np.ndarray, offset: float) -> np.ndarray:
    """T_world_table: z along the plane's normal, origin where the world z axis meets the plane,
    x along world x projected on the plane, so that table (x, y) are close to world (x, y)."""
    z = normal / np.linalg.norm(normal)
    x = np.array([1.0, 0.0, 0.0]) - z[0] * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    origin = np.array([0.0, 0.0, -offset / z[2]])
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, origin
    return T

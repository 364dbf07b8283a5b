"""The top-down mask grid shared by the simulator and perception: table (x, y) <-> (row, col).

Row 0 is the +y edge of the image and column 0 the -x edge; pixel centres sit at integer values.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

#: The simulator's masks: 224 x 224 pixels of 3 mm (a 0.672 m square).
MASK_SIZE = 224
METRES_PER_PIXEL = 0.003


def world_to_pixel(
    points: ArrayLike,
    metres_per_pixel: float,
    size: int = 224,
    center: Sequence[float] = (0.0, 0.0),
) -> np.ndarray:
    """World ``(x, y)`` to continuous ``(row, col)``; pixel centres sit at integer values.

    Row 0 is the +y edge of the image and column 0 the -x edge. ``np.rint`` of the result is the
    index of the pixel containing the point.
    """
    p = np.asarray(points, dtype=np.float64)
    cx, cy = float(center[0]), float(center[1])
    col = (p[..., 0] - cx) / metres_per_pixel + size / 2.0 - 0.5
    row = -(p[..., 1] - cy) / metres_per_pixel + size / 2.0 - 0.5
    return np.stack([row, col], axis=-1)


def pixel_to_world(
    pixels: ArrayLike,
    metres_per_pixel: float,
    size: int = 224,
    center: Sequence[float] = (0.0, 0.0),
) -> np.ndarray:
    """``(row, col)`` (integer = pixel centre) to world ``(x, y)``; inverse of world_to_pixel."""
    rc = np.asarray(pixels, dtype=np.float64)
    cx, cy = float(center[0]), float(center[1])
    x = cx + (rc[..., 1] + 0.5 - size / 2.0) * metres_per_pixel
    y = cy - (rc[..., 0] + 0.5 - size / 2.0) * metres_per_pixel
    return np.stack([x, y], axis=-1)

"""The object's outline from its top-down mask: a polygon in the table frame (for planning), and a
simplified one in the object frame (a polygon file the simulator takes: the object's twin)."""

from __future__ import annotations

import math

import cv2
import numpy as np
from shapely.geometry import Polygon

from hardware.errors import InvalidInputError
from pushbot_base.topdown import pixel_to_world

#: The twin's outline follows the mask's within this (m): the mask's own resolution is 1.34 mm.
TWIN_TOLERANCE_M = 0.001


def mask_contour(
    mask: np.ndarray, metres_per_pixel: float, centre: tuple[float, float]
) -> np.ndarray:
    """The mask's outline as a counter-clockwise polygon in the table frame (m)."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        raise InvalidInputError("the object mask is empty")
    outline = max(contours, key=cv2.contourArea)
    outline = cv2.approxPolyDP(outline, 1.0, True).reshape(-1, 2)  # (col, row), 1 px tolerance
    if len(outline) < 3:
        raise InvalidInputError("the object mask is too small for an outline")
    polygon = pixel_to_world(
        outline[:, ::-1].astype(float), metres_per_pixel, mask.shape[0], centre
    )
    # the outline runs through the boundary pixels' centres: the object's edge is half a pixel
    # further out (otherwise pushes would start up to ~2 mm inside it)
    grown = Polygon(polygon).buffer(metres_per_pixel / 2, join_style="mitre", mitre_limit=2.0)
    if isinstance(grown, Polygon) and not grown.is_empty:
        polygon = np.asarray(grown.exterior.coords)[:-1]
    return _ccw(polygon)


def object_outline(
    mask: np.ndarray,
    metres_per_pixel: float,
    centre: tuple[float, float],
    pose: np.ndarray,
    tolerance: float = TWIN_TOLERANCE_M,
) -> np.ndarray:
    """The outline in the object frame of `pose` (x, y, θ: origin at the mask's centroid, x
    along its principal axis), simplified within `tolerance`; simple and counter-clockwise.
    Holes are filled and only the largest part is kept (the simulator extrudes one polygon)."""
    table = mask_contour(mask, metres_per_pixel, centre)
    c, s = math.cos(float(pose[2])), math.sin(float(pose[2]))
    local = (table - np.asarray(pose[:2], dtype=float)) @ np.array([[c, -s], [s, c]])
    simple = Polygon(local).simplify(tolerance, preserve_topology=True)
    if not isinstance(simple, Polygon) or simple.is_empty or not simple.is_valid:
        raise InvalidInputError("the object's outline could not be simplified to one polygon")
    return _ccw(np.asarray(simple.exterior.coords)[:-1])


def _ccw(polygon: np.ndarray) -> np.ndarray:
    x, y = polygon[:, 0], polygon[:, 1]
    if np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) < 0:  # clockwise: reverse
        return polygon[::-1].copy()
    return polygon

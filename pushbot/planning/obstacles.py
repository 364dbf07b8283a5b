"""Which pushes would hit another object on the table: the pusher tip's path and the pushed
object's sweep against the other objects' outlines (table frame, shapely)."""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from shapely import prepared
from shapely.geometry import LineString, MultiPoint, Polygon
from shapely.ops import unary_union

from pushbot_base.topdown import pixel_to_world


def outline(found: Any) -> Any:
    """A perceived object's footprint in the table frame: every part of its top-down mask (a
    handle apart from the body too), each cell whole."""
    mask = found.mask_topdown.astype(np.uint8)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    parts = []
    for contour in contours:
        rows_cols = contour.reshape(-1, 2)[:, ::-1].astype(float)
        xy = pixel_to_world(rows_cols, found.metres_per_pixel, mask.shape[0], found.centre)
        # the contour runs through the boundary cells' centres: grown to cover their corners
        parts.append((Polygon(xy) if len(xy) >= 3 else MultiPoint(xy)).buffer(
            found.metres_per_pixel / 2 * 1.5))
    return unary_union(parts)


def blocked_pushes(
    pushed: Any,
    others: list[Any],
    starts: np.ndarray,
    ends: np.ndarray,
    standoff: float,
    tip_radius: float,
    margin: float,
) -> np.ndarray:
    """(N,) bool: for each push (pusher start and end, table frame), whether the tip's path
    from `standoff` before its start, `tip_radius` wide, or the pushed object's convex hull
    carried the push's length along it, comes within `margin` of another object. The object's
    turn during the push is not modelled: the margin covers a little of it."""
    obstacles = prepared.prep(unary_union([outline(o) for o in others]).buffer(margin))
    hull = np.asarray(outline(pushed).convex_hull.exterior.coords)  # every part of it
    out = np.zeros(len(starts), bool)
    for i, (start, end) in enumerate(zip(np.asarray(starts), np.asarray(ends), strict=True)):
        step = end - start
        length = float(np.linalg.norm(step))
        direction = step / max(length, 1e-12)
        path = LineString([start - standoff * direction, end]).buffer(tip_radius)
        sweep = MultiPoint(np.vstack([hull, hull + step])).convex_hull
        out[i] = obstacles.intersects(path) or obstacles.intersects(sweep)
    return out

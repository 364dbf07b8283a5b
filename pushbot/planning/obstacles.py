"""Which pushes would hit another object on the table: the pusher tip's path and the pushed
object's sweep against the other objects' outlines (table frame, shapely)."""

from __future__ import annotations

from typing import Any

import numpy as np
from shapely import prepared
from shapely.geometry import LineString, MultiPoint, Polygon
from shapely.ops import unary_union

from calibration.outline import mask_contour


def outline(found: Any) -> Polygon:
    """A perceived object's outline in the table frame."""
    return Polygon(mask_contour(found.mask_topdown, found.metres_per_pixel, found.centre))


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
    hull = np.asarray(outline(pushed).convex_hull.exterior.coords)
    out = np.zeros(len(starts), bool)
    for i, (start, end) in enumerate(zip(np.asarray(starts), np.asarray(ends), strict=True)):
        step = end - start
        length = float(np.linalg.norm(step))
        direction = step / max(length, 1e-12)
        path = LineString([start - standoff * direction, end]).buffer(tip_radius)
        sweep = MultiPoint(np.vstack([hull, hull + step])).convex_hull
        out[i] = obstacles.intersects(path) or obstacles.intersects(sweep)
    return out

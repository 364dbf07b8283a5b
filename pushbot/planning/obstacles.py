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

#: How much further from the object than the dataset's pusher path the tip descends (m).
STANDOFF_M = 0.01
#: A push is refused when the pusher tip, or the pushed object carried the push's length along
#: it, would come this close to another object (m).
OBSTACLE_MARGIN_M = 0.01
#: Within the margin already, a push may bring the object this much closer (m; rounding).
CLOSER_M = 0.0005
#: Turns of the hull sampled between -turn and +turn.
TURN_SAMPLES = 7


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
    turns: np.ndarray | None = None,
) -> np.ndarray:
    """(N,) bool: for each push (pusher start and end, table frame), whether the tip's path
    from `standoff` before its start, `tip_radius` wide, or the pushed object's convex hull
    carried the push's length along it (and turned by up to `turns` either way, rad, where
    given), comes within `margin` of another object (perceived objects: see `blocked_paths`)."""
    return blocked_paths(outline(pushed), unary_union([outline(o) for o in others]), starts,
                         ends, standoff, tip_radius, margin, turns)  # fmt: skip


def blocked_paths(
    pushed: Any,
    obstacles: Any,
    starts: np.ndarray,
    ends: np.ndarray,
    standoff: float,
    tip_radius: float,
    margin: float,
    turns: np.ndarray | None = None,
) -> np.ndarray:
    """`blocked_pushes` for footprints given as shapely geometries (table frame): the pushed
    object's and the other objects' (one geometry). Without `turns` the object's turn during
    the push is not modelled (the margin covers a little of it); with them the hull at the
    push's end is turned about its centroid by up to each push's turn both ways (a push off
    the centre of mass swings the far side round). An object already within the margin (a
    push went further than planned) may still be pushed where it comes no closer than it is."""
    now = float(pushed.distance(obstacles))
    hull = np.asarray(pushed.convex_hull.exterior.coords)  # every part of it
    centroid = np.asarray(pushed.centroid.coords[0])
    out = np.zeros(len(starts), bool)
    if now >= margin:
        grown = prepared.prep(obstacles.buffer(margin))

        def near(geometry: Any) -> bool:
            return bool(grown.intersects(geometry))
    else:  # closer than the margin already: refused only where it would come closer still

        def near(geometry: Any) -> bool:
            return bool(geometry.distance(obstacles) < now - CLOSER_M)

    for i, (start, end) in enumerate(zip(np.asarray(starts), np.asarray(ends), strict=True)):
        step = end - start
        length = float(np.linalg.norm(step))
        direction = step / max(length, 1e-12)
        path = LineString([start - standoff * direction, end]).buffer(tip_radius)
        end_hull = hull + step
        if turns is not None and turns[i] > 0:
            angles = np.linspace(-float(turns[i]), float(turns[i]), TURN_SAMPLES)
            c, s = np.cos(angles)[:, None], np.sin(angles)[:, None]
            d = hull - centroid
            end_hull = np.stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]],
                                axis=-1).reshape(-1, 2) + centroid + step  # fmt: skip
        if now >= margin:
            sweep = MultiPoint(np.vstack([hull, end_hull])).convex_hull
        else:  # the hull carried along, less where it is now (which is no closer than itself)
            sweep = MultiPoint(end_hull).convex_hull
        out[i] = (near(path) if now >= margin else path.distance(obstacles) < margin) or near(
            sweep)
    return out

"""Where a simulated object stands: its support spheres, and the region its CoM may lie in.

No pybullet here (the CoM draws of `sim_backend.properties` use it). Measured in
docs/sim-rest-investigation.md: with supports only at equal-area centres, a CoM drawn near the
rim lies outside the supports and the object rests tilted on a tip stop; pybullet keeps only 16
collision shapes (the mesh and 15 spheres), so a layout must stay within 15 supports.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from shapely.geometry import MultiPoint, Point, Polygon

#: pybullet's `createCollisionShapeArray` keeps its first 16 shapes: the mesh and 15 spheres.
MAX_SUPPORTS = 15
#: At most this many supports at the footprint's hull corners (the rest are interior).
MAX_CORNERS = 12
#: Interior supports at equal-area centres (9 on a box are mirror-symmetric; 11 were not).
INTERIOR_SUPPORTS = 9
#: Supports stand this far inside the footprint's edge (their radius: under the footprint).
SUPPORT_INSET = 0.001
#: The CoM is drawn this far inside the footprint's convex hull (never on the rim)...
COM_RIM = 0.003
#: ...and this far inside the supports' hull, so that the object rests on its supports.
COM_MARGIN = 0.002
#: The layouts `SimSettings.support_layout` names.
LAYOUTS = ("hull_corners", "equal_area")


def support_centres(vertices: np.ndarray, count: int, samples: int = 60) -> np.ndarray:
    """`count` points inside the polygon, each the centre of an equal share of its area.

    Lloyd's k-means over a fine grid of interior points, initialised deterministically; a centre
    that falls outside a concave polygon is moved to its cluster's nearest interior sample.
    """
    poly = Polygon(vertices)
    xmin, ymin, xmax, ymax = poly.bounds
    step = max(xmax - xmin, ymax - ymin) / samples
    xs = np.arange(xmin + step / 2, xmax, step)
    ys = np.arange(ymin + step / 2, ymax, step)
    grid = np.array([(x, y) for y in ys for x in xs])
    inside = np.array([poly.contains(Point(q)) for q in grid])
    pts = grid[inside]
    order = np.argsort(np.arctan2(pts[:, 1] - pts[:, 1].mean(), pts[:, 0] - pts[:, 0].mean()))
    centres = pts[order[np.linspace(0, len(pts) - 1, count).astype(int)]].copy()
    centres = 0.5 * centres + 0.5 * pts.mean(axis=0)
    for _ in range(50):
        labels = np.argmin(((pts[:, None, :] - centres[None]) ** 2).sum(-1), axis=1)
        new = np.array(
            [
                pts[labels == k].mean(axis=0) if np.any(labels == k) else centres[k]
                for k in range(count)
            ]
        )
        if np.allclose(new, centres, atol=1e-7):
            break
        centres = new
    for k in range(count):
        if not poly.contains(Point(centres[k])):
            members = pts[labels == k]
            centres[k] = members[np.argmin(((members - centres[k]) ** 2).sum(-1))]
    return centres


def _rim_region(vertices: np.ndarray) -> Polygon:
    """The footprint's convex hull, `COM_RIM` in from its rim."""
    hull = Polygon(vertices).convex_hull
    inner = hull.buffer(-COM_RIM)
    return inner if inner.area > 0 else hull


def _inset_ring(vertices: np.ndarray) -> np.ndarray:
    """Vertices of the footprint shrunk by `SUPPORT_INSET` (mitred: one point per corner)."""
    inner = Polygon(vertices).buffer(-SUPPORT_INSET, join_style="mitre")
    parts = [g for g in getattr(inner, "geoms", [inner]) if not g.is_empty]
    if not parts:  # thinner than two insets: the outline itself
        return np.asarray(vertices, dtype=float)
    return np.concatenate([np.asarray(g.exterior.coords)[:-1] for g in parts])


def _thin(corners: np.ndarray, covers: Polygon) -> np.ndarray:
    """Drop hull corners one at a time, the one whose loss costs the least area: while the rest,
    `COM_MARGIN` in, still cover `covers`, then (losing some of it) down to `MAX_CORNERS`."""
    while len(corners) > 3:
        options = []
        for k in range(len(corners)):
            rest = Polygon(np.delete(corners, k, axis=0))
            if rest.is_valid:
                options.append((rest.buffer(-COM_MARGIN).covers(covers), rest.area, k))
        if not options:
            break
        covering = [o for o in options if o[0]]
        if covering:
            pick = max(covering, key=lambda o: o[1])
        elif len(corners) > MAX_CORNERS:
            pick = max(options, key=lambda o: o[1])
        else:
            break
        corners = np.delete(corners, pick[2], axis=0)
        if not covering and len(corners) <= MAX_CORNERS:
            break
    return corners


@lru_cache(maxsize=256)
def _hull_corners(key: bytes, n: int) -> np.ndarray:
    vertices = np.frombuffer(key, dtype=float).reshape(n, 2)
    ring = _inset_ring(vertices)
    hull = MultiPoint([tuple(q) for q in ring]).convex_hull
    corners = np.asarray(hull.exterior.coords)[:-1]
    if not Polygon(corners).exterior.is_ccw:
        corners = corners[::-1]
    return _thin(corners, _rim_region(vertices))


def hull_corners(vertices: np.ndarray) -> np.ndarray:
    """At most `MAX_CORNERS` corners of the inset footprint's convex hull: as few as still carry
    every CoM `COM_RIM` inside the footprint's hull with `COM_MARGIN` to spare."""
    v = np.ascontiguousarray(vertices, dtype=float)
    return _hull_corners(v.tobytes(), len(v)).copy()


def support_layout(vertices: np.ndarray, layout: str = "hull_corners") -> np.ndarray:
    """The support spheres' (x, y) in the object frame, at most `MAX_SUPPORTS`.

    `hull_corners`: the hull corners of `hull_corners` plus up to 9 equal-area interior centres;
    `equal_area`: 9 equal-area centres only (the layout before dataset version 3).
    """
    if layout == "equal_area":
        return support_centres(vertices, INTERIOR_SUPPORTS)
    if layout != "hull_corners":
        raise ValueError(f"unknown support layout {layout!r}; one of {', '.join(LAYOUTS)}")
    corners = hull_corners(vertices)
    room = min(INTERIOR_SUPPORTS, MAX_SUPPORTS - len(corners))
    if room <= 0:
        return corners
    interior = support_centres(vertices, room)
    far = [q for q in interior if np.min(np.hypot(*(corners - q).T)) >= 0.002]
    return np.vstack([corners, *far]) if far else corners


def carries(supports: np.ndarray, com: tuple[float, float], tolerance: float = 1e-4) -> bool:
    """Whether the supports' hull holds the CoM (within `tolerance` m): the object rests on them."""
    hull = MultiPoint([tuple(q) for q in supports]).convex_hull
    return bool(hull.buffer(tolerance).contains(Point(*com)))


def com_region(vertices: np.ndarray) -> Polygon:
    """Where a CoM may lie for the object to rest flat on its supports: `COM_RIM` inside the
    footprint's convex hull and `COM_MARGIN` inside the supports' hull."""
    rim = _rim_region(vertices)
    carried = Polygon(hull_corners(vertices)).buffer(-COM_MARGIN)
    region = rim.intersection(carried)
    if region.is_empty or region.area <= 0:
        return rim
    if region.geom_type != "Polygon":  # keep the largest part
        region = max(region.geoms, key=lambda g: g.area)
    return region

"""Planar polygon geometry in SI units: areas, perimeters, validation, convex split, masks.

Polygons are ``(N, 2)`` float arrays of vertices in metres, counter-clockwise (CCW), without
repeating the first vertex at the end. Planar poses are ``(x, y, theta)``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import shapely
from shapely.geometry import LinearRing, Polygon

from pushbot_base.topdown import world_to_pixel
from sim_backend.errors import InvalidPolygonError

ArrayLike2D = np.ndarray | Sequence[Sequence[float]]

#: What any polygon must be to simulate: at least 1 cm² (smaller is degenerate for a 9.5 mm
#: pusher) and at most 0.5 m along its long side (a table-top object).
MIN_AREA_M2: float = 1e-4
MAX_LONG_SIDE_M: float = 0.5

# Relative tolerance on cross products when deciding convexity (collinear vertices are allowed).
_CONVEX_RTOL = 1e-9


def _as_vertices(vertices: ArrayLike2D) -> np.ndarray:
    """Return ``vertices`` as a float64 ``(N, 2)`` array (no validation beyond the shape)."""
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 2:
        raise ValueError(f"vertices must have shape (N, 2), got {v.shape}")
    return v


def polygon_area(vertices: ArrayLike2D) -> float:
    """Signed area in m² by the shoelace formula: positive for CCW, negative for CW."""
    v = _as_vertices(vertices)
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def polygon_centroid(vertices: ArrayLike2D) -> np.ndarray:
    """Area centroid ``(x, y)`` of a simple polygon (either orientation)."""
    v = _as_vertices(vertices)
    # Shift to the first vertex for numerical stability far from the origin.
    origin = v[0]
    p = v - origin
    q = np.roll(p, -1, axis=0)
    cross = p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]
    area2 = float(cross.sum())
    if area2 == 0.0:
        raise ValueError("polygon has zero area; its centroid is undefined")
    c = ((p + q) * cross[:, None]).sum(axis=0) / (3.0 * area2)
    return c + origin


def perimeter_length(vertices: ArrayLike2D) -> float:
    """Length of the closed outline in metres."""
    v = _as_vertices(vertices)
    return float(np.linalg.norm(np.roll(v, -1, axis=0) - v, axis=1).sum())


def perimeter_points(
    vertices: ArrayLike2D, s: np.ndarray | Sequence[float] | float
) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised :func:`perimeter_point`: ``(points (K, 2), inward unit normals (K, 2))``."""
    v = _as_vertices(vertices)
    s_arr = np.atleast_1d(np.asarray(s, dtype=np.float64))
    if s_arr.ndim != 1:
        raise ValueError("s must be a scalar or a 1-D array")
    if not np.all((s_arr >= 0.0) & (s_arr < 1.0)):
        raise ValueError("perimeter fraction s must lie in [0, 1)")
    edges = np.roll(v, -1, axis=0) - v
    lengths = np.linalg.norm(edges, axis=1)
    total = float(lengths.sum())
    if total <= 0.0:
        raise ValueError("polygon has zero perimeter")
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    t = s_arr * total
    # Edge i covers [cum[i], cum[i+1]); zero-length edges are never selected.
    idx = np.searchsorted(cum, t, side="right") - 1
    idx = np.clip(idx, 0, len(v) - 1)
    frac = (t - cum[idx]) / np.where(lengths[idx] > 0.0, lengths[idx], 1.0)
    points = v[idx] + frac[:, None] * edges[idx]
    e = edges[idx] / lengths[idx][:, None]
    normals = np.stack([-e[:, 1], e[:, 0]], axis=1)
    return points, normals


def perimeter_point(vertices: ArrayLike2D, s: float) -> tuple[np.ndarray, np.ndarray]:
    """Point at fraction ``s`` in [0, 1) of the perimeter from vertex 0 going CCW.

    Returns ``(point (2,), inward unit normal (2,))``; the normal is that of the edge the point
    lies on, ``(-ey, ex)`` for edge direction ``(ex, ey)`` of a CCW polygon. At a vertex the
    outgoing edge is used.
    """
    s = float(s)
    if not 0.0 <= s < 1.0:  # also refuses NaN
        raise ValueError(f"perimeter fraction s must lie in [0, 1), got {s}")
    points, normals = perimeter_points(vertices, s)
    return points[0], normals[0]


def transform_points(points: ArrayLike2D, pose: Sequence[float]) -> np.ndarray:
    """Object frame to world: ``p_world = R(theta) p_obj + (x, y)`` for ``pose = (x, y, theta)``.

    Accepts a single point ``(2,)`` or an array ``(..., 2)`` and returns the same shape.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.shape[-1:] != (2,):
        raise ValueError(f"points must have a last dimension of 2, got shape {p.shape}")
    x, y, theta = (float(a) for a in pose)
    c, s = np.cos(theta), np.sin(theta)
    rot = np.array([[c, -s], [s, c]])
    return p @ rot.T + np.array([x, y])


def _turn_cross(v: np.ndarray) -> np.ndarray:
    """Cross product of consecutive edges at every vertex (positive = left turn)."""
    prev = v - np.roll(v, 1, axis=0)
    nxt = np.roll(v, -1, axis=0) - v
    return prev[:, 0] * nxt[:, 1] - prev[:, 1] * nxt[:, 0]


def _convex_ccw(v: np.ndarray) -> bool:
    """True when the CCW polygon ``v`` turns left (or goes straight) at every vertex."""
    prev = v - np.roll(v, 1, axis=0)
    nxt = np.roll(v, -1, axis=0) - v
    cross = prev[:, 0] * nxt[:, 1] - prev[:, 1] * nxt[:, 0]
    scale = np.linalg.norm(prev, axis=1) * np.linalg.norm(nxt, axis=1)
    return bool(np.all(cross >= -_CONVEX_RTOL * scale))


def is_convex(vertices: ArrayLike2D) -> bool:
    """True for a simple CCW polygon whose interior angles are all at most 180°."""
    v = _as_vertices(vertices)
    if len(v) < 3 or polygon_area(v) <= 0.0:
        return False
    # A star polygon (pentagram) turns left everywhere but winds twice: also require simplicity.
    return _convex_ccw(v) and LinearRing(v).is_simple


def principal_extents(vertices: ArrayLike2D) -> tuple[float, float]:
    """``(short, long)`` sides in m of the minimum-area bounding rectangle."""
    v = _as_vertices(vertices)
    rect = shapely.oriented_envelope(shapely.MultiPoint(v))
    if rect.geom_type != "Polygon":  # degenerate input: a point or a segment
        length = float(rect.length) if rect.geom_type == "LineString" else 0.0
        return 0.0, length
    c = np.asarray(rect.exterior.coords)[:4]
    a = float(np.linalg.norm(c[1] - c[0]))
    b = float(np.linalg.norm(c[2] - c[1]))
    return (min(a, b), max(a, b))


def validate_polygon(name: str, vertices: object, source: str = "") -> np.ndarray:
    """Check a polygon for the simulator and return it as a float64 ``(N, 2)`` array.

    Refuses, with :class:`InvalidPolygonError` naming ``source``/``name`` and the reason, a wrong
    array shape, fewer than 3 vertices, non-finite values, repeated vertices, self-intersection,
    clockwise order (signed area <= 0), an area under ``MIN_AREA_M2`` and a long side over
    ``MAX_LONG_SIDE_M``.
    """
    where = f"{source}: " if source else ""

    def fail(reason: str) -> InvalidPolygonError:
        return InvalidPolygonError(f"{where}polygon {name!r}: {reason}")

    try:
        v = np.asarray(vertices, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise fail(f"vertices are not an array of numbers ({exc})") from None
    if v.ndim != 2 or v.shape[1] != 2:
        raise fail(f"vertices must be a list of [x, y] pairs, got array shape {v.shape}")
    if len(v) < 3:
        raise fail(f"needs at least 3 vertices, got {len(v)}")
    if not np.all(np.isfinite(v)):
        raise fail("vertices contain non-finite values (nan or inf)")
    _, counts = np.unique(v, axis=0, return_counts=True)
    if np.any(counts > 1):
        raise fail("not simple: repeated vertex (list each corner once and do not close the ring)")
    if not LinearRing(v).is_simple or not Polygon(v).is_valid:
        raise fail("not simple: the outline intersects itself")
    area = polygon_area(v)
    if area <= 0.0:
        raise fail(f"vertices are clockwise (signed area {area:.3g} m² <= 0); list them CCW")
    if area < MIN_AREA_M2:
        raise fail(f"degenerate: area {area * 1e4:.2f} cm² is under {MIN_AREA_M2 * 1e4:g} cm²")
    _, long = principal_extents(v)
    if long > MAX_LONG_SIDE_M:
        raise fail(f"huge: {long * 100:.1f} cm long, over {MAX_LONG_SIDE_M * 100:g} cm")
    return v


# --------------------------------------------------------------------------- convex split


def _triangulate(v: np.ndarray) -> list[tuple[int, int, int]]:
    """Constrained Delaunay triangles of the simple CCW polygon ``v`` as CCW index triples."""
    lookup = {(float(x), float(y)): i for i, (x, y) in enumerate(v)}
    tris: list[tuple[int, int, int]] = []
    for tri in shapely.get_parts(shapely.constrained_delaunay_triangles(Polygon(v))):
        coords = np.asarray(tri.exterior.coords)[:3]
        ids = [lookup[(float(x), float(y))] for x, y in coords]
        if polygon_area(v[ids]) < 0.0:
            ids.reverse()
        if polygon_area(v[ids]) > 0.0:  # drop flat triangles over collinear vertices
            tris.append((ids[0], ids[1], ids[2]))
    area = polygon_area(v)
    if abs(sum(polygon_area(v[list(t)]) for t in tris) - area) > 1e-9 * area:
        raise InvalidPolygonError("convex_split: the triangulation does not tile the polygon")
    return tris


def _merge_cycles(p: list[int], q: list[int], a: int, b: int) -> list[int]:
    """Join CCW cycles ``p`` (with edge a->b) and ``q`` (with edge b->a) along that edge."""
    ip = p.index(b)
    p_rot = p[ip:] + p[:ip]  # b ... a
    iq = q.index(a)
    q_rot = q[iq:] + q[:iq]  # a ... b
    return p_rot[:-1] + q_rot[:-1]  # b ... (before a), a ... (before b)


def _hertel_mehlhorn(
    v: np.ndarray, tris: list[tuple[int, int, int]], order: Sequence[tuple[int, int]]
) -> list[list[int]]:
    """Merge triangles across their diagonals while the merged piece stays convex."""
    pieces: dict[int, list[int]] = {k: list(t) for k, t in enumerate(tris)}
    owner: dict[tuple[int, int], int] = {}  # directed edge -> piece id
    for k, t in pieces.items():
        for i in range(3):
            owner[(t[i], t[(i + 1) % 3])] = k
    for a, b in order:
        ka, kb = owner.get((a, b)), owner.get((b, a))
        if ka is None or kb is None or ka == kb:
            continue
        merged = _merge_cycles(pieces[ka], pieces[kb], a, b)
        if not _convex_ccw(v[merged]):
            continue
        del pieces[kb]
        pieces[ka] = merged
        owner.pop((a, b))
        owner.pop((b, a))
        for i in range(len(merged)):
            owner[(merged[i], merged[(i + 1) % len(merged)])] = ka
    return list(pieces.values())


def convex_split(vertices: ArrayLike2D, attempts: int = 24) -> list[np.ndarray]:
    """Exact convex decomposition of a simple CCW polygon (concave allowed).

    Constrained Delaunay triangulation (shapely), then Hertel-Mehlhorn merging:
    diagonals are removed while the merged piece stays convex. Several deterministic diagonal
    orders are tried (longest first, shortest first, then ``attempts`` seeded shuffles) and the
    split with the fewest pieces is kept. Pieces are CCW sub-polygons made of the input vertices,
    so they tile the polygon exactly. A convex polygon is returned as a single piece.
    """
    v = _as_vertices(vertices)
    if len(v) < 3 or polygon_area(v) <= 0.0 or not LinearRing(v).is_simple:
        raise InvalidPolygonError("convex_split needs a simple counter-clockwise polygon")
    if is_convex(v):
        return [v.copy()]
    tris = _triangulate(v)
    diagonals = sorted(
        {
            (min(t[i], t[(i + 1) % 3]), max(t[i], t[(i + 1) % 3]))
            for t in tris
            for i in range(3)
            if abs(t[i] - t[(i + 1) % 3]) not in (1, len(v) - 1)
        }
    )
    lengths = np.array([np.linalg.norm(v[a] - v[b]) for a, b in diagonals])
    orders: list[list[tuple[int, int]]] = [
        [diagonals[i] for i in np.argsort(-lengths, kind="stable")],
        [diagonals[i] for i in np.argsort(lengths, kind="stable")],
        diagonals,
    ]
    rng = np.random.default_rng(0)
    for _ in range(max(0, attempts)):
        orders.append([diagonals[i] for i in rng.permutation(len(diagonals))])
    best: list[list[int]] | None = None
    for order in orders:
        pieces = _hertel_mehlhorn(v, tris, order)
        if best is None or len(pieces) < len(best):
            best = pieces
    assert best is not None
    return [v[p].copy() for p in best]


# --------------------------------------------------------------------------- masks


def rasterize_polygon(
    vertices_world: ArrayLike2D,
    metres_per_pixel: float,
    size: int = 224,
    center: Sequence[float] = (0.0, 0.0),
) -> np.ndarray:
    """Top-down orthographic mask (uint8 0/1, ``(size, size)``) of a polygon in world metres.

    The image is centred on ``center``; row 0 is the +y edge, column 0 the -x edge (see
    :func:`world_to_pixel`). A pixel is set when its centre lies inside the polygon (half-open
    rule on the boundary), so the mask area is an unbiased estimate of the polygon area.

    This is an exact scanline fill in numpy. ``cv2.fillPoly`` was measured to be biased outward
    (it also draws the outline, adding about half a pixel all round: +4.5 % area on a 10x8 cm box
    at 1.8 mm/px, +9 % on a 4 cm disc), which would shift masks away from rendered ones.
    """
    v = _as_vertices(vertices_world)
    if metres_per_pixel <= 0.0:
        raise ValueError("metres_per_pixel must be positive")
    mask = np.zeros((size, size), dtype=np.uint8)
    if len(v) < 3:
        return mask
    rc = world_to_pixel(v, metres_per_pixel, size, center)
    r0, c0 = rc[:, 0], rc[:, 1]
    r1, c1 = np.roll(r0, -1), np.roll(c0, -1)
    # Only scanlines that can meet the polygon.
    first = max(0, int(np.ceil(r0.min())))
    last = min(size - 1, int(np.floor(r0.max())))
    if first > last:
        return mask
    rows = np.arange(first, last + 1, dtype=np.float64)[:, None]  # scanlines through centres
    lo, hi = np.minimum(r0, r1), np.maximum(r0, r1)
    crosses = (rows >= lo) & (rows < hi)  # half-open: each vertex is counted once
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (rows - r0) / (r1 - r0)
    xs = np.where(crosses, c0 + t * (c1 - c0), np.inf)
    xs.sort(axis=1)
    max_pairs = int(crosses.sum(axis=1).max()) // 2
    if max_pairs == 0:
        return mask
    starts = xs[:, 0 : 2 * max_pairs : 2]
    ends = xs[:, 1 : 2 * max_pairs : 2]
    valid = np.isfinite(starts) & np.isfinite(ends)
    # Columns c with start <= c < end are inside.
    cs = np.clip(np.ceil(np.where(valid, starts, size)), 0, size).astype(np.int64)
    ce = np.clip(np.ceil(np.where(valid, ends, size)), 0, size).astype(np.int64)
    n_rows = rows.shape[0]
    diff = np.zeros((n_rows, size + 1), dtype=np.int32)
    row_idx = np.broadcast_to(np.arange(n_rows)[:, None], cs.shape)
    np.add.at(diff, (row_idx, cs), 1)
    np.add.at(diff, (row_idx, ce), -1)
    mask[first : last + 1] = np.cumsum(diff[:, :size], axis=1) > 0
    return mask


def pusher_path(
    contact: ArrayLike2D,
    inward_normal: ArrayLike2D,
    angle: float | np.ndarray,
    length: float,
    pusher_radius: float,
    approach_gap: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Start and end of the pusher centre for pushes given as contact, normal, angle, length.

    Broadcasts over leading axes. The pusher starts ``approach_gap`` short of touching the contact
    point along the push line (angle from the inward normal, CCW positive) and ends after moving
    ``length`` beyond first contact; this is the path the simulator executes.
    """
    c = np.asarray(contact, dtype=np.float64)
    n = np.asarray(inward_normal, dtype=np.float64)
    a = np.asarray(angle, dtype=np.float64)
    cos, sin = np.cos(a)[..., None], np.sin(a)[..., None]
    d = np.concatenate(
        [cos * n[..., :1] - sin * n[..., 1:], sin * n[..., :1] + cos * n[..., 1:]], -1
    )
    back = approach_gap / cos
    start = c - n * pusher_radius - d * back
    return start, start + d * (length + back)

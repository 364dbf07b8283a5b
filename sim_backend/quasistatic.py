"""Quasi-static planar pushing with an ellipsoidal limit surface, the reference for the simulator.

Model (Goyal et al. 1991; Lee & Cutkosky 1991; Lynch, Maekawa & Tanie 1992; Hogan & Rodriguez
2016): the support friction wrench (F, m), with m about the pressure centre, lies on the ellipsoid
(Fx² + Fy²) / f_max² + m² / m_max² = 1, and the body twist at the pressure centre is normal to it,
V ∝ (Fx / f_max², Fy / f_max², m / m_max²). A point pusher either sticks (the contact point moves
with the pusher) or slides with the contact force on an edge of its friction cone (motion cone).

Units are SI; points, normals and twists are in the object frame unless a name says ``world``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from hardware.errors import InvalidInputError
from sim_backend.errors import InvalidPolygonError
from sim_backend.geometry import polygon_area, polygon_centroid

ArrayLike2 = Sequence[float] | np.ndarray


class ContactMotion(NamedTuple):
    """Object motion produced by a point pusher moving at unit-normal-matched velocity.

    twist: (vx, vy, ω) of the object at the pressure centre, object frame, per unit pusher motion.
    force: contact force on the object (arbitrary positive scale), object frame.
    contact_velocity: velocity of the object's material point under the pusher, object frame.
    sticking: whether the contact sticks (force strictly inside or on the friction cone).
    """

    twist: np.ndarray
    force: np.ndarray
    contact_velocity: np.ndarray
    sticking: bool


def _cross(a: np.ndarray, b: np.ndarray) -> float:
    """z component of the planar cross product a × b."""
    return float(a[0] * b[1] - a[1] * b[0])


def _rot(theta: float) -> np.ndarray:
    """2x2 rotation matrix for angle theta (rad, counter-clockwise)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def _as_polygon(vertices: ArrayLike2) -> np.ndarray:
    """Validate an (N, 2) counter-clockwise polygon and return it as a float array."""
    v = np.asarray(vertices, dtype=float)
    if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 3:
        raise InvalidPolygonError(f"polygon must be an (N>=3, 2) array, got shape {v.shape}")
    if polygon_area(v) <= 0.0:
        raise InvalidPolygonError("polygon must be counter-clockwise with positive area")
    return v


def _edge_distance_integral(a: np.ndarray, b: np.ndarray) -> float:
    """Signed ∫∫ |r| dA over the triangle (0, a, b) (positive when counter-clockwise).

    In polar coordinates about the origin the integrand is ρ(θ)³ / 3 with ρ = h / cos θ, whose
    integral along the edge is [h·u·R + h³·asinh(u / h)] / 6, u the coordinate along the edge
    from the foot of the perpendicular, h the perpendicular distance and R = sqrt(h² + u²).
    """
    length = float(np.hypot(*(b - a)))
    twice_area = _cross(a, b)
    if length == 0.0 or twice_area == 0.0:
        return 0.0
    e = (b - a) / length
    h = abs(twice_area) / length
    u = np.array([a @ e, b @ e])
    prim = (h * u * np.hypot(h, u) + h**3 * np.arcsinh(u / h)) / 6.0
    return float(np.sign(twice_area) * (prim[1] - prim[0]))


def mean_distance(vertices: ArrayLike2, point: ArrayLike2) -> float:
    """Exact mean of |r - point| (m) over the area of a simple polygon (point anywhere)."""
    v = _as_polygon(vertices) - np.asarray(point, dtype=float)
    total = sum(_edge_distance_integral(v[i], v[(i + 1) % len(v)]) for i in range(len(v)))
    return total / polygon_area(v)


def points_in_polygon(points: np.ndarray, vertices: ArrayLike2) -> np.ndarray:
    """Boolean mask of which (M, 2) points lie inside the polygon (even-odd rule)."""
    v = np.asarray(vertices, dtype=float)
    px, py = points[:, 0][:, None], points[:, 1][:, None]
    x0, y0 = v[:, 0][None, :], v[:, 1][None, :]
    x1, y1 = np.roll(v[:, 0], -1)[None, :], np.roll(v[:, 1], -1)[None, :]
    straddles = (y0 > py) != (y1 > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
    return np.sum(straddles & (px < x_cross), axis=1) % 2 == 1


def grid_points(vertices: ArrayLike2, grid: int) -> np.ndarray:
    """Centres of a grid x grid raster of the bounding box that fall inside the polygon (M, 2)."""
    v = _as_polygon(vertices)
    lo, hi = v.min(axis=0), v.max(axis=0)
    step = (hi - lo) / grid
    xs = lo[0] + step[0] * (np.arange(grid) + 0.5)
    ys = lo[1] + step[1] * (np.arange(grid) + 0.5)
    pts = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    return pts[points_in_polygon(pts, v)]


def limit_surface_points(
    points: ArrayLike2,
    weights: Sequence[float] | np.ndarray,
    mu: float,
    mass: float,
    g: float = 9.81,
    cop: ArrayLike2 | None = None,
) -> tuple[float, float]:
    """(f_max [N], m_max [N·m]) for discrete support points carrying weight fractions of m·g.

    The moment is about ``cop`` (default: the weighted mean of the points, the pressure centre).
    """
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    w = np.asarray(weights, dtype=float).reshape(-1)
    if len(w) != len(p) or np.any(w < 0) or not np.isclose(w.sum(), 1.0):
        raise InvalidInputError("weights must be non-negative, one per point, summing to 1")
    centre = w @ p if cop is None else np.asarray(cop, dtype=float)
    f_max = mu * mass * g
    return f_max, f_max * float(w @ np.hypot(*(p - centre).T))


def limit_surface_uniform(
    vertices: ArrayLike2,
    mu_surface: float,
    mass: float,
    g: float = 9.81,
    grid: int | None = None,
    cop: ArrayLike2 | None = None,
) -> tuple[float, float]:
    """(f_max [N], m_max [N·m]) for uniform pressure over a polygon, moment about ``cop``.

    ``cop`` defaults to the area centroid. With ``grid=None`` the mean distance is exact (fan of
    triangles from ``cop``); an integer samples grid x grid cell centres instead (a cross-check).
    """
    v = _as_polygon(vertices)
    centre = polygon_centroid(v) if cop is None else np.asarray(cop, dtype=float)
    f_max = mu_surface * mass * g
    if grid is None:
        return f_max, f_max * mean_distance(v, centre)
    pts = grid_points(v, grid)
    return limit_surface_points(pts, np.full(len(pts), 1.0 / len(pts)), mu_surface, mass, g, centre)


def elastic_pressure(
    vertices: ArrayLike2, com: ArrayLike2, grid: int = 80
) -> tuple[np.ndarray, np.ndarray]:
    """Grid points of the footprint and their share of the weight for a rigid flat object on an
    elastic (Winkler) table with its centre of mass at ``com``: the pressure is linear in
    position where the bottom touches, zero where it lifts (a tensionless foundation), and its
    centre is the CoM. Uniform when the CoM is the centroid. Returns (points (M, 2), weights).

    The plane 1 + b·(p - com) is found by Newton's method on the convex function
    Σ max(0, 1 + b·d)² / 2, whose gradient is the weight's moment about the CoM.
    """
    pts = grid_points(vertices, grid)
    d = pts - np.asarray(com, dtype=float)
    b = np.zeros(2)
    for _ in range(100):
        w = np.maximum(0.0, 1.0 + d @ b)
        gradient = w @ d
        if np.linalg.norm(gradient) <= 1e-12 * len(d) * np.abs(d).max():
            break
        active = w > 0
        hessian = d[active].T @ d[active]
        step = np.linalg.solve(hessian + 1e-18 * np.eye(2), gradient)
        # backtracking on the convex objective
        value = 0.5 * np.sum(w**2)
        t = 1.0
        while t > 1e-6:
            trial = np.maximum(0.0, 1.0 + d @ (b - t * step))
            if 0.5 * np.sum(trial**2) <= value - 0.25 * t * gradient @ step:
                break
            t *= 0.5
        b = b - t * step
    else:
        raise InvalidInputError(f"no resting pressure found for a CoM at {tuple(com)}")
    w = np.maximum(0.0, 1.0 + d @ b)
    if w.sum() <= 0 or np.linalg.norm((w / w.sum()) @ d) > 1e-4:
        raise InvalidInputError(f"the CoM {tuple(com)} lies outside the footprint's hull")
    return pts, w / w.sum()


def limit_surface_elastic(
    vertices: ArrayLike2,
    mu_surface: float,
    mass: float,
    com: ArrayLike2,
    g: float = 9.81,
    grid: int = 80,
) -> tuple[float, float]:
    """(f_max [N], m_max [N·m]) about the CoM for the elastic table's pressure
    (`elastic_pressure`): the reference for an object whose CoM is off its centroid."""
    pts, w = elastic_pressure(vertices, com, grid)
    return limit_surface_points(pts, w, mu_surface, mass, g, com)


def contact_motion(
    r: ArrayLike2,
    inward_normal: ArrayLike2,
    pusher_velocity: ArrayLike2,
    mu_contact: float,
    c: float,
) -> ContactMotion:
    """Object twist for a point pusher at ``r`` (relative to the pressure centre), c = m_max/f_max.

    The contact-point velocity of the twist (F, r×F/c²) is A·F with A = I + q qᵀ/c², q = (-ry, rx).
    Sticking solves A·F = v; if that F leaves the friction cone, F is the cone edge on the side of
    the pusher's slip relative to the object, scaled so the normal velocities match (Lynch 1992).
    """
    r, n = np.asarray(r, dtype=float), np.asarray(inward_normal, dtype=float)
    v = np.asarray(pusher_velocity, dtype=float)
    n = n / np.hypot(*n)
    if v @ n <= 0.0:
        raise InvalidInputError("the pusher must move into the object (v · n > 0)")
    t = np.array([-n[1], n[0]])
    q = np.array([-r[1], r[0]])
    a = np.eye(2) + np.outer(q, q) / c**2
    force = np.linalg.solve(a, v)
    f_n, f_t = force @ n, force @ t
    sticking = bool(f_n > 0.0 and abs(f_t) <= mu_contact * f_n * (1.0 + 1e-12))
    if not sticking:
        edge = n + np.copysign(mu_contact, f_t) * t
        force = edge * (v @ n) / ((a @ edge) @ n)
    twist = np.array([force[0], force[1], _cross(r, force) / c**2])
    return ContactMotion(twist, force, a @ force, sticking)


def _find_edge(
    vertices: np.ndarray, contact_point: np.ndarray, inward_normal: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Edge (start vertex, unit tangent, length, contact coordinate) holding the contact point."""
    scale = float(np.max(np.ptp(vertices, axis=0)))
    for i in range(len(vertices)):
        start, end = vertices[i], vertices[(i + 1) % len(vertices)]
        length = float(np.hypot(*(end - start)))
        tangent = (end - start) / length
        normal = np.array([-tangent[1], tangent[0]])
        s = float((contact_point - start) @ tangent)
        off_line = abs(float((contact_point - start) @ normal))
        if normal @ inward_normal > 1.0 - 1e-6 and off_line <= 1e-6 * scale and 0 <= s <= length:
            return start, tangent, length, s
    raise InvalidInputError(
        f"contact point {contact_point.tolist()} with inward normal {inward_normal.tolist()} "
        "is not on an edge of the polygon"
    )


def _state_rate(
    state: np.ndarray,
    edge: tuple[np.ndarray, np.ndarray],
    normal: np.ndarray,
    direction_world: np.ndarray,
    mu_contact: float,
    c: float,
    cop: np.ndarray,
) -> tuple[np.ndarray, bool]:
    """d(x, y, θ, s)/dσ per metre σ of pusher travel, and whether the contact sticks."""
    start, tangent = edge
    rot = _rot(state[2])
    contact = start + state[3] * tangent
    motion = contact_motion(contact - cop, normal, rot.T @ direction_world, mu_contact, c)
    vx, vy, w = motion.twist
    v_origin = np.array([vx + w * cop[1], vy - w * cop[0]])
    slip = float((rot.T @ direction_world - motion.contact_velocity) @ tangent)
    return np.array([*(rot @ v_origin), w, slip]), motion.sticking


def quasistatic_push(
    vertices: ArrayLike2,
    contact_point: ArrayLike2,
    inward_normal: ArrayLike2,
    angle_from_normal: float,
    length: float,
    mu_contact: float,
    f_max: float,
    m_max: float,
    cop: ArrayLike2 = (0.0, 0.0),
    pose0: Sequence[float] = (0.0, 0.0, 0.0),
    steps: int = 300,
    pusher_radius: float = 0.0,
) -> dict:
    """Push a polygon with a point pusher along a straight world line, quasi-statically.

    The push starts in contact at ``contact_point`` (object frame, on an edge with unit
    ``inward_normal``), with direction ``angle_from_normal`` (rad, CCW from the inward normal)
    fixed in the world from the start pose ``pose0`` = (x, y, θ) of the object frame. ``cop`` is
    the pressure centre in the object frame. RK4 in pusher travel, ``steps`` steps; the push stops
    early (``left_edge``) when sliding would carry the contact off its edge.

    Returns pose_after (x, y, θ), delta_object (dx, dy, dθ) of the object-frame origin in the
    object frame before the push, sticking (every step stuck), left_edge, pushed_length (m),
    contact_after (object frame) and pusher_start_world / pusher_end_world (pusher centre, offset
    by ``pusher_radius`` outside the edge).
    """
    poly = _as_polygon(vertices)
    normal = np.asarray(inward_normal, dtype=float)
    normal = normal / np.hypot(*normal)
    cop_arr = np.asarray(cop, dtype=float)
    if not -np.pi / 2 < angle_from_normal < np.pi / 2:
        raise InvalidInputError("angle_from_normal must lie in (-π/2, π/2)")
    if length < 0 or steps < 1 or f_max <= 0 or m_max <= 0 or mu_contact < 0:
        raise InvalidInputError("length, mu_contact >= 0; steps >= 1; f_max, m_max > 0 required")
    start, tangent, edge_len, s0 = _find_edge(poly, np.asarray(contact_point, float), normal)
    x0, y0, th0 = (float(p) for p in pose0)
    direction_world = _rot(th0) @ _rot(angle_from_normal) @ normal
    rate_args = ((start, tangent), normal, direction_world, mu_contact, m_max / f_max, cop_arr)

    state = np.array([x0, y0, th0, s0])
    ds = length / steps
    sticking, left_edge, travelled = True, False, 0.0
    for _ in range(steps):
        k1, stuck = _state_rate(state, *rate_args)
        k2, _ = _state_rate(state + 0.5 * ds * k1, *rate_args)
        k3, _ = _state_rate(state + 0.5 * ds * k2, *rate_args)
        k4, _ = _state_rate(state + ds * k3, *rate_args)
        new_state = state + ds / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        sticking = sticking and stuck
        if not 0.0 <= new_state[3] <= edge_len:
            left_edge = True
            break
        state, travelled = new_state, travelled + ds

    contact_start = start + s0 * tangent - pusher_radius * normal
    pusher_start = np.array([x0, y0]) + _rot(th0) @ contact_start
    delta_xy = _rot(th0).T @ (state[:2] - np.array([x0, y0]))
    return {
        "pose_after": (float(state[0]), float(state[1]), float(state[2])),
        "delta_object": (float(delta_xy[0]), float(delta_xy[1]), float(state[2] - th0)),
        "sticking": sticking,
        "left_edge": left_edge,
        "pushed_length": travelled,
        "contact_after": tuple(float(p) for p in start + state[3] * tangent),
        "pusher_start_world": tuple(float(p) for p in pusher_start),
        "pusher_end_world": tuple(float(p) for p in pusher_start + travelled * direction_world),
    }

"""Quasi-static pushes of one polygon by a disk pusher, many at once (numpy, vectorised).

The mechanics are those of :mod:`sim_backend.quasistatic` (ellipsoidal limit surface with the
moment about the pressure centre, c = m_max / f_max; sticking or sliding on the motion cone), but
the contact is tracked the way a round pusher makes it: at every step the contact is the point of
the polygon closest to the pusher centre and the normal points from the pusher to it. A contact
that slides off its edge therefore carries on around the vertex onto the next edge, and a pusher
that loses the object stops moving it. Every row of a batch is its own push with its own
parameters, so a fit can try many parameter sets in one call.

Frames: the polygon, the pusher path, the pressure centre and the result are in the object frame
at the start of the push; the result is the motion (dx, dy, dθ) of that frame's origin.
"""

from __future__ import annotations

import numpy as np

from hardware.errors import InvalidInputError

#: Integration steps per push: 1 mm for the dataset's 3 cm pushes (agrees with the 300-step RK4
#: reference to about 0.1 mm / 0.1° on sticking pushes).
DEFAULT_STEPS = 32


def _broadcast(value: np.ndarray | float, rows: int, width: int | None = None) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    shape = (rows,) if width is None else (rows, width)
    return np.broadcast_to(arr, shape)


def closest_points(polygon: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For (B, 2) points: the closest point on the polygon's boundary (B, 2) and its distance."""
    a = polygon
    e = np.roll(polygon, -1, axis=0) - a
    length2 = np.maximum(np.einsum("vi,vi->v", e, e), 1e-18)
    w = points[:, None, :] - a[None]  # (B, V, 2)
    t = np.clip(np.einsum("bvi,vi->bv", w, e) / length2, 0.0, 1.0)
    diff = w - t[..., None] * e[None]
    dist2 = np.einsum("bvi,bvi->bv", diff, diff)
    nearest = np.argmin(dist2, axis=1)
    rows = np.arange(len(points))
    closest = a[nearest] + t[rows, nearest][:, None] * e[nearest]
    return closest, np.sqrt(dist2[rows, nearest])


def rollout(
    polygon: np.ndarray,
    starts: np.ndarray,
    ends: np.ndarray,
    cop: np.ndarray,
    mu_contact: np.ndarray | float,
    c: np.ndarray | float,
    pusher_radius: float,
    steps: int = DEFAULT_STEPS,
) -> tuple[np.ndarray, np.ndarray]:
    """Push the polygon along each row's straight pusher path; (B, 3) motions and (B,) contact.

    ``polygon`` (V, 2) counter-clockwise; ``starts``/``ends`` (B, 2) pusher-centre paths;
    ``cop`` (B, 2) or (2,) pressure centres; ``mu_contact`` and ``c`` (m) per row or scalars.
    Returns (dx, dy, dθ) of the object-frame origin and the fraction of the path in contact.
    """
    polygon = np.asarray(polygon, dtype=np.float64)
    starts = np.asarray(starts, dtype=np.float64)
    ends = np.asarray(ends, dtype=np.float64)
    if polygon.ndim != 2 or polygon.shape[1] != 2 or len(polygon) < 3:
        raise InvalidInputError(f"polygon must be (V>=3, 2), got {polygon.shape}")
    if starts.shape != ends.shape or starts.ndim != 2 or starts.shape[1] != 2:
        raise InvalidInputError("starts and ends must both be (B, 2)")
    if steps < 1:
        raise InvalidInputError("steps must be >= 1")
    rows = len(starts)
    cop = _broadcast(cop, rows, 2)
    mu = _broadcast(mu_contact, rows)
    c2 = _broadcast(c, rows) ** 2
    step = (ends - starts) / steps  # pusher displacement per step, initial object frame
    pose = np.zeros((rows, 3))
    in_contact = np.zeros(rows)
    for k in range(steps):
        cos, sin = np.cos(pose[:, 2]), np.sin(pose[:, 2])
        rel = starts + k * step - pose[:, :2]
        # the pusher centre and its step in the current object frame
        q = np.stack([cos * rel[:, 0] + sin * rel[:, 1], -sin * rel[:, 0] + cos * rel[:, 1]], 1)
        u = np.stack([cos * step[:, 0] + sin * step[:, 1], -sin * step[:, 0] + cos * step[:, 1]], 1)
        contact, dist = closest_points(polygon, q)
        n = (contact - q) / np.maximum(dist, 1e-12)[:, None]
        gap = np.maximum(dist - pusher_radius, 0.0)  # an initial overlap is not pushed out
        approach = np.einsum("bi,bi->b", u, n)
        depth = approach - gap  # how far the pusher would go into the object this step
        touching = (depth > 0.0) & (approach > 1e-15)
        v = u * np.where(touching, depth / np.where(touching, approach, 1.0), 0.0)[:, None]
        twist = _contact_twist(contact - cop, n, v, mu, c2)
        w = twist[:, 2]
        # the origin's displacement (object frame), applied with the mid-step heading
        v_origin = np.stack([twist[:, 0] + w * cop[:, 1], twist[:, 1] - w * cop[:, 0]], 1)
        mid = pose[:, 2] + 0.5 * w
        cm, sm = np.cos(mid), np.sin(mid)
        pose[:, 0] += cm * v_origin[:, 0] - sm * v_origin[:, 1]
        pose[:, 1] += sm * v_origin[:, 0] + cm * v_origin[:, 1]
        pose[:, 2] += w
        in_contact += touching
    return pose, in_contact / steps


def _contact_twist(
    r: np.ndarray, n: np.ndarray, v: np.ndarray, mu: np.ndarray, c2: np.ndarray
) -> np.ndarray:
    """Twist (vx, vy, ω) at the pressure centre when the contact at ``r`` (from the pressure
    centre) with inward normal ``n`` is pushed by ``v`` (all rows; v = 0 gives no motion).

    With q = (-r_y, r_x) the contact velocity of the twist (F, r×F / c²) is A F, A = I + q qᵀ/c²;
    sticking solves A F = v; outside the friction cone F is the cone edge on the slip's side,
    scaled so that the normal velocities match (Lynch, Maekawa & Tanie 1992).
    """
    q = np.stack([-r[:, 1], r[:, 0]], 1)
    qq = np.einsum("bi,bi->b", q, q)
    qv = np.einsum("bi,bi->b", q, v)
    force = v - q * (qv / (c2 + qq))[:, None]  # A⁻¹ v (Sherman-Morrison)
    t = np.stack([-n[:, 1], n[:, 0]], 1)
    f_n = np.einsum("bi,bi->b", force, n)
    f_t = np.einsum("bi,bi->b", force, t)
    sliding = np.abs(f_t) > mu * np.maximum(f_n, 0.0) * (1.0 + 1e-12)
    edge = n + (np.copysign(1.0, f_t) * mu)[:, None] * t
    a_edge = edge + q * (np.einsum("bi,bi->b", q, edge) / c2)[:, None]
    denom = np.einsum("bi,bi->b", a_edge, n)
    v_n = np.einsum("bi,bi->b", v, n)
    scale = np.where(sliding, v_n / np.where(np.abs(denom) > 1e-15, denom, 1.0), 0.0)
    force = np.where(sliding[:, None], edge * scale[:, None], force)
    moment = (r[:, 0] * force[:, 1] - r[:, 1] * force[:, 0]) / c2
    return np.concatenate([force, moment[:, None]], 1)

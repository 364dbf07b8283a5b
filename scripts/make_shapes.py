"""Generate the SimPush shape library, ``sim_backend/data/shapes.json`` (deterministic).

69 flat extruded shapes, 40 convex and 29 concave, from 3.5 x 6 cm to 20 x 17 cm, split 57 train /
12 test; 10 of the test shapes are used for the planning evaluation (paper Fig. 12). Numbers in the
names are the nominal design dimensions in cm. Every outline is stored CCW, in metres, with its
area centroid at the origin (the object frame reference point), rounded to 0.1 mm.

Usage: ``python scripts/make_shapes.py [--out PATH] [--check]``
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from pushbot_base.files import atomic_write_text
from sim_backend.geometry import (
    convex_split,
    is_convex,
    polygon_area,
    polygon_centroid,
    principal_extents,
    validate_polygon,
)

THICKNESS_M = 0.02
MAX_PIECES = 8
MAX_CURVED_VERTICES = 32
DEFAULT_OUT = Path(__file__).resolve().parent.parent / "sim_backend" / "data" / "shapes.json"

# Test shapes (12); the first 10 are the planning-test shapes.
PLANNING_TEST = (
    "rect_18x5",
    "l_shape_18x8",
    "triangle_right_14x8",
    "hexagon_14",
    "ellipse_16x9",
    "t_shape_12x10",
    "u_shape_12x10",
    "cross_12",
    "star5_12",
    "arrow_16x9",
)
TEST_ONLY = ("trapezoid_16x10", "crescent_14x8")

Outline = np.ndarray  # (N, 2) in cm


# --------------------------------------------------------------------------- primitives (cm)


def _arc(cx: float, cy: float, rx: float, ry: float, a0: float, a1: float, n: int) -> Outline:
    """``n + 1`` points on an elliptic arc from angle a0 to a1 (degrees, CCW if a1 > a0)."""
    t = np.radians(np.linspace(a0, a1, n + 1))
    return np.stack([cx + rx * np.cos(t), cy + ry * np.sin(t)], axis=1)


def rect(w: float, h: float) -> Outline:
    return np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])


def ellipse(w: float, h: float, n: int = 32) -> Outline:
    return _arc(0, 0, w / 2, h / 2, 0, 360, n)[:-1]


def regular(n: int, circum_diameter: float, rot_deg: float = 90.0) -> Outline:
    return _arc(0, 0, circum_diameter / 2, circum_diameter / 2, rot_deg, rot_deg + 360, n)[:-1]


def rounded_rect(w: float, h: float, r: float, n: int = 4) -> Outline:
    cx, cy = w / 2 - r, h / 2 - r
    return np.concatenate(
        [
            _arc(cx, -cy, r, r, -90, 0, n),
            _arc(cx, cy, r, r, 0, 90, n),
            _arc(-cx, cy, r, r, 90, 180, n),
            _arc(-cx, -cy, r, r, 180, 270, n),
        ]
    )


def stadium(w: float, h: float, n: int = 12) -> Outline:
    r = h / 2
    return np.concatenate(
        [_arc(w / 2 - r, 0, r, r, -90, 90, n), _arc(-w / 2 + r, 0, r, r, 90, 270, n)]
    )


def semicircle(w: float, n: int = 24) -> Outline:
    return _arc(0, 0, w / 2, w / 2, 0, 180, n)


def egg(w: float, h: float, n_half: int = 16) -> Outline:
    """Two half-ellipses sharing the minor axis: blunt end a1 = 0.42 w, pointed end 0.58 w."""
    a_blunt, a_pointed = 0.42 * w, 0.58 * w
    return np.concatenate(
        [
            _arc(0, 0, a_pointed, h / 2, -90, 90, n_half)[:-1],
            _arc(0, 0, a_blunt, h / 2, 90, 270, n_half)[:-1],
        ]
    )


def d_shape(w: float, h: float, n: int = 16) -> Outline:
    r = h / 2
    x0 = -w / 2
    x1 = w / 2 - r
    return np.concatenate([[[x0, -r]], _arc(x1, 0, r, r, -90, 90, n), [[x0, r]]])


def trapezoid(bottom: float, top: float, h: float, top_offset: float = 0.0) -> Outline:
    return np.array(
        [
            [-bottom / 2, -h / 2],
            [bottom / 2, -h / 2],
            [top_offset + top / 2, h / 2],
            [top_offset - top / 2, h / 2],
        ]
    )


def parallelogram(w: float, h: float, shear: float) -> Outline:
    return np.array(
        [[-w / 2, -h / 2], [w / 2 - shear, -h / 2], [w / 2, h / 2], [-w / 2 + shear, h / 2]]
    )


def chamfered_rect(w: float, h: float, c: float) -> Outline:
    x, y = w / 2, h / 2
    return np.array(
        [
            [-x + c, -y],
            [x - c, -y],
            [x, -y + c],
            [x, y - c],
            [x - c, y],
            [-x + c, y],
            [-x, y - c],
            [-x, -y + c],
        ]
    )


def house(w: float, wall: float, roof: float) -> Outline:
    return np.array([[0, 0], [w, 0], [w, wall], [w / 2, wall + roof], [0, wall]])


def l_shape(w: float, h: float, bar: float, leg: float) -> Outline:
    """Horizontal bar ``w`` x ``bar`` along the bottom, vertical leg ``leg`` wide on the left."""
    return np.array([[0, 0], [w, 0], [w, bar], [leg, bar], [leg, h], [0, h]])


def t_shape(w: float, h: float, bar: float, stem: float) -> Outline:
    s = stem / 2
    return np.array(
        [
            [-s, 0],
            [s, 0],
            [s, h - bar],
            [w / 2, h - bar],
            [w / 2, h],
            [-w / 2, h],
            [-w / 2, h - bar],
            [-s, h - bar],
        ]
    )


def u_shape(w: float, h: float, wall: float, base: float) -> Outline:
    x = w / 2
    return np.array(
        [
            [-x, 0],
            [x, 0],
            [x, h],
            [x - wall, h],
            [x - wall, base],
            [-x + wall, base],
            [-x + wall, h],
            [-x, h],
        ]
    )


def cross(w: float, h: float, arm_w: float, arm_h: float) -> Outline:
    """Plus sign: horizontal arm ``w`` x ``arm_h``, vertical arm ``arm_w`` x ``h``."""
    a, b, x, y = arm_w / 2, arm_h / 2, w / 2, h / 2
    return np.array(
        [
            [a, -y],
            [a, -b],
            [x, -b],
            [x, b],
            [a, b],
            [a, y],
            [-a, y],
            [-a, b],
            [-x, b],
            [-x, -b],
            [-a, -b],
            [-a, -y],
        ]
    )


def star(points: int, r_outer: float, r_inner: float) -> Outline:
    k = np.arange(2 * points)
    t = np.pi / 2 + k * np.pi / points
    r = np.where(k % 2 == 0, r_outer, r_inner)
    return np.stack([r * np.cos(t), r * np.sin(t)], axis=1)


def arrow(length: float, head_w: float, shaft_w: float, head_len: float) -> Outline:
    xs = length - head_len
    s, hw = shaft_w / 2, head_w / 2
    return np.array([[0, -s], [xs, -s], [xs, -hw], [length, 0], [xs, hw], [xs, s], [0, s]])


def crescent(r_out: float, r_in: float, offset: float, n_out: int, n_in: int) -> Outline:
    """Disc of radius r_out minus a disc of radius r_in centred ``offset`` to the right."""
    # Intersection of the two circles: x = (r_out² - r_in² + d²) / 2d.
    xi = (r_out**2 - r_in**2 + offset**2) / (2 * offset)
    yi = np.sqrt(r_out**2 - xi**2)
    a_out = np.degrees(np.arctan2(yi, xi))
    a_in = np.degrees(np.arctan2(yi, xi - offset))
    outer = _arc(0, 0, r_out, r_out, a_out, 360 - a_out, n_out)  # upper tip -> left -> lower tip
    inner = _arc(offset, 0, r_in, r_in, -a_in, a_in - 360, n_in)  # lower tip -> back (CW)
    return np.concatenate([outer, inner[1:-1]])


def z_shape(w: float, h: float, bar_len: float) -> Outline:
    x, y = w / 2, h / 2
    o = bar_len - x  # inner end of each bar
    return np.array([[-o, -y], [x, -y], [x, 0], [o, 0], [o, y], [-x, y], [-x, 0], [-o, 0]])


def h_shape(w: float, h: float, post: float, bar: float) -> Outline:
    x, y, p, b = w / 2, h / 2, w / 2 - post, bar / 2
    return np.array(
        [
            [-x, -y],
            [-p, -y],
            [-p, -b],
            [p, -b],
            [p, -y],
            [x, -y],
            [x, y],
            [p, y],
            [p, b],
            [-p, b],
            [-p, y],
            [-x, y],
        ]
    )


def c_shape(r_out: float, r_in: float, gap_deg: float, n_out: int, n_in: int) -> Outline:
    """Annulus with a gap of ``gap_deg`` opening towards +x (a horseshoe)."""
    a = gap_deg / 2
    outer = _arc(0, 0, r_out, r_out, a, 360 - a, n_out)
    inner = _arc(0, 0, r_in, r_in, 360 - a, a, n_in)
    return np.concatenate([outer, inner])


def heart(w: float, h: float, n_lobe: int = 14) -> Outline:
    """Two overlapping circular lobes and the tangents from the bottom tip (1 reflex vertex)."""
    r = 0.55 * w / 2
    c = w / 2 - r  # lobe centres at (+-c, 0); they overlap, so there is a notch at the top
    tip = np.array([0.0, r - h])
    y_notch = np.sqrt(r**2 - c**2)
    d = np.hypot(c, -tip[1])
    phi = np.arctan2(-tip[1], c)  # direction tip -> right centre
    alpha = np.arcsin(r / d)
    t_len = np.sqrt(d**2 - r**2)
    tangent = tip + t_len * np.array([np.cos(phi - alpha), np.sin(phi - alpha)])
    a0 = np.degrees(np.arctan2(tangent[1], tangent[0] - c))
    a1 = np.degrees(np.arctan2(y_notch, -c))
    right = _arc(c, 0, r, r, a0, a1, n_lobe)  # tangent point -> over the lobe -> notch
    left = right[::-1] * np.array([-1.0, 1.0])  # mirror: notch -> over the lobe -> tangent
    return np.concatenate([[tip], right, left[1:]])


def chevron(w: float, h: float, notch_depth: float, foot: float) -> Outline:
    x, y = w / 2, h / 2
    return np.array(
        [[-x, -y], [-x + foot, -y], [0, -y + notch_depth], [x - foot, -y], [x, -y], [0, y]]
    )


def notched_rect(w: float, h: float, r: float, n: int) -> Outline:
    """Rectangle with a semicircular notch of radius ``r`` in the middle of its top side."""
    x, y = w / 2, h / 2
    notch = _arc(0, y, r, r, 0, -180, n)  # right end -> down -> left end (CW)
    return np.concatenate([[[-x, -y], [x, -y], [x, y]], notch, [[-x, y]]])


def bone(w: float, h: float, shaft: float, n: int) -> Outline:
    r = h / 2
    cx = w / 2 - r
    a = np.degrees(np.arcsin(shaft / 2 / r))
    right = _arc(cx, 0, r, r, -180 + a, 180 - a, n)
    left = _arc(-cx, 0, r, r, a, 360 - a, n)
    return np.concatenate([right, left])


def pacman(d: float, mouth_deg: float, n: int) -> Outline:
    a = mouth_deg / 2
    return np.concatenate([[[0.0, 0.0]], _arc(0, 0, d / 2, d / 2, a, 360 - a, n)])


def stairs(w: float, h: float, steps: int) -> Outline:
    pts = [[0.0, 0.0], [w, 0.0]]
    for k in range(steps):
        x = w * (steps - k) / steps
        y = h * (k + 1) / steps
        pts += [[x, y], [x - w / steps, y]] if k < steps - 1 else [[x, y]]
    pts.append([0.0, h])
    # Drop the duplicate corner produced by the last step.
    out: list[list[float]] = []
    for p in pts:
        if not out or not np.allclose(out[-1], p):
            out.append(p)
    return np.array(out)


# --------------------------------------------------------------------------- the library

ShapeDef = tuple[str, bool, Callable[[], Outline]]  # name, expected convex, outline (cm)

SHAPES: list[ShapeDef] = [
    # ---- convex (40)
    ("rect_6x3.5", True, lambda: rect(6, 3.5)),
    ("rect_8x5", True, lambda: rect(8, 5)),
    ("rect_10x8", True, lambda: rect(10, 8)),
    ("rect_12x6", True, lambda: rect(12, 6)),
    ("rect_14x7", True, lambda: rect(14, 7)),
    ("rect_15x10", True, lambda: rect(15, 10)),
    ("rect_18x5", True, lambda: rect(18, 5)),
    ("rect_20x17", True, lambda: rect(20, 17)),
    ("square_9", True, lambda: rect(9, 9)),
    ("square_12", True, lambda: rect(12, 12)),
    ("triangle_eq_8", True, lambda: regular(3, 16 / np.sqrt(3))),
    ("triangle_right_10x7", True, lambda: np.array([[0, 0], [10, 0], [0, 7]])),
    ("triangle_right_14x8", True, lambda: np.array([[0, 0], [14, 0], [0, 8]])),
    ("triangle_iso_12x10", True, lambda: np.array([[-6, 0], [6, 0], [0, 10]])),
    ("triangle_obtuse_16x6", True, lambda: np.array([[0, 0], [16, 0], [3, 6]])),
    ("pentagon_10", True, lambda: regular(5, 10)),
    ("hexagon_8", True, lambda: regular(6, 8, 0)),
    ("hexagon_14", True, lambda: regular(6, 14, 0)),
    ("octagon_10", True, lambda: regular(8, 10, 22.5)),
    ("octagon_16", True, lambda: regular(8, 16, 22.5)),
    ("circle_7", True, lambda: ellipse(7, 7)),
    ("circle_12", True, lambda: ellipse(12, 12)),
    ("circle_16", True, lambda: ellipse(16, 16)),
    ("ellipse_10x6", True, lambda: ellipse(10, 6)),
    ("ellipse_16x9", True, lambda: ellipse(16, 9)),
    ("ellipse_20x12", True, lambda: ellipse(20, 12)),
    ("trapezoid_12x7", True, lambda: trapezoid(12, 6, 7)),
    ("trapezoid_16x10", True, lambda: trapezoid(16, 9, 10)),
    ("trapezoid_right_10x6", True, lambda: trapezoid(10, 5, 6, top_offset=-2.5)),
    ("parallelogram_12x6", True, lambda: parallelogram(12, 6, 3)),
    ("rhombus_12x8", True, lambda: np.array([[0, -4], [6, 0], [0, 4], [-6, 0]])),
    ("rounded_rect_12x8", True, lambda: rounded_rect(12, 8, 1.5)),
    ("rounded_rect_16x10", True, lambda: rounded_rect(16, 10, 2.5)),
    ("stadium_14x6", True, lambda: stadium(14, 6)),
    ("semicircle_12", True, lambda: semicircle(12)),
    ("semicircle_16", True, lambda: semicircle(16)),
    ("egg_10x7", True, lambda: egg(10, 7)),
    ("kite_12x8", True, lambda: np.array([[0, -8], [4, 0], [0, 4], [-4, 0]])),
    ("d_shape_12x10", True, lambda: d_shape(12, 10)),
    ("chamfered_rect_14x10", True, lambda: chamfered_rect(14, 10, 2)),
    # ---- concave (29)
    ("l_shape_8x6", False, lambda: l_shape(8, 6, 3, 3)),
    ("l_shape_12x9", False, lambda: l_shape(12, 9, 4, 4)),
    ("l_shape_16x12", False, lambda: l_shape(16, 12, 5, 5)),
    ("l_shape_18x8", False, lambda: l_shape(18, 8, 4, 4)),
    ("t_shape_10x8", False, lambda: t_shape(10, 8, 3, 3.5)),
    ("t_shape_12x10", False, lambda: t_shape(12, 10, 4, 4)),
    ("t_shape_16x12", False, lambda: t_shape(16, 12, 4, 5)),
    ("u_shape_10x7", False, lambda: u_shape(10, 7, 3, 3)),
    ("u_shape_12x10", False, lambda: u_shape(12, 10, 3.5, 3.5)),
    ("u_shape_16x10", False, lambda: u_shape(16, 10, 4, 4)),
    ("cross_8", False, lambda: cross(8, 8, 3, 3)),
    ("cross_12", False, lambda: cross(12, 12, 4, 4)),
    ("cross_16x12", False, lambda: cross(16, 12, 4.5, 4.5)),
    ("star5_12", False, lambda: star(5, 6, 2.6)),
    ("star5_16", False, lambda: star(5, 8, 3.6)),
    ("star4_12", False, lambda: star(4, 6, 2.4)),
    ("arrow_12x6", False, lambda: arrow(12, 6, 2.5, 4.5)),
    ("arrow_16x9", False, lambda: arrow(16, 9, 3.5, 6)),
    ("crescent_10x6", False, lambda: crescent(5, 5.3, 3.0, 14, 6)),
    ("crescent_14x8", False, lambda: crescent(7, 7.8, 4.4, 16, 6)),
    ("z_shape_14x10", False, lambda: z_shape(14, 10, 9)),
    ("h_shape_14x12", False, lambda: h_shape(14, 12, 3.5, 3.5)),
    ("c_shape_12", False, lambda: c_shape(6, 3, 70, 20, 6)),
    ("heart_12x11", False, lambda: heart(12, 11)),
    ("chevron_14x8", False, lambda: chevron(14, 8, 3.5, 3.5)),
    ("notched_rect_14x8", False, lambda: notched_rect(14, 8, 2.5, 4)),
    ("bone_16x6", False, lambda: bone(16, 6, 3, 14)),
    ("pacman_12", False, lambda: pacman(12, 60, 26)),
    ("stairs_15x10", False, lambda: stairs(15, 10, 3)),
]


def _drop_collinear(v: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Remove repeated and collinear (180°) vertices."""
    changed = True
    while changed and len(v) > 3:
        changed = False
        prev = v - np.roll(v, 1, axis=0)
        nxt = np.roll(v, -1, axis=0) - v
        cross_z = prev[:, 0] * nxt[:, 1] - prev[:, 1] * nxt[:, 0]
        scale = np.linalg.norm(prev, axis=1) * np.linalg.norm(nxt, axis=1)
        bad = np.flatnonzero((np.abs(cross_z) <= tol * scale) & (np.sum(prev * nxt, axis=1) >= 0))
        dup = np.flatnonzero(np.linalg.norm(nxt, axis=1) <= 1e-12)
        drop = dup if len(dup) else bad
        if len(drop):
            v = np.delete(v, drop[0], axis=0)
            changed = True
    return v


def finalize(name: str, outline_cm: Outline, convex: bool) -> np.ndarray:
    """Metres, CCW, centroid at the origin, rounded to 0.1 mm; checked against the rules."""
    v = np.asarray(outline_cm, dtype=np.float64) / 100.0
    if polygon_area(v) < 0:
        v = v[::-1]
    v = _drop_collinear(v)
    v = v - polygon_centroid(v)
    v = np.round(v, 4) + 0.0  # + 0.0 turns -0.0 into 0.0
    v = validate_polygon(name, v, source="make_shapes")
    if is_convex(v) != convex:
        raise SystemExit(f"{name}: expected convex={convex}, got {is_convex(v)}")
    if len(v) > MAX_CURVED_VERTICES:
        raise SystemExit(f"{name}: {len(v)} vertices > {MAX_CURVED_VERTICES}")
    pieces = convex_split(v)
    if len(pieces) > MAX_PIECES:
        raise SystemExit(f"{name}: convex split into {len(pieces)} pieces > {MAX_PIECES}")
    if np.abs(polygon_centroid(v)).max() > 1e-4:
        raise SystemExit(f"{name}: centroid {polygon_centroid(v)} not at the origin")
    return v


def build() -> dict:
    """The library document (see sim_backend/shapes.py for the format)."""
    names = [n for n, _, _ in SHAPES]
    if len(set(names)) != len(names):
        raise SystemExit("duplicate shape names")
    test = set(PLANNING_TEST) | set(TEST_ONLY)
    if not test <= set(names):
        raise SystemExit(f"unknown test shapes: {sorted(test - set(names))}")
    shapes = []
    for name, convex, make in SHAPES:
        v = finalize(name, make(), convex)
        shapes.append(
            {
                "name": name,
                "split": "test" if name in test else "train",
                "planning_test": name in PLANNING_TEST,
                "vertices": [[float(x), float(y)] for x, y in v],
            }
        )
    return {"version": 1, "thickness_m": THICKNESS_M, "shapes": shapes}


def dumps(doc: dict) -> str:
    """JSON text with one shape per line block (stable, diff-friendly)."""
    lines = [
        "{",
        f'  "version": {doc["version"]},',
        f'  "thickness_m": {json.dumps(doc["thickness_m"])},',
        '  "shapes": [',
    ]
    for i, s in enumerate(doc["shapes"]):
        head = {k: s[k] for k in ("name", "split", "planning_test")}
        body = json.dumps(head)[:-1]
        verts = json.dumps(s["vertices"])
        comma = "," if i < len(doc["shapes"]) - 1 else ""
        lines.append(f'    {body},\n     "vertices": {verts}}}{comma}')
    lines += ["  ]", "}", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output JSON path")
    parser.add_argument(
        "--check", action="store_true", help="exit 1 if the file on disk differs from the output"
    )
    parser.add_argument("--summary", action="store_true", help="print one line per shape")
    args = parser.parse_args(argv)
    doc = build()
    text = dumps(doc)
    assert json.loads(text) == doc
    if args.summary:
        for s in doc["shapes"]:
            v = np.asarray(s["vertices"])
            short, long = principal_extents(v)
            print(
                f"{s['name']:22s} {s['split']:5s} {'P' if s['planning_test'] else ' '} "
                f"{'convex ' if is_convex(v) else 'concave'} {len(v):3d} v "
                f"{len(convex_split(v))} pieces {short * 100:5.2f} x {long * 100:5.2f} cm"
            )
    if args.check:
        same = args.out.exists() and args.out.read_text() == text
        print(f"{args.out}: {'up to date' if same else 'differs'}")
        return 0 if same else 1
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out, text)
    n_convex = sum(is_convex(np.asarray(s["vertices"])) for s in doc["shapes"])
    print(
        f"wrote {args.out}: {len(doc['shapes'])} shapes ({n_convex} convex, "
        f"{len(doc['shapes']) - n_convex} concave)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())

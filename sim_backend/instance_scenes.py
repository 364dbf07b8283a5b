"""Simulated RGB-D tabletop frames with exact per-pixel instance labels, to score perception's
object grouping on a set that does not come from the code under test.

Each scene (`make_scene(seed)`, deterministic per seed) puts 1-5 static objects on a table and
renders them with pybullet's TinyRenderer through the Primesense's pinhole (640x480, f = 525 px)
from 0.45-0.75 m above the objects' middle, tilted 0-12° off vertical, at a random yaw. The
labels are the renderer's segmentation buffer (the visible surface of each pixel), its body ids
mapped to instance ids (0: the table). An object is one or more parts (boxes, standing or lying
cylinders, extruded polygons), one visual-only body each, sharing an instance id. The kinds
(`KINDS`, drawn with `KIND_WEIGHTS`) include the hard cases of grouping: thin handles, notches,
several heights, several colours, parts joined only by a 1-2 mm bridge (a 2.5 mm depth threshold
breaks them), and two objects touching (gap 0-1 mm), with or without a step in height between
them. Objects otherwise stand at least 1 cm apart (footprints checked with shapely).

Colours: the table takes one of `TABLE_RGB` (the real frames' lime green, grey, brown wood,
white) per scene. An object's colour is drawn (dark tools, vivid plastics, light neutrals) until
it is far from the table in CIELAB: chroma distance ||Δ(a*, b*)|| >= `MIN_CHROMA_DISTANCE` or
lightness distance |ΔL*| >= `MIN_LIGHTNESS_DISTANCE`, compared as albedos (a top and the table
are both lit from above alike; the sides are darker). Parts meant to differ in colour (two-colour
objects, touching pairs) are also >= `MIN_PART_DELTA_E` apart in ΔE*ab.

Depth: metres along the optical axis, with the sim camera's noise (std 0.001 * depth²) and
0.5 % dropout (0); colour: Gaussian noise of sigma 2. `python -m sim_backend.instance_scenes`
draws a montage of scenes with their label outlines.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import shapely
from shapely.affinity import rotate, translate
from shapely.geometry import Point, Polygon, box
from shapely.geometry.polygon import orient
from shapely.ops import unary_union

from hardware.errors import InvalidInputError
from hardware.types import Intrinsics
from pushbot_base.files import atomic_write_bytes
from sim_backend.bullet import p
from sim_backend.sim_camera import GL_FROM_OPTICAL, linear_depth, projection_matrix

#: The object kinds, and how often a draw picks each (a touching pair gives two instances).
KIND_WEIGHTS: dict[str, float] = {
    "box": 0.13,
    "cylinder": 0.12,
    "thin_handle": 0.14,
    "notched": 0.12,
    "multi_height": 0.13,
    "two_colour": 0.13,
    "depth_broken": 0.12,
    "touching_pair": 0.08,
    "touching_same_height": 0.03,
}
KINDS = tuple(KIND_WEIGHTS)
PAIR_KINDS = ("touching_pair", "touching_same_height")

#: Table albedos (sRGB, 0-255): the real frames' lime green, grey, brown wood, white.
TABLE_RGB: dict[str, tuple[int, int, int]] = {
    "green": (140, 190, 30),
    "grey": (128, 128, 124),
    "wood": (150, 105, 62),
    "white": (222, 222, 215),
}
MIN_CHROMA_DISTANCE = 35.0  # CIELAB ||Δ(a*, b*)|| from the table, or else...
MIN_LIGHTNESS_DISTANCE = 30.0  # ... |ΔL*| from the table
MIN_PART_DELTA_E = 40.0  # ΔE*ab between parts (or touching objects) meant to differ in colour

#: The Primesense of the real frames (tests/data/real/*/primesense.intr).
INTRINSICS = Intrinsics(width=640, height=480, fx=525.0, fy=525.0, cx=319.5, cy=239.5)
HEIGHT_RANGE = (0.45, 0.75)  # camera height above the table (m)
MAX_TILT = math.radians(12.0)
NEAR, FAR = 0.05, 3.0  # the renderer's clipping planes (m)
DEPTH_NOISE_AT_1M = 0.001  # depth std = this * depth² (m)
DROPOUT = 0.005
COLOUR_SIGMA = 2.0
LAYOUT_RADIUS = 0.16  # every footprint lies within this of the layout's centre (m)
MIN_SPACING = 0.01  # between objects not touching by design (m)
WORKSPACE_MARGIN = 0.04  # around the footprints' bounds (m)
VIEW_MARGIN_PX = 8  # every object lies this far inside the image


@dataclass(frozen=True)
class Part:
    """One rigid part of an object, in the world (table) frame: `shape` is "box", "cylinder"
    (standing), "lying_cylinder" or "prism" (an extruded polygon); `role` what it is to its
    object ("body", "head", "handle", "plate", "bridge", ...); `top` its height (m)."""

    shape: str
    role: str
    footprint: Polygon
    top: float
    rgb: tuple[int, int, int]


@dataclass(frozen=True, eq=False)
class InstanceScene:
    """One rendered frame and its exact instance labels (0: table; ids 1..N, see `kinds`)."""

    colour: np.ndarray  # (H, W, 3) uint8 RGB
    depth: np.ndarray  # (H, W) float32 metres along the optical axis, 0 = no return
    intrinsics: Intrinsics
    T_world_camera: np.ndarray  # 4x4; world z up, table surface at z = 0
    labels: np.ndarray  # (H, W) int32 instance id of the visible surface, 0 = table
    kinds: dict[int, str]  # instance id -> kind (one of KINDS)
    seed: int
    workspace: tuple[float, float, float, float]  # (x0, x1, y0, y1) in the world/table frame
    parts: dict[int, tuple[Part, ...]] = field(default_factory=dict)
    pairs: tuple[tuple[int, int], ...] = ()  # the instance ids of each touching pair
    table: str = "green"  # the key of TABLE_RGB

    def points_world(self) -> np.ndarray:
        """(H, W, 3) world coordinates of every pixel's depth (NaN where there is none)."""
        k = self.intrinsics
        v, u = np.mgrid[0 : k.height, 0 : k.width].astype(np.float64)
        d = self.depth.astype(np.float64)
        cam = np.stack([(u - k.cx) / k.fx * d, (v - k.cy) / k.fy * d, d], axis=-1)
        world = cam @ self.T_world_camera[:3, :3].T + self.T_world_camera[:3, 3]
        world[d <= 0] = np.nan
        return world


# --- colours ---------------------------------------------------------------------------------


def lab(rgb: Sequence[float]) -> np.ndarray:
    """CIELAB (D65) of an sRGB colour given in 0-255."""
    c = np.asarray(rgb, dtype=np.float64) / 255.0
    linear = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    xyz = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722],
                    [0.0193, 0.1192, 0.9505]]) @ linear  # fmt: skip
    xyz /= np.array([0.95047, 1.0, 1.08883])
    f = np.where(xyz > (6 / 29) ** 3, np.cbrt(xyz), xyz / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.array([116 * f[1] - 16, 500 * (f[0] - f[1]), 200 * (f[1] - f[2])])


def far_from_table(rgb: Sequence[float], table_rgb: Sequence[float]) -> bool:
    """Whether an object of albedo `rgb` stands out from the table in chroma or lightness."""
    a, t = lab(rgb), lab(table_rgb)
    return bool(np.hypot(*(a[1:] - t[1:])) >= MIN_CHROMA_DISTANCE
                or abs(a[0] - t[0]) >= MIN_LIGHTNESS_DISTANCE)  # fmt: skip


def _hsv_rgb(h: float, s: float, v: float) -> tuple[int, int, int]:
    k = (np.array([5.0, 3.0, 1.0]) + h * 6.0) % 6.0
    rgb = v - v * s * np.clip(np.minimum(k, 4.0 - k), 0.0, 1.0)
    return tuple(int(round(255 * c)) for c in rgb)  # type: ignore[return-value]


class _Palette:
    """Object colours for one scene: far from the table, and from the colours to avoid."""

    def __init__(self, rng: np.random.Generator, table_rgb: tuple[int, int, int]) -> None:
        self.rng, self.table = rng, table_rgb

    def colour(self, avoid: Sequence[tuple[int, int, int]] = (), dark: bool = False
               ) -> tuple[int, int, int]:  # fmt: skip
        rng = self.rng
        for _ in range(500):
            style = 0.0 if dark else rng.random()
            if style < 0.3:  # dark tools: black, dark grey, dark brown or blue
                rgb = _hsv_rgb(rng.random(), rng.uniform(0.0, 0.6), rng.uniform(0.08, 0.35))
            elif style < 0.9:  # plastics, paint, labels
                rgb = _hsv_rgb(rng.random(), rng.uniform(0.45, 0.95), rng.uniform(0.45, 0.95))
            else:  # light neutrals
                rgb = _hsv_rgb(rng.random(), rng.uniform(0.0, 0.12), rng.uniform(0.75, 0.95))
            if far_from_table(rgb, self.table) and all(
                np.linalg.norm(lab(rgb) - lab(other)) >= MIN_PART_DELTA_E for other in avoid
            ):
                return rgb
        raise AssertionError("no colour far enough from the table")  # never with TABLE_RGB

    def shade(self, rgb: tuple[int, int, int]) -> tuple[int, int, int]:
        """`rgb` itself, or a slightly lighter or darker shade of it (still far from the table)."""
        if self.rng.random() < 0.5:
            return rgb
        scaled = tuple(int(np.clip(round(c * self.rng.uniform(0.8, 1.2)), 0, 255)) for c in rgb)
        return scaled if far_from_table(scaled, self.table) else rgb  # type: ignore[return-value]


# --- object geometry, in the object's (or touching pair's) own frame -------------------------


@dataclass(frozen=True)
class _Spec:
    """A part to build: `size` is (lx, ly, h) for a box, (r, h) for a cylinder, (r, length) for a
    lying cylinder (its axis along the part's x), (h,) for a prism of `outline` (part frame)."""

    shape: str
    role: str
    size: tuple[float, ...]
    xy: tuple[float, float]
    yaw: float
    rgb: tuple[int, int, int]
    outline: Polygon | None = None

    @property
    def top(self) -> float:
        if self.shape == "lying_cylinder":
            return 2 * self.size[0]
        return self.size[-1] if self.shape != "cylinder" else self.size[1]

    def footprint(self) -> Polygon:
        if self.shape == "cylinder":
            return Point(self.xy).buffer(self.size[0], quad_segs=16)
        if self.shape == "box":
            local = box(-self.size[0] / 2, -self.size[1] / 2, self.size[0] / 2, self.size[1] / 2)
        elif self.shape == "lying_cylinder":
            local = box(-self.size[1] / 2, -self.size[0], self.size[1] / 2, self.size[0])
        else:
            assert self.outline is not None
            local = self.outline
        return translate(rotate(local, self.yaw, origin=(0, 0), use_radians=True), *self.xy)

    def moved(self, yaw: float, offset: tuple[float, float]) -> _Spec:
        """The part after turning its object by `yaw` about the origin, then shifting it."""
        c, s = math.cos(yaw), math.sin(yaw)
        x, y = self.xy
        return replace(self, xy=(c * x - s * y + offset[0], s * x + c * y + offset[1]),
                       yaw=self.yaw + yaw)  # fmt: skip


_Instance = tuple[str, list[_Spec]]  # (kind, parts)


def _box(rng: np.random.Generator, pal: _Palette) -> list[_Instance]:
    size = (rng.uniform(0.03, 0.12), rng.uniform(0.03, 0.10), rng.uniform(0.02, 0.08))
    return [("box", [_Spec("box", "body", size, (0, 0), 0.0, pal.colour())])]


def _cylinder(rng: np.random.Generator, pal: _Palette) -> list[_Instance]:
    if rng.random() < 0.6:  # standing: a can, a cup
        part = _Spec("cylinder", "body", (rng.uniform(0.015, 0.045), rng.uniform(0.02, 0.08)),
                     (0, 0), 0.0, pal.colour())  # fmt: skip
    else:  # lying: a bottle, a rolling pin (2-8 cm tall)
        part = _Spec("lying_cylinder", "body", (rng.uniform(0.01, 0.04), rng.uniform(0.06, 0.15)),
                     (0, 0), 0.0, pal.colour())  # fmt: skip
    return [("cylinder", [part])]


def _thin_handle(rng: np.random.Generator, pal: _Palette) -> list[_Instance]:
    """A head 3-5 cm tall with a handle 6-12 mm wide, 8-20 mm tall (a mallet, a flashlight)."""
    colour = pal.colour()
    h = rng.uniform(0.03, 0.05)
    style = rng.integers(3)
    if style == 0:
        head = _Spec("box", "head", (rng.uniform(0.03, 0.06), rng.uniform(0.03, 0.06), h),
                     (0, 0), 0.0, colour)  # fmt: skip
        reach = head.size[0] / 2 - 0.005
    elif style == 1:
        head = _Spec("cylinder", "head", (rng.uniform(0.015, 0.03), h), (0, 0), 0.0, colour)
        reach = head.size[0] / 2
    else:  # a flashlight lying down, its strap at one end
        head = _Spec("lying_cylinder", "head", (h / 2, rng.uniform(0.05, 0.10)), (0, 0), 0.0,
                     colour)  # fmt: skip
        reach = head.size[1] / 2 - 0.005
    length, angle = rng.uniform(0.08, 0.16), rng.uniform(-0.3, 0.3)
    handle_colour = colour if rng.random() < 0.5 else pal.colour(avoid=[colour])
    start = np.array([reach, 0.0])
    centre = start + length / 2 * np.array([math.cos(angle), math.sin(angle)])
    handle = _Spec("box", "handle", (length, rng.uniform(0.006, 0.012), rng.uniform(0.008, 0.02)),
                   (float(centre[0]), float(centre[1])), angle, handle_colour)  # fmt: skip
    return [("thin_handle", [head, handle])]


def _notched(rng: np.random.Generator, pal: _Palette) -> list[_Instance]:
    """A block with a notch cut into it: a U (rectangular notch) or a C (an open ring)."""
    h = rng.uniform(0.02, 0.06)
    if rng.random() < 0.5:
        lx, ly = rng.uniform(0.05, 0.10), rng.uniform(0.04, 0.09)
        width, depth = rng.uniform(0.35, 0.6) * ly, rng.uniform(0.4, 0.7) * lx
        y = rng.uniform(-1, 1) * max(0.0, (ly - width) / 2 - 0.008)
        outline = box(-lx / 2, -ly / 2, lx / 2, ly / 2).difference(
            box(lx / 2 - depth, y - width / 2, lx / 2 + 0.01, y + width / 2))
    else:
        radius, thickness = rng.uniform(0.03, 0.05), rng.uniform(0.012, 0.02)
        half_gap = math.radians(rng.uniform(25.0, 50.0))
        far = 3 * radius
        wedge = Polygon([(0, 0), (far * math.cos(half_gap), far * math.sin(half_gap)),
                         (far * math.cos(half_gap), -far * math.sin(half_gap))])  # fmt: skip
        ring = Point(0, 0).buffer(radius, quad_segs=12).difference(
            Point(0, 0).buffer(radius - thickness, quad_segs=12))
        outline = ring.difference(wedge)
    assert isinstance(outline, Polygon) and outline.is_valid
    return [("notched", [_Spec("prism", "body", (h,), (0, 0), 0.0, pal.colour(), outline)])]


def _multi_height(rng: np.random.Generator, pal: _Palette) -> list[_Instance]:
    """A low plate and a tall part 15-40 mm higher, beside it or on it, in one colour or shade."""
    step = rng.uniform(0.015, 0.04)
    low = rng.uniform(0.006, 0.03)
    tall = min(low + step, 0.08)
    low = tall - step
    lx, ly = rng.uniform(0.05, 0.10), rng.uniform(0.04, 0.08)
    colour = pal.colour()
    plate = _Spec("box", "plate", (lx, ly, low), (0, 0), 0.0, colour)
    shade = pal.shade(colour)
    if rng.random() < 0.5:  # a block beside the plate (overlapping by 1 mm), wider or narrower
        wide = float(np.clip(ly + rng.choice([-1, 1]) * rng.uniform(0.006, 0.02), 0.02, 0.1))
        t = rng.uniform(0.025, 0.05)
        high = _Spec("box", "block", (t, wide, tall), (lx / 2 + t / 2 - 0.001,
                     float(rng.uniform(-0.005, 0.005))), 0.0, shade)  # fmt: skip
    elif rng.random() < 0.5:  # a block on the plate, at least 4 mm in from its edges
        bx, by = rng.uniform(0.02, lx - 0.01), rng.uniform(0.02, ly - 0.01)
        x = rng.uniform(-1, 1) * ((lx - bx) / 2 - 0.004)
        y = rng.uniform(-1, 1) * ((ly - by) / 2 - 0.004)
        high = _Spec("box", "block", (bx, by, tall), (float(x), float(y)), 0.0, shade)
    else:  # a post on the plate
        r = rng.uniform(0.01, min(lx, ly) / 2 - 0.005)
        x = rng.uniform(-1, 1) * (lx / 2 - r - 0.004)
        y = rng.uniform(-1, 1) * (ly / 2 - r - 0.004)
        high = _Spec("cylinder", "block", (r, tall), (float(x), float(y)), 0.0, shade)
    return [("multi_height", [plate, high])]


def _two_colour(rng: np.random.Generator, pal: _Palette) -> list[_Instance]:
    """A hammer or a brush: a tall head (often dark) and a low handle of another colour."""
    head_colour = pal.colour(dark=rng.random() < 0.6)
    handle_colour = pal.colour(avoid=[head_colour])
    h = rng.uniform(0.03, 0.05)
    handle_h = rng.uniform(0.01, min(0.025, h - 0.015))
    length = rng.uniform(0.10, 0.18)
    if rng.random() < 0.5:  # a hammer: the head across the handle
        tx, ty = rng.uniform(0.02, 0.04), rng.uniform(0.06, 0.11)
        w = rng.uniform(0.015, min(0.03, ty - 0.01))
        handle = _Spec("box", "handle", (length, w, handle_h), (-tx / 2 - length / 2 + 0.003, 0),
                       0.0, handle_colour)  # fmt: skip
    else:  # a brush: the head along a round handle
        tx, ty = rng.uniform(0.04, 0.07), rng.uniform(0.03, 0.05)
        handle = _Spec("lying_cylinder", "handle", (handle_h / 2, length),
                       (-tx / 2 - length / 2 + 0.003, 0), 0.0, handle_colour)  # fmt: skip
    head = _Spec("box", "head", (tx, ty, h), (0, 0), 0.0, head_colour)
    return [("two_colour", [head, handle])]


def _depth_broken(rng: np.random.Generator, pal: _Palette) -> list[_Instance]:
    """Two arms 8-25 mm tall joined only by a bridge 1-2 mm tall in the object's colour."""
    colour = pal.colour()
    a = (rng.uniform(0.03, 0.07), rng.uniform(0.015, 0.04), rng.uniform(0.008, 0.025))
    b = (rng.uniform(0.03, 0.07), rng.uniform(0.015, 0.04), rng.uniform(0.008, 0.025))
    gap, turn = rng.uniform(0.02, 0.04), rng.uniform(-0.5, 0.5)
    width = rng.uniform(0.008, max(0.008, min(a[1], b[1]) - 0.004))
    # how far B's boundary is from its centre, along the bridge's axis (B is turned by `turn`)
    c, s = max(abs(math.cos(turn)), 1e-9), max(abs(math.sin(turn)), 1e-9)
    reach = min(b[0] / 2 / c, b[1] / 2 / s)
    arm_a = _Spec("box", "arm", a, (-gap / 2 - a[0] / 2, 0), 0.0, colour)
    arm_b = _Spec("box", "arm", b, (gap / 2 + reach, 0), turn, colour)
    bridge = _Spec("box", "bridge", (gap + 0.006, width, rng.uniform(0.001, 0.002)), (0, 0), 0.0,
                   colour)  # fmt: skip
    return [("depth_broken", [arm_a, arm_b, bridge])]


def _touching(rng: np.random.Generator, pal: _Palette, same_height: bool) -> list[_Instance]:
    """Two objects 0-1 mm apart, of different colours, with a step >= 15 mm or about level."""
    kind = "touching_same_height" if same_height else "touching_pair"
    if same_height:
        ha = rng.uniform(0.02, 0.08)
        hb = float(np.clip(ha + rng.uniform(-0.003, 0.003), 0.02, 0.08))
    else:
        low, step = rng.uniform(0.02, 0.065), rng.uniform(0.015, 0.04)
        ha, hb = low, min(low + step, 0.08)
        ha = min(ha, hb - 0.015)
        if rng.random() < 0.5:
            ha, hb = hb, ha
    ca = pal.colour()
    cb = pal.colour(avoid=[ca])
    lxa, lya = rng.uniform(0.03, 0.08), rng.uniform(0.03, 0.08)
    first = _Spec("box", "body", (lxa, lya, ha), (0, 0), 0.0, ca)
    gap = rng.uniform(0.0, 0.001)
    if rng.random() < 0.7:
        lxb, lyb = rng.uniform(0.03, 0.08), rng.uniform(0.03, 0.08)
        y = rng.uniform(-1, 1) * ((lya + lyb) / 2 - 0.012)
        second = _Spec("box", "body", (lxb, lyb, hb), (lxa / 2 + gap + lxb / 2, float(y)), 0.0, cb)
    else:
        r = rng.uniform(0.015, 0.035)
        y = rng.uniform(-1, 1) * (lya / 2 - 0.006)
        second = _Spec("cylinder", "body", (r, hb), (lxa / 2 + gap + r, float(y)), 0.0, cb)
    return [(kind, [first]), (kind, [second])]


_BUILDERS = {
    "box": _box,
    "cylinder": _cylinder,
    "thin_handle": _thin_handle,
    "notched": _notched,
    "multi_height": _multi_height,
    "two_colour": _two_colour,
    "depth_broken": _depth_broken,
    "touching_pair": lambda rng, pal: _touching(rng, pal, same_height=False),
    "touching_same_height": lambda rng, pal: _touching(rng, pal, same_height=True),
}


# --- the layout, the camera, the render ------------------------------------------------------


def _footprint(group: list[_Instance]) -> Polygon:
    return unary_union([s.footprint() for _, parts in group for s in parts])


def _place(rng: np.random.Generator, group: list[_Instance], disc: Polygon,
           others: list[Polygon]) -> list[_Instance] | None:  # fmt: skip
    """`group` at a random yaw and position inside `disc`, `MIN_SPACING` from `others` (None
    when 100 draws find no room)."""
    circle = shapely.minimum_bounding_circle(_footprint(group))
    cx, cy = circle.centroid.x, circle.centroid.y
    group = [(k, [s.moved(0.0, (-cx, -cy)) for s in parts]) for k, parts in group]
    room = LAYOUT_RADIUS - shapely.minimum_bounding_radius(circle) - 0.001
    centre = disc.centroid
    for _ in range(100):
        yaw = rng.uniform(-math.pi, math.pi)
        rho, phi = math.sqrt(rng.random()) * max(0.0, room), rng.uniform(-math.pi, math.pi)
        offset = (centre.x + rho * math.cos(phi), centre.y + rho * math.sin(phi))
        moved = [(k, [s.moved(yaw, offset) for s in parts]) for k, parts in group]
        shape = _footprint(moved)
        if shape.within(disc) and all(shape.distance(o) >= MIN_SPACING for o in others):
            return moved
    return None


def _layout(rng: np.random.Generator, pal: _Palette) -> list[list[_Instance]]:
    """1-5 instances in groups (an object, or a touching pair), each placed at a random yaw
    inside the layout disc; a group that finds no room is built again (4 tries, the same kind),
    then left out (the first always fits)."""
    slots = int(rng.integers(1, 6))
    weights = np.array(list(KIND_WEIGHTS.values()))
    single = np.array([k not in PAIR_KINDS for k in KINDS])
    placed: list[list[_Instance]] = []
    disc = Point(*rng.uniform(-0.08, 0.08, size=2)).buffer(LAYOUT_RADIUS, quad_segs=32)
    while slots > 0:
        w = weights if slots >= 2 else weights * single
        kind = KINDS[int(rng.choice(len(KINDS), p=w / w.sum()))]
        slots -= 2 if kind in PAIR_KINDS else 1
        for _ in range(4):
            group = _place(rng, _BUILDERS[kind](rng, pal), disc, [_footprint(g) for g in placed])
            if group is not None:
                placed.append(group)
                break
    return placed


def _look_at(target: np.ndarray, height: float, tilt: float, azimuth: float, yaw: float
             ) -> np.ndarray:  # fmt: skip
    """T_world_camera of a camera `height` above the table whose optical axis passes through
    `target` (on the table), `tilt` off vertical, rotated `yaw` about its axis."""
    offset = height * math.tan(tilt) * np.array([math.cos(azimuth), math.sin(azimuth)])
    position = np.array([target[0] + offset[0], target[1] + offset[1], height])
    z = np.array([target[0], target[1], 0.0]) - position
    z /= np.linalg.norm(z)
    ref = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    x = ref - z * (ref @ z)
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = position
    return T


def _in_view(T_world_camera: np.ndarray, specs: list[_Spec], k: Intrinsics) -> bool:
    """Whether every part's footprint, at the table and at its top, projects inside the image."""
    points = []
    for s in specs:
        xy = np.asarray(s.footprint().exterior.coords)
        for z in (0.0, s.top):
            points.append(np.column_stack([xy, np.full(len(xy), z)]))
    world = np.concatenate(points)
    T = np.linalg.inv(T_world_camera)
    cam = world @ T[:3, :3].T + T[:3, 3]
    if np.any(cam[:, 2] <= NEAR):
        return False
    u = k.fx * cam[:, 0] / cam[:, 2] + k.cx
    v = k.fy * cam[:, 1] / cam[:, 2] + k.cy
    m = VIEW_MARGIN_PX
    return bool(np.all((u >= m) & (u <= k.width - 1 - m) & (v >= m) & (v <= k.height - 1 - m)))


def _camera(rng: np.random.Generator, specs: list[_Spec], target: np.ndarray) -> np.ndarray:
    """A camera pose that sees every part: drawn until one does (higher after 10 tries), else
    straight down from the highest height."""
    for attempt in range(30):
        low = HEIGHT_RANGE[0] if attempt < 10 else (HEIGHT_RANGE[0] + HEIGHT_RANGE[1]) / 2
        T = _look_at(target, rng.uniform(low, HEIGHT_RANGE[1]), rng.uniform(0.0, MAX_TILT),
                     rng.uniform(-math.pi, math.pi), rng.uniform(-math.pi, math.pi))  # fmt: skip
        if _in_view(T, specs, INTRINSICS):
            return T
    return _look_at(target, HEIGHT_RANGE[1], 0.0, 0.0, rng.uniform(-math.pi, math.pi))


def _mesh(outline: Polygon, height: float
          ) -> tuple[list[list[float]], list[int], list[list[float]]]:  # fmt: skip
    """Vertices, triangle indices and normals of `outline` extruded to `height` (flat shaded,
    no bottom face: the camera never sees it)."""
    outline = orient(outline, 1.0)
    vertices: list[list[float]] = []
    normals: list[list[float]] = []
    indices: list[int] = []
    for tri in shapely.constrained_delaunay_triangles(outline).geoms:
        base = len(vertices)
        for x, y in list(orient(tri, 1.0).exterior.coords)[:3]:
            vertices.append([x, y, height])
            normals.append([0.0, 0.0, 1.0])
        indices += [base, base + 1, base + 2]
    ring = list(outline.exterior.coords)
    for (x0, y0), (x1, y1) in zip(ring[:-1], ring[1:], strict=True):
        length = math.hypot(x1 - x0, y1 - y0)
        if length < 1e-9:
            continue
        normal = [(y1 - y0) / length, -(x1 - x0) / length, 0.0]  # outward: the ring is CCW
        base = len(vertices)
        vertices += [[x0, y0, 0.0], [x1, y1, 0.0], [x1, y1, height], [x0, y0, height]]
        normals += [normal] * 4
        indices += [base, base + 1, base + 2, base, base + 2, base + 3]
    return vertices, indices, normals


def _add_part(s: _Spec, client: int) -> int:
    """One visual-only static body for the part; its body unique id."""
    rgba = [c / 255.0 for c in s.rgb] + [1.0]
    x, y = s.xy
    euler = [0.0, 0.0, s.yaw]
    if s.shape == "box":
        shape = p.createVisualShape(p.GEOM_BOX, halfExtents=[v / 2 for v in s.size],
                                    rgbaColor=rgba, physicsClientId=client)  # fmt: skip
        z = s.size[2] / 2
    elif s.shape == "cylinder":
        shape = p.createVisualShape(p.GEOM_CYLINDER, radius=s.size[0], length=s.size[1],
                                    rgbaColor=rgba, physicsClientId=client)  # fmt: skip
        z = s.size[1] / 2
    elif s.shape == "lying_cylinder":
        shape = p.createVisualShape(p.GEOM_CYLINDER, radius=s.size[0], length=s.size[1],
                                    rgbaColor=rgba, physicsClientId=client)  # fmt: skip
        z, euler = s.size[0], [0.0, math.pi / 2, s.yaw]  # the axis along the part's x
    else:
        assert s.outline is not None
        vertices, indices, normals = _mesh(s.outline, s.size[0])
        shape = p.createVisualShape(p.GEOM_MESH, vertices=vertices, indices=indices,
                                    normals=normals, rgbaColor=rgba, physicsClientId=client)
        z = 0.0
    return p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=-1,
                             baseVisualShapeIndex=shape, basePosition=[x, y, z],
                             baseOrientation=p.getQuaternionFromEuler(euler),
                             physicsClientId=client)  # fmt: skip


def _render(instances: list[list[_Spec]], table_rgb: tuple[int, int, int],
            T_world_camera: np.ndarray, light: list[float], ambient: float, diffuse: float,
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """Colour, depth (no noise) and labels from a fresh DIRECT client (disconnected after)."""
    k = INTRINSICS
    client = p.connect(p.DIRECT)
    try:
        table = p.createVisualShape(p.GEOM_BOX, halfExtents=[1.5, 1.5, 0.005],
                                    rgbaColor=[c / 255.0 for c in table_rgb] + [1.0],
                                    physicsClientId=client)  # fmt: skip
        p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=-1, baseVisualShapeIndex=table,
                          basePosition=[0.0, 0.0, -0.005], physicsClientId=client)  # fmt: skip
        body_instance: dict[int, int] = {}
        for instance, specs in enumerate(instances, start=1):
            for s in specs:
                body_instance[_add_part(s, client)] = instance
        view = np.linalg.inv(T_world_camera @ GL_FROM_OPTICAL)
        _, _, rgba, buffer, seg = p.getCameraImage(
            k.width, k.height,
            viewMatrix=view.T.flatten().tolist(),
            projectionMatrix=projection_matrix(k, NEAR, FAR).T.flatten().tolist(),
            renderer=p.ER_TINY_RENDERER,
            lightDirection=light, lightAmbientCoeff=ambient, lightDiffuseCoeff=diffuse,
            lightSpecularCoeff=0.0, shadow=0,
            physicsClientId=client,
        )  # fmt: skip
    finally:
        p.disconnect(client)
    colour = np.asarray(rgba, dtype=np.uint8).reshape(k.height, k.width, 4)[:, :, :3]
    buffer = np.asarray(buffer, dtype=np.float64).reshape(k.height, k.width)
    depth = linear_depth(buffer, NEAR, FAR)
    depth[buffer >= 1.0 - 1e-7] = 0.0
    seg = np.asarray(seg, dtype=np.int64).reshape(k.height, k.width)
    lookup = np.zeros(max(body_instance, default=0) + 2, dtype=np.int32)
    for body, instance in body_instance.items():
        lookup[body] = instance
    labels = np.where(seg >= 0, lookup[np.clip(seg, 0, len(lookup) - 1)], 0).astype(np.int32)
    return colour, depth, labels


def make_scene(seed: int) -> InstanceScene:
    """The scene of `seed` (a non-negative integer), the same every time."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise InvalidInputError(f"seed {seed!r}: needs a non-negative integer")
    seed = int(seed)
    rng = np.random.default_rng([seed, 0])
    table = list(TABLE_RGB)[int(rng.integers(len(TABLE_RGB)))]
    table_rgb = TABLE_RGB[table]
    groups = _layout(rng, _Palette(rng, table_rgb))
    instances = [specs for group in groups for _, specs in group]
    kinds = {i: kind for i, (kind, _) in
             enumerate((inst for group in groups for inst in group), start=1)}  # fmt: skip
    pairs, next_id = [], 1
    for group in groups:
        if len(group) == 2:
            pairs.append((next_id, next_id + 1))
        next_id += len(group)
    footprints = unary_union([s.footprint() for specs in instances for s in specs])
    x0, y0, x1, y1 = footprints.bounds
    m = WORKSPACE_MARGIN
    target = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
    T_world_camera = _camera(rng, [s for specs in instances for s in specs], target)
    light = [float(rng.uniform(-0.4, 0.4)), float(rng.uniform(-0.4, 0.4)), 1.0]
    ambient = float(rng.uniform(0.55, 0.65))
    colour, depth, labels = _render(instances, table_rgb, T_world_camera, light, ambient,
                                    diffuse=1.0 - ambient)  # fmt: skip
    noise = np.random.default_rng([seed, 1])
    depth = np.where(depth > 0, depth + DEPTH_NOISE_AT_1M * depth**2
                     * noise.standard_normal(depth.shape), 0.0).astype(np.float32)  # fmt: skip
    depth[noise.random(depth.shape) < DROPOUT] = 0.0
    colour = np.clip(colour + noise.normal(0.0, COLOUR_SIGMA, colour.shape), 0, 255)
    parts = {i: tuple(Part(s.shape, s.role, s.footprint(), s.top, s.rgb) for s in specs)
             for i, specs in enumerate(instances, start=1)}  # fmt: skip
    return InstanceScene(
        colour=np.round(colour).astype(np.uint8), depth=depth, intrinsics=INTRINSICS,
        T_world_camera=T_world_camera, labels=labels, kinds=kinds, seed=seed,
        workspace=(x0 - m, x1 + m, y0 - m, y1 + m), parts=parts, pairs=tuple(pairs),
        table=table,
    )  # fmt: skip


def instance_set(seeds: Iterable[int]) -> Iterator[InstanceScene]:
    """The scenes of `seeds`, one at a time (each rendered when it is asked for)."""
    for seed in seeds:
        yield make_scene(seed)


# --- the montage -----------------------------------------------------------------------------


def montage(scenes: Sequence[InstanceScene], columns: int = 4, scale: float = 0.5) -> np.ndarray:
    """One RGB image of the scenes' colour frames, each instance outlined and named."""
    import cv2

    tiles = []
    for scene in scenes:
        image = np.ascontiguousarray(scene.colour[:, :, ::-1])  # BGR for OpenCV
        labels = scene.labels
        edge = np.zeros(labels.shape, dtype=bool)
        edge[:-1] |= labels[:-1] != labels[1:]
        edge[1:] |= labels[1:] != labels[:-1]
        edge[:, :-1] |= labels[:, :-1] != labels[:, 1:]
        edge[:, 1:] |= labels[:, 1:] != labels[:, :-1]
        edge = cv2.dilate(edge.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        image[edge] = (255, 0, 255)
        for instance, kind in scene.kinds.items():
            rows, cols = np.nonzero(labels == instance)
            if rows.size:
                cv2.putText(image, f"{instance} {kind}", (int(cols.mean()) - 40, int(rows.mean())),
                            cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 0), 4, cv2.LINE_AA)
                cv2.putText(image, f"{instance} {kind}", (int(cols.mean()) - 40, int(rows.mean())),
                            cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 2, cv2.LINE_AA)
        height = scene.T_world_camera[2, 3]
        tilt = math.degrees(math.acos(float(np.clip(-scene.T_world_camera[2, 2], -1, 1))))
        title = f"seed {scene.seed}  {scene.table}  {height * 1000:.0f} mm  tilt {tilt:.0f} deg"
        cv2.putText(image, title, (8, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (0, 0, 0), 5,
                    cv2.LINE_AA)  # fmt: skip
        cv2.putText(image, title, (8, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (255, 255, 255), 2,
                    cv2.LINE_AA)  # fmt: skip
        tiles.append(cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA))
    h, w = tiles[0].shape[:2]
    rows = math.ceil(len(tiles) / columns)
    sheet = np.full((rows * h, min(columns, len(tiles)) * w, 3), 255, dtype=np.uint8)
    for i, tile in enumerate(tiles):
        row, column = divmod(i, columns)
        sheet[row * h : (row + 1) * h, column * w : (column + 1) * w] = tile
    return sheet[:, :, ::-1].copy()


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m sim_backend.instance_scenes`: a montage of scenes with their label outlines."""
    parser = argparse.ArgumentParser(
        prog="python -m sim_backend.instance_scenes",
        description="Render simulated tabletop scenes with exact instance labels and draw a "
        "montage of their colour images, each instance outlined and named by its kind.",
        epilog="example:\n  python -m sim_backend.instance_scenes --seeds 0 12 --out "
        "/tmp/scenes.png\n  (seeds 0 to 11, four to a row, half size)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--seeds", type=int, nargs=2, metavar=("FIRST", "STOP"), default=[0, 12],
                        help="the seeds FIRST, ..., STOP - 1 (default: 0 12)")
    parser.add_argument("--out", type=Path, required=True, help="the PNG to write")
    parser.add_argument("--columns", type=int, default=4, help="tiles per row (default: 4)")
    parser.add_argument("--scale", type=float, default=0.5,
                        help="each tile's size, as a fraction of 640x480 (default: 0.5)")
    args = parser.parse_args(argv)
    first, stop = args.seeds
    if first < 0 or stop <= first:
        parser.error(f"--seeds {first} {stop}: needs 0 <= FIRST < STOP")
    if args.columns < 1 or not 0.05 <= args.scale <= 2.0:
        parser.error("--columns needs at least 1 and --scale 0.05 to 2")
    import cv2

    start = time.perf_counter()
    scenes = list(instance_set(range(first, stop)))
    seconds = (time.perf_counter() - start) / len(scenes)
    ok, png = cv2.imencode(".png", montage(scenes, args.columns, args.scale)[:, :, ::-1])
    assert ok
    try:
        atomic_write_bytes(args.out, png.tobytes())
    except OSError as error:
        print(f"error: cannot write {args.out}: {error.strerror or error}", file=sys.stderr)
        return 2
    counts = {kind: sum(kind == k for s in scenes for k in s.kinds.values()) for kind in KINDS}
    print(f"{len(scenes)} scenes ({seconds * 1000:.0f} ms each) -> {args.out}")
    print("instances: " + ", ".join(f"{k} {n}" for k, n in counts.items() if n))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""How SimPush objects rest before a push: tilt, CoM against the supports' hull, floor contacts.

Issue 27, fault 2: the 9 support spheres sit at equal-area centres well inside the footprint,
while the CoM is drawn anywhere in the footprint's convex hull, so some objects rest tilted on a
tip stop. This script measures that and tries other support layouts without touching
sim_backend: each layout replaces `sim_backend.physics.support_layout` for the run, so PushWorld
builds its bodies with it, on LEGACY_SETTINGS (the simulator before dataset version 3).

For each layout it reports, over the first N configurations of each shape, the tilt at rest
(after the dataset's settle time and after a long settle), whether the CoM lies inside the
supports' convex hull, which features touch the floor (supports, tip stops or the prism's
bottom, from p.getContactPoints classified by where they touch the object), plus the push
fidelity on the 10x8 cm box against the quasi-static reference
(`pushbot.bench.sim.limit_surface_agreement`) and pushes/s
(`pushbot.bench.sim.pushes_per_second`).

Example:
    PYTHONPATH=. python scripts/sim_rest_tilt.py --layouts equal_area,hull_plus_interior \\
        --configs 40 --json /tmp/rest.json
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
from shapely.geometry import MultiPoint, Point, Polygon

import sim_backend.physics as physics
from pushbot.bench.sim import limit_surface_agreement, pushes_per_second, yaw_spread
from sim_backend.bullet import p
from sim_backend.geometry import convex_split
from sim_backend.physics import PushWorld
from sim_backend.planar import LEGACY_SETTINGS, SimSettings
from sim_backend.properties import draw_configurations
from sim_backend.shapes import get_shape, select_shapes
from sim_backend.supports import support_centres

ORIGINAL_SUPPORTS = support_centres
ORIGINAL_LAYOUT = physics.support_layout
#: Supports are inset this far from the footprint's edge (the sphere radius: under the footprint).
INSET = 0.001


def _dedupe(points: np.ndarray, tol: float = 0.002) -> np.ndarray:
    """Points with any closer than `tol` to an earlier one dropped."""
    kept: list[np.ndarray] = []
    for q in points:
        if all(np.hypot(*(q - k)) >= tol for k in kept):
            kept.append(q)
    return np.array(kept)


def _inset_ring(vertices: np.ndarray, inset: float = INSET) -> np.ndarray:
    """Vertices of the polygon shrunk by `inset` (mitred corners: one point per corner)."""
    inner = Polygon(vertices).buffer(-inset, join_style="mitre")
    parts = getattr(inner, "geoms", [inner])
    return np.concatenate([np.asarray(g.exterior.coords)[:-1] for g in parts])


def layout_equal_area(vertices: np.ndarray) -> np.ndarray:
    """Today's layout: 9 equal-area centres."""
    return ORIGINAL_SUPPORTS(vertices, 9)


def layout_hull_plus_interior(vertices: np.ndarray) -> np.ndarray:
    """The inset footprint's convex-hull vertices plus the 9 equal-area centres."""
    ring = _inset_ring(vertices)
    hull = np.asarray(MultiPoint([tuple(q) for q in ring]).convex_hull.exterior.coords)[:-1]
    return _dedupe(np.vstack([hull, ORIGINAL_SUPPORTS(vertices, 9)]))


def layout_hull_simplified_plus_interior(
    vertices: np.ndarray, tolerance: float = 0.0015
) -> np.ndarray:
    """The inset footprint's convex hull simplified within 1.5 mm (a subset of its vertices, so
    it stays within 2.5 mm of the footprint's hull: the drawn CoM is 3 mm inside), plus the 9
    equal-area centres."""
    ring = _inset_ring(vertices)
    hull = MultiPoint([tuple(q) for q in ring]).convex_hull.simplify(tolerance)
    corners = np.asarray(hull.exterior.coords)[:-1]
    return _dedupe(np.vstack([corners, ORIGINAL_SUPPORTS(vertices, 9)]))


def layout_hull_simplified(vertices: np.ndarray) -> np.ndarray:
    """The simplified inset hull's corners only (no interior supports)."""
    ring = _inset_ring(vertices)
    hull = MultiPoint([tuple(q) for q in ring]).convex_hull.simplify(0.0015)
    return np.asarray(hull.exterior.coords)[:-1]


#: pybullet's createCollisionShapeArray keeps its first 16 shapes: the mesh and 15 spheres.
MAX_SUPPORTS = 15


def layout_hull_capped(vertices: np.ndarray, budget: int = MAX_SUPPORTS) -> np.ndarray:
    """At most 15 supports: the inset footprint's convex-hull corners, thinned to at most 12
    while their hull still covers every CoM the dataset draws (3 mm inside the footprint's
    hull), then 9 equal-area centres, fewer where they would pass 15 in all."""
    ring = _inset_ring(vertices)
    hull = MultiPoint([tuple(q) for q in ring]).convex_hull
    draws = Polygon(vertices).convex_hull.buffer(-0.003)
    corners = np.asarray(hull.exterior.coords)[:-1]
    # drop corners one at a time, the one whose loss costs the least area, while the rest
    # still cover the draws
    while len(corners) > budget - 3:
        best = None
        for k in range(len(corners)):
            rest = Polygon(np.delete(corners, k, axis=0))
            if rest.is_valid and rest.covers(draws) and (best is None or rest.area > best[1]):
                best = (k, rest.area)
        if best is None:
            break
        corners = np.delete(corners, best[0], axis=0)
    if len(corners) >= budget:
        return corners  # no room for interior supports (more than 15: pybullet drops some)
    # 9 interior centres where they fit (11 k-means centres on a box are not mirror-symmetric:
    # 0.51° between the +-20 mm pushes, measured)
    interior = ORIGINAL_SUPPORTS(vertices, min(9, budget - len(corners)))
    return _dedupe(np.vstack([corners, interior]))


def layout_boundary_plus_interior(vertices: np.ndarray) -> np.ndarray:
    """Every vertex of the inset footprint (reflex corners too) plus the 9 equal-area centres."""
    return _dedupe(np.vstack([_inset_ring(vertices), ORIGINAL_SUPPORTS(vertices, 9)]))


def _grid(vertices: np.ndarray, pitch: float) -> np.ndarray:
    """Grid points `pitch` apart, centred on the footprint's bounds, inside the inset footprint."""
    inner = Polygon(vertices).buffer(-INSET, join_style="mitre")
    xmin, ymin, xmax, ymax = inner.bounds
    nx, ny = int((xmax - xmin) // pitch), int((ymax - ymin) // pitch)
    xs = (xmin + xmax) / 2 + pitch * (np.arange(nx + 1) - nx / 2)
    ys = (ymin + ymax) / 2 + pitch * (np.arange(ny + 1) - ny / 2)
    pts = np.array([(x, y) for y in ys for x in xs])
    return pts[np.array([inner.covers(Point(q)) for q in pts])]


def layout_grid(vertices: np.ndarray, pitch: float = 0.015) -> np.ndarray:
    """A square grid (15 mm pitch) over the footprint, clipped to it (inset 1 mm)."""
    return _grid(vertices, pitch)


def layout_grid_plus_hull(vertices: np.ndarray) -> np.ndarray:
    """The 15 mm grid plus the inset footprint's vertices."""
    return _dedupe(np.vstack([_inset_ring(vertices), _grid(vertices, 0.015)]), tol=0.004)


def layout_piece_vertices(vertices: np.ndarray) -> np.ndarray:
    """The vertices of each convex piece of the exact split, each piece inset 1 mm."""
    pts = [_inset_ring(piece) for piece in convex_split(vertices)]
    return _dedupe(np.vstack(pts))


def layout_piece_vertices_plus_interior(vertices: np.ndarray) -> np.ndarray:
    """The convex pieces' inset vertices plus the 9 equal-area centres."""
    return _dedupe(np.vstack([layout_piece_vertices(vertices), ORIGINAL_SUPPORTS(vertices, 9)]))


LAYOUTS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "equal_area": layout_equal_area,
    "hull_plus_interior": layout_hull_plus_interior,
    "hull_simplified_plus_interior": layout_hull_simplified_plus_interior,
    "hull_simplified": layout_hull_simplified,
    "hull_capped": layout_hull_capped,
    "boundary_plus_interior": layout_boundary_plus_interior,
    "grid": layout_grid,
    "grid_plus_hull": layout_grid_plus_hull,
    "piece_vertices": layout_piece_vertices,
    "piece_vertices_plus_interior": layout_piece_vertices_plus_interior,
}


class use_layout:
    """Context manager: PushWorld builds its objects on `layout`'s supports."""

    def __init__(self, layout: Callable[[np.ndarray], np.ndarray]) -> None:
        self.layout = layout

    def __enter__(self) -> None:
        physics.support_layout = lambda vertices, layout="": self.layout(vertices)

    def __exit__(self, *exc: object) -> None:
        physics.support_layout = ORIGINAL_LAYOUT


#: The settings every world starts from (main() may change the support sink).
BASE_SETTINGS: SimSettings = LEGACY_SETTINGS


def settings_for(layout: Callable[[np.ndarray], np.ndarray], vertices: np.ndarray) -> SimSettings:
    """The base settings (the layout itself is patched in by `use_layout`)."""
    return BASE_SETTINGS


def floor_contacts(world: PushWorld, supports: np.ndarray) -> dict:
    """Floor contacts of the object that carry load, by the feature of the object they touch."""
    assert world.body is not None
    com, quat = p.getBasePositionAndOrientation(world.body, physicsClientId=world.client)
    rot = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)
    com_local = world._com_local
    counts = {"support": 0, "tip_stop": 0, "footprint_bottom": 0, "force_on_tip_stops_N": 0.0}
    footprint = Polygon(world.vertices).buffer(0.002)
    contacts = p.getContactPoints(world.body, world.floor, physicsClientId=world.client)
    for c in contacts:
        if c[9] <= 0.0:  # within the contact margin but carrying nothing: not touching
            continue
        local = rot.T @ (np.array(c[5]) - np.array(com)) + com_local  # object frame
        d_sup = np.min(np.hypot(*(supports - local[:2]).T))
        if d_sup < 0.002 and local[2] < 0.0005:
            counts["support"] += 1
        elif footprint.covers(Point(local[:2])):
            # the collision prism's bottom (pybullet's margin pads it 1 mm down, to 0.9 mm)
            counts["footprint_bottom"] += 1
        else:
            counts["tip_stop"] += 1
            counts["force_on_tip_stops_N"] += c[9]
    return counts


def pick_configs(vertices: np.ndarray, name: str, seed: int, configs: int, distinct: bool) -> list:
    """The first `configs` configurations, or (`distinct`) the first one of each distinct CoM
    among all 200: at rest only the CoM matters (the floor's stiffness scales with the mass)."""
    every = draw_configurations(vertices, name, seed)
    if not distinct:
        return list(enumerate(every[:configs]))
    seen, out = set(), []
    for k, props in enumerate(every):
        if (props.com_x, props.com_y) not in seen:
            seen.add((props.com_x, props.com_y))
            out.append((k, props))
    return out


def rest_table(
    name: str,
    layout: Callable[[np.ndarray], np.ndarray],
    configs: int,
    seed: int,
    settle: float,
    distinct: bool = False,
) -> list[dict]:
    """One row per configuration of shape `name`: tilts at rest, CoM in hull, floor contacts."""
    shape = get_shape(name)
    v = shape.vertices
    settings = settings_for(layout, v)
    supports = layout(v)
    hull = MultiPoint([tuple(q) for q in supports]).convex_hull
    rows = []
    with use_layout(layout), PushWorld(settings) as world:
        for k, props in pick_configs(v, name, seed, configs, distinct):
            world.load_object(v, props)
            world.set_pose(np.zeros(3))
            world.settle()  # the dataset's settle time: what each push starts from
            tilt_push = math.degrees(world.tilt())
            world.settle(settle)
            com = Point(props.com_x, props.com_y)
            rows.append(
                {
                    "shape": name,
                    "config": k,
                    "com_mm": [props.com_x * 1e3, props.com_y * 1e3],
                    "com_in_support_hull": bool(hull.covers(com)),
                    "com_outside_hull_mm": float(hull.exterior.distance(com))
                    * (0.0 if hull.covers(com) else 1e3),
                    "tilt_after_settle_time_deg": tilt_push,
                    "tilt_at_rest_deg": math.degrees(world.tilt()),
                    "contacts": floor_contacts(world, supports),
                }
            )
    return rows


def fidelity(layout: Callable[[np.ndarray], np.ndarray]) -> dict:
    """The bench's 6 sticking box pushes against the quasi-static reference, with this layout."""
    from pushbot.bench.sim import BOX

    with use_layout(layout):
        res = limit_surface_agreement(settings_for(layout, BOX))
    centred = res["pushes"][0]
    rect = get_shape("rect_10x8")
    with use_layout(layout):
        # pybullet's own anisotropy: the bench's two pushes placed at world yaws 0-90 deg
        spread = yaw_spread(settings_for(layout, rect.vertices), rect, canonical=False)
    return {
        "raw_yaw_spread": {k: float(v) for k, v in spread.items()},
        "centred_straight_sim": centred["sim"],
        "centred_straight_model": centred["model"],
        "centred_translation_error_mm": math.hypot(
            centred["sim"][0] - centred["model"][0], centred["sim"][1] - centred["model"][1]
        ),
        "centred_rotation_error_deg": abs(centred["sim"][2] - centred["model"][2]),
        "mean_translation_error_mm": res["mean_translation_error_mm"],
        "mean_rotation_error_deg": res["mean_rotation_error_deg"],
        # pushes 2 and 3 are straight at +20 mm and -20 mm: mirror images in the mechanics
        "mirror_asymmetry_deg": abs(res["pushes"][2]["sim"][2] + res["pushes"][3]["sim"][2]),
        "pushes": res["pushes"],
    }


def speed(layout: Callable[[np.ndarray], np.ndarray], names: list[str], count: int) -> float:
    """Pushes/s over `count` pushes on each shape (each shape's own support count)."""
    total, elapsed = 0, 0.0
    for name in names:
        shape = get_shape(name)
        with use_layout(layout):
            start = time.perf_counter()
            pushes_per_second(settings_for(layout, shape.vertices), [shape], count)
            elapsed += time.perf_counter() - start
        total += count
    return total / elapsed


def summarise(rows: list[dict]) -> dict:
    tilts = np.array([r["tilt_at_rest_deg"] for r in rows])
    off = [r for r in rows if not r["com_in_support_hull"]]
    on = [r for r in rows if r["com_in_support_hull"]]
    return {
        "n": len(rows),
        "com_off_hull": len(off),
        "median_tilt_off_hull_deg": float(np.median([r["tilt_at_rest_deg"] for r in off]))
        if off
        else None,
        "median_tilt_on_hull_deg": float(np.median([r["tilt_at_rest_deg"] for r in on]))
        if on
        else None,
        "median_tilt_off_hull_after_settle_time_deg": float(
            np.median([r["tilt_after_settle_time_deg"] for r in off])
        )
        if off
        else None,
        "max_tilt_deg": float(tilts.max()),
        "median_tilt_deg": float(np.median(tilts)),
        "frac_tilt_le_0p5": float(np.mean(tilts <= 0.5)),
        "max_tilt_after_settle_time_deg": float(max(r["tilt_after_settle_time_deg"] for r in rows)),
        "resting_on_tip_stop": sum(r["contacts"]["tip_stop"] > 0 for r in rows),
        "resting_on_footprint_bottom": sum(r["contacts"]["footprint_bottom"] > 0 for r in rows),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        epilog="example: PYTHONPATH=. python scripts/sim_rest_tilt.py "
        "--layouts equal_area,hull_plus_interior --configs 40 --json /tmp/rest.json",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument(
        "--shapes",
        default="triangle_right_14x8,l_shape_12x9,rect_10x8",
        help="comma list of names, or all / train / test / planning",
    )
    ap.add_argument("--layouts", default="equal_area", help=f"comma list of {', '.join(LAYOUTS)}")
    ap.add_argument("--configs", type=int, default=40, help="first N configurations per shape")
    ap.add_argument(
        "--distinct-coms",
        action="store_true",
        help="instead: the first configuration of each of a shape's 10 CoMs (of all 200)",
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--settle", type=float, default=1.0, help="long settle after the dataset's (s)")
    ap.add_argument(
        "--support-sink",
        type=float,
        default=LEGACY_SETTINGS.support_sink,
        help="how far the supports sink under an equal share of the weight (m; dataset 1e-4)",
    )
    ap.add_argument("--no-fidelity", action="store_true", help="skip the box pushes")
    ap.add_argument("--speed-pushes", type=int, default=10, help="pushes per shape timed (0: skip)")
    ap.add_argument("--per-config", action="store_true", help="print every configuration's row")
    ap.add_argument("--json", type=Path, help="write every row and summary here")
    args = ap.parse_args(argv)
    global BASE_SETTINGS
    BASE_SETTINGS = replace(LEGACY_SETTINGS, support_sink=args.support_sink)
    names = [s.name for s in select_shapes(args.shapes)]
    layouts = [s.strip() for s in args.layouts.split(",") if s.strip()]
    unknown = [name for name in layouts if name not in LAYOUTS]
    if unknown:
        ap.error(f"unknown layout(s) {', '.join(unknown)}; valid: {', '.join(LAYOUTS)}")
    out: dict = {"args": {k: str(v) for k, v in vars(args).items()}, "layouts": {}}
    for lname in layouts:
        layout = LAYOUTS[lname]
        per_shape, all_rows = {}, []
        counts = {name: len(layout(get_shape(name).vertices)) for name in names}
        over = {name: n for name, n in counts.items() if n > MAX_SUPPORTS}
        if over:
            print(
                f"warning: layout {lname} asks for more than {MAX_SUPPORTS} supports on "
                f"{len(over)} shape(s) (max {max(over.values())}); pybullet keeps the first "
                f"{MAX_SUPPORTS} (createCollisionShapeArray's 16 shapes, the mesh included)"
            )
        for name in names:
            rows = rest_table(
                name, layout, args.configs, args.seed, args.settle, args.distinct_coms
            )
            all_rows += rows
            per_shape[name] = {"supports": len(layout(get_shape(name).vertices)), **summarise(rows)}
        entry: dict = {"per_shape": per_shape, "all": summarise(all_rows), "rows": all_rows}
        if not args.no_fidelity:
            entry["fidelity"] = fidelity(layout)
        if args.speed_pushes > 0:
            entry["pushes_per_s"] = speed(layout, ["rect_10x8", "l_shape_12x9"], args.speed_pushes)
        out["layouts"][lname] = entry
        print(f"\n== layout {lname}: {layout.__doc__}")
        if args.per_config:
            print("shape                  cfg  com_mm          inhull  tilt0  tiltR  sup stop bot")
            for r in all_rows:
                c = r["contacts"]
                x, y = r["com_mm"]
                print(
                    f"{r['shape']:22s} {r['config']:3d}  ({x:6.1f},{y:6.1f})"
                    f"  {str(r['com_in_support_hull']):6s} {r['tilt_after_settle_time_deg']:5.2f}"
                    f"  {r['tilt_at_rest_deg']:5.2f}  {c['support']:3d} {c['tip_stop']:4d}"
                    f" {c['footprint_bottom']:3d}"
                )
        print(
            "shape                  supports  com_off_hull  med_off@0.05s  med_tilt_off"
            "  med_tilt_on  max_tilt  median  <=0.5deg  on_tip_stop  on_bottom"
        )
        shown = per_shape.items() if len(per_shape) <= 12 else []
        for name, s in [*shown, ("ALL", {"supports": "-", **entry["all"]})]:
            off0 = s["median_tilt_off_hull_after_settle_time_deg"]
            off0 = "-" if off0 is None else f"{off0:.2f}"
            off = (
                "-"
                if s["median_tilt_off_hull_deg"] is None
                else f"{s['median_tilt_off_hull_deg']:.2f}"
            )
            on = (
                "-"
                if s["median_tilt_on_hull_deg"] is None
                else f"{s['median_tilt_on_hull_deg']:.2f}"
            )
            print(
                f"{name:22s} {s['supports']!s:>8}  {s['com_off_hull']:5d}/{s['n']:<6d} {off0:>13}"
                f"  {off:>12}"
                f"  {on:>11}  {s['max_tilt_deg']:8.2f}  {s['median_tilt_deg']:6.2f}"
                f"  {s['frac_tilt_le_0p5']:8.2f}  {s['resting_on_tip_stop']:11d}"
                f"  {s['resting_on_footprint_bottom']:9d}"
            )
        if "fidelity" in entry:
            f = entry["fidelity"]
            sim, model = f["centred_straight_sim"], f["centred_straight_model"]
            print(
                f"box vs quasi-static: centred straight push sim dx {sim[0]:.2f} mm"
                f" dθ {sim[2]:.2f}° (model {model[0]:.2f} mm, {model[2]:.2f}°), error"
                f" {f['centred_translation_error_mm']:.2f} mm"
                f" {f['centred_rotation_error_deg']:.2f}°;"
                " 6 bench pushes mean"
                f" {f['mean_translation_error_mm']:.2f} mm {f['mean_rotation_error_deg']:.2f}°;"
                f" ±20 mm mirror asymmetry {f['mirror_asymmetry_deg']:.2f}°"
            )
            y = f["raw_yaw_spread"]
            print(
                f"rect_10x8 raw world-yaw spread (pybullet, yaws 0-90°): {y['dx_mm']:.2f} mm,"
                f" {y['dy_mm']:.2f} mm, {y['dtheta_deg']:.2f}°"
            )
        if "pushes_per_s" in entry:
            print(f"pushes/s (rect_10x8 + l_shape_12x9, this process): {entry['pushes_per_s']:.1f}")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

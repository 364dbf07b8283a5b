"""How far pybullet's push outcome is from the exact quasi-static one, by yaw-inertia ratio.

A 10 x 8 cm box (CoM at its centre, 0.2 kg, mu_c 1.0, mu_s 0.5) gets sticking pushes of 3 cm
(--face: the issue's seven on its long -y edge, bench sim's six on -x, or nine held-out ones);
each outcome (dx, dy, dθ in the object frame) is compared with
`sim_backend/quasistatic.py` (ellipsoidal limit surface, uniform pressure), which does not depend
on the inertia. One *variant* changes one setting from DATASET_SETTINGS at a time: a SimSettings
field (through dataclasses.replace), a pybullet engine parameter, the object's damping, or an
inertia floor or ceiling (the solver uses clip(ratio, floor, ceiling); the reference is the
same). `a+b` combines variants. Nothing in sim_backend/ or pushbot/ is edited. Columns: mean
rotation error (deg) / mean translation error (mm), the worst push in brackets, then pushes/s on
this core (set-up and settling included).

Example:
    PYTHONPATH=. python scripts/sim_inertia_sweep.py --variants baseline dt480 iter50 \\
        --ratios 0.025 0.1 1 10 --json /tmp/sweep.json
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from sim_backend import planar, quasistatic
from sim_backend.bullet import p
from sim_backend.physics import PushWorld, prism_inertia
from sim_backend.planar import SimSettings, rotation
from sim_backend.properties import ObjectProperties

# The investigation's base is the simulator as it was before dataset version 3 (equal-area
# supports, the drawn inertia given to the solver); `v3` is today's DATASET_SETTINGS.
DATASET_SETTINGS = planar.LEGACY_SETTINGS
REFERENCE_SETTINGS = replace(
    planar.REFERENCE_SETTINGS, support_layout="equal_area", support_sink=1.0e-4,
    solver_inertia_ratio=None, corner_load=1.0,
)  # fmt: skip

BOX = np.array([[-0.05, -0.04], [0.05, -0.04], [0.05, 0.04], [-0.05, 0.04]])
MU_S, MU_C, MASS, LENGTH = 0.5, 1.0, 0.2, 0.03
#: (offset along the long edge from its middle in m, angle from the inward normal in degrees).
PUSHES = ((0.0, 0.0), (0.01, 0.0), (0.02, 0.0), (-0.02, 0.0), (-0.03, 0.0), (0.0, 20.0),
          (0.02, -15.0))  # fmt: skip
#: A held-out set: the six pushes of `pushbot bench sim` on the short (-x) edge (offset along y).
SHORT_PUSHES = ((0.0, 0.0), (0.01, 0.0), (0.02, 0.0), (-0.02, 0.0), (0.0, 15.0), (0.02, -15.0))
#: A second held-out set, chosen before any result on it was seen: other offsets and angles on
#: the long (-y) edge and on the +x short edge.
HOLDOUT_LONG = ((0.015, 0.0), (-0.025, 0.0), (0.005, 10.0), (-0.015, -10.0), (0.025, 15.0))
HOLDOUT_SHORT = ((0.015, 0.0), (-0.01, 10.0), (0.025, -10.0), (-0.025, 5.0))
ISSUE_RATIOS = (0.01, 0.025, 0.1, 0.3, 1.0, 10.0, 100.0)


@dataclass(frozen=True)
class Variant:
    """One setting changed from DATASET_SETTINGS."""

    settings: SimSettings = DATASET_SETTINGS
    #: extra p.setPhysicsEngineParameter keywords, applied after the world is built
    engine: dict[str, float] = field(default_factory=dict)
    #: extra p.changeDynamics keywords for the object, applied after it is loaded
    dynamics: dict[str, float] = field(default_factory=dict)
    #: extra p.changeDynamics keywords for the pusher (a diagnostic: a sticking push's
    #: quasi-static outcome does not depend on mu_c while it sticks)
    pusher: dict[str, float] = field(default_factory=dict)
    #: the solver's inertia ratio is max(ratio, inertia_floor)
    inertia_floor: float = 0.0
    #: and at most this (None: no ceiling)
    inertia_ceiling: float | None = None
    #: roll and pitch inertia: 1.0 (uniform density, as sim_backend does), a factor, or "ratio"
    #: (scaled by the solver's yaw ratio too, so that the tensor stays a physical one)
    inertia_xy: float | str = 1.0


def _s(**kw: Any) -> SimSettings:
    return replace(DATASET_SETTINGS, **kw)


VARIANTS: dict[str, Variant] = {
    "baseline": Variant(),
    "v3": Variant(planar.DATASET_SETTINGS),
    "naive": Variant(REFERENCE_SETTINGS),
    "dt480": Variant(_s(time_step=1 / 480)),
    "dt960": Variant(_s(time_step=1 / 960)),
    "iter10": Variant(_s(solver_iterations=10)),
    "iter50": Variant(_s(solver_iterations=50)),
    "iter150": Variant(_s(solver_iterations=150)),
    "cone_off": Variant(_s(cone_friction=False)),
    "split_off": Variant(engine={"useSplitImpulse": 0}),
    "split_on": Variant(engine={"useSplitImpulse": 1}),
    "erp0.8": Variant(engine={"erp": 0.8, "contactERP": 0.8, "frictionERP": 0.8}),
    "erp0.05": Variant(engine={"erp": 0.05, "contactERP": 0.05, "frictionERP": 0.05}),
    "angdamp0.04": Variant(dynamics={"angularDamping": 0.04}),
    "angdamp0.5": Variant(dynamics={"angularDamping": 0.5}),
    "lindamp0.04": Variant(dynamics={"linearDamping": 0.04}),
    "lindamp0.5": Variant(dynamics={"linearDamping": 0.5}),
    "floor0.3": Variant(inertia_floor=0.3),
    "floor1": Variant(inertia_floor=1.0),
    "floor3": Variant(inertia_floor=3.0),
    "const3": Variant(inertia_floor=3.0, inertia_ceiling=3.0),
    "const10": Variant(inertia_floor=10.0, inertia_ceiling=10.0),
    "const30": Variant(inertia_floor=30.0, inertia_ceiling=30.0),
    "const100": Variant(inertia_floor=100.0, inertia_ceiling=100.0),
    "const1000": Variant(inertia_floor=1000.0, inertia_ceiling=1000.0),
    "speed3": Variant(_s(push_speed=0.003)),
    "speed6": Variant(_s(push_speed=0.006)),
    "speed24": Variant(_s(push_speed=0.024)),
    "sink0.03mm": Variant(_s(support_sink=3e-5)),
    "sink0.3mm": Variant(_s(support_sink=3e-4)),
    "rigid_floor": Variant(_s(support_sink=0.0)),
    "anchor": Variant(dynamics={"frictionAnchor": 1}),
    "residual0": Variant(engine={"solverResidualThreshold": 0.0}),
    "warm0": Variant(engine={"warmStartingFactor": 0.0}),
    "warm1": Variant(engine={"warmStartingFactor": 1.0}),
    "dantzig": Variant(engine={"constraintSolverType": p.CONSTRAINT_SOLVER_LCP_DANTZIG}),
    "mlcp_pgs": Variant(engine={"constraintSolverType": p.CONSTRAINT_SOLVER_LCP_PGS}),
    "xy_ratio": Variant(inertia_xy="ratio"),
    "xy_x10": Variant(inertia_xy=10.0),
    "iter500": Variant(_s(solver_iterations=500)),
    "iter2000": Variant(_s(solver_iterations=2000)),
    "pusher_mu2": Variant(pusher={"lateralFriction": 2.0}),
    "pusher_mu5": Variant(pusher={"lateralFriction": 5.0}),
    "ceil1": Variant(inertia_ceiling=1.0),
    "ceil3": Variant(inertia_ceiling=3.0),
}


def _combined(spec: str) -> Variant:
    """`a+b+...`: the named variants' changes together (later ones win on a shared key)."""
    parts = [VARIANTS[name] for name in spec.split("+")]
    settings = DATASET_SETTINGS
    engine: dict[str, float] = {}
    dynamics: dict[str, float] = {}
    pusher: dict[str, float] = {}
    for part in parts:
        pusher.update(part.pusher)
        changed = {
            k: getattr(part.settings, k)
            for k in DATASET_SETTINGS.__dataclass_fields__
            if getattr(part.settings, k) != getattr(DATASET_SETTINGS, k)
        }
        settings = replace(settings, **changed)
        engine.update(part.engine)
        dynamics.update(part.dynamics)
    ceilings = [part.inertia_ceiling for part in parts if part.inertia_ceiling is not None]
    return Variant(
        settings, engine, dynamics, pusher, max(part.inertia_floor for part in parts),
        min(ceilings) if ceilings else None,
        next((q.inertia_xy for q in parts if q.inertia_xy != 1.0), 1.0),
    )  # fmt: skip


def push_set(face: str) -> list[tuple[float, np.ndarray, np.ndarray, float]]:
    """(offset, contact, inward normal, angle in rad) of each push of the set `face`."""
    long_edge = [(o, np.array([o, -0.04]), np.array([0.0, 1.0]), a) for o, a in PUSHES]
    short_edge = [(o, np.array([-0.05, o]), np.array([1.0, 0.0]), a) for o, a in SHORT_PUSHES]
    holdout = [(o, np.array([o, -0.04]), np.array([0.0, 1.0]), a) for o, a in HOLDOUT_LONG]
    holdout += [(o, np.array([0.05, o]), np.array([-1.0, 0.0]), a) for o, a in HOLDOUT_SHORT]
    chosen = {"long": long_edge, "short": short_edge, "holdout": holdout}[face]
    return [(o, c, n, math.radians(a)) for o, c, n, a in chosen]


def reference(settings: SimSettings, face: str) -> list[np.ndarray]:
    """The quasi-static outcome of each push (independent of the inertia)."""
    f_max, m_max = quasistatic.limit_surface_uniform(BOX, MU_S, MASS)
    out = []
    for _, contact, normal, angle in push_set(face):
        r = quasistatic.quasistatic_push(
            BOX, contact, normal, angle, LENGTH,
            MU_C, f_max, m_max, cop=(0.0, 0.0), pusher_radius=settings.pusher_radius,
        )  # fmt: skip
        if not r["sticking"]:
            raise SystemExit(f"push at {contact} is not sticking in the reference")
        out.append(np.array(r["delta_object"]))
    return out


def solver_ratio(variant: Variant, ratio: float) -> float:
    """The inertia ratio the solver is given for the drawn `ratio`."""
    r = max(ratio, variant.inertia_floor)
    return r if variant.inertia_ceiling is None else min(r, variant.inertia_ceiling)


def run_ratio(variant: Variant, ratio: float, refs: list[np.ndarray], face: str) -> dict[str, Any]:
    """Errors of the set's pushes at one inertia ratio, and their rate (pushes/s, one core)."""
    props = ObjectProperties(
        mass=MASS, com_x=0.0, com_y=0.0, inertia_ratio=solver_ratio(variant, ratio),
        contact_friction=MU_C, surface_friction=MU_S,
    )  # fmt: skip
    with PushWorld(variant.settings) as world:
        if variant.engine:
            p.setPhysicsEngineParameter(**variant.engine, physicsClientId=world.client)
        world.load_object(BOX, props)
        if variant.inertia_xy != 1.0:
            inertia = prism_inertia(BOX, MASS, variant.settings.thickness, np.zeros(2))
            r = props.inertia_ratio
            xy = r if variant.inertia_xy == "ratio" else float(variant.inertia_xy)
            inertia = inertia * np.array([xy, xy, r])
            p.changeDynamics(
                world.body, -1, mass=MASS, localInertiaDiagonal=inertia.tolist(),
                physicsClientId=world.client,
            )  # fmt: skip
        if variant.pusher:
            p.changeDynamics(world.pusher, -1, **variant.pusher, physicsClientId=world.client)
        if variant.dynamics:
            p.changeDynamics(world.body, -1, **variant.dynamics, physicsClientId=world.client)
        rows, start = [], time.perf_counter()
        for (offset, contact, normal, angle), ref in zip(push_set(face), refs, strict=True):
            world.set_pose(np.zeros(3))
            world.settle()
            out = world.push(contact, normal, angle, LENGTH)
            sim = out.delta
            # how far the contact slid along the edge (0 when it sticks): the pusher's end in the
            # object's final frame, minus its start in the first, along the edge's tangent
            tangent = np.array([-normal[1], normal[0]])
            p_start = rotation(out.pose_before[2]).T @ (out.pusher_start - out.pose_before[:2])
            p_end = rotation(out.pose_after[2]).T @ (out.pusher_end - out.pose_after[:2])
            rows.append(
                {
                    "offset_mm": offset * 1e3,
                    "angle_deg": math.degrees(angle),
                    "sim": [sim[0] * 1e3, sim[1] * 1e3, math.degrees(sim[2])],
                    "model": [ref[0] * 1e3, ref[1] * 1e3, math.degrees(ref[2])],
                    "rot_err_deg": abs(math.degrees(sim[2] - ref[2])),
                    "trans_err_mm": math.hypot(*(sim[:2] - ref[:2])) * 1e3,
                    "max_tilt_deg": math.degrees(out.max_tilt),
                    "slip_mm": float((p_end - p_start) @ tangent) * 1e3,
                }
            )
        elapsed = time.perf_counter() - start
    rot = [r["rot_err_deg"] for r in rows]
    tr = [r["trans_err_mm"] for r in rows]
    return {
        "ratio": ratio,
        "mean_rot_deg": float(np.mean(rot)),
        "max_rot_deg": float(np.max(rot)),
        "mean_trans_mm": float(np.mean(tr)),
        "max_trans_mm": float(np.max(tr)),
        "pushes_per_s": len(rows) / elapsed,
        "pushes": rows,
    }


def bench_rate(variant: Variant, pushes: int) -> float:
    """Pushes/s on one core on `pushbot bench sim`'s four-shape mix (its own pushes_per_second),
    with the variant's engine, pusher and damping changes applied to each world it builds."""
    from pushbot.bench import sim as bench
    from sim_backend.shapes import get_shape

    class Patched(PushWorld):
        def __init__(self, settings: SimSettings = DATASET_SETTINGS) -> None:
            super().__init__(settings)
            if variant.engine:
                p.setPhysicsEngineParameter(**variant.engine, physicsClientId=self.client)

        def load_object(self, vertices: np.ndarray, props: ObjectProperties) -> None:
            ratio = solver_ratio(variant, props.inertia_ratio)
            super().load_object(vertices, replace(props, inertia_ratio=ratio))
            if variant.pusher:
                p.changeDynamics(self.pusher, -1, **variant.pusher, physicsClientId=self.client)
            if variant.dynamics:
                p.changeDynamics(self.body, -1, **variant.dynamics, physicsClientId=self.client)

    saved = bench.PushWorld
    bench.PushWorld = Patched  # type: ignore[misc]
    try:
        shapes = [get_shape(name) for name in bench.BENCH_SHAPES]
        return bench.pushes_per_second(variant.settings, shapes, pushes)[0]
    finally:
        bench.PushWorld = saved  # type: ignore[misc]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--variants", nargs="+", default=["baseline"],
        help=f"variant names, or a+b to combine them; known: {', '.join(VARIANTS)}",
    )  # fmt: skip
    parser.add_argument("--ratios", nargs="+", type=float, default=list(ISSUE_RATIOS))
    parser.add_argument(
        "--face", choices=("long", "short", "holdout"), default="long",
        help="long: the issue's seven pushes on the -y edge; short: bench sim's six on -x;"
        " holdout: nine others on -y and +x",
    )  # fmt: skip
    parser.add_argument("--pushes", action="store_true", help="print every push's outcome too")
    parser.add_argument(
        "--bench-rate", type=int, metavar="N", default=0,
        help="also time N pushes per shape on bench sim's four shapes, naive setup included",
    )  # fmt: skip
    parser.add_argument("--json", metavar="FILE", help="write every figure to FILE")
    args = parser.parse_args(argv)
    for spec in args.variants:
        for name in spec.split("+"):
            if name not in VARIANTS:
                parser.error(f"unknown variant {name!r}")
    results: dict[str, Any] = {
        "face": args.face,
        "pushes": [(o * 1e3, math.degrees(a)) for o, _, _, a in push_set(args.face)],
        "variants": {},
    }  # fmt: skip
    print("mean rot ° / mean trans mm (worst rot ° / worst trans mm) per inertia ratio; pushes/s")
    print("| variant | " + " | ".join(f"{r:g}" for r in args.ratios) + " | pushes/s |")
    print("|---|" + "---|" * (len(args.ratios) + 1))
    for spec in args.variants:
        variant = _combined(spec)
        refs = reference(variant.settings, args.face)
        rows = [run_ratio(variant, r, refs, args.face) for r in args.ratios]
        n = len(refs)
        rate = n * len(rows) / sum(n / row["pushes_per_s"] for row in rows)
        cells = [
            f"{r['mean_rot_deg']:.2f} / {r['mean_trans_mm']:.2f} "
            f"({r['max_rot_deg']:.1f} / {r['max_trans_mm']:.1f})"
            for r in rows
        ]
        print(f"| {spec} | " + " | ".join(cells) + f" | {rate:.1f} |", flush=True)
        if args.pushes:
            for r in rows:
                for q in r["pushes"]:
                    print(
                        f"    ratio {r['ratio']:g} push {q['offset_mm']:+.0f} mm"
                        f" {q['angle_deg']:+.0f}°: sim {q['sim'][0]:.1f} {q['sim'][1]:.1f}"
                        f" {q['sim'][2]:+.1f}°  slip {q['slip_mm']:+.1f} mm"
                        f"  model {q['model'][0]:.1f} {q['model'][1]:.1f} {q['model'][2]:+.1f}°"
                    )
        results["variants"][spec] = {"pushes_per_s": rate, "ratios": rows}
    if args.bench_rate:
        naive = bench_rate(VARIANTS["naive"], args.bench_rate)
        print(f"bench sim mix, {args.bench_rate} pushes/shape: naive {naive:.1f} pushes/s")
        results["bench_rate"] = {"pushes_per_shape": args.bench_rate, "naive": naive}
        for spec in args.variants:
            rate = bench_rate(_combined(spec), args.bench_rate)
            print(f"  {spec}: {rate:.1f} pushes/s, {rate / naive:.2f}x naive", flush=True)
            results["bench_rate"][spec] = rate
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=1)


if __name__ == "__main__":
    main()

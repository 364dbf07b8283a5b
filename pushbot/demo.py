"""`pushbot demo`: the whole method on the pybullet stand-ins, from a fresh install.

An unseen test object with random properties on the simulated table; the simulated eye-in-hand
camera and arm; hand-eye calibration done in the stand-in; the shipped checkpoint; 12 prior
pushes; then the planner pushes the object to a target 30 cm away, all recorded to one .rrd.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hardware.errors import InvalidInputError
from sim_backend.properties import draw_configurations
from sim_backend.shapes import Shape, get_shape, select_shapes

ROOT = Path(__file__).resolve().parents[1]
SIM_CONFIG = ROOT / "configs" / "sim.yaml"
#: The demo's table: wider than configs/sim.yaml's so that a target 30 cm from wherever the
#: priors leave the object fits inside it (5 cm in from its edges), within the arm's reach.
WORKSPACE = ([0.12, -0.30, 0.0], [0.60, 0.30, 0.30])
#: Where the object starts: a region from which a 30 cm target fits the workspace.
START_REGION = ((0.26, 0.30), (-0.14, -0.10))
#: Objects whose centre of mass sits far off-centre tip over in the simulator (a known defect,
#: docs/planning.md); the demo keeps it within this fraction of the shape's half-extent.
MAX_COM_FRACTION = 0.3
MIN_MASS_KG = 0.3


@dataclass(frozen=True)
class DemoObject:
    shape: Shape
    pose: tuple[float, float, float]  # x, y m, yaw deg
    mass: float
    surface_friction: float
    contact_friction: float
    com: tuple[float, float]
    inertia_ratio: float

    def describe(self) -> str:
        return (
            f"{self.shape.name}: {self.mass:.2f} kg, friction table {self.surface_friction:.2f}"
            f" / pusher {self.contact_friction:.2f}, centre of mass ({self.com[0] * 1000:+.0f}, "
            f"{self.com[1] * 1000:+.0f}) mm, inertia x{self.inertia_ratio:.2f}"
        )


def pick_object(seed: int, name: str | None = None) -> DemoObject:
    """A held-out test shape (or `name`) with one of its SimPush property draws."""
    rng = np.random.default_rng(seed)
    if name:
        shape = get_shape(name)
    else:
        shapes = select_shapes("test")
        shape = shapes[int(rng.integers(len(shapes)))]
    props = draw_configurations(shape.vertices, shape.name, seed)[int(rng.integers(200))]
    half = np.ptp(shape.vertices, axis=0) / 2
    com = np.clip([props.com_x, props.com_y], -MAX_COM_FRACTION * half, MAX_COM_FRACTION * half)
    (x0, x1), (y0, y1) = START_REGION
    pose = (float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1)), float(rng.uniform(-180, 180)))
    return DemoObject(
        shape,
        pose,
        max(MIN_MASS_KG, float(props.mass)),
        float(props.surface_friction),
        float(props.contact_friction),
        (float(com[0]), float(com[1])),
        float(np.clip(props.inertia_ratio, 0.05, 20.0)),
    )


def write_rig_config(directory: Path, obj: DemoObject, handeye: str | None = None) -> Path:
    """The demo's rig: configs/sim.yaml with the demo object (and the hand-eye file once made)."""
    document = yaml.safe_load(SIM_CONFIG.read_text())
    document["scene"] = {
        "shape": obj.shape.name,
        "pose": list(obj.pose),
        "mass": obj.mass,
        "surface_friction": obj.surface_friction,
        "contact_friction": obj.contact_friction,
        "com": list(obj.com),
        "inertia_ratio": obj.inertia_ratio,
    }
    document["safety"]["workspace_min"], document["safety"]["workspace_max"] = WORKSPACE
    if handeye:
        document["camera"]["handeye"] = handeye
    path = directory / "rig.yaml"
    directory.mkdir(parents=True, exist_ok=True)
    path.write_text("# written by pushbot demo\n" + yaml.safe_dump(document, sort_keys=False))
    return path


def calibrate(directory: Path, obj: DemoObject) -> tuple[Path, dict[str, Any]]:
    """Hand-eye calibration in the stand-in (a board on the table), then the rig that uses it."""
    from pushbot.cli_handeye import run_handeye

    bare = write_rig_config(directory, obj)
    report = run_handeye(bare, directory / "handeye.yaml", progress=False)
    return write_rig_config(directory, obj, "handeye.yaml"), report


def target_after_priors(operator: Any, spec: str | None, seed: int) -> np.ndarray:
    from pushbot.sessions import PRIOR, open_priors, target_from_spec

    done, _ = open_priors(operator.root / "priors").pushes(PRIOR)
    if not done:
        raise InvalidInputError("the prior pushes did not complete")
    pose = np.asarray(done[-1]["after_pose"], dtype=float)
    return target_from_spec(spec, pose, 0.3, operator.rig.config.safety, seed)

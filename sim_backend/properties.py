"""Physical property configurations of SimPush (paper Table 1), drawn reproducibly from a seed."""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass

import numpy as np
from shapely.geometry import Point

from sim_backend.supports import com_region

SURFACE_FRICTIONS: tuple[float, ...] = (0.2, 0.4, 0.6, 0.8, 1.0)
CONTACT_FRICTIONS: tuple[float, ...] = (0.5, 1.0)
MASS_RANGE_KG: tuple[float, float] = (0.05, 0.40)
#: What the simulator accepts beyond the dataset's draws (a scene's, a single push's), kg.
SUPPORTED_MASS_KG: tuple[float, float] = (0.01, 10.0)
#: Friction coefficients it accepts (table and pusher).
SUPPORTED_FRICTION: tuple[float, float] = (0.01, 2.0)
INERTIA_RATIO_RANGE: tuple[float, float] = (0.01, 100.0)
COMS_PER_SHAPE = 10
COMBINATIONS_PER_SHAPE = 40
CONFIGURATIONS_PER_SHAPE = COMBINATIONS_PER_SHAPE * len(SURFACE_FRICTIONS)


@dataclass(frozen=True)
class ObjectProperties:
    """One physical configuration of a shape (SI units; CoM in the object frame)."""

    mass: float
    com_x: float
    com_y: float
    inertia_ratio: float
    contact_friction: float
    surface_friction: float
    initial_yaw: float = 0.0

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def shape_seed(seed: int, shape_name: str) -> int:
    """A stable per-shape seed: independent of Python's hash randomisation and shape order."""
    digest = hashlib.sha256(f"{seed}:{shape_name}".encode()).digest()
    return int.from_bytes(digest[:8], "little")


def sample_coms(vertices: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """`count` points drawn uniformly inside the polygon's convex hull (the paper's CoM rule),
    3 mm in from its rim and 2 mm inside the hull of the object's supports, so that it rests
    flat on them (`sim_backend.supports.com_region`; since dataset version 3)."""
    region = com_region(vertices)
    xmin, ymin, xmax, ymax = region.bounds
    coms: list[tuple[float, float]] = []
    while len(coms) < count:
        x, y = rng.uniform(xmin, xmax), rng.uniform(ymin, ymax)
        if region.contains(Point(x, y)):
            coms.append((x, y))
    return np.asarray(coms)


def draw_configurations(vertices: np.ndarray, shape_name: str, seed: int) -> list[ObjectProperties]:
    """The 200 configurations of one shape: 40 property combinations x 5 floor frictions.

    The 40 combinations are 10 CoMs x 2 side frictions x 2 (mass, inertia ratio) draws; mass is
    uniform in [50, 400] g and the inertia ratio log-uniform in [0.01, 100]. The list is shuffled
    with the seed so that its first N entries (``--configs N``) are a representative sample.
    """
    rng = np.random.default_rng(shape_seed(seed, shape_name))
    coms = sample_coms(vertices, COMS_PER_SHAPE, rng)
    log_lo, log_hi = np.log10(INERTIA_RATIO_RANGE[0]), np.log10(INERTIA_RATIO_RANGE[1])
    configs: list[ObjectProperties] = []
    for com in coms:
        for mu_c in CONTACT_FRICTIONS:
            for _ in range(COMBINATIONS_PER_SHAPE // (COMS_PER_SHAPE * len(CONTACT_FRICTIONS))):
                mass = float(rng.uniform(*MASS_RANGE_KG))
                ratio = float(10 ** rng.uniform(log_lo, log_hi))
                for mu_s in SURFACE_FRICTIONS:
                    configs.append(
                        ObjectProperties(
                            mass=round(mass, 6),
                            com_x=round(float(com[0]), 6),
                            com_y=round(float(com[1]), 6),
                            inertia_ratio=round(ratio, 6),
                            contact_friction=mu_c,
                            surface_friction=mu_s,
                            initial_yaw=round(float(rng.uniform(-np.pi, np.pi)), 6),
                        )
                    )
    order = rng.permutation(len(configs))
    return [configs[i] for i in order]

"""The evaluation's table: the dataset's pybullet push physics with exact masks (perfect
perception), optionally with other objects in the way. The only module of `pushbot.planning`
that imports pybullet."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from shapely.geometry import LineString, Polygon
from shapely.ops import unary_union

from pushbot.model.representation import centroid_displacement
from pushbot.planning.obstacles import OBSTACLE_MARGIN_M, STANDOFF_M
from pushbot.planning.planner import AffordanceMap, rotation
from pushbot.planning.trial import PUSH_LENGTH_M, View
from pushbot_base.topdown import MASK_SIZE, METRES_PER_PIXEL
from sim_backend.errors import ObstacleContactError, SimulationError
from sim_backend.geometry import rasterize_polygon, transform_points
from sim_backend.physics import PushWorld
from sim_backend.planar import DATASET_SETTINGS, SimSettings
from sim_backend.properties import ObjectProperties


class SimTable:
    """The dataset's push physics with exact masks (perfect perception).

    `others`: footprints of other objects on the table (table frame), fixed. Pushes are
    simulated where the object lies alone (the dataset's way); the object's simulated path
    during each push and the pusher's are checked against them, and a push that touches one
    ends the trial (`ObstacleContactError`): a planner must keep clear. `workspace`:
    ((x0, y0), (x1, y1)) the object must stay inside, for the planners that plan ahead.
    """

    def __init__(
        self,
        vertices: np.ndarray,
        props: ObjectProperties,
        pose: np.ndarray,
        settings: SimSettings = DATASET_SETTINGS,
        others: Sequence[np.ndarray] = (),
        workspace: tuple[tuple[float, float], tuple[float, float]] | None = None,
    ) -> None:
        self.vertices = np.asarray(vertices, dtype=float)
        self.props, self.settings = props, settings
        self.set_others(others)
        self.workspace = workspace
        self.tip_radius = settings.pusher_radius
        #: The closest the object or the pusher came to another object in any push (m).
        self.min_clearance_m = math.inf
        self.world = PushWorld(settings)
        self.world.load_object(self.vertices, props)
        self.world.set_pose(np.asarray(pose, dtype=float))
        self.world.settle()

    def observe(self) -> View:
        pose = self.world.pose()
        centre = (float(pose[0]), float(pose[1]))
        mask = rasterize_polygon(
            transform_points(self.vertices, pose), METRES_PER_PIXEL, MASK_SIZE, centre
        )
        rows, cols = np.nonzero(mask)
        x = centre[0] + (cols.mean() + 0.5 - MASK_SIZE / 2) * METRES_PER_PIXEL
        y = centre[1] - (rows.mean() + 0.5 - MASK_SIZE / 2) * METRES_PER_PIXEL
        return View(mask, centre, np.array([x, y, pose[2]]))

    def set_others(self, others: Sequence[np.ndarray]) -> None:
        """Put other objects' footprints (table frame) on the table."""
        self.others = [np.asarray(o, dtype=float) for o in others]
        self._obstacles = unary_union([Polygon(o) for o in self.others]) if others else None

    def obstacle_outlines(self) -> list[np.ndarray]:
        """The other objects' footprints (table frame)."""
        return self.others

    def blocked(
        self, starts: np.ndarray, ends: np.ndarray, turns: np.ndarray | None = None
    ) -> np.ndarray:
        """(N,) bool: the pushes that would come near another object (the rig's check, on the
        true footprints; `turns`: see `obstacles.blocked_paths`)."""
        from pushbot.planning.obstacles import blocked_paths

        if self._obstacles is None:
            return np.zeros(len(starts), bool)
        pushed = Polygon(transform_points(self.vertices, self.world.pose()))
        return blocked_paths(pushed, self._obstacles, starts, ends, STANDOFF_M, self.tip_radius,
                             OBSTACLE_MARGIN_M, turns)  # fmt: skip

    def push(self, contact: np.ndarray, normal: np.ndarray, angle: float, length: float) -> None:
        pose = self.world.pose()
        R_back = rotation(-float(pose[2]))
        # from rest at the dataset's yaw-0 pose, as the priors and the oracle's copies are:
        # an object-frame push then has one outcome, whatever the trial did before
        out = self.world.push_where_it_lies(
            R_back @ (contact - pose[:2]), R_back @ normal, angle, length,
            record_path=self._obstacles is not None,
        )  # fmt: skip
        if out.tipped:
            raise SimulationError(
                f"the object tipped over ({math.degrees(out.max_tilt):.0f}° from flat): planar "
                "pushing no longer holds"
            )
        if self._obstacles is not None:
            self._check_contact(out.path, out.pusher_start, out.pusher_end)

    def _check_contact(self, path: np.ndarray, start: np.ndarray, end: np.ndarray) -> None:
        """Refuse a push whose object (at each recorded pose) or pusher (its path, from where
        it came down) touched another object."""
        direction = (end[:2] - start[:2]) / max(float(np.linalg.norm(end[:2] - start[:2])), 1e-12)
        tool = LineString([start[:2] - STANDOFF_M * direction, end[:2]]).distance(self._obstacles)
        body = min(Polygon(transform_points(self.vertices, pose)).distance(self._obstacles)
                   for pose in path)  # fmt: skip
        nearest = min(body, tool - self.tip_radius)
        self.min_clearance_m = min(self.min_clearance_m, nearest)
        if nearest <= 0.0:
            who = "the object" if body <= tool - self.tip_radius else "the pusher"
            raise ObstacleContactError(f"{who} touched another object on the table")

    def tilt_deg(self) -> float:
        """How far the object's top is from facing up now."""
        return math.degrees(self.world.tilt())

    def true_outcomes(self, amap: AffordanceMap, view: View) -> np.ndarray:
        """What each of the map's actions really does (the oracle): centroid motion in the
        object's axes and dθ, each pushed from rest on a copy of the object."""
        pose = self.world.pose()
        offset = rotation(-float(pose[2])) @ (view.pose[:2] - pose[:2])  # centroid, object frame
        outcomes = []
        with PushWorld(self.settings) as world:
            world.load_object(self.vertices, self.props)
            for i in range(len(amap.angles)):
                out = world.push_from_rest(
                    0.0, amap.contacts[i] + offset, amap.normals[i], float(amap.angles[i]),
                    PUSH_LENGTH_M,
                )  # fmt: skip
                outcomes.append(out.delta)
        return centroid_displacement(np.asarray(outcomes), offset)

    def close(self) -> None:
        self.world.close()

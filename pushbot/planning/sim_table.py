"""The evaluation's table: the dataset's pybullet push physics with exact masks (perfect
perception). The only module of `pushbot.planning` that imports pybullet."""

from __future__ import annotations

import math

import numpy as np

from pushbot.model.representation import centroid_displacement
from pushbot.planning.planner import AffordanceMap, rotation
from pushbot.planning.trial import PUSH_LENGTH_M, View
from pushbot_base.topdown import MASK_SIZE, METRES_PER_PIXEL
from sim_backend.errors import SimulationError
from sim_backend.geometry import rasterize_polygon, transform_points
from sim_backend.physics import PushWorld
from sim_backend.planar import DATASET_SETTINGS, SimSettings
from sim_backend.properties import ObjectProperties


class SimTable:
    """The dataset's push physics with exact masks (perfect perception)."""

    def __init__(
        self,
        vertices: np.ndarray,
        props: ObjectProperties,
        pose: np.ndarray,
        settings: SimSettings = DATASET_SETTINGS,
    ) -> None:
        self.vertices = np.asarray(vertices, dtype=float)
        self.props, self.settings = props, settings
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

    def push(self, contact: np.ndarray, normal: np.ndarray, angle: float, length: float) -> None:
        pose = self.world.pose()
        R_back = rotation(-float(pose[2]))
        # from rest at the dataset's yaw-0 pose, as the priors and the oracle's copies are:
        # an object-frame push then has one outcome, whatever the trial did before
        out = self.world.push_where_it_lies(
            R_back @ (contact - pose[:2]), R_back @ normal, angle, length
        )
        if out.tipped:
            raise SimulationError(
                f"the object tipped over ({math.degrees(out.max_tilt):.0f}° from flat): planar "
                "pushing no longer holds"
            )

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

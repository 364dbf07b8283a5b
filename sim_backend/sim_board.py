"""A chessboard lying on the simulated table, for hand-eye calibration in the stand-in.

It is built from visual-only boxes (a white sheet and its black squares), so its geometry is
exact and it touches nothing.
"""

from __future__ import annotations

import math

import numpy as np

from sim_backend.bullet import p
from sim_backend.sim_scene import SimScene

SHEET_THICKNESS = 0.002
INK = 1e-4  # the squares stand this far proud of the sheet (no z-fighting)


def add_chessboard(
    scene: SimScene, cols: int, rows: int, square: float, centre: tuple[float, float], yaw: float
) -> float:
    """Lay a chessboard of `cols` x `rows` inner corners on the table; returns its top's height."""
    c = scene.client
    squares_x, squares_y = cols + 1, rows + 1
    margin = square
    half = [
        (squares_x * square) / 2 + margin,
        (squares_y * square) / 2 + margin,
        SHEET_THICKNESS / 2,
    ]
    R = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    quaternion = p.getQuaternionFromEuler([0.0, 0.0, yaw])
    with scene.lock:
        sheet = p.createVisualShape(
            p.GEOM_BOX, halfExtents=half, rgbaColor=[1, 1, 1, 1], physicsClientId=c
        )
        p.createMultiBody(
            0, -1, sheet, [centre[0], centre[1], half[2]], quaternion, physicsClientId=c
        )
        ink = p.createVisualShape(
            p.GEOM_BOX,
            halfExtents=[square / 2, square / 2, INK / 2],
            rgbaColor=[0, 0, 0, 1],
            physicsClientId=c,
        )
        for j in range(squares_y):
            for i in range(squares_x):
                if (i + j) % 2:
                    continue
                local = np.array(
                    [(i + 0.5 - squares_x / 2) * square, (j + 0.5 - squares_y / 2) * square]
                )
                x, y = np.asarray(centre) + R @ local
                p.createMultiBody(
                    0, -1, ink, [x, y, SHEET_THICKNESS + INK / 2], quaternion, physicsClientId=c
                )
    return SHEET_THICKNESS + INK


#: Where the object is set aside while the board lies on the table.
ASIDE = (2.0, 2.0, 0.0)


def lay_board_in_view(
    scene: SimScene, T_base_camera: np.ndarray, table_z: float, cols: int, rows: int, square: float
) -> float:
    """Set the object aside and lay a chessboard where the camera's optical axis meets the
    table; returns the board top's height."""
    with scene.lock:
        scene.world.set_pose(np.array(ASIDE))
    origin, axis = T_base_camera[:3, 3], T_base_camera[:3, 2]
    hit = origin + axis * ((table_z - origin[2]) / axis[2])
    return add_chessboard(scene, cols, rows, square, (hit[0], hit[1]), 0.0)

"""How far table points are from the other objects: a distance field over their outlines, for
checking thousands of predicted poses in one array lookup (the exact per-push check stays in
`obstacles`)."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

#: The field's cell (m): a point's clearance is exact to half of it.
CELL_M = 0.0025
#: How far around the obstacles the field reaches (m); beyond it a point is this far.
REACH_M = 0.25


class ClearanceMap:
    """Distances (m) from table points to the nearest of some outlines (table frame); inside an
    outline the distance is negative (down to minus one cell)."""

    def __init__(self, outlines: Sequence[np.ndarray], cell: float = CELL_M) -> None:
        self.cell = cell
        rings = [np.asarray(o, dtype=float).reshape(-1, 2) for o in outlines if len(o) >= 3]
        self.empty = not rings
        if self.empty:
            return
        everything = np.vstack(rings)
        self.origin = everything.min(axis=0) - REACH_M
        top = everything.max(axis=0) + REACH_M
        cols, rows = np.ceil((top - self.origin) / cell).astype(int) + 1
        free = np.full((rows, cols), 255, np.uint8)
        for ring in rings:
            pixels = np.round((ring - self.origin) / cell).astype(np.int32)
            cv2.fillPoly(free, [pixels.reshape(-1, 1, 2)], 0)
        # each cell's distance to the nearest obstacle cell, less half a cell (its edge)
        distance = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        field = np.minimum(distance.astype(np.float32) * cell - cell / 2, REACH_M)
        field[[0, -1], :] = REACH_M  # a point off the grid reads its border: far from all
        field[:, [0, -1]] = REACH_M
        self.field = field

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """(..., 2) table points -> (...) clearance in m (`REACH_M` where nothing is near)."""
        points = np.asarray(points, dtype=float)
        if self.empty:
            return np.full(points.shape[:-1], REACH_M)
        rows, cols = self.field.shape
        col = np.clip(np.rint((points[..., 0] - self.origin[0]) / self.cell), 0, cols - 1)
        row = np.clip(np.rint((points[..., 1] - self.origin[1]) / self.cell), 0, rows - 1)
        return self.field.ravel()[(row * cols + col).astype(np.intp)]

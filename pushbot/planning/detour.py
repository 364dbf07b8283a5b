"""How far the target is the way round the other objects: a grid of path lengths to it
(Dijkstra over 8-connected cells, scipy), so that a planner looking a few pushes ahead is not
held in front of an object between it and the target by the straight-line distance."""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

#: The grid's cell (m).
CELL_M = 0.005
#: How far around the target, the start and the objects the grid reaches (m).
MARGIN_M = 0.3
#: A cell the object's centroid cannot be in (too near another object) costs this many times
#: its length: passing there is a last resort, never impossible (the grid stays connected).
BLOCKED_COST = 20.0


class DetourMap:
    """Path lengths (m) from table points to `target` round the `outlines` grown by `grow_m`
    (about how near the object's centroid can come to them)."""

    def __init__(
        self,
        target: np.ndarray,
        start: np.ndarray,
        outlines: Sequence[np.ndarray],
        grow_m: float,
        cell: float = CELL_M,
    ) -> None:
        self.cell = cell
        self.target = np.asarray(target, dtype=float)[:2]
        rings = [np.asarray(o, dtype=float).reshape(-1, 2) for o in outlines if len(o) >= 3]
        points = np.vstack([self.target, np.asarray(start, float)[:2], *rings])
        self.origin = points.min(axis=0) - MARGIN_M
        cols, rows = np.ceil((points.max(axis=0) + MARGIN_M - self.origin) / cell).astype(int) + 1
        blocked = np.zeros((rows, cols), np.uint8)
        for ring in rings:
            pixels = np.round((ring - self.origin) / cell).astype(np.int32)
            cv2.fillPoly(blocked, [pixels.reshape(-1, 1, 2)], 1)
        grow = int(math.ceil(grow_m / cell))
        if grow > 0:
            disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * grow + 1, 2 * grow + 1))
            blocked = cv2.dilate(blocked, disc)
        cost = np.where(blocked > 0, BLOCKED_COST, 1.0).ravel()
        index = np.arange(rows * cols).reshape(rows, cols)
        sources, sinks, weights = [], [], []
        for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
            # each cell and its neighbour (dr, dc) away (dr >= 0: every pair once)
            a = index[: rows - dr, max(0, -dc) : cols - max(0, dc)]
            b = index[dr:, max(0, dc) : cols - max(0, -dc)]
            a, b = a.ravel(), b.ravel()
            sources.append(a)
            sinks.append(b)
            weights.append(math.hypot(dr, dc) * cell * (cost[a] + cost[b]) / 2)
        graph = coo_matrix((np.concatenate(weights), (np.concatenate(sources),
                            np.concatenate(sinks))), shape=(rows * cols,) * 2).tocsr()  # fmt: skip
        goal = self._cell(self.target[None])[0]
        self.lengths = dijkstra(graph, directed=False, indices=int(goal[1] * cols + goal[0]))
        self.lengths = self.lengths.reshape(rows, cols)
        self.goal = goal

    def _cell(self, points: np.ndarray) -> np.ndarray:
        rows, cols = self.lengths.shape if hasattr(self, "lengths") else (None, None)
        ij = np.round((points - self.origin) / self.cell).astype(np.int64)
        if rows is not None:
            ij = np.clip(ij, 0, [cols - 1, rows - 1])
        return ij

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """(N, 2) table points -> (N,) the distance to the target round the objects: the
        straight line plus the detour the grid finds (none where the way is clear)."""
        points = np.asarray(points, dtype=float)
        straight = np.linalg.norm(points - self.target, axis=1)
        ij = self._cell(points)
        along_grid = self.lengths[ij[:, 1], ij[:, 0]]
        d = np.abs(ij - self.goal) * self.cell
        clear_grid = d.max(axis=1) - d.min(axis=1) + math.sqrt(2) * d.min(axis=1)
        return straight + np.maximum(along_grid - clear_grid, 0.0)

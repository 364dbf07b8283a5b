"""A planner that looks further than one push: a beam search over sequences of the affordance
map's actions (motion primitives), scored by the predicted pose error, the predicted
uncertainty and the clearance from other objects; the first push of the best sequence is made
and the search runs again from the tracked pose (receding horizon).

A sequence's score is its pushes plus an estimate of the pushes still needed after it: the
expected position and heading errors (the predicted mean error and the accumulated predicted
variance) over what one good push does, in quadrature. Every predicted pose keeps the object
inside the workspace and the object's sweep and the pusher tip's path `clearance_m` from every
other object (hard constraints); closer than `comfort_m` costs extra.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pushbot.model.affordance import PUSH_LENGTH_M, make_actions
from pushbot.planning.clearance import ClearanceMap
from pushbot.planning.detour import DetourMap
from pushbot.planning.obstacles import STANDOFF_M
from pushbot.planning.planner import AffordanceMap
from sim_backend.planar import wrap_angle  # elementwise on arrays too

#: Outline points per object checked against the workspace and the other objects.
OUTLINE_POINTS = 64
#: Points along the pusher tip's path checked against the other objects.
TIP_POINTS = 5
#: Nearer than the clearance already, a push may bring the object this much nearer (m).
CLOSER_M = 0.0005
#: What one more push adds to a sequence's score (a push: the unit of `Lookahead.to_go`).
PUSH_COST = 1.0


@dataclass(frozen=True)
class LookaheadConfig:
    """The search's settings (docs/planning.md says what each changed)."""

    #: Pushes per sequence looked at.
    horizon: int = 3
    #: Sequences kept at each depth.
    beam: int = 16
    #: How much the predicted variance counts beside the squared predicted error.
    uncertainty_weight: float = 1.0
    #: Hard: the object's outline and the tip's path keep this far from other objects (m),
    #: plus `clearance_stds` of the predicted position's std.
    clearance_m: float = 0.015
    clearance_stds: float = 1.0
    #: Soft: closer than this costs up to `comfort_weight` pushes (m).
    comfort_m: float = 0.04
    comfort_weight: float = 0.5
    #: After the first push, only one action per cell of predicted outcome this big (m, deg)
    #: is looked at: the one the model is surest of.
    later_cell_m: float = 0.01
    later_cell_deg: float = 8.0
    #: Compare sequences at the horizon (or where they arrive), not by their best prefix.
    fixed_horizon: bool = True
    #: A sequence whose predicted pose is this near the target (m, deg) has arrived.
    arrive_m: float = 0.015
    arrive_deg: float = 5.0
    #: The top fraction of the map's actions whose mean effect is "one good push".
    scale_quantile: float = 0.75
    #: The tip comes down this far behind the pusher's start (m; the rig's standoff).
    standoff_m: float = STANDOFF_M
    tip_radius_m: float = 0.005


DEFAULT_LOOKAHEAD = LookaheadConfig()


@dataclass(frozen=True)
class PushSequence:
    """The best sequence found: map action indices, the predicted pose after each (table
    frame) with its accumulated std, and its score (pushes made plus pushes still needed)."""

    indices: list[int]
    poses: np.ndarray  # (k, 3)
    std: np.ndarray  # (k, 3)
    score: float


def _rotate(theta: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Turn (N, K, 2) points `v` by (N,) angles."""
    c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)


class Lookahead:
    """The search over one map: `plan(pose, target)` returns the best `PushSequence`. Optional:
    `obstacles`, `workspace` ((x0, y0), (x1, y1) the object must stay inside) and `detour`
    (the distance to the target round the other objects, in place of the straight line)."""

    def __init__(
        self,
        amap: AffordanceMap,
        config: LookaheadConfig = DEFAULT_LOOKAHEAD,
        obstacles: ClearanceMap | None = None,
        workspace: tuple[np.ndarray, np.ndarray] | None = None,
        detour: DetourMap | None = None,
    ) -> None:
        self.amap, self.config, self.detour = amap, config, detour
        self.obstacles = None if obstacles is None or obstacles.empty else obstacles
        self.workspace = None if workspace is None else np.asarray(workspace, float)
        points = amap.outline()
        step = max(1, len(points) // OUTLINE_POINTS)
        self.outline = points[::step]  # (K, 2) object frame, about the centroid
        self.radius = float(np.linalg.norm(points, axis=1).max())
        actions = make_actions(amap.contacts, amap.normals, amap.angles, PUSH_LENGTH_M)
        direction = actions.ends - actions.starts
        direction /= np.maximum(np.linalg.norm(direction, axis=1, keepdims=True), 1e-12)
        first = actions.starts - config.standoff_m * direction
        share = np.linspace(0.0, 1.0, TIP_POINTS)[None, :, None]
        self.tip = first[:, None] + share * (actions.ends - first)[:, None]  # (A, T, 2)
        self.travel = actions.ends - actions.starts  # (A, 2) the pusher's, object frame
        # how far from the centroid before the push anything checked can be (the tip's path,
        # the object carried along or moved as predicted)
        self.reach = np.maximum.reduce([
            np.linalg.norm(self.tip, axis=2).max(axis=1),
            self.radius + np.linalg.norm(self.travel, axis=1),
            self.radius + np.linalg.norm(amap.mean[:, :2], axis=1),
        ])  # fmt: skip
        self.mean, self.std = amap.mean, amap.std
        cells = np.c_[np.round(self.mean[:, :2] / config.later_cell_m),
                      np.round(np.degrees(self.mean[:, 2]) / config.later_cell_deg)]  # fmt: skip
        surest = np.argsort(np.linalg.norm(self.std, axis=1), kind="stable")
        _, first_in_cell = np.unique(cells[surest], axis=0, return_index=True)
        self.later = np.sort(surest[first_in_cell])  # the actions looked at after the first
        translation = np.linalg.norm(self.mean[:, :2], axis=1)
        turn = np.abs(self.mean[:, 2])
        q = config.scale_quantile
        self.step_m = max(float(translation[translation >= np.quantile(translation, q)].mean()),
                          1e-3)  # fmt: skip
        self.step_rad = max(float(turn[turn >= np.quantile(turn, q)].mean()), np.radians(1.0))

    def to_go(self, poses: np.ndarray, var: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Pushes still needed from (N, 3) predicted poses with (N, 3) variances."""
        w = self.config.uncertainty_weight
        if self.detour is not None:
            away = self.detour(poses[:, :2]) ** 2
        else:
            error = target[:2] - poses[:, :2]
            away = np.einsum("ij,ij->i", error, error)
        position = away + w * (var[:, 0] + var[:, 1])
        cost = position / self.step_m**2
        if len(target) > 2:
            heading = wrap_angle(target[2] - poses[:, 2])
            cost = cost + (heading**2 + w * var[:, 2]) / self.step_rad**2
        return np.sqrt(cost)

    def _arrived(self, poses: np.ndarray, target: np.ndarray) -> np.ndarray:
        near = np.linalg.norm(poses[:, :2] - target[:2], axis=1) < self.config.arrive_m
        if len(target) > 2:
            near &= np.abs(wrap_angle(poses[:, 2] - target[2])) < np.radians(self.config.arrive_deg)
        return near

    def _feasible(self, before: np.ndarray, after: np.ndarray, actions: np.ndarray,
                  spread: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """For (N, 3) poses before and after pushes `actions` (N,), with (N,) std of the
        position after: whether each keeps the hard constraints, and its comfort cost."""
        n = len(before)
        ok = np.ones(n, bool)
        penalty = np.zeros(n)
        if self.workspace is not None:
            lo, hi = self.workspace
            at_after = self._placed(after)
            ok &= np.all((at_after >= lo) & (at_after <= hi), axis=(1, 2))
        if self.obstacles is not None:
            # only pushes that start near another object need their points looked at
            near = np.flatnonzero(self.obstacles(before[:, :2]) - self.reach[actions]
                                  < self.config.comfort_m)  # fmt: skip
            if len(near):
                clear, penalty[near] = self._clear(before[near], after[near], actions[near],
                                                   spread[near])  # fmt: skip
                ok[near] &= clear
        return ok, penalty

    def _placed(self, poses: np.ndarray) -> np.ndarray:
        """(N, K, 2): the outline at (N, 3) poses."""
        n = len(poses)
        return poses[:, None, :2] + _rotate(poses[:, 2], np.broadcast_to(
            self.outline, (n, *self.outline.shape)))  # fmt: skip

    def _clear(self, before: np.ndarray, after: np.ndarray, actions: np.ndarray,
               spread: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """The obstacle part of `_feasible`, for pushes that start near another object."""
        assert self.obstacles is not None
        middle = np.c_[(before[:, :2] + after[:, :2]) / 2,
                       before[:, 2] + wrap_angle(after[:, 2] - before[:, 2]) / 2]  # fmt: skip
        tip = before[:, None, :2] + _rotate(before[:, 2], self.tip[actions])
        at_before = self._placed(before)
        # as the exact check does: the object carried the pusher's whole travel along it
        carried = at_before + _rotate(before[:, 2], self.travel[actions][:, None])
        body = np.minimum.reduce([self.obstacles(self._placed(after)).min(axis=1),
                                  self.obstacles(self._placed(middle)).min(axis=1),
                                  self.obstacles(carried).min(axis=1)])  # fmt: skip
        tool = self.obstacles(tip).min(axis=1) - self.config.tip_radius_m
        nearest = np.minimum(body, tool)
        required = self.config.clearance_m + self.config.clearance_stds * spread
        # already nearer than that (a push went further than predicted): a push that brings
        # it no nearer is allowed, to get away
        now = self.obstacles(at_before).min(axis=1)
        ok = nearest >= np.minimum(required, now - CLOSER_M)
        comfort = self.config.comfort_m
        return ok, self.config.comfort_weight * np.clip((comfort - nearest) / comfort, 0, 1)

    def plan(
        self, pose: np.ndarray, target: np.ndarray, exclude: np.ndarray | None = None
    ) -> tuple[PushSequence | None, np.ndarray]:
        """The best sequence from `pose` toward `target` ((x, y) or (x, y, θ)), none of whose
        first pushes is in `exclude` (a bool mask over the map's actions), and every action's
        best score as a first push (inf where none is feasible). None when no first push keeps
        the constraints."""
        config, target = self.config, np.asarray(target, dtype=float)
        count = len(self.mean)
        poses = np.asarray(pose, float)[None]
        var = np.zeros((1, 3))
        spent = np.zeros(1)
        first = np.full(1, -1)
        history = np.zeros((1, 0), int)
        best: tuple[float, np.ndarray] | None = None  # its score and action indices
        first_scores = np.full(count, np.inf)
        final_seen = False  # a sequence reached the horizon or the target
        for depth in range(config.horizon):
            n = len(poses)
            choices = np.arange(count) if depth == 0 else self.later
            parent = np.repeat(np.arange(n), len(choices))
            action = np.tile(choices, n)
            after, new_var = self._step(poses[parent], var[parent], action)
            spread = np.sqrt(new_var[:, 0] + new_var[:, 1]) + self.radius * np.sqrt(new_var[:, 2])
            ok, penalty = self._feasible(poses[parent], after, action, spread)
            starts = action if depth == 0 else first[parent]
            if depth == 0 and exclude is not None:
                ok &= ~exclude[action]
            if not ok.any():
                break
            idx = np.flatnonzero(ok)
            total_spent = spent[parent[idx]] + PUSH_COST + penalty[idx]
            score = total_spent + self.to_go(after[idx], new_var[idx], target)
            hist = np.c_[history[parent[idx]], action[idx]]
            # sequences are compared at the horizon, or where they arrive before it (the
            # estimate of the pushes still needed is only an estimate: a short sequence must
            # not win by leaving more of the way to it)
            final = np.full(len(idx), depth == config.horizon - 1) | self._arrived(
                after[idx], target) if config.fixed_horizon else np.ones(len(idx), bool)
            fallback = depth == 0 and not final.any()
            if fallback:  # should nothing deeper be feasible, the best first push alone
                final[:] = True
            finals = np.flatnonzero(final)
            if len(finals) and depth > 0 and not final_seen:
                first_scores = np.full(count, np.inf)  # the first pushes' fallback scores go
            np.minimum.at(first_scores, starts[idx][finals], score[finals])
            if len(finals):
                k = int(finals[np.argmin(score[finals])])
                if best is None or score[k] < best[0] or not final_seen:
                    best = (float(score[k]), hist[k])
                final_seen = final_seen or not fallback
            keep = idx[np.argsort(score)[: config.beam]]
            order = np.argsort(score)[: config.beam]
            poses, var = after[keep], new_var[keep]
            spent = total_spent[order]
            first = starts[keep]
            history = hist[order]
        if best is None:
            return None, first_scores
        poses, variances = self._replay(pose, best[1])
        return PushSequence([int(i) for i in best[1]], np.array(poses), np.sqrt(variances),
                            best[0]), first_scores  # fmt: skip

    def _step(self, poses: np.ndarray, var: np.ndarray, actions: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """(N, 3) poses and variances after map actions `actions` (N,) from `poses` with `var`:
        the predicted outcome turned into table axes, its variance likewise, and the heading's
        spread carried along by the push."""
        c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        m, sd = self.mean[actions], self.std[actions]
        dx = c * m[:, 0] - s * m[:, 1]
        dy = s * m[:, 0] + c * m[:, 1]
        after = np.c_[poses[:, 0] + dx, poses[:, 1] + dy, poses[:, 2] + m[:, 2]]
        lever = (dx**2 + dy**2) * var[:, 2]
        new_var = np.c_[var[:, 0] + (c * sd[:, 0]) ** 2 + (s * sd[:, 1]) ** 2 + lever / 2,
                        var[:, 1] + (s * sd[:, 0]) ** 2 + (c * sd[:, 1]) ** 2 + lever / 2,
                        var[:, 2] + sd[:, 2] ** 2]  # fmt: skip
        return after, new_var

    def _replay(self, pose: np.ndarray, indices: np.ndarray) -> tuple[list, list]:
        """The predicted poses and variances along a sequence of map actions."""
        poses, variances = [], []
        current, var = np.asarray(pose, float)[None], np.zeros((1, 3))
        for i in indices:
            current, var = self._step(current, var, np.array([i]))
            poses.append(current[0])
            variances.append(var[0])
        return poses, variances

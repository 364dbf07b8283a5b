"""The `physics` model: a quasi-static push model whose mechanics are identified from the priors.

Four parameters describe how a flat object answers a push in the quasi-static regime: the
pressure centre (x, y) (where the support's friction acts; the centre of mass for a uniform
support), the pusher-object friction μ_c, and the limit surface's ratio c = m_max / f_max (m).
They are fitted to an object's prior pushes by robust, batched Levenberg-Marquardt from several
starts (the best of a coarse grid), then :func:`sim_backend.quasistatic_batch.rollout` predicts
any push. The std of a prediction comes from the fit: the priors' residuals, the predicted motion
and a floor, with constants chosen on the training split (:data:`CALIBRATION`).

Frames: the object frame at the time of the priors, origin at the outline's reference point
(the mask centroid for the planner and the evaluation); outcomes are that origin's motion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hardware.errors import InvalidInputError
from sim_backend.geometry import polygon_area
from sim_backend.planar import DATASET_SETTINGS
from sim_backend.quasistatic import mean_distance
from sim_backend.quasistatic_batch import DEFAULT_STEPS, rollout

MIN_PRIORS = 3
#: Priors whose contacts all lie within this (m) of each other cannot separate the parameters.
MIN_CONTACT_SPREAD_M = 0.005
#: ... nor can priors that never moved the object (m, rad).
MIN_MOTION_M = 5e-4
MIN_TURN_RAD = math.radians(0.3)
MU_RANGE = (0.02, 3.0)
C_RANGE = (0.2, 3.0)  # times the outline's mean distance from its reference point
#: Residual scale (m) and the robust loss's knee (soft-L1, in units of that scale).
RESIDUAL_SCALE_M = 0.001
ROBUST_KNEE = 3.0
#: Weak priors on the parameters, as residuals of this weight (keeps ill-posed fits finite).
REGULARISATION = 0.3


@dataclass(frozen=True)
class StdCalibration:
    """std_k = sqrt((residual · rms_k)² + (relative · |mean_k|)² + floor_k²), per component.

    The defaults were chosen on the train split's fits of dataset version 3 (171 shards, 123,120
    test pushes) by `python scripts/calibrate_physics_std.py data/simpush_train`: there 75% of
    the errors fall within 1σ and 90% within 2σ (heavier tails than a Gaussian's 68% / 95%).
    On version 2 they were residual (1.5, 1.5, 1.25), floor (0.3 mm, 0.3 mm, 2°).
    """

    residual: tuple[float, float, float] = (1.25, 1.25, 1.5)
    relative: tuple[float, float, float] = (0.0, 0.0, 0.05)
    floor: tuple[float, float, float] = (0.001, 0.001, math.radians(0.6))


CALIBRATION = StdCalibration()


@dataclass(frozen=True)
class MechanicsFit:
    """The identified mechanics of one object, with what the fit knows of their uncertainty.

    ``cop`` (m), ``mu_contact``, ``c`` (m); ``*_std`` from the curvature of the fit's cost;
    ``residual_rms`` (3,) the priors' RMS residual (m, m, rad).
    """

    polygon: np.ndarray
    cop: np.ndarray
    mu_contact: float
    c: float
    cop_std: np.ndarray
    mu_contact_std: float
    c_std: float
    residual_rms: np.ndarray
    pusher_radius: float

    def as_dict(self) -> dict[str, float | list[float]]:
        """The identified parameters for reports, the UI and ``--json`` (SI units)."""
        return {
            "pressure_centre_m": [float(v) for v in self.cop],
            "pressure_centre_std_m": [float(v) for v in self.cop_std],
            "mu_contact": float(self.mu_contact),
            "mu_contact_std": float(self.mu_contact_std),
            "limit_surface_c_m": float(self.c),
            "limit_surface_c_std_m": float(self.c_std),
            "prior_residual_rms": [float(v) for v in self.residual_rms],
        }


def check_priors(polygon: np.ndarray, starts: np.ndarray, outcomes: np.ndarray) -> None:
    """Refuse, in one line, priors that cannot identify the object's mechanics."""
    if len(outcomes) < MIN_PRIORS:
        raise InvalidInputError(
            f"the physics model needs at least {MIN_PRIORS} prior pushes, got {len(outcomes)}"
        )
    if not np.all(np.isfinite(outcomes)) or not np.all(np.isfinite(starts)):
        raise InvalidInputError("prior pushes contain NaN or infinite values")
    if polygon_area(polygon) <= 0.0:
        raise InvalidInputError("the object's outline must be counter-clockwise with positive area")
    spread = float(np.max(np.linalg.norm(starts - starts.mean(0), axis=1)))
    if spread < MIN_CONTACT_SPREAD_M:
        raise InvalidInputError(
            f"the prior pushes all start within {spread * 1000:.1f} mm of one point: they cannot "
            "identify the object; push it at several places"
        )
    moved = (np.linalg.norm(outcomes[:, :2], axis=1) > MIN_MOTION_M) | (
        np.abs(outcomes[:, 2]) > MIN_TURN_RAD
    )
    if moved.sum() < MIN_PRIORS:
        raise InvalidInputError(
            f"only {int(moved.sum())} of {len(outcomes)} prior pushes moved the object: they "
            "cannot identify it"
        )


class _Problem:
    """The residuals of one object's priors as a function of normalised parameters
    p = (cop_x / ρ, cop_y / ρ, ln μ_c, ln(c / ρ)), for many p at once."""

    def __init__(
        self,
        polygon: np.ndarray,
        starts: np.ndarray,
        ends: np.ndarray,
        outcomes: np.ndarray,
        radius: float,
        steps: int,
    ) -> None:
        self.polygon, self.starts, self.ends = polygon, starts, ends
        self.outcomes, self.radius, self.steps = outcomes, radius, steps
        self.rho = mean_distance(polygon, (0.0, 0.0))
        self.weights = np.array([1.0, 1.0, self.rho]) / RESIDUAL_SCALE_M
        self.lower = np.array([*polygon.min(0) / self.rho, math.log(MU_RANGE[0]),
                               math.log(C_RANGE[0])])  # fmt: skip
        self.upper = np.array([*polygon.max(0) / self.rho, math.log(MU_RANGE[1]),
                               math.log(C_RANGE[1])])  # fmt: skip

    def physical(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return p[:, :2] * self.rho, np.exp(p[:, 2]), np.exp(p[:, 3]) * self.rho

    def predict(self, p: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """(K, B, 3) motions of B pushes under K parameter sets."""
        k, b = len(p), len(starts)
        cop, mu, c = self.physical(p)
        out, _ = rollout(self.polygon, np.tile(starts, (k, 1)), np.tile(ends, (k, 1)),
                         np.repeat(cop, b, 0), np.repeat(mu, b), np.repeat(c, b), self.radius,
                         self.steps)  # fmt: skip
        return out.reshape(k, b, 3)

    def residuals(self, p: np.ndarray) -> np.ndarray:
        """(K, 3m) weighted residuals of the priors, soft-L1 robustified per push, plus the
        regularisation terms (K, 4)."""
        err = (self.predict(p, self.starts, self.ends) - self.outcomes) * self.weights
        size = np.linalg.norm(err, axis=-1, keepdims=True)
        # soft-L1: a push's squared error s² counts as 2 κ² (sqrt(1 + s²/κ²) - 1)
        knee = ROBUST_KNEE
        robust_size = np.sqrt(2.0 * knee**2 * (np.sqrt(1.0 + (size / knee) ** 2) - 1.0))
        robust = np.where(size > 1e-9, robust_size / np.maximum(size, 1e-12), 1.0)
        reg = REGULARISATION * np.stack(
            [p[:, 0] / 0.5, p[:, 1] / 0.5, (p[:, 2] - math.log(0.5)) / 1.5, p[:, 3] / 0.7], 1
        )
        return np.concatenate([(err * robust).reshape(len(p), -1), reg], 1)


def _grid(problem: _Problem) -> np.ndarray:
    """Coarse starting parameter sets: pressure centres on a ring, frictions, ratios."""
    ring = [(0.0, 0.0)] + [(0.35 * math.cos(a), 0.35 * math.sin(a))
                           for a in np.linspace(0, 2 * math.pi, 8, endpoint=False)]  # fmt: skip
    sets = [(x, y, math.log(mu), math.log(k)) for x, y in ring for mu in (0.2, 0.5, 1.0)
            for k in (0.7, 1.1)]  # fmt: skip
    return np.clip(np.array(sets), problem.lower, problem.upper)


def fit_mechanics(
    polygon: np.ndarray,
    starts: np.ndarray,
    ends: np.ndarray,
    outcomes: np.ndarray,
    pusher_radius: float = DATASET_SETTINGS.pusher_radius,
    starts_kept: int = 3,
    iterations: int = 12,
    steps: int = DEFAULT_STEPS,
) -> MechanicsFit:
    """Identify the mechanics from prior pushes (object frame; ``outcomes`` (m, 3) of the
    frame's origin). Refuses priors that cannot identify the object (:func:`check_priors`)."""
    polygon = np.asarray(polygon, dtype=np.float64)
    starts = np.asarray(starts, dtype=np.float64).reshape(-1, 2)
    ends = np.asarray(ends, dtype=np.float64).reshape(-1, 2)
    outcomes = np.asarray(outcomes, dtype=np.float64).reshape(-1, 3)
    check_priors(polygon, starts, outcomes)
    problem = _Problem(polygon, starts, ends, outcomes, pusher_radius, steps)
    grid = _grid(problem)
    grid_cost = np.sum(problem.residuals(grid) ** 2, axis=1)
    p = grid[np.argsort(grid_cost)[:starts_kept]]
    p, cost, r, jac = _levenberg_marquardt(problem, p, iterations)
    best = int(np.argmin(cost))
    pb, jb, r = p[best], jac[best], r[best]
    # curvature of the cost at the optimum: Gauss-Newton covariance, scaled by the residual
    dof = max(len(r) - 4 - 4, 1)
    sigma2 = max(float(r[:-4] @ r[:-4]) / dof, 1.0)
    cov = np.linalg.pinv(jb.T @ jb) * sigma2
    p_std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    cop, mu, c = problem.physical(pb[None])
    pred = problem.predict(pb[None], starts, ends)[0]
    err = pred - outcomes
    rms_t = math.sqrt(float(np.mean(np.sum(err[:, :2] ** 2, axis=1))) / 2.0)
    rms = np.array([rms_t, rms_t, math.sqrt(float(np.mean(err[:, 2] ** 2)))])
    return MechanicsFit(
        polygon=polygon,
        cop=cop[0],
        mu_contact=float(mu[0]),
        c=float(c[0]),
        cop_std=p_std[:2] * problem.rho,
        mu_contact_std=float(mu[0] * p_std[2]),
        c_std=float(c[0] * p_std[3]),
        residual_rms=rms,
        pusher_radius=pusher_radius,
    )


def _levenberg_marquardt(
    problem: _Problem, p: np.ndarray, iterations: int, h: float = 0.01
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Batched LM over K starts with forward-difference Jacobians; returns (p, cost, r, J)."""
    k, n = p.shape
    damping = np.full(k, 1e-2)
    eye = np.eye(n)

    def evaluate(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        probes = np.concatenate([points[:, None], points[:, None] + h * eye[None]], 1)
        res = problem.residuals(probes.reshape(-1, n)).reshape(k, n + 1, -1)
        return res[:, 0], (res[:, 1:] - res[:, :1]).transpose(0, 2, 1) / h

    r, jac = evaluate(p)
    cost = np.sum(r**2, axis=1)
    for _ in range(iterations):
        jtj = np.einsum("kri,krj->kij", jac, jac)
        jtr = np.einsum("kri,kr->ki", jac, r)
        diag = np.einsum("kii->ki", jtj)
        system = jtj + damping[:, None, None] * (np.eye(n)[None] * (diag[:, None, :] + 1e-6))
        step = -np.linalg.solve(system, jtr[..., None])[..., 0]
        trial = np.clip(p + step, problem.lower, problem.upper)
        r_new, jac_new = evaluate(trial)
        cost_new = np.sum(r_new**2, axis=1)
        better = cost_new < cost
        p = np.where(better[:, None], trial, p)
        r = np.where(better[:, None], r_new, r)
        jac = np.where(better[:, None, None], jac_new, jac)
        cost = np.where(better, cost_new, cost)
        damping = np.where(better, damping / 3.0, damping * 4.0)
    return p, cost, r, jac


def predict_mechanics(
    fit: MechanicsFit,
    starts: np.ndarray,
    ends: np.ndarray,
    calibration: StdCalibration = CALIBRATION,
    steps: int = DEFAULT_STEPS,
) -> tuple[np.ndarray, np.ndarray]:
    """Mean and std (B, 3) of the pushes (object frame of the priors) under the fitted model."""
    starts = np.asarray(starts, dtype=np.float64).reshape(-1, 2)
    ends = np.asarray(ends, dtype=np.float64).reshape(-1, 2)
    mean, _ = rollout(fit.polygon, starts, ends, fit.cop, fit.mu_contact, fit.c,
                      fit.pusher_radius, steps)  # fmt: skip
    return mean, prediction_std(mean, fit.residual_rms, calibration)


def prediction_std(
    mean: np.ndarray, residual_rms: np.ndarray, calibration: StdCalibration = CALIBRATION
) -> np.ndarray:
    """The std of predictions ``mean`` (..., 3) of a fit whose priors left ``residual_rms``."""
    return np.sqrt(
        (np.asarray(calibration.residual) * residual_rms) ** 2
        + (np.asarray(calibration.relative) * np.abs(mean)) ** 2
        + np.asarray(calibration.floor) ** 2
    )

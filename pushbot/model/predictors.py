"""What the planner asks of a push predictor, and the physics predictor.

A predictor is given an object (its top-down mask, centred on the frame's origin, and its prior
pushes in that frame) and then answers for any batch of pushes with the mean and std of the mask
centroid's motion (dx, dy in the frame's axes, dθ). ``AffordancePredictor`` does it with a
trained network (:mod:`pushbot.model.affordance`), :class:`PhysicsPredictor` with the quasi-static
model identified from the priors (:mod:`pushbot.model.physics`); :mod:`pushbot.model.loader`
chooses one by name.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from calibration.outline import mask_contour
from hardware.errors import InvalidInputError
from pushbot.model.physics import (
    CALIBRATION,
    MechanicsFit,
    StdCalibration,
    fit_mechanics,
    predict_mechanics,
)
from pushbot.model.representation import mask_centroid

PHYSICS = "physics"


class Predictor(Protocol):
    """The planner's view of a model (see the module docstring for the frames)."""

    has_uncertainty: bool

    def set_object(
        self,
        mask: np.ndarray,
        metres_per_pixel: float,
        prior_starts: np.ndarray,
        prior_ends: np.ndarray,
        prior_outcomes: np.ndarray,
    ) -> None: ...

    def predict(self, starts: np.ndarray, ends: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def identified(self) -> dict[str, Any] | None:
        """The object's identified mechanics in the frame (None for a model without them)."""
        ...


class PhysicsPredictor:
    """The `physics` model behind the predictor interface: ``set_object`` fits, ``predict``
    rolls the fitted model out. Needs no checkpoint."""

    name = PHYSICS
    has_uncertainty = True

    def __init__(self, calibration: StdCalibration = CALIBRATION) -> None:
        self.fit: MechanicsFit | None = None
        self.calibration = calibration
        self._centre = np.zeros(2)

    def set_object(
        self,
        mask: np.ndarray,
        metres_per_pixel: float,
        prior_starts: np.ndarray,
        prior_ends: np.ndarray,
        prior_outcomes: np.ndarray,
    ) -> None:
        outcomes = np.asarray(prior_outcomes, dtype=float)
        if outcomes.ndim != 2 or outcomes.shape[1] != 3:
            raise InvalidInputError("priors need an (m, 3) array of (dx, dy, dθ)")
        self._centre = mask_centroid(mask, metres_per_pixel)
        polygon = mask_contour(mask, metres_per_pixel, (0.0, 0.0)) - self._centre
        self.fit = fit_mechanics(polygon, np.asarray(prior_starts, float) - self._centre,
                                 np.asarray(prior_ends, float) - self._centre,
                                 outcomes)  # fmt: skip

    def predict(self, starts: np.ndarray, ends: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.fit is None:
            raise InvalidInputError("set_object() must be called before predict()")
        return predict_mechanics(self.fit, np.asarray(starts, float) - self._centre,
                                 np.asarray(ends, float) - self._centre,
                                 self.calibration)  # fmt: skip

    def identified(self) -> dict[str, Any] | None:
        """The fitted parameters; the pressure centre in the predictor's frame (m)."""
        if self.fit is None:
            return None
        out = self.fit.as_dict()
        out["pressure_centre_m"] = [float(v) for v in self.fit.cop + self._centre]
        return out

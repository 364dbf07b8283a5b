"""The physics model's std constants: chosen on a set of predictions (a dataset's train split, or
a lab's own sessions), and written to and read from a file the predictor loads.

std_k = sqrt((residual · rms_k)² + (relative · |mean_k|)² + floor_k²) (:class:`StdCalibration`).
The constants are searched on a grid so that 60-76% of the errors fall within 1σ and 90-98%
within 2σ (push errors are heavier-tailed than a Gaussian: 68.3% and 95.4% cannot both be had),
then as near a Gaussian's as the grid allows.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from hardware.errors import InvalidInputError
from pushbot.model.physics import StdCalibration
from pushbot_base.files import atomic_write_text, strict_json

RESIDUALS = (0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 3.0)
RELATIVES = (0.0, 0.05, 0.1, 0.15, 0.2, 0.3)
TRANSLATION_FLOORS_M = (0.0003, 0.0006, 0.001, 0.0015, 0.002, 0.003)
ROTATION_FLOORS_RAD = tuple(math.radians(d) for d in (0.3, 0.6, 1.0, 1.5, 2.0, 3.0))
FORMAT = "pushbot-physics-std"


def coverage(calibration: StdCalibration, error: np.ndarray, mean: np.ndarray,
             rms: np.ndarray) -> tuple[float, float]:  # fmt: skip
    """The fractions of the (N, 3) errors within 1σ and 2σ of the std `calibration` gives."""
    std = np.sqrt((np.asarray(calibration.residual) * rms) ** 2
                  + (np.asarray(calibration.relative) * np.abs(mean)) ** 2
                  + np.asarray(calibration.floor) ** 2)  # fmt: skip
    z = np.abs(error) / std
    return float(np.mean(z <= 1)), float(np.mean(z <= 2))


def choose(error: np.ndarray, mean: np.ndarray, rms: np.ndarray) -> StdCalibration:
    """The grid's constants for (N, 3) errors, |means| and prior residual RMS (m, m, rad); x and
    y share theirs (their axes are arbitrary), θ has its own."""
    if len(error) < 10:
        raise InvalidInputError(f"{len(error)} predictions; choosing the std needs at least 10")
    parts = {"translation": (np.r_[error[:, 0], error[:, 1]], np.r_[mean[:, 0], mean[:, 1]],
                             np.r_[rms[:, 0], rms[:, 1]], TRANSLATION_FLOORS_M),
             "rotation": (error[:, 2], mean[:, 2], rms[:, 2], ROTATION_FLOORS_RAD)}  # fmt: skip
    chosen = {}
    for name, (e, m, r, floors) in parts.items():
        best: tuple[float, float, float, float] | None = None
        for a, b, g in itertools.product(RESIDUALS, RELATIVES, floors):
            z = np.abs(e) / np.sqrt((a * r) ** 2 + (b * m) ** 2 + g**2)
            w1, w2 = float(np.mean(z <= 1)), float(np.mean(z <= 2))
            outside = max(0.60 - w1, w1 - 0.76, 0) + max(0.90 - w2, w2 - 0.98, 0)
            loss = 10 * outside + (w1 - 0.683) ** 2 + (w2 - 0.954) ** 2
            if best is None or loss < best[0]:
                best = (loss, a, b, g)
        assert best is not None
        chosen[name] = best[1:]
    (ta, tb, tg), (ra, rb, rg) = chosen["translation"], chosen["rotation"]
    return StdCalibration((ta, ta, ra), (tb, tb, rb), (tg, tg, rg))


def write(path: Path, calibration: StdCalibration, about: dict[str, Any]) -> None:
    """The constants (SI) and what they were chosen on, as JSON, written whole."""
    document = {"format": FORMAT, "residual": list(calibration.residual),
                "relative": list(calibration.relative), "floor": list(calibration.floor),
                **about}  # fmt: skip
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, strict_json(document))


def read(path: Path) -> StdCalibration:
    """The constants in a file :func:`write` made; refused in one line otherwise."""
    try:
        document = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InvalidInputError(f"{path}: unreadable std file ({exc})") from None
    if not isinstance(document, dict) or document.get("format") != FORMAT:
        raise InvalidInputError(f"{path}: not a physics std file (made by `pushbot calibrate "
                                "model-std`)")  # fmt: skip
    values = []
    for key in ("residual", "relative", "floor"):
        value = document.get(key)
        if (not isinstance(value, list) or len(value) != 3
                or not all(isinstance(v, int | float) and math.isfinite(v) and v >= 0
                           for v in value)):  # fmt: skip
            raise InvalidInputError(f"{path}: {key!r} must be three finite numbers >= 0")
        values.append(tuple(float(v) for v in value))
    if not all(v > 0 for v in values[2]):
        raise InvalidInputError(f"{path}: 'floor' must be > 0 (a std of zero is no std)")
    return StdCalibration(*values)

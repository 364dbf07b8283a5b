"""`pushbot calibrate model-std --sessions`: the physics model's std constants chosen on a lab's
own sessions (the §5.4 draws' test pushes), with how well they cover sessions they were not
chosen on (leave one session out) against the constants shipped (chosen on SimPush's train
split)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hardware.errors import InvalidInputError
from pushbot.eval.session_prediction import (
    DRAWS,
    draw_predictions,
    load_models,
    polygon_centroid,
    read_sessions,
)
from pushbot.model import std_calibration
from pushbot.model.physics import CALIBRATION, StdCalibration


def _predictions(directories: list[Path], draws: int, seed: int, bar: Any
                 ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:  # fmt: skip
    """Per session: the physics model's (errors, |means|, prior residual RMS), (N, 3) each."""
    models = load_models(("physics",))
    rng = np.random.default_rng(seed)
    out = []
    for _directory, meta, pushes, views in read_sessions(directories):
        centroid = polygon_centroid(meta)
        errors, means, rms = [], [], []
        for _ in range(draws):
            draw = draw_predictions(pushes, views, centroid, models, rng)
            errors.append(draw.errors_in_axes("physics"))
            means.append(np.abs(draw.means["physics"]))
            rms.append(np.broadcast_to(draw.residual_rms["physics"], draw.means["physics"].shape))
            if bar is not None:
                bar.update(1)
        out.append((np.concatenate(errors), np.concatenate(means), np.concatenate(rms)))
    return out


def _cover(calibration: StdCalibration, parts: list) -> dict[str, float]:
    e, m, r = (np.concatenate([p[k] for p in parts]) for k in range(3))
    w1, w2 = std_calibration.coverage(calibration, e, m, r)
    return {"within_1sigma": w1, "within_2sigma": w2}


def calibrate_from_sessions(
    directories: list[Path], out: Path, draws: int = DRAWS, seed: int = 0, bar: Any = None
) -> dict[str, Any]:
    """Choose the constants on every session's test pushes and write them to `out`; the report
    gives the coverage of the shipped and of the chosen constants, in-sample and (two sessions
    or more) leave-one-session-out."""
    if not directories:
        raise InvalidInputError("no session given")
    parts = _predictions(directories, draws, seed, bar)
    everything = [np.concatenate([p[k] for p in parts]) for k in range(3)]
    chosen = std_calibration.choose(*everything)
    report: dict[str, Any] = {
        "sessions": [str(d) for d in directories], "draws": draws,
        "test_pushes": int(len(everything[0])),
        "shipped": {"constants": _constants(CALIBRATION), **_cover(CALIBRATION, parts)},
        "chosen": {"constants": _constants(chosen), **_cover(chosen, parts)},
    }  # fmt: skip
    if len(parts) >= 2:
        held: dict[str, list] = {"within_1sigma": [], "within_2sigma": []}
        shipped: dict[str, list] = {"within_1sigma": [], "within_2sigma": []}
        for i, part in enumerate(parts):
            rest = [np.concatenate([p[k] for j, p in enumerate(parts) if j != i])
                    for k in range(3)]  # fmt: skip
            for key, value in _cover(std_calibration.choose(*rest), [part]).items():
                held[key] += [value] * len(part[0])
            for key, value in _cover(CALIBRATION, [part]).items():
                shipped[key] += [value] * len(part[0])
        report["leave_one_session_out"] = {
            "chosen": {k: float(np.mean(v)) for k, v in held.items()},
            "shipped": {k: float(np.mean(v)) for k, v in shipped.items()},
        }
    std_calibration.write(out, chosen, {"chosen_on": report["sessions"], "draws": draws,
                                        "test_pushes": report["test_pushes"]})  # fmt: skip
    return report


def _constants(calibration: StdCalibration) -> dict[str, list[float]]:
    return {"residual": list(calibration.residual), "relative": list(calibration.relative),
            "floor": list(calibration.floor)}  # fmt: skip

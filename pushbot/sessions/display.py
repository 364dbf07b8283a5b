"""World-frame geometry of what a session shows (shared by the web UI and the recordings).

Everything is in the rig's base frame with the table at `table_z`: the object's outline, the
push-affordance heatmap along it, action arrows (the pusher's path) and colours for values.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from calibration.outline import mask_contour
from pushbot.planning.planner import AffordanceMap, rotation
from pushbot_base.topdown import METRES_PER_PIXEL

#: Drawn just above the table so it is not hidden in it.
LIFT_M = 0.002


def lift(xy: np.ndarray, z: float) -> np.ndarray:
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    return np.c_[xy, np.full(len(xy), z)]


def outline(mask: np.ndarray, centre: tuple[float, float], z: float) -> np.ndarray:
    """(N+1, 3) closed outline of a top-down mask."""
    polygon = mask_contour(mask, METRES_PER_PIXEL, centre)
    return lift(np.vstack([polygon, polygon[:1]]), z + LIFT_M)


@dataclass(frozen=True)
class MapGeometry:
    """The map's actions on the object at a pose: contacts, pusher paths, values."""

    contacts: np.ndarray  # (n, 3)
    starts: np.ndarray  # (n, 3)
    ends: np.ndarray  # (n, 3)
    std: np.ndarray  # (n,) predicted translation uncertainty, m


def map_geometry(amap: AffordanceMap, pose: np.ndarray, z: float) -> MapGeometry:
    R = rotation(float(pose[2]))
    contacts = pose[:2] + amap.contacts @ R.T
    c, s_ = np.cos(amap.angles), np.sin(amap.angles)  # each normal turned by its angle
    n = amap.normals
    directions = np.c_[c * n[:, 0] - s_ * n[:, 1], s_ * n[:, 0] + c * n[:, 1]]
    directions = directions @ R.T
    ends = contacts + 0.03 * directions
    starts = contacts - 0.01 * directions
    return MapGeometry(lift(contacts, z + LIFT_M), lift(starts, z + LIFT_M),
                       lift(ends, z + LIFT_M), np.linalg.norm(amap.std[:, :2], axis=1))  # fmt: skip


LEFT_OUT_RGB = (128, 128, 128)


def colours(values: np.ndarray, reverse: bool = False) -> np.ndarray:
    """uint8 (n, 3) viridis colours, low = dark (or bright with `reverse`); a non-finite value
    (an action left out: it would hit another object) is grey."""
    from matplotlib import colormaps

    v = np.asarray(values, dtype=float)
    finite = np.isfinite(v)
    lo, hi = (v[finite].min(), v[finite].max()) if finite.any() else (0.0, 1.0)
    t = np.where(finite, (v - lo) / max(hi - lo, 1e-12), 0.0)
    if reverse:
        t = 1.0 - t
    out = (colormaps["viridis"](t)[:, :3] * 255).astype(np.uint8)
    out[~finite] = LEFT_OUT_RGB
    return out


def mechanics_text(m: dict[str, Any]) -> str:
    """μ_c, c and the pressure centre's uncertainty, with their stds, on one line."""
    spread = max(m["pressure_centre_std_m"]) * 1000
    return (f"μ_c {m['mu_contact']:.2f} ± {m['mu_contact_std']:.2f} · "
            f"c {m['limit_surface_c_m'] * 1000:.0f} ± {m['limit_surface_c_std_m'] * 1000:.0f} mm"
            f" · pressure centre (purple) ± {spread:.0f} mm")  # fmt: skip


class PredictionTally:
    """How well the model predicted the pushes made so far: each push's predicted motion (the
    record's `predicted`, table axes, made before the push) against the measured one, and the
    running mean (shown in the UI and logged into the recording)."""

    def __init__(self) -> None:
        self.translation: list[float] = []  # m
        self.rotation: list[float] = []  # rad

    def add(self, record: dict[str, Any]) -> tuple[float, float] | None:
        """The push's (translation m, rotation rad) error, tallied; None without a prediction
        (a prior push) or without an outcome (an interrupted one)."""
        if "predicted" not in record or record.get("interrupted"):
            return None
        before = np.asarray(record["before_pose"], float)
        after = np.asarray(record["after_pose"], float)
        predicted = np.asarray(record["predicted"], float)
        t = float(np.linalg.norm(predicted[:2] - (after[:2] - before[:2])))
        turn = float(after[2] - before[2] - predicted[2])
        r = abs((turn + np.pi) % (2 * np.pi) - np.pi)
        self.translation.append(t)
        self.rotation.append(r)
        return t, r

    def text(self) -> str:
        """'prediction: last ... · mean ... over N pushes' (mm, degrees)."""
        if not self.translation:
            return "prediction: no predicted push yet"
        n = len(self.translation)
        last = f"{self.translation[-1] * 1000:.1f} mm / {np.degrees(self.rotation[-1]):.1f}°"
        mean = (f"{np.mean(self.translation) * 1000:.1f} mm / "
                f"{np.degrees(np.mean(self.rotation)):.1f}°")  # fmt: skip
        return f"prediction error: last {last} · mean {mean} over {n} push{'es' * (n != 1)}"

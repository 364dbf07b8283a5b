"""A finished session read back as data, read only: its completed pushes (poses before and
after, the pusher's path, the view before, the simulator's truth where recorded) and its views.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hardware.errors import InvalidInputError

#: The push kinds a session holds (collect-priors' and trial's).
KINDS = ("prior", "plan")


@dataclass(frozen=True)
class SessionPush:
    """One completed push of a session: poses (x, y, θ; table frame) before and after, the
    pusher's start and end, the view before it, and the simulator's true poses if recorded."""

    before: np.ndarray
    after: np.ndarray
    start: np.ndarray
    end: np.ndarray
    view: str
    true_before: np.ndarray | None
    true_after: np.ndarray | None
    #: where the pusher touched the object, its inward normal (table frame), the angle from it
    contact: np.ndarray | None = None
    normal: np.ndarray | None = None
    angle: float = float("nan")
    after_view: str | None = None
    kind: str = "prior"
    index: int = 0

    def outcome(self) -> np.ndarray:
        """The measured pose change in table axes: dx, dy of the centroid, dθ (wrapped)."""
        turn = (float(self.after[2] - self.before[2]) + math.pi) % (2 * math.pi) - math.pi
        return np.r_[self.after[:2] - self.before[:2], turn]

    def object_outcome(self) -> np.ndarray:
        """The measured pose change in the object's frame before the push (the outcome the
        planner and SimPush use)."""
        c, s = math.cos(self.before[2]), math.sin(self.before[2])
        dx, dy, turn = self.outcome()
        return np.array([c * dx + s * dy, -s * dx + c * dy, turn])


@dataclass(frozen=True)
class Session:
    """A session read back: its meta (session.json), its completed pushes in order, and how many
    were interrupted without an outcome (left out of `pushes`)."""

    directory: Path
    meta: dict[str, Any]
    pushes: list[SessionPush]
    interrupted: int


def read_session(directory: Path) -> Session:
    """The session's meta and its completed pushes, read only; refused in one line: not a
    session, a corrupt or unfinished log, a push started but not done (still being written,
    or interrupted without an outcome)."""
    directory = Path(directory)
    meta_path, log_path = directory / "session.json", directory / "pushes.jsonl"
    if not directory.is_dir() or not meta_path.is_file() or not log_path.is_file():
        raise InvalidInputError(f"{directory}: not a session directory (session.json and "
                                "pushes.jsonl expected)")  # fmt: skip
    try:
        meta = json.loads(meta_path.read_text())
        data = log_path.read_text()
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InvalidInputError(f"{meta_path}: unreadable ({exc})") from None
    if data and not data.endswith("\n"):
        raise InvalidInputError(f"{log_path}: its last line is unfinished: the session is still "
                                "being written (or was killed: resume it first)")  # fmt: skip
    started: dict[tuple[str, int], dict] = {}
    pushes: list[SessionPush] = []
    interrupted = 0
    for number, line in enumerate(data.splitlines(), 1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            raise InvalidInputError(f"{log_path}: line {number} is corrupt") from None
        kind = record.get("kind")
        if kind not in KINDS:
            continue
        key = (kind, int(record.get("index", -1)))
        if record.get("status") == "started":
            started[key] = record
        elif record.get("status") == "done":
            merged = {**started.pop(key, {}), **record}
            if merged.get("interrupted") or "after_pose" not in merged:
                interrupted += 1  # no measured outcome: not a push to score
                continue
            try:
                pushes.append(_push(merged, kind))
            except (KeyError, TypeError, ValueError) as exc:
                raise InvalidInputError(f"{log_path}: line {number}: a push record without a "
                                        f"readable {exc}") from None  # fmt: skip
    if started:
        raise InvalidInputError(f"{directory}: a push was started and not done (the session is "
                                "still being written, or was interrupted: resume it first)")
    return Session(directory, meta, pushes, interrupted)


def _push(merged: dict[str, Any], kind: str) -> SessionPush:
    def vector(key: str, size: int) -> np.ndarray:
        value = np.asarray(merged[key], float)
        if value.shape != (size,) or not np.isfinite(value).all():
            raise ValueError(key)
        return value

    truth = "sim_pose_before" in merged and "sim_pose_after" in merged
    return SessionPush(
        vector("before_pose", 3), vector("after_pose", 3), vector("start", 2), vector("end", 2),
        str(merged["before_view"]),
        vector("sim_pose_before", 3) if truth else None,
        vector("sim_pose_after", 3) if truth else None,
        vector("contact", 2) if "contact" in merged else None,
        vector("normal", 2) if "normal" in merged else None,
        float(merged.get("angle", float("nan"))),
        merged.get("after_view"), kind, int(merged.get("index", 0)),
    )  # fmt: skip


def load_view(directory: Path, relative: str, images: bool = False) -> dict[str, np.ndarray]:
    """A view's top-down mask, its centre (table frame) and the grid's metres per pixel, and
    with `images` its colour (H, W, 3 uint8) and depth (H, W metres) images; refused in one
    line when unreadable."""
    path = directory / relative
    try:
        with np.load(path) as data:
            mask, centre = np.asarray(data["mask_topdown"]), np.asarray(data["centre"], float)
            extra = {}
            if images:
                extra = {"colour": np.asarray(data["colour"], np.uint8),
                         "depth": np.asarray(data["depth"], np.float32)}  # fmt: skip
    except (OSError, KeyError, ValueError, EOFError) as exc:
        raise InvalidInputError(f"{path}: unreadable view ({exc})") from None
    from pushbot_base.topdown import METRES_PER_PIXEL

    return {"mask_topdown": mask, "centre": centre, "metres_per_pixel": METRES_PER_PIXEL,
            **extra}  # fmt: skip

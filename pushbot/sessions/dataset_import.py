"""`pushbot dataset import`: a rig's recorded sessions of one object as SimPush shards.

Each session becomes one shard (one object on one surface: what a SimPush configuration is).
SimPush pushes every push from one rest pose; a session's object moves between pushes, so each
push is re-expressed on the object as the session's first view saw it (the planner's and
§5.4's re-expression): the pusher's path moves with the object, the outcome is the measured
pose change in the object's frame before the push, and the mask is that first view's. The
table frame is shifted so the view's grid centre is the origin, as the SimPush masks are
centred. Properties the rig does not know (mass, CoM, frictions, inertia, tilt) are NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from calibration.outline import mask_contour
from calibration.tracking import MIN_OVERLAP, rotation_between
from hardware.errors import InvalidInputError
from pushbot.planning.trial import express_priors
from pushbot.sessions.reading import SessionPush, load_view, read_session
from pushbot_base.files import atomic_write_text, removed_if_new, strict_json
from pushbot_base.topdown import MASK_SIZE, METRES_PER_PIXEL
from sim_backend.shards import (
    COLUMNS,
    FORMAT,
    FORMAT_VERSION,
    read_manifest,
    shard_relpath,
    write_shard_file,
)

#: A training or evaluation tuple draws 30 pushes of one shard (12 priors, 18 tests).
MIN_PUSHES = 30
SPLITS = ("train", "test")
#: What the manifest says the shards are.
SOURCE = "sessions"


@dataclass(frozen=True)
class _Session:
    directory: Path
    meta: dict[str, Any]
    pushes: list[SessionPush]
    mask: np.ndarray
    centre: np.ndarray


def _read(directory: Path, drop_interrupted: bool) -> _Session:
    read = read_session(directory)
    meta, pushes = read.meta, read.pushes
    if read.interrupted and not drop_interrupted:
        raise InvalidInputError(
            f"{directory}: {read.interrupted} push(es) interrupted without an outcome; leave "
            "them out with --drop-interrupted"
        )
    if len(pushes) < MIN_PUSHES:
        raise InvalidInputError(
            f"{directory}: {len(pushes)} completed pushes; a shard needs at least "
            f"{MIN_PUSHES} (a tuple's 12 priors and 18 tests)"
        )
    views = {p.view: load_view(directory, p.view) for p in pushes}  # every view, first
    first = views[pushes[0].view]
    if first["mask_topdown"].shape != (MASK_SIZE, MASK_SIZE):
        raise InvalidInputError(
            f"{directory / pushes[0].view}: a {first['mask_topdown'].shape} mask; the grid is "
            f"{MASK_SIZE}x{MASK_SIZE}"
        )
    return _Session(Path(directory), meta, pushes, first["mask_topdown"] > 0, first["centre"])


def _check_one_object(sessions: list[_Session]) -> None:
    """Refuse sessions whose objects differ: each first mask registered (rotation about the
    centroid) onto the first session's must overlap as the tracker requires of one object."""
    first = sessions[0]
    for other in sessions[1:]:
        _, overlap = rotation_between(first.mask, other.mask)
        if overlap < MIN_OVERLAP:
            raise InvalidInputError(
                f"{other.directory}: another object than {first.directory}'s (its mask matches "
                f"by {overlap:.2f} IoU at best, one object needs {MIN_OVERLAP}); import each "
                "object with its own --name"
            )


def _shard_columns(session: _Session, name: str, split: str, index: int) -> dict[str, list]:
    """The session's pushes re-expressed on its first view, as a shard's columns."""
    reference = session.pushes[0].before
    records = [(p.before, p.start, p.end, p.after) for p in session.pushes]
    moved = express_priors(records, reference)
    shift = session.centre  # the grid's centre becomes the origin
    theta = float(reference[2])
    before = reference[:2] - shift
    packed = np.packbits(session.mask.astype(bool)).tobytes()
    cols: dict[str, list] = {column: [] for column in COLUMNS}
    nan = float("nan")
    for k, (start, end, outcome) in enumerate(
        zip(moved["starts"] - shift, moved["ends"] - shift, moved["outcomes"], strict=True)
    ):
        dx, dy, turn = session.pushes[k].object_outcome()
        contact, normal = _on_reference(session.pushes[k], reference)
        row = {
            "shape": name, "split": split, "config": index, "push": k,
            "contact_s": nan, "contact_x": contact[0] - shift[0],
            "contact_y": contact[1] - shift[1], "normal_x": normal[0], "normal_y": normal[1],
            "angle": session.pushes[k].angle,
            "pusher_start_x": start[0], "pusher_start_y": start[1],
            "pusher_end_x": end[0], "pusher_end_y": end[1],
            "pose_before_x": before[0], "pose_before_y": before[1], "pose_before_theta": theta,
            "pose_after_x": before[0] + outcome[0], "pose_after_y": before[1] + outcome[1],
            "pose_after_theta": theta + outcome[2],
            "dx": dx, "dy": dy, "dtheta": turn,
            "mask": packed,
        }  # fmt: skip
        for column in COLUMNS:
            cols[column].append(row.get(column, nan))
    return cols


def _on_reference(push: SessionPush, reference: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The push's contact point and inward normal moved onto the object at `reference` (NaN
    where the session did not record them)."""
    if push.contact is None or push.normal is None:
        return np.full(2, np.nan), np.full(2, np.nan)
    turn = float(reference[2] - push.before[2])
    c, s = math.cos(turn), math.sin(turn)
    R = np.array([[c, -s], [s, c]])
    return reference[:2] + R @ (push.contact - push.before[:2]), R @ push.normal


def _outline(session: _Session) -> list[list[float]]:
    """The first view's outline in the object's frame (origin at the mask's centroid)."""
    polygon = mask_contour(session.mask, METRES_PER_PIXEL, tuple(session.centre))
    pose = session.pushes[0].before
    c, s = math.cos(-pose[2]), math.sin(-pose[2])
    local = polygon - pose[:2]
    return np.c_[c * local[:, 0] - s * local[:, 1], s * local[:, 0] + c * local[:, 1]].tolist()


def _header(previous: dict[str, Any] | None) -> dict[str, Any]:
    if previous is not None:
        if previous.get("source") != SOURCE or previous.get("version") != FORMAT_VERSION:
            raise InvalidInputError(
                "--out holds a dataset that is not one of imported sessions of this version; "
                "import into a new directory"
            )
        return previous
    return {
        "format": FORMAT, "version": FORMAT_VERSION, "source": SOURCE,
        "changes": "pushes recorded on a rig (pushbot dataset import), re-expressed on each "
        "session's first view; properties unknown (NaN)",
        "seed": None, "settings": None,
        "mask": {"size": MASK_SIZE, "metres_per_pixel": METRES_PER_PIXEL},
        "push_length_m": None, "shapes": {}, "shards": {},
    }  # fmt: skip


def import_sessions(
    directories: list[Path],
    out: Path,
    name: str | None = None,
    split: str = "train",
    drop_interrupted: bool = False,
) -> dict[str, Any]:
    """Write the sessions in `directories` (one object) into the dataset at `out` as object
    `name` (default: the first session's directory name), one shard each; an `out` of earlier
    imports gains the object. Everything is read and checked before anything is written, and a
    new `out` is removed again if writing fails. Returns the manifest."""
    if split not in SPLITS:
        raise InvalidInputError(f"--split {split!r}: one of {', '.join(SPLITS)}")
    if not directories:
        raise InvalidInputError("no session given")
    sessions = [_read(Path(d), drop_interrupted) for d in directories]
    _check_one_object(sessions)
    name = name or sessions[0].directory.name
    if not name or "/" in name or name.startswith("."):
        raise InvalidInputError(f"--name {name!r}: a plain name, no '/'")
    out = Path(out)
    previous = read_manifest(out) if (out / "manifest.json").is_file() else None
    if previous is None and out.exists() and any(out.iterdir()):
        raise InvalidInputError(f"{out}: not empty and not a dataset; use a new --out")
    manifest = _header(previous)
    if name in manifest["shapes"]:
        raise InvalidInputError(f"{out}: holds an object named {name!r} already; use --name")
    with removed_if_new(out):
        out.mkdir(parents=True, exist_ok=True)
        manifest["shapes"][name] = {"split": split, "vertices": _outline(sessions[0]),
                                    "sessions": [str(s.directory) for s in sessions],
                                    "rig_configs": [s.meta.get("config") for s in sessions]}
        written: list[Path] = []
        try:
            for index, session in enumerate(sessions):
                relative = shard_relpath(name, index)
                written.append(out / relative)
                rows = write_shard_file(out / relative,
                                        _shard_columns(session, name, split, index))  # fmt: skip
                manifest["shards"][f"{name}/{index:03d}"] = {
                    "shape": name, "config": index, "pushes": rows, "file": relative,
                    "session": str(session.directory), "rig_config": session.meta.get("config"),
                }  # fmt: skip
            text = strict_json(manifest, indent=1)
            atomic_write_text(out / "manifest.json", text, durable=True)
        except BaseException:  # an existing dataset keeps none of this object's shards
            for path in written:
                path.unlink(missing_ok=True)
            raise
    return manifest

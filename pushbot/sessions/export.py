"""`pushbot export SESSION... --format lerobot`: recorded sessions as a dataset in LeRobot's
v2.1 layout (Parquet + JSON), one episode a session, one frame a push.

A frame holds the observation before the push (the colour and depth views as PNG images in the
row, stored as Hugging Face `datasets` images are, the top-down mask, the object's pose), the
action (the pusher's start and end, table frame, m), and what followed (the pose after, the
outcome in the object's frame; the simulator's true poses where recorded). docs/export.md gives
the schema. LeRobot itself is not a dependency: its releases pin torch < 2.11 and
rerun-sdk < 0.27, which pushbot's pins exclude, so the layout is written with pyarrow.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from hardware.errors import InvalidInputError
from pushbot.sessions.reading import Session, load_view, read_session
from pushbot_base.files import atomic_write, atomic_write_text, removed_if_new, strict_json
from pushbot_base.topdown import METRES_PER_PIXEL

FORMATS = ("lerobot",)
CODEBASE_VERSION = "v2.1"
TASK = "push the object to where the pushes take it (planar pushing, pushbot)"
DATA_PATH = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"
#: Depth is stored as 16-bit PNG in this unit (0: no return).
DEPTH_UNIT_M = 0.0001
_IMAGE = pa.struct([("bytes", pa.binary()), ("path", pa.string())])


def _png(image: np.ndarray) -> dict[str, Any]:
    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise InvalidInputError("an image could not be encoded as PNG")
    return {"bytes": data.tobytes(), "path": None}


def _depth_png(depth: np.ndarray) -> dict[str, Any]:
    valid = np.isfinite(depth) & (depth > 0)
    scaled = np.where(valid, np.round(np.where(valid, depth, 0) / DEPTH_UNIT_M), 0)
    return _png(np.clip(scaled, 0, 65535).astype(np.uint16))


def features(height: int, width: int, mask: int) -> dict[str, dict[str, Any]]:
    """The frames' columns as LeRobot's info.json names them (dtype, shape, names)."""
    vec = lambda n, names: {"dtype": "float32", "shape": [n], "names": names}  # noqa: E731
    image = lambda h, w, c: {"dtype": "image", "shape": [h, w, c],  # noqa: E731
                             "names": ["height", "width", "channel"]}  # fmt: skip
    return {
        "observation.images.colour": image(height, width, 3),
        "observation.images.depth": {**image(height, width, 1),
                                     "info": {"unit_m": DEPTH_UNIT_M, "png_bits": 16}},
        "observation.images.mask_topdown": {**image(mask, mask, 1),
                                            "info": {"metres_per_pixel": METRES_PER_PIXEL}},
        "observation.state": vec(3, ["x", "y", "theta"]),
        "action": vec(4, ["start_x", "start_y", "end_x", "end_y"]),
        "next.observation.state": vec(3, ["x", "y", "theta"]),
        "outcome.object_frame": vec(3, ["dx", "dy", "dtheta"]),
        "observation.sim_state": vec(3, ["x", "y", "theta"]),
        "next.observation.sim_state": vec(3, ["x", "y", "theta"]),
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        "frame_index": {"dtype": "int64", "shape": [1], "names": None},
        "episode_index": {"dtype": "int64", "shape": [1], "names": None},
        "index": {"dtype": "int64", "shape": [1], "names": None},
        "task_index": {"dtype": "int64", "shape": [1], "names": None},
    }  # fmt: skip


def _episode_table(session: Session, episode: int, first_index: int) -> pa.Table:
    views = {p.view: load_view(session.directory, p.view, images=True) for p in session.pushes}
    nan3 = [float("nan")] * 3
    rows: dict[str, list] = {name: [] for name in features(1, 1, 1)}
    for k, push in enumerate(session.pushes):
        view = views[push.view]
        rows["observation.images.colour"].append(_png(view["colour"][..., ::-1]))  # BGR
        rows["observation.images.depth"].append(_depth_png(view["depth"]))
        rows["observation.images.mask_topdown"].append(
            _png((view["mask_topdown"] > 0).astype(np.uint8) * 255))
        rows["observation.state"].append(push.before.tolist())
        rows["action"].append([*push.start, *push.end])
        rows["next.observation.state"].append(push.after.tolist())
        rows["outcome.object_frame"].append(push.object_outcome().tolist())
        rows["observation.sim_state"].append(
            nan3 if push.true_before is None else push.true_before.tolist())
        rows["next.observation.sim_state"].append(
            nan3 if push.true_after is None else push.true_after.tolist())
        rows["timestamp"].append(float(k))  # one push a "second": pushes are discrete steps
        rows["frame_index"].append(k)
        rows["episode_index"].append(episode)
        rows["index"].append(first_index + k)
        rows["task_index"].append(0)
    specs = features(1, 1, 1)
    table = pa.table({name: pa.array(values, type=_arrow_type(specs[name]))
                      for name, values in rows.items()})  # fmt: skip
    # the column types as Hugging Face `datasets` reads them (images decode as images)
    hf = {"info": {"features": {name: _hf_feature(spec) for name, spec in specs.items()}}}
    return table.replace_schema_metadata({"huggingface": json.dumps(hf)})


def _hf_feature(spec: dict[str, Any]) -> dict[str, Any]:
    if spec["dtype"] == "image":
        return {"_type": "Image"}
    value = {"dtype": spec["dtype"], "_type": "Value"}
    if spec["shape"] == [1]:
        return value
    return {"feature": value, "length": spec["shape"][0], "_type": "Sequence"}


def _arrow_type(spec: dict[str, Any]) -> pa.DataType:
    if spec["dtype"] == "image":
        return _IMAGE
    if spec["dtype"] == "float32":
        return pa.float32() if spec["shape"] == [1] else pa.list_(pa.float32(), spec["shape"][0])
    return pa.int64()


def export_sessions(directories: list[Path], out: Path, fmt: str = "lerobot",
                    bar: Any = None) -> dict[str, Any]:  # fmt: skip
    """Write the sessions as episodes of one dataset in `out` (new or empty); every session is
    read and checked first, and `out` is removed again if writing fails. Returns info.json."""
    if fmt not in FORMATS:
        raise InvalidInputError(f"--format {fmt!r}: one of {', '.join(FORMATS)}")
    if not directories:
        raise InvalidInputError("no session given")
    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise InvalidInputError(f"{out}: exists and is not empty; export into a new directory")
    sessions = [read_session(Path(d)) for d in directories]
    for session in sessions:
        if not session.pushes:
            raise InvalidInputError(f"{session.directory}: no completed push to export")
        for push in session.pushes:  # every view readable, before anything is written
            load_view(session.directory, push.view, images=True)
    first = load_view(sessions[0].directory, sessions[0].pushes[0].view, images=True)
    height, width = first["colour"].shape[:2]
    frames = 0
    with removed_if_new(out):
        (out / "meta").mkdir(parents=True, exist_ok=True)
        episodes = []
        for episode, session in enumerate(sessions):
            table = _episode_table(session, episode, frames)
            path = out / DATA_PATH.format(episode_chunk=episode // 1000, episode_index=episode)
            path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write(path, lambda tmp, t=table: pq.write_table(t, tmp, compression="zstd"))
            episodes.append({"episode_index": episode, "tasks": [TASK],
                             "length": table.num_rows, "session": str(session.directory),
                             "rig_config": session.meta.get("config")})  # fmt: skip
            frames += table.num_rows
            if bar is not None:
                bar.update(1)
        info = {
            "codebase_version": CODEBASE_VERSION, "robot_type": "pushbot",
            "total_episodes": len(sessions), "total_frames": frames, "total_tasks": 1,
            "total_videos": 0, "total_chunks": (len(sessions) - 1) // 1000 + 1,
            "chunks_size": 1000, "fps": 1, "splits": {"train": f"0:{len(sessions)}"},
            "data_path": DATA_PATH, "video_path": None,
            "features": features(height, width, first["mask_topdown"].shape[0]),
        }  # fmt: skip
        lines = lambda items: "".join(strict_json(i, indent=None) + "\n" for i in items)  # noqa: E731
        atomic_write_text(out / "meta" / "episodes.jsonl", lines(episodes))
        atomic_write_text(out / "meta" / "tasks.jsonl", lines([{"task_index": 0, "task": TASK}]))
        atomic_write_text(out / "meta" / "info.json", strict_json(info))
    return info

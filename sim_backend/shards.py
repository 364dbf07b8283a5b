"""Reading a SimPush dataset (the manifest, shards, packed masks) without the simulator: what
training and evaluation need, and `pushbot dataset info`."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pushbot_base.files import atomic_write
from pushbot_base.topdown import MASK_SIZE
from sim_backend.errors import DatasetError
from sim_backend.planar import TIPPED_RAD

FORMAT = "pushbot-simpush"
#: 2: pushes on the tip stops (no push tips) and each push's largest tilt recorded.
#: 3: the simulator of issue 27 (what `VERSION_CHANGES` says).
FORMAT_VERSION = 3
#: What each format version changed, written into the manifest.
VERSION_CHANGES = {
    2: "tip stops, so that no push tips the object; max_tilt recorded per push",
    3: "supports at the footprint's hull corners (at 0.3 of an interior one's load) plus 9 "
    "equal-area centres on a stiffer floor (sink 3 um), so every CoM rests flat on them; the "
    "CoM drawn 2 mm inside the supports' hull too; the solver's yaw-inertia ratio held at 1 "
    "(the drawn ratio is recorded and has no effect on any outcome; quasi-static pushing does "
    "not depend on it)",
}


#: A shard's columns, in order (one row a push).
COLUMNS: tuple[str, ...] = (
    "shape",
    "split",
    "config",
    "push",
    "contact_s",
    "contact_x",
    "contact_y",
    "normal_x",
    "normal_y",
    "angle",
    "pusher_start_x",
    "pusher_start_y",
    "pusher_end_x",
    "pusher_end_y",
    "pose_before_x",
    "pose_before_y",
    "pose_before_theta",
    "pose_after_x",
    "pose_after_y",
    "pose_after_theta",
    "com_before_x",
    "com_before_y",
    "com_before_z",
    "com_after_x",
    "com_after_y",
    "com_after_z",
    "dx",
    "dy",
    "dtheta",
    "mass",
    "com_x",
    "com_y",
    "inertia_ratio",
    "contact_friction",
    "surface_friction",
    "max_tilt",
    "mask",
)
_INT_COLUMNS = {"config": pa.int16(), "push": pa.int16()}
_STR_COLUMNS = {"shape", "split"}




def write_shard_file(path: Path, cols: dict[str, Any]) -> int:
    """A shard's columns (:data:`COLUMNS`, one list or array each) written whole or not at all;
    returns its number of pushes."""
    arrays = {}
    for name in COLUMNS:
        if name in _INT_COLUMNS:
            arrays[name] = pa.array(cols[name], type=_INT_COLUMNS[name])
        elif name in _STR_COLUMNS:
            arrays[name] = pa.array(cols[name], type=pa.string())
        elif name == "mask":
            arrays[name] = pa.array(cols[name], type=pa.binary())
        else:
            arrays[name] = pa.array(np.asarray(cols[name], dtype=np.float64))
    table = pa.table(arrays)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda tmp: pq.write_table(table, tmp, compression="zstd"), durable=True)
    return table.num_rows


def shard_relpath(shape_name: str, config_index: int) -> str:
    return f"shards/{shape_name}/{config_index:03d}.parquet"


def pack_mask(mask: np.ndarray) -> bytes:
    return np.packbits(mask.astype(bool)).tobytes()


def unpack_mask(blob: bytes, size: int = MASK_SIZE) -> np.ndarray:
    bits = np.unpackbits(np.frombuffer(blob, dtype=np.uint8))[: size * size]
    return bits.reshape(size, size)


def read_manifest(directory: Path) -> dict[str, Any]:
    path = Path(directory) / "manifest.json"
    if not path.is_file():
        raise DatasetError(f"{directory}: not a pushbot dataset (no manifest.json)")
    try:
        manifest = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise DatasetError(f"{path}: unreadable manifest ({err})") from err
    if manifest.get("format") != FORMAT:
        raise DatasetError(f"{path}: not a {FORMAT} manifest")
    return manifest


def dataset_info(directory: Path) -> dict[str, Any]:
    """Counts, shapes, configurations, mean |translation| and |rotation|, disk size."""
    directory = Path(directory)
    manifest = read_manifest(directory)
    shards = manifest.get("shards", {})
    translations: list[np.ndarray] = []
    rotations: list[np.ndarray] = []
    tilts: list[np.ndarray] = []
    per_shape: dict[str, int] = {}
    for entry in shards.values():
        path = directory / entry["file"]
        try:
            shard = pq.ParquetFile(path)
            recorded = "max_tilt" in shard.schema_arrow.names  # format 2 on
            t = shard.read(columns=["dx", "dy", "dtheta"] + (["max_tilt"] if recorded else []))
        except (OSError, pa.ArrowInvalid) as err:
            raise DatasetError(f"{path}: unreadable shard ({err})") from err
        dx, dy, dth = (t.column(c).to_numpy() for c in ("dx", "dy", "dtheta"))
        tilts.append(t.column("max_tilt").to_numpy() if recorded else np.full(len(dx), np.nan))
        translations.append(np.hypot(dx, dy))
        rotations.append(np.abs(dth))
        per_shape[entry["shape"]] = per_shape.get(entry["shape"], 0) + 1
    tilt = np.concatenate(tilts) if tilts else np.zeros(0)
    known = not np.isnan(tilt).any()  # no tilt is recorded in format 1
    trans = np.concatenate(translations) if translations else np.zeros(0)
    rot = np.concatenate(rotations) if rotations else np.zeros(0)
    size = sum(f.stat().st_size for f in directory.rglob("*") if f.is_file())
    return {
        "directory": str(directory),
        "pushes": int(trans.size),
        "shards": len(shards),
        "shapes": len(per_shape),
        "shape_names": sorted(per_shape),
        "configurations": len(shards),
        "configurations_per_shape": per_shape,
        "mean_translation_mm": float(trans.mean() * 1000) if trans.size else 0.0,
        "mean_rotation_deg": float(np.degrees(rot.mean())) if rot.size else 0.0,
        # pushes that tilted the object past 10° (None: unknown)
        "tipped_pushes": int(np.sum(tilt > TIPPED_RAD)) if known else None,
        "max_tilt_deg": float(np.degrees(tilt.max())) if known and tilt.size else None,
        "disk_bytes": int(size),
        "seed": manifest.get("seed"),
    }


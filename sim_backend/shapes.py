"""The SimPush shape library (69 flat extruded outlines) and user polygon files.

The library lives in ``sim_backend/data/shapes.json``, written by ``scripts/make_shapes.py``:
``{"version": 1, "thickness_m": float, "shapes": [{"name", "split", "planning_test",
"vertices": [[x, y], ...]}, ...]}``. Vertices are metres in the object frame (origin at the area
centroid for library shapes), counter-clockwise.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hardware.errors import InvalidInputError
from sim_backend.geometry import (
    convex_split,
    is_convex,
    polygon_area,
    principal_extents,
    validate_polygon,
)

SPLITS: tuple[str, ...] = ("train", "test", "user")
_LIBRARY_RESOURCE = "data/shapes.json"
_POLYGON_FILE_KEYS = frozenset({"name", "vertices"})


@dataclass(frozen=True)
class Shape:
    """A planar outline: ``vertices`` (N, 2) in metres, object frame, CCW, simple.

    The vertices are validated on construction and stored as a read-only float64 array.
    Equality and hashing use ``name``, ``split`` and ``planning_test`` only.
    """

    name: str
    vertices: np.ndarray = field(compare=False, repr=False)
    split: str = "user"
    planning_test: bool = False

    def __post_init__(self) -> None:
        if self.split not in SPLITS:
            raise InvalidInputError(
                f"shape {self.name!r}: split must be one of {', '.join(SPLITS)}, got {self.split!r}"
            )
        v = validate_polygon(self.name, self.vertices).copy()
        v.setflags(write=False)
        object.__setattr__(self, "vertices", v)

    @functools.cached_property
    def area(self) -> float:
        """Area in m²."""
        return polygon_area(self.vertices)

    @functools.cached_property
    def is_convex(self) -> bool:
        """True when no interior angle exceeds 180°."""
        return is_convex(self.vertices)

    @functools.cached_property
    def extent(self) -> tuple[float, float]:
        """``(short, long)`` sides in m of the minimum-area bounding rectangle."""
        return principal_extents(self.vertices)

    @functools.cached_property
    def convex_pieces(self) -> tuple[np.ndarray, ...]:
        """Exact convex split (see :func:`sim_backend.geometry.convex_split`), read-only arrays."""
        pieces = tuple(convex_split(self.vertices))
        for p in pieces:
            p.setflags(write=False)
        return pieces


@functools.lru_cache(maxsize=1)
def _library_document() -> dict[str, Any]:
    """The parsed shapes.json (cached)."""
    text = resources.files("sim_backend").joinpath(_LIBRARY_RESOURCE).read_text(encoding="utf-8")
    doc = json.loads(text)
    if doc.get("version") != 1:
        raise InvalidInputError(
            f"sim_backend/{_LIBRARY_RESOURCE}: unsupported version {doc.get('version')!r}"
        )
    return doc


@functools.lru_cache(maxsize=1)
def _library() -> dict[str, Shape]:
    shapes: dict[str, Shape] = {}
    for entry in _library_document()["shapes"]:
        shape = Shape(
            name=entry["name"],
            vertices=np.asarray(entry["vertices"], dtype=np.float64),
            split=entry["split"],
            planning_test=bool(entry["planning_test"]),
        )
        if shape.name in shapes:
            raise InvalidInputError(f"sim_backend/{_LIBRARY_RESOURCE}: duplicate {shape.name!r}")
        shapes[shape.name] = shape
    return shapes


#: Extrusion height of every library shape, metres.
SHAPE_THICKNESS_M: float = float(_library_document()["thickness_m"])


def load_library() -> dict[str, Shape]:
    """All library shapes by name, in file order (a fresh dict over cached, immutable shapes)."""
    return dict(_library())


def get_shape(name: str) -> Shape:
    """The library shape called ``name``; :class:`InvalidInputError` lists the valid names."""
    library = _library()
    try:
        return library[name]
    except KeyError:
        raise InvalidInputError(
            f"unknown shape {name!r}; valid names: {', '.join(library)}"
        ) from None


def select_shapes(spec: str) -> list[Shape]:
    """Shapes for ``spec``: "all", "train", "test", "planning" or "NAME,NAME,..." (in order)."""
    library = _library()
    key = spec.strip()
    if key == "all":
        return list(library.values())
    if key in ("train", "test"):
        return [s for s in library.values() if s.split == key]
    if key == "planning":
        return [s for s in library.values() if s.planning_test]
    names = [n.strip() for n in key.split(",")]
    if not key or any(not n for n in names):
        raise InvalidInputError(
            f"shape selection {spec!r}: expected all, train, test, planning or NAME,NAME,..."
        )
    selected: list[Shape] = []
    for name in names:
        shape = get_shape(name)
        if shape not in selected:
            selected.append(shape)
    return selected


def load_polygon_file(path: str | Path) -> Shape:
    """Read a user polygon from JSON (``.json``) or YAML (``.yaml``/``.yml``).

    The file holds exactly ``name`` (str) and ``vertices`` (list of [x, y] in metres, object
    frame, CCW, simple; concave allowed), or is the ``object.json`` of ``pushbot perceive``,
    whose ``outline`` holds them (a perceived object's twin). Problems raise
    :class:`InvalidInputError` (or its subclass :class:`InvalidPolygonError`) naming the file
    and the reason.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in (".json", ".yaml", ".yml"):
        raise InvalidInputError(
            f"{p}: unsupported polygon file type {p.suffix!r}; use .json or .yaml"
        )
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidInputError(f"{p}: cannot read polygon file ({exc})") from None
    try:
        data = json.loads(text) if suffix == ".json" else yaml.safe_load(text)
    except json.JSONDecodeError as exc:
        raise InvalidInputError(f"{p}: malformed JSON ({exc})") from None
    except yaml.YAMLError as exc:
        reason = " ".join(str(exc).split())
        raise InvalidInputError(f"{p}: malformed YAML ({reason})") from None
    if not isinstance(data, dict):
        raise InvalidInputError(
            f"{p}: expected a mapping with keys 'name' and 'vertices', got {type(data).__name__}"
        )
    if "outline" in data and "vertices" not in data:  # `pushbot perceive`'s object.json
        data = data["outline"]
        if not isinstance(data, dict) or data.get("frame") != "object":
            raise InvalidInputError(f"{p}: 'outline' must hold name, frame: object, vertices")
        data = {k: v for k, v in data.items() if k != "frame"}
    unknown = sorted(str(k) for k in data if k not in _POLYGON_FILE_KEYS)
    if unknown:
        raise InvalidInputError(
            f"{p}: unknown key(s) {', '.join(map(repr, unknown))}; allowed: 'name', 'vertices'"
        )
    missing = sorted(_POLYGON_FILE_KEYS - set(data))
    if missing:
        raise InvalidInputError(f"{p}: missing key(s) {', '.join(map(repr, missing))}")
    name = data["name"]
    if not isinstance(name, str) or not name.strip():
        raise InvalidInputError(f"{p}: key 'name' must be a non-empty string, got {name!r}")
    raw = data["vertices"]
    if not isinstance(raw, list) or not all(
        isinstance(pt, list)
        and len(pt) == 2
        and all(isinstance(c, int | float) and not isinstance(c, bool) for c in pt)
        for pt in raw
    ):
        raise InvalidInputError(
            f"{p}: key 'vertices' must be a list of [x, y] number pairs in metres"
        )
    vertices = validate_polygon(name, np.asarray(raw, dtype=np.float64), source=str(p))
    return Shape(name=name, vertices=vertices, split="user")


def shapes_with_polygons(spec: str | None, polygons: list[Path], default: str) -> list[Shape]:
    """The library shapes of `spec` and then those of the polygon files. Without a `spec`:
    `default`'s shapes, or none when polygon files are given."""
    loaded = [load_polygon_file(p) for p in polygons]
    chosen = spec if spec is not None else (None if loaded else default)
    return (select_shapes(chosen) if chosen else []) + loaded

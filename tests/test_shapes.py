"""Tests for sim_backend.shapes: the 69-shape library and user polygon files."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon

from hardware.errors import InvalidInputError
from sim_backend.errors import InvalidPolygonError
from sim_backend.geometry import (
    convex_split,
    is_convex,
    polygon_area,
    polygon_centroid,
    rasterize_polygon,
    transform_points,
    validate_polygon,
)
from sim_backend.shapes import (
    SHAPE_THICKNESS_M,
    Shape,
    get_shape,
    load_library,
    load_polygon_file,
    select_shapes,
)

ROOT = Path(__file__).resolve().parent.parent
LIBRARY = load_library()
ALL = list(LIBRARY.values())


def _load_make_shapes():
    spec = importlib.util.spec_from_file_location(
        "make_shapes", ROOT / "scripts" / "make_shapes.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# --------------------------------------------------------------------------- the library


def test_library_counts_and_split() -> None:
    assert len(LIBRARY) == 69
    assert sum(s.split == "train" for s in ALL) == 57
    assert sum(s.split == "test" for s in ALL) == 12
    planning = [s for s in ALL if s.planning_test]
    assert len(planning) == 10
    assert all(s.split == "test" for s in planning)


def test_library_mixes_convex_and_concave() -> None:
    convex = sum(s.is_convex for s in ALL)
    assert convex == 40
    assert len(ALL) - convex == 29
    for split in ("train", "test"):
        flags = {s.is_convex for s in ALL if s.split == split}
        assert flags == {True, False}, split


def test_library_spans_the_paper_size_range() -> None:
    shorts = np.array([s.extent[0] for s in ALL])
    longs = np.array([s.extent[1] for s in ALL])
    smallest = min(ALL, key=lambda s: s.area)
    biggest = max(ALL, key=lambda s: s.area)
    np.testing.assert_allclose(smallest.extent, (0.035, 0.06), atol=5e-4)
    np.testing.assert_allclose(biggest.extent, (0.17, 0.20), atol=5e-4)
    assert shorts.min() == pytest.approx(0.035, abs=5e-4)
    assert longs.min() == pytest.approx(0.06, abs=5e-4)
    assert shorts.max() == pytest.approx(0.17, abs=5e-4)
    assert longs.max() == pytest.approx(0.20, abs=5e-4)


def test_planning_shapes_include_long_narrow_and_concave() -> None:
    planning = select_shapes("planning")
    aspect = [s.extent[1] / s.extent[0] for s in planning]
    assert max(aspect) >= 3.0  # e.g. the 18 x 5 cm bar
    assert sum(not s.is_convex for s in planning) >= 4
    assert any(s.name.startswith("l_shape") and s.extent[1] / s.extent[0] >= 2 for s in planning)


def test_names_are_unique_and_descriptive() -> None:
    names = list(LIBRARY)
    assert len(set(names)) == len(names)
    for name in names:
        assert name == name.strip().lower() and "," not in name and " " not in name


@pytest.mark.parametrize("shape", ALL, ids=[s.name for s in ALL])
def test_every_library_shape_is_valid_and_splits_exactly(shape: Shape) -> None:
    v = shape.vertices
    np.testing.assert_array_equal(validate_polygon(shape.name, v), v)
    assert polygon_area(v) > 0  # CCW
    np.testing.assert_allclose(polygon_centroid(v), [0.0, 0.0], atol=1e-4)  # area centroid
    np.testing.assert_allclose(v, np.round(v, 4), atol=1e-12)  # 0.1 mm grid
    assert len(v) <= 32
    pieces = convex_split(v)
    assert 1 <= len(pieces) <= 8
    assert (len(pieces) == 1) == shape.is_convex
    poly = Polygon(v)
    assert sum(polygon_area(p) for p in pieces) == pytest.approx(shape.area, rel=1e-9)
    polys = [Polygon(p) for p in pieces]
    for i, p in enumerate(pieces):
        assert is_convex(p)
        for q in polys[i + 1 :]:
            assert polys[i].intersection(q).area <= 1e-12
    assert shapely.union_all(polys).symmetric_difference(poly).area <= 1e-9 * poly.area
    assert len(shape.convex_pieces) == len(pieces)


@pytest.mark.parametrize("shape", ALL, ids=[s.name for s in ALL])
def test_library_masks_have_the_polygon_area(shape: Shape) -> None:
    mpp = 0.001
    world = transform_points(shape.vertices, (0.004, -0.007, 0.3))
    mask = rasterize_polygon(world, mpp)
    assert mask.sum() * mpp**2 == pytest.approx(shape.area, rel=0.02)


def test_thickness_is_shared_and_from_the_json() -> None:
    doc = json.loads((ROOT / "sim_backend" / "data" / "shapes.json").read_text())
    assert SHAPE_THICKNESS_M == doc["thickness_m"] == pytest.approx(0.02)
    assert all("thickness_m" not in s for s in doc["shapes"])
    assert set(doc["shapes"][0]) == {"name", "split", "planning_test", "vertices"}


def test_json_is_what_the_generator_writes(tmp_path: Path) -> None:
    make_shapes = _load_make_shapes()
    out = tmp_path / "shapes.json"
    assert make_shapes.main(["--out", str(out)]) == 0
    assert out.read_text() == (ROOT / "sim_backend" / "data" / "shapes.json").read_text()


def test_shapes_are_immutable_and_compare_by_name() -> None:
    shape = get_shape("l_shape_12x9")
    with pytest.raises(ValueError):
        shape.vertices[0, 0] = 1.0
    with pytest.raises(AttributeError):
        shape.name = "other"  # type: ignore[misc]
    assert shape == get_shape("l_shape_12x9")
    assert len({shape, get_shape("l_shape_12x9")}) == 1
    assert load_library() is not load_library()  # callers cannot corrupt the cache
    assert load_library()["l_shape_12x9"] is shape


def test_shape_constructor_validates() -> None:
    with pytest.raises(InvalidPolygonError, match="clockwise"):
        Shape("cw", np.array([[0, 0], [0, 0.1], [0.1, 0.1], [0.1, 0]], dtype=float))
    with pytest.raises(InvalidInputError, match="split"):
        Shape("sq", np.array([[0, 0], [0.1, 0], [0.1, 0.1], [0, 0.1]], dtype=float), split="dev")


# --------------------------------------------------------------------------- lookup


def test_get_shape_unknown_lists_valid_names() -> None:
    assert get_shape("rect_10x8").name == "rect_10x8"
    with pytest.raises(InvalidInputError) as info:
        get_shape("rect_99x99")
    assert "rect_99x99" in str(info.value)
    assert "rect_10x8" in str(info.value) and "crescent_14x8" in str(info.value)


def test_select_shapes_keywords_and_lists() -> None:
    assert len(select_shapes("all")) == 69
    assert len(select_shapes("train")) == 57
    assert len(select_shapes("test")) == 12
    assert len(select_shapes("planning")) == 10
    assert [s.name for s in select_shapes(" t_shape_12x10, rect_10x8 ,t_shape_12x10")] == [
        "t_shape_12x10",
        "rect_10x8",
    ]


@pytest.mark.parametrize("spec", ["", "rect_10x8,", "bogus", "rect_10x8,,star5_12"])
def test_select_shapes_refuses_bad_specs(spec: str) -> None:
    with pytest.raises(InvalidInputError):
        select_shapes(spec)


# --------------------------------------------------------------------------- polygon files

L_VERTS = [[-0.04, -0.03], [0.08, -0.03], [0.08, 0.01], [0.0, 0.01], [0.0, 0.06], [-0.04, 0.06]]


def test_load_polygon_file_json(tmp_path: Path) -> None:
    path = tmp_path / "ell.json"
    path.write_text(json.dumps({"name": "my_l", "vertices": L_VERTS}))
    shape = load_polygon_file(path)
    assert shape.name == "my_l" and shape.split == "user" and not shape.planning_test
    np.testing.assert_allclose(shape.vertices, L_VERTS)
    assert not shape.is_convex
    assert shape.extent == pytest.approx((0.09, 0.12))


def test_load_polygon_file_yaml(tmp_path: Path) -> None:
    path = tmp_path / "ell.yaml"
    lines = ["name: my_l", "vertices:"] + [f"  - [{x}, {y}]" for x, y in L_VERTS]
    path.write_text("\n".join(lines) + "\n")
    shape = load_polygon_file(str(path))
    np.testing.assert_allclose(shape.vertices, L_VERTS)
    assert shape.area == pytest.approx(0.12 * 0.04 + 0.04 * 0.05)
    yml = tmp_path / "ell.yml"
    yml.write_text("{name: tri, vertices: [[0, 0], [0.1, 0], [0, 0.07]]}\n")
    assert load_polygon_file(yml).is_convex


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("filename", "text", "error", "reason"),
    [
        (
            "bowtie.yaml",
            "name: bowtie\nvertices: [[0, 0], [0.1, 0.08], [0.1, 0], [0, 0.08]]\n",
            InvalidPolygonError,
            "intersects itself",
        ),
        (
            "two.json",
            '{"name": "two", "vertices": [[0, 0], [0.1, 0]]}',
            InvalidPolygonError,
            "at least 3 vertices",
        ),
        (
            "cw.yaml",
            "name: cw\nvertices: [[0, 0], [0, 0.08], [0.1, 0.08], [0.1, 0]]\n",
            InvalidPolygonError,
            "clockwise",
        ),
        (
            "big.yaml",
            "name: big\nvertices: [[0, 0], [0.6, 0], [0.6, 0.1], [0, 0.1]]\n",
            InvalidPolygonError,
            "huge",
        ),
        (
            "small.yaml",
            "name: small\nvertices: [[0, 0], [0.009, 0], [0.009, 0.009], [0, 0.009]]\n",
            InvalidPolygonError,
            "degenerate",
        ),
        (
            "missing.yaml",
            "name: nothing\n",
            InvalidInputError,
            "missing key(s) 'vertices'",
        ),
        (
            "unknown.yaml",
            "name: x\nvertices: [[0, 0], [0.1, 0], [0, 0.07]]\ncolour: red\n",
            InvalidInputError,
            "unknown key(s) 'colour'",
        ),
        (
            "broken.yaml",
            "name: [unclosed\nvertices: [[0, 0]\n",
            InvalidInputError,
            "malformed YAML",
        ),
        ("broken.json", '{"name": "x", ', InvalidInputError, "malformed JSON"),
        ("list.yaml", "- 1\n- 2\n", InvalidInputError, "expected a mapping"),
        (
            "strings.yaml",
            "name: s\nvertices: [[a, 0], [0.1, 0], [0, 0.07]]\n",
            InvalidInputError,
            "list of [x, y] number pairs",
        ),
        (
            "noname.yaml",
            "name: 3\nvertices: [[0, 0], [0.1, 0], [0, 0.07]]\n",
            InvalidInputError,
            "non-empty string",
        ),
        ("poly.txt", "name: x\n", InvalidInputError, "unsupported polygon file type"),
    ],
)
def test_load_polygon_file_refusals(
    tmp_path: Path, filename: str, text: str, error: type[Exception], reason: str
) -> None:
    path = _write(tmp_path, filename, text)
    with pytest.raises(error) as info:
        load_polygon_file(path)
    message = str(info.value)
    assert reason in message
    assert str(path) in message
    assert "\n" not in message


def test_load_polygon_file_unreadable(tmp_path: Path) -> None:
    path = tmp_path / "absent.yaml"
    with pytest.raises(InvalidInputError, match="cannot read polygon file") as info:
        load_polygon_file(path)
    assert str(path) in str(info.value)

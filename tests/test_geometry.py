"""Tests for sim_backend.geometry: areas, perimeter sampling, validation, convex split, masks."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Point, Polygon
from support import examples

from hardware.errors import InvalidInputError
from pushbot_base.topdown import pixel_to_world, world_to_pixel
from sim_backend.errors import InvalidPolygonError
from sim_backend.geometry import (
    convex_split,
    is_convex,
    perimeter_length,
    perimeter_point,
    perimeter_points,
    polygon_area,
    polygon_centroid,
    principal_extents,
    rasterize_polygon,
    transform_points,
    validate_polygon,
)

SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
# L shape, 12 x 9 cm, arms 4 cm thick.
L_SHAPE = np.array([[0.0, 0.0], [0.12, 0.0], [0.12, 0.04], [0.04, 0.04], [0.04, 0.09], [0.0, 0.09]])
BOW_TIE = np.array([[0.0, 0.0], [0.1, 0.08], [0.1, 0.0], [0.0, 0.08]])


def rect(w: float, h: float, cx: float = 0.0, cy: float = 0.0) -> np.ndarray:
    return np.array(
        [
            [cx - w / 2, cy - h / 2],
            [cx + w / 2, cy - h / 2],
            [cx + w / 2, cy + h / 2],
            [cx - w / 2, cy + h / 2],
        ]
    )


@st.composite
def star_polygons(draw: st.DrawFn) -> np.ndarray:
    """Random simple CCW star-shaped polygons (often concave) about the origin."""
    n = draw(st.integers(min_value=4, max_value=24))
    # Angular gaps below pi keep the origin inside, so the polygon is simple and CCW.
    gaps = draw(st.lists(st.floats(0.5, 1.0), min_size=n, max_size=n))
    radii = draw(st.lists(st.floats(0.02, 0.09), min_size=n, max_size=n))
    angles = np.cumsum(gaps) / np.sum(gaps) * 2 * np.pi
    r = np.asarray(radii)
    return np.round(np.stack([r * np.cos(angles), r * np.sin(angles)], axis=1), 6)


# --------------------------------------------------------------------------- basic measures


def test_area_sign_follows_orientation() -> None:
    assert polygon_area(SQUARE) == pytest.approx(1.0)
    assert polygon_area(SQUARE[::-1]) == pytest.approx(-1.0)
    assert polygon_area(L_SHAPE) == pytest.approx(0.12 * 0.04 + 0.04 * 0.05)


def test_centroid_of_l_shape() -> None:
    # Unit L: 2x1 bar (centroid (1, 0.5), area 2) plus 1x1 block (centroid (0.5, 1.5), area 1).
    unit_l = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], dtype=float)
    np.testing.assert_allclose(polygon_centroid(unit_l), [2.5 / 3, 2.5 / 3])
    np.testing.assert_allclose(polygon_centroid(unit_l[::-1]), [2.5 / 3, 2.5 / 3])


@given(star_polygons(), st.floats(-100, 100), st.floats(-100, 100))
def test_centroid_matches_shapely_and_follows_translation(
    v: np.ndarray, dx: float, dy: float
) -> None:
    poly = Polygon(v)
    np.testing.assert_allclose(polygon_centroid(v), [poly.centroid.x, poly.centroid.y], atol=1e-9)
    moved = v + [dx, dy]
    np.testing.assert_allclose(polygon_centroid(moved), polygon_centroid(v) + [dx, dy], atol=1e-8)


def test_perimeter_length() -> None:
    assert perimeter_length(SQUARE) == pytest.approx(4.0)
    assert perimeter_length(L_SHAPE) == pytest.approx(2 * (0.12 + 0.09))


def test_principal_extents_of_rotated_rectangle() -> None:
    v = transform_points(rect(0.14, 0.07), (0.3, -0.2, 0.7))
    short, long = principal_extents(v)
    assert short == pytest.approx(0.07)
    assert long == pytest.approx(0.14)


def test_is_convex() -> None:
    assert is_convex(SQUARE)
    assert not is_convex(SQUARE[::-1])  # clockwise
    assert not is_convex(L_SHAPE)
    # A pentagram turns left at every vertex but is not simple.
    t = np.pi / 2 + np.arange(5) * 4 * np.pi / 5
    assert not is_convex(np.stack([np.cos(t), np.sin(t)], axis=1))
    # Collinear vertices are allowed in a convex polygon.
    assert is_convex([[0, 0], [0.5, 0], [1, 0], [1, 1], [0, 1]])


# --------------------------------------------------------------------------- perimeter


def test_perimeter_point_at_zero_is_vertex_zero_with_inward_normal() -> None:
    point, normal = perimeter_point(L_SHAPE, 0.0)
    np.testing.assert_array_equal(point, L_SHAPE[0])
    np.testing.assert_allclose(normal, [0.0, 1.0])  # first edge runs +x; inside is +y


def test_perimeter_point_positions_on_a_square() -> None:
    p, n = perimeter_point(SQUARE, 0.125)
    np.testing.assert_allclose(p, [0.5, 0.0])
    np.testing.assert_allclose(n, [0.0, 1.0])
    p, n = perimeter_point(SQUARE, 0.25)  # exactly at vertex 1: the outgoing edge counts
    np.testing.assert_allclose(p, [1.0, 0.0])
    np.testing.assert_allclose(n, [-1.0, 0.0])
    p, n = perimeter_point(SQUARE, 0.9)
    np.testing.assert_allclose(p, [0.0, 0.4])
    np.testing.assert_allclose(n, [1.0, 0.0])


@pytest.mark.parametrize("s", [-0.01, 1.0, 1.5, math.nan])
def test_perimeter_point_refuses_s_outside_unit_interval(s: float) -> None:
    with pytest.raises(ValueError, match=r"\[0, 1\)"):
        perimeter_point(SQUARE, s)


@given(star_polygons())
def test_perimeter_points_lie_on_outline_with_inward_normals(v: np.ndarray) -> None:
    poly = Polygon(v)
    lengths = np.linalg.norm(np.roll(v, -1, axis=0) - v, axis=1)
    s = (np.cumsum(lengths) - lengths / 2) / lengths.sum()  # edge midpoints
    points, normals = perimeter_points(v, s)
    np.testing.assert_allclose(points, (v + np.roll(v, -1, axis=0)) / 2, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0)
    for p, n in zip(points, normals, strict=True):
        assert poly.exterior.distance(Point(p)) < 1e-12
        # Step inward by a tiny fraction of the local edge scale.
        assert poly.contains(Point(p + 1e-7 * n)), (p, n)
        assert not poly.contains(Point(p - 1e-7 * n)), (p, n)


# --------------------------------------------------------------------------- poses


def test_transform_points_rotates_then_translates() -> None:
    out = transform_points([[1.0, 0.0], [0.0, 2.0]], (0.5, -1.0, np.pi / 2))
    np.testing.assert_allclose(out, [[0.5, 0.0], [-1.5, -1.0]], atol=1e-12)
    single = transform_points(np.array([1.0, 0.0]), (0.0, 0.0, np.pi))
    assert single.shape == (2,)
    np.testing.assert_allclose(single, [-1.0, 0.0], atol=1e-12)


@given(st.floats(-1, 1), st.floats(-1, 1), st.floats(-np.pi, np.pi))
def test_transform_points_preserves_area_and_moves_centroid(x: float, y: float, th: float) -> None:
    out = transform_points(L_SHAPE, (x, y, th))
    assert polygon_area(out) == pytest.approx(polygon_area(L_SHAPE), rel=1e-9)
    c = polygon_centroid(L_SHAPE)
    np.testing.assert_allclose(polygon_centroid(out), transform_points(c, (x, y, th)), atol=1e-9)


# --------------------------------------------------------------------------- validation


def test_validate_polygon_accepts_and_returns_float_array() -> None:
    out = validate_polygon("l", L_SHAPE.tolist())
    assert out.dtype == np.float64 and out.shape == (6, 2)
    np.testing.assert_array_equal(out, L_SHAPE)


def test_validate_polygon_takes_any_table_top_size() -> None:
    for name, w, h in (("smallest", 0.01, 0.01), ("largest", 0.50, 0.30),  # 1 cm², 50 cm long
                       ("long and thin", 0.30, 0.004)):  # fmt: skip
        out = validate_polygon(name, rect(w, h))  # accepted as it is, not refused or altered
        np.testing.assert_array_equal(out, rect(w, h))
        assert polygon_area(out) == pytest.approx(w * h, rel=1e-9), name


@pytest.mark.parametrize(
    ("vertices", "reason"),
    [
        (BOW_TIE, "intersects itself"),
        ([[0.0, 0.0], [0.1, 0.0]], "at least 3 vertices"),
        (rect(0.1, 0.08)[::-1], "clockwise"),
        (rect(0.51, 0.10), "huge: 51.0 cm long, over 50 cm"),
        (rect(0.009, 0.009), "degenerate: area 0.81 cm² is under 1 cm²"),
        (rect(0.10, 0.0009), "degenerate"),  # a sliver
        ([[0.0, 0.0], [0.1, 0.0], [np.nan, 0.05]], "non-finite"),
        ([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]], "shape"),
        ([[0.0, 0.0], [0.1, 0.0], [0.1, 0.08], [0.0, 0.08], [0.0, 0.0]], "repeated vertex"),
        ([[0.0, 0.0], [0.05, 0.0], [0.1, 0.0]], "intersects itself"),  # degenerate, zero area
        ([["a", 0.0], [0.1, 0.0], [0.0, 0.1]], "not an array of numbers"),
    ],
)
def test_validate_polygon_refusals_name_the_reason(vertices: object, reason: str) -> None:
    with pytest.raises(InvalidPolygonError) as info:
        validate_polygon("bad_one", vertices, source="some/file.yaml")
    message = str(info.value)
    assert reason in message
    assert "bad_one" in message and "some/file.yaml" in message
    assert "\n" not in message
    assert isinstance(info.value, InvalidInputError)


def test_validate_polygon_size_message_gives_cm() -> None:
    with pytest.raises(InvalidPolygonError, match=r"huge: 60\.0 cm long"):
        validate_polygon("big", rect(0.60, 0.10))


# --------------------------------------------------------------------------- convex split


def assert_exact_convex_split(v: np.ndarray, pieces: list[np.ndarray]) -> None:
    poly = Polygon(v)
    total = sum(polygon_area(p) for p in pieces)
    assert total == pytest.approx(polygon_area(v), rel=1e-9)
    shapes = [Polygon(p) for p in pieces]
    for p in pieces:
        assert polygon_area(p) > 0.0
        assert is_convex(p), p
    for i in range(len(shapes)):
        for j in range(i + 1, len(shapes)):
            assert shapes[i].intersection(shapes[j]).area <= 1e-12 * poly.area
    union = shapely.union_all(shapes)
    assert union.symmetric_difference(poly).area <= 1e-9 * poly.area


def test_convex_split_of_convex_polygon_is_itself() -> None:
    pieces = convex_split(SQUARE)
    assert len(pieces) == 1
    np.testing.assert_array_equal(pieces[0], SQUARE)


def test_convex_split_of_l_shape_is_two_pieces() -> None:
    pieces = convex_split(L_SHAPE)
    assert len(pieces) == 2
    assert_exact_convex_split(L_SHAPE, pieces)


def test_convex_split_of_star_is_small() -> None:
    t = np.pi / 2 + np.arange(10) * np.pi / 5
    r = np.where(np.arange(10) % 2 == 0, 0.06, 0.025)
    star = np.stack([r * np.cos(t), r * np.sin(t)], axis=1)
    pieces = convex_split(star)
    assert len(pieces) <= 6
    assert_exact_convex_split(star, pieces)


def test_convex_split_refuses_clockwise_and_self_intersecting() -> None:
    with pytest.raises(InvalidPolygonError):
        convex_split(L_SHAPE[::-1])
    with pytest.raises(InvalidPolygonError):
        convex_split(BOW_TIE)


@settings(max_examples=examples(60), deadline=None)
@given(star_polygons())
def test_convex_split_is_exact_on_random_polygons(v: np.ndarray) -> None:
    pieces = convex_split(v)
    assert_exact_convex_split(v, pieces)
    # Every diagonal Hertel-Mehlhorn keeps is needed at a reflex vertex: at most 2 r + 1 pieces.
    prev = v - np.roll(v, 1, axis=0)
    nxt = np.roll(v, -1, axis=0) - v
    reflex = int(np.sum(prev[:, 0] * nxt[:, 1] - prev[:, 1] * nxt[:, 0] < 0))
    assert len(pieces) <= 2 * reflex + 1


# --------------------------------------------------------------------------- pixels and masks


def test_pixel_world_mapping() -> None:
    mpp, size = 0.002, 224
    # Pixel (0, 0) is the top-left: most negative x, most positive y.
    np.testing.assert_allclose(
        pixel_to_world([0, 0], mpp, size), [(-size / 2 + 0.5) * mpp, (size / 2 - 0.5) * mpp]
    )
    np.testing.assert_allclose(world_to_pixel([0.0, 0.0], mpp, size), [111.5, 111.5])
    np.testing.assert_allclose(
        world_to_pixel([0.5, 0.25], mpp, size, center=(0.5, 0.25)), [111.5, 111.5]
    )
    rc = np.array([[3, 7], [200, 15.25]])
    np.testing.assert_allclose(
        world_to_pixel(pixel_to_world(rc, mpp, size, (1, 2)), mpp, size, (1, 2)), rc
    )


def test_rasterize_orientation_row_zero_is_plus_y() -> None:
    mpp, size = 0.002, 224
    up = rasterize_polygon(rect(0.04, 0.04, cy=0.12), mpp, size)
    rows, cols = np.nonzero(up)
    assert rows.max() < size // 2  # shifted to +y: upper rows only
    assert abs(cols.mean() - (size - 1) / 2) < 0.01
    right = rasterize_polygon(rect(0.04, 0.04, cx=0.12), mpp, size)
    rows, cols = np.nonzero(right)
    assert cols.min() > size // 2  # shifted to +x: right columns only
    # A strip along the top edge of the field of view fills row 0.
    half = size / 2 * mpp
    top = rasterize_polygon(rect(0.1, 0.01, cy=half - 0.005), mpp, size)
    assert top[0].any() and not top[-1].any()


def test_rasterize_centre_argument_shifts_the_view() -> None:
    v = rect(0.06, 0.04, cx=1.0, cy=-2.0)
    a = rasterize_polygon(v, 0.002, 224, center=(1.0, -2.0))
    b = rasterize_polygon(rect(0.06, 0.04), 0.002, 224)
    np.testing.assert_array_equal(a, b)
    assert a.dtype == np.uint8 and set(np.unique(a)) == {0, 1}


@given(star_polygons(), st.floats(-0.05, 0.05), st.floats(-0.05, 0.05), st.floats(-3.14, 3.14))
@settings(max_examples=examples(40), deadline=None)
def test_rasterize_matches_point_in_polygon_at_pixel_centres(
    v: np.ndarray, x: float, y: float, th: float
) -> None:
    mpp, size = 0.4 / 224, 224
    world = transform_points(v, (x, y, th))
    mask = rasterize_polygon(world, mpp, size)
    rr, cc = np.mgrid[0:size, 0:size]
    centres = pixel_to_world(np.stack([rr, cc], axis=-1), mpp, size)
    poly = Polygon(world)
    inside = shapely.contains_xy(poly, centres[..., 0], centres[..., 1])
    near = shapely.distance(poly.exterior, shapely.points(centres[..., 0], centres[..., 1])) < 1e-9
    disagree = (mask.astype(bool) != inside) & ~near
    assert not disagree.any()


def test_rasterized_area_matches_polygon_area() -> None:
    mpp = 0.001
    for pose in [(0.0, 0.0, 0.0), (0.013, -0.021, 0.4), (-0.03, 0.02, 2.5)]:
        world = transform_points(L_SHAPE - polygon_centroid(L_SHAPE), pose)
        mask = rasterize_polygon(world, mpp)
        assert mask.sum() * mpp**2 == pytest.approx(polygon_area(L_SHAPE), rel=0.02)


def test_rasterize_outside_view_is_empty() -> None:
    assert not rasterize_polygon(rect(0.05, 0.05, cx=1.0), 0.001).any()


def test_convex_split_with_collinear_vertices_is_exact() -> None:
    # Extra vertices on the L's edges (one beside the reflex corner): still 2 exact pieces.
    v = np.array(
        [
            [0.0, 0.0],
            [0.06, 0.0],
            [0.12, 0.0],
            [0.12, 0.04],
            [0.08, 0.04],
            [0.04, 0.04],
            [0.04, 0.065],
            [0.04, 0.09],
            [0.0, 0.09],
            [0.0, 0.045],
        ]
    )
    pieces = convex_split(v)
    assert len(pieces) == 2
    assert_exact_convex_split(v, pieces)
    t = np.pi / 2 + np.arange(10) * np.pi / 5
    r = np.where(np.arange(10) % 2 == 0, 0.06, 0.025)
    star = np.stack([r * np.cos(t), r * np.sin(t)], axis=1)
    assert_exact_convex_split(star, convex_split(star))

"""The simulated instance set (`sim_backend.instance_scenes`), rendered by real pybullet: the
same per seed, every kind drawn, and labels that agree with the depth and the geometry."""

from __future__ import annotations

import itertools
import math

import cv2
import numpy as np
import pytest
import shapely
from PIL import Image

from hardware.errors import InvalidInputError
from sim_backend.instance_scenes import (
    INTRINSICS,
    KINDS,
    MIN_PART_DELTA_E,
    PAIR_KINDS,
    TABLE_RGB,
    InstanceScene,
    far_from_table,
    instance_set,
    lab,
    main,
    make_scene,
)

SEEDS = range(60)
BRIDGE_Z = 0.0025  # the depth threshold a bridge must fall under (m)


@pytest.fixture(scope="module")
def scenes() -> list[InstanceScene]:
    return list(instance_set(SEEDS))


def _z(scene: InstanceScene) -> np.ndarray:
    return scene.points_world()[..., 2]


def test_the_same_seed_gives_the_same_scene() -> None:
    a, b, other = make_scene(7), make_scene(7), make_scene(8)
    for name in ("colour", "depth", "labels", "T_world_camera"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.kinds == b.kinds and a.workspace == b.workspace and a.pairs == b.pairs
    assert not np.array_equal(a.labels, other.labels)
    with pytest.raises(InvalidInputError, match="non-negative"):
        make_scene(-1)


@pytest.mark.slow
def test_the_frames_are_a_primesense_over_a_table(scenes: list[InstanceScene]) -> None:
    for scene in scenes:
        k = scene.intrinsics
        assert k == INTRINSICS and (k.fx, k.cx, k.cy) == (525.0, 319.5, 239.5)
        assert scene.colour.shape == (480, 640, 3) and scene.colour.dtype == np.uint8
        assert scene.depth.shape == (480, 640) and scene.depth.dtype == np.float32
        assert scene.labels.shape == (480, 640) and scene.labels.dtype == np.int32
        assert 0.002 < np.mean(scene.depth == 0) < 0.01  # 0.5 % dropout
        height = scene.T_world_camera[2, 3]
        tilt = math.degrees(math.acos(-scene.T_world_camera[2, 2]))  # optical axis vs down
        assert 0.45 - 1e-9 <= height <= 0.75 + 1e-9 and tilt <= 12.0 + 1e-6
        assert scene.table in TABLE_RGB
    assert {s.table for s in scenes} == set(TABLE_RGB)


@pytest.mark.slow
def test_every_kind_appears_and_every_instance_is_seen(scenes: list[InstanceScene]) -> None:
    kinds = [kind for s in scenes for kind in s.kinds.values()]
    assert set(kinds) == set(KINDS)
    assert kinds.count("touching_same_height") <= 0.10 * len(kinds)
    for scene in scenes:
        assert 1 <= len(scene.kinds) <= 5
        assert set(np.unique(scene.labels)) == {0, *scene.kinds}  # each instance visible
        for instance in scene.kinds:
            assert np.count_nonzero(scene.labels == instance) >= 100
        paired = [i for i, kind in scene.kinds.items() if kind in PAIR_KINDS]
        assert sorted(i for pair in scene.pairs for i in pair) == paired


@pytest.mark.slow
def test_the_table_is_at_z_0(scenes: list[InstanceScene]) -> None:
    for scene in scenes:
        z = _z(scene)[(scene.labels == 0) & (scene.depth > 0)]
        assert abs(np.median(z)) < 0.0005, scene.seed
        assert np.percentile(np.abs(z), 99.9) < 0.004, scene.seed  # noise: 0.56 mm at 0.75 m


@pytest.mark.slow
def test_labelled_pixels_lie_on_their_object(scenes: list[InstanceScene]) -> None:
    """Each instance's pixels back-project into its footprint, between the table and its top;
    a box's are mostly on its top; no table pixel lies inside an upright footprint."""
    for scene in scenes:
        points = scene.points_world()
        seen = scene.depth > 0
        for instance, parts in scene.parts.items():
            where = f"seed {scene.seed} instance {instance} ({scene.kinds[instance]})"
            xyz = points[(scene.labels == instance) & seen]
            footprint = shapely.union_all([part.footprint for part in parts])
            assert shapely.contains_xy(footprint.buffer(0.003), xyz[:, 0], xyz[:, 1]).all(), where
            top = max(part.top for part in parts)
            assert xyz[:, 2].min() > -0.004 and xyz[:, 2].max() < top + 0.004, where
            if scene.kinds[instance] == "box":
                assert np.mean(np.abs(xyz[:, 2] - top) < 0.003) > 0.6, where
            for part in parts:
                if part.shape != "lying_cylinder":  # one can see under a lying cylinder's sides
                    table = points[(scene.labels == 0) & seen]
                    inside = shapely.contains_xy(part.footprint.buffer(-0.003), table[:, 0],
                                                 table[:, 1])  # fmt: skip
                    assert not inside.any(), where


@pytest.mark.slow
def test_touching_pairs_share_a_boundary(scenes: list[InstanceScene]) -> None:
    pairs = 0
    for scene in scenes:
        for a, b in scene.pairs:
            pairs += 1
            grown = cv2.dilate((scene.labels == a).astype(np.uint8), np.ones((3, 3), np.uint8))
            shared = np.count_nonzero((grown > 0) & (scene.labels == b))
            line = scene.parts[b][0].shape == "box"  # else a cylinder touching at one line
            assert shared >= (20 if line else 5), scene.seed
            fa, fb = (shapely.union_all([q.footprint for q in scene.parts[i]]) for i in (a, b))
            assert fa.distance(fb) <= 0.001 + 1e-9 and fa.intersection(fb).area < 1e-8
            ta, tb = (max(q.top for q in scene.parts[i]) for i in (a, b))
            if scene.kinds[a] == "touching_pair":
                assert abs(ta - tb) >= 0.015 - 1e-9
            else:
                assert abs(ta - tb) <= 0.003 + 1e-9
            ca, cb = scene.parts[a][0].rgb, scene.parts[b][0].rgb
            assert np.linalg.norm(lab(ca) - lab(cb)) >= MIN_PART_DELTA_E
    assert pairs >= 5


@pytest.mark.slow
def test_a_depth_broken_object_keeps_its_bridge(scenes: list[InstanceScene]) -> None:
    """The bridge's pixels are the object's and lie under the 2.5 mm depth threshold."""
    found = 0
    for scene in scenes:
        points = scene.points_world()
        for instance, kind in scene.kinds.items():
            if kind != "depth_broken":
                continue
            found += 1
            (bridge,) = [q for q in scene.parts[instance] if q.role == "bridge"]
            assert 0.001 - 1e-9 <= bridge.top <= 0.002 + 1e-9
            assert all(q.top > 0.0075 for q in scene.parts[instance] if q.role != "bridge")
            on_bridge = shapely.contains_xy(bridge.footprint.buffer(-0.0005), points[..., 0],
                                            points[..., 1])  # fmt: skip
            low = (scene.labels == instance) & on_bridge & (points[..., 2] < BRIDGE_Z)
            assert np.count_nonzero(low) >= 30, scene.seed
            # the parts join only through the bridge
            arms = [q.footprint for q in scene.parts[instance] if q.role != "bridge"]
            assert shapely.union_all(arms).geom_type == "MultiPolygon"
            assert shapely.union_all([*arms, bridge.footprint]).geom_type == "Polygon"
    assert found >= 5


@pytest.mark.slow
def test_the_kinds_are_what_they_say(scenes: list[InstanceScene]) -> None:
    for scene in scenes:
        table = TABLE_RGB[scene.table]
        for instance, kind in scene.kinds.items():
            parts = scene.parts[instance]
            tops = {q.role: q.top for q in parts}
            assert all(far_from_table(q.rgb, table) for q in parts)
            if kind in ("box", "cylinder"):
                assert 0.02 - 1e-9 <= parts[0].top <= 0.08 + 1e-9
            elif kind == "thin_handle":
                handle = next(q for q in parts if q.role == "handle")
                rectangle = handle.footprint.minimum_rotated_rectangle.exterior.coords
                sides = sorted(math.dist(u, v) for u, v in itertools.pairwise(rectangle))
                assert 0.006 - 1e-9 <= sides[0] <= 0.012 + 1e-9
                assert 0.008 - 1e-9 <= tops["handle"] <= 0.02 + 1e-9
                assert 0.03 - 1e-9 <= tops["head"] <= 0.05 + 1e-9
            elif kind == "notched":
                (body,) = parts
                assert body.footprint.convex_hull.area - body.footprint.area > 1e-4
            elif kind == "multi_height":
                assert 0.015 - 1e-9 <= tops["block"] - tops["plate"] <= 0.04 + 1e-9
            elif kind == "two_colour":
                head, handle = (next(q for q in parts if q.role == r) for r in ("head", "handle"))
                assert head.top - handle.top >= 0.015 - 1e-9
                assert np.linalg.norm(lab(head.rgb) - lab(handle.rgb)) >= MIN_PART_DELTA_E
            if kind not in ("two_colour", "thin_handle", "multi_height"):
                assert len({q.rgb for q in parts}) == 1  # one colour


@pytest.mark.slow
def test_objects_keep_apart_and_inside_the_workspace(scenes: list[InstanceScene]) -> None:
    for scene in scenes:
        shapes = {i: shapely.union_all([q.footprint for q in parts])
                  for i, parts in scene.parts.items()}  # fmt: skip
        paired = {frozenset(pair) for pair in scene.pairs}
        for a, b in itertools.combinations(shapes, 2):
            if frozenset((a, b)) not in paired:
                assert shapes[a].distance(shapes[b]) >= 0.01 - 1e-9, scene.seed
        x0, x1, y0, y1 = scene.workspace
        inner = shapely.box(x0 + 0.03, y0 + 0.03, x1 - 0.03, y1 - 0.03)
        assert all(shape.within(inner) for shape in shapes.values())
        assert x1 - x0 <= 0.672 and y1 - y0 <= 0.672  # perception's 224 x 3 mm grid


def test_the_montage_command(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "scenes.png"
    assert main(["--seeds", "0", "3", "--out", str(out), "--columns", "2"]) == 0
    image = np.asarray(Image.open(out))
    assert image.shape == (2 * 240, 2 * 320, 3)
    assert "3 scenes" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exit_:
        main(["--help"])
    assert exit_.value.code == 0
    assert "--seeds 0 12 --out /tmp/scenes.png" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exit_:
        main(["--seeds", "4", "4", "--out", str(out)])
    assert exit_.value.code == 2
    assert main(["--seeds", "0", "1", "--out", str(tmp_path / "no" / "dir.png")]) == 2
    assert not (tmp_path / "no").exists()

"""Issue 27's targets: the simulator against independent references.

The quasi-static outcome at every yaw-inertia ratio with the CoM off-centre, every configuration
at rest, no hidden state, supports that carry every drawn CoM, and the dataset's version.
"""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest
from shapely.geometry import MultiPoint, Point
from support import cli

from pushbot.bench import sim_reference as ref
from sim_backend import quasistatic
from sim_backend.planar import DATASET_SETTINGS, LEGACY_SETTINGS
from sim_backend.properties import draw_configurations
from sim_backend.shapes import get_shape, load_library
from sim_backend.shards import FORMAT_VERSION
from sim_backend.supports import COM_MARGIN, MAX_SUPPORTS, com_region, support_layout

#: The issue's target against the quasi-static reference (mean over the cases).
TARGET_MM, TARGET_DEG = 1.0, 1.5


def _mean(row: dict, names: tuple[str, ...], key: str) -> float:
    sets = [v[key] for k, v in row["sets"].items() if k.split(" ")[0] in names]
    return float(np.mean(sets))


@pytest.mark.slow
def test_outcomes_agree_with_the_quasistatic_reference_at_every_inertia_ratio():
    """The issue's pushes (long edge, and bench sim's on the short edge), centred and with the
    CoM off-centre, at both ends of the drawn ratio range and at 1: within the target, and the
    same at every ratio (the drawn ratio no longer reaches the solver). The held-out pushes are
    a guard at their measured level (docs/simulator.md states their miss)."""
    result = ref.reference_agreement(DATASET_SETTINGS, ratios=(0.01, 1.0, 100.0))
    rows = result["by_ratio"]
    for row in rows:
        assert _mean(row, ("long", "short"), "translation_mm") <= TARGET_MM, row
        assert _mean(row, ("long", "short"), "rotation_deg") <= TARGET_DEG, row
        assert _mean(row, ("held_out",), "translation_mm") <= 1.6, row
        assert _mean(row, ("held_out",), "rotation_deg") <= 1.8, row
    assert rows[0]["sets"] == rows[1]["sets"] == rows[2]["sets"]


@pytest.mark.slow
def test_the_legacy_simulator_fails_the_same_check_at_low_inertia():
    """The check can fail: the simulator before version 3 misses it at ratio 0.025."""
    result = ref.reference_agreement(LEGACY_SETTINGS, ratios=(0.025,))
    assert result["by_ratio"][0]["translation_mm"] > 3.0


def test_elastic_pressure_is_uniform_when_centred_and_centred_on_the_com():
    box = ref.BOX
    f_u, m_u = quasistatic.limit_surface_uniform(box, 0.5, 0.2)
    f_e, m_e = quasistatic.limit_surface_elastic(box, 0.5, 0.2, (0.0, 0.0))
    assert f_e == pytest.approx(f_u) and m_e == pytest.approx(m_u, rel=0.01)
    for com in ((0.015, -0.01), (0.045, 0.035)):  # inside the kern, and where the far side lifts
        pts, w = quasistatic.elastic_pressure(box, com)
        assert np.allclose(w @ pts, com, atol=1e-6)
        assert np.all(w >= 0)
    pts, w = quasistatic.elastic_pressure(box, (0.045, 0.035))
    assert np.sum(w == 0) > len(w) // 4  # the corner far from the CoM has lifted


@pytest.mark.parametrize("name", sorted(load_library()))
def test_supports_fit_pybullet_and_carry_every_drawn_com(name):
    """At most 15 spheres (pybullet keeps 16 shapes with the mesh), and every CoM the dataset
    draws lies COM_MARGIN inside their hull, so that the object rests on them."""
    shape = get_shape(name)
    supports = support_layout(shape.vertices)
    assert 3 <= len(supports) <= MAX_SUPPORTS
    hull = MultiPoint([tuple(q) for q in supports]).convex_hull
    inner = hull.buffer(-COM_MARGIN + 1e-6)
    for props in draw_configurations(shape.vertices, name, 0)[:40]:
        assert inner.covers(Point(props.com_x, props.com_y)), (name, props.com_x, props.com_y)
    # the draw region keeps most of the footprint's hull (the paper's rule: anywhere in it)
    assert com_region(shape.vertices).area > 0.6 * hull.area


#: The 69 shapes in 6 groups, so that the test workers share the 690 rests.
REST_GROUPS = 6


@pytest.mark.slow
@pytest.mark.parametrize("group", range(REST_GROUPS))
def test_every_configuration_of_every_shape_rests_flat(group):
    """Each of the 690 distinct-CoM configurations (10 per shape), after the dataset's settle
    and at rest: one group of the shapes per test."""
    shapes = list(load_library().values())[group::REST_GROUPS]
    result = ref.rest_tilts(shapes)
    assert result["configurations"] == 10 * len(shapes)
    assert result["max_tilt_deg"] <= 0.5, result["worst"]


def test_the_legacy_supports_leave_objects_tilted():
    """The rest check can fail: 9 equal-area supports leave a CoM near a corner on a tip stop."""
    shape = get_shape("triangle_right_14x8")
    result = ref.rest_tilts([shape], LEGACY_SETTINGS)
    assert result["max_tilt_deg"] > 1.0


@pytest.mark.parametrize("name", ["rect_10x8", "triangle_right_14x8", "l_shape_12x9"])
def test_a_push_in_the_middle_of_a_trial_is_the_push_on_a_fresh_copy(name):
    shape = get_shape(name)
    diff = ref.hidden_state(shape, ref.distinct_com_configs(shape)[1])
    assert diff["translation_mm"] <= 0.5 and diff["rotation_deg"] <= 0.5, diff


def test_sim_push_refuses_a_com_the_object_cannot_rest_on():
    r = cli("sim", "push", "--shape", "rect_10x8", "--contact", "0.1", "--direction", "0",
            "--com", "0.0495", "0.0")  # fmt: skip
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "rest flat" in r.stderr


def test_sim_push_outcome_does_not_depend_on_the_drawn_inertia():
    args = ("sim", "push", "--shape", "rect_10x8", "--contact", "0.3", "--direction", "20",
            "--json")  # fmt: skip
    low = json.loads(cli(*args, "--inertia-ratio", "0.01").stdout)
    high = json.loads(cli(*args, "--inertia-ratio", "100").stdout)
    assert low["delta"] == high["delta"]


def test_an_older_dataset_is_refused_for_extension_naming_both_versions(tiny_dataset, tmp_path):
    old = tmp_path / "old"
    shutil.copytree(tiny_dataset, old)
    manifest = json.loads((old / "manifest.json").read_text())
    manifest["version"] = FORMAT_VERSION - 1
    (old / "manifest.json").write_text(json.dumps(manifest))
    r = cli("dataset", "generate", "--out", str(old), "--shapes", "rect_10x8", "--configs", "1",
            "--no-progress")  # fmt: skip
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert f"version {FORMAT_VERSION - 1}" in r.stderr and f"version {FORMAT_VERSION}" in r.stderr
    info = cli("dataset", "info", str(old), "--json")  # still read
    assert info.returncode == 0 and json.loads(info.stdout)["pushes"] > 0


def test_the_manifest_says_what_the_version_changed(tiny_dataset):
    manifest = json.loads((tiny_dataset / "manifest.json").read_text())
    assert manifest["version"] == FORMAT_VERSION == 3
    assert "inertia" in manifest["changes"] and "supports" in manifest["changes"]
    assert manifest["settings"]["solver_inertia_ratio"] == 1.0
    assert math.isclose(manifest["settings"]["support_sink"], 3e-6)

"""A twin of a perceived object: perceive's outline simulates, generates data and is the demo's
table's object; outlines the simulator cannot take are one line, exit 2, nothing written."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import Polygon

from pushbot.cli import main
from pushbot_base.topdown import METRES_PER_PIXEL
from sim_backend.geometry import rasterize_polygon, transform_points
from sim_backend.shapes import load_polygon_file

REAL = Path(__file__).resolve().parent / "data" / "real" / "tabletop_depth"


@pytest.fixture(scope="module")
def twin(tmp_path_factory) -> Path:
    """object.json of a real overhead frame (the tabletop recording's frame 2)."""
    out = tmp_path_factory.mktemp("perceived") / "mug"
    assert main(["perceive", "--depth", str(REAL / "depth_2.npy"), "--K", "525", "525", "319.5",
                 "239.5", "--camera-pose", str(REAL / "primesense.tf"), "--workspace", "0.24",
                 "0.62", "-0.3", "0.3", "--out", str(out)]) == 0  # fmt: skip
    return out / "object.json"


def test_perceive_writes_the_outline_in_the_object_frame(twin):
    report = json.loads(twin.read_text())
    outline = report["outline"]
    assert outline["name"] == "mug" and outline["frame"] == "object"
    vertices = np.array(outline["vertices"])
    polygon = Polygon(vertices)
    assert polygon.is_valid and polygon.exterior.is_ccw and len(vertices) >= 8
    assert polygon.area == pytest.approx(report["area_m2"], rel=0.1)
    # in the table frame it covers the top-down mask it came from
    pose = report["pose"]
    table = transform_points(vertices, np.array([pose["x_m"], pose["y_m"],
                                                 np.radians(pose["theta_deg"])]))  # fmt: skip
    mask = report["mask"]
    ours = rasterize_polygon(table, METRES_PER_PIXEL, mask["size"], mask["centre_m"])
    import cv2

    seen = cv2.imread(str(twin.parent / "mask_topdown.png"), cv2.IMREAD_GRAYSCALE) > 127
    assert np.logical_and(ours, seen).sum() / np.logical_or(ours, seen).sum() > 0.9


@pytest.mark.slow
def test_the_twin_simulates_and_generates_data(twin, tmp_path, capsys):
    shape = load_polygon_file(twin)
    assert shape.name == "mug" and shape.split == "user"
    assert main(["sim", "push", "--polygon", str(twin), "--contact", "0.2", "--direction", "15",
                 "--json"]) == 0  # fmt: skip
    delta = json.loads(capsys.readouterr().out)["delta"]
    assert 0.005 < np.hypot(delta["x"], delta["y"]) < 0.04
    out = tmp_path / "data"
    assert main(["dataset", "generate", "--out", str(out), "--polygon", str(twin), "--configs",
                 "1", "--no-progress"]) == 0  # fmt: skip
    capsys.readouterr()
    assert main(["dataset", "info", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["shape_names"] == ["mug"] and info["tipped_pushes"] == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert list(manifest["shapes"]) == ["mug"] and len(manifest["shards"]) == 1


def test_the_demo_table_holds_the_twin(twin, tmp_path):
    from pushbot.demo import pick_object, write_rig_config
    from pushbot.rig.build import build_rig

    obj = pick_object(1, polygon=twin)
    assert obj.shape.name == "mug"
    rig = build_rig(write_rig_config(tmp_path, obj))
    try:
        assert rig.scene is not None
        np.testing.assert_allclose(rig.scene.world.vertices, obj.shape.vertices)
    finally:
        rig.disconnect()


@pytest.mark.parametrize(
    ("vertices", "message"),
    [
        ([[0, 0], [0.1, 0.1], [0.1, 0], [0, 0.1]], "intersects itself"),
        ([[0, 0], [0.009, 0], [0.009, 0.009], [0, 0.009]], "degenerate: area 0.81 cm²"),
        ([[0, 0], [0.6, 0], [0.6, 0.1], [0, 0.1]], "huge: 60.0 cm long, over 50 cm"),
    ],
)
def test_outlines_the_simulator_cannot_take_are_one_line(tmp_path, capsys, vertices, message):
    polygon = tmp_path / "object.json"
    polygon.write_text(json.dumps({"outline": {"name": "bad", "frame": "object",
                                               "vertices": vertices}}))  # fmt: skip
    for args in (["sim", "push", "--polygon", str(polygon), "--contact", "0", "--direction", "0"],
                 ["dataset", "generate", "--out", str(tmp_path / "d"), "--polygon", str(polygon)],
                 ["demo", "--headless", "--polygon", str(polygon), "--out", str(tmp_path / "r")]):
        assert main(args) == 2, args
        err = capsys.readouterr().err.strip()
        assert message in err and "\n" not in err, err
    assert not (tmp_path / "d").exists() and not (tmp_path / "r").exists()  # nothing written

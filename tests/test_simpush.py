"""The SimPush generator: shards, determinism, resume after a kill, ray, `dataset info`."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from support import cli

from pushbot_base.topdown import MASK_SIZE
from sim_backend.properties import CONFIGURATIONS_PER_SHAPE, draw_configurations
from sim_backend.shapes import get_shape
from sim_backend.shards import COLUMNS, dataset_info, unpack_mask
from sim_backend.simpush import GenerationPlan, generate

SHAPE = "rect_8x5"


@pytest.fixture(scope="module")
def sample(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ds") / "sample"
    generate(GenerationPlan(out, [get_shape(SHAPE)], configs=2, seed=3), workers=2, progress=False)
    return out


def read_all(directory: Path) -> dict[str, object]:
    return {
        str(f.relative_to(directory)): pq.read_table(f)
        for f in sorted(directory.glob("shards/*/*.parquet"))
    }


def test_configurations_follow_table_1():
    shape = get_shape("l_shape_12x9")
    configs = draw_configurations(shape.vertices, shape.name, seed=0)
    assert len(configs) == CONFIGURATIONS_PER_SHAPE == 200
    assert {c.surface_friction for c in configs} == {0.2, 0.4, 0.6, 0.8, 1.0}
    assert {c.contact_friction for c in configs} == {0.5, 1.0}
    assert len({(c.com_x, c.com_y) for c in configs}) == 10
    assert all(0.05 <= c.mass <= 0.4 and 0.01 <= c.inertia_ratio <= 100 for c in configs)
    assert configs == draw_configurations(shape.vertices, shape.name, seed=0)
    assert configs != draw_configurations(shape.vertices, shape.name, seed=1)


def test_shards_hold_algorithm_1(sample):
    tables = read_all(sample)
    assert sorted(tables) == [f"shards/{SHAPE}/000.parquet", f"shards/{SHAPE}/001.parquet"]
    t = next(iter(tables.values()))
    assert t.num_rows == 180 and list(t.column_names) == list(COLUMNS)
    angles = np.degrees(t.column("angle").to_numpy())
    assert angles.min() == pytest.approx(-75) and angles.max() == pytest.approx(75)
    assert len(np.unique(np.round(angles, 6))) == 10
    # 3 cm pushes: the pusher travels at least the push length
    travel = np.hypot(
        t.column("pusher_end_x").to_numpy() - t.column("pusher_start_x").to_numpy(),
        t.column("pusher_end_y").to_numpy() - t.column("pusher_start_y").to_numpy(),
    )
    assert np.all(travel >= 0.03)
    moved = np.hypot(t.column("dx").to_numpy(), t.column("dy").to_numpy())
    assert np.median(moved) > 0.005
    mask = unpack_mask(t.column("mask")[0].as_py())
    assert mask.shape == (MASK_SIZE, MASK_SIZE) and 0.04 * 0.08 / 0.003**2 * 0.9 < mask.sum()


@pytest.mark.slow
def test_data_do_not_depend_on_workers(sample, tmp_path):
    out = tmp_path / "serial"
    generate(GenerationPlan(out, [get_shape(SHAPE)], configs=2, seed=3), workers=1, progress=False)
    a, b = read_all(sample), read_all(out)
    assert a.keys() == b.keys()
    assert all(a[k].equals(b[k]) for k in a)


def test_rerun_adds_nothing_and_a_different_seed_is_refused(sample):
    before = {f: f.stat().st_mtime_ns for f in sample.glob("shards/*/*.parquet")}
    manifest = generate(
        GenerationPlan(sample, [get_shape(SHAPE)], configs=2, seed=3), progress=False
    )
    assert len(manifest["shards"]) == 2
    assert before == {f: f.stat().st_mtime_ns for f in sample.glob("shards/*/*.parquet")}
    r = cli(
        "dataset",
        "generate",
        "--out",
        str(sample),
        "--shapes",
        SHAPE,
        "--configs",
        "2",
        "--seed",
        "4",
        "--no-progress",
    )
    assert r.returncode == 2 and "different seed" in r.stderr and len(r.stderr.splitlines()) == 1


@pytest.mark.slow
def test_killed_run_resumes_without_loss_or_duplicates(sample, tmp_path):
    out = tmp_path / "killed"
    args = [
        "dataset",
        "generate",
        "--out",
        str(out),
        "--shapes",
        SHAPE,
        "--configs",
        "2",
        "--seed",
        "3",
        "--no-progress",
    ]
    proc = subprocess.Popen(
        [sys.executable, "-m", "pushbot.cli", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 120
    while time.time() < deadline and not list(out.glob("shards/*/[!.]*.parquet")):
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = list(out.glob("shards/*/[!.]*.parquet"))
    assert len(done) == 1, "the kill should land between the first and the second shard"
    r = cli(*args)
    assert r.returncode == 0, r.stderr
    a, b = read_all(sample), read_all(out)
    assert a.keys() == b.keys() and all(a[k].equals(b[k]) for k in a)
    assert json.loads((out / "manifest.json").read_text())["shards"].keys() == {
        f"{SHAPE}/000",
        f"{SHAPE}/001",
    }


def test_dataset_info_json(sample):
    r = cli("dataset", "info", str(sample), "--json")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["pushes"] == 360 and info["shapes"] == 1 and info["configurations"] == 2
    assert 5 < info["mean_translation_mm"] < 40 and 0 < info["mean_rotation_deg"] < 60
    assert info["disk_bytes"] > 0
    assert dataset_info(sample)["pushes"] == 360


def test_dataset_info_refuses_a_non_dataset(tmp_path):
    r = cli("dataset", "info", str(tmp_path))
    assert r.returncode == 2 and "not a pushbot dataset" in r.stderr


@pytest.mark.slow
def test_polygon_file_only_generates_that_object(tmp_path):
    poly = tmp_path / "wedge.yaml"
    poly.write_text("name: wedge\nvertices: [[-0.04, -0.03], [0.05, -0.03], [-0.04, 0.04]]\n")
    out = tmp_path / "user"
    r = cli(
        "dataset",
        "generate",
        "--out",
        str(out),
        "--polygon",
        str(poly),
        "--configs",
        "1",
        "--no-progress",
    )
    assert r.returncode == 0, r.stderr
    assert [p.parent.name for p in out.glob("shards/*/*.parquet")] == ["wedge"]


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("PUSHBOT_SKIP_RAY") == "1", reason="ray disabled")
def test_ray_backend_gives_the_same_shards(sample, tmp_path):
    pytest.importorskip("ray")
    out = tmp_path / "ray"
    generate(
        GenerationPlan(out, [get_shape(SHAPE)], configs=2, seed=3),
        workers=2,
        backend="ray",
        progress=False,
    )
    a, b = read_all(sample), read_all(out)
    assert a.keys() == b.keys() and all(a[k].equals(b[k]) for k in a)

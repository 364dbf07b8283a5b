"""`pushbot` as a user runs it: help with examples, JSON keys, one-line errors with exit code 2."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from support import cli


@pytest.mark.parametrize(
    "cmd", [["sim", "push"], ["dataset", "generate"], ["dataset", "info"], ["bench", "sim"]]
)
def test_every_command_has_help_with_an_example(cmd):
    r = cli(*cmd, "--help")
    assert r.returncode == 0 and "example:" in r.stdout and "pushbot " + cmd[0] in r.stdout


def test_the_entry_points_run_as_processes():
    """`pushbot` (the console script) and `python -m pushbot.cli`: the other tests run the
    commands in-process."""
    script = Path(sys.executable).with_name("pushbot")
    for argv in ([str(script)], [sys.executable, "-m", "pushbot.cli"]):
        r = subprocess.run([*argv, "sim", "push", "--help"], capture_output=True, text=True)
        assert r.returncode == 0 and "example:" in r.stdout, (argv, r.stderr)
        r = subprocess.run([*argv, "sim", "push", "--shape", "nope", "--contact", "0.1",
                            "--direction", "0"], capture_output=True, text=True)  # fmt: skip
        assert r.returncode == 2 and r.stderr.count("\n") == 1 and "unknown shape" in r.stderr


def test_sim_push_json_has_poses_and_delta():
    r = cli(
        "sim", "push", "--shape", "rect_10x8", "--contact", "0.138889", "--direction", "0", "--json"
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    for key in ("pose_before", "pose_after", "delta"):
        assert set(out[key]) >= {"x", "y", "theta"}
    # 0.05 m of 0.36 m is the middle of the -y edge: a centred normal push goes +y
    assert out["delta"]["y"] == pytest.approx(0.03, abs=0.003)
    assert abs(out["delta"]["theta"]) < 0.01


def test_sim_push_with_polygon_file_and_yaw(tmp_path):
    poly = tmp_path / "box.json"
    poly.write_text(
        json.dumps(
            {
                "name": "box",
                "vertices": [[-0.05, -0.04], [0.05, -0.04], [0.05, 0.04], [-0.05, 0.04]],
            }
        )
    )
    a = json.loads(
        cli(
            "sim", "push", "--polygon", str(poly), "--contact", "0.6", "--direction", "10", "--json"
        ).stdout
    )
    b = json.loads(
        cli(
            "sim",
            "push",
            "--polygon",
            str(poly),
            "--contact",
            "0.6",
            "--direction",
            "10",
            "--yaw",
            "40",
            "--json",
        ).stdout
    )
    assert a["pose_before"]["theta"] == pytest.approx(0.0, abs=0.01)
    assert b["pose_before"]["theta"] == pytest.approx(0.698, abs=0.01)
    # the object-frame outcome does not depend on the world yaw: pybullet's own differs by up to
    # 2.0 mm / 3.3° over yaws (docs/simulator.md), the yaw-0 simulation by 1e-8 mm
    assert abs(a["delta"]["y"]) > 0.01  # the push moved the box
    for key in ("x", "y", "theta"):  # m, m, rad
        assert a["delta"][key] == pytest.approx(b["delta"][key], abs=1e-6), key


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--shape", "nope", "--contact", "0.1", "--direction", "0"], "unknown shape"),
        (["--shape", "rect_10x8", "--contact", "1.2", "--direction", "0"], "--contact"),
        (["--shape", "rect_10x8", "--contact", "0.1", "--direction", "95"], "--direction"),
        (
            ["--shape", "rect_10x8", "--contact", "0.1", "--direction", "0", "--com", "0.2", "0"],
            "convex hull",
        ),
        (
            ["--shape", "rect_10x8", "--contact", "0.1", "--direction", "0", "--mass", "-1"],
            "--mass",
        ),
    ],
)
def test_bad_push_input_is_one_line_and_exit_2(args, needle):
    r = cli("sim", "push", *args)
    assert r.returncode == 2 and needle in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


def test_invalid_polygon_file_is_refused(tmp_path):
    poly = tmp_path / "bowtie.yaml"
    poly.write_text("name: bowtie\nvertices: [[0,0],[0.1,0.08],[0.1,0],[0,0.08]]\n")
    r = cli("sim", "push", "--polygon", str(poly), "--contact", "0.1", "--direction", "0")
    assert r.returncode == 2 and "bowtie" in r.stderr and "intersect" in r.stderr


def test_bench_sim_refuses_an_unknown_rest_shape():
    r = cli("bench", "sim", "--rest", "rect_10x8,nope")
    assert r.returncode == 2 and "nope" in r.stderr and len(r.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_bench_sim_reports_consistent_figures():
    r = cli("bench", "sim", "--pushes", "4", "--rest", "rect_10x8", "--no-legacy", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    # issue 27's figures: every drawn ratio against the quasi-static reference, each of the
    # shape's 10 distinct CoMs at rest, the hidden-state check on three planning objects
    fidelity = out["fidelity"]
    ratios = [row["inertia_ratio"] for row in fidelity["quasistatic"]["by_ratio"]]
    assert ratios[0] == 0.01 and ratios[-1] == 100 and len(ratios) == 9
    assert fidelity["rest"]["configurations"] == 10 and fidelity["rest_shapes"] == ["rect_10x8"]
    assert fidelity["rest"]["max_tilt_deg"] <= 0.5
    assert len(fidelity["hidden_state"]) == 3 and "legacy" not in fidelity
    rate, naive = out["pushes_per_s_per_core"], out["naive_pushes_per_s_per_core"]
    assert rate > 0 and naive > 0 and out["pushes_per_shape"] == 4
    # the speedup is the dataset settings' rate over the reference settings' (a figure that is
    # reported, not asserted: timings on a busy machine vary)
    assert out["speedup"] == pytest.approx(rate / naive)
    assert out["full_dataset_pushes"] == 69 * 200 * 180
    hours = out["full_dataset_pushes"] / (rate * out["cores"]) / 3600
    assert out["full_dataset_hours_this_machine"] == pytest.approx(hours)
    assert out["determinism_bitwise"] is True
    # the two settings are not the same simulation; since dataset version 3's stiffer floor
    # 20 iterations at 12 mm/s converge less (0.7 mm mean, 4 mm worst of 160 pushes against the
    # 6 mm/s reference: docs/simulator.md), so the bound is the measured worst with a margin
    assert 0 < out["vs_reference_max_translation_mm"] < 5
    assert 0 < out["vs_reference_max_rotation_deg"] < 6
    # world-yaw independence holds by construction; pybullet's own anisotropy is what it removes
    assert max(out["yaw_spread"].values()) < 1e-3
    assert out["yaw_spread_pybullet_raw"]["dx_mm"] > 0.5
    # a centred normal push moves the box straight on by the push's 30 mm (a plain formula),
    # and the quasi-static model says so; mean errors are the mean of the rows'
    rows = out["limit_surface"]["pushes"]
    centred = next(r for r in rows if r["offset_mm"] == 0 and r["angle_deg"] == 0)
    assert centred["model"] == pytest.approx([30.0, 0.0, 0.0], abs=1e-6)
    assert centred["sim"] == pytest.approx([30.0, 0.0, 0.0], abs=0.5)
    translation = [math.dist(r["sim"][:2], r["model"][:2]) for r in rows]
    rotation = [abs(r["sim"][2] - r["model"][2]) for r in rows]
    assert out["limit_surface"]["mean_translation_error_mm"] == pytest.approx(
        sum(translation) / len(rows))
    assert out["limit_surface"]["mean_rotation_error_deg"] == pytest.approx(
        sum(rotation) / len(rows))

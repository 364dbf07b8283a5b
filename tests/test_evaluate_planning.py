"""`pushbot evaluate planning` and `pushbot bench planner`, as a user runs them."""

from __future__ import annotations

import json

import pytest
from support import mode, umask

from pushbot.cli import main


def test_a_small_protocol_reports_table_7(tmp_path, capsys):
    out, table, plot = tmp_path / "p.json", tmp_path / "t7.md", tmp_path / "fig15.png"
    with umask(0o022):
        assert main(["evaluate", "planning", "--objects", "rect_18x5", "--configs", "1",
                     "--targets", "1", "--planners", "proposed,baseline", "--json", str(out),
                     "--markdown", str(table), "--plot", str(plot), "--seed",
                     "2"]) == 0  # fmt: skip
    assert mode(out) == mode(table) == mode(plot) == 0o644  # reports are ordinary files
    report = json.loads(out.read_text())
    for name in ("proposed", "baseline"):
        stats = report["planners"][name]
        for key in ("success_rate", "mean_pushes", "std_pushes", "mean_accumulated_movement_m"):
            assert key in stats and key in stats["per_object"]["rect_18x5"]
        assert 0.0 <= stats["success_rate"] <= 1.0 and 1 <= stats["mean_pushes"] <= 14
    assert report["protocol"]["trials"] == 1 and report["protocol"]["distance_m"] == 0.3
    assert "| rect_18x5 |" in table.read_text() and plot.stat().st_size > 5000
    assert "proposed pushes" in capsys.readouterr().out


def test_the_same_seed_gives_the_same_report(tmp_path):
    args = ["evaluate", "planning", "--objects", "rect_18x5", "--configs", "1", "--targets", "1",
            "--planners", "proposed", "--seed", "5"]  # fmt: skip
    assert main([*args, "--json", str(tmp_path / "a.json")]) == 0
    assert main([*args, "--json", str(tmp_path / "b.json"), "--workers", "2"]) == 0
    a, b = (json.loads((tmp_path / n).read_text()) for n in ("a.json", "b.json"))
    assert a["planners"] == b["planners"]


def test_update_priors_adds_the_updating_planner(tmp_path):
    out = tmp_path / "p.json"
    args = "evaluate planning --objects rect_18x5 --configs 1 --targets 1 --planners proposed"
    assert main([*args.split(), "--update-priors", "--json", str(out)]) == 0
    assert set(json.loads(out.read_text())["planners"]) == {"proposed", "proposed_update"}


def test_a_polygon_alone_is_run_under_its_name(tmp_path):
    polygon = tmp_path / "wedge.yaml"
    polygon.write_text("name: wedge\nvertices: [[-0.05, -0.04], [0.06, -0.04], [-0.05, 0.05]]\n")
    out = tmp_path / "p.json"
    assert main(["evaluate", "planning", "--polygon", str(polygon), "--configs", "1", "--targets",
                 "1", "--planners", "baseline", "--json", str(out)]) == 0  # fmt: skip
    report = json.loads(out.read_text())
    assert report["protocol"]["objects"] == ["wedge"]
    assert list(report["planners"]["baseline"]["per_object"]) == ["wedge"]


@pytest.mark.parametrize(("extra", "message"), [
    (["--planners", "magic"], "unknown planner 'magic'"),
    (["--configs", "0"], "--configs must be at least 1"),
    (["--distance", "5"], "--distance"),
    (["--objects", "no_such_shape"], "unknown shape"),
])  # fmt: skip
def test_bad_arguments_are_one_line(capsys, extra, message):
    assert main(["evaluate", "planning", "--configs", "1", "--targets", "1", *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err


def test_a_corrupt_checkpoint_is_refused_before_any_trial(tmp_path, capsys):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    assert main(["evaluate", "planning", "--checkpoint", str(bad)]) == 2
    assert "bad.pt" in capsys.readouterr().err


def test_bench_planner_reports_ms_per_decision(capsys):
    assert main(["bench", "planner", "--repeats", "20", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["ms_per_decision"] > 0 and result["representative_actions"] == 500
    assert 0 < result["efficient_actions"] <= 100

"""`pushbot evaluate planning` and `pushbot bench planner`, as a user runs them."""

from __future__ import annotations

import json
import statistics
import time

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
    assert report["protocol"]["trials"] == 1 and report["protocol"]["distance_m"] == 0.3
    cells = []
    for name in ("proposed", "baseline"):
        stats = report["planners"][name]
        # an easy object (a long flat box): both get it within 3 cm of a target 30 cm away in
        # the 14 pushes, and so moved it at least 27 cm, at most 3 cm a push
        assert stats["success_rate"] == 1.0 and stats["tipped"] == 0, name
        assert stats["mean_accumulated_movement_m"] >= 0.27, name
        assert 9 <= stats["mean_pushes"] <= 14 and stats["std_pushes"] == 0.0, name
        assert stats["movements_m"] == [stats["mean_accumulated_movement_m"]]
        row = stats["per_object"]["rect_18x5"]
        assert row == {k: stats[k] for k in row}, name  # one object: its row is the whole
        cells += [f"{stats['mean_pushes']:.1f} ± 0.0", "100%"]
    assert f"| rect_18x5 | {' | '.join(cells)} |" in table.read_text()
    # every trial is kept, so that a failure can be looked at
    (trial,) = report["rows"]
    assert trial["object"] == "rect_18x5" and set(trial["results"]) == {"proposed", "baseline"}
    assert trial["results"]["proposed"]["pushes"] == report["planners"]["proposed"]["mean_pushes"]
    assert plot.stat().st_size > 5000
    assert "proposed pushes" in capsys.readouterr().out


def test_the_same_seed_gives_the_same_report(tmp_path):
    args = ["evaluate", "planning", "--objects", "rect_18x5", "--configs", "1", "--targets", "1",
            "--planners", "proposed", "--seed", "5"]  # fmt: skip
    assert main([*args, "--json", str(tmp_path / "a.json")]) == 0
    assert main([*args, "--json", str(tmp_path / "b.json"), "--workers", "2"]) == 0
    a, b = (json.loads((tmp_path / n).read_text()) for n in ("a.json", "b.json"))
    assert a["planners"] == b["planners"]


@pytest.mark.slow
def test_update_priors_adds_the_updating_planner(tmp_path):
    out = tmp_path / "p.json"
    # an L (on a long box the refitted physics model picks the same pushes: the same path)
    args = "evaluate planning --objects l_shape_18x8 --configs 1 --targets 1 --planners proposed"
    assert main([*args.split(), "--update-priors", "--json", str(out)]) == 0
    planners = json.loads(out.read_text())["planners"]
    assert set(planners) == {"proposed", "proposed_update"}
    # both arrive; the updating one, told by the pushes it makes, takes another path
    assert planners["proposed"]["success_rate"] == planners["proposed_update"]["success_rate"] == 1
    assert planners["proposed"]["movements_m"] != planners["proposed_update"]["movements_m"]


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


def timed(monkeypatch: pytest.MonkeyPatch, module: object, name: str) -> list[float]:
    """Wrap `module.name` so that each call's duration (s) is appended to the list returned."""
    real, seconds = getattr(module, name), []

    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return real(*args, **kwargs)
        finally:
            seconds.append(time.perf_counter() - start)

    monkeypatch.setattr(module, name, wrapper)
    return seconds


def test_bench_planner_reports_ms_per_decision(capsys, monkeypatch):
    import pushbot.bench.planner as bench

    decisions, maps = timed(monkeypatch, bench, "choose"), timed(monkeypatch, bench, "build_map")
    assert main(["bench", "planner", "--repeats", "20", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["representative_actions"] == 500 and 0 < result["efficient_actions"] <= 100
    # it times what it says: the median decision and the one map, in ms, not more, not less
    assert len(decisions) == result["repeats"] == 20 and len(maps) == 1
    median_ms = statistics.median(decisions) * 1000
    assert median_ms <= result["ms_per_decision"] <= median_ms + 1.0
    assert maps[0] * 1000 <= result["ms_map_once"] <= maps[0] * 1000 + 20.0
    assert result["ms_map_once"] > result["ms_per_decision"] > 0

"""What a newcomer met first (issue 17): help read once, runs that repeat, one-line refusals,
strict JSON, output that a log file can hold."""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys

import pytest
from support import cli

from pushbot.cli import build_parser


def all_parsers(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from all_parsers(sub, (*path, name))


def test_help_says_each_default_once_and_every_option_is_explained():
    for path, parser in all_parsers(build_parser()):
        text = parser.format_help()
        assert "(default: None)" not in text, path
        for line in re.split(r"\n  (?=-)", text):
            assert line.count("default") <= 1, (path, line)
    demo = dict(all_parsers(build_parser()))[("demo",)]
    for action in demo._actions:
        assert action.help, f"demo {action.option_strings} has no help"


def test_every_demo_run_gets_a_fresh_directory_and_a_seed_it_prints(tmp_path, monkeypatch):
    from pushbot.demo import DemoRequest, check_demo

    monkeypatch.chdir(tmp_path)
    first = check_demo(DemoRequest(headless=True, seed=5))
    assert first.directory == tmp_path.joinpath("runs", "demo-5").relative_to(tmp_path)
    (tmp_path / first.directory / "priors").mkdir(parents=True)  # the first run's records
    again = check_demo(DemoRequest(headless=True, seed=5))
    assert str(again.directory) == "runs/demo-5-2"
    # an --out that holds a run is still refused, not overwritten
    with pytest.raises(Exception, match="earlier demo run"):
        check_demo(DemoRequest(headless=True, seed=5, out=first.directory))
    # no seed: one is drawn, so runs differ, and it is kept to be printed
    seeds = {check_demo(DemoRequest(headless=True)).seed for _ in range(5)}
    assert len(seeds) > 1 and all(isinstance(s, int) for s in seeds)


def test_output_paths_are_checked_before_the_work_starts(tmp_path):
    started = tmp_path / "nothing_made_here"
    for args in (
        ["demo", "--headless", "--json", str(tmp_path)],
        ["demo", "--headless", "--json", str(tmp_path / "missing" / "x.json")],
        ["evaluate", "planning", "--json", str(tmp_path / "missing" / "p.json")],
        ["evaluate", "planning", "--plot", str(tmp_path)],
        ["train", "--data", str(tmp_path), "--model", "anp", "--out", str(tmp_path)],
    ):
        r = cli(*args, cwd=started.parent)
        assert r.returncode == 2, (args, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert "is a directory" in r.stderr or "does not exist" in r.stderr, r.stderr
    assert not (tmp_path / "missing").exists()
    assert not (tmp_path / "runs").exists()
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    r = cli("dataset", "generate", "--out", str(a_file), "--shapes", "cross_12")
    assert r.returncode == 2 and "is a file, not a directory" in r.stderr, r.stderr


def test_review_without_a_display_points_to_the_web_viewer(tmp_path, monkeypatch):
    from hardware.errors import InvalidInputError
    from pushbot.sessions.viewer import open_viewer

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(InvalidInputError, match="--web"):
        open_viewer(tmp_path / "x.rrd")
    r = cli("review", str(tmp_path / "x.rrd"), "--json")
    assert r.returncode == 2 and "--summary" in r.stderr, r.stderr


def test_a_port_in_use_is_refused_not_replaced():
    import socket

    from hardware.errors import InvalidInputError
    from pushbot.ui.server import open_server

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(InvalidInputError, match=f"port {port} is in use"):
            open_server("127.0.0.1", port)


def test_the_projects_own_autolab_intrinsics_file_is_read(tmp_path):
    from pathlib import Path

    from calibration.files import load_intrinsics
    from hardware.errors import ConfigError

    real = Path(__file__).parent / "data" / "real" / "tabletop_depth"
    k = load_intrinsics(real / "primesense.intr", (640, 480)).intrinsics
    assert (k.fx, k.fy, k.cx, k.cy, k.width, k.height) == (525.0, 525.0, 319.5, 239.5, 640, 480)
    with pytest.raises(ConfigError, match="autolab .intr"):  # says what it does read
        load_intrinsics(real / "primesense.tf")
    frame = ["perceive", "--depth", str(real / "depth_1.npy"), "--camera-pose",
             str(real / "primesense.tf")]  # fmt: skip
    r = cli(*frame, "--intrinsics", str(real / "primesense.intr"), "--out", str(tmp_path / "p"))
    assert r.returncode == 0, r.stderr
    # the file's intrinsics are the ones used: the same object as with them typed in
    from pushbot.cli import main

    assert main([*frame, "--K", "525", "525", "319.5", "239.5", "--out", str(tmp_path / "k")]) == 0
    by_file, typed = (json.loads((tmp_path / d / "object.json").read_text()) for d in "pk")
    assert by_file["pose"] == typed["pose"] and by_file["mask"] == typed["mask"]


def test_messages_name_one_range_and_the_real_problem(tmp_path):
    r = cli("sim", "push", "--shape", "cross_12", "--mass", "-1", "--contact", "0.1",
            "--direction", "0")  # fmt: skip
    assert r.returncode == 2 and "not within 0.01..10 kg" in r.stderr, r.stderr
    from sim_backend.config import SceneConfig

    with pytest.raises(Exception, match=r"0\.01\.\.10 kg"):
        SceneConfig(mass=20.0)
    r = cli("trial", "--config", "configs/sim.yaml", "--priors", str(tmp_path / "MISSING"))
    assert r.returncode == 2 and "--resume" not in r.stderr and "collect-priors" in r.stderr


def test_json_reports_are_strict_even_when_every_trial_tipped(tmp_path):
    from pushbot.eval.planning import Protocol, aggregate, markdown_table
    from pushbot_base.files import strict_json
    from sim_backend.shapes import get_shape

    protocol = Protocol(shapes=(get_shape("cross_12"),), planners=("proposed",), targets=1,
                        configs=1)  # fmt: skip
    tipped = {"success": False, "pushes": 14, "movement": None, "final_distance_m": None,
              "tipped_while_planning": False, "tipped": True}  # fmt: skip
    report = aggregate([{"object": "cross_12", "config": 0, "target": 0,
                         "results": {"proposed": tipped}}], protocol)  # fmt: skip

    def refuse(name):
        raise AssertionError(f"bare {name} in the JSON")

    parsed = json.loads(strict_json(report), parse_constant=refuse)
    assert parsed["planners"]["proposed"]["mean_accumulated_movement_m"] is None
    assert "cross_12" in markdown_table(report)
    # every number without a value, however deep, is null; the others are kept as they are
    document = {"x": float("nan"), "y": [1.5, float("inf"), {"z": -float("inf")}], "n": 2,
                "t": (0.25, float("nan"))}  # fmt: skip
    assert json.loads(strict_json(document), parse_constant=refuse) == {
        "x": None, "y": [1.5, None, {"z": None}], "n": 2, "t": [0.25, None]}  # fmt: skip


@pytest.mark.slow
def test_progress_bars_stay_off_a_log_file_and_tables_line_up(tmp_path):
    log = tmp_path / "log.txt"
    with log.open("w") as f:
        r = subprocess.run([sys.executable, "-m", "pushbot.cli", "dataset", "generate",
                            "--out", str(tmp_path / "d"), "--shapes", "rect_10x8", "--configs",
                            "1"], stdout=f, stderr=f)  # fmt: skip
    assert r.returncode == 0, log.read_text()
    text = log.read_text()
    assert "\r" not in text and "%|" not in text, text[:500]
    from pushbot.sessions.recording import summary_table

    rows = [{"push": 1, "phase": "prior", "angle_deg": 10.0, "predicted_dx": 0.01,
             "predicted_dy": -0.002, "predicted_dtheta_deg": 3.0, "measured_dx": 0.011,
             "measured_dy": -0.001, "measured_dtheta_deg": 2.5, "cost": 1.25,
             "distance_m": 0.25}]  # fmt: skip
    header, rule, line = summary_table(rows).splitlines()
    columns = re.split(r"\s{2,}", header.strip())
    assert len(columns) == len(line.split()) == 9, (columns, line)
    # every value ends where its column's name ends
    ends = [m.end() for m in re.finditer(r"\S+(?: \S+)*", header)]
    assert ends == [m.end() for m in re.finditer(r"\S+", line)]
    assert len(rule) == len(header)


def test_readme_names_every_demo_option_and_pyproject_an_spdx_licence():
    from pathlib import Path

    import tomllib

    root = Path(__file__).parents[1]
    readme = (root / "README.md").read_text()
    demo = dict(all_parsers(build_parser()))[("demo",)]
    for action in demo._actions:
        for flag in action.option_strings:
            if flag.startswith("--") and flag != "--help":
                assert f"`{flag}" in readme, f"README does not explain demo {flag}"
    project = tomllib.loads((root / "pyproject.toml").read_text())["project"]
    assert isinstance(project["license"], str)  # SPDX, not the deprecated {text = ...}


def test_every_help_example_parses_on_a_fresh_clone(tmp_path, monkeypatch):
    import shlex
    from pathlib import Path

    # the clone's folders, but no runs/ or data/ yet, as after a fresh clone
    tracked = subprocess.run(["git", "ls-files"], cwd=Path(__file__).parents[1],
                             capture_output=True, text=True, check=True).stdout.split()  # fmt: skip
    for folder in {Path(f).parent for f in tracked}:
        (tmp_path / folder).mkdir(parents=True, exist_ok=True)
    monkeypatch.chdir(tmp_path)
    examples = []
    for _, parser in all_parsers(build_parser()):
        for line in (parser.epilog or "").splitlines():
            line = line.strip()
            if line.startswith("pushbot "):
                examples.append(shlex.split(line.split("  ")[0])[1:])
    assert len(examples) > 20
    for args in examples:
        try:
            build_parser().parse_args(args)
        except SystemExit:
            raise AssertionError(
                f"the help example `pushbot {shlex.join(args)}` is refused"
            ) from None

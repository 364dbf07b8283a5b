"""`pushbot demo`, `pushbot serve` and `pushbot review --web` as a user runs them."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest
from rerun.chunk import RrdReader
from support import free_port

from pushbot.cli import main
from pushbot.sessions.recording import read_summary

ROOT = Path(__file__).resolve().parents[1]
SIM = ROOT / "configs" / "sim.yaml"


@pytest.mark.slow
def test_the_headless_demo_calibrates_and_reaches_a_30_cm_target(tmp_path, capsys):
    out, result = tmp_path / "demo", tmp_path / "demo.json"
    assert main(["demo", "--headless", "--seed", "0", "--out", str(out), "--json",
                 str(result)]) == 0  # fmt: skip
    lines = capsys.readouterr().out.strip().splitlines()
    report = json.loads(result.read_text())
    assert set(report) >= {"success", "pushes", "final_error_m", "recording"}
    assert report["success"] and report["pushes"] <= 14 and report["final_error_m"] < 0.03
    assert lines[-1] == f"recording: {report['recording']}"  # the path, printed last
    # the default model (hybrid) identified the object's mechanics from the priors
    assert report["identified"]["mu_contact"] > 0
    assert any(line.startswith("identified: μ_c") for line in lines)
    assert any("hand-eye calibration in the stand-in" in line for line in lines)
    assert (out / "handeye.yaml").exists() and "handeye: handeye.yaml" in (
        out / "rig.yaml"
    ).read_text()
    rows = read_summary(Path(report["recording"]))
    assert sum(r["phase"] == "prior" for r in rows) == 12
    assert sum(r["phase"] == "plan" for r in rows) == report["pushes"]
    start = json.loads((out / "priors" / "pushes.jsonl").read_text().splitlines()[-1])["after_pose"]
    target = report["target"]
    assert abs(((target[0] - start[0]) ** 2 + (target[1] - start[1]) ** 2) ** 0.5 - 0.3) < 1e-6
    assert RrdReader(report["recording"]).blueprints  # the default blueprint is in the file


@pytest.mark.parametrize(("args", "message"), [
    (["--target", "east"], "--target must be X,Y"),
    (["--record", "{tmp}/demo.mp4"], "--record must name a .rrd"),
    (["--object", "no_such_shape"], "unknown shape"),
    (["--token", ""], "--token is empty"),
    (["--token", "a", "--token-file", "{tmp}/token"], "--token or --token-file"),
])  # fmt: skip
def test_bad_demo_input_is_one_line(tmp_path, capsys, args, message):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    assert main(["demo", "--out", str(tmp_path / "d"), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err
    assert not (tmp_path / "d").exists()


def test_serve_refuses_a_missing_token_file_in_one_line(tmp_path, capsys):
    missing = tmp_path / "token"
    assert main(["serve", "--config", str(SIM), "--token-file", str(missing)]) == 2
    err = capsys.readouterr().err.strip()
    assert f"cannot read --token-file {missing}" in err and "\n" not in err


@pytest.mark.slow
@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM])
def test_serve_prints_its_address_serves_the_page_and_stops_cleanly(tmp_path, stop):
    """Ctrl-C and a `kill` (SIGTERM) alike close the recording and disconnect the rig."""
    from pushbot.ui.server import operator_url

    port, token = free_port(), "t0ken-from-the-environment"
    process = subprocess.Popen(
        [sys.executable, "-m", "pushbot.cli", "serve", "--config", str(SIM), "--port", str(port),
         "--out", str(tmp_path / "serve")],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env={**os.environ, "PUSHBOT_TOKEN": token},
    )  # fmt: skip
    try:
        first = process.stdout.readline()
        assert first.strip() == f"pushbot UI: {operator_url('127.0.0.1', port, token)}"
        ready = process.stdout.readline()  # printed once it waits for Ctrl-C
        assert ready.strip() == f"sessions and recording in {tmp_path / 'serve'} (Ctrl-C to stop)"
        deadline, page = time.time() + 60, b""
        while time.time() < deadline:
            try:
                page = urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=5).read()
                break
            except OSError:
                time.sleep(0.2)
        assert b"<html" in page.lower() or b"<!doctype" in page.lower()
        process.send_signal(stop)
        rest = process.communicate(timeout=60)[0]
        assert process.returncode == 0
    finally:
        if process.poll() is None:
            process.kill()
    assert rest.strip().splitlines()[-1] == f"recording: {tmp_path / 'serve' / 'recording.rrd'}"


@pytest.mark.slow
def test_review_web_serves_reruns_viewer_for_a_recording(tmp_path):
    from pushbot.sessions.recording import Recorder

    recorder = Recorder(tmp_path / "r.rrd", "test")
    recorder.on_message("hello")
    recorder.close()
    port, home = free_port(span=2), tmp_path / "home"  # a user rerun has never run for
    home.mkdir()
    process = subprocess.Popen(
        [sys.executable, "-m", "pushbot.cli", "review", str(tmp_path / "r.rrd"), "--web",
         "--port", str(port)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env={**os.environ, "HOME": str(home), "XDG_CONFIG_HOME": str(home / ".config")},
    )  # fmt: skip
    try:
        first = process.stdout.readline()
        assert first.startswith(f"rerun web viewer: http://127.0.0.1:{port}?url=")
        # rerun's analytics switched off by its own switch before the viewer started
        settings = json.loads((home / ".config" / "rerun" / "analytics.json").read_text())
        assert settings["analytics_enabled"] is False
        deadline, status = time.time() + 60, None
        while time.time() < deadline and status is None:
            try:
                status = urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=5).status
            except OSError:
                time.sleep(0.3)
        assert status == 200
    finally:
        process.send_signal(signal.SIGINT)
        try:
            rest = process.communicate(timeout=20)[0]
        except subprocess.TimeoutExpired:
            process.kill()
            rest = process.communicate()[0]
    assert "usage data" not in rest and "Welcome to Rerun" not in rest, rest  # no notice

"""A pose target (x, y, θ) in the operator's UI and in the recording: the target's ring turned on a
page reaches the operator as a pose, the scene draws the object's footprint at the target and
the lookahead's planned sequence as ghosts, the panel prints the heading, and a trial's recording
holds the target's footprint, the ghosts and the heading error (read back with rerun's reader).
Real components throughout: the simulated rig, a viser server and a websocket page, pybullet."""

from __future__ import annotations

import math
import shutil
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from support import free_port, wait_for
from test_ui_controls import TOKEN, Page
from viser import _messages  # the wire format, only to stand in for the page here

from pushbot.model.loader import load_predictor
from pushbot.planning.planner import DEFAULT_CONFIG
from pushbot.planning.sim_table import SimTable
from pushbot.planning.trial import Trial, collect_priors
from pushbot.rig.build import build_rig
from pushbot.sessions.log import SessionLog
from pushbot.sessions.operator import Operator, OperatorState, target_spec
from pushbot.sessions.targets import parse_target
from pushbot.ui.app import WebUI
from pushbot.ui.panel import status_text
from pushbot.ui.scene import ring_segments
from pushbot.ui.server import make_server, stop_server
from sim_backend.properties import draw_configurations
from sim_backend.shapes import get_shape

ROOT = Path(__file__).resolve().parents[1]
SIM = ROOT / "configs" / "sim.yaml"


def drag(page: Page, handle: Any, x: float, y: float, heading: float) -> None:
    """Drag the target to (x, y), its ring turned to `heading` (rad), and let go."""
    z = float(handle.position[2])
    wxyz = (math.cos(heading / 2), 0.0, 0.0, math.sin(heading / 2))
    page.send(_messages.TransformControlsDragStartMessage(handle.name))
    page.send(_messages.TransformControlsUpdateMessage(handle.name, wxyz, (x, y, z)))
    page.send(_messages.TransformControlsDragEndMessage(handle.name))


@pytest.fixture
def served(tmp_path: Path) -> Iterator[tuple[Operator, WebUI, Page]]:
    """The simulated rig's operator behind a web UI, and a page with the operator token."""
    rig = build_rig(SIM)
    rig.connect()
    port = free_port()
    server = make_server("127.0.0.1", port)
    operator = Operator(rig, tmp_path / "serve", checkpoints={"physics": None})
    ui = WebUI(server, operator, token=TOKEN)
    operator.observer.observers.append(ui)
    page = Page(server, port, f"?token={TOKEN}")
    wait_for(lambda: ui.gate.allowed(page.client_id), 20, "the page's authorisation")
    try:
        yield operator, ui, page
    finally:
        page.close()
        ui.close()
        operator.close()
        stop_server(server)
        rig.disconnect()


@pytest.fixture
def lookahead_trial() -> Iterator[Trial]:
    """A lookahead trial on the simulator's table toward a pose (its priors done: ~1 s)."""
    shape = get_shape("rect_10x8")
    table = SimTable(shape.vertices, draw_configurations(shape.vertices, shape.name, 0)[1],
                     np.array([0.0, 0.0, 0.4]))  # fmt: skip
    rng = np.random.default_rng(0)
    priors = collect_priors(table, rng)
    pose = table.observe().pose
    target = np.r_[pose[:2] + [0.08, 0.03], pose[2] + math.radians(60)]
    try:
        yield Trial(table, load_predictor("physics"), priors, target, rng, "lookahead")
    finally:
        table.close()


def log_of(ui: WebUI) -> str:
    return "\n".join(ui.panel.lines)


def status(operator: Operator) -> str:
    """The panel's status block now."""
    return status_text(operator, operator.rig.pusher.tool_pose())


def test_turning_the_targets_ring_sets_a_pose_and_any_heading_drops_it(served):
    operator, ui, page = served
    scene = ui.scene
    page.click_table(0.45, 0.10)  # a click: a position target
    wait_for(lambda: operator.target is not None, 10, "the clicked target", lambda: log_of(ui))
    assert operator.target.shape == (2,)
    assert "target: (0.450, 0.100) m, any heading" in status(operator)
    # dragged without turning its ring: still a position
    drag(page, scene.target, 0.46, 0.10, scene._placed_heading)
    wait_for(lambda: np.allclose(operator.target, [0.46, 0.10]), 10, "the dragged target")
    assert operator.target.shape == (2,)
    # its ring turned to 90°: a pose, to the operator as (x, y, θ), in the log in degrees
    drag(page, scene.target, 0.45, 0.12, math.radians(90))
    wait_for(lambda: len(operator.target) == 3, 10, "a pose target", lambda: log_of(ui))
    assert np.allclose(operator.target, [0.45, 0.12, math.pi / 2])
    assert "target set to (0.450, 0.120) m, heading 90°" in log_of(ui)
    spec = target_spec(operator.target)  # the trial session's X,Y,DEG
    assert spec.startswith("0.45,0.12,") and np.isclose(float(spec.split(",")[2]), 90.0)
    limits = operator.rig.config.safety
    parsed = parse_target(spec, limits.workspace_min, limits.workspace_max)
    assert np.allclose(parsed, operator.target)
    assert "target: (0.450, 0.120) m, heading 90°" in status(operator)
    assert np.allclose(scene.target.wxyz, [math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)])
    # moved by a click, it keeps its heading; dragged on, too (its ring left alone)
    page.click_table(0.40, 0.05)
    wait_for(lambda: np.allclose(operator.target[:2], [0.40, 0.05]), 10, "the clicked pose")
    assert np.isclose(operator.target[2], math.pi / 2)
    drag(page, scene.target, 0.42, 0.05, math.pi / 2)
    wait_for(lambda: np.allclose(operator.target[:2], [0.42, 0.05]), 10, "the dragged pose")
    assert np.isclose(operator.target[2], math.pi / 2)
    # "any heading" makes it a position again
    page.click(ui.panel.any_heading)
    wait_for(lambda: len(operator.target) == 2, 10, "the heading dropped", lambda: log_of(ui))
    assert np.allclose(operator.target, [0.42, 0.05])
    assert "target set to (0.420, 0.050) m" in log_of(ui).splitlines()[-1]


def test_the_scene_draws_the_footprint_at_the_target_and_the_planned_sequence_as_ghosts(
    served, lookahead_trial
):
    operator, ui, _ = served
    trial, scene = lookahead_trial, ui.scene
    ui.on_map(trial)  # the app's hooks, as the trial session calls them
    footprint = trial.outline_at(np.zeros(3))
    assert scene.target.visible and scene.target_outline.visible
    assert np.allclose(scene.target.position[:2], trial.target[:2])
    heading = trial.target[2]
    assert np.allclose(scene.target.wxyz, [math.cos(heading / 2), 0, 0, math.sin(heading / 2)])
    # the footprint in the target's frame: turned and placed by it, it is the outline at the pose
    local = scene.target_outline.points[:, 0, :2]
    assert np.allclose(local, footprint, atol=1e-6)
    c, s = math.cos(heading), math.sin(heading)
    placed = trial.target[:2] + local @ np.array([[c, -s], [s, c]]).T
    assert np.allclose(placed, trial.outline_at(trial.target), atol=1e-6)
    assert tuple(scene.target_outline.colors.reshape(-1, 3)[0]) == (230, 30, 30)
    assert not scene.ghosts.visible  # nothing planned yet
    planned = trial.plan()
    ui.on_plan(0, trial, planned)
    sequence = trial.sequence
    assert sequence is not None and len(sequence.poses) >= 1
    expected = np.concatenate([ring_segments(trial.outline_at(p), scene.table_z + 0.005)
                               for p in sequence.poses])  # fmt: skip
    assert scene.ghosts.visible
    assert np.allclose(scene.ghosts.points, expected, atol=1e-6)
    assert len(scene.ghosts.points) == len(sequence.poses) * len(footprint)
    # the last ghost is the sequence's last predicted pose: its centroid there
    last = scene.ghosts.points[-len(footprint):, 0, :2]
    assert np.allclose(last.mean(axis=0), trial.outline_at(sequence.poses[-1]).mean(axis=0))
    # each plan redraws them; the status prints the heading still to turn
    trial.execute(planned)
    ui.on_plan(1, trial, trial.plan())
    again = np.concatenate([ring_segments(trial.outline_at(p), scene.table_z + 0.005)
                            for p in trial.sequence.poses])  # fmt: skip
    assert np.allclose(scene.ghosts.points, again, atol=1e-6)
    operator.trial = trial
    error = math.degrees(trial.heading_error)
    assert f"heading error {error:+.0f}°" in status(operator)
    # a position target: the footprint faded (any heading), no ghosts from a greedy plan
    trial.target, trial.sequence = trial.target[:2], None
    ui.on_map(trial)
    assert scene.target_outline.visible and not scene.ghosts.visible
    assert tuple(scene.target_outline.colors.reshape(-1, 3)[0]) == (240, 170, 170)


def _scalars(store: Any, entity: str) -> list[float]:
    values: list[float] = []
    for chunk in store.stream():
        if str(chunk.entity_path) == entity:
            batch = chunk.to_record_batch()
            column = next(n for n in batch.schema.names if n.endswith("scalars"))
            values += [v[0] for v in batch.column(column).to_pylist()]
    return values


def _strips(store: Any, entity: str) -> list[list[np.ndarray]]:
    """Each LineStrips3D logged to `entity`: its strips as (N, 3) arrays."""
    logged = []
    for chunk in store.stream():
        if str(chunk.entity_path) == entity:
            batch = chunk.to_record_batch()
            names = [n for n in batch.schema.names if n.endswith("LineStrips3D:strips")]
            for row in batch.column(names[0]).to_pylist() if names else []:
                if row is not None:
                    logged.append([np.asarray(strip, float) for strip in row])
    return logged


def test_a_pose_target_trial_records_its_footprint_the_ghosts_and_the_heading_error(
    prior_session, tmp_path
):
    from rerun.chunk import RrdReader

    rig = build_rig(SIM)
    rig.connect()
    root = tmp_path / "operator"
    shutil.copytree(prior_session, root / "priors")
    operator = Operator(rig, root, checkpoints={"physics": None},
                        config=replace(DEFAULT_CONFIG, max_steps=2))  # fmt: skip
    operator.planner = "lookahead"
    try:
        priors, _ = SessionLog(prior_session, {"kind": "priors"}, resume=True).pushes("prior")
        x, y, th = priors[-1]["after_pose"]  # where the priors left it (the tracked θ)
        assert operator.set_target(np.array([x - 0.08, y, th + math.radians(45)]))
        assert operator.plan()
        assert operator.wait_for_state(OperatorState.WAITING, timeout=60)
        operator.step()
        wait_for(lambda: operator.trial is not None and operator.trial.steps == 1, 60, "a push")
        assert operator.wait_for_state(OperatorState.WAITING, timeout=60) or not operator.busy
        trial = operator.trial
    finally:
        operator.close()
        rig.disconnect()
    store = RrdReader(str(root / "recording.rrd")).store()
    entities = {str(c.entity_path) for c in store.stream()}
    assert {"/world/target", "/world/target/outline", "/world/plan/ghosts",
            "/heading_error_deg"} <= entities  # fmt: skip
    (outline,) = _strips(store, "/world/target/outline")[-1]
    assert np.allclose(outline[:-1, :2], trial.outline_at(trial.target), atol=1e-5)
    assert np.allclose(outline[0], outline[-1])  # closed
    ghosts = _strips(store, "/world/plan/ghosts")
    assert len(ghosts) >= 2 and all(len(plan) >= 1 for plan in ghosts)  # one per plan
    assert np.allclose(ghosts[-1][-1][:-1, :2], trial.outline_at(trial.sequence.poses[-1]),
                       atol=1e-5)  # fmt: skip
    (done,) = [r for r in SessionLog(root / "trial-1", {"kind": "trial"},
                                     resume=True).pushes("plan")[0]]  # fmt: skip
    assert len(done["target"]) == 3
    turn = math.remainder(done["target"][2] - done["after_pose"][2], math.tau)
    assert _scalars(store, "/heading_error_deg") == pytest.approx([math.degrees(turn)], abs=1e-3)

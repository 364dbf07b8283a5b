"""Several objects on the simulated rig's table: the operator chooses one, the rig tracks only
it, and a push whose path would hit another object is refused before anything moves."""

from __future__ import annotations

import json

import numpy as np
import pytest
from support import write_sim_config

from calibration.errors import SeveralObjectsError
from pushbot.cli import main
from pushbot.errors import PathBlockedError
from pushbot.planning.rig_table import RigTable
from pushbot.rig.build import build_rig

MAIN_XY = (0.42, 0.0)  # rect_10x8: 10 cm along x, 8 cm along y
OTHER_XY = (0.42, 0.095)  # a 7 cm disc 1.75 cm beyond the box's +y side


@pytest.fixture
def rig(tmp_path):
    others = [{"shape": "circle_7", "pose": [*OTHER_XY, 0.0], "height": 0.02}]
    config = write_sim_config(tmp_path / "clutter.yaml", others=others)
    rig = build_rig(config)
    with rig:
        yield rig


def test_two_objects_are_refused_until_one_is_chosen_then_it_alone_is_tracked(rig):
    table = RigTable(rig)
    with pytest.raises(SeveralObjectsError, match="2 objects on the table: #1 at") as caught:
        table.observe()
    assert "\n" not in str(caught.value) and "click it in the UI" in str(caught.value)
    assert rig.pusher._inner.push_count == 0

    table.choose(np.array(MAIN_XY))
    view = table.observe()
    assert view.pose[:2] == pytest.approx(MAIN_XY, abs=0.006)
    (other,) = table.others
    assert other.pose[:2] == pytest.approx(OTHER_XY, abs=0.006)
    # a push along +x clears the disc: the box moves, the disc does not
    table.push(np.array([0.37, 0.0]), np.array([1.0, 0.0]), 0.0, 0.03)
    after = table.observe()
    assert after.pose[0] > view.pose[0] + 0.01
    assert rig.scene.other_poses()[0][:2] == pytest.approx(OTHER_XY, abs=1e-3)
    assert table.others[0].pose[:2] == pytest.approx(OTHER_XY, abs=0.006)


def test_a_push_into_another_object_is_refused_before_it_moves(rig):
    table = RigTable(rig)
    table.choose(np.array(MAIN_XY))
    table.observe()
    tool_before = np.array(rig.pusher.tool_pose().position)
    box_before = rig.scene.object_pose()
    with pytest.raises(PathBlockedError, match="would hit another object"):
        # from the box's -y side towards +y: the box would be carried into the disc
        table.push(np.array([0.42, -0.04]), np.array([0.0, 1.0]), 0.0, 0.03)
    assert rig.pusher._inner.push_count == 0
    assert np.array(rig.pusher.tool_pose().position) == pytest.approx(tool_before, abs=1e-6)
    assert rig.scene.object_pose() == pytest.approx(box_before, abs=1e-6)
    # the map's pushes: those towards the disc are left out, the others remain
    starts = np.array([[0.42, -0.052], [0.358, 0.0], [0.482, 0.0]])
    ends = starts + np.array([[0.0, 0.03], [0.03, 0.0], [-0.03, 0.0]])
    assert table.blocked(starts, ends).tolist() == [True, False, False]


@pytest.mark.slow
def test_collect_priors_refuses_two_objects_in_one_line_and_pushes_the_picked_one(
    tmp_path, capsys
):
    others = [{"shape": "circle_7", "pose": [*OTHER_XY, 0.0], "height": 0.02}]
    config = write_sim_config(tmp_path / "clutter.yaml", others=others)
    out = tmp_path / "session"
    args = ["collect-priors", "--config", str(config), "--out", str(out), "--pushes", "2"]
    assert main(args) == 2
    error = capsys.readouterr().err.strip()
    assert "\n" not in error and "2 objects on the table" in error and "--pick" in error
    assert not out.exists()  # nothing pushed, nothing left
    assert main([*args, "--pick", f"{MAIN_XY[0]},{MAIN_XY[1]}"]) == 0
    records = [json.loads(line) for line in (out / "pushes.jsonl").read_text().splitlines()]
    seen = [r["after_pose"] for r in records if r.get("kind") == "prior" and "after_pose" in r]
    assert len(seen) == 2
    for pose in seen:  # the box was pushed and seen; the disc only ever an obstacle
        assert np.linalg.norm(np.subtract(pose[:2], MAIN_XY)) < 0.06


def colour_pixels(image: np.ndarray, rgb: tuple[int, int, int]) -> int:
    return int((np.abs(image.astype(int) - rgb).sum(axis=-1) < 60).sum())


def test_the_ui_shows_the_objects_and_a_click_on_one_chooses_it(rig, tmp_path):
    from support import free_port, wait_for

    from pushbot.sessions.operator import Operator
    from pushbot.ui.app import WebUI
    from pushbot.ui.camera import OTHERS_RGB, OUTLINE_RGB
    from pushbot.ui.server import make_server, stop_server

    server = make_server("127.0.0.1", free_port())
    operator = Operator(rig, tmp_path / "serve", pushes=2)
    ui = WebUI(server, operator, token="clutter-t0ken")
    operator.observer.observers.append(ui)
    try:
        assert operator.look()
        operator.wait(60)
        assert isinstance(operator.error, SeveralObjectsError)  # none chosen yet: refused
        wait_for(lambda: ui._candidates is not None, 10, "the objects drawn")
        assert ui.scene.others.visible and near(ui.scene.others.points, MAIN_XY)
        assert near(ui.scene.others.points, OTHER_XY)  # both drawn, to click
        assert colour_pixels(ui.camera.image.image, OTHERS_RGB) > 100  # both, to click
        ui._clicked(None, np.array(MAIN_XY))  # a page without the token: view only
        assert table_untouched(operator) and "refused to choose the object" in ui.panel.lines[-1]
        ui.gate._authorised.add(1)  # a page that connected with the token
        ui._clicked(1, np.array(MAIN_XY))
        operator.wait(60)
        assert operator.error is None
        assert operator.table.last_perception.pose[:2] == pytest.approx(MAIN_XY, abs=0.006)
        wait_for(lambda: colour_pixels(ui.camera.image.image, OUTLINE_RGB) > 50, 10, "chosen")
        assert colour_pixels(ui.camera.image.image, OTHERS_RGB) > 30  # the disc, an obstacle
        wait_for(lambda: ui._candidates is operator.table.candidates, 10, "the new look drawn")
        others = ui.scene.others.points  # the disc alone now
        assert near(others, OTHER_XY) and not near(others, MAIN_XY, within=0.055)
        ui._clicked(1, np.array([0.30, -0.15]))  # off every object: the target
        assert operator.target == pytest.approx([0.30, -0.15])
    finally:
        ui.close()
        operator.close()
        stop_server(server)


def near(segments: np.ndarray, xy: tuple[float, float], within: float = 0.065) -> bool:
    """Whether some drawn outline segment lies within `within` of `xy`."""
    middles = segments.mean(axis=1)[:, :2]
    return bool((np.linalg.norm(middles - xy, axis=1) < within).any())


def table_untouched(operator) -> bool:
    return operator.table.chosen_xy is None and not operator.busy


def test_every_part_of_another_object_blocks_and_the_approach_clears_the_tallest():
    """An obstacle in two parts (a handle apart from its body) blocks a path through either; the
    tool travels to a push above the tallest object seen, not only the pushed one."""
    from types import SimpleNamespace

    from pushbot.planning.obstacles import blocked_pushes
    from pushbot.planning.trial import plan_prior

    def found(cells: list[tuple[slice, slice]], height: float = 0.02) -> SimpleNamespace:
        mask = np.zeros((224, 224), np.uint8)
        for rows, cols in cells:
            mask[rows, cols] = 1
        return SimpleNamespace(mask_topdown=mask, metres_per_pixel=0.003, centre=(0.4, 0.0),
                               height_m=height)  # fmt: skip

    pushed = found([(slice(100, 124), slice(60, 84))])  # x 0.246-0.318, y -0.038-0.035
    # a body (x 0.437-0.497) and its handle apart from it (x 0.354-0.366), ahead of the push
    other = found([(slice(100, 124), slice(124, 144)), (slice(100, 124), slice(96, 100))])
    starts = np.array([[0.33, 0.0], [0.29, 0.06]])
    ends = np.array([[0.36, 0.0], [0.29, 0.09]])
    hits = blocked_pushes(pushed, [other], starts, ends, 0.01, 0.00475, 0.01)
    assert hits.tolist() == [True, False]  # the handle is in the first's way, the body is not

    view = SimpleNamespace(mask=pushed.mask_topdown, centre=(0.4, 0.0), pose=np.array(
        [0.28, 0.0, 0.0]))  # fmt: skip
    with pytest.raises(PathBlockedError, match="none of 50 prior pushes"):
        plan_prior(view, np.random.default_rng(0), None,
                   lambda s, e: np.ones(len(s), bool))  # fmt: skip


def test_a_pick_with_no_object_there_is_refused_in_one_line(tmp_path, capsys):
    others = [{"shape": "circle_7", "pose": [*OTHER_XY, 0.0], "height": 0.02}]
    config = write_sim_config(tmp_path / "clutter.yaml", others=others)
    out = tmp_path / "session"
    assert main(["collect-priors", "--config", str(config), "--out", str(out), "--pushes", "1",
                 "--pick", "0.30,-0.2"]) == 2  # fmt: skip
    error = capsys.readouterr().err.strip()
    assert "\n" not in error and "no object at (0.300, -0.200) m" in error
    assert not out.exists()


def test_the_tool_travels_above_a_taller_neighbour(rig):
    table = RigTable(rig)
    table.choose(np.array(MAIN_XY))
    table.observe()
    seen = table.last_perception
    tall = type(seen.others[0])(**{**vars(seen.others[0]), "height_m": 0.12})
    seen.others = [tall]
    assert table._approach(seen) >= 0.12 + 0.02 + rig.config.pusher.tip_radius - 1e-9
    seen.others = []
    assert table._approach(seen) == pytest.approx(table.heights.approach)

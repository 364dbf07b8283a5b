"""The operator mends a grouping: pieces picked with several --pick points (perceive,
collect-priors), a Shift-click in the UI, or `RigTable.choose(..., join=...)` become one object,
which is what is tracked, pushed, recorded and twinned; a pick that joins nothing, a pick off
the table and pieces of two objects are refused in one line with nothing written or moved."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from shapely.geometry import Polygon
from support import free_port, wait_for, write_sim_config

from calibration.grid import bridge_parts
from pushbot.cli import main
from pushbot.planning.rig_table import RigTable
from pushbot.rig.build import build_rig

REAL = Path(__file__).resolve().parent / "data" / "real" / "clutter_primesense"
PERCEIVE = ["perceive", "--depth", str(REAL / "depth_0.npy"), "--color", str(REAL / "color_0.png"),
            "--K", "525", "525", "319.5", "239.5", "--camera-pose", str(REAL / "primesense.tf"),
            "--workspace", "0.24", "0.62", "-0.3", "0.3"]  # fmt: skip
MAIN_XY = (0.42, 0.0)  # rect_10x8 (10 x 8 cm), as in test_rig_clutter
PIECE_XY = (0.42, 0.0675)  # a 6 x 3.5 cm block 1 cm beyond the box's +y side: a "piece"
FAR_XY = (0.42, -0.1175)  # another 6 cm beyond its -y side: another object
BOX_M2, DISC_M2 = 0.10 * 0.08, 0.06 * 0.035


def objects(tmp_path: Path, name: str) -> list[dict]:
    return json.loads((tmp_path / name / "objects.json").read_text())["objects"]


def test_bridge_parts_makes_one_outline_of_pieces_apart():
    mask = np.zeros((40, 40), np.uint8)
    mask[5:15, 5:15] = 1
    mask[5:15, 25:35] = 1  # 10 cells to the right
    bridged = bridge_parts(mask, 3)
    count, _ = cv2.connectedComponents(bridged)
    assert count == 2  # the background and one body
    assert (bridged >= mask).all()  # nothing of the pieces lost
    added = np.argwhere(bridged > mask)
    assert 20 <= len(added) <= 70  # a band about 3 cells wide over the 10-cell gap, no more
    assert added[:, 1].min() >= 13 and added[:, 1].max() <= 26  # in the gap, not around
    assert bridge_parts(mask[:, :20], 3).sum() == mask[:, :20].sum()  # one part: unchanged


def test_perceive_joins_the_pieces_picked_and_refuses_bad_picks(tmp_path, capsys):
    assert main([*PERCEIVE, "--largest", "--out", str(tmp_path / "all")]) == 0
    listing = objects(tmp_path, "all")
    capsys.readouterr()
    # the two nearest objects of the frame (the shark and the small bottle lie side by side)
    xy = [np.array([o["pose"]["x_m"], o["pose"]["y_m"]]) for o in listing]
    pairs = [(i, j) for i in range(len(xy)) for j in range(i + 1, len(xy))]
    gaps = {(i, j): Polygon(listing[i]["outline_table_m"]).distance(
        Polygon(listing[j]["outline_table_m"])) for i, j in pairs}  # fmt: skip
    i, j = min(gaps, key=gaps.get)
    assert gaps[(i, j)] < 0.03
    picks = [f"{xy[i][0]:.4f},{xy[i][1]:.4f}", f"{xy[j][0]:.4f},{xy[j][1]:.4f}"]
    out = tmp_path / "joined"
    assert main([*PERCEIVE, "--pick", picks[0], "--pick", picks[1], "--out", str(out),
                 "--json"]) == 0  # fmt: skip
    chosen = json.loads(capsys.readouterr().out)
    assert chosen["joined_pieces"] == 2 and chosen["objects_found"] == len(listing) - 1
    parts = listing[i]["area_m2"] + listing[j]["area_m2"]
    assert parts * 0.999 <= chosen["area_m2"] <= parts * 1.25  # the two and the band between
    twin = Polygon(chosen["outline"]["vertices"])  # one outline: the twin is the whole object
    assert twin.is_valid and twin.area == pytest.approx(chosen["area_m2"], rel=0.25)
    mask = cv2.imread(str(out / "mask_topdown.png"), cv2.IMREAD_GRAYSCALE)
    assert cv2.connectedComponents((mask > 0).astype(np.uint8))[0] == 2  # one body
    labels = cv2.imread(str(out / "objects_image.png"), cv2.IMREAD_GRAYSCALE)
    assert len(np.unique(labels)) - 1 == len(listing) - 1

    far = max(gaps, key=gaps.get)
    bad = {
        "all fall on object": [picks[0], picks[0]],
        "is off the table": [picks[0], "0.9,0.0"],
        "no object at (0.300, 0.250) m": [picks[0], "0.30,0.25"],
        "they are two objects, not pieces of one": [
            f"{xy[far[0]][0]:.4f},{xy[far[0]][1]:.4f}", f"{xy[far[1]][0]:.4f},{xy[far[1]][1]:.4f}"
        ],
    }
    for expected, points in bad.items():
        target = tmp_path / "refused"
        args = [a for p in points for a in ("--pick", p)]
        assert main([*PERCEIVE, *args, "--out", str(target)]) == 2, expected
        error = capsys.readouterr().err.strip()
        assert "\n" not in error and expected in error, error
        assert not target.exists()  # nothing written


@pytest.fixture
def pieces_rig(tmp_path):
    others = [{"shape": "rect_6x3.5", "pose": [*PIECE_XY, 0.0], "height": 0.02},
              {"shape": "rect_6x3.5", "pose": [*FAR_XY, 0.0], "height": 0.02}]  # fmt: skip
    config = write_sim_config(tmp_path / "pieces.yaml", others=others)
    rig = build_rig(config)
    with rig:
        yield rig


def test_a_joined_object_is_tracked_as_one_and_its_pieces_are_no_obstacles(pieces_rig):
    table = RigTable(pieces_rig)
    table.choose(np.array(MAIN_XY), join=[np.array(PIECE_XY)])
    table.observe()
    seen = table.last_perception
    assert seen.stats["joined_pieces"] == 2 and len(seen.parts_xy) == 2
    assert seen.area_m2 == pytest.approx(BOX_M2 + DISC_M2, rel=0.15)
    (other,) = table.others  # the far disc only: the joined piece is no obstacle
    assert other.pose[:2] == pytest.approx(FAR_XY, abs=0.006)
    first_mask = seen.mask_topdown.copy()
    table.observe()  # tracked: joined again at the next look
    again = table.last_perception
    assert again.stats["joined_pieces"] == 2
    overlap = (again.mask_topdown & first_mask).sum() / (again.mask_topdown | first_mask).sum()
    assert overlap > 0.9
    with pytest.raises(Exception, match="they are two objects, not pieces of one"):
        table.join_at(np.array(FAR_XY))  # the far disc is another object
    assert table.last_perception is again and table.parts_xy == again.parts_xy


def test_collect_priors_with_two_picks_pushes_the_joined_object(tmp_path, capsys):
    others = [{"shape": "rect_6x3.5", "pose": [*PIECE_XY, 0.0], "height": 0.02}]
    config = write_sim_config(tmp_path / "pieces.yaml", others=others)
    out = tmp_path / "session"
    pick = [f"{MAIN_XY[0]},{MAIN_XY[1]}", f"{PIECE_XY[0]},{PIECE_XY[1]}"]
    args = ["collect-priors", "--config", str(config), "--out", str(out), "--pushes", "1"]
    assert main([*args, "--pick", pick[0], "--pick", pick[0]]) == 2
    error = capsys.readouterr().err.strip()
    assert "\n" not in error and "they join nothing" in error and not out.exists()
    assert main([*args, "--pick", pick[0], "--pick", pick[1]]) == 0
    reference = np.load(out / "views" / "reference.npz")
    area = reference["mask_topdown"].sum() * 0.003**2  # the recorded view: the whole object
    assert area == pytest.approx(BOX_M2 + DISC_M2, rel=0.15)


def test_a_shift_click_in_the_ui_joins_a_piece(pieces_rig, tmp_path):
    from test_ui_controls import Page
    from viser import _messages

    from pushbot.sessions.operator import Operator
    from pushbot.ui.app import WebUI
    from pushbot.ui.server import make_server, stop_server

    token, port = "join-t0ken", free_port()
    server = make_server("127.0.0.1", port)
    operator = Operator(pushes=2, rig=pieces_rig, root=tmp_path / "serve")
    ui = WebUI(server, operator, token=token)
    operator.observer.observers.append(ui)
    page = Page(server, port, f"?token={token}")
    try:
        wait_for(lambda: ui.gate.allowed(page.client_id), 20, "the page's authorisation")

        def click(xy: tuple[float, float], modifier: str | None) -> None:
            page.send(_messages.ScenePointerMessage(
                event_type="click", ray_origin=(xy[0], xy[1], 0.5),
                ray_direction=(0.0, 0.0, -1.0), screen_pos=((0.5, 0.5),), modifier=modifier,
            ))  # fmt: skip

        assert operator.look()
        operator.wait(60)  # three objects, none chosen: refused, all drawn to click
        wait_for(lambda: ui._candidates is not None, 10, "the objects drawn")
        click(MAIN_XY, None)  # chooses the box
        wait_for(lambda: operator.table.last_perception is not None and not operator.busy, 60,
                 "the box chosen and seen")  # fmt: skip
        assert len(operator.table.others) == 2
        click(FAR_XY, "shift")  # 8 cm away: another object, refused in the log
        wait_for(lambda: "not pieces of one" in "\n".join(ui.panel.lines), 30, "the refusal")
        wait_for(lambda: not operator.busy, 30, "the refusal's end")
        assert "joined_pieces" not in operator.table.last_perception.stats
        click(PIECE_XY, "shift")  # the disc beside it: joined
        wait_for(lambda: "joined_pieces" in operator.table.last_perception.stats
                 and not operator.busy, 60, "the piece joined")  # fmt: skip
        seen = operator.table.last_perception
        assert seen.area_m2 == pytest.approx(BOX_M2 + DISC_M2, rel=0.15)
        assert len(operator.table.others) == 1  # the far disc
        assert any("joined: the object is 2 pieces" in line for line in ui.panel.lines)
    finally:
        page.close()
        ui.close()
        operator.close()
        stop_server(server)

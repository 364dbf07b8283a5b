"""The UI's camera view: the overlay (mask outline, next push, target) drawn where the geometry
puts them, a WebUI on a real viser server updating its image after a look and a plan from the
simulated rig, and the image in the panel of the page headless Chromium renders."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from support import free_port, open_page, wait_for

from pushbot.model.loader import load_predictor
from pushbot.planning.sim_table import SimTable
from pushbot.planning.trial import Trial, collect_priors
from pushbot.rig.build import build_rig
from pushbot.sessions.observers import Look, Observer
from pushbot.sessions.operator import Operator
from pushbot.ui.app import WebUI
from pushbot.ui.camera import MAX_WIDTH, OUTLINE_RGB, camera_overlay, placeholder, project
from pushbot.ui.server import make_server, operator_url, stop_server
from sim_backend.properties import draw_configurations
from sim_backend.shapes import get_shape

ROOT = Path(__file__).resolve().parents[1]
TOKEN = "t0ken-for-camera-tests"
GREY_BLUE = (40, 90, 200)  # RGB (out in BGR, this would read (200, 90, 40), the arrow blue)

# A camera 35 cm above (0.4, 0) looking straight down, image x along base -y, image y along
# base -x (as the simulated rig's eye-in-hand camera), 1280x960 so the overlay halves it.
HEIGHT, FX, FY, CX, CY = 0.35, 1230.0, 1230.0, 639.5, 479.5
T_BASE_CAMERA = np.array([[0, -1, 0, 0.4], [-1, 0, 0, 0.0], [0, 0, -1, HEIGHT], [0, 0, 0, 1.0]])


def pixel(x: float, y: float, scale: float = 0.5) -> tuple[int, int]:
    """(row, column) of table point (x, y) in the halved image, by hand for this camera."""
    u = FX * -(y - 0.0) / HEIGHT + CX
    v = FY * -(x - 0.4) / HEIGHT + CY
    return round((v + 0.5) * scale - 0.5), round((u + 0.5) * scale - 0.5)


def is_red(rgb: np.ndarray) -> bool:
    return bool(rgb[0] > 200 and rgb[1] < 70 and rgb[2] < 70)


def test_the_overlay_draws_the_outline_the_push_and_the_target_where_they_are():
    colour = np.zeros((960, 1280, 3), np.uint8)
    colour[:] = GREY_BLUE
    mask = np.zeros((960, 1280), np.uint8)
    mask[300:500, 400:800] = 255  # halved: rows 150..249, columns 200..399
    K = np.array([FX, FY, CX, CY])
    start, end, target = (0.30, 0.05), (0.33, 0.05), (0.46, -0.12)
    uv, front = project(K, T_BASE_CAMERA, np.eye(4), np.array([start, end]))
    assert front.all()  # the same pinhole by hand and by `project` (full size)
    assert np.allclose(uv[0], [FX * -0.05 / HEIGHT + CX, FY * 0.1 / HEIGHT + CY])

    out = camera_overlay(colour, mask, K, T_BASE_CAMERA, np.eye(4), (start, end), target)
    assert out.shape == (480, MAX_WIDTH, 3) and out.dtype == np.uint8
    # the mask's outline, on its edges and nowhere inside or far from it
    for r, c in ((150, 300), (249, 300), (200, 200), (200, 399)):
        assert np.abs(out[r, c].astype(int) - OUTLINE_RGB).max() < 40, (r, c, out[r, c])
    assert tuple(out[200, 300]) == GREY_BLUE and tuple(out[20, 20]) == GREY_BLUE
    # the arrow from the projected start to the projected end (and not beyond its ends)
    (r0, c0), (r1, c1) = pixel(*start), pixel(*end)
    assert c0 == c1 and r0 - r1 > 40  # a 3 cm push is ~53 px here, upwards in the image
    for f in (0.0, 0.1, 0.5, 0.9, 1.0):
        r, c = round(r0 + f * (r1 - r0)), round(c0 + f * (c1 - c0))
        assert is_red(out[r, c]), (f, out[r, c])
    assert tuple(out[r0 + 12, c0]) == GREY_BLUE and tuple(out[r1 - 12, c1]) == GREY_BLUE
    # the target: a ring with a cross on its projected point
    rt, ct = pixel(*target)
    assert is_red(out[rt, ct]) and is_red(out[rt, ct + 12]) and is_red(out[rt - 20, ct])

    # a target out of view draws nothing; without intrinsics only the outline is drawn
    away = camera_overlay(colour, mask, K, T_BASE_CAMERA, np.eye(4), (start, end), (2.0, 2.0))
    plain = camera_overlay(colour, mask, K, T_BASE_CAMERA, np.eye(4), (start, end))
    assert np.array_equal(away, plain) and not np.array_equal(plain, out)
    bare = camera_overlay(colour, mask, None, T_BASE_CAMERA, np.eye(4), (start, end), target)
    assert not any(is_red(p) for p in bare.reshape(-1, 3)[::7])
    # a tilted table: the push is drawn where T_world_table puts it, not at base (x, y)
    T_world_table = np.eye(4)
    T_world_table[:3, 3] = (0.02, 0.0, 0.0)  # the table frame 2 cm further along base x
    shifted = camera_overlay(colour, mask, K, T_BASE_CAMERA, T_world_table, (start, end))
    r, c = pixel(start[0] + 0.02 + 0.015, start[1])  # the middle of the moved arrow
    assert is_red(shifted[r, c])


def shows_only(shown: np.ndarray, a: dict, push=None, target=None) -> bool:  # noqa: ANN001
    """Whether `shown` is the look's colour image with the mask's outline in magenta on its
    edge, and changed nowhere but there and within reach of the push's arrow and the target's
    marker (found from the geometry alone: the mask's edge, the projected points)."""
    from scipy import ndimage

    colour = a["colour"][..., :3]
    mask = a["mask_image"] > 0
    edge = mask ^ ndimage.binary_erosion(mask)
    reach = ndimage.distance_transform_edt(~edge) <= 4  # the outline is 3 px wide
    rows, cols = np.mgrid[: mask.shape[0], : mask.shape[1]]
    geometry = (a["K"], a["T_base_camera"], a["T_world_table"])
    if push is not None:  # the arrow with its halo, and its head's sides (0.35 of its length)
        (p0, p1), _ = project(*geometry, np.array(push))
        radius = 0.35 * np.linalg.norm(p1 - p0) + 8
        for f in np.linspace(0.0, 1.0, 40):
            u, v = p0 + f * (p1 - p0)
            reach |= (cols - u) ** 2 + (rows - v) ** 2 <= radius**2
    if target is not None:  # a ring of 12 px with a cross of 24 px, and its halo
        u, v = project(*geometry, np.array([target]))[0][0]
        reach |= (cols - u) ** 2 + (rows - v) ** 2 <= 30**2
    outlined = np.abs(shown[edge].astype(int) - OUTLINE_RGB).max(axis=1) < 40
    return (
        shown.shape == colour.shape
        and np.array_equal(shown[~reach], colour[~reach])
        and outlined.mean() > 0.9
    )


class Seen(Observer):
    def __init__(self) -> None:
        self.looks: list[Look] = []

    def on_look(self, step: int, look: Look) -> None:
        self.looks.append(look)


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """The simulated rig with its object where a short SimTable trial (same shape, physics
    model) left it, an Operator and its WebUI on a real viser server."""
    shape = get_shape("rect_10x8")
    props = draw_configurations(shape.vertices, shape.name, 0)[1]
    rng = np.random.default_rng(0)
    table = SimTable(shape.vertices, props, np.array([0.42, 0.0, 0.0]))
    rig = build_rig(ROOT / "configs" / "sim.yaml")
    rig.connect()
    port = free_port()
    server = make_server("127.0.0.1", port)
    try:
        trial = Trial(table, load_predictor("physics"), collect_priors(table, rng),
                      np.array([0.40, -0.05]), rng)  # fmt: skip
        rig.scene.place_object(trial.pose)  # the rig's object where the trial's is
        operator = Operator(rig, tmp_path_factory.mktemp("serve"), pushes=3)
        ui = WebUI(server, operator, token=TOKEN)
        seen = Seen()
        operator.observer.observers += [ui, seen]
        yield {"ui": ui, "operator": operator, "trial": trial, "seen": seen, "port": port}
        ui.close()
        operator.close()
    finally:
        stop_server(server)
        rig.disconnect()
        table.close()


def look_and_plan(served) -> tuple[Look, object]:
    """A look through the operator's worker (the session thread), then the trial's plan."""
    ui, seen, trial = served["ui"], served["seen"], served["trial"]
    if "planned" not in served:
        assert served["operator"].look()
        lines = ui.panel.lines
        wait_for(lambda: ui.camera.updates >= 1 and seen.looks, 30, "the look's image",
                 lambda: str(lines))  # fmt: skip
        served["after_look"] = ui.camera.image.image
        served["planned"] = planned = trial.plan()
        ui.on_plan(0, trial, planned)
    return seen.looks[-1], served["planned"]


def test_the_web_ui_shows_the_look_and_then_the_planned_push(served):
    ui, trial = served["ui"], served["trial"]
    if "planned" not in served:
        assert np.array_equal(ui.camera.image.image, placeholder())  # no look yet
        assert not ui.camera.frustum.visible
    look, planned = look_and_plan(served)
    a = look.arrays
    assert a["K"].shape == (4,) and np.allclose(a["K"], [615.0, 615.0, 319.5, 239.5])
    # the projection agrees with perception: the object's centroid lies inside its image mask
    geometry = (a["K"], a["T_base_camera"], a["T_world_table"])
    uv, front = project(*geometry, look.view.pose[:2])
    u, v = uv[0]
    assert front.all() and a["mask_image"][round(v), round(u)] == 255
    colour = a["colour"][..., :3]
    assert colour.shape[1] <= MAX_WIDTH  # shown at full size
    push = (planned.start, planned.end)
    if "after_look" in served:  # drawn on the session's thread, before the plan: the outline
        assert shows_only(served["after_look"], a)  # and nothing else
    shown = ui.camera.image.image
    # the look's image with the outline, the arrow and the target over it, nothing else
    assert shows_only(shown, a, push, trial.target)
    assert not shows_only(shown, a, push)  # the target is drawn
    assert ui.camera.image._data[:2] == b"\xff\xd8"  # sent as JPEG
    # the arrow's middle, over the colour image, is red; so is the target's centre
    (p0, p1), _ = project(*geometry, np.array(push))
    r, c = np.round((p0 + p1) / 2)[::-1].astype(int)
    assert is_red(shown[r, c])
    u, v = project(*geometry, np.array([trial.target]))[0][0]
    assert is_red(shown[round(v), round(u)])
    # the frustum sits at the camera's pose, showing the same picture
    assert ui.camera.frustum.visible
    assert np.allclose(ui.camera.frustum.position, a["T_base_camera"][:3, 3], atol=1e-6)
    assert np.array_equal(ui.camera.frustum.image, shown)
    # the next look drops the stale push and keeps the target
    ui.on_look(1, look)
    kept = ui.camera.image.image
    assert shows_only(kept, a, None, trial.target) and is_red(kept[round(v), round(u)])
    ui.on_plan(0, trial, planned)


@pytest.mark.slow
def test_the_page_shows_the_camera_image_in_the_panel(served, browser, tmp_path):
    look_and_plan(served)
    page = open_page(browser, operator_url("127.0.0.1", served["port"], TOKEN))
    page.get_by_text("mask outline (magenta)").wait_for(timeout=60000)
    image = max(
        page.locator("img").all(), key=lambda i: (i.bounding_box() or {"width": 0})["width"]
    )
    page.wait_for_timeout(1500)
    shot = tmp_path / "camera.png"
    page.screenshot(path=str(shot))
    from PIL import Image

    pixels = np.asarray(Image.open(shot).convert("RGB"), dtype=int)
    box = image.bounding_box()
    x0, y0 = int(box["x"]), int(box["y"])
    crop = pixels[y0 : y0 + int(box["height"]), x0 : x0 + int(box["width"])]
    canvas = page.locator("canvas").first.bounding_box()
    assert box["width"] > 200 and canvas["width"] > box["width"]  # beside a wider 3D scene
    magenta = (crop[..., 0] > 180) & (crop[..., 1] < 90) & (crop[..., 2] > 180)
    red = (crop[..., 0] > 180) & (crop[..., 1] < 60) & (crop[..., 2] < 60)
    assert magenta.sum() > 50 and red.sum() > 20, (shot, magenta.sum(), red.sum())

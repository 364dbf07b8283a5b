"""Shared fixtures: a tiny real SimPush dataset and a briefly trained checkpoint."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from pushbot.model.training import TrainConfig, train
from sim_backend.shapes import get_shape
from sim_backend.simpush import GenerationPlan, generate

TINY_SHAPES = ("rect_10x8", "star5_12")  # one train shape, one test shape
SLOW_TIMEOUT_S = 900  # the per-test limit of tests marked slow (the others: pyproject's 180 s)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Slow tests get the longer time limit unless they set their own."""
    for item in items:
        if item.get_closest_marker("slow") and not item.get_closest_marker("timeout"):
            item.add_marker(pytest.mark.timeout(SLOW_TIMEOUT_S))


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """2 shapes x 2 configurations of real simulated pushes (720 pushes)."""
    out = tmp_path_factory.mktemp("simpush") / "tiny"
    plan = GenerationPlan(out=out, shapes=[get_shape(n) for n in TINY_SHAPES], configs=2, seed=0)
    generate(plan, workers=2, progress=False)
    return out


@pytest.fixture(scope="session")
def tiny_checkpoint(tiny_dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An `anp` checkpoint after a few steps (for loading and evaluation tests, not accuracy)."""
    out = tmp_path_factory.mktemp("ckpt") / "anp.pt"
    train(TrainConfig(data=tiny_dataset, model="anp", out=out, epochs=1, max_steps=2,
                      batch_size=4, tuples_per_config=8, progress=False))  # fmt: skip
    return out


@pytest.fixture(scope="session")
def _prior_session_once(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from pushbot.cli import main

    out = tmp_path_factory.mktemp("priors") / "session"
    config = Path(__file__).resolve().parents[1] / "configs" / "sim.yaml"
    assert main(["collect-priors", "--config", str(config), "--out", str(out)]) == 0
    return out


@pytest.fixture
def prior_session(_prior_session_once: Path, tmp_path: Path) -> Path:
    """A copy of one recorded 12-push `collect-priors` session on `configs/sim.yaml`, made once
    per run (a test may add trials to its copy)."""
    copy = tmp_path / "session"
    shutil.copytree(_prior_session_once, copy)
    return copy


@pytest.fixture(scope="session")
def long_session_once(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One recorded 30-push `collect-priors` session on `configs/sim.yaml` (the paper's §5.4
    count), made once per run: read it, never write into it."""
    from pushbot.cli import main

    out = tmp_path_factory.mktemp("long") / "box"
    config = Path(__file__).resolve().parents[1] / "configs" / "sim.yaml"
    assert main(["collect-priors", "--config", str(config), "--out", str(out),
                 "--pushes", "30"]) == 0  # fmt: skip
    return out


@pytest.fixture(scope="session")
def browser():  # noqa: ANN201 - Playwright's Browser
    """One headless Chromium for every browser test of the run (each opens its own tabs)."""
    from playwright.sync_api import sync_playwright
    from support import CHROMIUM, CHROMIUM_ARGS

    assert Path(CHROMIUM).exists(), "Chromium is missing: scripts/test.sh installs it"
    with sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        yield chromium
        chromium.close()

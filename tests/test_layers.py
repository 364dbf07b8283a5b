"""The direction of imports between the layers, and the shape of the `pushbot` package.

`pushbot_base` (files, progress bars, the top-down grid) is under everything and imports none of
ours; `hardware` may import `pushbot_base` only; `sim_backend` and `calibration` may import those
two (never `pushbot`, and not each other); `pushbot` composes them all. Every
import counts, wherever it sits: at the top, inside a function (a lazy import), under
`if TYPE_CHECKING:`, or as `importlib.import_module("...")` with a literal name. A real rig's code
path does not load pybullet. See `docs/architecture.md`.
"""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("pushbot_base", "hardware", "sim_backend", "calibration", "pushbot")

#: Layer -> the layers of ours it must never import.
FORBIDDEN: dict[str, frozenset[str]] = {
    "pushbot_base": frozenset({"hardware", "sim_backend", "calibration", "pushbot"}),
    "hardware": frozenset({"sim_backend", "calibration", "pushbot"}),
    "sim_backend": frozenset({"pushbot", "calibration"}),
    "calibration": frozenset({"pushbot", "sim_backend"}),
    "pushbot": frozenset(),
}

#: The real rig's code path: importing any of these must not load the simulator.
REAL_RIG_MODULES = (
    "pushbot.rig.build",
    "pushbot.planning.trial",
    "pushbot.planning.rig_table",
    "pushbot.sessions.runners",
    "pushbot.sessions.operator",
    "pushbot.sessions.recording",
    "pushbot.sessions.jobs",
    "pushbot.ui.app",
    "pushbot.ui.serve",
    # the model (training and evaluation read shards, they do not simulate)
    "pushbot.model.tuples",
    "pushbot.model.training",
    "pushbot.model.affordance",
    "pushbot.eval.prediction",
)
SIMULATOR_MODULES = ("pybullet", "sim_backend.bullet", "sim_backend.physics")

MAX_TOP_LEVEL_MODULES = 6
_DYNAMIC_IMPORTERS = {"import_module", "__import__"}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _resolve(module: str | None, level: int, importer: str, is_package: bool) -> str:
    """The absolute name of `from <level dots><module> import ...` written in `importer`."""
    if level == 0:
        return module or ""
    base = importer.split(".")
    if not is_package:
        base = base[:-1]
    base = base[: len(base) - (level - 1)] if level > 1 else base
    return ".".join([*base, module] if module else base)


def imports_of(path: Path) -> list[tuple[int, str]]:
    """Every module `path` imports, as (line, absolute dotted name), lazy imports included."""
    source = path.read_text(encoding="utf-8")
    return imports_in(source, _module_name(path), path.name == "__init__.py", str(path))


def imports_in(
    source: str, importer: str, is_package: bool, filename: str = "<source>"
) -> list[tuple[int, str]]:
    """`imports_of` for the text of module `importer` (a package's `__init__` if `is_package`)."""
    tree = ast.parse(source, filename=filename)
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.extend((node.lineno, alias.name) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(node.module, node.level, importer, is_package)
            found.append((node.lineno, base))
            # `from pkg import mod` may import the submodule pkg.mod.
            found.extend((node.lineno, f"{base}.{alias.name}") for alias in node.names if base)
        elif isinstance(node, ast.Call) and node.args:
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
            first = node.args[0]
            if (
                name in _DYNAMIC_IMPORTERS
                and isinstance(first, ast.Constant)
                and isinstance(first.value, str)
            ):
                found.append((node.lineno, first.value))
    return found


def layer_files(layer: str) -> list[Path]:
    return sorted(p for p in (ROOT / layer).rglob("*.py") if "__pycache__" not in p.parts)


def violations() -> list[str]:
    """`file:line: <layer> imports <name>` for every import against the direction of layers."""
    found: dict[tuple[str, int], str] = {}
    for layer in LAYERS:
        for path in layer_files(layer):
            where = str(path.relative_to(ROOT))
            for line, name in imports_of(path):
                if name.split(".")[0] in FORBIDDEN[layer]:
                    # One entry per import statement: the module, not each imported name.
                    if (where, line) not in found or len(name) < len(found[(where, line)]):
                        found[(where, line)] = name
    return [
        f"{where}:{line}: {name} ({where.split('/')[0]} may not import {name.split('.')[0]})"
        for (where, line), name in sorted(found.items())
    ]


def test_every_layer_has_sources() -> None:
    for layer in LAYERS:
        assert layer_files(layer), f"no Python files under {layer}/"


def test_imports_follow_the_direction_of_layers() -> None:
    bad = violations()
    assert not bad, "imports against the layers:\n" + "\n".join(bad)


def test_the_scanner_sees_lazy_relative_and_dynamic_imports() -> None:
    source = (
        "import importlib\n"
        "def f():\n"
        "    from pushbot.rig import build\n"
        "    from . import types\n"
        "    from ..sim_backend import bullet\n"
        "    importlib.import_module('calibration.handeye')\n"
    )
    found = imports_in(source, "hardware.probe", is_package=False)
    names = {name for _, name in found}
    assert {"pushbot.rig", "pushbot.rig.build", "hardware.types", "sim_backend.bullet"} <= names
    assert (6, "calibration.handeye") in found
    assert imports_in("from . import x\n", "pushbot.rig", is_package=True) == [
        (1, "pushbot.rig"),
        (1, "pushbot.rig.x"),
    ]


_PROBE = r"""
import importlib.abc, json, sys, traceback

WATCH, ROOT = set(sys.argv[2].split(",")), sys.argv[3].rstrip("/") + "/"
first = {}

class Watch(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name in WATCH and name not in first:  # the chain of our files that led here
            first[name] = [f"{f.filename[len(ROOT):]}:{f.lineno}"
                           for f in traceback.extract_stack() if f.filename.startswith(ROOT)]
        return None

sys.meta_path.insert(0, Watch())
importlib.import_module(sys.argv[1])
print(json.dumps({name: first.get(name) for name in WATCH if name in sys.modules}))
"""


@pytest.mark.parametrize("module", REAL_RIG_MODULES)
def test_real_rig_path_does_not_load_the_simulator(module: str, tmp_path: Path) -> None:
    probe = tmp_path / "probe.py"
    probe.write_text(_PROBE)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    run = subprocess.run(
        [sys.executable, str(probe), module, ",".join(SIMULATOR_MODULES), str(ROOT)],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert run.returncode == 0, f"importing {module} failed:\n{run.stderr[-3000:]}"
    loaded = json.loads(run.stdout.strip().splitlines()[-1])
    assert not loaded, f"importing {module} loads the simulator; first import of each, via:\n" + (
        "\n".join(f"  {name}: " + " -> ".join(stack or ["?"]) for name, stack in loaded.items())
    )


def test_pushbot_top_level_is_small() -> None:
    modules = sorted(
        p.name for p in (ROOT / "pushbot").glob("*.py") if p.name not in ("__init__.py",)
    )
    assert len(modules) <= MAX_TOP_LEVEL_MODULES, (
        f"{len(modules)} modules at pushbot/'s top level (at most {MAX_TOP_LEVEL_MODULES}): "
        f"{', '.join(modules)}"
    )


def test_every_pushbot_package_has_an_init_with_a_docstring() -> None:
    problems: list[str] = []
    dirs = {p.parent for p in (ROOT / "pushbot").rglob("*.py") if "__pycache__" not in p.parts}
    for directory in sorted(dirs):
        init = directory / "__init__.py"
        where = init.relative_to(ROOT)
        if not init.exists():
            problems.append(f"{where}: missing")
            continue
        doc = ast.get_docstring(ast.parse(init.read_text(encoding="utf-8")))
        if not doc or not doc.strip():
            problems.append(f"{where}:1: no module docstring")
    assert not problems, "\n".join(problems)

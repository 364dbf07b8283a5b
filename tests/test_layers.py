"""The direction of imports between the layers, and the shape of the `pushbot` package.

`pushbot_base` (files, progress bars, the top-down grid) is under everything and imports none of
ours; `hardware` may import `pushbot_base` only; `sim_backend` and `calibration` may import those
two (never `pushbot`, and not each other); `pushbot` composes them all. Every
import counts, wherever it sits: at the top, inside a function (a lazy import), under
`if TYPE_CHECKING:`, or as `importlib.import_module("...")` with a literal name. A real rig's code
path does not load pybullet. Inside `pushbot`, each subpackage (its `__init__` docstring) and each
top-level module (its docstring) states what it may import, as `May import: a, b.` and
optionally `May import lazily: c.` (only inside a function); the tests hold every import to
it. No module imports itself through others (a cycle), lazily or not. See
`docs/architecture.md`.
"""

from __future__ import annotations

import ast
import builtins
import json
import os
import re
import subprocess
import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ARCHITECTURE = ROOT / "docs" / "architecture.md"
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


def lazy_lines(source: str) -> set[int]:
    """The lines of the imports in `source` that sit inside a function (run only when called)."""
    lines: set[int] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
            for inner in ast.walk(node):
                if isinstance(inner, ast.Import | ast.ImportFrom | ast.Call):
                    lines.add(inner.lineno)
    return lines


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


# --- the rules inside `pushbot`, as each package states them -------------------------------

_RULE = re.compile(r"^May import( lazily)?:\s*(.+?)\.(?:\s|$)", re.MULTILINE | re.DOTALL)
_ENTRY = re.compile(r"[a-z_][a-z0-9_]*(\.[a-z_][a-z0-9_]*)*")


@dataclass(frozen=True)
class Rule:
    """What the package or module `unit` may import besides itself: `allowed` anywhere, `lazily`
    inside a function only (each entry stands for the module and everything under it)."""

    unit: str
    allowed: frozenset[str]
    lazily: frozenset[str] = frozenset()


def parse_rule(unit: str, doc: str) -> Rule:
    """The rule stated in the docstring `doc` of `unit`; a missing rule or a malformed entry is
    an error (a rule that cannot be read must not pass as one that allows nothing)."""
    found: dict[bool, list[str]] = {False: [], True: []}
    for match in _RULE.finditer(doc):
        entries = [e.strip().strip("`") for e in match.group(2).split(",")]
        bad = [e for e in entries if not _ENTRY.fullmatch(e)]
        if bad:
            raise ValueError(f"{unit}: unreadable entries in its rule: {bad}")
        found[bool(match.group(1))].extend(entries)
    if not found[False] and not found[True]:
        raise ValueError(f"{unit}: its docstring states no 'May import: ...' rule")
    return Rule(unit, frozenset(found[False]), frozenset(found[True]))


def _covered(name: str, entries: Iterable[str]) -> bool:
    """`name` is an entry, lies under one, or is a package on the way to one."""
    return any(
        name == e or name.startswith(e + ".") or e.startswith(name + ".") for e in entries
    )


def breaks(rule: Rule, name: str, lazy: bool) -> bool:
    """Whether importing `name` (inside a function if `lazy`) breaks `rule`; only our packages
    are ruled."""
    if name.split(".")[0] not in LAYERS or _covered(name, [rule.unit]):
        return False
    return not (_covered(name, rule.allowed) or (lazy and _covered(name, rule.lazily)))


def rule_violations(rule: Rule, imports: Iterable[tuple[str, int, str, bool]]) -> list[str]:
    """`file:line: name (...)` for each import statement in `imports` (where, line, name, lazy)
    that breaks `rule`, one entry per statement (its module, not each imported name)."""
    found: dict[tuple[str, int], str] = {}
    for where, line, name, lazy in imports:
        if breaks(rule, name, lazy):
            if (where, line) not in found or len(name) < len(found[(where, line)]):
                found[(where, line)] = name
    return [
        f"{where}:{line}: {name} ({rule.unit}'s docstring does not allow it)"
        for (where, line), name in sorted(found.items())
    ]


def pushbot_units() -> dict[str, tuple[Path, list[Path]]]:
    """Each subpackage and top-level module of `pushbot`: the file that states its rule and the
    files the rule holds for."""
    units: dict[str, tuple[Path, list[Path]]] = {}
    for path in sorted((ROOT / "pushbot").iterdir()):
        if path.is_dir() and (path / "__init__.py").exists():
            files = sorted(p for p in path.rglob("*.py") if "__pycache__" not in p.parts)
            units[f"pushbot.{path.name}"] = (path / "__init__.py", files)
        elif path.suffix == ".py" and path.name != "__init__.py":
            units[f"pushbot.{path.stem}"] = (path, [path])
    return units


def known_modules() -> set[str]:
    """Every module and package of ours, by dotted name."""
    return {_module_name(p) for layer in LAYERS for p in layer_files(layer)}


def pushbot_rule_violations() -> list[str]:
    known = known_modules()
    bad: list[str] = []
    for unit, (stated_in, files) in pushbot_units().items():
        doc = ast.get_docstring(ast.parse(stated_in.read_text(encoding="utf-8"))) or ""
        try:
            rule = parse_rule(unit, doc)
        except ValueError as err:
            bad.append(f"{stated_in.relative_to(ROOT)}:1: {err}")
            continue
        unknown = sorted(e for e in rule.allowed | rule.lazily if e not in known)
        if unknown:
            bad.append(f"{stated_in.relative_to(ROOT)}:1: {unit}'s rule names no module of ours: "
                       f"{', '.join(unknown)}")  # fmt: skip
        imports = []
        for path in files:
            lazy = lazy_lines(path.read_text(encoding="utf-8"))
            where = str(path.relative_to(ROOT))
            imports.extend((where, line, name, line in lazy) for line, name in imports_of(path))
        bad.extend(rule_violations(rule, imports))
    return bad


def test_every_pushbot_package_keeps_its_stated_rule() -> None:
    bad = pushbot_rule_violations()
    assert not bad, "imports against the rules the pushbot packages state:\n" + "\n".join(bad)


def test_the_rule_checker_finds_what_breaks_a_rule() -> None:
    doc = (
        "A package.\n\nMay import: hardware, `pushbot.model`,\nsim_backend.planar.\n"
        "May import lazily: sim_backend.\n"
    )
    rule = parse_rule("pushbot.probe", doc)
    assert rule == Rule("pushbot.probe", frozenset({"hardware", "pushbot.model",
                                                    "sim_backend.planar"}),
                        frozenset({"sim_backend"}))  # fmt: skip
    source = (
        "import numpy\n"
        "from hardware.errors import InvalidInputError\n"
        "from pushbot.model import affordance\n"
        "from pushbot.planning.trial import Trial\n"
        "from . import helper\n"
        "from sim_backend import planar\n"
        "from sim_backend import physics\n"
        "def f():\n"
        "    from sim_backend.physics import PushWorld\n"
        "    from calibration import perception\n"
    )
    lazy = lazy_lines(source)
    imports = [("probe.py", line, name, line in lazy)
               for line, name in imports_in(source, "pushbot.probe.mod", is_package=False)]
    assert rule_violations(rule, imports) == [
        "probe.py:4: pushbot.planning.trial (pushbot.probe's docstring does not allow it)",
        "probe.py:7: sim_backend.physics (pushbot.probe's docstring does not allow it)",
        "probe.py:10: calibration (pushbot.probe's docstring does not allow it)",
    ]
    with pytest.raises(ValueError, match="states no"):
        parse_rule("pushbot.probe", "May import hardware and calibration.")
    with pytest.raises(ValueError, match="unreadable"):
        parse_rule("pushbot.probe", "May import: hardware and calibration.")


# --- no import cycles ----------------------------------------------------------------------


def import_graph() -> dict[str, set[str]]:
    """Each module of ours -> the modules of ours it imports (lazy imports included): an
    imported name counts as the longest module of ours it starts with."""
    modules = {_module_name(p): p for layer in LAYERS for p in layer_files(layer)}
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        for _, imported in imports_of(path):
            parts = imported.split(".")
            while parts and ".".join(parts) not in modules:
                parts.pop()
            if parts and ".".join(parts) != name:
                graph[name].add(".".join(parts))
    return graph


def cycles(graph: Mapping[str, Iterable[str]]) -> list[list[str]]:
    """The groups of modules that import each other, through others or not (the strongly
    connected components of more than one module, Tarjan's algorithm), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for after in graph.get(node, ()):
            if after not in index:
                visit(after)
                low[node] = min(low[node], low[after])
            elif after in on_stack:
                low[node] = min(low[node], index[after])
        if low[node] == index[node]:
            group = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                group.append(member)
                if member == node:
                    break
            if len(group) > 1:
                found.append(sorted(group))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return sorted(found)


def test_no_module_imports_itself_through_others() -> None:
    found = cycles(import_graph())
    assert not found, "modules that import each other (lazy imports count):\n" + "\n".join(
        " <-> ".join(group) for group in found
    )


def test_the_cycle_finder_finds_cycles() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set(), "e": {"e2"}, "e2": {"e"}}
    assert cycles(graph) == [["a", "b", "c"], ["e", "e2"]]
    assert cycles({"a": {"b"}, "b": set()}) == []
    # a lazy import counts: a function body's import is an edge of the real graph
    source = "def f():\n    from pushbot.model import predictors\n"
    names = {name for _, name in imports_in(source, "pushbot.model.affordance", False)}
    assert "pushbot.model.predictors" in names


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

MODULES, WATCH, ROOT = sys.argv[1].split(","), set(sys.argv[2].split(",")), sys.argv[3]
ROOT = ROOT.rstrip("/") + "/"
first, importing = {}, [None]

class Watch(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name in WATCH and name not in first:  # the module imported, and the chain of our files
            first[name] = [f"{importing[0]}:"] + [
                f"{f.filename[len(ROOT):]}:{f.lineno}"
                for f in traceback.extract_stack() if f.filename.startswith(ROOT)]
        return None

sys.meta_path.insert(0, Watch())
for module in MODULES:  # one process for all: the simulator loaded by any of them is found
    importing[0] = module
    importlib.import_module(module)
print(json.dumps({name: first.get(name) for name in WATCH if name in sys.modules}))
"""


def test_real_rig_path_does_not_load_the_simulator(tmp_path: Path) -> None:
    """Importing each of REAL_RIG_MODULES, one after another in one fresh interpreter, loads no
    simulator module; a failure names the module that did and the chain of imports."""
    probe = tmp_path / "probe.py"
    probe.write_text(_PROBE)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    run = subprocess.run(
        [sys.executable, str(probe), ",".join(REAL_RIG_MODULES), ",".join(SIMULATOR_MODULES),
         str(ROOT)],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert run.returncode == 0, f"importing the rig's modules failed:\n{run.stderr[-3000:]}"
    loaded = json.loads(run.stdout.strip().splitlines()[-1])
    assert not loaded, "the real rig's path loads the simulator; first import of each, via:\n" + (
        "\n".join(f"  {name}: " + " -> ".join(stack or ["?"]) for name, stack in loaded.items())
    )


def test_the_probe_names_what_loads_the_simulator(tmp_path: Path) -> None:
    """The probe itself: a module that imports pybullet is caught and named."""
    probe, package = tmp_path / "probe.py", tmp_path / "leaky.py"
    probe.write_text(_PROBE)
    package.write_text("import json\nimport pybullet\n")
    run = subprocess.run(
        [sys.executable, str(probe), "json,leaky", "pybullet", str(tmp_path)],
        cwd=tmp_path, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    loaded = json.loads(run.stdout.strip().splitlines()[-1])
    chain = loaded["pybullet"]
    assert list(loaded) == ["pybullet"] and chain[0] == "leaky:" and "leaky.py:2" in chain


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


# --- docs/architecture.md names every module and every error class ---------------------------


def tree_entries(text: str) -> set[tuple[str, ...]]:
    """The module files the tree of `text` (the code block under "## The tree") names, as
    (package, ..., file name): a line `name/` at the left sets the layer, one indented by two a
    subpackage of it, a file indented by two a module at the layer's top; deeper lines go on."""
    block = text.split("## The tree", 1)[1].split("```", 2)[1]
    named: set[tuple[str, ...]] = set()
    context: list[str] = []
    for line in block.splitlines():
        stripped = line.lstrip(" ")
        indent, first = len(line) - len(stripped), (stripped.split() or [""])[0]
        if indent == 0 and first.endswith("/"):
            context = [first.rstrip("/")]
        elif indent == 2 and context:
            context = [context[0], first.rstrip("/")] if first.endswith("/") else context[:1]
        if indent == 0 or not context:
            continue
        named.update((*context, name) for name in re.findall(r"[A-Za-z_][\w]*\.py\b", line))
    return named


def module_entries() -> set[tuple[str, ...]]:
    """Every module file of ours but the packages' `__init__.py`, as `tree_entries` names it."""
    return {
        p.relative_to(ROOT).parts
        for layer in LAYERS
        for p in layer_files(layer)
        if p.name != "__init__.py"
    }


def exception_classes() -> dict[str, str]:
    """Every Exception subclass defined in our code -> `file:line` (through its bases: builtin
    exceptions and our own, by name)."""
    classes: dict[str, tuple[list[str], str]] = {}
    for layer in LAYERS:
        for path in layer_files(layer):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.ClassDef):
                    bases = [b.attr if isinstance(b, ast.Attribute) else getattr(b, "id", "")
                             for b in node.bases]  # fmt: skip
                    classes[node.name] = (bases, f"{path.relative_to(ROOT)}:{node.lineno}")

    def builtin_exception(name: str) -> bool:
        value = getattr(builtins, name, None)
        return isinstance(value, type) and issubclass(value, BaseException)

    found: dict[str, str] = {}
    grew = True
    while grew:
        grew = False
        for name, (bases, where) in classes.items():
            if name not in found and any(builtin_exception(b) or b in found for b in bases):
                found[name] = where
                grew = True
    return found


def test_architecture_names_every_module() -> None:
    named = tree_entries(ARCHITECTURE.read_text(encoding="utf-8"))
    missing = sorted("/".join(parts) for parts in module_entries() - named)
    assert not missing, "modules docs/architecture.md's tree does not name:\n" + "\n".join(missing)
    stale = sorted("/".join(parts) for parts in named - module_entries())
    assert not stale, "docs/architecture.md's tree names modules that are gone:\n" + "\n".join(
        stale
    )


def test_architecture_names_every_error_class() -> None:
    text = ARCHITECTURE.read_text(encoding="utf-8")
    errors = exception_classes()
    assert {"PushbotError", "SessionFault", "SeveralObjectsError", "Terminated"} <= set(errors)
    missing = sorted(f"{where}: {name}" for name, where in errors.items()
                     if f"`{name}`" not in text)  # fmt: skip
    assert not missing, "error classes docs/architecture.md does not name:\n" + "\n".join(missing)


def test_the_tree_reader_places_files_in_their_package() -> None:
    text = (
        "## The tree\n\n```\nhardware/   the layer\n  errors.py types.py   the errors\n"
        "pushbot/    the app\n  rig/        a rig\n    build.py   drivers (not config.py's)\n"
        "               check.py on a continued line\n  demo.py     the demo\n```\n"
        "Outside the block: stray.py\n"
    )
    assert tree_entries(text) == {
        ("hardware", "errors.py"), ("hardware", "types.py"), ("pushbot", "rig", "build.py"),
        ("pushbot", "rig", "config.py"), ("pushbot", "rig", "check.py"), ("pushbot", "demo.py"),
    }  # fmt: skip

"""`pushbot demo`: the whole method on the pybullet stand-ins, from a fresh install.

An unseen test object with random properties on the simulated table; the simulated eye-in-hand
camera and arm; hand-eye calibration done in the stand-in; the default model (`physics`,
identified from the priors); 12 prior pushes; then the planner pushes the object to a target
30 cm away, all recorded to one .rrd.

May import: pushbot_base, hardware, sim_backend, calibration, pushbot.errors, pushbot.rig,
pushbot.model, pushbot.planning, pushbot.sessions, pushbot.ui.
"""

from __future__ import annotations

import secrets
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hardware.errors import InvalidInputError
from sim_backend.properties import draw_configurations
from sim_backend.shapes import Shape, get_shape, load_polygon_file, select_shapes

ROOT = Path(__file__).resolve().parents[1]
SIM_CONFIG = ROOT / "configs" / "sim.yaml"
#: The demo's table: wider than configs/sim.yaml's so that a target 30 cm from wherever the
#: priors leave the object fits inside it (5 cm in from its edges), within the arm's reach.
WORKSPACE = ([0.12, -0.30, 0.0], [0.60, 0.30, 0.30])
#: Where the object starts: a region from which a 30 cm target fits the workspace.
START_REGION = ((0.26, 0.30), (-0.14, -0.10))
#: The demo's objects keep their centre of mass within this fraction of the half-extent and
#: weigh at least MIN_MASS_KG. (Chosen when light, off-centre objects still tipped over in the
#: simulator; they no longer do, docs/simulator.md, but the demo's measured runs in
#: docs/operator.md were made with these limits, so they stay until those are measured again.)
MAX_COM_FRACTION = 0.3
MIN_MASS_KG = 0.3


@dataclass(frozen=True)
class DemoObject:
    shape: Shape
    pose: tuple[float, float, float]  # x, y m, yaw deg
    mass: float
    surface_friction: float
    contact_friction: float
    com: tuple[float, float]
    inertia_ratio: float
    #: The polygon file the shape came from, if not the library.
    source: str | None = None

    def describe(self) -> str:
        return (
            f"{self.shape.name}: {self.mass:.2f} kg, friction table {self.surface_friction:.2f}"
            f" / pusher {self.contact_friction:.2f}, centre of mass ({self.com[0] * 1000:+.0f}, "
            f"{self.com[1] * 1000:+.0f}) mm, inertia x{self.inertia_ratio:.2f}"
        )


def pick_object(seed: int, name: str | None = None, polygon: Path | None = None) -> DemoObject:
    """A held-out test shape (or `name`, or a polygon file's) with one of its SimPush property
    draws."""
    rng = np.random.default_rng(seed)
    if polygon is not None:
        shape = load_polygon_file(polygon)
    elif name:
        shape = get_shape(name)
    else:
        shapes = select_shapes("test")
        shape = shapes[int(rng.integers(len(shapes)))]
    props = draw_configurations(shape.vertices, shape.name, seed)[int(rng.integers(200))]
    half = np.ptp(shape.vertices, axis=0) / 2
    com = np.clip([props.com_x, props.com_y], -MAX_COM_FRACTION * half, MAX_COM_FRACTION * half)
    (x0, x1), (y0, y1) = START_REGION
    pose = (float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1)), float(rng.uniform(-180, 180)))
    return DemoObject(
        shape,
        pose,
        max(MIN_MASS_KG, float(props.mass)),
        float(props.surface_friction),
        float(props.contact_friction),
        (float(com[0]), float(com[1])),
        float(np.clip(props.inertia_ratio, 0.05, 20.0)),
        str(polygon) if polygon is not None else None,
    )


def write_rig_config(directory: Path, obj: DemoObject, handeye: str | None = None) -> Path:
    """The demo's rig: configs/sim.yaml with the demo object (and the hand-eye file once made)."""
    document = yaml.safe_load(SIM_CONFIG.read_text())
    document["scene"] = {
        "shape": obj.shape.name,
        **({"polygon": str(Path(obj.source).resolve())} if obj.source else {}),
        "pose": list(obj.pose),
        "mass": obj.mass,
        "surface_friction": obj.surface_friction,
        "contact_friction": obj.contact_friction,
        "com": list(obj.com),
        "inertia_ratio": obj.inertia_ratio,
    }
    document["safety"]["workspace_min"], document["safety"]["workspace_max"] = WORKSPACE
    if handeye:
        document["camera"]["handeye"] = handeye
    path = directory / "rig.yaml"
    directory.mkdir(parents=True, exist_ok=True)
    path.write_text("# written by pushbot demo\n" + yaml.safe_dump(document, sort_keys=False))
    return path


def calibrate(directory: Path, obj: DemoObject) -> tuple[Path, dict[str, Any]]:
    """Hand-eye calibration in the stand-in (a board on the table), then the rig that uses it."""
    from pushbot.rig.handeye import run_handeye

    bare = write_rig_config(directory, obj)
    report = run_handeye(bare, directory / "handeye.yaml", progress=False)
    return write_rig_config(directory, obj, "handeye.yaml"), report


def target_after_priors(operator: Any, spec: str | None, seed: int) -> np.ndarray:
    from pushbot.sessions.runners import PRIOR, open_priors
    from pushbot.sessions.targets import target_from_spec

    done, _ = open_priors(operator.root / "priors").pushes(PRIOR)
    if not done:
        raise InvalidInputError("the prior pushes did not complete")
    pose = np.asarray(done[-1]["after_pose"], dtype=float)
    return target_from_spec(spec, pose, 0.3, operator.rig.config.safety, seed)


@dataclass(frozen=True)
class DemoRequest:
    """What `pushbot demo` was asked for (see its --help)."""

    headless: bool = False
    #: None: drawn by `check_demo` (and printed, so that the run can be repeated)
    seed: int | None = None
    object: str | None = None
    polygon: Path | None = None
    target: str | None = None
    record: Path | None = None
    out: Path | None = None
    host: str = "127.0.0.1"
    port: int = 8080
    #: the operator token, else `token_file`'s, else $PUSHBOT_TOKEN's, else a random one
    token: str | None = field(default=None, repr=False)
    token_file: Path | None = None
    exit_when_done: bool = False
    json_out: Path | None = None

    @property
    def directory(self) -> Path:
        """The run directory: `out`, which `check_demo` fixes when none was given."""
        if self.out is None:
            raise InvalidInputError("the demo request is not checked yet (check_demo)")
        return self.out

    @property
    def recording(self) -> Path:
        return self.record or self.directory / "demo.rrd"


def fresh_directory(parent: Path, name: str) -> Path:
    """`parent/name`, or the first of `name-2`, `name-3`, ... that does not exist yet."""
    path, n = parent / name, 1
    while path.exists():
        n += 1
        path = parent / f"{name}-{n}"
    return path


def check_demo(request: DemoRequest) -> DemoRequest:
    """Refuse what cannot work before anything starts (one line each, exit code 2); the request
    with its seed drawn (if none was given) and its run directory fixed."""
    from pushbot.sessions.targets import parse_target
    from pushbot.ui.server import check_port

    if request.seed is None:
        request = replace(request, seed=secrets.randbelow(100_000))
    if request.out is None:
        request = replace(request, out=fresh_directory(Path("runs"), f"demo-{request.seed}"))
    check_port(request.port)
    if request.target:  # the demo's table is known: an unreachable target is refused now
        parse_target(request.target, *WORKSPACE)
    out = request.out
    if out is not None and out.exists() and not out.is_dir():
        raise InvalidInputError(f"--out {out} is a file, not a directory")
    if (request.directory / "priors").exists():
        raise InvalidInputError(
            f"{request.directory} holds an earlier demo run: remove it or give --out"
        )
    recording = request.recording
    if recording.suffix != ".rrd":
        raise InvalidInputError(f"--record must name a .rrd file, got {recording}")
    for parent in {recording.parent, *([request.json_out.parent] if request.json_out else [])}:
        if parent.exists() and not parent.is_dir():
            raise InvalidInputError(f"{parent} is a file: it cannot hold the demo's output")
    return request


def run_demo(request: DemoRequest) -> dict[str, Any]:
    """The demo, checked first (`check_demo`), printing as it goes (the UI's address first,
    the recording's path last); its result (also written to `json_out`). With the UI it stays
    up until Ctrl-C unless `exit_when_done`."""
    from pushbot.sessions.observers import MessagePrinter, Observer, ProgressObserver
    from pushbot.sessions.operator import Operator, OperatorState
    from pushbot.sessions.recording import read_summary, summary_table
    from pushbot.ui.serve import wait_for_interrupt
    from pushbot.ui.server import (
        check_host,
        open_server,
        operator_token,
        operator_url,
        stop_server,
    )

    request = check_demo(request)
    assert request.seed is not None  # drawn by the check
    out, recording = request.directory, request.recording
    obj = pick_object(request.seed, request.object, request.polygon)
    server = ui = None
    token = ""  # the UI's, set with it
    if not request.headless:
        token = operator_token(request.token, request.token_file)
        check_host(request.host)
        server = open_server(request.host, request.port)  # before the minute of set-up
        print(f"pushbot UI: {operator_url(request.host, server.get_port(), token)}", flush=True)
    print(f"seed {request.seed} (repeat this run with --seed {request.seed}); run directory {out}")
    print(f"object: {obj.describe()}")
    config, report = calibrate(out, obj)
    r = report["residuals"]
    print(
        f"hand-eye calibration in the stand-in: {r['views']} views, reprojection "
        f"{r['reprojection_rms_px']:.2f} px, {r['true_mount_error_mm']:.2f} mm from the true "
        "mount"
    )
    from pushbot.rig.build import build_rig

    rig = build_rig(config)
    rig.connect()
    try:
        observers: list[Observer] = []
        progress = None
        if request.headless:
            from pushbot.planning.planner import POSE_MAX_STEPS

            pose = bool(request.target) and request.target.count(",") == 2
            progress = ProgressObserver(12 + (POSE_MAX_STEPS if pose else 14), "demo pushes")
            observers.append(progress)
        else:
            observers.append(MessagePrinter())
        operator = Operator(rig, out, observers, seed=request.seed, recording=recording)
        operator.planner = "auto"  # lookahead for a pose target, the paper's for a position
        if server is not None:
            from pushbot.ui.app import WebUI

            ui = WebUI(server, operator, token)
            operator.observer.observers.append(ui)
        operator.collect_priors()
        operator.wait()
        _raise_fault(operator)
        if not operator.set_target(target_after_priors(operator, request.target, request.seed)):
            raise InvalidInputError("the target is outside the workspace: unreachable")
        operator.plan()
        operator.wait_for_state(OperatorState.WAITING)
        operator.run()
        operator.wait()
        _raise_fault(operator)
        if progress is not None:
            progress.close()
        trial = operator.trial
        if trial is None:
            raise InvalidInputError("the trial did not start (see the messages above)")
        operator.recorder.close()
        from pushbot.sessions.jobs import trial_summary

        result = {
            "success": bool(trial.success),
            "pushes": int(trial.steps),
            "final_error_m": float(trial.distance),
            "recording": str(recording),
            "object": obj.shape.name,
            **trial_summary(trial),
            "identified": trial.mechanics(),
        }
        if request.headless:
            print(summary_table(read_summary(recording)))
        word = "reached the target" if trial.success else "did not reach the target"
        heading = result["final_heading_error_deg"]
        turned = "" if heading is None else (
            f", {heading:.1f}° from its heading (within {trial.config.heading_threshold_deg:.0f}°)")
        print(
            f"{word} in {trial.steps} pushes ({trial.kind}): {trial.distance * 1000:.0f} mm "
            f"from it (success within {trial.config.threshold_m * 1000:.0f} mm){turned}"
        )
        if result["identified"] is not None:
            from pushbot.sessions.display import mechanics_text

            print(f"identified: {mechanics_text(result['identified'])}")
        if request.json_out:
            from pushbot_base.files import atomic_write_json

            atomic_write_json(request.json_out, result)
        if server is not None and not request.exit_when_done:
            print("the UI stays up for review; Ctrl-C to stop")
            print(f"recording: {recording}", flush=True)
            wait_for_interrupt()
        else:
            print(f"recording: {recording}")
    finally:
        if ui is not None:
            ui.close()
        if server is not None:
            stop_server(server)
        rig.disconnect()
    return result


def _raise_fault(operator: Any) -> None:
    """A device fault that ended the operator's job ends the demo too (exit code 3)."""
    from pushbot.errors import SessionFault

    if isinstance(operator.error, SessionFault):  # the demo has no --resume: its own advice
        raise SessionFault(operator.error.what, "run the demo again (another --seed)") from None

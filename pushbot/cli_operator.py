"""CLI commands for the operator: `serve` (the web UI on a rig) and `demo` (the main job)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from hardware.errors import InvalidInputError

Subparsers = Any  # argparse's private _SubParsersAction


def register(groups: Subparsers, formatter: type) -> None:
    serve = groups.add_parser(
        "serve",
        help="the live operator web UI on a rig (viser)",
        formatter_class=formatter,
        description="Connect to the rig and serve the operator UI: the table, live point cloud, "
        "object outline and pose, pusher, target (click the table or drag it), the "
        "push-affordance heatmap, efficient actions, the next push and the pushes so far; "
        "collect priors, plan, step, run, pause, model choice and an always-visible emergency "
        "stop. Sessions and one .rrd recording go to --out. Binds 127.0.0.1 unless --host says "
        "otherwise; elsewhere an operator token is required for anything that moves the robot.",
        epilog="examples:\n  pushbot serve --config configs/sim.yaml\n"
        "  pushbot serve --config configs/lab.yaml --host 0.0.0.0 --port 8080 --token s3cret",
    )
    serve.add_argument("--config", type=Path, required=True, help="rig YAML (configs/*.yaml)")
    serve.add_argument("--host", default="127.0.0.1")
    serve.add_argument("--port", type=int, default=8080)
    serve.add_argument("--token", help="operator token (required off 127.0.0.1)")
    serve.add_argument("--out", type=Path, help="session directory (default runs/serve-TIME)")
    serve.add_argument(
        "--checkpoint",
        type=Path,
        action="append",
        default=[],
        help="another model to offer beside the shipped one (repeatable)",
    )
    serve.add_argument("--pushes", type=int, default=12, help="prior pushes per session")
    serve.set_defaults(run=_serve)

    demo = groups.add_parser(
        "demo",
        help="the whole method on the stand-ins: calibrate, 12 priors, push to a target 30 cm away",
        formatter_class=formatter,
        description="No hardware, no downloads: a pybullet table with an unseen test object of "
        "random properties, the simulated camera and arm, hand-eye calibration in the stand-in, "
        "the shipped checkpoint, 12 prior pushes, then planning to a target 30 cm away - live in "
        "the web UI (address printed first) and recorded to a .rrd (path printed last). "
        "--headless runs the same without the UI and prints a table of the pushes.",
        epilog="examples:\n  pushbot demo\n  pushbot demo --headless --seed 3 --json runs/demo.json"
        "\n  pushbot demo --object cross_12 --target 0.45,0.12 --record runs/cross.rrd",
    )
    demo.add_argument("--headless", action="store_true", help="no web UI; a summary table")
    demo.add_argument("--seed", type=int, default=0, help="object, properties, start, pushes")
    demo.add_argument("--object", help="a shape of the library (default: a random test shape)")
    demo.add_argument("--target", help="X,Y in the table frame, m (default: 30 cm away)")
    demo.add_argument("--record", type=Path, help="the .rrd to write (default OUT/demo.rrd)")
    demo.add_argument("--out", type=Path, help="the run directory (default runs/demo-SEED)")
    demo.add_argument(
        "--json", type=Path, dest="json_out", help="write success, pushes, final_error_m, recording"
    )
    demo.add_argument("--host", default="127.0.0.1")
    demo.add_argument("--port", type=int, default=8080)
    demo.add_argument("--token", help="operator token (required off 127.0.0.1)")
    demo.add_argument(
        "--exit", action="store_true", help="with the UI: stop serving when the demo is done"
    )
    demo.set_defaults(run=_demo)


def _raise_fault(operator: Any) -> None:
    """A device fault that ended the operator's job ends the demo too (exit code 3)."""
    from hardware.errors import SessionFault

    if isinstance(operator.error, SessionFault):
        raise operator.error


def _check_port(port: int) -> None:
    if not 1 <= port <= 65535:
        raise InvalidInputError("--port must be within 1..65535")


def _check_host(host: str, token: str | None) -> str | None:
    from pushbot.web_ui import LOCAL_HOSTS

    if host in LOCAL_HOSTS:
        return token
    if not token:
        raise InvalidInputError(
            f"--host {host} exposes the robot beyond this machine: give an "
            "operator --token (needed in the URL to move the robot)"
        )
    print(
        f"warning: serving on {host}: anyone who can reach it can watch and e-stop; moving "
        "the robot needs the operator token",
        file=sys.stderr,
    )
    return token


def _start_ui(host: str, port: int, token: str | None, operator_factory: Any) -> tuple[Any, ...]:
    from pushbot.web_ui import WebUI, make_server, operator_url

    try:
        server = make_server(host, port)
    except OSError as exc:
        raise InvalidInputError(f"cannot serve on {host}:{port}: {exc.strerror or exc}") from None
    operator = operator_factory()
    ui = WebUI(server, operator, token)
    operator.observer.observers.append(ui)
    return server, ui, operator, operator_url(host, server.get_port(), token)


def _serve(args: argparse.Namespace) -> int:
    from pushbot.operator import SHIPPED, Operator
    from pushbot.rig import build_rig
    from pushbot.web_ui import stop_server

    token = _check_host(args.host, args.token)
    _check_port(args.port)
    if not 1 <= args.pushes <= 100:
        raise InvalidInputError("--pushes must be within 1..100")
    checkpoints: dict[str, Path | None] = {SHIPPED: None}
    if args.checkpoint:
        from pushbot.checkpoint import load_checkpoint

        for path in args.checkpoint:
            load_checkpoint(path)  # refuse a bad file before serving
            checkpoints[path.name] = path
    out = args.out or Path("runs") / time.strftime("serve-%Y%m%d-%H%M%S")
    rig = build_rig(args.config)
    rig.connect()
    try:
        server, ui, operator, url = _start_ui(
            args.host, args.port, token, lambda: Operator(rig, out, [], checkpoints, args.pushes)
        )
        print(f"pushbot UI: {url}")
        print(f"sessions and recording in {out} (Ctrl-C to stop)")
        operator.look()
        try:
            while True:
                time.sleep(1)
        except KeyboardInterrupt:
            pass
        ui.close()
        operator.close()
        stop_server(server)
        print(f"recording: {operator.recorder.path}")
    finally:
        rig.disconnect()
    return 0


def _demo(args: argparse.Namespace) -> int:
    from pushbot.cli_sessions import check_seed
    from pushbot.demo import WORKSPACE, calibrate, pick_object, target_after_priors
    from pushbot.operator import Operator
    from pushbot.recording import read_summary, summary_table
    from pushbot.rig import build_rig
    from pushbot.sessions import MessagePrinter, ProgressObserver
    from pushbot.web_ui import stop_server

    check_seed(args.seed)
    _check_port(args.port)
    if args.target:  # the demo's table is known: an unreachable target is refused now
        from pushbot.sessions import parse_target

        parse_target(args.target, *WORKSPACE)
    if args.out is not None and args.out.exists() and not args.out.is_dir():
        raise InvalidInputError(f"--out {args.out} is a file, not a directory")
    out = args.out or Path("runs") / f"demo-{args.seed}"
    if (out / "priors").exists():
        raise InvalidInputError(f"{out} holds an earlier demo run: remove it or give --out")
    recording = args.record or out / "demo.rrd"
    if recording.suffix != ".rrd":
        raise InvalidInputError(f"--record must name a .rrd file, got {recording}")
    for parent in {recording.parent, *([args.json_out.parent] if args.json_out else [])}:
        if parent.exists() and not parent.is_dir():
            raise InvalidInputError(f"{parent} is a file: it cannot hold the demo's output")
    obj = pick_object(args.seed, args.object)
    server = ui = token = None
    if not args.headless:
        token = _check_host(args.host, args.token)
        from pushbot.web_ui import make_server, operator_url

        try:  # claim the port before the minute of set-up, so a clash is said at once
            server = make_server(args.host, args.port)
        except OSError as exc:
            raise InvalidInputError(f"cannot serve on {args.host}:{args.port}: {exc}") from None
        print(f"pushbot UI: {operator_url(args.host, server.get_port(), token)}", flush=True)
    print(f"object: {obj.describe()}")
    config, report = calibrate(out, obj)
    r = report["residuals"]
    print(
        f"hand-eye calibration in the stand-in: {r['views']} views, reprojection "
        f"{r['reprojection_rms_px']:.2f} px, {r['true_mount_error_mm']:.2f} mm from the true "
        "mount"
    )
    rig = build_rig(config)
    rig.connect()
    try:
        observers: list[Any] = []
        progress = None
        if args.headless:
            progress = ProgressObserver(12 + 14, "demo pushes")
            observers.append(progress)
        else:
            observers.append(MessagePrinter())
        operator = Operator(rig, out, observers, seed=args.seed, recording=recording)
        if server is not None:
            from pushbot.web_ui import WebUI

            ui = WebUI(server, operator, token)
            operator.observer.observers.append(ui)
        operator.collect_priors()
        operator.wait()
        _raise_fault(operator)
        if not operator.set_target(target_after_priors(operator, args.target, args.seed)):
            raise InvalidInputError("the target is outside the workspace: unreachable")
        operator.plan()
        while operator.busy and operator.state != "waiting for step / run":
            time.sleep(0.05)
        operator.run()
        operator.wait()
        _raise_fault(operator)
        if progress is not None:
            progress.close()
        trial = operator.trial
        if trial is None:
            raise InvalidInputError("the trial did not start (see the messages above)")
        operator.recorder.close()
        result = {
            "success": bool(trial.success),
            "pushes": int(trial.steps),
            "final_error_m": float(trial.distance),
            "recording": str(recording),
            "object": obj.shape.name,
            "target": trial.target.tolist(),
        }
        if args.headless:
            print(summary_table(read_summary(recording)))
        word = "reached the target" if trial.success else "did not reach the target"
        print(
            f"{word} in {trial.steps} pushes: {trial.distance * 1000:.0f} mm from it "
            f"(success within {trial.config.threshold_m * 1000:.0f} mm)"
        )
        if args.json_out:
            from sim_backend.simpush import atomic_write

            atomic_write(args.json_out, lambda p: Path(p).write_text(json.dumps(result, indent=2)))
        if server is not None and not args.exit:
            print("the UI stays up for review; Ctrl-C to stop")
            print(f"recording: {recording}", flush=True)
            try:
                while True:
                    time.sleep(1)
            except KeyboardInterrupt:
                pass
        else:
            print(f"recording: {recording}")
    finally:
        if ui is not None:
            ui.close()
        if server is not None:
            stop_server(server)
        rig.disconnect()
    return 0

"""`pushbot serve`: a rig, its operator and the web UI over it, until Ctrl-C."""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path


def serve(
    config: Path,
    host: str,
    port: int,
    token: str,
    out: Path | None = None,
    checkpoints: Sequence[Path] = (),
    pushes: int = 12,
    nominal_mount: bool = False,
) -> Path:
    """Serve the operator UI for the rig of `config` (sessions and one recording in `out`);
    prints the operator's address (the one line with `token`) first and the recording's path
    last, which it returns. A real camera without hand-eye file needs `nominal_mount`."""
    from pushbot.model.predictors import PHYSICS
    from pushbot.rig.build import build_rig, camera_mount, load_rig_config
    from pushbot.sessions.operator import SHIPPED, Operator
    from pushbot.ui.app import WebUI
    from pushbot.ui.server import open_server, operator_url, stop_server

    # the default first: the quasi-static model identified from the priors (no file)
    models: dict[str, Path | None] = {PHYSICS: None, SHIPPED: None}
    if checkpoints:
        from pushbot.model.checkpoint import load_checkpoint

        for path in checkpoints:
            load_checkpoint(path)  # refuse a bad file before serving
            models[path.name] = path
    out = out or Path("runs") / time.strftime("serve-%Y%m%d-%H%M%S")
    rig_config = load_rig_config(config)
    camera_mount(rig_config, nominal_mount)  # refused before anything connects
    rig = build_rig(rig_config)
    rig.connect()
    try:
        server = open_server(host, port)
        operator = Operator(rig, out, [], models, pushes, nominal_mount=nominal_mount)
        ui = WebUI(server, operator, token)
        operator.observer.observers.append(ui)
        print(f"pushbot UI: {operator_url(host, server.get_port(), token)}")
        try:  # from here on, Ctrl-C or SIGTERM ends it cleanly (exit 0)
            operator.look()
            print(f"sessions and recording in {out} (Ctrl-C to stop)", flush=True)
            wait_for_interrupt()
        except KeyboardInterrupt:
            pass
        ui.close()
        operator.close()
        stop_server(server)
        print(f"recording: {operator.recorder.path}")
    finally:
        rig.disconnect()
    return operator.recorder.path


def wait_for_interrupt() -> None:
    """Sleep until Ctrl-C (a UI that stays up)."""
    try:
        while True:
            time.sleep(1)
    except KeyboardInterrupt:
        pass

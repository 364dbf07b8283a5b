"""rerun's viewer for a recording: native, or its web viewer for a machine without a display."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import urllib.parse
from pathlib import Path

from hardware.errors import InvalidInputError


def has_display() -> bool:
    """Whether a native window can open: always on macOS and Windows, an X11 or Wayland
    display elsewhere."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def open_viewer(recording: Path, web: bool = False, port: int = 9090) -> int:
    """Run rerun's viewer on `recording` until it is closed (or Ctrl-C); its exit code."""
    viewer = [sys.executable, "-m", "rerun", str(recording)]
    if web:
        if not 1 <= port <= 65534:
            raise InvalidInputError("--port must be within 1..65534")
        grpc = port + 1
        viewer[3:3] = ["--serve-web", "--web-viewer-port", str(port), "--port", str(grpc)]
        proxy = urllib.parse.quote(f"rerun+http://localhost:{grpc}/proxy", safe="")
        print(f"rerun web viewer: http://127.0.0.1:{port}?url={proxy} (Ctrl-C to stop)")
    else:
        if not has_display():
            raise InvalidInputError(
                "no display to open rerun's native viewer on (DISPLAY and WAYLAND_DISPLAY are "
                f"not set): serve it to a browser instead, pushbot review {recording} --web"
            )
        print(f"opening the rerun viewer: {' '.join(viewer)}")
    # its own process group: rerun's launcher starts the viewer as a child of its own, and
    # Ctrl-C here must stop both
    child = subprocess.Popen(viewer, start_new_session=True)
    try:
        return child.wait()
    except KeyboardInterrupt:
        os.killpg(child.pid, signal.SIGTERM)
        child.wait()
        return 0

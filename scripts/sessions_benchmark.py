"""Issue 29's §5.4 run on the simulated rig: `collect-priors --pushes 30` on the 10 planning
objects x 2 property draws of the dataset's (the first two of `draw_configurations`, seed 0),
camera noise and mount as in configs/sim.yaml, then `pushbot evaluate prediction --sessions`.

    .venv/bin/python scripts/sessions_benchmark.py --out runs/sessions --workers 2 \
        --report benchmarks

It writes one rig config and one session directory per object and draw under --out; a session
that is already complete is kept (re-running finishes the rest)."""

from __future__ import annotations

import argparse
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import yaml

from sim_backend.properties import draw_configurations
from sim_backend.shapes import get_shape, shapes_with_polygons

ROOT = Path(__file__).resolve().parents[1]


def session_config(out: Path, name: str, draw: int) -> Path:
    vertices = get_shape(name).vertices
    props = draw_configurations(vertices, name, 0)[draw]
    data = yaml.safe_load((ROOT / "configs" / "sim.yaml").read_text())
    data["scene"].update({
        "shape": name, "mass": props.mass, "surface_friction": props.surface_friction,
        "contact_friction": props.contact_friction, "com": [props.com_x, props.com_y],
        "inertia_ratio": props.inertia_ratio,
    })  # fmt: skip
    path = out / f"{name}-{draw}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def collect(out: Path, name: str, draw: int, pushes: int) -> tuple[str, int]:
    session = out / f"{name}-{draw}"
    config = session_config(out, name, draw)
    args = [sys.executable, "-m", "pushbot.cli", "collect-priors", "--config", str(config),
            "--out", str(session), "--pushes", str(pushes), "--seed", str(draw)]  # fmt: skip
    if (session / "session.json").exists():
        args.append("--resume")
    done = subprocess.run(args, capture_output=True, text=True)
    last = ((done.stdout or done.stderr).strip().splitlines() or [""])[-1]
    return f"{name}-{draw}: {last}", done.returncode


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("runs/sessions"))
    parser.add_argument("--pushes", type=int, default=30)
    parser.add_argument("--draws", type=int, default=2)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--report", type=Path, metavar="DIR",
                        help="then evaluate them (measured and true poses) into DIR, e.g. "
                        "benchmarks")  # fmt: skip
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    jobs = [(s.name, d) for s in shapes_with_polygons("planning", [], "planning")
            for d in range(args.draws)]  # fmt: skip
    with ThreadPoolExecutor(args.workers) as pool:
        for line, code in pool.map(lambda j: collect(args.out, *j, args.pushes), jobs):
            print(line if code == 0 else f"{line} (exit {code})", flush=True)
    if args.report:  # the §5.4 figures on perceived and on exact poses, same draws
        sessions = [str(args.out / f"{name}-{draw}") for name, draw in jobs]
        for poses in ("measured", "true"):
            subprocess.run([sys.executable, "-m", "pushbot.cli", "evaluate", "prediction",
                            "--sessions", *sessions, "--draws", "5", "--poses", poses,
                            "--json", str(args.report / f"sessions-prediction-{poses}.json"),
                            "--markdown", str(args.report / f"sessions-prediction-{poses}.md"),
                            "--no-progress"], check=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

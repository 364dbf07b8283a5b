"""Issue 30's figure: trials of the evaluation drawn from above, the object's outline after every
push, the target (its outline at the target pose, or its disc), the other object and the path.

    .venv/bin/python scripts/plot_lookahead.py --out docs/planning-lookahead.png

Each panel is one trial of `pushbot evaluate planning --seed 1` (the same seeds, objects and
obstacles), run again here with the planner named in its title.
"""

from __future__ import annotations

import argparse
import math
import zlib
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pushbot.eval.planning import WORKSPACE_HALF_M, obstacle_outline  # noqa: E402
from pushbot.model.loader import load_predictor  # noqa: E402
from pushbot.planning.planner import PlannerConfig  # noqa: E402
from pushbot.planning.sim_table import SimTable  # noqa: E402
from pushbot.planning.trial import Trial, collect_priors  # noqa: E402
from sim_backend.properties import draw_configurations  # noqa: E402
from sim_backend.shapes import get_shape  # noqa: E402

#: (task, object, configuration, target, planner) per panel.
PANELS = [
    ("pose", "l_shape_18x8", 0, 1, "lookahead"),
    ("pose", "arrow_16x9", 1, 2, "proposed"),
    ("obstacles", "hexagon_14", 0, 0, "lookahead"),
    ("obstacles", "hexagon_14", 0, 0, "proposed"),
]


def run(task: str, name: str, config: int, target_index: int, planner: str, seed: int = 1):
    """One evaluation trial as `pushbot.eval.planning._run` sets it up; the trial and table."""
    shape = get_shape(name)
    props = draw_configurations(shape.vertices, shape.name, seed)[config]
    trial_seed = zlib.crc32(f"{seed}/{shape.name}/{config}/{target_index}".encode())
    setup = np.random.default_rng(trial_seed)
    yaw, direction = setup.uniform(-math.pi, math.pi, 2)
    heading = setup.uniform(-math.pi, math.pi)
    box = ((-WORKSPACE_HALF_M,) * 2, (WORKSPACE_HALF_M,) * 2)
    table = SimTable(shape.vertices, props, np.array([0.0, 0.0, yaw]), workspace=box)
    rng = np.random.default_rng(trial_seed + 1)
    priors = collect_priors(table, rng)
    point = priors["view"].pose[:2] + 0.3 * np.array([math.cos(direction), math.sin(direction)])
    target = np.r_[point, heading] if task == "pose" else point
    trial = Trial(table, load_predictor("physics"), priors, target, rng, planner,
                  PlannerConfig(max_steps=20))  # fmt: skip
    if task == "obstacles":
        table.set_others([obstacle_outline(shape.vertices, table.world.pose(), trial.target,
                                           trial_seed)])  # fmt: skip
    poses = [trial.pose.copy()]
    while not trial.done:
        try:
            trial.execute(trial.plan())
        except Exception:  # a touch or no push left: the trial ends, drawn as it is
            break
        poses.append(trial.pose.copy())
    return trial, table, np.array(poses)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/planning-lookahead.png"))
    args = parser.parse_args()
    fig, axes = plt.subplots(1, len(PANELS), figsize=(4.2 * len(PANELS), 4.4))
    for ax, (task, name, config, target_index, planner) in zip(axes, PANELS, strict=True):
        trial, table, poses = run(task, name, config, target_index, planner)
        for k, pose in enumerate(poses):
            ring = trial.outline_at(pose)
            shade = 0.25 + 0.75 * k / max(len(poses) - 1, 1)
            ax.fill(*ring.T, color=(0.2, 0.4, 0.8, 0.08 + 0.25 * shade), lw=0)
            ax.plot(*np.vstack([ring, ring[:1]]).T, color=(0.2, 0.4, 0.8, shade), lw=0.8)
        ax.plot(poses[:, 0], poses[:, 1], "k.-", lw=0.8, ms=3)
        if len(trial.target) == 3:
            ring = trial.outline_at(trial.target)
            ax.plot(*np.vstack([ring, ring[:1]]).T, "r--", lw=1.5, label="target pose")
        else:
            circle = plt.Circle(trial.target, trial.config.threshold_m, color="r", fill=False,
                                ls="--", lw=1.5, label="target (3 cm)")  # fmt: skip
            ax.add_patch(circle)
        for other in table.others:
            ax.fill(*other.T, color="0.35", label="other object")
        heading = trial.heading_error
        turned = "" if heading is None else f", {abs(math.degrees(heading)):.0f}° off"
        word = "reached" if trial.success else ("touched" if trial.collided else "missed")
        ax.set_title(f"{task}: {name}\n{planner}: {word} in {trial.steps} pushes "
                     f"({trial.distance * 1000:.0f} mm{turned})", fontsize=9)  # fmt: skip
        ax.set_aspect("equal")
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=7, loc="best")
        table.close()
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

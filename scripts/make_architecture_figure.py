"""Draw the path of the data through pushbot, `docs/architecture.png` (boxes and arrows).

One box per step, from the depth frame to the pusher, each naming the module that does it and
coloured by its layer; the session log and recording sit beside the loop, fed by every step.

Usage: ``python scripts/make_architecture_figure.py [--out PATH]``
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import FancyBboxPatch, Patch  # noqa: E402

from pushbot_base.files import atomic_write  # noqa: E402

DEFAULT_OUT = Path(__file__).resolve().parent.parent / "docs" / "architecture.png"

#: Fill colour of each layer.
LAYER_COLOURS = {
    "hardware": "#dbe7f5",
    "calibration": "#dff0d8",
    "pushbot": "#fde9cf",
}
BOX_W, BOX_H = 2.75, 1.55

# (key, x centre, y centre, title, modules, what comes out, layer)
STEPS = [
    ("frame", 1.8, 6.0, "1  Depth frame", "hardware/realsense.py\nsim_backend/sim_camera.py",
     "Frame: depth + intrinsics\n+ T_base_camera", "hardware"),
    ("perception", 5.1, 6.0, "2  Perception", "calibration/perception.py\n(pointcloud, tracking)",
     "top-down mask + pose (x, y, θ)", "calibration"),
    ("priors", 8.4, 6.0, "3  Priors", "pushbot/planning/trial.py\ncollect_priors",
     "12 pushes: starts, ends,\noutcomes (dx, dy, dθ)", "pushbot"),
    ("model", 11.7, 6.0, "4  Model", "pushbot/model/affordance.py\n(networks, checkpoint)",
     "mean + std of (dx, dy, dθ)\nfor ~500 actions", "pushbot"),
    ("planner", 11.7, 1.9, "5  Planner", "pushbot/planning/planner.py\n(trial.Trial.plan)",
     "map once; then from each new\npose one push (contact, angle)", "pushbot"),
    ("safety", 7.0, 1.9, "6  Safety layer", "hardware/safety.py\nSafePusher",
     "PushCommand within limits,\nor SafetyError", "hardware"),
    ("pusher", 2.3, 1.9, "7  Pusher", "hardware/xarm.py\nsim_backend/sim_arm.py",
     "the arm pushes the object", "hardware"),
]  # fmt: skip

RECORD = (6.75, 3.95, 4.3, 1.15)  # x centre, y centre, width, height


def draw_box(ax, x: float, y: float, title: str, modules: str, out: str, layer: str) -> None:
    ax.add_patch(
        FancyBboxPatch(
            (x - BOX_W / 2, y - BOX_H / 2),
            BOX_W,
            BOX_H,
            boxstyle="round,pad=0.04,rounding_size=0.12",
            facecolor=LAYER_COLOURS[layer],
            edgecolor="#333333",
            lw=1.4,
        )
    )
    ax.text(x, y + 0.52, title, ha="center", va="center", fontsize=13, weight="bold")
    ax.text(x, y + 0.07, modules, ha="center", va="center", fontsize=9.5, family="monospace")
    ax.text(
        x, y - 0.5, out, ha="center", va="center", fontsize=9.5, style="italic", color="#333333"
    )


def arrow(
    ax,
    start,
    end,
    label: str = "",
    style: str = "-|>",
    dashed: bool = False,
    rad: float = 0.0,
    colour: str = "#222222",
    offset=(0.0, 0.0),
) -> None:
    ax.annotate(
        "",
        xy=end,
        xytext=start,
        arrowprops=dict(
            arrowstyle=style,
            lw=1.3 if dashed else 2.0,
            color=colour,
            linestyle=(0, (4, 3)) if dashed else "-",
            connectionstyle=f"arc3,rad={rad}",
            shrinkA=2,
            shrinkB=2,
            mutation_scale=16,
        ),
    )
    if label:
        mx = (start[0] + end[0]) / 2 + offset[0]
        my = (start[1] + end[1]) / 2 + offset[1]
        ax.text(
            mx,
            my,
            label,
            ha="center",
            va="center",
            fontsize=9.5,
            color=colour,
            bbox=dict(facecolor="white", edgecolor="none", pad=1.0),
        )


def draw(out: Path) -> Path:
    fig, ax = plt.subplots(figsize=(13.5, 7.6))
    ax.set_xlim(0.2, 13.4)
    ax.set_ylim(0.55, 7.55)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.text(
        0.35,
        7.3,
        "pushbot: the path of the data (one planning trial on a rig)",
        fontsize=15,
        weight="bold",
        va="center",
    )

    boxes = {}
    for key, x, y, title, modules, what, layer in STEPS:
        draw_box(ax, x, y, title, modules, what, layer)
        boxes[key] = (x, y)
    half_w, half_h = BOX_W / 2, BOX_H / 2

    def right(k):
        return boxes[k][0] + half_w, boxes[k][1]

    def left(k):
        return boxes[k][0] - half_w, boxes[k][1]

    def bottom(k):
        return boxes[k][0], boxes[k][1] - half_h

    def top(k):
        return boxes[k][0], boxes[k][1] + half_h

    arrow(ax, right("frame"), left("perception"))
    arrow(ax, right("perception"), left("priors"))
    arrow(ax, right("priors"), left("model"))
    arrow(ax, bottom("model"), top("planner"), "predicted\noutcomes", offset=(0.75, 0.0))
    arrow(ax, left("planner"), right("safety"), "PushCommand\n(rig_table.py)")
    arrow(ax, left("safety"), right("pusher"), "checked")
    # The loop: the object moved, so the camera looks again (next prior or next planned push).
    start = (boxes["pusher"][0] - 0.9, boxes["pusher"][1] + half_h)
    end = (boxes["frame"][0] - 0.4, boxes["frame"][1] - half_h)
    arrow(ax, start, end, "object moved:\nlook again", colour="#1f4e9a", offset=(-0.55, 0.0))

    # The record beside the loop.
    rx, ry, rw, rh = RECORD
    ax.add_patch(
        FancyBboxPatch(
            (rx - rw / 2, ry - rh / 2),
            rw,
            rh,
            boxstyle="round,pad=0.04,rounding_size=0.12",
            facecolor="white",
            edgecolor="#7a4d00",
            lw=1.4,
            linestyle=(0, (5, 3)),
        )
    )
    ax.text(
        rx,
        ry + 0.3,
        "Recording, beside the loop",
        ha="center",
        va="center",
        fontsize=12,
        weight="bold",
        color="#7a4d00",
    )
    ax.text(
        rx,
        ry - 0.17,
        "pushbot/sessions/log.py  (records + views)\npushbot/sessions/recording.py  (rerun .rrd)",
        ha="center",
        va="center",
        fontsize=9.5,
        family="monospace",
    )
    for key in ("perception", "priors"):
        arrow(
            ax,
            bottom(key),
            (min(max(boxes[key][0], rx - rw / 2 + 0.3), rx + rw / 2 - 0.3), ry + rh / 2),
            dashed=True,
            colour="#7a4d00",
        )
    arrow(ax, top("safety"), (boxes["safety"][0], ry - rh / 2), dashed=True, colour="#7a4d00")
    ax.text(
        rx + rw / 2 + 0.12,
        ry - 0.05,
        "every look,\nplan and push\n(sessions/observers.py)",
        fontsize=9,
        color="#7a4d00",
        va="center",
        ha="left",
    )

    ax.legend(
        handles=[
            Patch(facecolor=c, edgecolor="#333333", label=name) for name, c in LAYER_COLOURS.items()
        ],
        loc="lower center",
        bbox_to_anchor=(0.5, -0.035),
        ncol=3,
        fontsize=10,
        frameon=False,
        title="layer (fill colour); a sim_backend/ module is the pybullet "
        "stand-in behind the same interface",
        title_fontsize=10,
    )
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(out, lambda tmp: fig.savefig(tmp, dpi=110))
    plt.close(fig)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="PNG to write")
    print(draw(parser.parse_args().out))


if __name__ == "__main__":
    main()

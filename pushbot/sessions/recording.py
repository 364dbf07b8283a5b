"""rerun recordings of sessions and trials, and reading them back (`pushbot review`).

One timeline, `push`: look k is the state before push k (prior pushes first, then the trial's).
Entities (base frame, metres):

```
world/table, world/points, world/object/outline, world/target, world/tool_path
world/target/outline         a pose target: the object's outline placed at it (red)
world/plan/ghosts            the lookahead's planned sequence: the object's outline at each
                             predicted pose (faded orange), at every plan
world/heatmap                the map's contacts coloured by cost (dark = best)
world/actions/representative, world/actions/efficient, world/actions/chosen   pusher paths
camera/colour, camera/mask, depth, topdown/mask
outcome/{predicted,measured}/{dx_mm,dy_mm,dtheta_deg}, cost/chosen, distance_to_target_mm
heading_error_deg            a pose target: the heading still to turn after each push (signed)
push/summary                 one row per push (read back by `pushbot review --summary`)
log                          text messages
```
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from hardware.errors import InvalidInputError
from pushbot.planning.trial import Trial, View
from pushbot.sessions.display import (
    PredictionTally,
    colours,
    map_geometry,
    mechanics_text,
    outline,
)
from pushbot.sessions.log import SessionLog
from pushbot.sessions.observers import Look, Observer

SUMMARY_ENTITY = "/push/summary"
TARGET_OUTLINE_ENTITY = "world/target/outline"
GHOSTS_ENTITY = "world/plan/ghosts"
HEADING_ERROR_ENTITY = "heading_error_deg"
TARGET_RGB = [255, 0, 0]
GHOST_RGBA = [255, 140, 0, 90]  # the object's orange, faded
TARGET_LIFT_M, GHOST_LIFT_M = 0.003, 0.0025  # above the table, under the pushes' arrows
SUMMARY_COLUMNS = ("push", "phase", "index", "angle_deg", "predicted_dx", "predicted_dy",
                   "predicted_dtheta_deg", "measured_dx", "measured_dy", "measured_dtheta_deg",
                   "cost", "distance_m", "interrupted")  # fmt: skip


def blueprint() -> Any:
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="/world", name="table"),
            rrb.Vertical(
                rrb.Tabs(
                    rrb.Spatial2DView(origin="/camera", name="camera + mask"),
                    rrb.Spatial2DView(origin="/depth", name="depth"),
                ),
                rrb.Spatial2DView(origin="/topdown", name="top-down mask"),
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/outcome", name="predicted vs measured (mm, °)"),
                rrb.Tabs(
                    rrb.TimeSeriesView(
                        origin="/distance_to_target_mm", name="distance to target (mm)"
                    ),
                    rrb.TimeSeriesView(origin="/heading_error_deg", name="heading error (°)"),
                    rrb.TimeSeriesView(origin="/cost", name="cost of the chosen push"),
                    rrb.TimeSeriesView(origin="/prediction", name="prediction error (mm, °)"),
                ),
                rrb.TextLogView(origin="/log", name="log"),
            ),
            column_shares=[3, 2, 2],
        ),
        collapse_panels=True,
    )


class Recorder(Observer):
    """Writes a session's looks, maps, plans and pushes to an .rrd file as they happen."""

    def __init__(self, path: Path, name: str, limits: Any = None) -> None:
        """`limits`: the rig's safety limits (the table's height and workspace), if known."""
        import rerun as rr

        self.rr = rr
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rec = rr.RecordingStream("pushbot", recording_id=name)
        self.rec.save(self.path, default_blueprint=blueprint())
        self.table_z = table_z = float(limits.table_z) if limits is not None else 0.0
        if limits is not None:  # the workspace, with 5 cm of table around it
            (x0, y0, _), (x1, y1, _) = limits.workspace_min, limits.workspace_max
            centre, size = [(x0 + x1) / 2, (y0 + y1) / 2], [x1 - x0 + 0.1, y1 - y0 + 0.1]
        else:
            centre, size = [0.4, 0.0], [0.6, 0.7]
        self.offset = 0  # trial pushes follow the prior pushes on the timeline
        self.tool_path: list[np.ndarray] = []
        #: the planned pushes' predicted vs measured motion, and their errors (a trial's)
        self.tally = PredictionTally()
        self._arrows: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {
            "measured": [], "predicted": []}  # fmt: skip
        self._ghosts = False  # whether planned ghosts are on the recording now
        # masks: the background clear, the object a translucent orange over the camera image
        self.rec.log(
            "/",
            rr.AnnotationContext(
                [(0, "background", (0, 0, 0, 0)), (1, "object", (255, 140, 0, 150))]
            ),
            static=True,
        )
        self.rec.log(
            "world/table",
            rr.Boxes3D(
                centers=[[*centre, table_z - 0.01]],
                sizes=[[*size, 0.02]],
                colors=[[205, 190, 160]],
            ),
            static=True,
        )

    def _time(self, step: int) -> None:
        self.rec.set_time("push", sequence=self.offset + step)

    def on_look(self, step: int, look: Look) -> None:
        rr, a = self.rr, look.arrays
        self._time(step)
        if "points" in a:
            self.rec.log(
                "world/points",
                rr.Points3D(a["points"], colors=a.get("point_colours"), radii=0.0015),
            )
        self.rec.log(
            "world/object/outline",
            rr.LineStrips3D(
                [outline(look.view.mask, look.view.centre, self.table_z)],
                colors=[[255, 140, 0]],
                radii=0.002,
            ),
        )
        if "colour" in a:
            self.rec.log("camera/colour", rr.Image(a["colour"]))
            self.rec.log("depth", rr.DepthImage(a["depth"], meter=1.0))
            self.rec.log(
                "camera/mask", rr.SegmentationImage((a["mask_image"] > 0).astype(np.uint8))
            )
        self.rec.log("topdown/mask", rr.SegmentationImage(look.view.mask.astype(np.uint8)))
        if "tool_xyz" in a:
            self.tool_path.append(np.asarray(a["tool_xyz"], dtype=float))
            self.rec.log(
                "world/tool_path",
                rr.LineStrips3D([np.array(self.tool_path)], colors=[[120, 120, 255]]),
            )

    def on_map(self, trial: Trial) -> None:
        rr, target = self.rr, trial.target
        heading = f" · heading {math.degrees(target[2]):.0f}°" if len(target) == 3 else ""
        self.rec.log(
            "world/target",
            rr.Points3D(
                [[*target[:2], self.table_z + 0.003]],
                colors=[[255, 0, 0]],
                radii=0.01,
                labels=[f"target{heading}"],
            ),
        )
        if len(target) == 3:  # the object's footprint at the pose it should end at
            ring = self._closed(trial.outline_at(target), TARGET_LIFT_M)
            strips = rr.LineStrips3D([ring], colors=[TARGET_RGB], radii=0.0015)
            self.rec.log(TARGET_OUTLINE_ENTITY, strips)
        else:  # a position target (perhaps after a pose): no footprint
            self.rec.log(TARGET_OUTLINE_ENTITY, rr.Clear(recursive=False))
        self._log_ghosts(None)  # a new trial or target: the last plan's sequence is stale

    def _closed(self, ring: np.ndarray, lift: float) -> np.ndarray:
        """(K+1, 3) a table-frame outline (K, 2), closed and `lift` above the table."""
        ring = np.asarray(ring, dtype=float)
        closed = np.vstack([ring, ring[:1]])
        return np.c_[closed, np.full(len(closed), self.table_z + lift)]

    def _log_ghosts(self, trial: Trial | None) -> None:
        """The planned sequence's predicted footprints (cleared when there is none)."""
        sequence = None if trial is None else trial.sequence
        if sequence is None:
            if self._ghosts:
                self.rec.log(GHOSTS_ENTITY, self.rr.Clear(recursive=False))
            self._ghosts = False
            return
        rings = [self._closed(trial.outline_at(pose), GHOST_LIFT_M) for pose in sequence.poses]
        labels = [f"after push {k + 1}" for k in range(len(rings))]
        self.rec.log(GHOSTS_ENTITY, self.rr.LineStrips3D(rings, colors=[GHOST_RGBA],
                                                         radii=0.001, labels=labels))  # fmt: skip
        self._ghosts = True

    def on_plan(self, step: int, trial: Trial, planned: Any) -> None:
        rr = self.rr
        self._time(step)
        geometry = map_geometry(trial.amap, trial.pose, self.table_z)
        phi = trial.last_costs
        self.rec.log(
            "world/heatmap", rr.Points3D(geometry.contacts, colors=colours(phi), radii=0.003)
        )
        self.rec.log(
            "world/actions/representative",
            rr.Arrows3D(
                origins=geometry.starts,
                vectors=geometry.ends - geometry.starts,
                colors=[[180, 180, 180]],
                radii=0.0005,
            ),
        )
        eff = trial.amap.efficient
        self.rec.log(
            "world/actions/efficient",
            rr.Arrows3D(
                origins=geometry.starts[eff],
                vectors=(geometry.ends - geometry.starts)[eff],
                colors=[[60, 160, 255]],
                radii=0.001,
            ),
        )
        start = np.r_[planned.start, self.table_z + 0.004]
        end = np.r_[planned.end, self.table_z + 0.004]
        self.rec.log(
            "world/actions/chosen",
            rr.Arrows3D(origins=[start], vectors=[end - start], colors=[[255, 0, 0]], radii=0.003),
        )
        self.rec.log("cost/chosen", rr.Scalars([planned.cost]))
        self._log_ghosts(trial)
        mechanics = trial.mechanics()
        if mechanics is not None:  # what the priors identified, where it is on the object now
            x, y = mechanics["pressure_centre_m"]
            self.rec.log("world/pressure_centre", rr.Points3D(
                [[x, y, self.table_z + 0.005]], colors=[[160, 0, 200]],
                radii=max(0.003, max(mechanics["pressure_centre_std_m"])),
                labels=[f"pressure centre · {mechanics_text(mechanics)}"]))  # fmt: skip
            self.rec.log("mechanics/mu_contact", rr.Scalars([mechanics["mu_contact"]]))
            self.rec.log("mechanics/limit_surface_c_mm",
                         rr.Scalars([mechanics["limit_surface_c_m"] * 1000.0]))  # fmt: skip

    def on_push(self, record: dict[str, Any], trial: Trial | None) -> None:
        rr = self.rr
        phase = record["kind"]
        self._time(int(record["index"]))
        before = np.asarray(record["before_pose"], dtype=float)
        after = np.asarray(record["after_pose"], dtype=float)
        measured = np.r_[after[:2] - before[:2], math.degrees(after[2] - before[2])]
        predicted = np.asarray(record.get("predicted", [np.nan] * 3), dtype=float)
        predicted = np.r_[predicted[:2], math.degrees(predicted[2])]
        for name, values in (("measured", measured), ("predicted", predicted)):
            for axis, v in zip(
                ("dx_mm", "dy_mm", "dtheta_deg"), values * [1000, 1000, 1], strict=True
            ):
                if np.isfinite(v):
                    self.rec.log(f"outcome/{name}/{axis}", rr.Scalars([float(v)]))
        distance = float(record.get("distance_m", np.nan))
        if np.isfinite(distance):
            self.rec.log("distance_to_target_mm", rr.Scalars([distance * 1000]))
        target = record.get("target")  # a trial push's (a replayed one's too)
        if target is not None and len(target) == 3:  # a pose: the turn still to make (signed)
            heading = math.remainder(float(target[2]) - float(after[2]), math.tau)
            self.rec.log(HEADING_ERROR_ENTITY, rr.Scalars([math.degrees(heading)]))
        self.rec.log(
            SUMMARY_ENTITY,
            rr.AnyValues(
                phase=phase,
                index=int(record["index"]),
                angle_deg=math.degrees(record["angle"]),
                predicted_dx=predicted[0],
                predicted_dy=predicted[1],
                predicted_dtheta_deg=predicted[2],
                measured_dx=measured[0],
                measured_dy=measured[1],
                measured_dtheta_deg=measured[2],
                cost=float(record.get("cost", np.nan)),
                distance_m=distance,
                interrupted=bool(record.get("interrupted", False)),
            ),
        )
        start = np.r_[record["start"], self.table_z + 0.004]
        end = np.r_[record["end"], self.table_z + 0.004]
        self.rec.log(
            "world/actions/executed",
            rr.Arrows3D(origins=[start], vectors=[end - start], colors=[[0, 200, 0]], radii=0.002),
        )
        self._log_prediction(record, before, after)

    def _log_prediction(self, record: dict[str, Any], before: np.ndarray,
                        after: np.ndarray) -> None:  # fmt: skip
        """A planned push's predicted motion next to the measured one (every push so far, as
        arrows from where the object was), its error and the running mean."""
        errors = self.tally.add(record)
        if errors is None:
            return
        rr, z = self.rr, self.table_z + 0.006
        origin = np.r_[before[:2], z]
        self._arrows["measured"].append((origin, np.r_[after[:2] - before[:2], 0.0]))
        self._arrows["predicted"].append((origin, np.r_[np.asarray(record["predicted"][:2]), 0.0]))
        for name, colour in (("measured", [0, 190, 0]), ("predicted", [255, 160, 0])):
            origins, vectors = zip(*self._arrows[name], strict=True)
            arrows = rr.Arrows3D(origins=list(origins), vectors=list(vectors), colors=[colour],
                                 radii=0.0015)  # fmt: skip
            self.rec.log(f"world/prediction/{name}", arrows)
        self.rec.log("prediction/error_mm", rr.Scalars([errors[0] * 1000]))
        self.rec.log("prediction/error_deg", rr.Scalars([math.degrees(errors[1])]))
        self.rec.log("prediction/mean_error_mm",
                     rr.Scalars([float(np.mean(self.tally.translation)) * 1000]))  # fmt: skip
        self.rec.log("log", rr.TextLog(self.tally.text()))

    def on_message(self, text: str) -> None:
        self.rec.log("log", self.rr.TextLog(text))

    def start_trial(self, prior_pushes: int) -> None:
        """Trial pushes go on the timeline after the session's `prior_pushes`."""
        self.offset = prior_pushes

    def close(self) -> None:
        self.rec.flush()
        self.rec.disconnect()


def replay(log: SessionLog, recorder: Recorder, kind: str) -> None:
    """Write a session's completed pushes from disk into `recorder` (a resumed session's
    recording starts again from what the directory holds)."""
    done, _ = log.pushes(kind)
    shown = None
    for record in done:
        for key, step in (("before_view", record["index"]), ("after_view", record["index"] + 1)):
            if record.get(key) not in (None, shown):  # a push's before is its predecessor's after
                shown = record[key]
                arrays = log.load_view(shown)
                view = View(arrays["mask_topdown"], tuple(arrays["centre"]), arrays["pose"])
                recorder.on_look(step, Look(view, arrays))
        recorder.on_push(record, None)


def read_summary(path: Path) -> list[dict[str, Any]]:
    """The pushes of a recording (one dict per push, `SUMMARY_COLUMNS`), by rerun's reader."""
    from rerun.chunk import RrdReader

    path = Path(path)
    if not path.is_file():
        raise InvalidInputError(f"{path}: no such recording")
    try:
        store = RrdReader(str(path)).store()
        chunks = [c for c in store.stream() if str(c.entity_path) == SUMMARY_ENTITY]
    except Exception as exc:  # rerun raises plain ValueError / OSError for a broken file
        raise InvalidInputError(f"{path}: not a readable rerun recording ({exc})") from None
    rows = []
    for chunk in chunks:
        batch = chunk.to_record_batch()
        names = set(batch.schema.names)
        columns = {n: batch.column(n).to_pylist() for n in SUMMARY_COLUMNS if n in names}
        for i in range(batch.num_rows):
            row = {
                n: (v[i][0] if isinstance(v[i], list) and v[i] else v[i])
                for n, v in columns.items()
            }
            rows.append(row)
    return sorted(rows, key=lambda r: r.get("push", 0))


def summary_table(rows: list[dict[str, Any]]) -> str:
    """The pushes as an aligned text table (mm and degrees; `!` marks an interrupted push).
    Columns are two spaces apart, so that names of several words read as one column."""
    header = (
        f"{'push':>4}  {'phase':<6}  {'angle°':>6}  {'pred dx,dy mm':>13}  {'pred dθ°':>8}  "
        f"{'meas dx,dy mm':>13}  {'meas dθ°':>8}  {'cost':>5}  {'remaining mm':>12}"
    )
    lines = [header, "-" * len(header)]

    def mm(a: Any, b: Any) -> str:
        if a is None or not math.isfinite(a):
            return "-"
        return f"{a * 1000:+.1f},{b * 1000:+.1f}"

    def num(v: Any, fmt: str) -> str:
        return "-" if v is None or not math.isfinite(v) else format(v, fmt)

    def phase(r: dict[str, Any]) -> str:  # an interrupted push: not a prior
        return str(r.get("phase", "")) + ("!" if r.get("interrupted") else "")

    for r in rows:
        lines.append(
            f"{r.get('push', 0):>4}  {phase(r):<6}  {num(r.get('angle_deg'), '+.0f'):>6}  "
            f"{mm(r.get('predicted_dx'), r.get('predicted_dy')):>13}  "
            f"{num(r.get('predicted_dtheta_deg'), '+.1f'):>8}  "
            f"{mm(r.get('measured_dx'), r.get('measured_dy')):>13}  "
            f"{num(r.get('measured_dtheta_deg'), '+.1f'):>8}  {num(r.get('cost'), '.2f'):>5}  "
            f"{num((r.get('distance_m') or float('nan')) * 1000, '.0f'):>12}"
        )
    return "\n".join(lines)

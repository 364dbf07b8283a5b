"""`pushbot evaluate prediction --sessions DIR...`: the paper's real-robot protocol (§5.4,
Tables 5 and 6) on a rig's recorded sessions: per session (one object), several draws of 12
pushes as priors and the rest as tests, every model on the same draws.

A push's outcome is its measured pose change (perception's poses: the mask centroid and the
tracked θ), expressed in the object's frame before the push. Where the session holds the
simulator's true poses, the error against the truth and perception's own error per push are
reported too: what the camera costs is a number.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from hardware.errors import InvalidInputError
from pushbot.planning.trial import express_priors
from pushbot.sessions.reading import SessionPush, load_view, read_session

PRIORS = 12
DRAWS = 5
#: The models compared, in the report's order; the networks are the shipped checkpoints.
MODELS = ("physics", "hybrid", "anp", "knn", "prior_mean")


def _rotation(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def object_frame(outcome: np.ndarray, theta: float) -> np.ndarray:
    """(dx, dy, dθ) in table axes to the object's frame at heading `theta`."""
    return np.r_[_rotation(-theta) @ outcome[:2], outcome[2]]


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def true_outcome(push: SessionPush, centroid: np.ndarray) -> np.ndarray | None:
    """The simulator's true change of the object's centroid (`centroid`: in the polygon's frame,
    which the simulator's poses are of) in table axes, and dθ; None without the truth."""
    if push.true_before is None or push.true_after is None:
        return None
    b, a = push.true_before, push.true_after
    cb = b[:2] + _rotation(float(b[2])) @ centroid
    ca = a[:2] + _rotation(float(a[2])) @ centroid
    return np.r_[ca - cb, _wrap(float(a[2] - b[2]))]


class _Reference:
    """kNN and the prior mean on expressed priors (the registry's references, table frame)."""

    def __init__(self, name: str) -> None:
        self.name = name

    def set_object(self, mask, mpp, starts, ends, outcomes) -> None:  # noqa: ANN001
        self._starts, self._ends, self._outcomes = starts, ends, outcomes

    def predict(self, starts: np.ndarray, ends: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.name == "prior_mean":
            mean = np.repeat(self._outcomes.mean(0, keepdims=True), len(starts), 0)
        else:
            act = np.c_[self._starts, self._ends]
            query = np.c_[starts, ends]
            nearest = np.linalg.norm(query[:, None] - act[None], axis=2).argmin(1)
            mean = self._outcomes[nearest]
        return mean, np.full_like(mean, np.nan)


def load_models(
    names: tuple[str, ...] = MODELS,
    checkpoints: list[Path] | None = None,
    model_std: Path | None = None,
) -> dict[str, Any]:
    """Each model's predictor: physics (with `model_std`'s std constants, where given), the
    shipped networks, the references, and then each of `checkpoints` under its model's name
    and file (a fine-tuned network beside the shipped one)."""
    from pushbot.model.checkpoint import shipped_checkpoint
    from pushbot.model.loader import load_predictor

    models: dict[str, Any] = {}
    for name in names:
        if name in ("knn", "prior_mean"):
            models[name] = _Reference(name)
        elif name == "physics":
            models[name] = load_predictor(name, model_std=model_std)
        else:  # the network shipped beside the default one
            models[name] = load_predictor(name, shipped_checkpoint().with_name(f"{name}.pt"))
    for path in checkpoints or []:
        predictor = load_predictor(None, path)
        label = f"{predictor.name} ({Path(path).name})"
        if label in models:
            raise InvalidInputError(f"--checkpoints names {path} twice")
        models[label] = predictor
    return models


@dataclass(frozen=True)
class DrawPredictions:
    """One draw of one session: every test push's measured outcome (object frame), and per model
    the predicted mean and std (the fitted view's table axes) and the prior residual RMS (the
    physics fit's, else None); `heading` turns the object frame into those axes."""

    tests: list[SessionPush]
    measured: np.ndarray
    truths: list[np.ndarray | None]
    heading: float
    means: dict[str, np.ndarray]
    stds: dict[str, np.ndarray]
    residual_rms: dict[str, np.ndarray | None]

    def errors_in_axes(self, name: str) -> np.ndarray:
        """(N, 3) predicted minus measured, in the axes the std is in."""
        R = _rotation(self.heading)
        measured = np.c_[self.measured[:, :2] @ R.T, self.measured[:, 2]]
        e = self.means[name] - measured
        e[:, 2] = (e[:, 2] + math.pi) % (2 * math.pi) - math.pi
        return e


def read_sessions(directories: list[Path], poses: str = "measured") -> list[tuple]:
    """Each session read with every view (a bad one refused before any work): (directory, meta,
    pushes, views); `poses` "true" puts the simulator's poses for perception's."""
    if poses not in ("measured", "true"):
        raise InvalidInputError(f"--poses {poses!r}: one of measured, true")
    sessions = []
    for directory in directories:
        session = read_session(directory)
        meta, pushes = session.meta, session.pushes
        if len(pushes) < PRIORS + 1:
            raise InvalidInputError(f"{directory}: {len(pushes)} completed pushes; the protocol "
                                    f"needs at least {PRIORS + 1} ({PRIORS} priors and a test)")
        views = {p.view: load_view(Path(directory), p.view) for p in pushes}  # all, first
        if poses == "true":
            pushes = _on_true_poses(directory, meta, pushes)
        sessions.append((Path(directory), meta, pushes, views))
    return sessions


def draw_predictions(
    pushes: list[SessionPush], views: dict[str, Any], centroid: Any, models: dict[str, Any],
    rng: np.random.Generator,
) -> DrawPredictions:
    """One draw of 12 priors and the rest as tests; every model fitted once, as the planner
    does: on one view (the first test push's), every test push moved onto that view's object."""
    order = rng.permutation(len(pushes))
    prior_ids, test_ids = order[:PRIORS], order[PRIORS:]
    records = [(pushes[i].before, pushes[i].start, pushes[i].end, pushes[i].after)
               for i in prior_ids]  # fmt: skip
    reference = pushes[test_ids[0]]
    view = views[reference.view]
    priors = express_priors(records, reference.before)
    tests = [pushes[t] for t in test_ids]
    moved = express_priors([(t.before, t.start, t.end, t.after) for t in tests],
                           reference.before)  # fmt: skip
    centre = view["centre"]  # the predictor's frame is centred on the mask
    means, stds, rms = {}, {}, {}
    for name, model in models.items():
        model.set_object(view["mask_topdown"], view["metres_per_pixel"],
                         priors["starts"] - centre, priors["ends"] - centre,
                         priors["outcomes"])  # fmt: skip
        means[name], stds[name] = model.predict(moved["starts"] - centre, moved["ends"] - centre)
        fit = getattr(model, "fit", None)
        rms[name] = None if fit is None else np.asarray(fit.residual_rms)
    measured = np.array([t.object_outcome() for t in tests])
    truths = [true_outcome(t, centroid) if centroid is not None else None for t in tests]
    return DrawPredictions(tests, measured, truths, float(reference.before[2]), means, stds, rms)


def evaluate_sessions(
    directories: list[Path],
    draws: int = DRAWS,
    seed: int = 0,
    models: dict[str, Any] | None = None,
    bar: Any = None,
    poses: str = "measured",
) -> dict[str, Any]:
    """The §5.4 protocol on the sessions in `directories`. Per session and overall: each
    model's translation and rotation error (object frame, mm and degrees) against the measured
    outcome, the mean measured motion and the error / motion ratio, the fraction of errors
    within 1σ and 2σ of its std; with the simulator's truth also the error against it and
    perception's error per push. `poses`: "measured" (perception's), or "true" (the
    simulator's, of the object's centroid: the same pushes on exact poses, the figure the
    measured one is compared with)."""
    sessions = read_sessions(directories, poses)
    models = models if models is not None else load_models()
    rng = np.random.default_rng(seed)
    report: dict[str, Any] = {"protocol": PROTOCOL.format(draws=draws), "priors": PRIORS,
                              "draws": draws, "poses": poses,
                              "models": list(models), "sessions": []}  # fmt: skip
    keys = ("t", "r", "t_true", "r_true", "z")
    overall: dict[str, dict[str, list]] = {m: {k: [] for k in keys} for m in models}
    overall_motion: dict[str, list] = {"t": [], "r": []}
    perception_all: dict[str, list] = {"t": [], "r": []}
    for directory, meta, pushes, views in sessions:
        centroid = polygon_centroid(meta)
        errors = {m: {k: [] for k in keys} for m in models}
        motion: dict[str, list] = {"t": [], "r": []}
        perception: dict[str, list] = {"t": [], "r": []}
        for p in pushes if poses == "measured" else []:  # perception's error, per push
            truth = true_outcome(p, centroid) if centroid is not None else None
            if truth is not None:
                err = object_frame(p.outcome() - truth, float(p.before[2]))
                perception["t"].append(float(np.hypot(*err[:2])))
                perception["r"].append(abs(_wrap(float(err[2]))))
        for _ in range(draws):
            draw = draw_predictions(pushes, views, centroid, models, rng)
            motion["t"] += [float(v) for v in np.hypot(draw.measured[:, 0], draw.measured[:, 1])]
            motion["r"] += [abs(float(v)) for v in draw.measured[:, 2]]
            for name in models:
                for mean, m, truth, t in zip(draw.means[name], draw.measured, draw.truths,
                                             draw.tests, strict=True):  # fmt: skip
                    predicted = object_frame(mean, draw.heading)
                    e = predicted - m
                    errors[name]["t"].append(float(np.hypot(*e[:2])))
                    errors[name]["r"].append(abs(_wrap(float(e[2]))))
                    if truth is not None:
                        e = predicted - object_frame(truth, float(t.before[2]))
                        errors[name]["t_true"].append(float(np.hypot(*e[:2])))
                        errors[name]["r_true"].append(abs(_wrap(float(e[2]))))
                std = draw.stds[name]
                if np.isfinite(std).all():
                    errors[name]["z"] += list(np.abs(draw.errors_in_axes(name)) / std)
            if bar is not None:
                bar.update(1)
        report["sessions"].append({"session": str(directory),
                                   "object": meta.get("object", meta.get("config")),
                                   "pushes": len(pushes),
                                   **_summary(errors, motion, perception)})  # fmt: skip
        for m in models:
            for k in overall[m]:
                overall[m][k] += errors[m][k]
        for k in ("t", "r"):
            overall_motion[k] += motion[k]
            perception_all[k] += perception[k]
    report["overall"] = _summary(overall, overall_motion, perception_all)
    return report


PROTOCOL = (
    "Per session (one object), {draws} draws of " + str(PRIORS) + " pushes as priors and the "
    "rest as test "
    "pushes, every model on the same draws (the paper's §5.4). Outcomes are the measured pose "
    "changes (perception's mask centroid and tracked θ) in the object's frame before the push. "
    "As the planner does, each model is fitted once a draw, on the view before the draw's first "
    "test push, and every test push is moved onto the object as that view saw it. Errors are "
    "the mean over the test pushes of every draw."
)


def _summary(errors: dict[str, dict[str, list]], motion: dict[str, list],
             perception: dict[str, list]) -> dict[str, Any]:  # fmt: skip
    move_t = float(np.mean(motion["t"])) * 1000 if motion["t"] else float("nan")
    move_r = math.degrees(float(np.mean(motion["r"]))) if motion["r"] else float("nan")
    out: dict[str, Any] = {"tests": len(motion["t"]), "motion_mm": move_t,
                           "motion_deg": move_r, "models": {}}  # fmt: skip
    for name, e in errors.items():
        t, r = float(np.mean(e["t"])) * 1000, math.degrees(float(np.mean(e["r"])))
        row: dict[str, Any] = {"translation_mm": t, "rotation_deg": r,
                               "translation_ratio": t / move_t, "rotation_ratio": r / move_r}
        if e["z"]:
            z = np.asarray(e["z"])
            row["within_1sigma"], row["within_2sigma"] = float(np.mean(z <= 1)), float(
                np.mean(z <= 2))
        if e["t_true"]:
            row["vs_truth_translation_mm"] = float(np.mean(e["t_true"])) * 1000
            row["vs_truth_rotation_deg"] = math.degrees(float(np.mean(e["r_true"])))
        out["models"][name] = row
    if perception["t"]:
        out["perception_error"] = {
            "pushes": len(perception["t"]),
            "translation_mm": float(np.mean(perception["t"])) * 1000,
            "rotation_deg": math.degrees(float(np.mean(perception["r"]))),
            "translation_max_mm": float(np.max(perception["t"])) * 1000,
            "rotation_max_deg": math.degrees(float(np.max(perception["r"]))),
        }
    return out


def _on_true_poses(directory: Path, meta: dict[str, Any], pushes: list[SessionPush]
                   ) -> list[SessionPush]:
    """The pushes with the simulator's true poses of the object's centroid for perception's;
    refused for a session without them."""
    centroid = polygon_centroid(meta)
    if centroid is None or any(p.true_before is None for p in pushes):
        raise InvalidInputError(f"{directory}: no simulator's truth recorded (--poses true is "
                                "for the simulated rig's sessions)")  # fmt: skip

    def centred(pose: np.ndarray) -> np.ndarray:
        return np.r_[pose[:2] + _rotation(float(pose[2])) @ centroid, pose[2]]

    return [replace(p, before=centred(p.true_before), after=centred(p.true_after))
            for p in pushes]


def polygon_centroid(meta: dict[str, Any]) -> np.ndarray | None:
    """The simulated object's centroid in its polygon's frame (the simulator's poses are of that
    frame), from the session's rig config; None for a real rig or an unreadable config."""
    config = meta.get("config")
    if not config:
        return None
    from hardware.config import load_rig_config
    from hardware.errors import PushbotError
    from sim_backend.shapes import get_shape, load_polygon_file

    try:
        rig = load_rig_config(Path(config))
        scene = rig.scene
        if scene is None:
            return None
        vertices = (load_polygon_file(scene.polygon).vertices if scene.polygon
                    else get_shape(scene.shape).vertices)  # fmt: skip
    except (PushbotError, OSError):  # no truth to compare: the report says so
        return None
    from shapely.geometry import Polygon

    c = Polygon(vertices).centroid
    return np.array([c.x, c.y])


def markdown_table(report: dict[str, Any]) -> str:
    """Table 5/6's columns per model, overall, and perception's own error."""
    o = report["overall"]
    lines = [f"{report['protocol']} Poses: {report['poses']}.", "",
             f"{len(report['sessions'])} sessions, {o['tests']} test pushes; mean motion "
             f"{o['motion_mm']:.2f} mm / {o['motion_deg']:.2f}°", "",
             "| model | translation error (mm) | rotation error (°) | ratio (t) | ratio (r) "
             "| within 1σ / 2σ | vs truth (mm / °) |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    for name, row in o["models"].items():
        truth = (f"{row['vs_truth_translation_mm']:.2f} / {row['vs_truth_rotation_deg']:.2f}"
                 if "vs_truth_translation_mm" in row else "")  # fmt: skip
        within = (f"{row['within_1sigma']:.2f} / {row['within_2sigma']:.2f}"
                  if "within_1sigma" in row else "–")  # fmt: skip
        lines.append(f"| {name} | {row['translation_mm']:.2f} | {row['rotation_deg']:.2f} | "
                     f"{row['translation_ratio']:.1%} | {row['rotation_ratio']:.1%} | {within} "
                     f"| {truth} |")  # fmt: skip
    if "perception_error" in o:
        p = o["perception_error"]
        lines += ["", f"Perception's error per push (measured vs true pose change, {p['pushes']} "
                  f"pushes): {p['translation_mm']:.2f} mm / {p['rotation_deg']:.2f}° mean, "
                  f"{p['translation_max_mm']:.2f} mm / {p['rotation_max_deg']:.2f}° max."]
    return "\n".join(lines) + "\n"

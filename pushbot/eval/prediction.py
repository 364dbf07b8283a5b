"""`pushbot evaluate prediction`: the paper's Table 3 for several models on the same tuples.

Every model sees the identical tuples (12 priors + 18 tests, random crop angle, fixed seed).
Errors: translation = |(dx, dy) error| in mm, rotation = |dθ error| in degrees; mean, std, max,
min are taken over the errors between the 5th and 95th percentile, as in the paper. Models with a
std are also scored for calibration: the fraction of per-component errors within 1σ and 2σ
(0.683 and 0.954 for a well-calibrated Gaussian).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hardware.errors import InvalidInputError
from pushbot.model.checkpoint import LoadedModel, Normalisation, load_checkpoint
from pushbot.model.physics_features import attach_physics
from pushbot.model.registry import REFERENCES
from pushbot.model.representation import RepresentationConfig
from pushbot.model.training import to_torch
from pushbot.model.tuples import (
    PRIORS,
    collate,
    read_shard,
    select_shards,
    shard_seed,
    shard_tuples,
)
from pushbot_base.progress import progress_bar

REFERENCE_NORMALISATION = Normalisation(translation_m=1.0, rotation_rad=1.0)


def trimmed_stats(errors: np.ndarray) -> dict[str, float]:
    """mean, std, max, min of the errors between the 5th and 95th percentile."""
    if errors.size == 0:
        return {"mean": float("nan"), "std": float("nan"), "max": float("nan"), "min": float("nan")}
    lo, hi = np.percentile(errors, [5, 95])
    kept = errors[(errors >= lo) & (errors <= hi)]
    return {
        "mean": float(kept.mean()),
        "std": float(kept.std()),
        "max": float(kept.max()),
        "min": float(kept.min()),
    }


class _Scores:
    def __init__(self) -> None:
        self.translation: list[np.ndarray] = []
        self.rotation: list[np.ndarray] = []
        self.within: list[np.ndarray] = []  # (k, 2): per-component within 1σ, 2σ
        self.cop_error: list[np.ndarray] = []  # identified pressure centre vs the true CoM (m)
        self.mu_error: list[np.ndarray] = []  # identified μ_c vs the true one
        self.ratio: list[np.ndarray] = []  # the drawn yaw-inertia ratio of each test push
        self.shard_ends: list[int] = []  # how many arrays were added when each shard ended

    def end_shard(self) -> None:
        self.shard_ends.append(len(self.translation))

    def per_shard(self) -> np.ndarray:
        """(shards, 2): each shard's plain mean translation (mm) and rotation (deg) error."""
        out, start = [], 0
        for end in self.shard_ends:
            t = np.concatenate(self.translation[start:end]) * 1000.0
            r = np.degrees(np.concatenate(self.rotation[start:end]))
            out.append((t.mean(), r.mean()))
            start = end
        return np.array(out)

    def add(
        self, mean: torch.Tensor, std: torch.Tensor | None, truth: torch.Tensor, ratio: float
    ) -> None:
        err = (mean - truth).double()
        self.translation.append(torch.linalg.vector_norm(err[..., :2], dim=-1).flatten().numpy())
        self.rotation.append(err[..., 2].abs().flatten().numpy())
        self.ratio.append(np.full(self.translation[-1].size, ratio))
        if std is not None:
            z = (err.abs() / std.double()).reshape(-1)
            self.within.append(torch.stack([z <= 1.0, z <= 2.0], -1).numpy())

    def add_identification(self, aux: dict[str, torch.Tensor], batch: dict) -> None:
        """Score identified parameters (a model whose ``aux`` has them) against the truth."""
        if "cop" in aux:  # the truth is NaN where it is unknown (imported sessions)
            err = torch.linalg.vector_norm(aux["cop"].double() - batch["com"].double(), dim=-1)
            err = err.numpy()
            if np.isfinite(err).any():
                self.cop_error.append(err[np.isfinite(err)])
        if "mu_contact" in aux:
            mu_true = batch["properties"][:, 5].double()
            mu = (aux["mu_contact"].double() - mu_true).abs().numpy()
            if np.isfinite(mu).any():
                self.mu_error.append(mu[np.isfinite(mu)])

    def result(self) -> dict[str, Any]:
        t = np.concatenate(self.translation) * 1000.0
        r = np.degrees(np.concatenate(self.rotation))
        out: dict[str, Any] = {"translation_mm": trimmed_stats(t), "rotation_deg": trimmed_stats(r)}
        ratio = np.concatenate(self.ratio)
        out["by_inertia_ratio"] = [
            {"ratio": label, "test_pushes": int(keep.sum()),
             "translation_mm": trimmed_stats(t[keep])["mean"] if keep.any() else None,
             "rotation_deg": trimmed_stats(r[keep])["mean"] if keep.any() else None}
            for label, keep in (("< 0.1", ratio < 0.1), ("0.1-10", (ratio >= 0.1) & (ratio <= 10)),
                                ("> 10", ratio > 10))
        ]  # fmt: skip
        if self.within:
            w = np.concatenate(self.within)
            out["within_1sigma"] = float(w[:, 0].mean())
            out["within_2sigma"] = float(w[:, 1].mean())
        else:
            out["within_1sigma"] = None
            out["within_2sigma"] = None
        if self.cop_error and self.mu_error:
            cop = np.concatenate(self.cop_error) * 1000.0
            mu = np.concatenate(self.mu_error)
            out["identification"] = {
                "pressure_centre_error_mm": {"mean": float(cop.mean()),
                                             "median": float(np.median(cop))},
                "within_5mm_of_com": float(np.mean(cop <= 5.0)),
                "mu_contact_error": {"mean": float(mu.mean()), "median": float(np.median(mu))},
            }  # fmt: skip
        return out


def _unique_names(loaded: Sequence[tuple[Path, LoadedModel]]) -> list[str]:
    """Model names; ``name (folder/file)`` for a model that appears more than once."""
    names = [m.name for _, m in loaded]
    out = [
        n if names.count(n) == 1 else f"{n} ({p.parent.name}/{p.name})"
        for n, (p, _) in zip(names, loaded, strict=True)
    ]
    return [n if out.count(n) == 1 else f"{n} #{i + 1}" for i, n in enumerate(out)]


def evaluate_prediction(
    data: Path,
    checkpoints: Sequence[Path | None],
    references: Sequence[str] = ("knn", "prior_mean"),
    split: str = "test",
    tuples_per_config: int = 50,
    seed: int = 0,
    batch_size: int = 25,
    progress: bool = True,
    part: str = "all",
) -> dict[str, Any]:
    """Score checkpoints (``None`` = the shipped one) and reference predictors on ``data``;
    ``part`` ``validation`` keeps the training's held-out configurations only (for choosing
    between models without touching the test shapes)."""
    for name in references:
        if name not in REFERENCES:
            raise InvalidInputError(
                f"unknown reference model {name!r}; known: {', '.join(REFERENCES)}"
            )
    loaded = [(Path(c) if c else Path("shipped"), load_checkpoint(c)) for c in checkpoints]
    names = _unique_names(loaded)
    shards = select_shards(Path(data), split, part)
    scores = {n: _Scores() for n in [*names, *references]}
    abs_t: list[np.ndarray] = []
    abs_r: list[np.ndarray] = []
    # Tuples are built at the finest representation any model needs; one set per resolution.
    reps = {m.representation for _, m in loaded} or {RepresentationConfig()}
    need_physics = "physics" in references or any(m.model.needs_physics for _, m in loaded)
    for shape, config, path in progress_bar(shards, progress, desc="evaluate", unit="shard"):
        cols = read_shard(path)
        per_rep = {
            rep: shard_tuples(
                cols, tuples_per_config, np.random.default_rng(shard_seed(seed, shape, config)), rep
            )
            for rep in reps
        }
        first = next(iter(per_rep.values()))
        if need_physics:  # one fit per tuple, shared by `physics` and `hybrid`
            attach_physics(first)
            for tuples in per_rep.values():
                for t, f in zip(tuples, first, strict=True):
                    t.physics, t.physics_rms = f.physics, f.physics_rms
                    t.physics_params = f.physics_params
        truth = np.stack([t.outcomes[PRIORS:] for t in first])
        ratio = float(np.asarray(cols["inertia_ratio"])[0])
        abs_t.append(np.hypot(truth[..., 0], truth[..., 1]).ravel())
        abs_r.append(np.abs(truth[..., 2]).ravel())
        for name, (_, m) in zip(names, loaded, strict=True):
            for i in range(0, tuples_per_config, batch_size):
                chunk = per_rep[m.representation][i : i + batch_size]
                batch = to_torch(collate(chunk), m.normalisation, torch.device("cpu"))
                with torch.inference_mode():
                    mean, std, _ = m.model(batch, priors=PRIORS)
                scale = m.normalisation.scale()
                true = batch["outcomes"][:, PRIORS:] * scale
                scores[name].add(mean * scale, None if std is None else std * scale, true, ratio)
        for name in references:
            batch = to_torch(collate(first), REFERENCE_NORMALISATION, torch.device("cpu"))
            mean, std, aux = REFERENCES[name](batch, PRIORS)
            scores[name].add(mean, std, batch["outcomes"][:, PRIORS:], ratio)
            scores[name].add_identification(aux, batch)
        for s in scores.values():
            s.end_shard()
    mean_t = float(np.concatenate(abs_t).mean() * 1000.0)
    mean_r = float(np.degrees(np.concatenate(abs_r).mean()))
    results = {n: s.result() for n, s in scores.items()}
    if "physics" in scores and len(shards) > 1:
        # the evaluation's noise: each model's mean error minus physics's on the same tuples,
        # per shard, with the standard error of that paired difference over the shards
        base = scores["physics"].per_shard()
        for name, s in scores.items():
            diff = s.per_shard() - base
            se = diff.std(axis=0, ddof=1) / math.sqrt(len(diff))
            results[name]["vs_physics"] = {
                "translation_mm": float(diff[:, 0].mean()), "translation_se_mm": float(se[0]),
                "rotation_deg": float(diff[:, 1].mean()), "rotation_se_deg": float(se[1]),
            }  # fmt: skip
    for r in results.values():  # the targets are stated relative to the mean motion
        r["translation_pct_of_motion"] = 100.0 * r["translation_mm"]["mean"] / mean_t
        r["rotation_pct_of_motion"] = 100.0 * r["rotation_deg"]["mean"] / mean_r
    return {
        "data": str(data),
        "split": split,
        "part": part,
        "shards": len(shards),
        "tuples": len(shards) * tuples_per_config,
        "test_pushes": int(sum(a.size for a in abs_t)),
        "mean_translation_mm": mean_t,
        "mean_rotation_deg": mean_r,
        "models": results,
    }


def markdown_table(report: dict[str, Any]) -> str:
    """Table 3 layout: translation (mm) and rotation (deg) mean/std/max/min, plus calibration."""
    lines = [
        f"Split `{report['split']}`"
        f"{' (validation configurations)' if report.get('part') == 'validation' else ''}: "
        f"{report['tuples']} tuples, {report['test_pushes']} test "
        f"pushes; mean |translation| {report['mean_translation_mm']:.2f} mm, mean |rotation| "
        f"{report['mean_rotation_deg']:.2f}°.",
        "",
        "| model | trans. mean (mm) | % of motion | std | max | min | rot. mean (°) "
        "| % of motion | std | max | min | within 1σ | within 2σ |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in report["models"].items():
        t, a = r["translation_mm"], r["rotation_deg"]

        def cal(v: float | None) -> str:
            return "–" if v is None else f"{v:.2f}"

        lines.append(
            f"| {name} | {t['mean']:.2f} | {r['translation_pct_of_motion']:.0f}% | {t['std']:.2f} "
            f"| {t['max']:.2f} | {t['min']:.2f} | {a['mean']:.2f} "
            f"| {r['rotation_pct_of_motion']:.0f}% | {a['std']:.2f} | {a['max']:.2f} "
            f"| {a['min']:.2f} | {cal(r['within_1sigma'])} | {cal(r['within_2sigma'])} |"
        )
    identified = {n: r["identification"] for n, r in report["models"].items()
                  if "identification" in r}  # fmt: skip
    if identified:
        lines += ["", "Identification (fitted against the simulator's truth):", "",
                  "| model | pressure centre vs CoM, mean (mm) | median (mm) | within 5 mm "
                  "| μ_c error, mean | median |", "|---|---|---|---|---|---|"]  # fmt: skip
        for name, i in identified.items():
            cop, mu = i["pressure_centre_error_mm"], i["mu_contact_error"]
            lines.append(f"| {name} | {cop['mean']:.1f} | {cop['median']:.1f} "
                         f"| {i['within_5mm_of_com']:.0%} | {mu['mean']:.2f} "
                         f"| {mu['median']:.2f} |")  # fmt: skip
    bins = next(iter(report["models"].values()))["by_inertia_ratio"]
    if any(b["test_pushes"] for b in bins):  # no ratio drawn: imported sessions
        lines += _inertia_table(report)
    paired = {n: r["vs_physics"] for n, r in report["models"].items()
              if "vs_physics" in r and n != "physics"}  # fmt: skip
    if paired:
        lines += ["", "Against `physics` on the same tuples (plain per-shard means; ± the paired "
                  "standard error over the shards, the evaluation's noise):", "",
                  "| model | translation (mm) | rotation (°) |", "|---|---|---|"]  # fmt: skip
        for name, v in paired.items():
            lines.append(f"| {name} | {v['translation_mm']:+.2f} ± {v['translation_se_mm']:.2f} "
                         f"| {v['rotation_deg']:+.2f} ± {v['rotation_se_deg']:.2f} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def _inertia_table(report: dict[str, Any]) -> list[str]:
    lines = ["", "By the drawn yaw-inertia ratio (trimmed means, translation mm / rotation °):",
              "", "| model | " + " | ".join(
                  f"ratio {b['ratio']} ({b['test_pushes']} pushes)"
                  for b in next(iter(report["models"].values()))["by_inertia_ratio"]) + " |",
              "|---|---|---|---|"]  # fmt: skip
    for name, r in report["models"].items():
        cells = " | ".join(
            "–" if b["test_pushes"] == 0 else f"{b['translation_mm']:.2f} / {b['rotation_deg']:.2f}"
            for b in r["by_inertia_ratio"]
        )
        lines.append(f"| {name} | {cells} |")
    return lines

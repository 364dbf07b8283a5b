"""`pushbot evaluate prediction` and `pushbot bench affordance` on real (tiny) data."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from support import mode, umask

from pushbot.bench.affordance import run_bench
from pushbot.cli import main
from pushbot.eval.prediction import evaluate_prediction, trimmed_stats


def test_trimmed_stats_use_the_5th_to_95th_percentile() -> None:
    # 1..99 and one wild error: the 5th and 95th percentiles are 5.95 and 95.05, so 6..95 are
    # kept; their mean is 50.5 where the plain mean is 59.5 (the outlier's pull)
    errors = np.array([*range(1, 100), 1000], dtype=float)
    stats = trimmed_stats(errors)
    assert errors.mean() == pytest.approx(59.5)
    assert stats["mean"] == pytest.approx(50.5) and (stats["min"], stats["max"]) == (6.0, 95.0)
    assert stats["std"] == pytest.approx(((90**2 - 1) / 12) ** 0.5)  # 90 consecutive integers


@pytest.mark.slow
def test_report_has_table3_keys_for_every_model(
    tiny_dataset: Path, tiny_checkpoint: Path, tmp_path: Path, capsys
) -> None:
    out_json, out_md = tmp_path / "r.json", tmp_path / "r.md"
    with umask(0o022):
        code = main(["evaluate", "prediction", "--data", str(tiny_dataset), "--checkpoints",
                     str(tiny_checkpoint), "--models", "knn,prior_mean,physics",
                     "--tuples-per-config", "6", "--json", str(out_json), "--markdown", str(out_md),
                     "--no-progress"])  # fmt: skip
    assert code == 0
    assert mode(out_json) == mode(out_md) == 0o644  # reports are ordinary files
    report = json.loads(out_json.read_text())
    assert set(report["models"]) == {"anp", "knn", "prior_mean", "physics"}
    models = report["models"]
    identified = models["physics"]["identification"]
    # the quasi-static model identified from the priors places the pressure centre near the CoM
    # (4 mm median on this data) and the contact friction to about 0.1
    assert identified["pressure_centre_error_mm"]["median"] < 10
    assert identified["within_5mm_of_com"] >= 0.4 and identified["mu_contact_error"]["mean"] < 0.3
    assert "identification" not in models["anp"]
    # 3 cm pushes move the objects 15 mm / 16° on average; physics predicts them to a fraction
    # of that and far better than the priors' mean (a model predicting nothing errs by the
    # motion itself, 100%)
    assert 5 < report["mean_translation_mm"] < 30 and report["mean_rotation_deg"] > 3
    for part in ("translation", "rotation"):
        assert models["physics"][f"{part}_pct_of_motion"] < 40, part
        assert models["prior_mean"][f"{part}_pct_of_motion"] > 60, part
    assert models["physics"]["translation_mm"]["mean"] < 0.5 * models["prior_mean"][
        "translation_mm"]["mean"]  # fmt: skip
    for name, r in report["models"].items():
        for part in ("translation_mm", "rotation_deg"):
            s = r[part]
            assert 0 <= s["min"] <= s["mean"] <= s["max"] and s["std"] >= 0, name
    assert (
        0
        <= report["models"]["anp"]["within_1sigma"]
        <= report["models"]["anp"]["within_2sigma"]
        <= 1
    )
    assert report["models"]["knn"]["within_1sigma"] is None
    assert report["test_pushes"] == report["tuples"] * 18
    table = out_md.read_text()
    assert "| anp |" in table and "| knn |" in table and table in capsys.readouterr().out
    assert "| physics |" in table and "pressure centre vs CoM" in table
    # the error by the drawn inertia ratio covers every test push once
    for name, r in models.items():
        assert sum(b["test_pushes"] for b in r["by_inertia_ratio"]) == report["test_pushes"], name
    # the paired difference from physics: zero for physics itself, with a noise estimate
    assert models["physics"]["vs_physics"]["translation_mm"] == 0.0
    knn = models["knn"]["vs_physics"]
    assert knn["translation_mm"] > 0 and knn["translation_se_mm"] > 0
    assert "By the drawn yaw-inertia ratio" in table and "paired" in table


def test_every_model_sees_the_same_tuples(tiny_dataset: Path, tiny_checkpoint: Path) -> None:
    """Two runs, and the same checkpoint listed twice, give identical numbers."""
    a = evaluate_prediction(tiny_dataset, [tiny_checkpoint, tiny_checkpoint], ["knn"],
                            tuples_per_config=4, progress=False)  # fmt: skip
    b = evaluate_prediction(tiny_dataset, [tiny_checkpoint], ["knn"], tuples_per_config=4,
                            progress=False)  # fmt: skip
    twice = [v for k, v in a["models"].items() if k.startswith("anp")]
    assert len(twice) == 2 and twice[0] == twice[1] == b["models"]["anp"]
    assert a["models"]["knn"] == b["models"]["knn"]


def test_unknown_reference_and_split_exit_2(tiny_dataset: Path, capsys) -> None:
    base = ["evaluate", "prediction", "--data", str(tiny_dataset), "--no-progress"]
    assert main([*base, "--models", "oracle", "--checkpoints", "nowhere.pt"]) == 2
    assert "unknown reference model 'oracle'" in capsys.readouterr().err


class TimedPredictor:
    """A real predictor whose every `predict` call is timed and kept (the bench's own clock)."""

    def __init__(self, inner) -> None:  # noqa: ANN001 - any Predictor
        self.inner, self.calls = inner, []

    def __getattr__(self, name: str):  # noqa: ANN204
        return getattr(self.inner, name)

    def predict(self, starts: np.ndarray, ends: np.ndarray):  # noqa: ANN201
        import time

        t0 = time.perf_counter()
        mean, std = self.inner.predict(starts, ends)
        self.calls.append((len(starts), time.perf_counter() - t0, mean))
        return mean, std


def bench_with_timed_predictor(monkeypatch, **kwargs) -> tuple[dict, TimedPredictor]:  # noqa: ANN001
    import pushbot.bench.affordance as bench

    made: list[TimedPredictor] = []
    real = bench.load_predictor
    monkeypatch.setattr(bench, "load_predictor", lambda *a: made.append(TimedPredictor(real(*a)))
                        or made[-1])  # fmt: skip
    return run_bench(repeats=3, **kwargs), made[0]


def assert_times_what_it_reports(result: dict, timed: TimedPredictor) -> None:
    """The map is 500 actions in one call; its figure is the median of the timed calls; the
    one-at-a-time figure is 500 calls of one that predict what the batch does."""
    batched = [c for c in timed.calls if c[0] == 500]
    single = [c for c in timed.calls if c[0] == 1]
    assert result["actions"] == 500 and len(batched) == 3 + 3 and len(single) == 500
    median_ms = 1000 * float(np.median([c[1] for c in batched[3:]]))  # the warm-ups left out
    assert abs(result["ms_per_map"] - median_ms) <= 0.1 * median_ms + 1.0
    assert result["ms_per_map_one_at_a_time"] >= 1000 * sum(c[1] for c in single) - 1.0
    assert result["speedup_batched"] == pytest.approx(
        result["ms_per_map_one_at_a_time"] / result["ms_per_map"], rel=0.02
    )
    assert result["meets_target"] == (result["ms_per_map"] <= result["target_ms"])
    one_by_one = np.concatenate([c[2] for c in single])
    assert np.allclose(one_by_one, batched[-1][2], atol=1e-5)  # batching changes no prediction


@pytest.mark.slow
def test_bench_affordance_times_a_500_action_map(tiny_checkpoint: Path, monkeypatch) -> None:
    result, timed = bench_with_timed_predictor(monkeypatch, checkpoint=tiny_checkpoint)
    assert result["priors"] == 12 and result["model"] == "anp"
    assert_times_what_it_reports(result, timed)


@pytest.mark.slow
def test_bench_affordance_times_the_physics_fit_and_map(monkeypatch) -> None:
    from pushbot.bench.affordance import BENCH_SHAPE
    from sim_backend.properties import draw_configurations
    from sim_backend.shapes import get_shape

    result, timed = bench_with_timed_predictor(monkeypatch, model="physics")
    assert result["model"] == "physics" and result["checkpoint"] is None
    assert_times_what_it_reports(result, timed)
    assert result["fit_meets_target"] == (result["ms_set_object"] <= result["fit_target_ms"])
    # what it identified from the 12 priors: the pressure centre nearer the true centre of mass
    # than the shape's own centre is (the bench's object has its CoM 22 mm off it)
    shape = get_shape(BENCH_SHAPE)
    truth = draw_configurations(shape.vertices, shape.name, 0)[0]
    com = np.array([truth.com_x, truth.com_y])
    found = np.array(result["identified"]["pressure_centre_m"])
    centre = np.asarray(shape.vertices).mean(axis=0)
    assert np.linalg.norm(found - com) < 0.5 * np.linalg.norm(centre - com)
    assert 0.2 < result["identified"]["mu_contact"] < 1.0


def test_reports_name_the_shipped_checkpoint_inside_the_repository() -> None:
    """A committed benchmark must not carry this machine's absolute paths."""
    from pushbot.model.checkpoint import checkpoint_label

    assert checkpoint_label(None) == "pushbot/checkpoints/hybrid.pt"
    assert checkpoint_label(Path("/elsewhere/model.pt")) == "/elsewhere/model.pt"
    committed = json.loads((Path(__file__).parents[1] / "benchmarks/affordance.json").read_text())
    assert not Path(committed["checkpoint"]).is_absolute()


@pytest.mark.slow
def test_polygon_file_shapes_count_as_test_shapes(tmp_path: Path) -> None:
    from sim_backend.shapes import load_polygon_file
    from sim_backend.simpush import GenerationPlan, generate

    poly = tmp_path / "wedge.json"
    wedge = [[-0.05, -0.03], [0.05, -0.03], [0.0, 0.05]]
    poly.write_text(json.dumps({"name": "lab_wedge", "vertices": wedge}))
    data = tmp_path / "user"
    generate(GenerationPlan(out=data, shapes=[load_polygon_file(poly)], configs=1, seed=0),
             progress=False)  # fmt: skip
    report = evaluate_prediction(data, [], ["knn", "prior_mean"], split="test",
                                 tuples_per_config=3, progress=False)  # fmt: skip
    assert report["shards"] == 1 and report["test_pushes"] == 3 * 18
    with pytest.raises(Exception, match="no train-split shards"):
        evaluate_prediction(data, [], ["knn"], split="train", progress=False)
    # Labels are the motion of the material point under the mask centroid (the crop's origin),
    # also for a polygon whose reference point is elsewhere.
    import pyarrow.parquet as pq

    from pushbot.model.representation import RepresentationConfig, mask_centroid, rotation
    from pushbot.model.tuples import read_shard, select_shards, shard_tuples
    from sim_backend.geometry import transform_points
    from sim_backend.shards import unpack_mask

    _, _, shard = select_shards(data, "test")[0]
    tup = shard_tuples(read_shard(shard), 1, np.random.default_rng(0), RepresentationConfig(),
                       rotate=False)[0]  # fmt: skip
    rows = pq.read_table(shard).to_pydict()
    centre = mask_centroid(unpack_mask(rows["mask"][0]), 0.003)
    moved = []
    for i in range(len(rows["dx"])):
        before, after = (np.array([rows[f"pose_{w}_{k}"][i] for k in ("x", "y", "theta")])
                         for w in ("before", "after"))  # fmt: skip
        local = rotation(-before[2]) @ (centre - before[:2])
        moved.append(transform_points(local[None], after)[0] - centre)
    moved = np.array(moved)
    assert np.linalg.norm(centre) > 0.002, "the wedge's reference point is not its centroid"
    for outcome in tup.outcomes:  # each is the motion of one of the shard's pushes
        assert np.min(np.linalg.norm(moved - outcome[:2], axis=1)) < 1e-4


def test_the_validation_part_scores_only_the_held_out_configurations(tiny_dataset: Path) -> None:
    """rect_10x8's configuration 1 is the tiny dataset's one held-out shard."""
    report = evaluate_prediction(tiny_dataset, [], ["knn"], split="train", tuples_per_config=2,
                                 progress=False, part="validation")  # fmt: skip
    assert report["part"] == "validation" and report["shards"] == 1 and report["tuples"] == 2


def test_bench_train_splits_the_stream_from_the_step(tiny_dataset: Path, capsys) -> None:
    assert main(["bench", "train", "--data", str(tiny_dataset), "--model", "feature",
                 "--steps", "2", "--shards", "2", "--json"]) == 0  # fmt: skip
    result = json.loads(capsys.readouterr().out)
    stream, step = result["stream_tuples_per_s"], result["step_tuples_per_s"]
    assert stream > 0 and step > 0 and result["steps"] == 2
    # the whole is the two parts one after the other: their s per tuple add up (the figures are
    # rounded to 0.1 tuples/s, which moves the whole by at most 0.1)
    assert abs(result["tuples_per_s"] - 1 / (1 / stream + 1 / step)) <= 0.1
    assert result["bound_by"] == ("network step" if step < stream else "tuple stream")
    assert main(["bench", "train", "--data", str(tiny_dataset), "--model", "nope"]) == 2


def test_bad_model_names_and_parts_are_one_line(tiny_dataset: Path, capsys) -> None:
    assert main(["bench", "affordance", "--model", "nope"]) == 2
    assert "unknown model 'nope'; one of physics, anp, hybrid" in capsys.readouterr().err
    assert main(["evaluate", "prediction", "--data", str(tiny_dataset), "--part",
                 "validation", "--no-progress"]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert "--part validation needs --split train" in err and len(err.strip().splitlines()) == 1

"""`pushbot train`: checkpoints, curves, resume, refusals, and DDP agreeing with one process."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from support import free_port

from pushbot.cli import main
from pushbot.model.checkpoint import load_checkpoint, read_payload
from pushbot.model.training import to_torch
from pushbot.model.tuples import collate, read_shard, select_shards, shard_tuples

TRAIN = ["--model", "anp", "--batch-size", "4", "--tuples-per-config", "8", "--max-steps", "2",
         "--crop-px", "32", "--no-progress"]  # fmt: skip


def test_train_writes_checkpoint_and_curves_and_resumes(tiny_dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "run" / "anp.pt"
    args = ["train", "--data", str(tiny_dataset), "--out", str(out), *TRAIN]
    assert main([*args, "--epochs", "1"]) == 0
    payload = read_payload(out)
    assert payload["epoch"] == 1 and len(payload["history"]) == 1
    assert out.with_suffix(".curves.png").stat().st_size > 1000
    assert main([*args, "--epochs", "2", "--resume"]) == 0
    payload = read_payload(out)
    assert payload["epoch"] == 2
    with open(out.with_suffix(".curves.csv")) as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["epoch"]) for r in rows] == [1, 2]
    assert all(float(r["val_translation_mm"]) > 0 for r in rows)
    loaded = load_checkpoint(out)
    assert loaded.name == "anp" and not loaded.model.training
    assert loaded.representation.crop_px == 32
    # the epoch of the lowest validation loss is kept beside the last
    best = read_payload(out.with_name("anp.best.pt"))
    lowest = min(rows, key=lambda r: float(r["val_loss"]))
    assert best["epoch"] == int(lowest["epoch"])


@pytest.mark.slow
def test_resume_refuses_another_model(tiny_dataset: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "anp.pt"
    assert main(["train", "--data", str(tiny_dataset), "--out", str(out), *TRAIN]) == 0
    capsys.readouterr()
    args = ["train", "--data", str(tiny_dataset), "--out", str(out), "--model", "feature",
            "--resume", "--no-progress"]  # fmt: skip
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "holds 'anp', not 'feature'" in err and len(err.splitlines()) == 1


@pytest.mark.parametrize(
    "content, message",
    [
        (b"garbage bytes", "not a readable checkpoint"),
        (None, "not a pushbot affordance checkpoint"),
        ("version", "checkpoint version 99"),
        ("weights", "weights do not match"),
    ],
)
def test_bad_checkpoints_are_refused_with_one_line(
    tiny_dataset: Path, tiny_checkpoint: Path, tmp_path: Path, capsys, content, message
) -> None:
    bad = tmp_path / "bad.pt"
    if isinstance(content, bytes):
        bad.write_bytes(content)
    elif content is None:
        torch.save({"hello": torch.zeros(2)}, bad)
    else:
        payload = read_payload(tiny_checkpoint)
        if content == "version":
            payload["version"] = 99
        else:
            payload["state_dict"].pop(next(iter(payload["state_dict"])))
        torch.save(payload, bad)
    code = main(["evaluate", "prediction", "--data", str(tiny_dataset), "--checkpoints", str(bad),
                 "--no-progress"])  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert code == 2 and message in err and len(err.splitlines()) == 1


def test_a_truncated_checkpoint_is_refused(tiny_checkpoint: Path, tmp_path: Path) -> None:
    from pushbot.errors import CheckpointError

    cut = tmp_path / "cut.pt"
    cut.write_bytes(tiny_checkpoint.read_bytes()[:5000])
    with pytest.raises(CheckpointError):
        load_checkpoint(cut)


def test_bad_training_arguments_exit_2(tiny_dataset: Path, tmp_path: Path, capsys) -> None:
    base = ["train", "--data", str(tiny_dataset), "--model", "anp", "--out", str(tmp_path / "x.pt")]
    assert main([*base, "--epochs", "0"]) == 2
    assert main([*base, "--resume"]) == 2
    assert main(["train", "--data", str(tmp_path / "none"), "--model", "anp",
                 "--out", str(tmp_path / "y.pt")]) == 2  # fmt: skip
    assert not (tmp_path / "x.pt").exists() and not (tmp_path / "y.pt").exists()


def _train_command(data: Path, out: Path) -> list[str]:
    return ["train", "--data", str(data), "--out", str(out), "--model", "anp", "--batch-size",
            "4", "--tuples-per-config", "8", "--max-steps", "3", "--epochs", "1", "--crop-px",
            "32", "--device", "cpu", "--no-progress"]  # fmt: skip


@pytest.mark.slow
def test_two_ddp_processes_take_the_same_steps_as_one(tiny_dataset: Path, tmp_path: Path) -> None:
    """torchrun with 2 CPU ranks (gloo), 2 tuples each, equals one process with 4 per batch."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    single, double = tmp_path / "one.pt", tmp_path / "two.pt"
    subprocess.run([sys.executable, "-m", "pushbot.cli", *_train_command(tiny_dataset, single)],
                   check=True, env=env, timeout=300)  # fmt: skip
    subprocess.run(
        [sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", "2", "--master-port",
         str(free_port()), "-m", "pushbot.cli", *_train_command(tiny_dataset, double)],
        check=True, env=env, timeout=300,
    )  # fmt: skip
    a, b = read_payload(single), read_payload(double)
    assert b["training"]["world_size"] == 2 and a["training"]["world_size"] == 1
    # Adagrad's first step is lr * g / |g|: parameters whose gradient is ~0 in theory (e.g. the
    # attention key bias: softmax ignores a constant shift) move by +-lr on rounding noise, so
    # a few entries may differ; nearly all must agree to float precision.
    values = torch.cat([v.flatten() for v in a["state_dict"].values()])
    others = torch.cat([b["state_dict"][k].flatten() for k in a["state_dict"]])
    agree = (values - others).abs() <= 1e-5
    assert float(agree.float().mean()) > 0.999
    _, _, shard = select_shards(tiny_dataset, "test")[0]
    rep = load_checkpoint(single).representation
    tuples = shard_tuples(read_shard(shard), 4, np.random.default_rng(1), rep)
    preds = []
    for path in (single, double):
        loaded = load_checkpoint(path)
        batch = to_torch(collate(tuples), loaded.normalisation, torch.device("cpu"))
        with torch.no_grad():
            preds.append(loaded.model(batch)[0])
    assert torch.allclose(preds[0], preds[1], atol=1e-3), (preds[0] - preds[1]).abs().max()
    assert abs(a["history"][0]["train_loss"] - b["history"][0]["train_loss"]) < 1e-4


def test_a_time_budget_ends_training_with_a_checkpoint(tiny_dataset: Path, tmp_path: Path) -> None:
    from pushbot.model.training import TrainConfig, train

    out = tmp_path / "budget.pt"
    summary = train(TrainConfig(data=tiny_dataset, model="feature", out=out, epochs=5,
                                batch_size=2, tuples_per_config=8, max_minutes=1e-6,
                                progress=False))  # fmt: skip
    assert summary["stopped_by_budget"] and summary["epochs_done"] == 0
    payload = read_payload(out)
    assert payload["epoch"] == 0, "a cut epoch is not counted, so --resume redoes it"
    assert payload["history"][0]["steps"] == 1 and payload["history"][0]["complete"] == 0


def test_curves_accept_rows_from_an_older_run(tmp_path: Path) -> None:
    """A resumed run may add columns the first rows lack; the CSV keeps all of them."""
    from pushbot.model.training import write_curves

    base = {"train_loss": 1.0, "val_loss": 1.1, "val_translation_mm": 9.0, "val_rotation_deg": 8.0}
    rows = [{"epoch": 1, **base}, {"epoch": 2, "complete": 1, **base}]
    csv_path, png_path = write_curves(rows, tmp_path / "run.pt")
    with open(csv_path) as fh:
        got = list(csv.DictReader(fh))
    assert [r["complete"] for r in got] == ["", "1"] and png_path.stat().st_size > 1000

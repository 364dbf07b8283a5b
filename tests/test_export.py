"""`pushbot export --format lerobot`: a recorded session as a LeRobot-layout dataset, read back
with Hugging Face `datasets` (the loader LeRobot reads through): every push a frame, its views
lossless, its poses and action the session's; bad input refused, nothing written."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from datasets import Dataset

from pushbot.cli import main


def _done_pushes(session):
    started, done = {}, []
    for line in (session / "pushes.jsonl").read_text().splitlines():
        r = json.loads(line)
        if r["status"] == "started":
            started[(r["kind"], r["index"])] = r
        else:
            done.append({**started.pop((r["kind"], r["index"])), **r})
    return done


def test_a_session_exports_as_episodes_that_datasets_reads(long_session_once, tmp_path, capsys):
    out = tmp_path / "export"
    assert main(["export", str(long_session_once), str(long_session_once), "--format", "lerobot",
                 "--out", str(out), "--no-progress"]) == 0  # fmt: skip
    assert "2 episodes, 60 frames" in capsys.readouterr().out
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["total_frames"] == 60 and info["features"]["action"]["shape"] == [4]
    episodes = [json.loads(x) for x in (out / "meta" / "episodes.jsonl").read_text().splitlines()]
    assert [e["length"] for e in episodes] == [30, 30]
    path = out / info["data_path"].format(episode_chunk=0, episode_index=1)
    frames = Dataset.from_parquet(str(path))
    assert len(frames) == 30 and set(frames["episode_index"]) == {1}
    assert frames["index"] == list(range(30, 60))
    for k, push in enumerate(_done_pushes(long_session_once)):
        row = frames[k]
        assert row["observation.state"] == pytest.approx(push["before_pose"], abs=1e-6)
        assert row["next.observation.state"] == pytest.approx(push["after_pose"], abs=1e-6)
        assert row["action"] == pytest.approx(push["start"] + push["end"], abs=1e-6)
        assert row["observation.sim_state"] == pytest.approx(push["sim_pose_before"], abs=1e-6)
        if k % 10 == 0:  # the views, decoded as images by datasets: lossless
            with np.load(long_session_once / push["before_view"]) as view:
                assert np.array_equal(np.asarray(row["observation.images.colour"]),
                                      view["colour"])  # fmt: skip
                depth = np.asarray(row["observation.images.depth"]).astype(float) * 1e-4
                valid = np.isfinite(view["depth"]) & (view["depth"] > 0)
                assert np.abs(depth[valid] - view["depth"][valid]).max() <= 0.6e-4
                mask = np.asarray(row["observation.images.mask_topdown"]) > 0
                assert np.array_equal(mask, view["mask_topdown"] > 0)


def test_bad_input_is_refused_in_one_line_with_nothing_written(long_session_once, tmp_path,
                                                                capsys):  # fmt: skip
    lines = (long_session_once / "pushes.jsonl").read_text().splitlines(keepends=True)
    writing = tmp_path / "writing"
    shutil.copytree(long_session_once, writing)
    (writing / "pushes.jsonl").write_text("".join(lines[:-1]))  # the last push started only
    broken = tmp_path / "broken"
    shutil.copytree(long_session_once, broken)
    (broken / json.loads(lines[-2])["before_view"]).write_bytes(b"not a view")
    full = tmp_path / "full"
    full.mkdir()
    (full / "something").write_text("x")
    cases = [([tmp_path / "nothing"], tmp_path / "out", "not a session directory"),
             ([writing], tmp_path / "out", "still being written"),
             ([long_session_once, broken], tmp_path / "out", "unreadable view"),
             ([long_session_once], full, "not empty")]  # fmt: skip
    for sessions, out, message in cases:
        assert main(["export", *map(str, sessions), "--out", str(out), "--no-progress"]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and len(err.splitlines()) == 1, err
        assert not (tmp_path / "out").exists()
    assert [p.name for p in full.iterdir()] == ["something"]

"""The one atomic-write helper (pushbot_base.files) and the writers that use it: modes follow the
umask, durable writes fsync, a failure leaves the old file and no temporary file behind."""

from __future__ import annotations

import contextlib
import os
import stat
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from pushbot_base.files import (
    atomic_write,
    atomic_write_bytes,
    atomic_write_json,
    atomic_write_text,
)


@contextlib.contextmanager
def umask(mask: int) -> Iterator[None]:
    previous = os.umask(mask)
    try:
        yield
    finally:
        os.umask(previous)


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def names(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir())


# -- the helper ------------------------------------------------------------------------------


@pytest.mark.parametrize(("mask", "expected"), [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_the_mode_follows_the_umask(tmp_path, mask, expected):
    with umask(mask):
        for durable in (False, True):
            written = [
                atomic_write_bytes(tmp_path / f"a{durable}.bin", b"x", durable=durable),
                atomic_write_text(tmp_path / f"b{durable}.txt", "x", durable=durable),
                atomic_write_json(tmp_path / f"c{durable}.json", {"x": 1}, durable=durable),
                atomic_write(tmp_path / f"d{durable}.dat", lambda t: Path(t).write_text("x")),
            ]
            assert [mode(p) for p in written] == [expected] * 4
    # an ordinary write under the same umask, for comparison
    with umask(mask):
        (tmp_path / "plain").write_text("x")
    assert mode(tmp_path / "plain") == expected


def test_replacing_a_file_gives_it_the_new_content_and_the_umask_mode(tmp_path):
    target = tmp_path / "f.json"
    target.write_text("old")
    target.chmod(0o600)
    with umask(0o022):
        assert atomic_write_json(target, [1, 2]) == target
    assert target.read_text() == "[\n  1,\n  2\n]" and mode(target) == 0o644
    assert names(tmp_path) == ["f.json"]


class Boom(Exception):
    pass


def _raises(tmp: str) -> None:
    Path(tmp).write_text("half of the new")
    raise Boom("writer failed")


def _returns_false(tmp: str) -> bool:
    Path(tmp).write_text("half of the new")
    return False  # as cv2.imwrite does


def _interrupted(tmp: str) -> None:
    Path(tmp).write_text("half of the new")
    raise KeyboardInterrupt


@pytest.mark.parametrize("durable", [False, True])
@pytest.mark.parametrize(
    ("writer", "error", "message"),
    [
        (_raises, Boom, "writer failed"),
        (_returns_false, OSError, "could not be written"),
        (_interrupted, KeyboardInterrupt, None),
    ],
)
def test_a_failing_writer_leaves_the_old_file_and_no_temporary_file(
    tmp_path, writer, error, message, durable
):
    target = tmp_path / "data.parquet"
    target.write_text("the old content")
    with pytest.raises(error, match=message):
        atomic_write(target, writer, durable=durable)
    assert target.read_text() == "the old content"
    assert names(tmp_path) == ["data.parquet"]


def test_a_failing_writer_creates_no_file_where_there_was_none(tmp_path):
    with pytest.raises(Boom):
        atomic_write(tmp_path / "new.yaml", _raises)
    assert names(tmp_path) == []


def test_a_missing_folder_fails_cleanly(tmp_path):
    with pytest.raises(FileNotFoundError):
        atomic_write_text(tmp_path / "no" / "such" / "f.txt", "x")
    assert names(tmp_path) == []


def test_a_directory_in_the_way_fails_and_cleans_up(tmp_path):
    (tmp_path / "taken").mkdir()
    with pytest.raises(IsADirectoryError):
        atomic_write_text(tmp_path / "taken", "x")
    assert names(tmp_path) == ["taken"]


def _fsync_counter(monkeypatch) -> list[str]:
    """Replace os.fsync by a spy; returns the list of what was fsync'ed (file or directory)."""
    synced: list[str] = []
    real = os.fsync

    def spy(fd: int) -> None:
        target = os.readlink(f"/proc/self/fd/{fd}")
        synced.append("dir" if os.path.isdir(target) else Path(target).name)
        real(fd)

    monkeypatch.setattr(os, "fsync", spy)
    return synced


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="needs /proc to name the fds")
def test_durable_writes_fsync_the_file_and_its_directory(tmp_path, monkeypatch):
    synced = _fsync_counter(monkeypatch)
    seen: list[str] = []

    def write(tmp: str) -> None:
        seen.append(Path(tmp).name)
        Path(tmp).write_bytes(b"data")

    atomic_write(tmp_path / "shard.parquet", write, durable=True)
    assert synced == [seen[0], "dir"]  # the data before the rename, the rename after it
    synced.clear()
    atomic_write(tmp_path / "report.json", write)
    atomic_write_text(tmp_path / "report.md", "x", durable=False)
    assert synced == []


def test_durable_writes_call_fsync(tmp_path, monkeypatch):
    calls: list[int] = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (calls.append(fd), real(fd))[1])
    atomic_write_bytes(tmp_path / "a.bin", b"x", durable=True)
    assert len(calls) == 2  # the file, then its directory
    calls.clear()
    atomic_write_bytes(tmp_path / "b.bin", b"x")
    assert calls == []


@pytest.mark.parametrize(
    "name", ["mask.png", "view.npz", "curves.csv", "model.curves.png", "README", ".env"]
)
def test_the_temporary_file_is_hidden_beside_the_target_with_its_suffix(tmp_path, name):
    seen: list[Path] = []

    def write(tmp: str) -> None:
        seen.append(Path(tmp))
        Path(tmp).write_text("x")

    target = tmp_path / name
    atomic_write(target, write)
    (tmp,) = seen
    assert tmp.parent == tmp_path and tmp.name.startswith(".") and tmp != target
    assert tmp.suffix == target.suffix
    assert names(tmp_path) == [name]


def test_writers_that_infer_the_format_from_the_suffix_work(tmp_path):
    cv2 = pytest.importorskip("cv2")
    image = np.zeros((4, 6), np.uint8)
    image[1, 2] = 255
    atomic_write(tmp_path / "mask.png", lambda tmp: cv2.imwrite(tmp, image))
    assert np.array_equal(cv2.imread(str(tmp_path / "mask.png"), cv2.IMREAD_GRAYSCALE), image)
    atomic_write(tmp_path / "arrays.npz", lambda tmp: np.savez_compressed(tmp, a=image))
    assert names(tmp_path) == ["arrays.npz", "mask.png"]  # numpy appended no second .npz


def test_a_long_file_name_that_an_ordinary_write_accepts(tmp_path):
    name = "n" * 240 + ".json"
    (tmp_path / "plain").mkdir()
    (tmp_path / "plain" / name).write_text("x")  # the file system takes it
    atomic_write_text(tmp_path / name, "x")
    assert (tmp_path / name).read_text() == "x"


# -- the writers that use it -----------------------------------------------------------------


@pytest.mark.slow
def test_generated_shards_and_manifest_are_0644_under_umask_022(tmp_path):
    from sim_backend.shapes import get_shape
    from sim_backend.simpush import GenerationPlan, generate

    out = tmp_path / "ds"
    with umask(0o022):
        manifest = generate(
            GenerationPlan(out, [get_shape("rect_8x5")], configs=1, seed=0),
            workers=1,
            progress=False,
        )
    files = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    assert files == ["manifest.json", "shards/rect_8x5/000.parquet"]
    assert {f: mode(out / f) for f in files} == {f: 0o644 for f in files}
    assert list(manifest["shards"]) == ["rect_8x5/000"]


def test_the_manifest_ignores_a_temporary_shard_left_by_a_kill(tmp_path):
    from sim_backend.shapes import get_shape
    from sim_backend.simpush import GenerationPlan, write_manifest

    plan = GenerationPlan(tmp_path / "ds", [get_shape("rect_8x5")], configs=1, seed=0)
    folder = plan.out / "shards" / "rect_8x5"
    folder.mkdir(parents=True)
    (folder / ".000.k1ll3d.parquet").write_bytes(b"PAR1 cut short")  # what SIGKILL leaves
    manifest = write_manifest(plan, None)
    assert manifest["shards"] == {}
    assert mode(plan.out / "manifest.json") == 0o666 & ~_current_umask()


def _current_umask() -> int:
    from pushbot_base.files import current_umask

    return current_umask()


def test_current_umask_reads_without_changing_it():
    from pushbot_base.files import current_umask

    with umask(0o027):
        assert current_umask() == 0o027
        assert current_umask() == 0o027


def test_calibration_files_are_0644_under_umask_022(tmp_path, monkeypatch):
    from calibration.files import (
        HandEyeCalibration,
        IntrinsicsCalibration,
        load_intrinsics,
        save_handeye,
        save_intrinsics,
    )
    from hardware.types import Intrinsics

    synced = _fsync_counter(monkeypatch)
    k = Intrinsics(640, 480, 600.0, 600.0, 320.0, 240.0)
    with umask(0o022):
        save_intrinsics(tmp_path / "cam" / "intrinsics.yaml", IntrinsicsCalibration(k, "test"))
        save_handeye(tmp_path / "he.yaml", HandEyeCalibration("eye_in_hand", np.eye(4), (640, 480),
                                                               "test"))  # fmt: skip
    assert mode(tmp_path / "cam" / "intrinsics.yaml") == 0o644  # its folder made, as before
    assert mode(tmp_path / "he.yaml") == 0o644
    assert "intrinsics.yaml" not in synced  # the temporary file's name is what was synced
    assert synced.count("dir") == 2 and len(synced) == 4  # durable: file and folder, twice
    assert load_intrinsics(tmp_path / "cam" / "intrinsics.yaml").intrinsics.fx == 600.0
    assert names(tmp_path / "cam") == ["intrinsics.yaml"]


def test_calibration_write_failure_is_one_message_and_leaves_the_old_file(tmp_path, monkeypatch):
    import calibration.files as files
    from hardware.errors import InvalidInputError

    target = tmp_path / "he.yaml"
    target.write_text("old")

    def full(path, text, durable=False):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(files, "atomic_write_text", full)
    with pytest.raises(InvalidInputError, match=r"he.yaml: cannot be written \(No space left"):
        files.write_yaml(target, {"kind": "handeye"})
    assert target.read_text() == "old"


def test_session_files_are_0644_under_umask_022_and_durable(tmp_path, monkeypatch):
    from pushbot.sessions.log import SessionLog

    synced = _fsync_counter(monkeypatch)
    with umask(0o022):
        log = SessionLog(tmp_path / "s", {"kind": "priors", "seed": 1})
        relative = log.save_view("reference", {"mask": np.ones((3, 3), bool), "none": None})
        log.append({"kind": "priors", "status": "started", "index": 0, "view": relative})
    directory = tmp_path / "s"
    files = sorted(p.relative_to(directory).as_posix() for p in directory.rglob("*")
                   if p.is_file())  # fmt: skip
    assert files == ["pushes.jsonl", "session.json", "views/reference.npz"]
    assert {f: mode(directory / f) for f in files} == {f: 0o644 for f in files}
    assert synced.count("dir") == 2  # session.json and the view, each renamed durably
    assert log.load_view(relative).keys() == {"mask"}
    again = SessionLog(directory, {"kind": "priors"}, resume=True)
    assert again.meta == {"kind": "priors", "seed": 1} and len(again.records) == 1


def test_a_failed_view_leaves_no_temporary_file(tmp_path):
    from pushbot.sessions.log import SessionLog

    class Unstorable:
        def __array__(self, *args, **kwargs):
            raise ValueError("cannot become an array")

    log = SessionLog(tmp_path / "s", {"kind": "priors"})
    with pytest.raises(ValueError, match="cannot become an array"):  # after the zip was begun
        log.save_view("bad", {"x": np.zeros(2), "y": Unstorable()})
    assert names(tmp_path / "s" / "views") == []


def test_checkpoints_curves_and_plots_follow_the_umask(tmp_path, monkeypatch):
    torch = pytest.importorskip("torch")
    from pushbot.eval.planning import movement_plot
    from pushbot.model.checkpoint import atomic_torch_save
    from pushbot.model.training import write_curves

    synced = _fsync_counter(monkeypatch)
    out = tmp_path / "runs" / "anp.pt"
    history = [{"epoch": 1, "train_loss": 1.0, "val_loss": 1.1, "val_translation_mm": 3.0,
                "val_rotation_deg": 2.0}]  # fmt: skip
    report = {"planners": {"a": {"movements_m": [0.1, 0.2]}},
              "protocol": {"distance_m": 0.1, "trials": 2}}  # fmt: skip
    with umask(0o022):
        atomic_torch_save({"w": torch.zeros(2)}, out)  # makes its folder, as before
        assert synced.count("dir") == 1  # a checkpoint is durable
        synced.clear()
        csv_path, png_path = write_curves(history, out)
        movement_plot(report, tmp_path / "fig15.png")
        movement_plot(report, tmp_path / "fig")  # no suffix: savefig's default, as before
        assert synced == []  # reports and plots need not be durable
    assert torch.load(out, weights_only=True)["w"].shape == (2,)
    assert csv_path.read_text().splitlines()[0].startswith("epoch,")
    assert png_path.read_bytes()[:4] == b"\x89PNG"
    written = [out, csv_path, png_path, tmp_path / "fig15.png", tmp_path / "fig.png"]
    assert [mode(p) for p in written] == [0o644] * 5
    assert names(tmp_path) == ["fig.png", "fig15.png", "runs"]
    assert names(tmp_path / "runs") == ["anp.curves.csv", "anp.curves.png", "anp.pt"]


def test_no_writer_keeps_its_own_rename():
    """Every write-then-rename in the layers below the CLI goes through pushbot_base.files."""
    root = Path(__file__).resolve().parent.parent
    offenders = []
    for folder in ("pushbot_base", "hardware", "sim_backend", "calibration", "pushbot"):
        for path in (root / folder).rglob("*.py"):
            rel = path.relative_to(root).as_posix()
            if rel == "pushbot_base/files.py" or rel.startswith(("pushbot/cli", "pushbot/rig/")):
                continue
            if rel == "pushbot/demo.py":
                continue
            text = path.read_text()
            for needle in ("os.replace(", "os.rename(", "mkstemp(", "atomic_write(path: "):
                if needle in text:
                    offenders.append(f"{rel}: {needle}")
    assert offenders == []

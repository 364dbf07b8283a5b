"""Issue 29's learning check on the simulated rig: the sessions of `scripts/sessions_benchmark.py`
split by object, the first 5 planning objects to learn from, the other 5 to score on.

1. `dataset import` each learning object's sessions (one object, its draws as shards);
2. `dataset physics` on them (the hybrid's inputs), then `train --init-from` the shipped `anp`
   and `hybrid` on them;
3. `calibrate model-std` on the learning objects' sessions;
4. `evaluate prediction --sessions` on the other 5 objects' sessions: the shipped models, the
   fine-tuned ones (`--checkpoints`) and physics with the lab's std (a second run, same draws).

    .venv/bin/python scripts/sessions_finetune.py --sessions runs/sessions --out runs/finetune

Nothing of the scored objects is read before step 4.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from sim_backend.shapes import shapes_with_polygons

ROOT = Path(__file__).resolve().parents[1]


def pushbot(*args: str) -> None:
    print("$ pushbot " + " ".join(args), flush=True)
    subprocess.run([sys.executable, "-m", "pushbot.cli", *args], check=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sessions", type=Path, default=Path("runs/sessions"))
    parser.add_argument("--out", type=Path, default=Path("runs/finetune"))
    parser.add_argument("--epochs", type=int, default=5)
    parser.add_argument("--lr", type=float, default=1e-4)
    parser.add_argument("--draws", type=int, default=5)
    args = parser.parse_args()
    names = [s.name for s in shapes_with_polygons("planning", [], "planning")]
    learn, score = names[:5], names[5:]

    def sessions_of(name: str) -> list[str]:
        return sorted(str(p) for p in args.sessions.glob(f"{name}-*") if p.is_dir())

    data = args.out / "data"
    for name in learn:
        if not (data / "shards" / name).is_dir():
            pushbot("dataset", "import", *sessions_of(name), "--name", name, "--out", str(data))
    pushbot("dataset", "physics", "--data", str(data), "--split", "all", "--no-progress")
    shipped = ROOT / "pushbot" / "checkpoints"
    tuned = []
    for model in ("anp", "hybrid"):
        out = args.out / f"{model}-finetuned.pt"
        if not out.exists():
            pushbot("train", "--model", model, "--data", str(data), "--init-from",
                    str(shipped / f"{model}.pt"), "--out", str(out), "--epochs",
                    str(args.epochs), "--lr", str(args.lr), "--no-progress")
        tuned.append(str(out))
    std = args.out / "model-std.json"
    learn_sessions = [s for n in learn for s in sessions_of(n)]
    pushbot("calibrate", "model-std", "--sessions", *learn_sessions, "--out", str(std),
            "--draws", str(args.draws), "--json", "--no-progress")
    scored = [s for n in score for s in sessions_of(n)]
    pushbot("evaluate", "prediction", "--sessions", *scored, "--draws", str(args.draws),
            "--checkpoints", *tuned, "--json", str(args.out / "scored.json"),
            "--markdown", str(args.out / "scored.md"), "--no-progress")
    pushbot("evaluate", "prediction", "--sessions", *scored, "--draws", str(args.draws),
            "--model-std", str(std), "--json", str(args.out / "scored-lab-std.json"),
            "--no-progress")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

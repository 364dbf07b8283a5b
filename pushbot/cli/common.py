"""What every command module shares: the help formatter, the one-line-error parser, argument
checks, and writing a report."""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
from typing import Any

from hardware.errors import InvalidInputError
from pushbot_base.files import atomic_write_text, strict_json

#: A user mistake: one line on stderr.
EXIT_USAGE = 2
#: A device fault stopped a session (its records are kept; --resume continues).
EXIT_FAULT = 3

#: argparse's sub-command group (its class is private).
Subparsers = Any

#: `--nominal-mount` of the commands that move a real robot (collect-priors, trial, serve).
NOMINAL_MOUNT_HELP = (
    "on a real camera without a hand-eye file (camera.handeye), run on the config's guessed "
    "T_mount_camera anyway; the session records it (refused otherwise)"
)


class Formatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """Examples keep their line breaks; defaults are shown once: not where the help already
    says its default, nor where there is none (None, off, empty)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "default" in text or action.default in (None, False, [], argparse.SUPPRESS):
            return text
        return super()._get_help_string(action) or text


class Parser(argparse.ArgumentParser):
    """Usage mistakes in one line (argparse prints the whole usage first), exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def add_group(groups: Subparsers, name: str, help: str, **kwargs: Any) -> Subparsers:
    """A command group (`pushbot NAME COMMAND`); its sub-command set."""
    group = groups.add_parser(name, help=help, formatter_class=Formatter, **kwargs)
    return group.add_subparsers(dest="command", required=True, metavar="COMMAND")


def output_file(text: str, folder_made: bool = False) -> Path:
    """An argparse type for a file the command writes: checked before any work starts. Its
    folder must exist unless `folder_made` (see `output_file_in_run`)."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{path} is a directory, not a file")
    _writable_folder(path.parent, must_exist=not folder_made)
    return path


def output_file_in_run(text: str) -> Path:
    """`output_file` for a run's main file (a checkpoint beside its curves): its missing
    folders are made, as a run directory's are."""
    return output_file(text, folder_made=True)


def output_dir(text: str) -> Path:
    """An argparse type for a directory the command writes into (made if missing)."""
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{path} is a file, not a directory")
    _writable_folder(path if path.exists() else path.parent, must_exist=False)
    return path


def _writable_folder(folder: Path, must_exist: bool) -> None:
    while not folder.exists():
        if must_exist:
            raise argparse.ArgumentTypeError(f"the folder {folder} does not exist")
        folder = folder.parent
    if not folder.is_dir():
        raise argparse.ArgumentTypeError(f"{folder} is a file, not a directory")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"{folder} is not writable")


def check_seed(seed: int) -> None:
    if not 0 <= seed < 2**32:
        raise InvalidInputError("--seed must be within 0..2^32-1")


def check_pushes(pushes: int, flag: str = "--pushes") -> None:
    if not 1 <= pushes <= 100:
        raise InvalidInputError(f"{flag} must be within 1..100")


def check_positive(value: int | float | None, flag: str) -> None:
    if value is not None and value <= 0:
        raise InvalidInputError(f"{flag} must be positive, got {value}")


def write_report(path: Path, text: str) -> None:
    """A report file (JSON, Markdown) written whole; its folder made if missing."""
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, text)


def write_json(path: Path, document: Any) -> None:
    write_report(path, strict_json(document))


def table_point(text: str) -> tuple[float, float]:
    """argparse type: "X,Y" in metres."""
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: needs X,Y in metres, e.g. 0.4,-0.05") from None
    if not all(math.isfinite(v) for v in (x, y)):
        raise argparse.ArgumentTypeError(f"{text!r}: needs finite X,Y")
    return (x, y)

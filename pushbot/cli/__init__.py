"""The `pushbot` command line: one module per command group, each of which only parses its
arguments, calls the library and prints. Every user mistake is one line on stderr and exit code 2;
a device fault mid-session is exit code 3. Ctrl-C (130) and SIGTERM (143) stop a command the
same way, through every `finally`.

The rule (checked by `tests/test_layers.py`): anything; nothing imports it.

May import: pushbot_base, hardware, sim_backend, calibration, pushbot.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager

from hardware.errors import PushbotError
from pushbot.cli.common import EXIT_FAULT, EXIT_USAGE, Formatter, Parser
from pushbot.errors import SessionFault


def build_parser() -> argparse.ArgumentParser:
    """The whole command tree (torch, pybullet and viser load only when a command runs)."""
    from pushbot.cli import (
        bench,
        calibrate,
        dataset,
        evaluate,
        hw,
        operator,
        perceive,
        sessions,
        sim,
        train,
    )

    top = Parser(
        prog="pushbot",
        description="Few-shot planar pushing of unknown objects: simulator, dataset, tools.",
        epilog="examples:\n  pushbot demo                 the whole method, live in the browser\n"
        "  pushbot demo --headless --json demo.json\n"
        "  pushbot sim push --shape rect_10x8 --contact 0.1 --direction 20 --json",
        formatter_class=Formatter,
    )
    groups = top.add_subparsers(dest="group", required=True, metavar="COMMAND")
    for module in (sim, dataset, bench, train, evaluate, hw, calibrate, perceive, sessions,
                   operator):  # fmt: skip
        module.register(groups)
    return top


class Terminated(KeyboardInterrupt):
    """SIGTERM (a `kill`, a service stop), met as Ctrl-C is: every `finally` runs, so the arm is
    stopped and disconnected (the xArm's controller put back as found), recordings are closed."""


@contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """While a command runs in the main thread, SIGTERM raises `Terminated`."""

    owner = os.getpid()

    def terminate(signum: int, frame: object) -> None:
        if os.getpid() != owner:  # a forked worker (a Pool's, ended by SIGTERM): die quietly
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
            os.kill(os.getpid(), signal.SIGTERM)
            return
        signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a second one must not cut the stop short
        raise Terminated()

    try:
        previous = signal.signal(signal.SIGTERM, terminate)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as done:  # --help, or a usage mistake (already printed in one line)
        return done.code if isinstance(done.code, int) else EXIT_USAGE
    run: Callable[[argparse.Namespace], int] = args.run
    try:
        with terminate_as_interrupt():
            return run(args)
    except SessionFault as err:
        print(f"pushbot: fault: {err}", file=sys.stderr)
        return EXIT_FAULT
    except PushbotError as err:
        print(f"pushbot: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as err:  # a path that cannot be written or read: one line, not a traceback
        where = f": {err.filename}" if err.filename else ""
        print(f"pushbot: error: {err.strerror or err}{where}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt as stop:
        why = "terminated" if isinstance(stop, Terminated) else "interrupted"
        advice = getattr(args, "advice", None)  # a command's own way to continue
        how = advice(args) if advice else "re-run the same command to continue"
        print(f"pushbot: {why}; {how}", file=sys.stderr)
        return 143 if isinstance(stop, Terminated) else 130


if __name__ == "__main__":
    sys.exit(main())

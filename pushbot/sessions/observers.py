"""What a session tells its watchers (the recorder, the web UI, a terminal): looks, plans, pushes,
messages; and a look's record of what the camera saw."""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pushbot.planning.trial import PlannedPush, Trial, View


@dataclass
class Look:
    """One look at the object: the view and what the camera saw."""

    view: View
    arrays: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def points(self) -> np.ndarray | None:
        return self.arrays.get("points")


class Observer:
    """Told of a session's progress; every method is optional."""

    def on_look(self, step: int, look: Look) -> None: ...

    def on_prior(self, record: dict[str, Any]) -> None: ...

    def on_map(self, trial: Trial) -> None: ...

    def on_plan(self, step: int, trial: Trial, planned: PlannedPush) -> None: ...

    def on_push(self, record: dict[str, Any], trial: Trial | None) -> None: ...

    def on_message(self, text: str) -> None: ...


class Observers(Observer):
    """Several observers as one: each is told of everything, in order."""

    def __init__(self, observers: Sequence[Observer]) -> None:
        self.observers = list(observers)

    def on_look(self, step: int, look: Look) -> None:
        for o in self.observers:
            o.on_look(step, look)

    def on_prior(self, record: dict[str, Any]) -> None:
        for o in self.observers:
            o.on_prior(record)

    def on_map(self, trial: Trial) -> None:
        for o in self.observers:
            o.on_map(trial)

    def on_plan(self, step: int, trial: Trial, planned: PlannedPush) -> None:
        for o in self.observers:
            o.on_plan(step, trial, planned)

    def on_push(self, record: dict[str, Any], trial: Trial | None) -> None:
        for o in self.observers:
            o.on_push(record, trial)

    def on_message(self, text: str) -> None:
        for o in self.observers:
            o.on_message(text)


class ProgressObserver(Observer):
    """A progress bar over a session's pushes."""

    def __init__(self, total: int, desc: str) -> None:
        from pushbot_base.progress import progress_bar

        self.bar = progress_bar(total=total, desc=desc, unit="push")

    def start(self, done: int, total: int) -> None:
        """A resumed session: `done` of `total` already made."""
        self.bar.total, self.bar.n = total, done
        self.bar.refresh()

    def on_push(self, record: dict[str, Any], trial: Trial | None) -> None:
        self.bar.update(1)
        if trial is not None:
            self.bar.set_postfix(to_target=f"{trial.distance * 1000:.0f} mm")

    def on_message(self, text: str) -> None:
        self.bar.write(text, file=sys.stderr)

    def close(self) -> None:
        self.bar.close()


class MessagePrinter(Observer):
    """Prints a session's messages to the terminal (beside a UI that shows them too)."""

    def on_message(self, text: str) -> None:
        print(text, file=sys.stderr, flush=True)


def as_observer(observer: Observer | Sequence[Observer] | None) -> Observer:
    if observer is None:
        return Observer()
    if isinstance(observer, Observer):
        return observer
    return Observers(observer)

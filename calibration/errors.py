"""Errors of perception: the object to push must be chosen (again)."""

from __future__ import annotations

from hardware.errors import InvalidInputError


class ChoiceError(InvalidInputError):
    """The object to push must be chosen (again): several and none chosen, or none at the
    point chosen."""


class SeveralObjectsError(ChoiceError):
    """Several objects are on the table and none was chosen.

    `what` lists them; `advice` says how to choose one, in the caller's words (the command line
    names its flags, the UI a click), given with `advised`."""

    ADVICE = "choose one"

    def __init__(self, what: str, advice: str = ADVICE) -> None:
        super().__init__(what, advice)
        self.what, self.advice = what, advice

    def __str__(self) -> str:
        return f"{self.what}; {self.advice}"

    def advised(self, advice: str) -> SeveralObjectsError:
        """The same refusal with another way to choose."""
        return SeveralObjectsError(self.what, advice)


class NoObjectThereError(ChoiceError):
    """No object lies at the table point chosen."""

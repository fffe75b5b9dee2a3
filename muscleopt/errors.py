"""Errors a user can cause, with where they came from.

A ``UserError`` is the user's to fix (a bad file, a name that matches
nothing); the CLI prints it as one line and exits with code 2. Anything else
is a bug in muscleopt.
"""
from __future__ import annotations


class UserError(Exception):
    """A mistake in the input; ``str()`` is the one line shown to the user."""


class ModelError(UserError):
    """A problem in a model file, located by file, element and line."""

    def __init__(self, message: str, file: str | None = None, line: int | None = None,
                 element: str | None = None):
        self.message = message
        self.file = file
        self.line = line
        self.element = element
        super().__init__(str(self))

    def __str__(self) -> str:
        where = ""
        if self.file:
            where = str(self.file)
            if self.line is not None:
                where += f":{self.line}"
            where += ": "
        element = f"{self.element}: " if self.element else ""
        return f"{where}{element}{self.message}"


class UnsupportedError(ModelError):
    """A component muscleopt reads but cannot compute (yet)."""

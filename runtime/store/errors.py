"""The store's errors: one line each, naming the file."""

from __future__ import annotations


class ResultsError(Exception):
    """A results file (or its parts) is missing, damaged, or not a cps results file."""


class ResultsNotFoundError(ResultsError, FileNotFoundError):
    """The results file, its folder, or one of its part files does not exist."""


class ResultsPermissionError(ResultsError, PermissionError):
    """The results file cannot be written (read-only folder, permissions)."""


class RunLockedError(ResultsError):
    """Another process holds the writer lock of this run."""


def one_line(text: object) -> str:
    return " ".join(str(text).split())

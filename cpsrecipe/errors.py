"""Errors users see: one line first, naming the file, line, column and key.

Every error that is the user's to fix (a bad recipe, rig, option or an envelope
violation) is an :class:`InputError`; the CLI prints ``str(err)`` and exits 2.
Several problems found at once travel together in an :class:`InputErrors`.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Location:
    """Where in a source file a value came from (1-based line and column)."""

    file: str = ""             # "": a command-line option's value, not a file
    line: int | None = None
    column: int | None = None

    def __str__(self) -> str:
        if self.line is None:
            return self.file
        return f"{self.file}:{self.line}:{self.column or 1}"


@dataclass
class InputError(Exception):
    """A problem with user input: ``FILE:LINE:COL: key.path: message``, ``PATH: option:
    message`` for a path, ``option: message`` for an option's value."""

    message: str
    key: str = ""
    location: Location = field(default_factory=Location)

    def __str__(self) -> str:
        parts = [p for p in (str(self.location), self.key) if p]
        return ": ".join(parts + [self.message])


class InputErrors(Exception):
    """All input problems found in one pass, in source order."""

    def __init__(self, errors: list[InputError]):
        super().__init__(errors)
        self.errors = sorted(
            errors, key=lambda e: (e.location.file, e.location.line or 0, e.location.column or 0)
        )

    MAX_LINES = 25

    def __str__(self) -> str:
        lines = [str(e) for e in self.errors[: self.MAX_LINES]]
        hidden = len(self.errors) - len(lines)
        if hidden:
            lines.append(f"... and {hidden} more")
        if len(self.errors) > 1:
            lines.append(f"({len(self.errors)} problems)")
        return "\n".join(lines)


def raise_all(errors: list[InputError]) -> None:
    """Raise the collected errors, if any."""
    if errors:
        raise InputErrors(errors)


def close_matches(word: str, candidates) -> str:
    """A ``did you mean`` suffix listing close matches (or the alternatives)."""
    import difflib

    cands = sorted(set(candidates))
    near = difflib.get_close_matches(word, cands, n=3, cutoff=0.6)
    if near:
        return " (did you mean " + " or ".join(repr(n) for n in near) + "?)"
    if len(cands) <= 12:
        return " (known: " + ", ".join(cands) + ")"
    return ""

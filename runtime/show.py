"""``cps show``: a run's provenance and its trials with their status."""

from __future__ import annotations

import re
import json
from pathlib import Path

from rich.console import Console
from rich.markup import escape
from rich.table import Table
from rich.text import Text

from ..errors import InputError, Location
from .store import ResultsError, summarize

PROVENANCE = ("recipe_name", "created", "cps_version", "backend", "device", "seed",
              "recipe_sha256", "format_version", "resumed")


_CONTROL = re.compile("[\x00-\x1f\x7f-\x9f]")


def _text(value) -> str:
    """Text from the file as printable text: damaged bytes decode to surrogates, which
    stdout cannot encode (they become U+FFFD), and control characters -- an ANSI escape
    sequence would drive the terminal -- are shown escaped (``\\x1b``)."""
    text = str(value).encode("utf-8", "surrogateescape").decode("utf-8", "replace")
    return _CONTROL.sub(lambda m: f"\\x{ord(m.group()):02x}", text)


def show_results(path: Path, console: Console | None = None) -> dict:
    console = console or Console(highlight=False, soft_wrap=True)
    try:
        info = summarize(path)
    except ResultsError as exc:
        raise InputError(str(exc).removeprefix(f"{path}: "), location=Location(str(path))) from None
    attrs = info["attrs"]
    # every text below comes from the file: printed as text, never as rich markup
    console.print(f"[bold]{escape(str(path))}[/bold] ({info['form']})")
    for key in PROVENANCE:
        if key in attrs:
            console.print(Text(f"  {key:<14} {_text(attrs[key])}"))
    table = Table(title="trials")
    for col in ("id", "status", "repeat", "samples", "exit reason"):
        table.add_column(col)
    for t in info["trials"]:
        style = {"complete": "green", "aborted": "yellow", "faulted": "red"}.get(t.status, "")
        table.add_row(Text(_text(t.id)), Text(_text(t.status), style=style), str(t.repeat),
                      str(t.n_samples), Text(_text(t.exit_reason)))
    for tid, status in info.get("unlinked", {}).items():  # a killed run: resume adopts them
        table.add_row(Text(_text(tid)), Text(_text(status), style="dim"), "", "",
                      Text("written, not linked yet (cps run --resume adopts it)"))
    console.print(table)
    counts = dict(info.get("counts", {}))
    for status in info.get("unlinked", {}).values():
        counts[status] = counts.get(status, 0) + 1
    line = ", ".join(f"{n} {s}" for s, n in counts.items()) or "no trials yet"
    listed = _listed(attrs)
    if listed is not None and listed > sum(counts.values()):
        line += f"; {listed - sum(counts.values())} of {listed} not run yet"
    console.print(Text(_text(line)))
    for text in _state(info):
        console.print(Text(_text(text)))
    return info


def _listed(attrs: dict) -> int | None:
    try:
        return len(json.loads(attrs.get("trial_list", ""))["trials"])
    except (TypeError, ValueError, KeyError, RecursionError):  # (JSON nested too deep)
        return None


def _state(info: dict) -> list[str]:
    """How the run stands: being written, stopped (and why), or ended without a word."""
    attrs, out = info["attrs"], []
    if info.get("writing"):
        out.append("state: being written (a cps run holds its lock)")
    try:
        stopped = json.loads(attrs["stopped"]) if "stopped" in attrs else None
    except (TypeError, ValueError, RecursionError):
        stopped = {"reason": attrs["stopped"]}
    if isinstance(stopped, dict):
        out.append(f"stopped: {stopped.get('state', '')} {stopped.get('reason', '')} "
                   f"(at {stopped.get('time', '?')})".replace("  ", " "))
    elif not info.get("writing") and info["form"] == "linked":
        out.append("state: not finished and not running (killed or crashed?); "
                   "finish it with cps run RECIPE --resume FILE")
    return out

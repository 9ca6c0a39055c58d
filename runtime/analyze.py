"""``cps analyze``: the analysis table into the results file (``/analysis``) and a CSV.

Writing never touches a trial.  The run file -- consolidated (trials inside) or
linked (an index of external links into ``<run>.h5.parts/``) -- is copied to a
temporary file in its own folder (named like the store's temporaries, so a
crashed copy is swept by the next writer), ``/analysis`` is replaced in the
copy, the copy is fsync'ed and ``os.replace``'d over the run file.  Readers see
the old file or the new one, never a mix; the part files are not touched.  A
run that a writer holds (``cps run`` in progress) is refused.  ``RunWriter.resume``
and ``finalize`` rebuild the run file from its trials and drop ``/analysis``:
run ``cps analyze`` again after resuming a run.

Layout of ``/analysis``::

    attrs: format="cps-analysis", format_version=1, created, cps_version,
           settings (JSON: bins, cycles, ..., corrections {inertia, drag}),
           columns (JSON: column order), units (JSON: column -> unit),
           features (JSON), csv (the table as CSV text)
    trial_id        (n,) str
    columns/<name>  (n,) float64 or str, attr units
"""

from __future__ import annotations

import json
import math
import os
import shutil
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Optional

import h5py
import numpy as np

from ..analysis.table import AnalysisTable
from .store import ResultsError, RunLockedError, open_results, parts_dir
from .store.atomic import atomic_path, lock_held

ANALYSIS_FORMAT = "cps-analysis"
ANALYSIS_VERSION = 1
_STR = h5py.string_dtype("utf-8")


def _check_not_being_written(path: Path) -> None:
    lock = parts_dir(path) / ".lock"
    if lock_held(lock):
        raise RunLockedError(f"{path}: a run is writing this file (lock {lock} is held); "
                             "analyze it when the run has ended")


def _column_array(values: list[Any]) -> np.ndarray:
    if all(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
           or v is None for v in values):
        return np.array([math.nan if v is None else float(v) for v in values], dtype=float)
    return np.array(["" if v is None else str(v) for v in values], dtype=_STR)


def _fill(g: h5py.Group, table: AnalysisTable, version: str) -> None:
    cols = table.columns()
    recs = table.records()
    units = table.units()
    g.attrs["format"] = ANALYSIS_FORMAT
    g.attrs["format_version"] = ANALYSIS_VERSION
    g.attrs["created"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
    g.attrs["cps_version"] = version
    g.attrs["settings"] = json.dumps(table.settings_dict(), sort_keys=True)
    g.attrs["columns"] = json.dumps(cols)
    g.attrs["units"] = json.dumps(units, sort_keys=True)
    g.attrs["features"] = json.dumps(list(table.features))
    g.attrs["csv"] = table.to_csv()
    g.create_dataset("trial_id", data=np.array([r["id"] for r in recs], dtype=_STR))
    cg = g.create_group("columns")
    for name in cols:
        ds = cg.create_dataset(name, data=_column_array([r.get(name) for r in recs]))
        ds.attrs["units"] = units.get(name, "")


def write_analysis(path: str | os.PathLike, table: AnalysisTable) -> Path:
    """Store ``table`` as ``/analysis`` of run file ``path``, atomically (see module doc)."""
    from .. import __version__

    path = Path(path)
    with open_results(path) as f:  # validates: a cps run file, every trial resolves
        trials = sorted(f["trials"])
    _check_not_being_written(path)
    try:
        with atomic_path(path) as tmp:
            shutil.copyfile(path, tmp)
            with h5py.File(tmp, "r+") as f:
                if "analysis" in f:
                    del f["analysis"]
                _fill(f.create_group("analysis"), table, __version__)
            with h5py.File(tmp, "r") as f:  # the copy holds the same trials (or links) and the table
                if sorted(f["trials"]) != trials or "analysis" not in f:
                    raise ResultsError(f"{path}: the copy with /analysis does not match the run file")
    except OSError as e:
        if isinstance(e, ResultsError):
            raise
        raise ResultsError(f"{path}: cannot store the analysis: {e.strerror or e}") from None
    return path


def read_analysis(path: str | os.PathLike) -> Optional[dict[str, Any]]:
    """The stored ``/analysis`` (attrs, settings, trial ids, columns), or None."""
    from ..analysis.data import read_analysis_group

    with open_results(path) as f:
        return read_analysis_group(f)


def _headline_table(table: AnalysisTable):
    from rich.table import Table

    from ..analysis.cycles import Stat
    from ..report import DISPLAY, headline_metrics

    metrics = [m for m in headline_metrics(table.features)
               if any(m in r.result.metrics for r in table.rows)]
    out = Table(title=f"{table.recipe_name}: {len(table.rows)} trials ({', '.join(table.features)})")
    for c in ["id", "status", "label", "cycles"] + [DISPLAY.get(m, (m, 1))[0] for m in metrics]:
        out.add_column(c, justify="right" if c not in ("status", "label") else "left")
    for r in table.rows:
        cells = [r.id, r.status, r.label or "-", f"{r.result.metrics.get('n_cycles', 0):.0f}"]
        for m in metrics:
            v, k = r.result.metrics.get(m), DISPLAY.get(m, (m, 1.0))[1]
            if isinstance(v, Stat):
                cells.append("-" if math.isnan(v.mean) else f"{v.mean * k:.4g} ± {v.std * abs(k):.2g}")
            elif isinstance(v, (int, float)):
                cells.append("-" if math.isnan(v) else f"{v * k:.4g}")
            else:
                cells.append("-")
        out.add_row(*cells)
    return out


def analyze_command(results: Path, *, inertia: Optional[Path] = None, drag: Optional[Path] = None,
                    output: Optional[Path] = None, store: bool = True, settings=None,
                    console=None) -> AnalysisTable:
    """``cps analyze``: analyse, print the headline table, store ``/analysis``, write the CSV."""
    from rich.console import Console

    from ..analysis.metrics import Settings
    from ..analysis.table import analyze
    from ..errors import InputError, Location
    from ..loading import write_atomic

    if console is None:
        console = Console(highlight=False, soft_wrap=True)
        if not console.is_terminal:
            console = Console(highlight=False, soft_wrap=True, width=160)
    if output is not None and output.suffix.lower() != ".csv":
        raise InputError("the table must end in .csv", key="-o", location=Location(str(output)))
    try:
        table = analyze(results, inertia=inertia, drag=drag, settings=settings or Settings())
    except ResultsError as exc:
        raise InputError(str(exc).removeprefix(f"{results}: "),
                         location=Location(str(results))) from None
    console.print(_headline_table(table))
    notes: dict[str, list[str]] = {}
    for r in table.rows:
        for n in r.result.notes:
            notes.setdefault(n.split(" at t = ")[0], []).append(r.id)
    for n, ids in notes.items():
        who = ", ".join(ids[:6]) + (f" and {len(ids) - 6} more" if len(ids) > 6 else "")
        console.print(f"[yellow]note[/yellow] ({len(ids)} trial{'s' if len(ids) > 1 else ''}: {who}): {n}")
    if store:
        try:
            write_analysis(results, table)
        except ResultsError as exc:
            raise InputError(str(exc).removeprefix(f"{results}: "),
                             location=Location(str(results))) from None
        console.print(f"stored /analysis in {results}")
    if output is not None:
        write_atomic(output, table.to_csv())
        console.print(f"wrote {output} ({len(table.rows)} rows, {len(table.columns())} columns)")
    return table

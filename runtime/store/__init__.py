"""Results store: one crash-safe HDF5 file per run.

On-disk design
--------------
While a run is being written::

    <run>.h5                 small "index" file: root attrs + /trials/<id> as h5py.ExternalLinks
    <run>.h5.parts/<id>.h5   one self-contained file per trial (group /trials/<id>)
    <run>.h5.parts/.lock     flock held by the one writer

Every file is written whole under a temporary name in its final folder, closed,
fsync'ed (on the rig) and moved into place atomically (:mod:`.atomic`).  A part file
therefore appears complete or not at all, and the index is always either the previous
or the next version; it is rewritten in batches, and a part written but not yet linked
is adopted by ``resume``.  No file of the record is held open between calls, so
``kill -9`` at any moment cannot damage a trial that ``write_trial`` already returned
for.  A trial's part is built in memory (:func:`build_part`, also in worker processes)
and written with plain writes.

``finalize()`` copies every part's group (raw compressed chunks) into one
self-contained file, replaces the index with it and removes the parts folder.  Readers
accept both forms; ``RunWriter.resume`` continues from either (a consolidated run is
split back into parts first).  How files are placed is the writer's strategy
(:mod:`.fast`): the rig's durable one, or the simulator's, which also merges each part
into the consolidated file as it is written.

Relative external links are resolved by HDF5 against the folder of the file
holding the link, so a run moved together with its parts folder stays
readable from any working directory. h5py's high-level API does not expose
an external-link prefix (its default link-access list is ``None``);
``open_results`` therefore checks that each trial link resolved to the
expected part file, which catches a stray ``HDF5_EXT_PREFIX`` redirecting it.

Modules: :mod:`.format` (the file, declared), :mod:`.atomic` (whole files),
:mod:`.h5io` (values, datasets), :mod:`.record` (a trial as handed over), :mod:`.part`
(a trial's part file), :mod:`.root` (root attrs), :mod:`.listing` (``/summary``),
:mod:`.reader`, :mod:`.runstate` (a run as resume finds it), :mod:`.writer`, :mod:`.fast`
(the placing strategies).  The names below are loaded on first use (``import h5py`` is not paid by
a command that only needs :mod:`.atomic` or :mod:`.format`).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

#: name -> the module defining it
_WHERE = {
    **dict.fromkeys(("FORMAT", "FORMAT_VERSION", "PART_FORMAT", "STATUSES", "AXES",
                     "REQUIRED_ROOT_ATTRS", "RESERVED_TRIAL_ATTRS", "EVENT_FIELDS",
                     "STORE_DTYPE", "LOG_LEVELS", "DATASETS", "ROOT_ATTRS", "TRIAL_ATTRS",
                     "TrialSummary", "parts_dir"), "format"),
    **dict.fromkeys(("ResultsError", "ResultsNotFoundError", "ResultsPermissionError",
                     "RunLockedError"), "errors"),
    **dict.fromkeys(("TrialRecord", "trial_record"), "record"),
    **dict.fromkeys(("TrialPart", "PlacedPart", "build_part", "place_part",
                     "IN_MEMORY_BYTES"), "part"),
    **dict.fromkeys(("open_results", "read_root_attrs", "read_trial", "writer_active"), "reader"),
    **dict.fromkeys(("summarize", "verify"), "listing"),
    **dict.fromkeys(("RunState", "inspect_run", "unlinked_parts"), "runstate"),
    **dict.fromkeys(("RunWriter",), "writer"),
    **dict.fromkeys(("INDEX_BATCH", "INDEX_SECONDS"), "fast"),
}

__all__ = sorted(_WHERE)


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_WHERE))


if TYPE_CHECKING:  # pragma: no cover
    from .errors import (ResultsError, ResultsNotFoundError, ResultsPermissionError,  # noqa: F401
                         RunLockedError)
    from .fast import INDEX_BATCH, INDEX_SECONDS  # noqa: F401
    from .format import (AXES, DATASETS, EVENT_FIELDS, FORMAT, FORMAT_VERSION,  # noqa: F401
                         LOG_LEVELS, PART_FORMAT, REQUIRED_ROOT_ATTRS, RESERVED_TRIAL_ATTRS,
                         ROOT_ATTRS, STATUSES, STORE_DTYPE, TRIAL_ATTRS, TrialSummary, parts_dir)
    from .runstate import RunState, inspect_run, unlinked_parts  # noqa: F401
    from .part import IN_MEMORY_BYTES, PlacedPart, TrialPart, build_part, place_part  # noqa: F401
    from .listing import summarize, verify  # noqa: F401
    from .reader import open_results, read_root_attrs, read_trial, writer_active  # noqa: F401
    from .record import TrialRecord, trial_record  # noqa: F401
    from .writer import RunWriter  # noqa: F401

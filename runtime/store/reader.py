"""Reading a results file: open and validate it (either form), read a trial, list its
trials from their groups (:mod:`.listing` lists them from ``/summary``)."""

from __future__ import annotations

import difflib
import json
import os
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

import h5py
import numpy as np

from . import atomic
from .errors import ResultsError, ResultsNotFoundError, ResultsPermissionError, one_line
from .format import (FORMAT, FORMAT_VERSION, PART_FORMAT, TrialSummary, id_key, norm_id,
                     parts_dir)
from .h5io import decode, decode_attrs


def open_h5(path: Path) -> h5py.File:
    """Open ``path`` read-only, turning every failure into a ResultsError."""
    if not path.exists():
        raise ResultsNotFoundError(f"{path}: no such results file")
    if path.is_dir():
        raise ResultsError(f"{path}: is a folder, not a results file")
    try:
        is_h5 = h5py.is_hdf5(path)
    except OSError as e:
        raise read_error(path, e) from None
    if not is_h5:
        raise ResultsError(f"{path}: not an HDF5 file (no HDF5 signature); expected a cps results file")
    try:
        return h5py.File(path, "r")
    except OSError as e:
        raise read_error(path, e) from None


def read_error(path: Path, e: OSError) -> ResultsError:
    if isinstance(e, PermissionError):
        return ResultsPermissionError(f"{path}: cannot read results file: permission denied")
    return ResultsError(
        f"{path}: damaged HDF5 file, cannot open it (truncated or incompletely copied?): {one_line(e)}"
    )


def check_root(f: h5py.File, path: Path) -> None:
    fmt = decode(f.attrs.get("format"))
    if fmt is None:
        raise ResultsError(f"{path}: not a cps results file (root has no 'format' attr; expected {FORMAT!r})")
    if fmt == PART_FORMAT:
        run = decode(f.attrs.get("run", "the run file"))
        raise ResultsError(f"{path}: is one trial's part file, not a run; open {run} instead")
    if fmt != FORMAT:
        raise ResultsError(f"{path}: wrong format attr {fmt!r}, expected {FORMAT!r}")
    version = decode(f.attrs.get("format_version"))
    if not isinstance(version, int):
        raise ResultsError(f"{path}: format_version attr is {version!r}, expected an int")
    if version > FORMAT_VERSION:
        raise ResultsError(
            f"{path}: format_version {version} is newer than this cps reads ({FORMAT_VERSION}); upgrade cps"
        )
    cls = f.get("trials", getclass=True)
    if cls is None or not issubclass(cls, h5py.Group):
        raise ResultsError(f"{path}: has no /trials group")


def check_trials(f: h5py.File, path: Path) -> str:
    """Check every /trials/<id> resolves; return the form ('linked' or 'consolidated')."""
    trials = f["trials"]
    parts = parts_dir(path)
    linked = False
    for tid in trials:
        link = trials.get(tid, getlink=True)
        where = f"/trials/{tid}"
        if isinstance(link, h5py.ExternalLink):
            linked = True
            expected = parts / f"{tid}.h5"
            if Path(link.filename) != Path(parts.name) / f"{tid}.h5":
                raise ResultsError(
                    f"{path}: {where} links to {link.filename!r}, expected {parts.name}/{tid}.h5"
                )
            if not expected.exists():
                raise ResultsNotFoundError(
                    f"{path}: {where} is stored in {expected}, which is missing "
                    f"(keep the {parts.name} folder next to the run file)"
                )
            try:
                g = trials[tid]
                part_file = g.file
                fmt = decode(part_file.attrs.get("format"))
                resolved = Path(part_file.filename)
            except (OSError, KeyError, RuntimeError) as e:  # RuntimeError: link loops
                raise ResultsError(f"{expected}: damaged part file for {where}: {one_line(e)}") from None
            if not os.path.samefile(resolved, expected):
                raise ResultsError(
                    f"{path}: {where} resolved to {resolved}, not {expected} "
                    f"(is HDF5_EXT_PREFIX set? unset it)"
                )
            if fmt != PART_FORMAT:
                raise ResultsError(f"{expected}: not a cps part file (format attr {fmt!r})")
            del g, part_file
        elif isinstance(link, h5py.HardLink):
            cls = trials.get(tid, getclass=True)
            if cls is None or not issubclass(cls, h5py.Group):
                raise ResultsError(f"{path}: {where} is not a group")
        else:
            raise ResultsError(f"{path}: {where} is a {type(link).__name__}, expected a group or part link")
    return "linked" if linked else "consolidated"


def open_results(path: str | os.PathLike) -> h5py.File:
    """Open a results file read-only (consolidated or linked-with-parts form).

    Validates the format attrs and that every trial resolves; raises
    ResultsError with a one-line message otherwise. Close the file when done
    (it is a context manager).
    """
    return open_validated(Path(path))[0]


def _damaged(path: Path, e: BaseException) -> ResultsError:
    # h5py reports damaged metadata (a checksum that fails) as any of these
    return ResultsError(f"{path}: damaged HDF5 file (metadata unreadable): {one_line(e)}")


def open_validated(path: Path) -> tuple[h5py.File, str]:
    f = open_h5(path)
    try:
        check_root(f, path)
        form = check_trials(f, path)
    except (OSError, RuntimeError, KeyError, ValueError, TypeError) as e:
        f.close()
        if isinstance(e, ResultsError):
            raise
        raise _damaged(path, e) from None
    except BaseException:
        f.close()
        raise
    return f, form


@contextmanager
def checked_root(path: Path) -> Iterator[h5py.File]:
    """The results file, read-only, its format attrs checked; what fails in the block
    (damaged metadata) is a ResultsError."""
    f = open_h5(path)
    try:
        check_root(f, path)
        yield f
    except (OSError, RuntimeError, KeyError, ValueError, TypeError) as e:
        if isinstance(e, ResultsError):
            raise
        raise _damaged(path, e) from None
    finally:
        f.close()


def read_root_attrs(path: str | os.PathLike) -> dict[str, Any]:
    """The root attrs of a results file (format checked), nothing else read."""
    with checked_root(Path(path)) as f:
        return decode_attrs(f.attrs)


def file_of(obj: h5py.HLObject) -> str:
    try:
        return obj.file.filename
    except Exception:  # pragma: no cover
        return "?"


def read_dataset(ds: h5py.Dataset) -> np.ndarray:
    declared = int(ds.size) * int(ds.dtype.itemsize)
    if declared > (64 << 20) and declared > 1100 * int(ds.id.get_storage_size()):
        raise ResultsError(
            f"{file_of(ds)}: dataset {ds.name} declares {declared:,} bytes but stores "
            f"{ds.id.get_storage_size():,}: not read (unwritten, or not written by cps)"
        )
    try:
        return ds[()]
    except OSError as e:
        raise ResultsError(
            f"{file_of(ds)}: dataset {ds.name} is corrupt, integrity check failed on read "
            f"(fletcher32 checksum or decompression): {one_line(e)}"
        ) from None


def dataset_names(g: h5py.Group) -> list[str]:
    """Every dataset below ``g``, as slash paths relative to it."""
    names: list[str] = []
    g.visititems(lambda name, obj: names.append(name) if isinstance(obj, h5py.Dataset) else None)
    return names


def _events(arr: np.ndarray) -> list[tuple[float, str, str, str]]:
    return [(float(r[0]), decode(r[1]), decode(r[2]), decode(r[3])) for r in arr.tolist()]


def read_trial(f: h5py.File, trial_id: str | int) -> dict[str, Any]:
    """One trial as plain data.

    Returns ``{"id", "status", "exit_reason", "repeat", "params", "attrs",
    "datasets": {name: ndarray}, "dataset_attrs": {name: attrs}, "events": [...]}``.
    Dataset names are slash paths relative to the trial (``"axes/theta/command"``).
    """
    tid = norm_id(trial_id)
    try:
        g = f["trials"][tid]
    except KeyError:
        have = sorted(f["trials"], key=id_key) if "trials" in f else []
        close = difflib.get_close_matches(tid, have, n=3)
        hint = f"; close: {', '.join(close)}" if close else ""
        raise ResultsError(f"{f.filename}: no trial {tid} ({len(have)} trials{hint})") from None
    except OSError as e:
        raise ResultsError(f"{f.filename}: /trials/{tid} cannot be opened: {one_line(e)}") from None
    try:
        return _read_group(g, tid)
    except (OSError, RuntimeError) as e:  # RuntimeError: h5py on link loops
        if isinstance(e, ResultsError):
            raise
        raise ResultsError(f"{file_of(g)}: /trials/{tid} is damaged: {one_line(e)}") from None


def _read_group(g: h5py.Group, tid: str) -> dict[str, Any]:
    attrs = decode_attrs(g.attrs)
    try:
        params = json.loads(attrs.get("params", "{}"))
    except ValueError:
        raise ResultsError(f"{file_of(g)}: /trials/{tid} attr 'params' is not valid JSON") from None
    datasets: dict[str, np.ndarray] = {}
    dataset_attrs: dict[str, dict] = {}
    events: list[tuple[float, str, str, str]] = []
    for name in dataset_names(g):
        ds = g[name]
        data = read_dataset(ds)
        if name == "events":
            events = _events(data)
            continue
        if data.dtype.kind in "OS" and h5py.check_string_dtype(ds.dtype) is not None:
            data = np.array([decode(v) for v in data.ravel().tolist()], dtype=object).reshape(data.shape)
        datasets[name] = data
        dataset_attrs[name] = decode_attrs(ds.attrs)
    return {
        "id": tid,
        "status": attrs.get("status"),
        "exit_reason": attrs.get("exit_reason"),
        "repeat": attrs.get("repeat"),
        "params": params,
        "attrs": attrs,
        "datasets": datasets,
        "dataset_attrs": dataset_attrs,
        "events": events,
    }


def summary_of(g: h5py.Group, tid: str) -> TrialSummary:
    """A trial's row as listed: from its group's attrs and its time's length (no samples)."""
    a = g.attrs
    time_ds = g.get("time")
    n = int(time_ds.shape[0]) if isinstance(time_ds, h5py.Dataset) else 0
    return TrialSummary(tid, decode(a.get("status", "")), decode(a.get("exit_reason", "")),
                        int(decode(a.get("repeat", 0))), n)


def _listing_by_groups(f: h5py.File, path: Path) -> list[TrialSummary]:
    """Every trial's row, each read from its group (a 10,000-trial file: seconds)."""
    trials, group = [], f["trials"]
    for tid in sorted(group, key=id_key):
        try:  # one lookup each (a 10,000-trial file: half the time of looking up twice)
            trials.append(summary_of(group[tid], tid))
        except (OSError, KeyError, ValueError, TypeError, RuntimeError) as e:
            raise ResultsError(f"{path}: /trials/{tid} is damaged: {one_line(e)}") from None
    return trials


def writer_active(path: str | os.PathLike) -> bool:
    """Whether a process holds the writer lock of run ``path`` (a ``cps run`` going on)."""
    return atomic.lock_held(parts_dir(path) / ".lock")

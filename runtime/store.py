"""Results store: one crash-safe HDF5 file per run.

On-disk design
--------------
While a run is being written::

    <run>.h5                 small "index" file: root attrs + /trials/<id> as h5py.ExternalLinks
    <run>.h5.parts/<id>.h5   one self-contained file per trial (group /trials/<id>)
    <run>.h5.parts/.lock     flock held by the one writer

Every file is written whole under a temporary name in its final folder
(``.<name>.tmp-<pid>-<hex>``), closed, fsync'ed (``RunWriter.durable``: on the
rig, not in the sim) and moved into place atomically (``_replace``; then the folder
is fsync'ed). A part file therefore appears complete or not at all, and the
index is always either the previous or the next version; it is rewritten in
batches (see ``RunWriter._linked``), and a part written but not yet linked is
adopted by ``resume``. No file of the record is held open between calls, so
``kill -9`` at any moment cannot damage a trial that ``write_trial`` already
returned for (the consolidated copy of ``merge_as_written`` is a temporary file).
A trial's part is built in memory (:func:`build_part`, also in worker
processes) and written with plain writes.

``finalize()`` copies every part's group (raw compressed chunks, via
``h5py`` copy) into one self-contained file, replaces the index with it and
removes the parts folder. Readers accept both forms; ``RunWriter.resume``
continues from either (a consolidated run is split back into parts first).
With ``RunWriter.merge_as_written`` (the sim) each part is also copied into
that file (open under a temporary name) as soon as it is placed, so that a
parallel run consolidates while its workers compute and ``finalize`` only
renames it; the parts stay the record until then, and any trouble (a full
disk, a replaced trial) falls back to the copy at the end. Not on the rig:
HDF5 crashes the process when one of its writes fails.

Relative external links are resolved by HDF5 against the folder of the file
holding the link, so a run moved together with its parts folder stays
readable from any working directory. h5py's high-level API does not expose
an external-link prefix (its default link-access list is ``None``);
``open_results`` therefore checks that each trial link resolved to the
expected part file, which catches a stray ``HDF5_EXT_PREFIX`` redirecting it.
"""

from __future__ import annotations

import difflib
import errno
import functools
import io
import json
import os
import re
import secrets
import shutil
import stat
import time
from collections import Counter
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, NamedTuple

import h5py
from h5py import filters, h5a, h5d, h5f, h5g, h5o, h5p, h5s, h5t
from h5py._hl.base import array_for_new_object  # h5py's conversion of a value to store
import hdf5plugin  # registers the Blosc filter (and others) with HDF5 for reading and writing
import numpy as np

try:  # POSIX only; without it the single-writer lock is skipped
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None  # type: ignore[assignment]

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "PART_FORMAT",
    "STATUSES",
    "AXES",
    "REQUIRED_ROOT_ATTRS",
    "TrialPart",
    "PlacedPart",
    "TrialRecord",
    "build_part",
    "place_part",
    "TrialSummary",
    "RunWriter",
    "ResultsError",
    "ResultsNotFoundError",
    "ResultsPermissionError",
    "RunLockedError",
    "open_results",
    "read_root_attrs",
    "inspect_run",
    "unlinked_parts",
    "RunState",
    "read_trial",
    "summarize",
    "verify",
    "parts_dir",
]

FORMAT = "cps-results"
FORMAT_VERSION = 1
PART_FORMAT = "cps-results-part"
STATUSES = ("complete", "aborted", "faulted")
AXES = ("X", "Y", "Z", "theta")
REQUIRED_ROOT_ATTRS = (
    "backend",
    "device",
    "seed",
    "recipe_name",
    "recipe_sha256",
    "recipe",
    "rig",
    "trial_list",
)
#: trial-group attribute names owned by the store; a parameter of the same
#: name is kept in the ``params`` JSON only.
RESERVED_TRIAL_ATTRS = ("status", "exit_reason", "repeat", "params")
EVENT_FIELDS = ("time", "state", "axis", "detail")

_LIBVER = ("v108", "v110")  # readable by HDF5 >= 1.10; checksummed metadata
STORE_DTYPE = np.float32   # samples: exact for the 16-bit sensor volts; ~1e-7 relative elsewhere
_CHUNK_BYTES = 512 * 1024  # target chunk size (fits the default 1 MiB chunk cache)
_ID_RE = re.compile(r"^\d{4,}$")
#: temporaries: ``.<name>.tmp-<pid>-<hex>`` (a file being written), ``.<name>.merge-<pid>-<hex>``
#: (the consolidated copy of ``merge_as_written``)
_TMP_RE = re.compile(r"^\.(?P<base>.+)\.(?:tmp|merge)-(?P<pid>\d+)-[0-9a-f]+$")
_PART_RE = re.compile(r"^(?P<id>\d{4,})\.h5$")
_STR = h5py.string_dtype("utf-8")
_EVENT_DTYPE = np.dtype([("time", "f8"), ("state", _STR), ("axis", _STR), ("detail", _STR)])
_COMPRESSIONS = ("blosc-lz4", "gzip", "lzf")


# --------------------------------------------------------------------------- errors


class ResultsError(Exception):
    """A results file (or its parts) is missing, damaged, or not a cps results file."""


class ResultsNotFoundError(ResultsError, FileNotFoundError):
    """The results file, its folder, or one of its part files does not exist."""


class ResultsPermissionError(ResultsError, PermissionError):
    """The results file cannot be written (read-only folder, permissions)."""


class RunLockedError(ResultsError):
    """Another process holds the writer lock of this run."""


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


# --------------------------------------------------------------------------- records


@dataclass
class TrialRecord:
    """Everything the runtime hands over for one trial.

    ``datasets`` maps slash paths (``"time"``, ``"load"``, ``"axes/theta/command"``,
    ``"raw/volts"``, ``"timing/jitter"``...) to ``(data, attrs)``; a value may also be
    a nested dict of the same shape (``{"timing": {"jitter": (arr, {...})}}``).
    Every dataset needs a ``units`` attr (``""`` for dimensionless).
    """

    trial_id: str
    status: str
    exit_reason: str
    repeat: int
    params: dict[str, Any]
    datasets: dict[str, Any]
    events: list[tuple[float, str, str, str]]
    attrs: dict[str, Any] = field(default_factory=dict)


class TrialSummary(NamedTuple):
    id: str
    status: str
    exit_reason: str
    repeat: int
    n_samples: int


# --------------------------------------------------------------------------- small helpers


def parts_dir(path: str | os.PathLike) -> Path:
    """The sidecar folder holding the part files of run file ``path``."""
    p = Path(path)
    return p.with_name(p.name + ".parts")


def _norm_id(trial_id: str | int) -> str:
    if isinstance(trial_id, (int, np.integer)) and not isinstance(trial_id, bool):
        if trial_id < 0:
            raise ValueError(f"trial id {trial_id} is negative")
        return f"{int(trial_id):04d}"
    if isinstance(trial_id, str) and _ID_RE.match(trial_id):
        return trial_id
    raise ValueError(
        f"trial id {trial_id!r} is not a 4-digit trial-list index like '0007'"
    )


def _id_key(tid: str) -> tuple[int, str]:
    return (len(tid), tid)


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def _cps_version() -> str:
    try:
        from importlib.metadata import version

        return version("cps")
    except Exception:  # pragma: no cover - not installed
        return "0+unknown"


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (set, frozenset)):
        return sorted(o)
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


def _to_json(value: Any) -> str:
    return json.dumps(value, default=_json_default, sort_keys=True, ensure_ascii=False)


_I64 = (-(2**63), 2**63 - 1)


def _scalar(value: Any) -> Any:
    """``value`` as an h5py-storable scalar (bool/int/float/str), or ``None``."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        v = int(value)
        return v if _I64[0] <= v <= _I64[1] else None
    if isinstance(value, (float, np.floating)):
        return float(value)
    if isinstance(value, str):
        return value if "\x00" not in value else None  # HDF5 strings cannot hold NUL
    return None


def _attr_for_group(value: Any) -> Any:
    """Root/trial attrs: scalars as themselves, anything else as JSON text."""
    s = _scalar(value)
    return _to_json(value) if s is None else s


def _attr_for_dataset(value: Any) -> Any:
    """Dataset attrs: scalars, homogeneous lists of str/numbers as arrays, else JSON."""
    s = _scalar(value)
    if s is not None:
        return s
    if isinstance(value, (list, tuple)) and value:
        if all(isinstance(v, str) for v in value):
            return np.array(list(value), dtype=_STR)
        if all(_scalar(v) is not None and not isinstance(v, str) for v in value):
            return np.asarray(value)
    if isinstance(value, np.ndarray) and value.dtype.kind in "biuf" and value.ndim == 1:
        return value
    return _to_json(value)


def _decode(value: Any) -> Any:
    """h5py attribute value -> plain Python (str, int, float, bool, list)."""
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "OS":
            return [_decode(v) for v in value.tolist()]
        return value
    if isinstance(value, np.generic):
        return value.item()
    return value


def _decode_attrs(attrs: h5py.AttributeManager) -> dict[str, Any]:
    return {k: _decode(attrs[k]) for k in attrs.keys()}


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover - e.g. EINVAL on some filesystems
        pass
    finally:
        os.close(fd)


def _tmp_path(final: Path, kind: str = "tmp") -> Path:
    return final.parent / f".{final.name}.{kind}-{os.getpid()}-{secrets.token_hex(4)}"


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, OSError):
        return True
    return True


def _stale_temps(folder: Path, base: str | None = None) -> list[Path]:
    """Temp files in ``folder`` left by writers that are no longer running."""
    out = []
    try:
        names = os.listdir(folder)
    except OSError:
        return out
    for name in names:
        m = _TMP_RE.match(name)
        if not m or (base is not None and m["base"] != base):
            continue
        if not _pid_alive(int(m["pid"])):
            out.append(folder / name)
    return out


def _remove_stale_temps(folder: Path, base: str | None = None) -> None:
    for p in _stale_temps(folder, base):
        with suppress(OSError):
            p.unlink()


def _os_error(final: Path, action: str, e: OSError) -> ResultsError:
    reason = e.strerror or _one_line(e)
    if isinstance(e, PermissionError):
        return ResultsPermissionError(
            f"{final}: cannot {action}: folder {final.parent} is not writable ({reason})"
        )
    if isinstance(e, FileNotFoundError):
        return ResultsNotFoundError(
            f"{final}: cannot {action}: folder {final.parent} does not exist"
        )
    return ResultsError(f"{final}: cannot {action}: {_one_line(e)}")


def _write_bytes(path: Path, data: memoryview, durable: bool = True) -> None:
    """Write ``data`` to the empty file ``path`` with plain writes, then fsync (if ``durable``).

    Not O_TRUNC: on ext4 a truncate-and-rewrite starts the file's writeback at close
    (``auto_da_alloc``), which made removing the parts folder 6x slower."""
    fd = os.open(path, os.O_WRONLY)
    try:
        view, done = memoryview(data), 0
        while done < len(view):
            done += os.write(fd, view[done:done + (8 << 20)])
        if durable:
            os.fsync(fd)
    finally:
        os.close(fd)


#: files up to this size are built in memory and then written with plain writes: HDF5
#: does not survive a failed write (a full disk, RLIMIT_FSIZE): its close() then crashes
#: the process (segfault), so the disk only ever sees os.write.
IN_MEMORY_BYTES = 256 << 20

#: the index (the run file's links to the parts) is rewritten once the unlinked trials
#: reach 1/INDEX_BATCH of the linked ones, or INDEX_SECONDS after the last rewrite
INDEX_BATCH = 8
INDEX_SECONDS = 1.0


def _ensure_room(final: Path, needed: int, action: str, consequence: str) -> None:
    """Refuse (ResultsError) a write of ``needed`` bytes that the disk or the file size
    limit cannot take: for files HDF5 writes itself (larger than IN_MEMORY_BYTES)."""
    try:
        st = os.statvfs(final.parent)
        free = st.f_bavail * st.f_frsize
    except (OSError, AttributeError):  # pragma: no cover - no statvfs
        free = None
    if free is not None and free < needed:
        raise ResultsError(f"{final}: cannot {action}: about {needed / 1e6:.1f} MB needed, "
                           f"{free / 1e6:.1f} MB free (no space left on device); {consequence}")
    try:
        import resource

        limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
        if limit == resource.RLIM_INFINITY:
            limit = -1
    except (ImportError, OSError, ValueError):  # pragma: no cover
        limit = -1
    if 0 <= limit < needed:
        raise ResultsError(f"{final}: cannot {action}: about {needed / 1e6:.1f} MB needed, the "
                           f"file size limit (ulimit -f) is {limit / 1e6:.1f} MB; {consequence}")


@contextmanager
def _atomic_h5(final: Path, *, exclusive: bool = False, in_memory: bool = True,
               durable: bool = True) -> Iterator[h5py.File]:
    """Yield a new HDF5 file that appears at ``final`` whole, or not at all.

    ``exclusive``: fail with FileExistsError instead of replacing ``final``.
    ``in_memory``: build the file in memory and write its bytes (see IN_MEMORY_BYTES).
    ``durable``: fsync the file and its folder, so the rename survives a power cut
    too (a killed process needs no fsync: the kernel has the bytes).
    """
    if in_memory:
        buf = io.BytesIO()
        with h5py.File(buf, "w", libver=_LIBVER) as f:
            yield f
        _atomic_bytes(final, buf.getbuffer(), exclusive=exclusive, durable=durable)
        return
    tmp = _tmp_path(final)  # created by HDF5 ("w-"): a truncated file is flushed at close (ext4)
    done = False
    try:
        try:
            with h5py.File(tmp, "w-", libver=_LIBVER) as f:
                yield f
            if durable:
                _fsync_file(tmp)
        except OSError as e:
            if isinstance(e, ResultsError):
                raise
            raise _os_error(final, "write results", e) from e
        _place(tmp, final, exclusive, durable)
        done = True
    finally:
        if not done:
            with suppress(OSError):
                os.unlink(tmp)


def _atomic_bytes(final: Path, data: memoryview | bytes, *, exclusive: bool = False,
                  durable: bool = True, tmp: Path | None = None) -> None:
    """Write a file's whole contents so that it appears at ``final`` whole, or not at all
    (into ``tmp`` from :func:`_new_tmp` if the caller reserved it already)."""
    tmp = tmp or _new_tmp(final)
    done = False
    try:
        try:
            _write_bytes(tmp, data, durable)
        except OSError as e:
            raise _os_error(final, "write results", e) from e
        _place(tmp, final, exclusive, durable)
        done = True
    finally:
        if not done:
            with suppress(OSError):
                os.unlink(tmp)


def _new_tmp(final: Path) -> Path:
    tmp = _tmp_path(final)
    try:
        os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    except OSError as e:
        raise _os_error(final, "write results", e) from None
    return tmp


def _place(tmp: Path, final: Path, exclusive: bool, durable: bool) -> None:
    """Move the finished ``tmp`` to ``final`` (atomically; ``exclusive``: only if absent)."""
    if exclusive:
        try:
            os.link(tmp, final)  # atomic "create if absent"
        except FileExistsError:
            raise FileExistsError(
                errno.EEXIST, "results file already exists; use RunWriter.resume", str(final)
            ) from None
        except OSError:  # no hard links on this filesystem
            if final.exists():
                raise FileExistsError(
                    errno.EEXIST, "results file already exists; use RunWriter.resume", str(final)
                ) from None
            os.replace(tmp, final)
        else:
            os.unlink(tmp)
    else:
        _replace(tmp, final)
    if durable:
        _fsync_dir(final.parent)


def _libc_renameat2():
    try:
        import ctypes

        return ctypes.CDLL(None, use_errno=True).renameat2
    except (ImportError, OSError, AttributeError):  # not Linux, or glibc < 2.28
        return None


_RENAMEAT2 = _libc_renameat2()
_AT_FDCWD, _RENAME_EXCHANGE = -100, 2


def _is_file(path: Path) -> bool:
    try:
        return stat.S_ISREG(os.lstat(path).st_mode)
    except OSError:
        return False


def _replace(tmp: Path, final: Path) -> None:
    """``os.replace(tmp, final)``; an existing ``final`` is swapped with ``tmp``
    (Linux ``renameat2(RENAME_EXCHANGE)``, equally atomic) and the old file removed.
    Renaming over a file makes ext4 write the new one back at once (``auto_da_alloc``):
    0.15 s of a 700 MB run file's finalize; a swap leaves it to the kernel's writeback."""
    if _RENAMEAT2 is not None and _is_file(final):
        if _RENAMEAT2(_AT_FDCWD, os.fsencode(tmp), _AT_FDCWD, os.fsencode(final), _RENAME_EXCHANGE) == 0:
            os.unlink(tmp)  # the old file (named as a temp: a crash here leaves a stale temp)
            return
    os.replace(tmp, final)


# --------------------------------------------------------------------------- writing trials


def _flatten(datasets: Mapping[str, Any], prefix: str = "") -> dict[str, tuple[np.ndarray, dict]]:
    flat: dict[str, tuple[np.ndarray, dict]] = {}
    for key, value in datasets.items():
        if not isinstance(key, str) or not key.strip("/"):
            raise ValueError(f"dataset name {key!r} is not a non-empty string")
        name = f"{prefix}{key.strip('/')}"
        if any(part in ("", ".", "..") for part in name.split("/")):
            raise ValueError(f"dataset name {name!r} has an empty or relative path component")
        if isinstance(value, Mapping):
            flat.update(_flatten(value, name + "/"))
        elif isinstance(value, tuple) and len(value) == 2 and isinstance(value[1], Mapping):
            flat[name] = (value[0], dict(value[1]))
        else:
            raise ValueError(
                f"dataset {name!r}: expected (data, attrs) with attrs a dict like "
                f"{{'units': 's'}}, got {type(value).__name__}"
            )
    return flat


def _as_array(name: str, data: Any) -> np.ndarray:
    arr = np.asarray(data)
    if arr.ndim == 0:
        raise ValueError(f"dataset {name!r} is a scalar; store scalars as trial attrs instead")
    if arr.dtype.kind in "US" or (arr.dtype.kind == "O" and all(isinstance(v, str) for v in arr.flat)):
        # fixed-length UTF-8: HDF5 refuses fletcher32 on variable-length string datasets
        encoded = [v.decode("utf-8") if isinstance(v, bytes) else str(v) for v in arr.ravel().tolist()]
        raw = [v.encode("utf-8") for v in encoded]
        width = max([len(b) for b in raw] + [1])
        arr = np.array(raw, dtype=h5py.string_dtype("utf-8", width)).reshape(arr.shape)
    elif arr.dtype.kind == "O":
        raise ValueError(f"dataset {name!r} has object dtype; give a numeric or string array")
    return arr


def _prepare(rec: TrialRecord) -> tuple[str, dict[str, tuple[np.ndarray, dict]], np.ndarray]:
    """Validate a record before anything touches the disk."""
    tid = _norm_id(rec.trial_id)
    if rec.status not in STATUSES:
        raise ValueError(f"trial {tid}: status {rec.status!r} is not one of {', '.join(STATUSES)}")
    if not isinstance(rec.exit_reason, str):
        raise ValueError(f"trial {tid}: exit_reason must be a str, got {type(rec.exit_reason).__name__}")
    if isinstance(rec.repeat, bool) or not isinstance(rec.repeat, (int, np.integer)):
        raise ValueError(f"trial {tid}: repeat must be an int, got {rec.repeat!r}")
    clash = sorted(set(rec.attrs) & set(RESERVED_TRIAL_ATTRS))
    if clash:
        raise ValueError(f"trial {tid}: attrs {clash} are reserved; set them as TrialRecord fields")
    try:
        _to_json(rec.params)
        for v in rec.attrs.values():
            _attr_for_group(v)
    except (TypeError, ValueError) as e:
        raise ValueError(f"trial {tid}: params/attrs are not JSON-serialisable: {e}") from None

    flat = {name: (_as_array(name, d), a) for name, (d, a) in _flatten(rec.datasets).items()}
    for name in flat:
        parents = ["/".join(name.split("/")[:i]) for i in range(1, name.count("/") + 1)]
        clash = [p for p in parents if p in flat]
        if clash:
            raise ValueError(f"trial {tid}: {clash[0]!r} is a dataset and also the group of {name!r}")
    if "events" in flat:
        raise ValueError(f"trial {tid}: 'events' is written from TrialRecord.events, not datasets")
    missing = sorted(n for n, (_, a) in flat.items() if "units" not in a)
    if missing:
        raise ValueError(
            f"trial {tid}: datasets {missing} have no 'units' attr (use '' for dimensionless)"
        )
    n = None
    if "time" in flat:
        t = flat["time"][0]
        if t.ndim != 1:
            raise ValueError(f"trial {tid}: 'time' must be 1-D, got shape {t.shape}")
        n = t.shape[0]
    if "load" in flat:
        shape = flat["load"][0].shape
        if len(shape) != 2 or shape[1] != 6 or (n is not None and shape[0] != n):
            raise ValueError(f"trial {tid}: 'load' must have shape ({n if n is not None else 'n'}, 6), got {shape}")
    if "raw/volts" in flat:
        shape = flat["raw/volts"][0].shape
        if len(shape) != 2 or shape[1] != 6:
            raise ValueError(f"trial {tid}: 'raw/volts' must have shape (m, 6), got {shape}")
    for name in list(flat):
        parts = name.split("/")
        if parts[0] != "axes":
            continue
        if len(parts) != 3:
            raise ValueError(f"trial {tid}: axis dataset {name!r} must be 'axes/<axis>/<signal>'")
        if parts[1] not in AXES:
            close = difflib.get_close_matches(parts[1], AXES, n=1, cutoff=0.3)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ValueError(
                f"trial {tid}: unknown axis {parts[1]!r} in {name!r} (axes: {', '.join(AXES)}){hint}"
            )
        arr, attrs = flat[name]
        if arr.ndim != 1 or (n is not None and arr.shape[0] != n):
            raise ValueError(
                f"trial {tid}: {name!r} must have shape ({n if n is not None else 'n'},), got {arr.shape}"
            )
        if parts[2] == "mode":
            if arr.dtype.kind not in "biu":
                raise ValueError(f"trial {tid}: {name!r} must be integer mode codes, got dtype {arr.dtype}")
            if arr.size and (arr.min() < -128 or arr.max() > 127):
                raise ValueError(f"trial {tid}: {name!r} has mode codes outside int8")
            flat[name] = (arr.astype(np.int8), attrs)

    try:
        events = np.array(
            [
                (float(t), "" if s is None else str(s), "" if a is None else str(a), "" if d is None else str(d))
                for (t, s, a, d) in rec.events
            ],
            dtype=_EVENT_DTYPE,
        )
    except (TypeError, ValueError) as e:
        raise ValueError(
            f"trial {tid}: events must be (time, state, axis, detail) tuples: {_one_line(e)}"
        ) from None
    if events.shape == (0,):
        events = np.zeros((0,), dtype=_EVENT_DTYPE)
    return tid, flat, events


def _chunks(shape: tuple[int, ...], itemsize: int) -> tuple[tuple[int, ...], tuple[int | None, ...]]:
    inner = tuple(max(d, 1) for d in shape[1:])
    row_bytes = max(1, int(np.prod(inner, dtype=np.int64)) * max(itemsize, 1))
    rows = max(1, _CHUNK_BYTES // row_bytes)
    rows = min(rows, max(shape[0], 1))
    chunks = (rows,) + inner
    if 0 in shape[1:]:
        maxshape: tuple[int | None, ...] = (None,) * len(shape)
    else:
        maxshape = (None,) + tuple(shape[1:])
    return chunks, maxshape


def _h5_filter(comp: dict) -> dict:
    """h5py ``create_dataset`` keywords of a compression spec.

    ``blosc-lz4`` is Blosc (HDF5 filter 32001, via hdf5plugin) with LZ4 and its
    own byte shuffle, one thread: 4-5x faster than lzf at a smaller size on
    the rig's float32 samples (benchmarks/run.py).  Reading it needs the filter:
    ``import hdf5plugin`` in Python, or ``HDF5_PLUGIN_PATH`` for other tools.
    """
    if comp["compression"] == "blosc-lz4":
        shuffle = hdf5plugin.Blosc.SHUFFLE if comp.get("shuffle", True) else hdf5plugin.Blosc.NOSHUFFLE
        return dict(hdf5plugin.Blosc(cname="lz4", clevel=comp["compression_opts"], shuffle=shuffle))
    return comp


# Writing goes through h5py's low-level API (h5a/h5d/h5g): its high-level calls
# check for and replace existing attributes and rebuild a dataset's property list
# each time, and were a quarter of building a trial's part (28 -> 20 ms per trial
# of passive-pitch-validation).  Every object written here is new.
_SCALAR_SPACE = h5s.create(h5s.SCALAR)
_TYPES: dict[tuple, tuple[h5t.TypeID, h5t.TypeID]] = {}


def _h5_types(dtype: np.dtype) -> tuple[h5t.TypeID, h5t.TypeID]:
    """(file type, memory type) of ``dtype``, as h5py makes them.  Cached by what
    h5py reads from a dtype (numpy's == ignores the string metadata; compound
    types, the events, are not cached)."""
    if dtype.names is not None:
        return h5t.py_create(dtype, logical=True), h5t.py_create(dtype)
    key = (dtype.str, h5py.check_string_dtype(dtype), h5py.check_vlen_dtype(dtype))
    types = _TYPES.get(key)
    if types is None:
        types = _TYPES[key] = (h5t.py_create(dtype, logical=True), h5t.py_create(dtype))
    return types


def _put_attrs(oid: Any, attrs: Mapping[str, Any]) -> None:
    """Create the attributes ``attrs`` on the new object ``oid`` (values as made by
    :func:`_attr_for_group` / :func:`_attr_for_dataset`; converted as h5py does)."""
    for name, value in attrs.items():
        data = array_for_new_object(value)
        file_type, memory_type = _h5_types(data.dtype)
        space = _SCALAR_SPACE if data.shape == () else h5s.create_simple(data.shape)
        attr = h5a.create(oid, name.encode("utf-8"), file_type, space)
        try:
            attr.write(data, mtype=memory_type)
        finally:
            attr.close()


@functools.lru_cache(maxsize=64)
def _dcpl(chunks: tuple[int, ...], maxshape: tuple, comp_json: str) -> h5p.PropDCID:
    """The dataset creation property list (chunks, compression, fletcher32) shared by
    the datasets of one chunk shape.  (h5py reads the type only for scale-offset,
    not used here; HDF5 gives the filters the dataset's own type at creation.)"""
    f = _h5_filter(json.loads(comp_json))
    return filters.fill_dcpl(h5p.create(h5p.DATASET_CREATE), chunks, np.dtype("u1"), chunks,
                             f.get("compression"), f.get("compression_opts"), f.get("shuffle"),
                             True, maxshape, None, None, False)


def _create_dataset(gid: Any, name: str, arr: np.ndarray, attrs: Mapping[str, Any], comp: dict) -> None:
    """A chunked, compressed, fletcher32-checksummed dataset ``name`` in group ``gid``."""
    chunks, maxshape = _chunks(arr.shape, arr.dtype.itemsize)
    dcpl = _dcpl(chunks, maxshape, json.dumps(comp, sort_keys=True))
    space = h5s.create_simple(arr.shape, tuple(h5s.UNLIMITED if m is None else m for m in maxshape))
    ds = h5d.create(gid, name.encode("utf-8"), _h5_types(arr.dtype)[0], space, dcpl=dcpl)
    try:
        if arr.size:
            ds.write(h5s.ALL, h5s.ALL, np.ascontiguousarray(arr))
        _put_attrs(ds, {k: _attr_for_dataset(v) for k, v in attrs.items()})
    finally:
        ds.close()


def _trial_attrs(rec: TrialRecord) -> dict[str, Any]:
    attrs: dict[str, Any] = {"status": rec.status, "exit_reason": rec.exit_reason,
                             "repeat": int(rec.repeat), "params": _to_json(rec.params)}
    attrs.update((k, _attr_for_group(v)) for k, v in rec.attrs.items())
    for k, v in rec.params.items():
        s = _scalar(v)
        if s is None or k in RESERVED_TRIAL_ATTRS or k in rec.attrs or not k:
            continue  # non-scalar or shadowed: kept in the params JSON only
        attrs[k] = s
    return attrs


def _fill_trial(g: h5py.Group, rec: TrialRecord, flat: dict, events: np.ndarray, comp: dict) -> None:
    _put_attrs(g.id, _trial_attrs(rec))
    groups = {"": g.id}

    def group(path: str) -> Any:  # the (new) group at ``path`` below g
        gid = groups.get(path)
        if gid is None:
            parent, _, leaf = path.rpartition("/")
            gid = groups[path] = h5g.create(group(parent), leaf.encode("utf-8"))
        return gid

    for name in sorted(flat):
        arr, attrs = flat[name]
        parent, _, leaf = name.rpartition("/")
        _create_dataset(group(parent), leaf, arr, attrs, comp)
    _create_dataset(
        g.id,
        "events",
        events,
        {"units": "s", "columns": list(EVENT_FIELDS), "description": "supervisor events; units apply to 'time'"},
        comp,
    )


def _compression(compression: str, compression_opts: Any, shuffle: bool) -> dict:
    """The JSON-able compression spec kept in the root attrs (see :func:`_h5_filter`)."""
    if compression not in _COMPRESSIONS:
        raise ValueError(
            f"compression {compression!r} is not supported; use one of {', '.join(_COMPRESSIONS)}"
        )
    if compression == "blosc-lz4":
        level = 5 if compression_opts is None else compression_opts
        if isinstance(level, bool) or not isinstance(level, int) or not 0 <= level <= 9:
            raise ValueError(f"blosc-lz4 compression_opts must be an int 0..9, got {compression_opts!r}")
        return {"compression": "blosc-lz4", "compression_opts": level, "shuffle": bool(shuffle)}
    if compression == "gzip":
        level = 4 if compression_opts is None else compression_opts
        if isinstance(level, bool) or not isinstance(level, int) or not 0 <= level <= 9:
            raise ValueError(f"gzip compression_opts must be an int 0..9, got {compression_opts!r}")
        return {"compression": "gzip", "compression_opts": level, "shuffle": bool(shuffle)}
    if compression_opts is not None:
        raise ValueError("lzf takes no compression_opts")
    return {"compression": "lzf", "shuffle": bool(shuffle)}


# --------------------------------------------------------------------------- reading helpers


def _open_h5(path: Path) -> h5py.File:
    """Open ``path`` read-only, turning every failure into a ResultsError."""
    if not path.exists():
        raise ResultsNotFoundError(f"{path}: no such results file")
    if path.is_dir():
        raise ResultsError(f"{path}: is a folder, not a results file")
    try:
        is_h5 = h5py.is_hdf5(path)
    except OSError as e:
        raise _read_error(path, e) from None
    if not is_h5:
        raise ResultsError(f"{path}: not an HDF5 file (no HDF5 signature); expected a cps results file")
    try:
        return h5py.File(path, "r")
    except OSError as e:
        raise _read_error(path, e) from None


def _read_error(path: Path, e: OSError) -> ResultsError:
    if isinstance(e, PermissionError):
        return ResultsPermissionError(f"{path}: cannot read results file: permission denied")
    return ResultsError(
        f"{path}: damaged HDF5 file, cannot open it (truncated or incompletely copied?): {_one_line(e)}"
    )


def _check_root(f: h5py.File, path: Path) -> None:
    fmt = _decode(f.attrs.get("format"))
    if fmt is None:
        raise ResultsError(f"{path}: not a cps results file (root has no 'format' attr; expected {FORMAT!r})")
    if fmt == PART_FORMAT:
        run = _decode(f.attrs.get("run", "the run file"))
        raise ResultsError(f"{path}: is one trial's part file, not a run; open {run} instead")
    if fmt != FORMAT:
        raise ResultsError(f"{path}: wrong format attr {fmt!r}, expected {FORMAT!r}")
    version = _decode(f.attrs.get("format_version"))
    if not isinstance(version, int):
        raise ResultsError(f"{path}: format_version attr is {version!r}, expected an int")
    if version > FORMAT_VERSION:
        raise ResultsError(
            f"{path}: format_version {version} is newer than this cps reads ({FORMAT_VERSION}); upgrade cps"
        )
    cls = f.get("trials", getclass=True)
    if cls is None or not issubclass(cls, h5py.Group):
        raise ResultsError(f"{path}: has no /trials group")


def _check_trials(f: h5py.File, path: Path) -> str:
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
                fmt = _decode(part_file.attrs.get("format"))
                resolved = Path(part_file.filename)
            except (OSError, KeyError, RuntimeError) as e:  # RuntimeError: link loops
                raise ResultsError(f"{expected}: damaged part file for {where}: {_one_line(e)}") from None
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
    return _open_validated(Path(path))[0]


def _open_validated(path: Path) -> tuple[h5py.File, str]:
    f = _open_h5(path)
    try:
        _check_root(f, path)
        form = _check_trials(f, path)
    except (OSError, RuntimeError, KeyError, ValueError, TypeError) as e:
        f.close()
        if isinstance(e, ResultsError):
            raise
        # h5py reports damaged metadata (a checksum that fails) as any of these
        raise ResultsError(f"{path}: damaged HDF5 file (metadata unreadable): {_one_line(e)}") from None
    except BaseException:
        f.close()
        raise
    return f, form


def _file_of(obj: h5py.HLObject) -> str:
    try:
        return obj.file.filename
    except Exception:  # pragma: no cover
        return "?"


def _read_dataset(ds: h5py.Dataset) -> np.ndarray:
    declared = int(ds.size) * int(ds.dtype.itemsize)
    if declared > (64 << 20) and declared > 1100 * int(ds.id.get_storage_size()):
        raise ResultsError(
            f"{_file_of(ds)}: dataset {ds.name} declares {declared:,} bytes but stores "
            f"{ds.id.get_storage_size():,}: not read (unwritten, or not written by cps)"
        )
    try:
        return ds[()]
    except OSError as e:
        raise ResultsError(
            f"{_file_of(ds)}: dataset {ds.name} is corrupt, integrity check failed on read "
            f"(fletcher32 checksum or decompression): {_one_line(e)}"
        ) from None


def _events(arr: np.ndarray) -> list[tuple[float, str, str, str]]:
    return [(float(r[0]), _decode(r[1]), _decode(r[2]), _decode(r[3])) for r in arr.tolist()]


def read_trial(f: h5py.File, trial_id: str | int) -> dict[str, Any]:
    """One trial as plain data.

    Returns ``{"id", "status", "exit_reason", "repeat", "params", "attrs",
    "datasets": {name: ndarray}, "dataset_attrs": {name: attrs}, "events": [...]}``.
    Dataset names are slash paths relative to the trial (``"axes/theta/command"``).
    """
    tid = _norm_id(trial_id)
    try:
        g = f["trials"][tid]
    except KeyError:
        have = sorted(f["trials"], key=_id_key) if "trials" in f else []
        close = difflib.get_close_matches(tid, have, n=3)
        hint = f"; close: {', '.join(close)}" if close else ""
        raise ResultsError(f"{f.filename}: no trial {tid} ({len(have)} trials{hint})") from None
    except OSError as e:
        raise ResultsError(f"{f.filename}: /trials/{tid} cannot be opened: {_one_line(e)}") from None
    try:
        return _read_group(g, tid)
    except (OSError, RuntimeError) as e:  # RuntimeError: h5py on link loops
        if isinstance(e, ResultsError):
            raise
        raise ResultsError(f"{_file_of(g)}: /trials/{tid} is damaged: {_one_line(e)}") from None


def _read_group(g: h5py.Group, tid: str) -> dict[str, Any]:
    attrs = _decode_attrs(g.attrs)
    try:
        params = json.loads(attrs.get("params", "{}"))
    except ValueError:
        raise ResultsError(f"{_file_of(g)}: /trials/{tid} attr 'params' is not valid JSON") from None
    datasets: dict[str, np.ndarray] = {}
    dataset_attrs: dict[str, dict] = {}
    names: list[str] = []
    g.visititems(lambda name, obj: names.append(name) if isinstance(obj, h5py.Dataset) else None)
    events: list[tuple[float, str, str, str]] = []
    for name in names:
        ds = g[name]
        data = _read_dataset(ds)
        if name == "events":
            events = _events(data)
            continue
        if data.dtype.kind in "OS" and h5py.check_string_dtype(ds.dtype) is not None:
            data = np.array([_decode(v) for v in data.ravel().tolist()], dtype=object).reshape(data.shape)
        datasets[name] = data
        dataset_attrs[name] = _decode_attrs(ds.attrs)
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


def summarize(path: str | os.PathLike) -> dict[str, Any]:
    """Provenance and per-trial status without reading any sample data.

    ``{"path", "form": "linked"|"consolidated", "attrs": {root attrs},
    "trials": [TrialSummary(id, status, exit_reason, repeat, n_samples)],
    "counts": {status: n}}``
    """
    path = Path(path)
    f, form = _open_validated(path)
    with f:
        trials, group = [], f["trials"]
        for tid in sorted(group, key=_id_key):
            try:  # one lookup each (a 10,000-trial file: half the time of looking up twice)
                g = group[tid]
                a = g.attrs
                time_ds = g.get("time")
                n = int(time_ds.shape[0]) if isinstance(time_ds, h5py.Dataset) else 0
                summary = TrialSummary(
                    tid,
                    _decode(a.get("status", "")),
                    _decode(a.get("exit_reason", "")),
                    int(_decode(a.get("repeat", 0))),
                    n,
                )
            except (OSError, KeyError, ValueError, TypeError, RuntimeError) as e:
                raise ResultsError(f"{path}: /trials/{tid} is damaged: {_one_line(e)}") from None
            trials.append(summary)
        attrs = _decode_attrs(f.attrs)
    unlinked = unlinked_parts(path, {t.id for t in trials}, read_data=False) \
        if form == "linked" or not trials else {}
    return {
        "path": str(path),
        "form": form,
        "attrs": attrs,
        "trials": trials,
        "counts": dict(Counter(t.status for t in trials)),
        "unlinked": unlinked,   # id -> status of parts written but not linked yet
        "writing": writer_active(path),   # a cps run holds the run's lock now
    }


def verify(path: str | os.PathLike) -> dict[str, Any]:
    """Read every dataset of every trial (checksums); raise one ResultsError listing all problems."""
    summary = summarize(path)
    problems = []
    with open_results(path) as f:
        for t in summary["trials"]:
            try:
                read_trial(f, t.id)
            except ResultsError as e:
                problems.append(str(e))
    if problems:
        raise ResultsError(f"{path}: {len(problems)} damaged trial(s): " + "; ".join(problems))
    return summary


# --------------------------------------------------------------------------- the writer


def _write_root_attrs(f: h5py.File, attrs: Mapping[str, Any]) -> None:
    """The root attrs of a new file."""
    _put_attrs(f.id, {k: _attr_for_group(v) for k, v in attrs.items()})


def _json_list(text: Any) -> list:
    """A root attr holding a JSON list (``resumed``, ``stops``); [] if absent or damaged."""
    try:
        value = json.loads(text) if isinstance(text, str) else []
    except ValueError:
        return []
    return value if isinstance(value, list) else []


def _data_problem(g: h5py.Group) -> str | None:
    """Read every chunk of every dataset below ``g`` (HDF5 checks each chunk's
    fletcher32 as it reads it); the first failure, or None."""
    names: list[str] = []
    g.visititems(lambda name, obj: names.append(name) if isinstance(obj, h5py.Dataset) else None)
    for name in names:
        ds = g[name]
        try:
            _read_dataset(ds)  # whole (a trial's datasets are small): 20 % faster than by chunk
        except (OSError, ValueError, ResultsError) as e:
            return f"{ds.name} fails its checksum or decompression ({_one_line(e)[:120]})"
    return None


def _trial_status(g: h5py.Group, where: str, tid: str, read_data: bool = True) -> str:
    """Status of one whole trial group (data checksummed), else ResultsError."""
    status = _decode(g.attrs.get("status"))
    if status not in STATUSES:
        raise ResultsError(f"{where}: /trials/{tid} has status {status!r}")
    problem = _data_problem(g) if read_data else None
    if problem is not None:
        raise ResultsError(f"{where}: trial {tid} is damaged: {problem}")
    return status


def _inspect_part(part: Path, tid: str, read_data: bool = True) -> str:
    """Status of a part file, or ResultsError if it is not a whole part for ``tid``
    (with ``read_data`` every chunk is read: a part whose bytes were changed is not whole)."""
    if not part.exists():
        raise ResultsNotFoundError(
            f"{part}: part file of trial {tid} is missing (resume with drop_broken=True to re-run it)"
        )
    f = _open_h5(part)
    try:
        fmt = _decode(f.attrs.get("format"))
        if fmt != PART_FORMAT:
            raise ResultsError(f"{part}: not a cps part file (format attr {fmt!r})")
        g = f.get(f"trials/{tid}")
        if not isinstance(g, h5py.Group):
            raise ResultsError(f"{part}: has no /trials/{tid} group")
        return _trial_status(g, str(part), tid, read_data)
    except (OSError, RuntimeError, KeyError) as e:
        raise ResultsError(f"{part}: damaged part file: {_one_line(e)}") from None
    finally:
        f.close()


@dataclass
class RunState:
    """A run file as ``resume`` finds it, read without writing anything
    (:func:`inspect_run`)."""

    path: Path
    root: dict[str, Any]
    statuses: dict[str, str]              # trials of the record, whole and checksummed
    broken: dict[str, ResultsError]       # trials of the record that are not (missing, damaged)
    unlinked: dict[str, str]              # whole parts written but not yet in the index
    hard: list[str]                       # trials stored in the run file itself (consolidated)


@contextmanager
def _checked_root(path: Path) -> Iterator[h5py.File]:
    """The results file, read-only, its format attrs checked; what fails in the block
    (damaged metadata) is a ResultsError."""
    f = _open_h5(path)
    try:
        _check_root(f, path)
        yield f
    except (OSError, RuntimeError, KeyError, ValueError, TypeError) as e:
        if isinstance(e, ResultsError):
            raise
        raise ResultsError(f"{path}: damaged HDF5 file (metadata unreadable): {_one_line(e)}") from None
    finally:
        f.close()


def read_root_attrs(path: str | os.PathLike) -> dict[str, Any]:
    """The root attrs of a results file (format checked), nothing else read."""
    with _checked_root(Path(path)) as f:
        return _decode_attrs(f.attrs)


def unlinked_parts(path: str | os.PathLike, linked: set[str] | Any = (),
                   read_data: bool = True) -> dict[str, str]:
    """Whole part files in the parts folder that the index does not link yet (a run
    killed between writing a part and rewriting its index): id -> status
    (``read_data=False``: their data are not checksummed)."""
    folder, out = parts_dir(path), {}
    try:
        names = sorted(os.listdir(folder))
    except OSError:
        return out
    for name in names:
        m = _PART_RE.match(name)
        if m and m["id"] not in linked:
            with suppress(ResultsError):
                out[m["id"]] = _inspect_part(folder / name, m["id"], read_data)
    return out


def writer_active(path: str | os.PathLike) -> bool:
    """Whether a process holds the writer lock of run ``path`` (a ``cps run`` going on)."""
    if fcntl is None:  # pragma: no cover
        return False
    try:
        fd = os.open(parts_dir(path) / ".lock", os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:  # pragma: no cover - filesystem without locks
        return False
    finally:
        os.close(fd)
    return False


def inspect_run(path: str | os.PathLike) -> RunState:
    """Everything :meth:`RunWriter.resume` needs to know, read-only: the root attrs,
    each trial's status with its data checksummed, the broken trials, and the
    whole parts not linked yet (adopted only when the run file is not consolidated)."""
    path = Path(path)
    statuses: dict[str, str] = {}
    broken: dict[str, ResultsError] = {}
    with _checked_root(path) as f:
        root = _decode_attrs(f.attrs)
        trials = f["trials"]
        links = {tid: trials.get(tid, getlink=True) for tid in trials}
        hard = [t for t, link in links.items() if isinstance(link, h5py.HardLink)]
        for tid in hard:
            try:
                statuses[tid] = _trial_status(trials[tid], str(path), tid)
            except (ResultsError, OSError, RuntimeError, KeyError, TypeError) as e:
                broken[tid] = e if isinstance(e, ResultsError) else \
                    ResultsError(f"{path}: trial {tid} is damaged: {_one_line(e)}")
    for tid, link in links.items():
        if isinstance(link, h5py.ExternalLink):
            try:
                statuses[tid] = _inspect_part(parts_dir(path) / f"{tid}.h5", tid)
            except ResultsError as e:
                broken[tid] = e
        elif not isinstance(link, h5py.HardLink):
            broken[tid] = ResultsError(f"{path}: /trials/{tid} is a {type(link).__name__}, "
                                       "expected a part link")
    unlinked = {} if hard else unlinked_parts(path, set(links))
    return RunState(path, root, statuses, broken, unlinked, hard)


class TrialPart(NamedTuple):
    """One trial's part file, whole, as bytes: what a worker sends the run's writer."""

    trial_id: str
    status: str
    image: bytes


class PlacedPart(NamedTuple):
    """A trial's part file that a worker process wrote into the run's parts folder
    itself (:func:`place_part`): its bytes need not pass through the writer."""

    trial_id: str
    status: str


def place_part(part: TrialPart, parts: str | os.PathLike, durable: bool = False) -> PlacedPart:
    """Write ``part`` into the parts folder ``parts`` (atomically, as the writer would);
    the writer then only links it (:meth:`RunWriter.write_part`)."""
    tid = _norm_id(part.trial_id)
    _atomic_bytes(Path(parts) / f"{tid}.h5", part.image, durable=durable)
    return PlacedPart(tid, part.status)


def _raw_bytes(flat: dict, events: np.ndarray) -> int:
    return (1 << 20) + events.nbytes + sum(a.nbytes for a, _ in flat.values())


def _part_attrs(tid: str, run_name: str) -> dict[str, Any]:
    return {"format": PART_FORMAT, "format_version": FORMAT_VERSION, "trial_id": tid,
            "run": run_name, "written": _now()}


def _fill_part(f: h5py.File, rec: TrialRecord, tid: str, flat: dict, events: np.ndarray,
               run_name: str, comp: dict) -> None:
    _put_attrs(f.id, _part_attrs(tid, run_name))
    _fill_trial(f.create_group(f"trials/{tid}"), rec, flat, events, comp)


def build_part(rec: TrialRecord, run_name: str, comp: dict) -> TrialPart | None:
    """The part file of ``rec`` built in memory (validated, compressed, checksummed), or
    None when it is larger than IN_MEMORY_BYTES (then the writer lets HDF5 write it).

    Pure apart from the clock: no disk.  Workers call it so that compression runs
    in parallel; the writer only places the bytes (:meth:`RunWriter.write_part`).
    """
    tid, flat, events = _prepare(rec)
    if _raw_bytes(flat, events) > IN_MEMORY_BYTES:
        return None
    buf = io.BytesIO()
    with h5py.File(buf, "w", libver=_LIBVER) as f:
        _fill_part(f, rec, tid, flat, events, run_name, comp)
    return TrialPart(tid, rec.status, buf.getvalue())


class _Merged:
    """The consolidated file being filled while a run is written (``merge_as_written``):
    open under a temporary name beside the run file, moved over it by ``place``."""

    def __init__(self, final: Path, tmp: Path | None, f: h5py.File | None):
        self.final, self.tmp = final, tmp
        self.file = f
        self.trials = f.create_group("trials") if f is not None else None
        self.ids: set[str] = set()

    @classmethod
    def open(cls, final: Path) -> "_Merged":
        tmp = _tmp_path(final, "merge")
        try:
            return cls(final, tmp, h5py.File(tmp, "w-", libver=_LIBVER))
        except OSError:
            with suppress(OSError):
                os.unlink(tmp)
            return cls.none(final)

    @classmethod
    def none(cls, final: Path) -> "_Merged":
        """No merging for this run (``failed``): ``finalize`` copies every part."""
        return cls(final, None, None)

    @property
    def failed(self) -> bool:
        return self.file is None

    def discard(self) -> None:
        """Stop merging and remove the file (``finalize`` then copies every part)."""
        if self.file is not None:
            with suppress(Exception):
                self.file.close()
            self.file = self.trials = None
        if self.tmp is not None:
            with suppress(OSError):
                os.unlink(self.tmp)
            self.tmp = None

    def place(self, tids: list[str], root: Mapping[str, Any], durable: bool) -> bool:
        """Move the file over the run file if it holds exactly ``tids``; else remove it
        and return False."""
        if self.file is None or self.ids != set(tids):
            self.discard()
            return False
        try:
            _write_root_attrs(self.file, root)
            self.file.close()
            self.file = None
            if durable:
                _fsync_file(self.tmp)
            _place(self.tmp, self.final, exclusive=False, durable=durable)
        except (OSError, ResultsError):
            self.discard()
            return False
        return True


class RunWriter:
    """Writes one run, trial by trial, so that completed trials survive any crash.

    Use :meth:`create` or :meth:`resume`; as a context manager it finalizes on a
    clean exit and only closes (leaving the linked form) on an exception.
    """

    def __init__(self, path: Path, root_attrs: dict[str, Any], comp: dict, trials: dict[str, str]):
        # private: use create() / resume()
        self.path = path
        self.parts = parts_dir(path)
        self._root = root_attrs
        self._comp = comp
        self._trials = trials  # id -> status
        self._lock_fd: int | None = None
        self._closed = False
        self._finalized = False
        self._unlinked = 0  # trials whose part is written but not yet in the index
        self._index_time = time.monotonic()
        #: fsync every file and rename (power-cut safe); the sim turns it off (its trials
        #: are regenerable from the seed, and a killed process loses nothing without it)
        self.durable = True
        #: copy each trial into the consolidated file as it is written (see the module doc)
        self.merge_as_written = False
        self._merged: _Merged | None = None
        self._root_changed = False  # root attrs to write with the next index (or at close)

    @property
    def compression(self) -> dict:
        """The compression spec of this run's datasets (for :func:`build_part` in workers)."""
        return dict(self._comp)

    # ---- construction

    @classmethod
    def create(
        cls,
        path: str | os.PathLike,
        root_attrs: dict,
        *,
        compression: str = "gzip",
        compression_opts: Any = 4,
        shuffle: bool = True,
        durable: bool = True,
    ) -> "RunWriter":
        """Start a new run file (zero trials). Refuses to overwrite (FileExistsError)."""
        path = Path(path)
        comp = _compression(compression, None if compression == "lzf" else compression_opts, shuffle)
        missing = [k for k in REQUIRED_ROOT_ATTRS if k not in root_attrs]
        if missing:
            raise ValueError(f"{path}: root attrs missing {missing} (required: {', '.join(REQUIRED_ROOT_ATTRS)})")
        for k, v in (("format", FORMAT), ("format_version", FORMAT_VERSION)):
            if k in root_attrs and root_attrs[k] != v:
                raise ValueError(f"{path}: root attr {k!r} is set by the store ({v!r}), got {root_attrs[k]!r}")
        tl = root_attrs["trial_list"]
        if isinstance(tl, str):
            try:
                json.loads(tl)
            except ValueError as e:
                raise ValueError(f"{path}: root attr 'trial_list' is not valid JSON: {e}") from None
        if os.path.lexists(path):
            raise FileExistsError(errno.EEXIST, "results file already exists; use RunWriter.resume", str(path))
        parts = parts_dir(path)
        if os.path.lexists(parts):
            raise FileExistsError(
                errno.EEXIST,
                f"parts folder exists without {path.name} (left from another run?); move it away",
                str(parts),
            )
        attrs: dict[str, Any] = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "cps_version": _cps_version(),
            "created": _now(),
        }
        attrs.update({k: v for k, v in root_attrs.items() if k not in ("format", "format_version")})
        attrs["compression"] = _to_json(comp)
        try:
            attrs = {k: _attr_for_group(v) for k, v in attrs.items()}
        except (TypeError, ValueError) as e:
            raise ValueError(f"{path}: root attrs are not JSON-serialisable: {e}") from None
        _remove_stale_temps(path.parent, base=path.name)
        w = cls(path, attrs, comp, {})
        w.durable = durable
        w._write_index(exclusive=True)
        w._lock()
        return w

    @classmethod
    def resume(cls, path: str | os.PathLike, *, drop_broken: bool = False,
               durable: bool = True, state: "RunState | None" = None) -> "RunWriter":
        """Reopen a run (either form); root attrs and trials are kept.

        Everything is checked before anything is written (:func:`inspect_run`, or
        ``state`` from it): each trial's status and every chunk's checksum.  Part
        files written whole but not yet linked (killed between the two steps) are
        adopted when they pass; ``drop_broken``: forget trials whose part or data
        are missing or damaged (they can then be re-run) instead of raising.
        """
        path = Path(path)
        state = state or inspect_run(path)
        if state.broken and not drop_broken:
            raise next(iter(state.broken.values()))
        root = dict(state.root)
        try:
            comp = json.loads(root.get("compression", ""))
            comp = _compression(comp["compression"], comp.get("compression_opts"), comp.get("shuffle", True))
        except (ValueError, KeyError, TypeError):
            comp = _compression("gzip", 4, True)
        root["resumed"] = _to_json([*_json_list(root.get("resumed")), _now()])
        stopped = root.pop("stopped", None)  # the stop this resume answers: kept in "stops"
        if stopped is not None:
            with suppress(TypeError, ValueError):
                stopped = json.loads(stopped)
            root["stops"] = _to_json([*_json_list(root.get("stops")), stopped])

        w = cls(path, root, comp, {})
        w.durable = durable
        w._lock()
        try:
            _remove_stale_temps(w.parts)
            _remove_stale_temps(path.parent, base=path.name)
            hard = [t for t in state.hard if t not in state.broken]
            if hard:
                w._split(hard)
            w._trials = {**state.statuses, **state.unlinked}
            w._write_index()
        except BaseException:
            w.close()
            raise
        return w

    # ---- state

    def completed_ids(self) -> set[str]:
        """Trials whose status is 'complete' (these need not be run again)."""
        return {t for t, s in self._trials.items() if s == "complete"}

    def trial_ids(self) -> list[str]:
        """All stored trials, in trial-list order."""
        return sorted(self._trials, key=_id_key)

    def statuses(self) -> dict[str, str]:
        return {t: self._trials[t] for t in self.trial_ids()}

    @property
    def root_attrs(self) -> dict[str, Any]:
        return dict(self._root)

    @property
    def closed(self) -> bool:
        return self._closed

    # ---- writing

    def write_trial(self, rec: TrialRecord) -> None:
        """Store one trial atomically; an existing id (e.g. a faulted trial re-run) is replaced."""
        self._check_open()
        path = self.parts / f"{_norm_id(rec.trial_id)}.h5"
        tmp = _new_tmp(path)  # first: a read-only folder fails before any work
        try:
            part = build_part(rec, self.path.name, self._comp)
        except BaseException:
            with suppress(OSError):
                os.unlink(tmp)
            raise
        if part is not None:
            self._yielding_space(lambda first: _atomic_bytes(path, part.image, durable=self.durable,
                                                             tmp=tmp if first else None))
            self._linked(part.trial_id, part.status)
            self._merge(part.trial_id)
            return
        os.unlink(tmp)
        tid, flat, events = _prepare(rec)  # too large to build in memory: HDF5 writes the file

        def write_h5(first: bool) -> None:
            _ensure_room(path, _raw_bytes(flat, events), "write results",
                         "nothing of this trial was written")
            with _atomic_h5(path, in_memory=False, durable=self.durable) as f:
                _fill_part(f, rec, tid, flat, events, self.path.name, self._comp)

        self._yielding_space(write_h5)
        self._linked(tid, rec.status)
        self._merge(tid)

    def write_part(self, part: TrialPart | PlacedPart) -> None:
        """Store a trial built by :func:`build_part` (e.g. in a worker process), or link
        one a worker has placed in :attr:`parts` already (:func:`place_part`)."""
        self._check_open()
        tid = _norm_id(part.trial_id)
        if part.status not in STATUSES:
            raise ValueError(f"trial {tid}: status {part.status!r} is not one of {', '.join(STATUSES)}")
        path = self.parts / f"{tid}.h5"
        if isinstance(part, PlacedPart):
            if not path.is_file():
                raise ResultsNotFoundError(f"{path}: part file of trial {tid} was not placed")
        else:
            self._yielding_space(lambda first: _atomic_bytes(path, part.image, durable=self.durable))
        self._linked(tid, part.status)
        self._merge(tid)

    def _yielding_space(self, write: Callable[[bool], None]) -> None:
        """``write(first)`` a part file; should it fail while the merged copy holds disk
        space, drop the copy (``finalize`` then copies every part) and write once more:
        the record comes first."""
        try:
            write(True)
        except ResultsError:
            if self._merged is None or self._merged.failed:
                raise
            self._merged.discard()
            write(False)

    def _linked(self, tid: str, status: str) -> None:
        """Record a trial whose part is on disk; rewrite the index (its links) when due.

        The index is rewritten whole (atomically), and each rewrite costs in
        proportion to the run's trials, so a rewrite per trial would make a long
        sweep quadratic (168 trials: 3.2 s of the 12 s).  It is rewritten when the
        unlinked trials reach 1/INDEX_BATCH of the linked ones (on a ``durable``
        writer; in the sim, as many as the linked ones), when INDEX_SECONDS have
        passed on a ``durable`` writer (every trial of a rig run), and at close.
        A part not yet linked is whole on disk: ``resume`` adopts it, so nothing is
        lost in a crash.
        """
        new = tid not in self._trials
        self._trials[tid] = status
        if not new:  # links are by name: a replaced part needs no new index
            return
        self._unlinked += 1
        linked = len(self._trials) - self._unlinked
        batch = INDEX_BATCH if self.durable else 1  # the sim: rewritten as its trials double
        if (self._unlinked * batch >= linked
                or (self.durable and time.monotonic() - self._index_time >= INDEX_SECONDS)):
            self._write_index()

    def finalize(self) -> Path:
        """Consolidate into one self-contained file and remove the parts folder. Idempotent."""
        if self._finalized:
            return self.path
        self._check_open()
        merged, self._merged = self._merged, None
        if merged is None or not merged.place(self.trial_ids(), self._root, self.durable):
            self._check_space()  # HDF5 writes it (never the whole run in memory): room checked first
            with _atomic_h5(self.path, in_memory=False, durable=self.durable) as out:
                _write_root_attrs(out, self._root)
                dest = out.create_group("trials")
                for tid in self.trial_ids():
                    self._copy_part(tid, dest)
        self._finalized = True
        shutil.rmtree(self.parts, ignore_errors=True)
        self.close()
        return self.path

    def record_stop(self, state: str, reason: str) -> None:
        """Why the run stopped early: root attr ``stopped`` (JSON ``{state, reason,
        time}``, shown by ``cps show``), written with the index at close; a resume
        moves it into the list ``stops``."""
        self._check_open()
        self._root["stopped"] = _to_json({"state": state, "reason": reason, "time": _now()})
        self._root_changed = True

    def discard(self) -> None:
        """Remove a new run that holds no trial (it failed before its first): the
        index and the parts folder, so that the same path can be run again."""
        if self._trials or self._finalized:
            raise RuntimeError(f"{self.path}: holds trials; only an empty run is discarded")
        self._root_changed = False
        if self._merged is not None:
            self._merged.discard()
            self._merged = None
        with suppress(OSError):
            os.unlink(self.path)
        shutil.rmtree(self.parts, ignore_errors=True)
        self.close()

    def close(self) -> None:
        """Release the writer lock; the run stays resumable (linked form unless finalized)."""
        if (self._unlinked or self._root_changed) and not self._finalized and not self._closed:
            with suppress(OSError, ResultsError):  # else resume adopts the parts
                self._write_index()
        if self._merged is not None:
            self._merged.discard()
            self._merged = None
        if self._lock_fd is not None:
            with suppress(OSError):
                os.close(self._lock_fd)
            self._lock_fd = None
        self._closed = True

    def __enter__(self) -> "RunWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            self.finalize()
        else:
            self.close()
        return False

    def __del__(self) -> None:  # pragma: no cover - best effort
        with suppress(Exception):
            self.close()

    def __repr__(self) -> str:
        state = "finalized" if self._finalized else "closed" if self._closed else "open"
        return f"<RunWriter {self.path} {len(self._trials)} trials, {state}>"

    # ---- internals

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"{self.path}: RunWriter is closed; use RunWriter.resume to add trials")

    def _lock(self) -> None:
        try:
            self.parts.mkdir(exist_ok=True)
            fd = os.open(self.parts / ".lock", os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as e:
            raise _os_error(self.parts, "create the parts folder", e) from None
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise RunLockedError(
                    f"{self.path}: another process is writing this run (lock {self.parts / '.lock'} is held)"
                ) from None
            except OSError:  # pragma: no cover - filesystem without locks
                pass
        self._lock_fd = fd

    def _copy_part(self, tid: str, dest: h5py.Group) -> None:
        """Copy trial ``tid``'s group from its part file into ``dest`` (raw chunks; HDF5's
        own H5Ocopy, low-level: h5py's File objects were a fifth of the merge's cost)."""
        part = self.parts / f"{tid}.h5"
        try:
            src = h5f.open(os.fsencode(part), h5f.ACC_RDONLY)
        except FileNotFoundError:
            raise ResultsNotFoundError(f"{part}: part file of trial {tid} is missing") from None
        except OSError as e:
            raise _read_error(part, e) from None
        try:
            h5o.copy(src, f"trials/{tid}".encode(), dest.id, tid.encode())
        except (OSError, KeyError) as e:
            raise ResultsError(f"{part}: cannot copy /trials/{tid}: {_one_line(e)}") from None
        finally:
            src.close()

    def _merge(self, tid: str) -> None:
        """With ``merge_as_written``: copy the trial just placed into the consolidated
        file; on any trouble give up merging (``finalize`` then copies every part)."""
        if not self.merge_as_written:
            return
        if self._merged is None:  # a resumed run, with trials from before: copied at the end
            fresh = set(self._trials) == {tid}
            self._merged = _Merged.open(self.path) if fresh else _Merged.none(self.path)
        if self._merged.failed:
            return
        try:
            if tid in self._merged.ids:  # a replaced trial: its old group would stay as dead space
                raise ResultsError(f"trial {tid} replaced")
            needed = (1 << 20) + (self.parts / f"{tid}.h5").stat().st_size
            _ensure_room(self._merged.tmp, needed, "merge", "")
            self._copy_part(tid, self._merged.trials)
        except (ResultsError, OSError):
            self._merged.discard()
            return
        self._merged.ids.add(tid)

    def _check_space(self) -> int:
        """Bytes the consolidated file needs (about the parts' total); refused before
        writing if the disk or RLIMIT_FSIZE cannot take them (HDF5 would crash)."""
        needed = 1 << 20
        for tid in self.trial_ids():
            with suppress(OSError):
                needed += (self.parts / f"{tid}.h5").stat().st_size
        _ensure_room(self.path, needed, "consolidate the run",
                     f"the trials stay in {self.parts.name}")
        return needed

    def _write_index(self, *, exclusive: bool = False) -> None:
        with _atomic_h5(self.path, exclusive=exclusive, durable=self.durable) as f:
            _write_root_attrs(f, self._root)
            g = f.create_group("trials")
            for tid in self.trial_ids():
                g[tid] = h5py.ExternalLink(f"{self.parts.name}/{tid}.h5", f"/trials/{tid}")
        self._unlinked = 0
        self._root_changed = False
        self._index_time = time.monotonic()

    def _split(self, tids: list[str]) -> None:
        """Copy trials of a consolidated run file back into part files."""
        src = _open_h5(self.path)
        try:
            for tid in tids:
                with _atomic_h5(self.parts / f"{tid}.h5", durable=self.durable) as f:
                    _put_attrs(f.id, _part_attrs(tid, self.path.name))
                    try:
                        src.copy(src[f"trials/{tid}"], f.require_group("trials"), name=tid)
                    except (OSError, KeyError) as e:
                        raise ResultsError(f"{self.path}: cannot copy /trials/{tid}: {_one_line(e)}") from None
        finally:
            src.close()

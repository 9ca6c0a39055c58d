"""The run file's root attributes (:data:`format.ROOT_ATTRS`): those of a new run, checked
before anything is written, and those a resume carries on."""

from __future__ import annotations

import errno
import json
import os
from contextlib import suppress
from pathlib import Path
from typing import Any

from .format import FORMAT, FORMAT_VERSION, REQUIRED_ROOT_ATTRS, parts_dir
from .h5io import attr_for_group, compression_spec, json_list, to_json
from .part import now


def _cps_version() -> str:
    try:
        from importlib.metadata import version

        return version("cps")
    except Exception:  # pragma: no cover - not installed
        return "0+unknown"


def new_root(path: Path, root_attrs: dict, comp: dict) -> dict[str, Any]:
    """The root attrs of a new run at ``path`` (ValueError if incomplete; FileExistsError
    if the run or its parts folder exists)."""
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
        "created": now(),
    }
    attrs.update({k: v for k, v in root_attrs.items() if k not in ("format", "format_version")})
    attrs["compression"] = to_json(comp)
    try:
        attrs = {k: attr_for_group(v) for k, v in attrs.items()}
    except (TypeError, ValueError) as e:
        raise ValueError(f"{path}: root attrs are not JSON-serialisable: {e}") from None
    return attrs


def resumed_root(root: dict[str, Any]) -> tuple[dict[str, Any], dict]:
    """The root attrs and compression of a resumed run: ``resumed`` stamped, the stop it
    answers moved into ``stops``."""
    root = dict(root)
    try:
        comp = json.loads(root.get("compression", ""))
        comp = compression_spec(comp["compression"], comp.get("compression_opts"), comp.get("shuffle", True))
    except (ValueError, KeyError, TypeError):
        comp = compression_spec("gzip", 4, True)
    root["resumed"] = to_json([*json_list(root.get("resumed")), now()])
    stopped = root.pop("stopped", None)  # the stop this resume answers: kept in "stops"
    if stopped is not None:
        with suppress(TypeError, ValueError):
            stopped = json.loads(stopped)
        root["stops"] = to_json([*json_list(root.get("stops")), stopped])
    return root, comp

"""JSON Schemas generated from the pydantic models (``cps schema``).

Editors validate recipes live through ``# yaml-language-server: $schema=...``;
CI regenerates the files and fails if the committed ones are stale.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from .recipe import Recipe
from .rig import Rig


def recipe_schema() -> dict:
    schema = Recipe.model_json_schema(mode="validation")
    schema.get("properties", {}).pop("source", None)
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "cps recipe"
    return schema


def rig_schema() -> dict:
    schema = Rig.model_json_schema(mode="validation")
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "cps rig"
    return schema


def render(schema: dict) -> str:
    return json.dumps(schema, indent=2, sort_keys=True) + "\n"


SCHEMAS = {"recipe.schema.json": ("cps recipe", recipe_schema),
           "rig.schema.json": ("cps rig", rig_schema)}


def _is_cps_schema(path: Path, title: str) -> bool:
    """Whether ``path`` holds a schema cps wrote (it is regenerated without --force)."""
    try:
        if path.stat().st_size > 4_000_000:
            return False
        return json.loads(path.read_bytes()).get("title") == title
    except (OSError, ValueError, AttributeError, RecursionError):
        return False


def write_schemas(folder: Path, *, force: bool = False) -> list[Path]:
    """Write both schemas into ``folder`` (made if missing).  Refused before anything is
    written: a ``folder`` that is a file, and (without ``force``) a file there that is
    not a cps schema."""
    from .errors import InputError, Location
    from .outputs import check_output, write_atomic

    folder = Path(folder)
    if os.path.lexists(folder) and not folder.is_dir():
        raise InputError("schema output must be a folder (it gets recipe.schema.json and "
                         "rig.schema.json); this is a file", key="-o",
                         location=Location(str(folder)))
    paths = {name: folder / name for name in SCHEMAS}
    for name, path in paths.items():
        if folder.is_dir():
            ours = not os.path.lexists(path) or _is_cps_schema(path, SCHEMAS[name][0])
            check_output(path, force=True if ours else force)
    if not folder.is_dir():
        check_output(folder, folder_must_exist=False)  # a system folder, say
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"cannot make the schema folder: {exc.strerror}", key="-o",
                             location=Location(str(folder))) from None
    for name, path in paths.items():
        write_atomic(path, render(SCHEMAS[name][1]()))
    return list(paths.values())

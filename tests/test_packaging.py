"""What a non-editable install ships: every package folder and every data file.

CI and users install cps non-editable; a package folder missing from
``[tool.setuptools] packages`` (or a data file missing from ``package-data``)
works in a developer's editable install and is absent from theirs.
"""

from __future__ import annotations

import fnmatch
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _setuptools() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def _package_dirs() -> dict[str, Path]:
    """Each shipped package and the folder it is installed from (package-dir, nested)."""
    conf = _setuptools()
    mapping = conf.get("package-dir", {})
    out = {}
    for pkg in conf["packages"]:
        parts = pkg.split(".")
        for k in range(len(parts), 0, -1):  # the longest mapped prefix decides
            prefix = ".".join(parts[:k])
            if prefix in mapping:
                out[pkg] = ROOT / mapping[prefix] / Path(*parts[k:])
                break
        else:
            out[pkg] = ROOT / Path(*parts)
    return out


def test_every_package_folder_is_shipped():
    shipped = {d.resolve() for d in _package_dirs().values()}
    for top in ("cpsrecipe", "runtime"):
        for init in (ROOT / top).rglob("__init__.py"):
            assert init.parent.resolve() in shipped, (
                f"{init.parent.relative_to(ROOT)} is a package but not in pyproject's "
                "[tool.setuptools] packages: a non-editable install would lack it")


def test_every_data_file_in_a_package_is_shipped():
    data = _setuptools().get("package-data", {})
    folders = {d.resolve(): pkg for pkg, d in _package_dirs().items()}
    for folder, pkg in folders.items():
        for f in folder.rglob("*"):
            if not f.is_file() or f.suffix in (".py", ".pyc") or "__pycache__" in f.parts:
                continue
            owner = next(p for p in f.resolve().parents if p in folders)  # deepest package
            if owner != folder:
                continue  # checked under its own package
            rel = f.resolve().relative_to(folder).as_posix()
            patterns = data.get(pkg, [])
            assert any(fnmatch.fnmatch(rel, p) for p in patterns), (
                f"{f.relative_to(ROOT)} is not matched by package-data[{pkg!r}] = {patterns}: "
                "a non-editable install would lack it")

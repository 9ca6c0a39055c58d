"""The package's import graph and what importing it does: every module under cpsrecipe/
imports on its own, no import circle (counting the imports inside functions too), and
importing the package changes nothing in the process -- the settings a run needs are
made by ``runtime.process.configure``."""

from __future__ import annotations

import ast
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

#: (package, its folder): the installed layout maps cpsrecipe.runtime to runtime/
ROOTS = {name: Path(importlib.util.find_spec(name).submodule_search_locations[0])
         for name in ("cpsrecipe", "cpsrecipe.runtime")}


def modules() -> dict[str, Path]:
    """Every module of the package by dotted name (a package by its ``__init__.py``)."""
    found: dict[str, Path] = {}
    for pkg, root in ROOTS.items():
        for path in sorted(root.rglob("*.py")):
            rel = path.relative_to(root).with_suffix("").parts
            if any(p.startswith(".") or p in ("__pycache__", "templates") for p in rel):
                continue
            if pkg == "cpsrecipe" and rel[0] == "runtime":   # an installed copy's own
                continue
            parts = rel[:-1] if rel[-1] == "__init__" else rel
            found[".".join((pkg, *parts))] = path
    return found


def _type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or \
        (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def imports_of(name: str, path: Path, known: set[str]) -> set[str]:
    """The package modules ``name`` imports anywhere in its file (inside functions too;
    not under ``if TYPE_CHECKING:``): for ``from X import y``, X.y if that is a module,
    else X; never its own parent packages (initialised before it)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _type_checking(child):
                for other in child.orelse:
                    visit(other)
                continue
            if isinstance(child, ast.Import):
                for alias in child.names:
                    out.add(alias.name)
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.split(".")
                    base = base[:len(base) - (child.level - 1)]
                    mod = ".".join(base + ([child.module] if child.module else []))
                else:
                    mod = child.module or ""
                subs = {f"{mod}.{alias.name}" for alias in child.names} & known
                out.update(subs)
                if len(subs) < len(child.names):   # a name defined in ``mod`` itself
                    out.add(mod)
            visit(child)

    visit(ast.parse(path.read_text(), str(path)))
    # a module's own packages are initialised before it, whatever it imports from them
    ancestors = {name.rsplit(".", i)[0] for i in range(1, name.count(".") + 1)}
    return {m for m in out if m in known and m != name and m not in ancestors}


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every strongly connected set of more than one module (Tarjan), as a sorted list."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                found.append(sorted(group))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10 * len(graph)))
    for v in sorted(graph):
        if v not in index:
            connect(v)
    return found


def graph() -> dict[str, set[str]]:
    mods = modules()
    return {name: imports_of(name, path, set(mods)) for name, path in mods.items()}


def test_the_cycle_finder_finds_a_circle_and_only_a_circle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set(), "c": {"a", "b"}}) == []


def test_the_graph_sees_relative_lazy_and_type_only_imports(tmp_path):
    pkg = tmp_path / "p"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from typing import TYPE_CHECKING\nfrom . import b\n"
                              "if TYPE_CHECKING:\n    from .c import X\n"
                              "def f():\n    from .sub.d import y\n")
    known = {"p", "p.a", "p.b", "p.c", "p.sub", "p.sub.d"}
    assert imports_of("p.a", pkg / "a.py", known) == {"p.b", "p.sub.d"}
    (pkg / "e.py").write_text("from .sub import d, VALUE\n")
    assert imports_of("p.e", pkg / "e.py", known) == {"p.sub", "p.sub.d"}


#: packages with a circle known and owned elsewhere, each to be removed with its fix (a
#: circle anywhere else, or out of such a package, fails)
KNOWN_CIRCLES: dict[str, str] = {}  # (the store's reader <-> runstate: gone, summarize is in listing)


def _known(circle: list[str]) -> bool:
    return any(all(m.startswith(pkg) for m in circle) for pkg in KNOWN_CIRCLES)


def test_no_import_circles():
    g = graph()
    assert "cpsrecipe.runtime.sim.backend" in g and "cpsrecipe.cli" in g
    assert "cpsrecipe.runtime.segment" in g["cpsrecipe.runtime.sim.backend"]
    # the circles this issue named: the backends over Segment, the runner and parallel
    assert "cpsrecipe.runtime.backend" not in g["cpsrecipe.runtime.sim.backend"]
    assert "cpsrecipe.runtime.runner" not in g["cpsrecipe.runtime.parallel"]
    assert [c for c in cycles(g) if not _known(c)] == []


def test_every_module_imports_on_its_own_in_a_fresh_process():
    """Every module, in sorted order, imported in one fresh interpreter that has imported
    nothing of cps (one interpreter per module would cost ~1 s apiece); the static graph
    of test_no_import_circles is what finds a circle whatever the order."""
    names = sorted(modules())
    code = ("import importlib, json, sys\n"
            "bad = {}\n"
            "for name in json.loads(sys.argv[1]):\n"
            "    try:\n"
            "        importlib.import_module(name)\n"
            "    except Exception as exc:\n"
            "        bad[name] = f'{type(exc).__name__}: {exc}'\n"
            "print(json.dumps(bad))\n")
    out = subprocess.run([sys.executable, "-P", "-c", code, json.dumps(names)], capture_output=True,
                         text=True, timeout=600, env=_env())
    assert out.returncode == 0, out.stderr[-2000:]
    assert json.loads(out.stdout.splitlines()[-1]) == {}


def _env() -> dict[str, str]:
    """The environment without what ``configure`` sets (the test process's conftest)."""
    return {k: v for k, v in os.environ.items()
            if k not in ("NUMBA_CACHE_DIR", "OPENBLAS_NUM_THREADS")}


@pytest.mark.parametrize("module", ["cpsrecipe", "cpsrecipe.runtime", "cpsrecipe.runtime.backend"])
def test_importing_leaves_the_environment_as_it_was(module):
    code = (f"import os, sys; before = dict(os.environ); import {module}; "
            f"changed = sorted(k for k in set(before) | set(os.environ) "
            f"if before.get(k) != os.environ.get(k)); "
            f"print(changed, 'numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-P", "-c", code], capture_output=True, text=True,
                         check=True, env=_env()).stdout.split("\n")[0]
    assert out == "[] False"


def test_configure_sets_blas_threads_and_the_numba_cache_and_a_users_own_win(tmp_path):
    """``configure``: one BLAS thread and numba's cache in the folder hashed from the
    runtime's sources, through the environment before numba loads and through numba's
    config after; a user's own settings win."""
    show = ("from cpsrecipe.runtime import process; process.configure(); import os, numba; "
            "print(os.environ['OPENBLAS_NUM_THREADS'], numba.config.CACHE_DIR, "
            "process.numba_cache_dir())")
    for code in (show, "import numba; " + show):
        out = subprocess.run([sys.executable, "-P", "-c", code], env=_env(), capture_output=True,
                             text=True, check=True, cwd=tmp_path).stdout.split()
        assert out[0] == "1" and out[1] == out[2] and "/cps/numba/" in out[1], out
    mine = subprocess.run([sys.executable, "-P", "-c", show], capture_output=True, text=True,
                          env={**_env(), "NUMBA_CACHE_DIR": "/tmp/mine",
                               "OPENBLAS_NUM_THREADS": "2"},
                          check=True, cwd=tmp_path).stdout.split()
    assert mine[:2] == ["2", "/tmp/mine"]


def test_the_cache_folder_changes_with_any_runtime_source(tmp_path):
    """numba_cache_dir hashes every runtime source: a copy of the runtime with one byte
    added to one file caches elsewhere."""
    from cpsrecipe.runtime import process

    here = process.numba_cache_dir()
    assert here == process.numba_cache_dir()           # a fact of the sources, not the call
    kernel = process.RUNTIME / "kernel.py"
    saved = process.RUNTIME
    copy = tmp_path / "runtime"
    import shutil

    shutil.copytree(saved, copy, ignore=shutil.ignore_patterns("__pycache__"))
    try:
        process.RUNTIME = copy
        same = process.numba_cache_dir()
        (copy / kernel.name).write_bytes(kernel.read_bytes() + b"\n")
        edited = process.numba_cache_dir()
    finally:
        process.RUNTIME = saved
    assert same == here and edited != here

"""Execution: the supervisor, the shared controller kernel, backends and the store.

Installed as ``cpsrecipe.runtime`` (the repository's ``runtime/`` folder).

numba caches compiled kernels on disk, but invalidates a cache entry only when
the *decorated function's own file* changes -- not when a function it calls in
another module does (``loop.run_steps`` inlines ``kernel.controller_step``).
So the cache lives in a folder named after a hash of every runtime source:
any edit or upgrade compiles afresh instead of running stale machine code.
A user's own ``NUMBA_CACHE_DIR`` wins.
"""

import hashlib as _hashlib
import os as _os
from pathlib import Path as _Path


def _cache_dir() -> str:
    here = _Path(__file__).resolve().parent
    digest = _hashlib.sha256()
    for path in sorted(here.rglob("*.py")):
        digest.update(path.relative_to(here).as_posix().encode())
        digest.update(path.read_bytes())
    # compiled into the sim's loop from the compiler's side: the counter's quantisation
    import sys as _sys

    quantisation = _Path(_sys.modules["cpsrecipe"].__file__).resolve().parent / "resolution.py"
    digest.update(quantisation.read_bytes() if quantisation.is_file() else b"")
    base = _Path(_os.environ.get("XDG_CACHE_HOME") or _Path.home() / ".cache")
    return str(base / "cps" / "numba" / digest.hexdigest()[:16])


if not _os.environ.get("NUMBA_CACHE_DIR"):
    import sys as _sys

    if "numba" in _sys.modules:  # imported already: its config is read
        _sys.modules["numba"].config.CACHE_DIR = _cache_dir()
    else:  # numba reads it when imported (0.24 s: not here, many commands never need it);
        _os.environ["NUMBA_CACHE_DIR"] = _cache_dir()  # the workers inherit it

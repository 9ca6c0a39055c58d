"""runtime.process: the process settings of a long run."""

from __future__ import annotations

import gc
import weakref

from cpsrecipe.runtime.process import settle_for_run


class Node:
    """A container that can sit in a reference cycle and be watched by a weakref."""


def cycle() -> "weakref.ref":
    a, b = Node(), Node()
    a.other, b.other = b, a
    return weakref.ref(a)


def test_settle_for_run_moves_start_up_objects_out_of_the_collectors_way():
    before = gc.get_freeze_count()
    junk = [[i] for i in range(1000)]  # tracked containers that exist at the call
    old = cycle()                      # garbage already: settle's collect frees it first
    try:
        settle_for_run()
        assert old() is None
        assert gc.get_freeze_count() >= before + len(junk)
        # the collector still runs, for what the run makes afterwards: a new cycle is freed
        assert gc.isenabled()
        new = cycle()
        assert new() is not None
        gc.collect()
        assert new() is None
    finally:
        gc.unfreeze()


def test_numba_caches_in_the_folder_named_after_the_runtime_sources(tmp_path):
    """cpsrecipe.runtime points numba's cache at a folder hashed from its sources, whether
    numba is imported after it (via the environment: the runtime does not import numba)
    or before (via numba's config); a user's own NUMBA_CACHE_DIR wins."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    show = "import numba; print(numba.config.CACHE_DIR); import cpsrecipe.runtime as r; print(r._cache_dir())"
    after = "import sys, cpsrecipe.runtime as r; assert 'numba' not in sys.modules; " + show
    before = "import numba, cpsrecipe.runtime; " + show
    for code in (after, before):
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                             check=True, cwd=tmp_path).stdout.split()
        assert out[0] == out[1] and "/cps/numba/" in out[0], out
    mine = subprocess.run([sys.executable, "-c", after.replace("print(r._cache_dir())", "")],
                          env={**env, "NUMBA_CACHE_DIR": "/tmp/mine"}, capture_output=True,
                          text=True, check=True, cwd=tmp_path).stdout.split()
    assert mine == ["/tmp/mine"]

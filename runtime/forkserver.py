"""The fork server that ``--workers`` forks its local worker processes from.

A fork server is a clean process (no open files, no threads) that imports the
simulator once (:data:`PRELOAD`, about 1 s); each worker is a fork of it and
starts with everything imported.  ``cps run --workers N`` starts it before it
imports anything else (``cpsrecipe.entry``), so that its import runs while the
caller imports its own modules and compiles the recipe.  Only the standard
library here: this module is imported first.
"""

from __future__ import annotations

import multiprocessing
import os

#: what the fork server imports before it forks a worker
PRELOAD = ["cpsrecipe.runtime.sim.warm"]


def context() -> multiprocessing.context.BaseContext:
    """The multiprocessing context of the local workers."""
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(PRELOAD)
    return ctx


def start() -> None:
    """Start the fork server now, without waiting for its imports (idempotent).

    It starts with ``PYTHONSAFEPATH`` set: Python 3.11's fork server ignores the
    caller's ``sys.path`` and imports :data:`PRELOAD` with its current folder first,
    which in a checkout of cps holds the source tree rather than the installed
    package (``cpsrecipe/`` without ``runtime/``)."""
    from multiprocessing import forkserver

    context()
    saved = os.environ.get("PYTHONSAFEPATH")
    os.environ["PYTHONSAFEPATH"] = "1"
    try:
        forkserver.ensure_running()
    finally:
        if saved is None:
            del os.environ["PYTHONSAFEPATH"]
        else:
            os.environ["PYTHONSAFEPATH"] = saved

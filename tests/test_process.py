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

"""runtime.process: the process settings of a long run."""

from __future__ import annotations

import gc

from cpsrecipe.runtime.process import settle_for_run


def test_settle_for_run_moves_start_up_objects_out_of_the_collectors_way():
    before = gc.get_freeze_count()
    junk = [[i] for i in range(1000)]  # tracked containers that exist at the call
    try:
        settle_for_run()
        assert gc.get_freeze_count() >= before + len(junk)
        assert gc.collect() >= 0 and gc.isenabled()  # collection still runs, for new objects
    finally:
        gc.unfreeze()

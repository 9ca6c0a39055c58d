"""The emulated rig's clock: computing the plant is the emulator's cost, never the rig's.

On a clock that moves only as the emulator works (each plant step costs 50 us of it), the
acquisition of a segment starts once the plant's idle time is computed: its first window
is not already in when the loop first reads, however long the rig sat idle.  (Charged to
the loop, that catch-up made the first read of MOVE_TO_START late by its duration, and the
loop burst through the move's first commands: a jump of X that saturated My.)"""

from __future__ import annotations

import numpy as np
import pytest

from cpsrecipe.loading import compile_file
from cpsrecipe.runtime.daq import emulated as E
from cpsrecipe.runtime.daq.backend import DaqBackend
from helpers.emulated_runs import ROOT, make_project

STEP_COST = 50e-6            # s of the fake clock per plant step computed


class FakeClock:
    def __init__(self, now: float):
        self.now = now

    def __call__(self) -> float:
        return self.now


@pytest.fixture()
def backend(tmp_path):
    make_project(tmp_path)
    (tmp_path / "loco.yaml").write_text((ROOT / "recipes" / "locomotion.yaml").read_text())
    loaded, _ = compile_file(tmp_path / "loco.yaml")
    be = DaqBackend(loaded.rig, tmp_path / "rigs", device="emulated", realtime=False)
    yield be
    be.close()


@pytest.mark.parametrize("idle", [0.004, 0.3, 2.0, 30.0])
def test_acquisition_starts_after_the_idle_plant_is_computed(backend, monkeypatch, idle):
    emu, ft = backend.emu, backend.io.ft
    clock = FakeClock(emu.t_origin + (emu.j + 0.5) * emu.dt)
    real_step = E.plant_step
    computed = []

    def costly_step(*args):
        real_step(*args)
        computed.append(1)
        clock.now += STEP_COST

    monkeypatch.setattr(E.time, "perf_counter", clock)
    monkeypatch.setattr(E, "plant_step", costly_step)
    emu.advance()
    j_idle = emu.j
    clock.now += idle                               # nobody calls the rig
    ft.start()
    due = int((clock.now - emu.t_origin) / emu.dt)  # the step due once start() returns
    assert emu.acq_step0 == emu.j == due            # nothing acquired yet: no backlog
    # the idle plant was computed (at most MAX_CATCHUP_S of it: at rest, it skips ahead)
    skipped = max(0, round(idle / emu.dt) - round(E.MAX_CATCHUP_S / emu.dt))
    assert len(computed) >= round(idle / emu.dt) - skipped - 1
    assert emu.j - j_idle >= round(idle / emu.dt)
    assert emu.step_time(emu.acq_step0) > clock.now  # its first window ends a step later
    ft.stop()


def test_an_idle_plant_at_rest_skips_ahead(backend, monkeypatch):
    """After more than MAX_CATCHUP_S without a call the plant computes only the last
    MAX_CATCHUP_S (the servos settle within their lag; the drives hold their command)."""
    emu = backend.emu
    clock = FakeClock(emu.t_origin + (emu.j + 0.5) * emu.dt)
    monkeypatch.setattr(E.time, "perf_counter", clock)
    emu.advance()
    x = emu.ps[:, E.X_POS].copy()
    clock.now += 10.0
    n = []
    real_step = E.plant_step
    monkeypatch.setattr(E, "plant_step", lambda *a: (real_step(*a), n.append(1)))
    emu.advance()
    assert len(n) == int(E.MAX_CATCHUP_S / emu.dt)
    np.testing.assert_allclose(emu.ps[:, E.X_POS], x, atol=1e-9)   # at rest, where it was

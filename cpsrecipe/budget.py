"""The memory budget: what the rig's limits accept runs within it.

``cps check``, ``compile``, ``check --preflight`` and ``run`` stay within
``MEMORY_BUDGET`` (500 MB peak) for any recipe the compiler accepts.  Most of
that is the process itself (Python, numpy, numba, pint, pydantic: about 250 MB
once a run's simulator is loaded); the rest is what one trial holds while it
runs: its step plan (the kernel's per-step arrays) and its recorded samples,
which the results file takes whole.  So one trial may hold at most
``TRIAL_BUDGET`` bytes of them, and the compiler refuses a longer trial (exit 2)
with the longest duration that fits -- about 8 minutes at 1 kHz, three times
the longest trial of the shipped recipes (144 s).  Streaming a trial's samples to
the file while it runs would lift this bound; until then it is a limit, as
``limits.max_trial_duration`` is.

The first run after an install also holds numba's compiler while it compiles the
simulator (about 70 MB more, once; cached afterwards): the budget is for a run
with that cache in place.

Frequencies are bounded by the control rate (below its Nyquist frequency, at
least two steps a cycle), so a trial of at most that many steps also has a
bounded number of cycles (each a few lobes in the envelope checks, and a mode
switch per cycle for a phase switch).
"""

from __future__ import annotations

import math

MEMORY_BUDGET = 500_000_000     # bytes: the peak RSS of any cps command on accepted input
TRIAL_BUDGET = 200_000_000      # bytes: one trial's step plan and recorded samples

AXES = 4
LOAD_CHANNELS = 6
FLOAT64, FLOAT32, INT8 = 8, 4, 1
# the kernel's step plan: trajectory (x, v, a) and blend weight (w, w', w'') per axis, mode
PLAN_BYTES = AXES * 3 * FLOAT64 * 2 + AXES * INT8
# recorded, as the rig logs (``--log full``): time, load, five per-axis float32 series
# (command, measured, velocity, acceleration, pulse frequency), mode
RECORD_BYTES = FLOAT64 + LOAD_CHANNELS * FLOAT32 + 5 * AXES * FLOAT32 + AXES * INT8
RAW_BYTES = LOAD_CHANNELS * FLOAT32   # raw volts, per sensor sample (several a step)


def bytes_per_step(control_rate: float, sensor_rate: float) -> int:
    """What one control step of a running trial holds (plan + record, full logging)."""
    per_step_raw = max(int(round(sensor_rate / control_rate)), 1)
    return PLAN_BYTES + RECORD_BYTES + per_step_raw * RAW_BYTES


def max_steps(control_rate: float, sensor_rate: float) -> int:
    """The most control steps one trial may have within ``TRIAL_BUDGET``."""
    return TRIAL_BUDGET // bytes_per_step(control_rate, sensor_rate)


def max_seconds(control_rate: float, sensor_rate: float) -> float:
    """The longest trial (settles included) within ``TRIAL_BUDGET``, in whole seconds."""
    return math.floor((max_steps(control_rate, sensor_rate) - 1) / control_rate)

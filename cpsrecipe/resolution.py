"""Command resolution: the position step of one counter tick (issue 13).

A ClearPath drive in pulse-frequency mode reads its target position from the
frequency of a DAQ counter output, linearly over the drive's command range
(section 2.4): x = p0 + (f - f0) (p1 - p0) / (f1 - f0).  An X Series counter
(PCIe-6363) makes its pulse train from a 100 MHz timebase: the high and the low
time are whole ticks, at least 2 each, so at 50 % duty the period is an even
number N of ticks and f = tb / N.  Adjacent levels tb / N and tb / (N + 2)
differ by

    df = 2 tb / (N (N + 2)) = 2 f^2 / (tb + 2 f)  ~  2 f^2 / tb,

so the command moves in position steps dx = (dx/df) df, growing as f^2 toward
the top of the frequency range.  Range and resolution trade against each other:
the frequency band is the drive's (the paper's empirically smooth bands), the
position range over it is a drive setting -- hence the rig file's named
command ranges (``command: {ranges: ..., default: ...}``) that a recipe selects.

:func:`counter_hz` is *the* quantisation: the simulator's compiled loop, the
emulated rig and the NI backend all call it (the sim through ``numba.njit``).
"""

from __future__ import annotations

import math

COUNTER_TIMEBASE = 100e6     # X Series counters: 100 MHz timebase
DUTY_CYCLE = 0.5
MIN_TICKS = 2                # shortest high or low time of a counter output


def counter_hz(hz: float, timebase: float = COUNTER_TIMEBASE, duty: float = DUTY_CYCLE) -> float:
    """The frequency a counter really makes for a requested ``hz`` (> 0): high and low
    times rounded to whole timebase ticks (at least 2 each), f = timebase / (high + low).
    Plain arithmetic, so numba compiles the same function for the simulator's loop."""
    period = timebase / hz
    high = max(math.floor(period * duty + 0.5), MIN_TICKS)
    low = max(math.floor(period * (1.0 - duty) + 0.5), MIN_TICKS)
    return timebase / (high + low)


def frequency_step(hz, timebase: float = COUNTER_TIMEBASE):
    """Spacing [Hz] of the counter's levels at ``hz`` (50 % duty, 2-tick period steps):
    tb / N - tb / (N + 2) = 2 f^2 / (tb + 2 f); numpy arrays too."""
    return 2.0 * hz * hz / (timebase + 2.0 * hz)


def position_step(cmap, x, timebase: float = COUNTER_TIMEBASE):
    """Command resolution at position ``x`` of a linear map ``cmap`` = (p0, p1, f0, f1):
    the position step of one counter level there, (dx/df) * df(f(x))."""
    p0, p1, f0, f1 = cmap
    f = f0 + (x - p0) * (f1 - f0) / (p1 - p0)
    return abs(p1 - p0) / (f1 - f0) * frequency_step(f, timebase)


def worst_step(cmap, low: float, high: float, timebase: float = COUNTER_TIMEBASE) -> float:
    """The coarsest command step over the commanded positions [low, high]: at the higher
    end, where the frequency (and with it the step) is highest."""
    return float(position_step(cmap, max(low, high), timebase))


def levels_between(cmap, low: float, high: float, timebase: float = COUNTER_TIMEBASE) -> int:
    """How many distinct counter levels the positions [low, high] are commanded with
    (the even periods N between tb / f(high) and tb / f(low), counted in closed form)."""
    p0, p1, f0, f1 = cmap
    f_lo = f0 + (low - p0) * (f1 - f0) / (p1 - p0)
    f_hi = f0 + (high - p0) * (f1 - f0) / (p1 - p0)
    half_lo = timebase / f_hi / 2.0      # periods N = 2 m, m = round(tb / f / 2)
    half_hi = timebase / f_lo / 2.0
    return int(math.floor(half_hi + 0.5) - math.floor(half_lo + 0.5)) + 1

"""The rig's I/O in signal units, and the pure logic above it.

Five small protocols are all the daq backend needs from hardware; the NI-DAQmx
implementation (:mod:`.nidaq`) and the emulated rig (:mod:`.emulated`) provide
them, bundled in a :class:`RigIO`.  Units are the signals' own: volts, pulse
frequency in Hz, encoder counts, a digital level, a host timestamp.

Everything physical (position <-> Hz, counts -> rad, which frequencies a counter
can make, when the Z brake must hold) is plain logic here, shared by every
implementation and by the simulator's command map (``kernel.linear_map``,
``cpsrecipe.rig.CommandMap``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Optional, Protocol

import numpy as np

from ... import resolution

# --- errors any implementation raises --------------------------------------------------------


class HardwareError(Exception):
    """A hardware I/O call failed (the NI implementation wraps ``nidaqmx.errors.DaqError``)."""


class HardwareTimeout(HardwareError):
    """A hardware-paced read did not complete within its timeout."""


class RigFault(HardwareError):
    """The rig refused a command (e.g. Z commanded to move against its engaged brake)."""


class TriggerError(HardwareError):
    """The PIV trigger is missing, or did not answer in time."""


# --- the protocols ---------------------------------------------------------------------------


class FTInput(Protocol):
    """Six F/T channels in volts, hardware-paced (continuous acquisition)."""

    rate: float

    def start(self) -> None: ...

    def read(self, n: int, out: np.ndarray, timeout: float) -> int:
        """Block until ``n`` new samples per channel are in, copy them into ``out``
        ((n, 6) volts, scan order), and return the backlog: samples per channel
        already acquired beyond these (0 when the loop keeps up)."""
        ...

    def stop(self) -> None: ...


class AxisCommandOutput(Protocol):
    """One servo's command: a continuous pulse train whose frequency encodes position."""

    def start(self, hz: float) -> float: ...

    def write(self, hz: float) -> float:
        """Retune the pulse frequency; returns the frequency the output reports it makes
        (NI: the channel's ``co_pulse_freq`` read back from the driver after the write)."""
        ...

    def stop(self) -> None: ...


class EncoderInput(Protocol):
    def read(self) -> float:
        """Encoder position in counts (since the task started)."""
        ...


class DigitalLine(Protocol):
    def write(self, level: bool) -> None: ...


class PivTrigger(Protocol):
    """The Teensy that turns a start command into one TTL pulse for the LaVision PTU."""

    def fire(self) -> float:
        """Send the start command; returns the host time (``time.perf_counter``) it left."""
        ...

    def acknowledged(self) -> Optional[tuple[float, float]]:
        """(host time of the fire, Teensy time of the pulse [s]) once acknowledged, else None."""
        ...

    def close(self) -> None: ...


@dataclass
class RigIO:
    """What a daq device provides: the protocols, plus housekeeping hooks."""

    ft: FTInput
    commands: list[AxisCommandOutput]            # X, Y, Z, theta
    encoders: dict[int, EncoderInput]            # axis index -> encoder
    brake: DigitalLine
    make_trigger: Callable[[Optional[str], float], PivTrigger]   # (port, pulse seconds)
    errors: tuple[type[BaseException], ...] = (HardwareError,)     # what a step may raise
    timeouts: tuple[type[BaseException], ...] = (HardwareTimeout,)
    kick: Callable[[], None] = lambda: None      # hardware watchdog keep-alive
    stop_outputs: Callable[[], None] = lambda: None   # stop every pulse train now
    close: Callable[[], None] = lambda: None
    begin: Callable[[str], None] = lambda kind: None  # a segment starts (emulated: fault injection)
    describe: str = ""
    extra: dict = field(default_factory=dict)


# --- pure logic shared by every implementation ------------------------------------------------

COUNTER_TIMEBASE = resolution.COUNTER_TIMEBASE   # X Series counters: 100 MHz timebase
FREQOUT_TIMEBASES = (20e6, 10e6, 100e3)   # X Series frequency generator: timebase / N, N = 1..16
FREQOUT_DIVISORS = range(1, 17)
DUTY_CYCLE = resolution.DUTY_CYCLE


def frequency_of(cmap_row: np.ndarray, x: float) -> float:
    """Pulse frequency [Hz] commanding position ``x``: the rig's linear map, clamped to its
    range (the same map as ``kernel.linear_map`` and ``CommandMap.frequency_of``)."""
    p0, p1, f0, f1 = cmap_row
    f = f0 + (x - p0) * (f1 - f0) / (p1 - p0)
    return min(max(f, f0), f1)


def position_of(cmap_row: np.ndarray, hz: float) -> float:
    """The position a pulse frequency commands (inverse of :func:`frequency_of`)."""
    p0, p1, f0, f1 = cmap_row
    return p0 + (hz - f0) * (p1 - p0) / (f1 - f0)


def coerce_counter_hz(hz: float, timebase: float = COUNTER_TIMEBASE, duty: float = DUTY_CYCLE) -> float:
    """The frequency a counter really makes (:func:`cpsrecipe.resolution.counter_hz`, the
    one quantisation the simulator uses too), refusing a frequency that is not > 0."""
    if not hz > 0:
        raise ValueError(f"pulse frequency must be > 0, got {hz!r}")
    return resolution.counter_hz(hz, timebase, duty)


def counter_applied(reported: float, asked: float, timebase: float = COUNTER_TIMEBASE) -> bool:
    """Does the frequency the output reports back make the level asked for?  Within half a
    counter level (:func:`cpsrecipe.resolution.frequency_step`) of the coerced ``asked``: a
    driver that reports the coerced value or the value as written both pass, a counter
    still making its previous level (a write changes the level by one or more) fails."""
    return abs(reported - asked) <= 0.5 * resolution.frequency_step(asked, timebase)


def freqout_frequencies() -> list[float]:
    """Every frequency the X Series frequency generator (``freqout``) can make."""
    return sorted({tb / n for tb in FREQOUT_TIMEBASES for n in FREQOUT_DIVISORS})


def command_resolution(cmap_row: np.ndarray, timebase: float = COUNTER_TIMEBASE) -> float:
    """Worst position step between adjacent counter frequencies over the map's range
    (at its highest frequency, where one tick matters most)."""
    p0, p1, f0, f1 = cmap_row
    return float(resolution.position_step(cmap_row, p1, timebase))


# --- an encoder read as hardware-timed digital input (decoded in .quadrature) ----------------

ENCODER_SAMPLE_MARGIN = 5        # DI samples per encoder edge at the axis's max speed, at least


def encoder_sample_rate(counts_per_rev: float, max_speed: float, ai_rate: float) -> float:
    """DI sample rate [Hz] for an X4 encoder read as a port: a whole multiple of the AI rate
    (the two share the 100 MHz timebase and the AI start trigger, so DI sample ``k * i`` is
    AI sample ``i``), at least :data:`ENCODER_SAMPLE_MARGIN` samples per edge at ``max_speed``
    [rad/s]; theta's 20,000 counts/rev at 360 deg/s is 20,000 edges/s -> 100 kHz at 4 kHz AI."""
    edges = counts_per_rev * max_speed / (2.0 * math.pi)
    return max(1, math.ceil(ENCODER_SAMPLE_MARGIN * edges / ai_rate)) * ai_rate


@dataclass
class EncoderScale:
    """Counts -> angle [rad] of an encoder on the axis output (US Digital E3 on theta)."""

    counts_per_rev: float
    offset: float = 0.0          # angle at zero counts (set at homing)

    def angle(self, counts: float) -> float:
        return self.offset + counts * (2.0 * math.pi / self.counts_per_rev)

    def counts(self, angle: float) -> float:
        return (angle - self.offset) * self.counts_per_rev / (2.0 * math.pi)

    def zero_at(self, counts: float, angle: float) -> None:
        """Reference: the encoder reads ``counts`` while the axis is at ``angle``."""
        self.offset = angle - counts * (2.0 * math.pi / self.counts_per_rev)


Z = 2


@dataclass
class BrakeLogic:
    """The Z brake: engaged whenever Z is not meant to move; a Z command that moves while
    the brake is engaged is refused (the servo would fight the brake).

    ``RELEASE_LEVEL``: the DO line energises the brake coil to release it, so a
    de-energised line -- power loss, a DAQ reset, the hardware watchdog --
    leaves the fail-safe brake holding.
    """

    tolerance: float = 1e-6        # m: how far the Z command may drift while braked
    engaged: bool = True
    hold: float = 0.0              # Z command when the brake engaged

    RELEASE_LEVEL = True

    def level(self, engaged: bool) -> bool:
        return (not self.RELEASE_LEVEL) if engaged else self.RELEASE_LEVEL

    def engage(self, z_command: float) -> None:
        self.engaged, self.hold = True, float(z_command)

    def release(self) -> None:
        self.engaged = False

    def violates(self, z_command: float) -> bool:
        return self.engaged and abs(z_command - self.hold) > self.tolerance

    def z_moves(self, mode_z: np.ndarray, traj_z: np.ndarray) -> bool:
        """Does a plan move Z?  Passive Z moves; active Z moves if its target changes;
        locked Z holds where it is."""
        if np.any(mode_z == 2):
            return True
        active = mode_z == 1
        return bool(active.any() and np.ptp(traj_z[active]) > self.tolerance)

"""Preflight: simulate every trial before the lab and check every commanded sample.

The static envelope rules know the active trajectories and the switches between
active and locked; they cannot know a passive axis's response, nor so what a
blend back from it, an unblended passive -> active switch or a locked ->
passive handover commands: that depends on the flow.  ``cps check --preflight``
runs each trial through the same supervisor on the sim backend (sensor noise off,
nothing written) and checks the command of every axis at every control step, in
every mode -- settles, ramps, switches and blends included -- against the rig's
rated speed and acceleration (and the passive limits).

The speed and acceleration checked are the kernel's: the velocity and acceleration
it records with each command, the exact derivatives of the commanded position (a
blend's w' and w'' terms included), and the steps a switch makes that they do not
show -- a velocity step (to locked, or an unblended passive -> active switch) as the
acceleration |dv| / dt within one step, a position step as the speed |dx| / dt of the
step.  Differences of the recorded position elsewhere would measure the counter's
frequency levels (what the drive gets, a staircase of 0.05-5 deg), not the motion the
drive must follow.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from ..rig import AXES
from ..schedule import mode_samples
from ..trials import Trial, TrialList
from . import kernel as K
from .backend import make_backend
from .sensor_range import ChannelPeaks
from .supervisor import Run, State, TrialOutcome, supervise

MODE_NAMES = ("locked", "active", "passive")
QUANTITIES = ("position", "speed", "acceleration")


@dataclass
class AxisPeak:
    """One trial's commanded extremes on one axis, over every sample and mode: the
    position furthest from zero, the peak speed |dx| / dt and acceleration
    |d2x| / dt^2, with the sample each peak is at."""

    trial: str
    label: str
    axis: str
    position: float
    speed: float
    acceleration: float
    speed_step: int
    acceleration_step: int
    passive: bool        # the axis is passive at some step of the trial
    status: str
    exit_reason: str


@dataclass
class PreflightReport:
    peaks: list[AxisPeak] = field(default_factory=list)
    problems: list[tuple[str, str, str]] = field(default_factory=list)   # (trial, label, text)
    violations: list[str] = field(default_factory=list)   # the lines to print, then a count
    trials: int = 0
    simulated_seconds: float = 0.0
    channels: Optional[ChannelPeaks] = None   # the F/T channels' peak use (sensor_range)


def _fmt(value: float, rotary: bool, kind: str) -> str:
    if rotary:
        unit = {"position": "deg", "speed": "deg/s", "acceleration": "deg/s^2"}[kind]
        return f"{np.degrees(value):.4g} {unit}"
    unit = {"position": "m", "speed": "m/s", "acceleration": "m/s^2"}[kind]
    return f"{value:.4g} {unit}"


def preflight(trials: TrialList, *, recipe_path: Optional[Path] = None, rig=None,
              rig_dir: Optional[Path] = None, seed: int = 0) -> PreflightReport:
    """Simulate every trial; collect each axis's commanded peaks and the limits broken.

    A trial that stops the run (a fault, on_limit: abort-run) is reported and the
    simulation goes on with the next one: every trial is assessed."""
    if rig is None:
        from ..loading import load

        loaded = load(recipe_path, trials.overrides)
        rig, rig_dir = loaded.rig.driven(trials.command_ranges), loaded.rig_path.parent
    backend = make_backend("sim", rig, Path(rig_dir), seed=seed, device="sim", noise=False)
    report = PreflightReport(channels=ChannelPeaks.for_rig(rig, Path(rig_dir)))
    queue = list(trials.trials)
    while queue:
        # each trial is assessed as it ends and its samples dropped: memory stays one trial's
        before = report.trials
        run = Run(rig, backend, queue, lambda out: _assess(out, rig, report))
        stopped = supervise(run)
        done = report.trials - before
        if stopped is None:
            break
        if done == run.queue_index < len(queue):
            # stopped before its trial ran (moving to its start): report it, skip it
            report.problems.append((queue[done].id, queue[done].label,
                                    f"the simulation stopped: {stopped.reason}"))
            done += 1
        if stopped.state is State.ESTOP:
            report.problems.append((queue[done - 1].id, "", "preflight interrupted"))
            break
        queue = queue[done:]
    report.violations = _lines(report, trials, f"{recipe_path}: " if recipe_path else "")
    return report


def _assess(out: TrialOutcome, rig, report: PreflightReport) -> None:
    """Add one simulated trial's commanded peaks, and the limits they break, to ``report``."""
    trial, seg = out.trial, out.segment
    report.trials += 1
    report.simulated_seconds += seg.steps / rig.control_rate
    found = []
    if out.status != "complete":
        found.append(_stop_text(out, rig))
    for i, name in enumerate(AXES):
        if seg.steps == 0:
            break
        peak, texts = _axis_check(trial, name, seg.data, i, rig, out)
        report.peaks.append(peak)
        found += texts
    if report.channels is not None:
        found += report.channels.check(out)
    report.problems += [(trial.id, trial.label, text) for text in found]


def _axis_check(trial: Trial, name: str, data: dict, i: int, rig,
                out: TrialOutcome) -> tuple[AxisPeak, list[str]]:
    """The peaks of one axis's command and what they break."""
    axis, plan, dt = rig.axes[name], trial.axes[name], rig.dt
    held = data["command"][:, i]
    if held.min() == held.max() and not data["velocity"][:, i].any() \
            and not data["acceleration"][:, i].any():   # held still throughout (a locked axis)
        return AxisPeak(trial.id, trial.label, name, float(held[0]), 0.0, 0.0, 0, 0,
                        bool((data["mode"][:, i] == K.MODE_PASSIVE).any()), out.status,
                        out.exit_reason), []
    # float32, as recorded: a velocity step |dv| / dt rounds to ~1e-7 of v / dt
    x, modes, vel = held, data["mode"][:, i], data["velocity"][:, i]
    v, a = np.abs(vel), np.abs(data["acceleration"][:, i])
    if x.size > 1:
        np.maximum(a[1:], np.abs(np.diff(vel)) / np.float32(dt), out=a[1:])   # velocity steps
        switch = np.flatnonzero(modes[1:] != modes[:-1]) + 1
        step = np.abs(x[switch].astype(float) - x[switch - 1]) / dt           # position steps
        v[switch] = np.maximum(v[switch], step)
    ks, ka = int(np.argmax(v)), int(np.argmax(a))
    passive = modes == K.MODE_PASSIVE
    peak = AxisPeak(trial.id, trial.label, name, float(x[np.argmax(np.abs(x))]), float(v[ks]),
                    float(a[ka]), ks, ka, bool(passive.any()), out.status, out.exit_reason)
    texts = []
    for kind, values, limit in (("speed", v, axis.max_speed),
                                ("acceleration", a, axis.max_acceleration)):
        over = values > limit * (1 + 1e-9)
        if over.any():
            k = int(np.argmax(over))     # the first excess; the value is the peak
            texts.append(f"{name} {kind} {_fmt(values.max(), axis.rotary, kind)} exceeds "
                         f"{_fmt(limit, axis.rotary, kind)} at t={k * dt:.3f} s "
                         f"({_doing(trial, name, modes, k, rig.control_rate)})")
    if axis.travel is not None and (x.min() <= axis.travel[0] or x.max() >= axis.travel[1]):
        texts.append(f"{name} command reaches the end of its travel "
                     f"[{_fmt(axis.travel[0], axis.rotary, 'position')}, "
                     f"{_fmt(axis.travel[1], axis.rotary, 'position')}] (the kernel clamps it)")
    if plan.passive is not None and passive.any() and out.status == "complete":
        lo, hi = plan.passive.limits
        xp = x[passive]
        if not lo <= xp.min() <= xp.max() <= hi:
            worst = xp[np.argmax(np.maximum(lo - xp, xp - hi))]
            texts.append(f"passive {name} reaches {_fmt(worst, axis.rotary, 'position')}, "
                         f"outside its limits [{_fmt(lo, axis.rotary, 'position')}, "
                         f"{_fmt(hi, axis.rotary, 'position')}]")
    return peak, texts


def _doing(trial: Trial, name: str, modes: np.ndarray, k: int, rate: float) -> str:
    """What the axis was commanded at sample ``k``: a switch, a blend, a mode, in a settle."""
    if k > 0 and modes[k] != modes[k - 1]:
        return f"{MODE_NAMES[modes[k - 1]]} -> {MODE_NAMES[modes[k]]} switch"
    plan, tl = trial.axes[name], trial.timeline
    t = k / rate
    what = MODE_NAMES[modes[k]]
    if modes[k] == K.MODE_ACTIVE and plan.switches:
        ms = mode_samples(plan, np.array([t - tl.settle_before]), tl.duration,
                          tl.duration + tl.settle_after)
        if ms.weight[0] < 1.0:
            what = "passive -> active blend"
    if t < tl.settle_before:
        what += ", settle before"
    elif t > tl.settle_before + tl.duration:
        what += ", settle after"
    return what


def _stop_text(out: TrialOutcome, rig) -> str:
    """Why a simulated trial stopped early; a passive limit in the axis's units."""
    seg = out.segment
    if K.PASSIVE_LIMIT <= seg.status < K.PASSIVE_LIMIT + 4:
        name = AXES[seg.status - K.PASSIVE_LIMIT]
        p, rotary = out.trial.axes[name].passive, rig.axes[name].rotary
        lo, hi = (_fmt(b, rotary, "position") for b in p.limits)
        return (f"passive {name} reached its limits [{lo}, {hi}] at "
                f"t={max(seg.steps - 1, 0) / rig.control_rate:.3f} s (on_limit={p.on_limit})")
    return out.exit_reason


def _lines(report: PreflightReport, trials: TrialList, where: str) -> list[str]:
    """One line per problem, the trials with the same one grouped as the compiler groups
    them ("also trials ..."), then the count of failing trials."""
    from ..compiler import _id_list

    if not report.problems:
        return []
    grouped: dict[tuple[str, str], list[str]] = {}
    for tid, label, text in report.problems:
        ids = grouped.setdefault((text, label), [])
        if tid not in ids:
            ids.append(tid)
    lines = []
    for (text, label), ids in grouped.items():
        also = f" (also trial{'s' if len(ids) > 2 else ''} {_id_list(ids[1:])})" \
            if len(ids) > 1 else ""
        who = f"trial {ids[0]}" + (f" ({label})" if label else "")
        lines.append(f"{where}preflight: {who}: {text}{also}")
    failing = len({tid for tid, _, _ in report.problems})
    lines.append(f"{where}preflight: {failing} of {len(trials.trials)} trials exceed a limit "
                 "or stop in the simulation")
    return lines


def summary_lines(report: PreflightReport, rig) -> list[str]:
    """One line per axis the trials move: its peak commanded position, speed and
    acceleration over every trial and mode, the speed and acceleration also in % of
    the rig's limits."""
    lines, still = [], []
    for name in AXES:
        peaks = [p for p in report.peaks if p.axis == name]
        if not peaks or all(p.speed == 0.0 for p in peaks):
            still += [name] if peaks else []
            continue
        axis = rig.axes[name]
        rotary = axis.rotary
        at = max(peaks, key=lambda p: abs(p.position))
        fast = max(peaks, key=lambda p: p.speed)
        hard = max(peaks, key=lambda p: p.acceleration)
        mode = "passive" if any(p.passive for p in peaks) else "commanded"
        lines.append(
            f"preflight: {mode} {name} peaks at {_fmt(at.position, rotary, 'position')} "
            f"(trial {at.trial}), speed {_fmt(fast.speed, rotary, 'speed')} "
            f"({100 * fast.speed / axis.max_speed:.0f} % of the limit, trial {fast.trial}), "
            f"acceleration {_fmt(hard.acceleration, rotary, 'acceleration')} "
            f"({100 * hard.acceleration / axis.max_acceleration:.0f} %, trial {hard.trial})")
    if still:
        lines.append(f"preflight: {', '.join(still)} held still in every trial")
    if report.channels is not None and report.trials:
        lines += report.channels.summary()
    return lines

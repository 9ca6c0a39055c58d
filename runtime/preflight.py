"""Preflight: simulate every trial before the lab and check the passive axes.

The static envelope rules cannot know how far a passive axis will swing: that
depends on the flow.  ``cps check --preflight`` runs each trial through the
same supervisor on the sim backend (sensor noise off, nothing written) and
reports, per trial and passive axis, the predicted peak position, speed and
acceleration against the passive limits and the axis's rated speed and
acceleration.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from ..rig import AXES
from ..trials import TrialList
from .backend import make_backend
from .supervisor import Run, TrialOutcome, supervise


@dataclass
class PassivePeak:
    trial: str
    label: str
    axis: str
    position: float      # peak |x - centre of the limits| reached, as the extreme value
    speed: float
    acceleration: float
    status: str
    exit_reason: str


@dataclass
class PreflightReport:
    peaks: list[PassivePeak] = field(default_factory=list)
    violations: list[str] = field(default_factory=list)
    simulated_seconds: float = 0.0


def _fmt(value: float, rotary: bool, kind: str) -> str:
    if rotary:
        unit = {"position": "deg", "speed": "deg/s", "acceleration": "deg/s^2"}[kind]
        return f"{np.degrees(value):.4g} {unit}"
    unit = {"position": "m", "speed": "m/s", "acceleration": "m/s^2"}[kind]
    return f"{value:.4g} {unit}"


def preflight(trials: TrialList, *, recipe_path: Optional[Path] = None, rig=None,
              rig_dir: Optional[Path] = None, seed: int = 0) -> PreflightReport:
    """Simulate every trial; collect passive peaks and the limits they would break."""
    if rig is None:
        from ..loading import load

        loaded = load(recipe_path, trials.overrides)
        rig, rig_dir = loaded.rig.driven(trials.command_ranges), loaded.rig_path.parent
    backend = make_backend("sim", rig, Path(rig_dir), seed=seed, device="sim", noise=False)
    report = PreflightReport()
    where = f"{recipe_path}: " if recipe_path else ""
    # each trial is assessed as it ends and its samples dropped: memory stays one trial's
    supervise(Run(rig, backend, list(trials.trials), lambda out: _assess(out, rig, where, report)))
    return report


def _assess(out: TrialOutcome, rig, where: str, report: PreflightReport) -> None:
    """Add one simulated trial's passive peaks, and the limits they break, to ``report``."""
    trial, seg = out.trial, out.segment
    report.simulated_seconds += seg.steps / rig.control_rate
    who = f"trial {trial.id}" + (f" ({trial.label})" if trial.label else "")
    if out.status != "complete":
        report.violations.append(f"{where}preflight: {who}: {out.exit_reason}")
    for i, name in enumerate(AXES):
        plan = trial.axes[name]
        if plan.passive is None or seg.steps == 0:
            continue
        passive = seg.data["mode"][:, i] == 2
        if not passive.any():
            continue
        x = seg.data["command"][passive, i]
        v = seg.data["velocity"][passive, i]
        a = seg.data["acceleration"][passive, i]
        axis = rig.axes[name]
        lo, hi = plan.passive.limits
        peak = PassivePeak(trial.id, trial.label, name, float(x[np.argmax(np.abs(x))]),
                           float(np.abs(v).max()), float(np.abs(a).max()), out.status,
                           out.exit_reason)
        report.peaks.append(peak)
        for kind, value, limit in (("speed", peak.speed, axis.max_speed),
                                   ("acceleration", peak.acceleration, axis.max_acceleration)):
            if value > limit:
                report.violations.append(
                    f"{where}preflight: {who}: passive {name} {kind} "
                    f"{_fmt(value, axis.rotary, kind)} exceeds {_fmt(limit, axis.rotary, kind)}")
        if out.status == "complete" and not lo <= x.min() <= x.max() <= hi:
            report.violations.append(
                f"{where}preflight: {who}: passive {name} reaches "
                f"{_fmt(peak.position, axis.rotary, 'position')}, outside its limits "
                f"[{_fmt(lo, axis.rotary, 'position')}, {_fmt(hi, axis.rotary, 'position')}]")


def summary_lines(report: PreflightReport, rig) -> list[str]:
    """One line per passive axis: the worst peak position and speed over all trials."""
    lines = []
    for name in [a for a in AXES if any(p.axis == a for p in report.peaks)]:
        peaks = [p for p in report.peaks if p.axis == name]
        worst = max(peaks, key=lambda p: abs(p.position))
        rotary = rig.axes[name].rotary
        lines.append(f"preflight: passive {name} peaks at {_fmt(worst.position, rotary, 'position')} "
                     f"(trial {worst.trial}), speed {_fmt(max(p.speed for p in peaks), rotary, 'speed')}, "
                     f"acceleration {_fmt(max(p.acceleration for p in peaks), rotary, 'acceleration')}")
    return lines

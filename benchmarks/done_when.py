"""Issue 13's done-when figures for every shipped recipe, as one markdown table.

    /work/venv/bin/python benchmarks/done_when.py [recipe ...] [-o table.md]

Per recipe (recipes/*.yaml): the realised effective mass error of each passive axis
(m fitted from a sim run's results file, tests/test_effective_mass.py's fit and trials),
the gain margin of each passive loop (what ``cps compile`` prints), the peak commanded
speed and acceleration in % of the rig's limits over every sample of every trial and
the peak use of the six F/T channels (``cps check --preflight``'s simulation), and
theta's command resolution over the commanded range.  A recipe whose trials saturate a
channel is flown again with the DAQ's range widened 4x (the ratings unchanged), so that
its peak use can be read.  Not a test, and no timings: it takes minutes (the preflight
simulates every trial).
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def preflight_report(src):
    """The preflight of ``src``, again with the DAQ's range widened where it saturates."""
    from cpsrecipe.runtime.preflight import preflight

    rig = src.rig.driven(src.trials.command_ranges)
    report = preflight(src.trials, rig=rig, rig_dir=src.rig_dir)
    if any("saturates" in text for _, _, text in report.problems):
        wide = rig.model_copy(update={"ft_sensor": rig.ft_sensor.model_copy(
            update={"range": 4 * rig.ft_sensor.range})})
        report = preflight(src.trials, rig=wide, rig_dir=src.rig_dir)
        report.widened = True
    return report


def fitted_errors(name: str) -> str:
    """The fitted effective mass error of the recipe's passive axis, per fitted trial."""
    import test_effective_mass as fit

    if name not in fit.SHIPPED:
        return "no passive axis"
    axis, select, cutoff, window, overrides = fit.SHIPPED[name]
    with tempfile.TemporaryDirectory() as tmp:
        got = fit.run(ROOT / "recipes" / f"{name}.yaml", Path(tmp) / "fit.h5", select=select,
                      overrides=overrides)
    errors = []
    for _, (trial, stored) in sorted(got.items()):
        m = trial.axes[axis].passive.mass
        err = fit.fitted_mass(trial, stored, axis, cutoff, window) / m - 1
        errors.append(f"{100 * err:+.2f} %" + (f" ({trial.label})" if len(got) > 1 else ""))
    return f"{axis}: " + " / ".join(errors)


def row(path: Path) -> list[str]:
    from cpsrecipe.command_ranges import range_report
    from cpsrecipe.rig import AXES
    from cpsrecipe.runtime.source import run_source

    src = run_source(path)
    trials, rig = src.trials, src.rig.driven(src.trials.command_ranges)
    usage = trials.usage()
    threshold = rig.limits.passive_min_gain_margin
    margins = ", ".join(f"{a} {threshold / u['stability']:.2f}" for a, u in usage.items()
                        if u.get("stability")) or "-"
    report = preflight_report(src)
    motion = []
    for name in AXES:
        peaks = [p for p in report.peaks if p.axis == name]
        if peaks and max(p.speed for p in peaks) > 0:
            ax = rig.axes[name]
            motion.append(f"{name} {100 * max(p.speed for p in peaks) / ax.max_speed:.1f} / "
                          f"{100 * max(p.acceleration for p in peaks) / ax.max_acceleration:.1f}")
    ch = report.channels
    channels = " ".join(f"{100 * u:.0f}" for u in ch.use) + (" (DAQ range x4)"
                                                              if getattr(report, "widened", False)
                                                              else "")
    theta = next(t for t in range_report(rig, trials.command_ranges, usage)
                 if t.startswith("theta"))
    worst = re.search(r"worst ([0-9.e+-]+) deg", theta)
    chosen = re.match(r"theta: (\w+) \(", theta)
    chosen = chosen.group(1) if chosen else "the rig's one map"
    resolution = f"{worst.group(1)}° ({chosen})" if worst else theta
    return [path.stem, fitted_errors(path.stem), margins, ", ".join(motion) or "nothing moves",
            channels, resolution]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recipes", nargs="*", type=Path)
    parser.add_argument("-o", "--output", type=Path)
    args = parser.parse_args(argv)
    paths = args.recipes or sorted((ROOT / "recipes").glob("*.yaml"))
    head = ["recipe", "fitted m_eff error", "gain margin",
            "peak commanded speed / accel (% of limits)",
            "peak F/T use Fx Fy Fz Mx My Mz (%)", "theta resolution (range)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for path in paths:
        cells = row(path)
        lines.append("| " + " | ".join(cells) + " |")
        print(lines[-1], flush=True)
    text = "\n".join(lines) + "\n"
    if args.output:
        args.output.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Wall-clock figures of the emulated daq path that the tests no longer assert (they
assert the order of events and the control step in which things happen; how many
milliseconds those took is the machine's).  Run by ``benchmarks/run.py``; alone:

    .venv/bin/python -P benchmarks/daq_timing.py [--reps 5]

prints one JSON object: per way of stopping a run (``cps estop``, Ctrl-C, the latched
ESTOP file) the time from the request to the outputs held, to the loop seeing it and to
the brake (p50/max over the runs, ms), and the time ``fire()`` of the PIV trigger takes
(it must not wait for the Teensy's answer, us).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))   # the shared helpers

from helpers.emulated_runs import STOPS, make_project, stop_latency  # noqa: E402
from helpers.teensy_emulator import TeensyEmulator  # noqa: E402


def spread(values, scale: float, runs: bool = True) -> dict:
    a = np.asarray(values, dtype=float) * scale
    out = {"p50": float(np.median(a)), "max": float(a.max())}
    if runs:
        out["runs"] = [round(float(x), 3) for x in a]
    return out


def estop_figures(reps: int) -> dict:
    out = {}
    with tempfile.TemporaryDirectory() as d:
        project = make_project(Path(d))
        for how in STOPS:
            runs = [stop_latency(project, how, f"{how.split()[0].lower()}{i}")[0]
                    for i in range(reps)]
            out[how] = {key: spread([r[key] for r in runs], 1e3)
                        for key in ("held", "detected", "brake")}
            out[how]["unit"] = "ms after the request"
    return out


def trigger_figures(n: int = 50) -> dict:
    from cpsrecipe.runtime.daq.trigger import SerialTrigger

    took = []
    with TeensyEmulator() as teensy:
        trig = SerialTrigger(teensy.port, pulse=0.001, timeout=0.5)
        try:
            for _ in range(n):
                t0 = time.perf_counter()
                trig.fire()
                took.append(time.perf_counter() - t0)
                time.sleep(0.005)                  # the acknowledgement comes back meanwhile
        finally:
            trig.close()
    return {"fire": spread(took, 1e6, runs=False), "unit": "us", "fires": n}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=5, help="runs per way of stopping")
    args = ap.parse_args()
    print(json.dumps({"estop": estop_figures(args.reps), "trigger": trigger_figures()}))


if __name__ == "__main__":
    main()

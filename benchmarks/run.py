"""cps benchmarks: one command, a table, and JSON.

    python benchmarks/run.py [--quick] [-o benchmarks/results.json]

Measures (each in a fresh subprocess of the installed ``cps`` or python, so
import and cache-loading costs are counted where a user would pay them):

- compile throughput (trials/s, envelope checks included) on a 100,000-trial grid;
- simulation speed (simulated s per wall s) per paper recipe, end to end through
  ``cps run`` (process start, compile, simulate, write and consolidate the HDF5),
  pinned to one core with ``taskset``;
- the whole paper campaign end to end, and its peak memory;
- HDF5 write rate of the results store;
- parallel speed-up of ``--workers 2`` on 168- and 336-trial sweeps and on one recipe
  (best of three, alternating serial and parallel);
- loop timing of the emulated daq path (when the daq backend is installed).

Targets (issue 6) are printed beside the figures.  Not a test: timing depends
on the machine; the README quotes the latest figures.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
CPS = str(Path(PY).with_name("cps"))
PAPER = ["active-pitch-validation", "passive-pitch-validation", "eh-baseline", "eh-hybrid",
         "vawt", "locomotion", "scanning-piv", "drag-tare", "inertia-in-air"]


def timed(cmd: list[str], cwd: Path = ROOT) -> tuple[float, int, subprocess.CompletedProcess]:
    """Wall seconds and peak RSS (kB) of a child process.  The page cache is written back
    first (``sync``, untimed), so that no run pays for the previous one's writeback."""
    os.sync()
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    out, err = proc.stdout.read(), proc.stderr.read()
    proc.returncode = os.waitstatus_to_exitcode(status)
    done = subprocess.CompletedProcess(cmd, proc.returncode, out, err)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({done.returncode}):\n{err[-2000:]}")
    return wall, usage.ru_maxrss, done


# 1000 St x 100 theta0 = 100,000 trials: the rig's limits.max_trials (St to 0.60 would
# give 100,100 and be refused)
GRID_RECIPE = """\
recipe: compile-benchmark
rig: {rig}
model: {{profile: NACA0012, chord: 7.62 cm, span: 15.2 cm, pivot: 0.0}}
flow: {{U: 0.10 m/s}}
sweep:
  grid:
    St: {{from: 0.10, to: 0.5995, step: 0.0005}}
    theta0: {{from: 5 deg, to: 14.9 deg, step: 0.1 deg}}
derive:
  f: St * U / (2 * chord * sin(theta0))
trial: {{duration: 42 / f, skip_cycles: 5, cycles: 20}}
axes:
  theta:
    active: {{trajectory: ramped_sine, amplitude: theta0, frequency: f, ramp_cycles: 3, cycles: 30}}
"""


def bench_compile(tmp: Path) -> dict:
    recipe = tmp / "grid.yaml"
    (tmp / "pyproject.toml").write_text("")  # the recipe's project root
    code = ("import time, sys; from cpsrecipe.loading import compile_file; t = time.perf_counter(); "
            f"_, tl = compile_file({str(recipe)!r}); w = time.perf_counter() - t; "
            "print(len(tl.trials), w)")
    # the rig must sit inside the recipe's project: copy it next to the recipe
    (tmp / "rigs").mkdir(exist_ok=True)
    shutil.copy(ROOT / "recipes" / "rigs" / "isu-4axis.yaml", tmp / "rigs")
    recipe.write_text(GRID_RECIPE.format(rig="rigs/isu-4axis.yaml"))
    _, rss, out = timed([PY, "-c", code], cwd=tmp)
    n, wall = out.stdout.split()
    n, wall = int(n), float(wall)
    return {"trials": n, "seconds": wall, "trials_per_s": n / wall, "peak_rss_mb": rss / 1024,
            "target_trials_per_s": 20000}


def rig_seconds(recipe: str, overrides=()) -> float:
    out = subprocess.run([CPS, "check", str(ROOT / "recipes" / f"{recipe}.yaml"), *overrides],
                         capture_output=True, text=True, check=True)
    h, m, s = out.stdout.rsplit("(", 1)[1].split(",")[1].split()[0].split(":")
    return int(h) * 3600 + int(m) * 60 + int(s)


ONE_CORE = ["taskset", "-c", "0"] if shutil.which("taskset") else []


def bench_recipe(recipe: str, tmp: Path, extra=(), one_core: bool = True) -> dict:
    """``cps run`` of a shipped recipe, pinned to one core (``taskset``) unless ``one_core=False``."""
    out = tmp / f"{recipe}.h5"
    pin = ONE_CORE if one_core else []
    wall, rss, _ = timed([*pin, CPS, "run", str(ROOT / "recipes" / f"{recipe}.yaml"), "--backend",
                          "sim", "-o", str(out), *extra])
    simulated = rig_seconds(recipe, [a for a in extra if a.startswith("sweep.") or a == "--set"])
    size = out.stat().st_size
    out.unlink()
    return {"recipe": recipe, "rig_seconds": simulated, "wall_seconds": wall,
            "x_real_time": simulated / wall, "peak_rss_mb": rss / 1024, "file_mb": size / 1e6}


def bench_store(tmp: Path) -> dict:
    code = f"""
import time, numpy as np
from cpsrecipe.runtime.store import RunWriter, TrialRecord
from cpsrecipe.runtime.runner import COMPRESSION
attrs = dict(format="cps-results", format_version=1, backend="sim", device="sim", seed=0,
             recipe_name="b", recipe_sha256="0", recipe="", rig="", trial_list="{{}}")
n = 120_000
rng = np.random.default_rng(0)
ds = {{"time": (np.arange(n) / 1000.0, {{"units": "s"}}),
      "load": (rng.standard_normal((n, 6)).astype(np.float32), {{"units": "N"}}),
      "raw/volts": (np.round(rng.standard_normal((4 * n, 6)) * 300).astype(np.float32) / 3276.8, {{"units": "V"}})}}
for ax in ("X", "Y", "Z", "theta"):
    for k in ("command", "measured", "velocity", "acceleration"):
        ds[f"axes/{{ax}}/{{k}}"] = (np.sin(np.arange(n) * 1e-3).astype(np.float32), {{"units": "m"}})
    ds[f"axes/{{ax}}/mode"] = (np.ones(n, dtype=np.int8), {{"units": ""}})
raw = sum(a.nbytes for a, _ in ds.values())
w = RunWriter.create({str(tmp / 'store.h5')!r}, attrs, **COMPRESSION)
t = time.perf_counter()
for i in range(5):
    w.write_trial(TrialRecord(f"{{i:04d}}", "complete", "", 0, {{}}, ds, []))
dt = time.perf_counter() - t
t = time.perf_counter(); w.finalize(); fin = time.perf_counter() - t
print(5 * raw / 1e6, dt, fin)
"""
    _, _, out = timed([PY, "-c", code])
    mb, dt, fin = map(float, out.stdout.split())
    return {"raw_mb": mb, "write_mb_per_s": mb / dt, "finalize_s": fin}


#: each parallel figure is the best of this many runs (its spread, +-5 % here, is recorded)
PARALLEL_REPEATS = 3
#: passive-pitch-validation x 4 (168 trials, 5.9 h of rig time) and x 8 (336, 11.9 h)
PARALLEL_SWEEPS = (("sweep168", ["--set", "sweep.repeats=12"]),
                   ("sweep336", ["--set", "sweep.repeats=24"]), ("recipe42", []))


def bench_parallel(tmp: Path) -> dict:
    """Design-space sweeps, serial vs ``--workers 2``, on both cores, end to end (start-up,
    compile, the trials, the consolidated file); and the 42-trial recipe itself, where
    the ~1.2 s of start-up before the first trial weighs most."""
    recipe = "passive-pitch-validation"
    out = {"target_speedup": 1.8, "repeats": PARALLEL_REPEATS}
    for label, extra in PARALLEL_SWEEPS:
        serial, two = [], []
        for _ in range(PARALLEL_REPEATS):  # alternating, so that drift hits both alike
            serial.append(bench_recipe(recipe, tmp, extra, one_core=False))
            two.append(bench_recipe(recipe, tmp, [*extra, "--workers", "2"], one_core=False))
        s = min(r["wall_seconds"] for r in serial)
        t = min(r["wall_seconds"] for r in two)
        out[label] = {"serial_s": s, "workers2_s": t, "speedup": s / t,
                      "serial_runs_s": [r["wall_seconds"] for r in serial],
                      "workers2_runs_s": [r["wall_seconds"] for r in two],
                      "peak_rss_mb": max(r["peak_rss_mb"] for r in two)}
    return out


def bench_daq(tmp: Path) -> dict:
    try:
        import cpsrecipe.runtime.daq  # noqa: F401
    except ImportError:
        return {"skipped": "no daq backend"}
    out = tmp / "daq.h5"
    wall, _, run = timed([CPS, "run", str(ROOT / "recipes" / "locomotion.yaml"), "--backend", "daq",
                          "--device", "emulated", "-o", str(out)])
    return {"wall_seconds": wall, "summary": (run.stderr + run.stdout).strip().splitlines()[-6:]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="skip the whole campaign")
    ap.add_argument("-o", "--output", type=Path, default=ROOT / "benchmarks" / "results.json")
    args = ap.parse_args()
    results: dict = {"machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                                 "platform": platform.platform()},
                     "when": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        subprocess.run([CPS, "run", str(ROOT / "recipes" / "locomotion.yaml"), "--backend", "sim",
                        "-o", str(tmp / "warm.h5")], check=True,
                       capture_output=True)  # compile the numba cache outside the timings
        results["compile"] = bench_compile(tmp)
        results["store"] = bench_store(tmp)
        results["recipes"] = [bench_recipe(r, tmp) for r in
                              (["passive-pitch-validation"] if args.quick else PAPER)]
        if not args.quick:
            total_rig = sum(r["rig_seconds"] for r in results["recipes"])
            total_wall = sum(r["wall_seconds"] for r in results["recipes"])
            results["campaign"] = {"rig_seconds": total_rig, "wall_seconds": total_wall,
                                   "x_real_time": total_rig / total_wall,
                                   "peak_rss_mb": max(r["peak_rss_mb"] for r in results["recipes"]),
                                   "target_wall_seconds": 60, "target_peak_rss_mb": 500}
        results["parallel"] = bench_parallel(tmp)
        results["daq_emulated"] = bench_daq(tmp)
    args.output.write_text(json.dumps(results, indent=2) + "\n")
    c = results["compile"]
    print(f"compile     {c['trials']:,} trials in {c['seconds']:.2f} s = {c['trials_per_s']:,.0f} trials/s "
          f"(target >= 20,000)")
    s = results["store"]
    print(f"store       {s['write_mb_per_s']:.0f} MB/s raw written, finalize {s['finalize_s']:.2f} s "
          f"for {s['raw_mb']:.0f} MB")
    for r in results["recipes"]:
        print(f"sim         {r['recipe']:<26} {r['rig_seconds']:7.0f} s rig time in {r['wall_seconds']:6.2f} s "
              f"= {r['x_real_time']:6.0f}x real time, peak {r['peak_rss_mb']:.0f} MB, file {r['file_mb']:.0f} MB")
    if "campaign" in results:
        k = results["campaign"]
        print(f"campaign    {k['rig_seconds']:.0f} s rig time in {k['wall_seconds']:.1f} s "
              f"({k['x_real_time']:.0f}x; target < 60 s), peak {k['peak_rss_mb']:.0f} MB (target <= 500)")
    for label, p in results["parallel"].items():
        if isinstance(p, dict):
            print(f"parallel    {label}: serial {p['serial_s']:.1f} s, --workers 2 {p['workers2_s']:.1f} s "
                  f"= {p['speedup']:.2f}x (target >= 1.8; best of {results['parallel']['repeats']}: "
                  f"{'/'.join(f'{x:.1f}' for x in p['serial_runs_s'])} and "
                  f"{'/'.join(f'{x:.1f}' for x in p['workers2_runs_s'])} s), peak {p['peak_rss_mb']:.0f} MB")
    print(f"daq         {results['daq_emulated']}")
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()

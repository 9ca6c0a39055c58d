"""What ``cps run`` says while it runs: progress lines on stderr without a terminal, and
a first run (numba's cache cold) that says it is compiling instead of sitting silent."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

from cpsrecipe.runtime.progress import LineProgress

ROOT = Path(__file__).resolve().parents[1]
CPS = str(Path(sys.executable).with_name("cps"))


def test_line_progress_first_trial_states_then_throttled():
    now = [0.0]
    out = io.StringIO()
    lp = LineProgress(out, every=5.0, clock=lambda: now[0])
    for state in ("HOMING", "CALIBRATE", "MOVE_TO_START", "HOLD", "RUNNING"):
        lp.update(state, "0000", 0, 3)
    now[0] = 1.0
    lp.update("SAVE", "0000", 0, 3)
    lp.update("MOVE_TO_START", "0001", 1, 3)          # 1 s after the last line: quiet
    lp.update("RUNNING", "0001", 1, 3)
    now[0] = 7.0
    lp.update("RUNNING", "0002", 2, 3)                # 6 s after: a line, with the ETA
    lines = out.getvalue().splitlines()
    assert [ln.split(" (")[0] for ln in lines] == [
        "cps: trial 0000 HOMING", "cps: trial 0000 CALIBRATE", "cps: trial 0000 MOVE_TO_START",
        "cps: trial 0000 HOLD", "cps: trial 0000 RUNNING", "cps: trial 0000 SAVE",
        "cps: trial 0002 RUNNING"]
    assert lines[-1] == "cps: trial 0002 RUNNING (2/3 done, 0:00:07 elapsed, ETA 0:00:03)"


def test_run_without_a_terminal_prints_progress_lines(tmp_path):
    """A ``cps run`` whose stderr is a pipe (a batch job, a CI log) prints line-based
    progress there, and its summary is one line however narrow the (absent) terminal."""
    proc = subprocess.run([CPS, "run", str(ROOT / "recipes" / "active-pitch-validation.yaml"),
                           "--trials", "0-1", "-o", str(tmp_path / "run.h5")], cwd=tmp_path,
                          stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=600,
                          env={**os.environ, "COLUMNS": "40"})
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.splitlines()
    progress = [ln for ln in lines if ln.startswith("cps: trial ")]
    assert "cps: trial 0000 RUNNING (0/2 done" in "\n".join(progress), proc.stderr
    assert progress[0].startswith("cps: trial 0000 HOMING"), proc.stderr
    summary = [ln for ln in lines if ln.startswith(str(tmp_path / "run.h5"))]
    assert len(summary) == 1 and summary[0].endswith("real time)"), proc.stderr
    assert "2 trials run (2 complete" in summary[0]


def test_cold_cache_is_seen_and_said(tmp_path):
    """With an empty numba cache folder the run's kernels are reported as to be compiled
    (what ``cps run`` announces before compiling); with the cache the run above filled,
    nothing is."""
    code = ("from cpsrecipe.runtime.process import configure; configure(); "  # as cps does
            "from cpsrecipe.runtime.progress import cold_cache; "
            "print(cold_cache('sim', 'sim')); print(cold_cache('daq', 'emulated'))")
    cold = subprocess.run([sys.executable, "-P", "-c", code], cwd=tmp_path, capture_output=True,
                          text=True, check=True,
                          env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "empty")})
    assert cold.stdout.splitlines() == ["the simulator's loop",
                                        "the controller and the emulated rig"]
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    subprocess.run([CPS, "run", str(ROOT / "recipes" / "active-pitch-validation.yaml"),
                    "--trials", "0", "-o", str(tmp_path / "warm.h5")], cwd=tmp_path, env=env,
                   stdin=subprocess.DEVNULL, capture_output=True, check=True, timeout=600)
    warm = subprocess.run([sys.executable, "-P", "-c", code], cwd=tmp_path, capture_output=True,
                          text=True, check=True, env=env)
    assert warm.stdout.splitlines()[0] == "None"

"""Parallel and distributed sweeps give exactly the serial run's data; a worker
killed mid-trial only costs that trial's rerun."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cpsrecipe.runtime.runner import run_source, run_trials
from cpsrecipe.runtime.store import open_results, read_trial

ROOT = Path(__file__).resolve().parents[1]
RECIPE = ROOT / "recipes" / "passive-pitch-validation.yaml"
SHORT = ["trial.duration=6 / f", "trial.settle.before=0.5 s", "trial.settle.after=0.5 s",
         "trial.cycles=1", "trial.skip_cycles=0", "sweep.repeats=1"]
SELECT = {0, 4, 8, 12}


def contents(path: Path) -> dict:
    with open_results(path) as f:
        out = {}
        for tid in sorted(f["trials"]):
            rec = read_trial(f, tid)
            out[tid] = (rec["status"], rec["datasets"])
        return out


def assert_same(a: dict, b: dict) -> None:
    assert sorted(a) == sorted(b)
    for tid in a:
        assert a[tid][0] == b[tid][0] == "complete"
        for name, ref in a[tid][1].items():
            np.testing.assert_array_equal(b[tid][1][name], ref, err_msg=f"{tid}/{name}")


@pytest.fixture(scope="module")
def serial(tmp_path_factory) -> tuple:
    src = run_source(RECIPE, SHORT)
    out = tmp_path_factory.mktemp("serial") / "serial.h5"
    run_trials(src, output=out, select=SELECT, seed=3)
    return src, contents(out)


def test_workers_equal_serial(serial, tmp_path):
    src, reference = serial
    out = tmp_path / "workers.h5"
    report = run_trials(src, output=out, select=SELECT, seed=3, workers=2)
    assert report.stopped is None and sorted(report.ran) == sorted(reference)
    assert_same(reference, contents(out))


def test_dask_local_cluster_equals_serial_and_survives_a_killed_worker(serial, tmp_path):
    import dask.distributed as distributed  # in the [test] extra: missing is a failure
    src, reference = serial
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None)
    client = distributed.Client(cluster)
    killed = []
    try:
        def kill_one_worker(state, trial, done, total):
            if done == 1 and not killed:  # a task is still running on the other worker
                pids = client.run(os.getpid)
                pid = next(iter(pids.values()))
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)

        out = tmp_path / "dask.h5"
        report = run_trials(src, output=out, select=SELECT, seed=3,
                            scheduler=cluster.scheduler_address, on_state=kill_one_worker)
        assert killed, "no worker was killed"
        assert report.stopped is None and sorted(report.ran) == sorted(reference)
        assert_same(reference, contents(out))
    finally:
        client.close()
        cluster.close()


def test_parallel_needs_the_sim_backend():
    from cpsrecipe.errors import InputError

    src = run_source(RECIPE, SHORT)
    with pytest.raises(InputError, match="daq backend runs on the rig's PC"):
        run_trials(src, backend="daq", workers=2, output=Path("/nonexistent/x.h5"))


def test_workers_start_in_a_folder_holding_a_cpsrecipe_source_tree(tmp_path):
    """Python 3.11's fork server imports with its current folder first on its path (it
    ignores the caller's sys.path): run from a checkout of cps, whose cpsrecipe/ has no
    runtime/, the workers must still import the installed package (runtime/forkserver.py)."""
    checkout = tmp_path / "checkout"
    (checkout / "cpsrecipe").mkdir(parents=True)
    (checkout / "cpsrecipe" / "__init__.py").write_text("raise ImportError('the source tree')\n")
    probe = tmp_path / "probe.py"
    probe.write_text(
        "from cpsrecipe.runtime.parallel import make_pool, warm\n"
        "if __name__ == '__main__':\n"
        "    pool = make_pool(2, None)\n"
        "    print('warm', [pool.pool.submit(warm).result() for _ in range(2)])\n"
        "    pool.close()\n")
    out = subprocess.run([sys.executable, str(probe)], cwd=checkout, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0 and "warm [None, None]" in out.stdout, out.stderr[-2000:]

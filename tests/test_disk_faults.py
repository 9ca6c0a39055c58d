"""A full disk and a read-only results folder: a clear error, completed trials intact.

- Disk full while a trial is written (a 5 MB tmpfs when root can mount one; always
  also ``RLIMIT_FSIZE`` in the child, which fails writes with EFBIG the same way):
  ``cps run`` stops with exit 3 and one line naming the file that could not be
  written; every trial saved before reads back intact (``cps verify``), and
  ``--resume`` with room finishes the run.  (HDF5 itself does not survive a failed
  write -- its close() segfaulted -- so trials are built in memory and written with
  plain writes; see ``runtime/store/``.)
- Disk full at consolidation (``finalize``): refused before writing (exit 3); the
  run stays whole in its linked form.
- A read-only results folder: ``-o`` into it is refused with exit 2 naming the file;
  ``--resume`` of a run there is refused with exit 2, and its trials stay intact.
"""

from __future__ import annotations

import os
import resource
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from cpsrecipe.runtime.store import open_results, read_trial
from helpers.projects import make_project, passive_sweep

ROOT = Path(__file__).resolve().parents[1]
CPS = str(Path(sys.executable).with_name("cps"))

RECIPE = passive_sweep("disk-faults")


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> Path:
    return make_project(tmp_path_factory.mktemp("disk-faults"), "disk.yaml", RECIPE)


@pytest.fixture(scope="module")
def two_trials(project: Path) -> Path:
    """A finished run of trials 0-1 (its size sizes the tight disk; copies are resumed)."""
    run = project / "two.h5"
    done = cps("run", "disk.yaml", "-o", run, "--trials", "0-1", cwd=project)
    assert done.returncode == 0, done.stderr[-3000:]
    return run


def cps(*args, cwd: Path, fsize: int | None = None, timeout: float = 300):
    def limit():  # in the child only: files beyond `fsize` bytes fail with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))

    return subprocess.run([CPS, *map(str, args)], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL,
                          preexec_fn=limit if fsize else None,
                          env={**os.environ, "NO_COLOR": "1", "COLUMNS": "200"})


def intact(run: Path) -> list[str]:
    """Every trial the run file links reads back whole (checksums verified on read)."""
    with open_results(run) as f:
        ids = sorted(f["trials"])
        for tid in ids:
            rec = read_trial(f, tid)
            assert rec["status"] == "complete", (tid, rec["exit_reason"])
            assert rec["datasets"]["time"].size > 1000
    return ids


def one_error_line(proc, needle: str) -> str:
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    lines = [line for line in proc.stderr.splitlines() if needle in line]
    assert len(lines) == 1, proc.stderr[-3000:]
    return lines[0]


def can_mount() -> bool:
    return os.geteuid() == 0 and shutil.which("mount") is not None


@pytest.fixture
def tmpfs(tmp_path):
    """Mount small tmpfs folders (root only); always unmounted afterwards."""
    mounted: list[Path] = []

    def make(name: str, size: str, *, readonly: bool = False) -> Path:
        if not can_mount():
            pytest.skip("mounting a tmpfs needs root")
        folder = tmp_path / name
        folder.mkdir()
        opts = f"size={size}" + (",ro" if readonly else "")
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(folder)],
                              capture_output=True, text=True)
        if done.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
        mounted.append(folder)
        return folder

    yield make
    for folder in reversed(mounted):
        subprocess.run(["umount", "-l", str(folder)], capture_output=True)


def test_disk_full_while_writing_a_trial(project: Path, tmpfs):
    disk = tmpfs("full", "5m")
    run = disk / "r.h5"
    proc = cps("run", "disk.yaml", "-o", run, "--seed", "3", cwd=project)
    assert proc.returncode == 3, proc.stderr[-3000:]
    line = one_error_line(proc, "run stopped:")
    assert "No space left on device" in line and f"{run}.parts/" in line, line
    assert f"--resume {run}" in line
    saved = intact(run)
    assert 1 <= len(saved) < 6, saved
    check = cps("verify", run, cwd=project)
    assert check.returncode == 0 and f"{6 - len(saved)} of 6 trials of the list not run yet" in check.stdout
    # with room again (the run moved with its parts folder), --resume finishes it
    moved = project / "moved"
    moved.mkdir()
    shutil.copy2(run, moved / run.name)
    shutil.copytree(disk / "r.h5.parts", moved / "r.h5.parts")
    done = cps("run", "disk.yaml", "--resume", moved / run.name, cwd=project)
    assert done.returncode == 0, done.stderr[-3000:]
    assert intact(moved / run.name) == [f"{i:04d}" for i in range(6)]


def test_file_size_limit_while_writing_a_trial(project: Path, tmp_path):
    """RLIMIT_FSIZE (no root needed): the first part cannot be written (EFBIG)."""
    run = tmp_path / "limited.h5"
    proc = cps("run", "disk.yaml", "-o", run, "--trials", "0-1", cwd=project, fsize=1 << 20)
    assert proc.returncode == 3, proc.stderr[-3000:]
    line = one_error_line(proc, "run stopped before its first trial:")
    assert "File too large" in line and f"{run}.parts/0000.h5" in line, line
    # nothing was saved, so nothing is left that would block the same -o (issue 12)
    assert not run.exists() and not (tmp_path / "limited.h5.parts").exists()
    assert list(tmp_path.iterdir()) == [], "temporaries left behind"


def test_disk_full_at_consolidation(project: Path, two_trials: Path, tmpfs):
    """Both parts fit but the consolidated copy would not: refused before writing."""
    size = two_trials.stat().st_size
    disk = tmpfs("tight", f"{int(size * 1.45) // 1024}k")
    run = disk / "r.h5"
    proc = cps("run", "disk.yaml", "-o", run, "--trials", "0-1", cwd=project)
    assert proc.returncode == 3, proc.stderr[-3000:]
    line = one_error_line(proc, "run stopped:")
    assert "cannot consolidate" in line and str(run) in line, line
    assert intact(run) == ["0000", "0001"]  # whole, in the linked form
    assert (disk / "r.h5.parts").is_dir()


def _readonly(folder: Path, tmpfs) -> Path:
    """A read-only results folder: a read-only mount as root (root ignores mode bits),
    else mode 0555."""
    if can_mount():
        return tmpfs(folder.name, "1m", readonly=True)
    folder.mkdir()
    folder.chmod(0o555)
    return folder


def test_read_only_results_folder(project: Path, tmp_path, tmpfs):
    ro = _readonly(tmp_path / "ro", tmpfs)
    run = ro / "x.h5"
    proc = cps("run", "disk.yaml", "-o", run, "--trials", "0", cwd=project)
    assert proc.returncode == 2, proc.stderr[-3000:]
    line = one_error_line(proc, str(run))
    # refused before anything starts (cpsrecipe/outputs.py), or by the store if the
    # folder's mode does not show it (a read-only mount seen only when writing)
    assert line.startswith((f"{run}: -o: output folder is read-only",
                            f"{run}: -o: cannot create the results file")), line
    assert not run.exists()


def test_resume_in_a_read_only_folder(project: Path, two_trials: Path, tmp_path):
    """A run whose folder became read-only: --resume refuses (exit 2), trials intact."""
    folder = tmp_path / "becomes-ro"
    folder.mkdir()
    run = folder / "r.h5"
    shutil.copy(two_trials, run)
    before = intact(run)
    if can_mount():  # bind-mount the folder read-only over itself
        if subprocess.run(["mount", "--bind", "-o", "ro", str(folder), str(folder)],
                          capture_output=True).returncode != 0:
            pytest.skip("cannot bind-mount read-only here")
        undo = ["umount", "-l", str(folder)]
    else:
        folder.chmod(0o555)
        undo = ["chmod", "755", str(folder)]
    try:
        proc = cps("run", "disk.yaml", "--resume", run, cwd=project)
        assert proc.returncode == 2, proc.stderr[-3000:]
        line = one_error_line(proc, "cannot resume")
        assert line.startswith(f"{run}: --resume: cannot resume"), line
        assert intact(run) == before
    finally:
        subprocess.run(undo, capture_output=True)

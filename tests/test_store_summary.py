"""``/summary``: the per-trial listing the writer keeps beside ``/trials`` (summary_version 1).

``cps show`` reads it in one go instead of visiting every trial group; a file without it
(written before it, or edited by hand) is listed from the groups.  Both must show the
same, and the table must say what the trials say through every way a run is written:
serial and by workers, merged as written (the sim) or copied at the end (the rig),
replaced trials, resumes of either form, parts adopted after a kill.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from cpsrecipe.runtime.store import (PlacedPart, RunWriter, build_part, place_part, summarize,
                                     unlinked_parts)
from cpsrecipe.runtime.store.listing import read_listing, read_table
from cpsrecipe.runtime.store.reader import _listing_by_groups, open_validated
from cpsrecipe.runtime.verify import verify_results

HELPER = Path(__file__).parent / "helpers" / "store_writer.py"
_spec = importlib.util.spec_from_file_location("store_writer", HELPER)
sw = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(sw)

CPS = str(Path(sys.executable).with_name("cps"))
N = 300  # samples per trial


def record(tid: str, status: str = "complete", reason: str | None = None, n: int = N):
    rec = sw.make_record(tid, n, status)
    if reason is not None:
        rec.exit_reason = reason
    return rec


MIXED = [("0000", "complete", None), ("0001", "faulted", "following error on Y: 3.1 mm > 2 mm"),
         ("0002", "aborted", "θ passive limit ±0.5° reached"), ("0003", "complete", None),
         ("0004", "complete", ""), ("0010", "faulted", "following error on Y: 3.1 mm > 2 mm")]


def write_mixed(path: Path, *, durable: bool = True, merge: bool = False, finalize: bool = True):
    path.parent.mkdir(parents=True, exist_ok=True)
    w = RunWriter.create(path, sw.make_root_attrs(), durable=durable)
    w.merge_as_written = merge
    for tid, status, reason in MIXED:
        w.write_trial(record(tid, status, reason, N + int(tid)))
    if finalize:
        w.finalize()
    else:
        w.close()
    return path


def groups_listing(path: Path) -> list:
    f, _ = open_validated(path)
    with f:
        return _listing_by_groups(f, path)


def table(path: Path) -> list:
    with h5py.File(path) as f:
        return read_table(f)


def assert_consistent(path: Path) -> None:
    """The table lists exactly the trials, each as its group says, and verify agrees."""
    rows = table(path)
    assert rows is not None, "no /summary"
    assert rows == groups_listing(path)
    problems = [p for p in verify_results(path).problems if p[0] != "/"]  # (a made-up recipe)
    assert problems == [], problems


def without_table(src: Path, dest: Path) -> Path:
    """``src`` as a file written before summary tables (parts folder copied along)."""
    dest.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(src, dest)
    if Path(f"{src}.parts").is_dir():
        shutil.copytree(f"{src}.parts", f"{dest}.parts")
    with h5py.File(dest, "r+") as f:
        del f["summary"]
    return dest


def cps_show(path: Path) -> subprocess.CompletedProcess:
    return subprocess.run([CPS, "show", path.name], cwd=path.parent, capture_output=True,
                          text=True, timeout=300, stdin=subprocess.DEVNULL,
                          env={**os.environ, "NO_COLOR": "1", "COLUMNS": "200"})


@pytest.mark.parametrize("finalize", [True, False], ids=["consolidated", "linked"])
def test_old_layout_and_new_show_the_same(tmp_path, finalize):
    """cps show of a file with /summary prints what it prints of the same file without."""
    new = write_mixed(tmp_path / "new" / "run.h5", finalize=finalize)
    old = without_table(new, tmp_path / "old" / "run.h5")
    with h5py.File(new) as f:
        assert read_listing(f, new) is not None  # the new file is listed from its table
    with h5py.File(old) as f:
        assert read_listing(f, old) is None
    a, b = summarize(new), summarize(old)
    assert a == {**b, "path": str(new)}
    assert [t.status for t in a["trials"]] == [s for _, s, _ in MIXED]
    assert a["form"] == ("consolidated" if finalize else "linked")
    shown_new, shown_old = cps_show(new), cps_show(old)
    assert shown_new.returncode == shown_old.returncode == 0, shown_new.stderr + shown_old.stderr
    assert shown_new.stdout == shown_old.stdout
    assert "θ passive limit ±0.5° reached" in shown_new.stdout


def test_many_trials_show_the_same_in_the_plain_table(tmp_path, monkeypatch):
    """Above PLAIN_ROWS trials show prints plain lines: the same from either listing."""
    from rich.console import Console

    from cpsrecipe.runtime import show

    path = tmp_path / "run.h5"
    with RunWriter.create(path, sw.make_root_attrs(), durable=False) as w:
        for i in range(12):
            w.write_trial(record(f"{i:04d}", "faulted" if i % 5 == 2 else "complete", n=20 + i))
    old = without_table(path, tmp_path / "old" / "run.h5")
    monkeypatch.setattr(show, "PLAIN_ROWS", 4)
    out = []
    for p in (path, old):
        console = Console(record=True, width=200, color_system=None)
        show.show_results(p, console)
        out.append(console.export_text().replace(str(p), "RUN"))
    assert out[0] == out[1]
    assert "10 complete, 2 faulted" in out[0]


@pytest.mark.parametrize("durable,merge", [(True, False), (False, False), (False, True)],
                         ids=["rig", "sim", "sim-merged"])
def test_the_table_says_what_the_trials_say_in_every_strategy(tmp_path, durable, merge):
    path = write_mixed(tmp_path / "run.h5", durable=durable, merge=merge)
    assert_consistent(path)


def test_a_replaced_trial_is_listed_as_rerun(tmp_path):
    path = tmp_path / "run.h5"
    w = RunWriter.create(path, sw.make_root_attrs(), durable=False)
    w.merge_as_written = True
    w.write_trial(record("0000"))
    w.write_trial(record("0001", "faulted", n=N // 3))
    w.write_trial(record("0001", "complete", n=N + 7))  # the faulted trial rerun
    w.close()
    assert_consistent(path)  # the index (linked form)
    assert [(t.id, t.status, t.n_samples) for t in summarize(path)["trials"]] == \
        [("0000", "complete", N), ("0001", "complete", N + 7)]
    RunWriter.resume(path, durable=False).finalize()
    assert_consistent(path)


def test_a_trial_replaced_after_the_index_is_shown_as_its_part_says(tmp_path):
    """Killed after a rerun's part replaced the faulted one, before the index is rewritten:
    the part is newer than the index, and it is what show lists."""
    path = tmp_path / "run.h5"
    w = RunWriter.create(path, sw.make_root_attrs())
    w.write_trial(record("0000", "faulted", n=N // 3))
    w._write_index()  # the index lists it as faulted
    w.write_trial(record("0000", "complete", n=N))
    assert table(path)[0].status == "faulted"  # not rewritten yet (a kill here)
    assert [(t.status, t.n_samples) for t in summarize(path)["trials"]] == [("complete", N)]
    w.close()
    assert_consistent(path)


def test_parts_from_workers_are_listed(tmp_path):
    """Parts built in a worker (bytes sent) or placed by it (only linked) carry their row;
    one placed without it is read back from the part."""
    path = tmp_path / "run.h5"
    w = RunWriter.create(path, sw.make_root_attrs(), durable=False, compression="blosc-lz4",
                         compression_opts=5)
    w.write_part(build_part(record("0000", "aborted", "stopped"), path.name, w.compression))
    placed = place_part(build_part(record("0001"), path.name, w.compression), w.parts)
    assert placed.row is not None and placed.row.n_samples == N
    w.write_part(placed)
    bare = place_part(build_part(record("0002", "faulted"), path.name, w.compression), w.parts)
    w.write_part(PlacedPart(bare.trial_id, bare.status))  # an API caller's, without a row
    w.close()
    assert_consistent(path)
    w = RunWriter.resume(path, durable=False)
    w.finalize()
    assert_consistent(path)
    assert [t.status for t in summarize(path)["trials"]] == ["aborted", "complete", "faulted"]


def test_resuming_an_old_file_gives_it_a_table(tmp_path):
    """A file written before summary tables, resumed: the new index lists every trial."""
    new = write_mixed(tmp_path / "new" / "run.h5")
    old = without_table(new, tmp_path / "old" / "run.h5")
    w = RunWriter.resume(old)
    w.write_trial(record("0011"))
    w.close()
    assert_consistent(old)
    w = RunWriter.resume(old)
    w.finalize()
    assert_consistent(old)
    assert [t.id for t in summarize(old)["trials"]] == [t for t, _, _ in MIXED] + ["0011"]


def test_parts_not_linked_yet_are_shown_apart_and_adopted_with_their_rows(tmp_path):
    """A kill between writing parts and rewriting the index: the table lists the linked
    trials; show lists the rest as not linked yet; resume adopts them into the table."""
    path = write_mixed(tmp_path / "run.h5", finalize=False)
    w = RunWriter.resume(path)
    ids = w.trial_ids()
    w._trials = {ids[0]: w._trials[ids[0]]}  # the index as it was after one trial
    w._write_index()
    w.close()
    s = summarize(path)
    assert [t.id for t in s["trials"]] == ids[:1]
    assert sorted(s["unlinked"]) == ids[1:] == sorted(unlinked_parts(path, set(ids[:1])))
    RunWriter.resume(path).close()
    assert_consistent(path)
    assert [t.id for t in summarize(path)["trials"]] == ids


def test_a_missing_or_cut_part_is_refused_as_without_the_table(tmp_path):
    """The table lists a linked run only when every part is there and whole; else the
    groups are visited and their check names the part, as for an older file."""
    from cpsrecipe.runtime.store import ResultsError

    path = write_mixed(tmp_path / "run.h5", finalize=False)
    part = Path(f"{path}.parts") / "0002.h5"
    with open(part, "r+b") as fh:
        fh.truncate(part.stat().st_size // 2)
    with pytest.raises(ResultsError, match="0002"):
        summarize(path)
    part.unlink()
    with pytest.raises(ResultsError, match="0002.h5, which is missing"):
        summarize(path)


def test_a_table_that_does_not_match_the_trials_is_passed_over(tmp_path):
    """A /summary listing other trials than /trials (a trial deleted by hand) is not used
    by show, and verify names it."""
    path = write_mixed(tmp_path / "run.h5")
    with h5py.File(path, "r+") as f:
        del f["trials/0003"]
    ids = [t.id for t in summarize(path)["trials"]]
    assert "0003" not in ids and len(ids) == len(MIXED) - 1
    problems = [m for w, m in verify_results(path).problems if w == "/summary"]
    assert problems == ["lists trials that /trials does not hold: 0003"]


def test_a_newer_table_version_is_read_from_the_groups(tmp_path):
    path = write_mixed(tmp_path / "run.h5")
    with h5py.File(path, "r+") as f:
        f["summary"].attrs["summary_version"] = 2
        f["trials/0000"].attrs["status"] = "aborted"  # what the groups say is what is shown
    assert summarize(path)["trials"][0].status == "aborted"
    assert [w for w, _ in verify_results(path).problems if w != "/"] == []


def test_trial_attr_total_is_the_total_time_and_duration_stays(tmp_path):
    """Files since this version: ``total`` beside ``duration`` (both the total trial time;
    older files have only ``duration``)."""
    from cpsrecipe.loading import compile_file
    from cpsrecipe.runtime.runner import run_source, run_trials

    recipe = Path(__file__).resolve().parents[1] / "recipes" / "active-pitch-validation.yaml"
    src = run_source(recipe)
    out = tmp_path / "run.h5"
    run_trials(src, backend="sim", seed=1, output=out, select={0})
    trial = compile_file(recipe)[1].trials[0]
    with h5py.File(out) as f:
        attrs = f["trials/0000"].attrs
        assert attrs["total"] == attrs["duration"] == pytest.approx(trial.timeline.total)
        assert attrs["total"] > float(np.asarray(trial.timeline.record_end)) - 1e-9

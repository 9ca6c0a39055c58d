"""What reaches a backend, and what a resume may write (issue 12, items 1-3, 5-7).

Real `cps` processes on a small passive-sweep project and real HDF5 files:
a hand-edited trial list is refused (envelope, then a fresh compile); a resume
that differs from its file in any way is refused and leaves the file
byte-identical; broken parts are named and rerun only when asked; the status
`cps show` and `cps verify` print is the truth after a kill or a fault.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import h5py
import pytest

from cpsrecipe.runtime.store import (RunWriter, inspect_run, open_results, parts_dir,
                                     read_trial)
from helpers.projects import make_project, passive_sweep

CPS = str(Path(sys.executable).with_name("cps"))
RECIPE = passive_sweep("integrity", ratios="[0.6, 1.0]", cycles=10, settle="0.2 s")
AMPLITUDE = "0.0191"  # the recipe's 1.91 cm heave, as the trial list writes it


def cps(*args, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([CPS, *map(str, args)], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL,
                          env={**os.environ, "NO_COLOR": "1", "COLUMNS": "200"})


def refused(out: subprocess.CompletedProcess) -> str:
    """The first stderr line of a clean refusal (exit 2, no traceback)."""
    assert out.returncode == 2, (out.returncode, out.stderr[-2000:])
    assert "Traceback" not in out.stderr, out.stderr
    lines = [ln for ln in out.stderr.splitlines() if not ln.startswith("cps: compiling")]
    return lines[0]


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def snapshot(run: Path) -> dict:
    """Every byte of a run: the file and its parts folder."""
    files = [run] + (sorted(parts_dir(run).iterdir()) if parts_dir(run).exists() else [])
    return {p.name: sha(p) for p in files if p.is_file()}


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> Path:
    root = make_project(tmp_path_factory.mktemp("integrity"), "sweep.yaml", RECIPE)
    out = cps("run", "sweep.yaml", "-o", "one.h5", "--trials", "0", "--seed", "3", cwd=root)
    assert out.returncode == 0, out.stderr[-3000:]
    return root


def copy_run(project: Path, name: str, linked: bool = False) -> Path:
    run = project / f"{name}.h5"
    shutil.copy(project / "one.h5", run)
    if linked:  # the form of a stopped or killed run: an index linking part files
        RunWriter.resume(run, durable=False).close()
        assert parts_dir(run).is_dir()
    return run


# --- item 1: a trial list is checked against the envelope and a fresh compile -----------
def edited_list(project: Path, name: str, amplitude: str) -> Path:
    path = project / f"{name}.trials.yaml"
    path.unlink(missing_ok=True)
    # format 1 (every trial whole); tests/test_trial_format.py edits format 2 lists
    out = cps("compile", "sweep.yaml", "-o", path.name, "--trial-format", "1", cwd=project)
    assert out.returncode == 0, out.stderr
    text = path.read_text()
    assert text.count(f"amplitude: {AMPLITUDE}") == 4, "the four trials' heave amplitude"
    path.write_text(text.replace(f"amplitude: {AMPLITUDE}", f"amplitude: {amplitude}", 1))
    return path


@pytest.mark.parametrize("backend", [["--backend", "sim"], ["--backend", "daq", "--device",
                                                              "emulated"]])
def test_a_trial_list_edited_past_the_envelope_is_refused(project: Path, backend):
    trials = edited_list(project, "past", "5.2")  # 5.2 m of heave: far outside Y's travel
    out = cps("run", trials.name, "-o", "past.h5", *backend, cwd=project)
    first = refused(out)
    line = trials.read_text().splitlines().index("  axes:") + 1  # the first trial's axes
    assert re.match(rf"past\.trials\.yaml:\d+:\d+: trials\[0\]\.axes\.Y\.active: trial 0000 "
                    r"\(f_ratio=0\.6\): Y position 5\.2 m is outside the travel", first), first
    assert int(first.split(":")[1]) > line
    assert not (project / "past.h5").exists() and not parts_dir(project / "past.h5").exists()


def test_a_trial_list_edited_inside_the_envelope_is_refused_naming_the_change(project: Path):
    trials = edited_list(project, "inside", "0.015")  # still inside every limit
    first = refused(cps("run", trials.name, "-o", "inside.h5", cwd=project))
    assert "trials: the trials differ from a fresh compile of" in first, first
    assert "trial 0000: axes.Y.active.params.amplitude: 0.015 -> 0.0191" in first, first
    assert not (project / "inside.h5").exists()


def test_the_runner_checks_a_source_the_compiler_did_not(project: Path, tmp_path: Path):
    """The choke point itself: trials handed to run_trials by any other way."""
    from cpsrecipe.errors import InputErrors
    from cpsrecipe.runtime.runner import RunSource, run_source, run_trials
    from cpsrecipe.trials import TrialList

    src = run_source(project / "sweep.yaml")
    data = src.trials.model_dump(mode="json")
    data["trials"][1]["axes"]["Y"]["active"]["params"]["amplitude"] = 5.2
    bad = RunSource(TrialList.model_validate(data), src.recipe_text, src.rig_text, src.rig,
                    src.rig_dir, origin="api")
    with pytest.raises(InputErrors, match=r"api: axes\.Y\.active: trial 0001 .*exceeds"):
        run_trials(bad, output=tmp_path / "api.h5")
    assert list(tmp_path.iterdir()) == []


# --- items 2 and 3: a resume continues exactly the recorded run, or writes nothing ------
RIG = "rigs/isu-4axis.yaml"


@pytest.mark.parametrize("form", ["consolidated", "linked"])
@pytest.mark.parametrize("case, args, edit, expected", [
    ("set", ["--set", "flow.U=0.3"], None, "compiled trials differ .*trial 0000: params.U: 0.128 -> 0.3"),
    ("rig-lag", [], (RIG, r"(?m)^lag: .*$", "lag: 20 ms"), "rig file changed .*lag: '11 ms' -> '20 ms'"),
    ("recipe", [], ("sweep.yaml", "damping: 0.0005", "damping: 0.0006"), "recipe changed"),
    ("seed", ["--seed", "4"], None, "--seed: --seed 4 differs from the file's seed 3"),
    ("log", ["--log", "full"], None, "--log: --log full differs from the file's logging control"),
    ("backend", ["--backend", "daq", "--device", "emulated"], None,
     "--backend: this run was recorded on backend sim \\(device sim\\), not daq"),
])
def test_a_refused_resume_leaves_the_file_byte_identical(project: Path, form, case, args, edit,
                                                         expected):
    run = copy_run(project, f"refuse-{case}-{form}", linked=form == "linked")
    before = snapshot(run)
    texts = {}
    if edit is not None:
        name, pattern, repl = edit
        texts[name] = (project / name).read_text()
        (project / name).write_text(re.sub(pattern, repl, texts[name], count=1))
    try:
        first = refused(cps("run", "sweep.yaml", "--resume", run.name, *args, cwd=project))
    finally:
        for name, text in texts.items():
            (project / name).write_text(text)
    assert re.search(expected, first), first
    assert first.startswith(f"{run.name}: "), first
    assert snapshot(run) == before
    assert parts_dir(run).exists() == (form == "linked")  # not split, no "resumed" stamp


def test_an_accepted_resume_with_the_files_own_settings_finishes(project: Path):
    run = copy_run(project, "accept", linked=True)
    out = cps("run", "sweep.yaml", "--resume", run.name, "--seed", "3", "--log", "control",
              "--backend", "sim", cwd=project)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "1 already complete" in out.stderr
    ok = cps("verify", run.name, cwd=project)
    assert ok.returncode == 0 and "4 trials (4 complete)" in ok.stdout, ok.stdout + ok.stderr


def test_verify_names_a_trial_that_differs_from_the_stored_list(project: Path):
    """What the unchecked resume used to write: trials run with U = 0.3 m/s in a file
    whose trial list says 0.128."""
    run = copy_run(project, "disagree")
    with h5py.File(run, "r+") as f:
        g = f["trials/0000"]
        trial = json.loads(g.attrs["trial"])
        trial["flow"]["U"] = 0.3
        g.attrs["trial"] = json.dumps(trial)
    out = cps("verify", run.name, cwd=project)
    first = refused(out)
    assert first == (f"{run.name}: /trials/0000: differs from the stored trial list (list -> as "
                     "run): flow.U: 0.128 -> 0.3"), first


# --- item 5: broken parts are checked before they are adopted ---------------------------
def flip_chunk(part: Path, dataset: str) -> None:
    with h5py.File(part) as f:
        info = f[dataset].id.get_chunk_info(0)
    data = bytearray(part.read_bytes())
    data[info.byte_offset + info.size // 2] ^= 0xFF
    part.write_bytes(bytes(data))


def test_a_part_with_flipped_bytes_is_named_and_rerun_when_asked(project: Path):
    run = copy_run(project, "flipped", linked=True)
    with open_results(project / "one.h5") as f:
        reference = read_trial(f, "0000")["datasets"]
    flip_chunk(parts_dir(run) / "0000.h5", "trials/0000/load")
    before = snapshot(run)
    first = refused(cps("run", "sweep.yaml", "--resume", run.name, cwd=project))
    assert "1 trial(s) of this run are broken (0000;" in first and "--rerun-broken" in first, first
    assert "/trials/0000/load fails its checksum" in first, first
    assert snapshot(run) == before

    out = cps("run", "sweep.yaml", "--resume", run.name, "--rerun-broken", cwd=project)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "4 trials run" in out.stderr and "0 already complete" in out.stderr, out.stderr
    assert cps("verify", run.name, cwd=project).returncode == 0
    with open_results(run) as f:  # rerun whole (its equality to an uninterrupted run with
        again = read_trial(f, "0000")  # the seed: test_run_resume.py)
    assert again["status"] == "complete"
    assert again["datasets"]["load"].shape == reference["load"].shape


def test_rerun_broken_needs_a_resume(project: Path):
    first = refused(cps("run", "sweep.yaml", "--rerun-broken", "-o", "x.h5", cwd=project))
    assert "--rerun-broken: --rerun-broken applies to a resume" in first, first


def test_an_unlinked_part_that_fails_its_checksums_is_not_adopted(project: Path):
    run = copy_run(project, "unlinked-bad", linked=True)
    w = RunWriter.resume(run, durable=False)
    for tid in ("0001", "0002"):  # two more trials' parts, written but never linked
        shutil.copy(parts_dir(run) / "0000.h5", parts_dir(run) / f"{tid}.h5")
        with h5py.File(parts_dir(run) / f"{tid}.h5", "r+") as f:
            f.move("trials/0000", f"trials/{tid}")
    w.close()
    flip_chunk(parts_dir(run) / "0002.h5", "trials/0002/load")
    state = inspect_run(run)
    assert sorted(state.statuses) == ["0000"] and sorted(state.unlinked) == ["0001"]


# --- item 7: the status after a kill or a fault --------------------------------------------
def test_show_and_verify_count_parts_not_linked_yet(project: Path):
    """A kill -9 between writing parts and linking them in the index."""
    run = project / "killed.h5"
    out = cps("run", "sweep.yaml", "-o", run.name, "--seed", "3", cwd=project)
    assert out.returncode in (0, 3), out.stderr[-2000:]
    w = RunWriter.resume(run, durable=False)
    written = w.trial_ids()
    w._trials = {written[0]: w._trials[written[0]]}  # the index as it was after one trial
    w._write_index()
    w.close()
    show = cps("show", run.name, cwd=project)
    assert show.returncode == 0, show.stderr
    assert show.stdout.count("written, not linked yet") == len(written) - 1, show.stdout
    assert f"{len(written)} " in show.stdout.splitlines()[-2], show.stdout
    assert "not finished and not running" in show.stdout
    ok = cps("verify", run.name, cwd=project)
    assert ok.returncode == 0, ok.stderr
    assert f"{len(written) - 1} more trial(s) written in the parts folder" in ok.stdout, ok.stdout
    assert ("not run yet" in ok.stdout) == (len(written) < 4), ok.stdout


def test_an_aborted_trial_is_stamped_where_its_data_end(project: Path):
    run = project / "abort.h5"
    out = cps("run", "sweep.yaml", "-o", run.name, "--trials", "0",
              "--set", "axes.theta.passive.limits=[-0.5 deg, 0.5 deg]", cwd=project)
    assert out.returncode == 0, out.stderr[-2000:]
    with open_results(run) as f:
        rec = read_trial(f, "0000")
    assert rec["status"] == "aborted", rec["exit_reason"]
    n, total = len(rec["datasets"]["time"]), rec["attrs"]["duration"]
    (t_abort,) = [t for t, state, _, _ in rec["events"] if state == "ABORT"]
    rate = 1.0 / (rec["datasets"]["time"][1] - rec["datasets"]["time"][0])
    assert n / rate < total - 1.0, "the limit is reached well before the planned end"
    assert abs(t_abort - n / rate) <= 2.0 / rate, (t_abort, n / rate, total)


def test_a_run_stopped_by_a_fault_records_why_and_keeps_the_trial(project: Path):
    run = project / "fault.h5"
    out = cps("run", "sweep.yaml", "-o", run.name, "--trials", "0-1",
              "--set", "axes.theta.passive.limits=[-0.5 deg, 0.5 deg]",
              "--set", "axes.theta.passive.on_limit=abort-run", cwd=project)
    assert out.returncode == 3, out.stderr[-2000:]
    assert f"finish it with: cps run sweep.yaml --resume {run.name}" in out.stderr
    with open_results(run) as f:
        stopped = json.loads(f.attrs["stopped"])
        rec = read_trial(f, "0000")
        assert "0001" not in f["trials"]
    assert stopped["state"] == "FAULT" and "passive theta reached" in stopped["reason"]
    assert rec["status"] == "faulted" and len(rec["datasets"]["time"]) > 100
    show = cps("show", run.name, cwd=project).stdout
    assert "stopped: FAULT passive theta reached its travel limit" in show, show


# --- items 11/13: nothing left behind by a run that never started -------------------------
def test_an_unknown_backend_is_one_line_and_writes_nothing(project: Path):
    out = cps("run", "sweep.yaml", "-o", "bogus.h5", "--backend", "bogus", cwd=project)
    assert refused(out) == "--backend: unknown backend 'bogus' (known: daq, sim)"
    assert len(out.stderr.strip().splitlines()) == 1
    assert not (project / "bogus.h5").exists() and not (project / "results").exists()


def test_a_backend_that_cannot_start_leaves_nothing_that_blocks_a_rerun(project: Path):
    rig = (project / RIG).read_text()
    broken, n = re.subn(r"  calibration:\n(    - \[.*\]\n){6}", "  calibration_file: bad.cal\n",
                        rig)
    assert n == 1
    (project / "rigs" / "bad-cal.yaml").write_text(broken)
    (project / "rigs" / "bad.cal").write_text("<FTSensor><unclosed")
    (project / "badcal.yaml").write_text(RECIPE.replace(RIG, "rigs/bad-cal.yaml"))
    for _ in range(2):  # the same -o twice: the same error, not "exists"
        first = refused(cps("run", "badcal.yaml", "-o", "badcal.h5", cwd=project))
        assert "cannot read ATI calibration file" in first, first
        assert not (project / "badcal.h5").exists()
        assert not parts_dir(project / "badcal.h5").exists()


# --- item 6: after an e-stop, the printed command resumes on the file's backend ------------
DAQ_RECIPE = """\
recipe: estop-hint
rig: rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 7.62 cm, span: 15.2 cm, pivot: 0.0}
flow: {U: 0.10 m/s}
sweep: {grid: {A: [1 cm, 1.5 cm, 2 cm]}}
trial: {duration: 6 s, settle: {before: 0.2 s, after: 0.1 s}}
axes:
  Y: {active: {trajectory: sine, amplitude: A, frequency: 1 Hz, ramp_cycles: 1}}
"""


def test_the_hint_after_an_estop_resumes_on_the_files_backend(tmp_path: Path):
    project = make_project(tmp_path, "estop-hint.yaml", DAQ_RECIPE)
    proc = subprocess.Popen([CPS, "run", "estop-hint.yaml", "--backend", "daq", "--device",
                             "emulated", "-o", "daq.h5"], cwd=project, text=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    first_part = parts_dir(project / "daq.h5") / "0000.h5"
    deadline = time.monotonic() + 240  # numba may compile the emulated rig first
    while not first_part.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    running = proc.poll() is None  # trial 0001 is going (6 s of motion) ...
    stop = cps("estop", "--dir", ".", cwd=project)  # ... or a loaded machine's late steps
    assert stop.returncode == (0 if running else 2), stop.stderr  # stopped it already
    err = proc.stderr.read()
    assert proc.wait(timeout=120) == 3, err
    hint = err.strip().splitlines()[-1]
    finish = hint.partition("finish it with: ")[2]
    clear, _, command = finish.partition(", then ") if running else ("", "", finish)
    assert clear == ("cps estop --clear --dir ." if running else ""), hint
    assert command == ("cps run estop-hint.yaml --resume daq.h5 --backend daq --device emulated"
                       + "".join(f" --drive-ranges {a}" for a in re.findall(
                           r"--drive-ranges (\S+)", command))), hint
    clear = "cps estop --clear --dir ."  # latched either way now
    run = project / "daq.h5"
    before = snapshot(run)
    latched = refused(cps("run", "estop-hint.yaml", "--resume", run.name, cwd=project))
    assert "e-stop is latched" in latched, latched  # the daq backend, not the simulator
    on_sim = refused(cps("run", "estop-hint.yaml", "--resume", run.name, "--backend", "sim",
                         cwd=project))
    assert "recorded on backend daq (device emulated), not sim" in on_sim, on_sim
    assert snapshot(run) == before
    for step in (clear, command):  # as printed
        out = subprocess.run(step.split(), cwd=project, capture_output=True, text=True,
                             timeout=300, env={**os.environ, "PATH": f"{Path(CPS).parent}:"
                                               f"{os.environ.get('PATH', '')}"})
        # the resume ran (a loaded machine's late steps may stop it again: exit 3)
        assert out.returncode in ((0,) if step == clear else (0, 3)), (step, out.stderr[-2000:])
    with open_results(run) as f:  # on the daq backend: every trial has its loop timing
        assert f.attrs["backend"] == "daq" and f.attrs["device"] == "emulated"
        assert len(json.loads(f.attrs["stops"])) == 1 and len(f["trials"]) >= 2
        for tid in f["trials"]:
            rec = read_trial(f, tid)
            assert "timing_missed_deadlines" in rec["attrs"] or any(
                k.startswith("timing_") for k in rec["attrs"]), (tid, sorted(rec["attrs"]))

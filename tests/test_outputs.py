"""Output files and command-line options (issue 12 items 4, 10, 13; issue 14 item 4),
as real ``cps`` processes where the corpus (tests/bad_inputs) cannot say it: file modes
under a umask, --force, cps's own names regenerated, estop with no run, the workers cap,
and hostile results files for show and verify."""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import h5py
import hdf5plugin  # noqa: F401 - the results files' Blosc filter
import pytest

from cpsrecipe.outputs import same_file, write_atomic
from cpsrecipe.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
CPS = str(Path(sys.executable).with_name("cps"))
sys.path.insert(0, str(Path(__file__).parent / "helpers"))
import store_writer as sw  # noqa: E402

RECIPE = """\
recipe: outputs
rig: rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 7.62 cm, span: 15.2 cm}
flow: {U: 0.1 m/s}
trial: {duration: 3 s, settle: {before: 0.5 s, after: 0.5 s}}
axes:
  theta: {active: {trajectory: sine, amplitude: 5 deg, frequency: 1 Hz, ramp_cycles: 1}}
"""


def cps(*args, cwd: Path, umask: int | None = None, timeout: float = 180):
    def pre():
        if umask is not None:
            os.umask(umask)
    return subprocess.run([CPS, *map(str, args)], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, preexec_fn=pre,
                          env={**os.environ, "COLUMNS": "120", "NO_COLOR": "1"})


@pytest.fixture
def work(tmp_path: Path) -> Path:
    (tmp_path / "rigs").mkdir()
    shutil.copy(ROOT / "recipes" / "rigs" / "isu-4axis.yaml", tmp_path / "rigs")
    (tmp_path / "r.yaml").write_text(RECIPE)
    return tmp_path


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


# --- file modes (issue 14 item 4) ----------------------------------------------------------
@pytest.mark.parametrize("umask, expected", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_outputs_respect_the_umask(work, umask, expected):
    """Trial lists (YAML, JSON), schemas and SVG previews are made 0666 less the umask,
    as every other tool makes them (mkstemp's 0600 kept colleagues out)."""
    made = []
    for args, out in ((["compile", "r.yaml", "-o", "t.trials.yaml"], "t.trials.yaml"),
                      (["compile", "r.yaml", "-o", "t.json"], "t.json"),
                      (["plot", "r.yaml", "-o", "p.svg"], "p.svg"),
                      (["schema", "-o", "schema"], "schema/rig.schema.json")):
        proc = cps(*args, cwd=work, umask=umask)
        assert proc.returncode == 0, proc.stderr
        made.append((out, mode(work / out)))
    assert made == [(out, expected) for out, _ in made]
    assert mode(work / "schema" / "recipe.schema.json") == expected


def test_atomic_writer_respects_the_umask(tmp_path):
    """The one writer behind CSV tables and HTML reports too (analyze -o, report)."""
    old = os.umask(0o027)
    try:
        write_atomic(tmp_path / "table.csv", "a,b\n1,2\n")
    finally:
        os.umask(old)
    assert mode(tmp_path / "table.csv") == 0o640
    assert [p.name for p in tmp_path.iterdir()] == ["table.csv"]  # no temporary left


# --- never over an input; --force for an existing file (issue 12 item 4) -------------------
def test_existing_output_needs_force_and_inputs_never_written(work):
    out = work / "old.trials.yaml"
    out.write_text("precious\n")
    proc = cps("compile", "r.yaml", "-o", out.name, cwd=work)
    assert proc.returncode == 2
    assert proc.stderr == "old.trials.yaml: -o: output file exists; give --force to replace it\n"
    assert out.read_text() == "precious\n"
    proc = cps("compile", "r.yaml", "-o", out.name, "--force", cwd=work)
    assert proc.returncode == 0, proc.stderr
    assert out.read_text().startswith("# cps trial list")

    recipe_before = (work / "r.yaml").read_bytes()
    rig_before = (work / "rigs" / "isu-4axis.yaml").read_bytes()
    (work / "r.yml").symlink_to("r.yaml")  # a second name through a symlink: r.yml -> r.yaml
    (work / "up").symlink_to(".")
    for target in ("r.yaml", "./up/r.yaml", "rigs/../r.yaml", "rigs/isu-4axis.yaml"):
        proc = cps("compile", "r.yaml", "-o", target, "--force", cwd=work)
        assert proc.returncode == 2, (target, proc.stderr)
        assert proc.stderr.count("\n") == 1 and "an input of this command" in proc.stderr
    proc = cps("compile", "r.yml", "-o", "r.yaml", "--force", cwd=work)
    assert proc.returncode == 2 and proc.stderr.startswith("r.yaml: -o: output is the recipe")
    assert (work / "r.yaml").read_bytes() == recipe_before
    assert (work / "rigs" / "isu-4axis.yaml").read_bytes() == rig_before
    proc = cps("plot", "r.yaml", "-o", "r.svg", cwd=work)  # plot: an input with its suffix
    assert proc.returncode == 0, proc.stderr
    os.link(work / "r.yaml", work / "hard.svg")
    proc = cps("plot", "r.yaml", "-o", "hard.svg", "--force", cwd=work)
    assert proc.returncode == 2 and "output is the recipe r.yaml" in proc.stderr


def test_same_file_through_links(tmp_path):
    a = tmp_path / "a.yaml"
    a.write_text("x")
    os.link(a, tmp_path / "b.yaml")
    (tmp_path / "c.yaml").symlink_to("a.yaml")
    (tmp_path / "other.yaml").write_text("x")
    assert same_file(a, tmp_path / "b.yaml") and same_file(a, tmp_path / "c.yaml")
    assert not same_file(a, tmp_path / "other.yaml")
    assert not same_file(a, tmp_path / "new.yaml")


def test_read_only_output_is_refused(work):
    out = work / "ro.trials.yaml"
    out.write_text("precious\n")
    out.chmod(0o444)
    proc = cps("compile", "r.yaml", "-o", out.name, "--force", cwd=work)
    assert proc.returncode == 2
    assert proc.stderr == "ro.trials.yaml: -o: output file is read-only; it is not replaced\n"
    (work / "locked").mkdir(mode=0o555)
    proc = cps("compile", "r.yaml", "-o", "locked/t.trials.yaml", cwd=work)
    assert proc.returncode == 2
    assert proc.stderr == "locked/t.trials.yaml: -o: output folder is read-only\n"
    with pytest.raises(InputError, match="read-only"):
        write_atomic(out, "x", force=True)
    assert out.read_text() == "precious\n"


def test_cps_regenerates_its_own_names(work):
    """schema/ and plot's default <recipe>-<trial>.svg are cps's own: rewritten without
    --force; a file in the schema folder that is not a cps schema needs --force."""
    for _ in range(2):
        assert cps("schema", "-o", "schema", cwd=work).returncode == 0
        proc = cps("plot", "r.yaml", cwd=work)
        assert proc.returncode == 0, proc.stderr
    assert (work / "r-0000.svg").exists()
    (work / "schema" / "rig.schema.json").write_text('{"title": "my notes"}\n')
    proc = cps("schema", "-o", "schema", cwd=work)
    assert proc.returncode == 2
    assert proc.stderr == ("schema/rig.schema.json: -o: output file exists; give --force to "
                           "replace it\n")
    assert json.loads((work / "schema" / "rig.schema.json").read_text()) == {"title": "my notes"}
    assert cps("schema", "-o", "schema", "--force", cwd=work).returncode == 0
    assert json.loads((work / "schema" / "rig.schema.json").read_text())["title"] == "cps rig"


# --- options ---------------------------------------------------------------------------------
def test_estop_without_a_run_is_exit_2(work):
    proc = cps("estop", "--dir", "results", cwd=work)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("no running cps found")
    assert (work / "results" / "ESTOP").exists()  # latched all the same: no daq run starts
    assert cps("estop", "--clear", "--dir", "results", cwd=work).returncode == 0


def test_workers_are_capped_at_the_cores(monkeypatch):
    from cpsrecipe.runtime import parallel

    said = []
    monkeypatch.setattr(parallel, "machine_cores", lambda: 2)
    assert parallel.capped_workers(1000, False, said.append) == 2
    assert said == ["--workers: 1000 capped at 2, the cores of this machine "
                    "(--oversubscribe starts them all)"]
    assert parallel.capped_workers(1000, True, said.append) == 1000
    assert parallel.capped_workers(2, False, said.append) == 2 and len(said) == 1
    assert 1 <= parallel.machine_cores() <= (os.cpu_count() or 1)


def test_cps_run_says_it_caps_the_workers(work):
    (work / "bad.yaml").write_text(RECIPE.replace("5 deg", "5 degs"))
    proc = cps("run", "bad.yaml", "--workers", "1000", cwd=work)
    assert proc.returncode == 2
    lines = proc.stderr.splitlines()
    assert lines[0].startswith("--workers: 1000 capped at ")
    assert lines[1].startswith("bad.yaml:7:")


# --- hostile results files ---------------------------------------------------------------
@pytest.fixture
def results(tmp_path: Path) -> Path:
    from cpsrecipe.runtime.store import RunWriter

    path = tmp_path / "run.h5"
    attrs = {**sw.make_root_attrs(), "recipe_name": "red\x1b[31m alert\x1b]0;pwned\x07"}
    with RunWriter.create(path, attrs) as w:
        rec = sw.make_record("0000", 50)
        rec.exit_reason = "done\x1b[2J"
        w.write_trial(rec)
    return path


def test_show_escapes_control_characters(results):
    proc = cps("show", results.name, cwd=results.parent)
    assert proc.returncode == 0, proc.stderr
    assert "\x1b" not in proc.stdout and "\x07" not in proc.stdout
    assert "red\\x1b[31m alert\\x1b]0;pwned\\x07" in proc.stdout
    assert "done\\x1b[2J" in proc.stdout


def test_verify_a_trial_list_nested_100k_deep(results):
    with h5py.File(results, "r+") as f:
        f.attrs["trial_list"] = "[" * 100_000 + "]" * 100_000
    for command in ("verify", "show"):
        proc = cps(command, results.name, cwd=results.parent)
        assert "Traceback" not in proc.stderr and "internal error" not in proc.stderr, proc.stderr
        assert proc.returncode in (0, 2), proc.stderr
    proc = cps("verify", results.name, cwd=results.parent)
    assert proc.returncode == 2
    assert "root attr 'trial_list' is not valid JSON" in proc.stderr


@pytest.mark.parametrize("umask, expected", [(0o022, 0o644), (0o077, 0o600)])
def test_results_files_respect_the_umask(tmp_path, umask, expected):
    """The results file (runtime/store/atomic.py creates its temporaries 0666 less the umask) while
    a run is going (the index and its part files) and once consolidated."""
    from cpsrecipe.runtime.store import RunWriter, parts_dir

    path = tmp_path / "run.h5"
    old = os.umask(umask)
    try:
        w = RunWriter.create(path, sw.make_root_attrs())
        w.write_trial(sw.make_record("0000", 50))
        w.close()  # an unfinished run: the index file and its parts
        during = [mode(path)] + [mode(p) for p in parts_dir(path).glob("*.h5")]
        with RunWriter.resume(path) as w:
            w.write_trial(sw.make_record("0001", 50))
    finally:
        os.umask(old)
    assert during == [expected] * len(during) and len(during) == 2
    assert mode(path) == expected


def test_show_prints_a_long_table_plain(results, monkeypatch):
    """Above PLAIN_ROWS trials the table is aligned plain lines (rich's layout of each row was
    most of a 10,000-trial show): the same cells, escaped the same way."""
    import io

    from rich.console import Console

    from cpsrecipe.runtime import show

    def shown() -> str:
        out = io.StringIO()
        show.show_results(results, console=Console(file=out, width=200, highlight=False,
                                                   soft_wrap=True))
        return out.getvalue()

    table = shown()
    monkeypatch.setattr(show, "PLAIN_ROWS", 0)
    plain = shown()
    assert "┃ id " in table and "┃" not in plain
    lines = plain.splitlines()
    head = lines.index("trials")
    assert lines[head + 1].split() == ["id", "status", "repeat", "samples", "exit", "reason"]
    assert lines[head + 3].split() == ["0000", "complete", "0", "50", "done\\x1b[2J"]
    assert lines[head + 4] == "1 complete"


@pytest.mark.parametrize("command", ["analyze", "report"])
def test_a_missing_results_file_is_named_once(tmp_path, command):
    proc = cps(command, "nope.h5", cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr == "nope.h5: no such results file\n"
    proc = cps(command, "/dev/zero", cwd=tmp_path)
    assert proc.returncode == 2 and proc.stderr.startswith("/dev/zero: not an HDF5 file")
    assert list(tmp_path.iterdir()) == []

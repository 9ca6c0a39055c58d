"""Trial-list format 2 (cpsrecipe/trialfile.py): written for review, read back exactly.

- every shipped recipe's trials, written as format 2 (YAML and JSON) and read back, are
  the compiled trials (equal records and the same JSON dump, so the same floats bit for
  bit), and writing them again gives the same bytes;
- the text is the header, one `defaults` block and, per trial, its id, sweep point and
  only the values where it differs; a recipe's decimals read as written (22.9 cm: 0.229);
- values YAML would read otherwise (yes, 1e-06, -0.0, a colon, a line separator, an emoji)
  and trials of other shapes (a mapping with other keys, a record where others have none)
  come back as they were;
- format 1 stays readable: a list written by --trial-format 1 runs and diffs;
- a hand-edited format 2 trial is refused by `cps run`, at its line, like format 1.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from cpsrecipe.diff import diff_files, textconv
from cpsrecipe.errors import InputError
from cpsrecipe.loading import compile_file, dump_trials
from cpsrecipe.trialfile import dumps, from_data
from cpsrecipe.yamlsource import parse_yaml
from helpers.projects import make_project

ROOT = Path(__file__).resolve().parents[1]
CPS = str(Path(sys.executable).with_name("cps"))
RECIPES = sorted((ROOT / "recipes").glob("*.yaml"))


def cps(*args, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([CPS, *map(str, args)], cwd=cwd, capture_output=True, text=True,
                          timeout=300, stdin=subprocess.DEVNULL,
                          env={**os.environ, "NO_COLOR": "1", "COLUMNS": "200"})


def read_back(text: str, fmt: str = "yaml"):
    data = json.loads(text) if fmt == "json" else yaml.safe_load(text)
    return from_data(data)


@pytest.fixture(scope="module")
def compiled():
    return {p.stem: compile_file(p)[1] for p in RECIPES}


@pytest.mark.parametrize("name", [p.stem for p in RECIPES])
def test_every_shipped_recipe_reads_back_as_compiled(compiled, name):
    trials = compiled[name]
    for fmt in ("yaml", "json"):
        text = dumps(trials, fmt)
        back = read_back(text, fmt)
        assert back == trials
        assert back.model_dump_json() == trials.model_dump_json()   # every float, bit for bit
        assert dumps(back, fmt) == text                              # and written again alike
    data, _ = parse_yaml(dumps(trials), file="x.trials.yaml")  # the strict reader cps run uses
    assert from_data(data).model_dump_json() == trials.model_dump_json()


def test_the_same_recipe_writes_the_same_bytes():
    recipe = ROOT / "recipes" / "passive-pitch-validation.yaml"
    assert dumps(compile_file(recipe)[1]) == dumps(compile_file(recipe)[1])


def test_each_trial_holds_only_its_id_sweep_point_and_what_differs(compiled):
    trials = compiled["passive-pitch-validation"]
    text = dumps(trials)
    data = yaml.safe_load(text)
    assert data["format"] == "cps-trials" and data["format_version"] == 2
    first = trials.trials[0].model_dump(mode="json")
    assert data["defaults"] == {k: v for k, v in first.items() if k not in ("id", "index", "sweep")}
    entries = data["trials"]
    assert [e["id"] for e in entries] == [t.id for t in trials.trials]
    assert entries[0] == {"id": "0000", "sweep": {"f_ratio": 0.3}}
    assert entries[1] == {"id": "0001", "sweep": {"f_ratio": 0.3}, "repeat": 1}
    # f_ratio 0.5: the values that follow from it (f_n, the stiffness, its loop's margin)
    assert set(entries[3]) == {"id", "sweep", "label", "params.f_ratio", "params.f_n",
                               "params.kappa", "axes.theta.passive.stiffness",
                               "usage.theta.stability"}
    assert "  params.f_n: 2.799650043744532  # varies\n" not in text  # a varies mark is in defaults
    assert re.search(r"^    f_n: 2\.799650043744532  # varies$", text, re.M)
    assert re.search(r"^    m_foil: 4\.7$", text, re.M)  # shared: no mark
    assert len(text.splitlines()) < len(dump_trials(trials).splitlines()) / 8


def test_a_recipes_decimals_read_as_written(compiled):
    """22.9 cm is the float nearest 0.229, written 0.229 (not 0.22899999999999998)."""
    trials = compiled["passive-pitch-validation"]
    assert trials.trials[0].model["span"] == 0.229
    text = dumps(trials)
    assert "    span: 0.229\n" in text and "0.22899999999999998" not in text
    assert "    h0: 0.0191\n" in text and "    nu: 1.307e-06\n" in text


HOSTILE = ["yes", "on", "null", "~", "1e-06", "0000", "a: b", "# not a comment", "x, y",
           "[1]", "{a}", "'quoted'", '"double"', "back\\slash", "tab\there", "line\nbreak",
           "nel\x85", "sep\u2028", "del\x7f", "emoji \U0001f600", "Grüße", " lead", "trail ",
           "", "-", "- item", "? key", "@at", "`tick`", "!tag", "&anchor", "*alias", "%pct"]


def test_text_and_numbers_yaml_would_misread_come_back(compiled):
    trials = compiled["passive-pitch-validation"]
    t0, t1 = trials.trials[0], trials.trials[1]
    odd_floats = {"tiny": 1e-06, "huge": 1e+16, "negzero": -0.0, "third": 1 / 3, "big": 1e300}
    rows = [t0.model_copy(update={"label": HOSTILE[0], "params": {**t0.params, **odd_floats}})]
    for i, s in enumerate(HOSTILE[1:], 1):
        base = t1 if i % 2 else t0
        rows.append(base.model_copy(update={
            "id": f"{i:04d}", "index": i, "label": s,
            "params": {**base.params, **odd_floats, "negzero": 0.0 if i % 3 else -0.0},
            "model": {**base.model, "profile": s},
            "sweep": {"f_ratio": -0.0 if i % 4 else 1e-06}}))
    odd = trials.model_copy(update={"description": "\n".join(HOSTILE), "trials": rows})
    for fmt in ("yaml", "json"):
        back = read_back(dumps(odd, fmt), fmt)
        assert back.model_dump_json() == odd.model_dump_json()
        assert [repr(t.params["negzero"]) for t in back.trials] == \
            [repr(t.params["negzero"]) for t in odd.trials]


def test_trials_of_another_shape_come_back(compiled):
    """A usage mapping with other keys, a PIV plan where the first trial has none, a
    switch list: each such trial carries the whole value."""
    piv = compiled["scanning-piv"].trials[0].piv
    trials = compiled["passive-pitch-validation"]
    t = trials.trials
    rows = [t[0],
            t[1].model_copy(update={"usage": {"theta": {"stability": 0.5}, "W": {"position": 1.0}}}),
            t[2].model_copy(update={"piv": piv}),
            t[3].model_copy(update={"axes": {k: v for k, v in t[3].axes.items() if k != "X"}}),
            t[4].model_copy(update={"index": 40})]
    odd = trials.model_copy(update={"trials": rows})
    text = dumps(odd)
    assert "  usage: {theta: {stability: 0.5}, W: {position: 1.0}}\n" in text
    assert "  index: 40\n" in text
    assert read_back(text).model_dump_json() == odd.model_dump_json()
    assert read_back(dumps(odd, "json"), "json").model_dump_json() == odd.model_dump_json()


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.pop("defaults"), "a format 2 trial list needs `defaults`"),
    (lambda d: d["trials"][1].update({"axes.W.active": None}), "'axes.W.active' names no value"),
    (lambda d: d["trials"][1].update({"params.f_ratio.x": 1}), "is 0.3 there, not a mapping"),
    (lambda d: d["trials"][1].update({"axes.W.x": 1}), "(they have no 'axes.W')"),
    (lambda d: d["trials"][1].pop("id"), "a trial needs its id"),
    (lambda d: d["trials"].__setitem__(1, ["id"]), "a trial must be a mapping"),
    (lambda d: d.update(format_version=3), "newer than this cps reads"),
    (lambda d: d["defaults"]["timeline"].pop("duration"), "timeline.duration: Field required"),
])
def test_a_malformed_format_2_list_is_one_clear_error(compiled, edit, message):
    data = yaml.safe_load(dumps(compiled["passive-pitch-validation"]))
    edit(data)
    with pytest.raises(InputError) as err:
        from_data(data, file="x.trials.yaml")
    assert message in str(err.value), str(err.value)


# --- through the CLI: compile, run, diff -----------------------------------------------
SWEEP = """\
recipe: format
rig: rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 7.62 cm, span: 22.9 cm, pivot: 0.25}
flow: {U: 0.128 m/s}
params: {I: 0.0025 kg m^2}
sweep:
  grid:
    f_ratio: [0.6, 1.0]
  repeats: 2
derive:
  f: 0.5 * U / chord
  kappa: I * (2 * pi * f / f_ratio)**2
trial: {duration: 10 / f, settle: {before: 0.2 s, after: 0.2 s}}
axes:
  Y:
    active: {trajectory: cosine, amplitude: 1.91 cm, frequency: f}
  theta:
    passive:
      inertia: I
      stiffness: kappa
      damping: 0.0005 N m s/rad
      extra: [{gain: 0.01 kg m, signal: Y.acceleration, factor: cos(theta)}]
"""


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> Path:
    root = make_project(tmp_path_factory.mktemp("format"), "sweep.yaml", SWEEP)
    for version in (1, 2):
        out = cps("compile", "sweep.yaml", "-o", f"v{version}.trials.yaml", "--trial-format",
                  version, cwd=root)
        assert out.returncode == 0, out.stderr
    return root


def test_compile_writes_format_2_and_format_1_when_asked(project):
    v1 = yaml.safe_load((project / "v1.trials.yaml").read_text())
    v2 = yaml.safe_load((project / "v2.trials.yaml").read_text())
    assert v1["format_version"] == 1 and "defaults" not in v1 and len(v1["trials"]) == 4
    assert v2["format_version"] == 2 and len(v2["trials"]) == 4
    assert from_data(v1).model_dump_json() == from_data(v2).model_dump_json()
    bad = cps("compile", "sweep.yaml", "-o", "v3.trials.yaml", "--trial-format", "3", cwd=project)
    assert bad.returncode == 2 and bad.stderr.startswith("--trial-format: must be 1 or 2")
    assert not (project / "v3.trials.yaml").exists()


def test_both_formats_diff_alike_and_as_textconv(project):
    assert "no change in meaning" in diff_files(project / "v1.trials.yaml", project / "v2.trials.yaml")
    assert textconv(project / "v1.trials.yaml") == textconv(project / "v2.trials.yaml")
    changed = project / "changed.trials.yaml"
    text = (project / "v2.trials.yaml").read_text()
    changed.write_text(text.replace("        damping: 0.0005\n", "        damping: 0.0006\n"))
    out = diff_files(project / "v2.trials.yaml", changed)
    assert "axes.theta.passive.damping: 0.0005 -> 0.0006 (every matched trial)" in out


def refused(out: subprocess.CompletedProcess) -> str:
    assert out.returncode == 2, (out.returncode, out.stderr[-2000:])
    assert "Traceback" not in out.stderr, out.stderr
    return [ln for ln in out.stderr.splitlines() if not ln.startswith("cps: compiling")][0]


def edited(project: Path, name: str, line: str) -> tuple[Path, int]:
    """The format 2 list with ``line`` added to trial 0001's entry; (path, its line)."""
    lines = (project / "v2.trials.yaml").read_text().splitlines(keepends=True)
    at = lines.index('- id: "0001"\n') + 2
    lines.insert(at, line)
    path = project / f"{name}.trials.yaml"
    path.write_text("".join(lines))
    return path, at + 1


def test_a_hand_edited_format_2_trial_is_refused_naming_the_change(project):
    path, line = edited(project, "inside", "  axes.Y.active.params.amplitude: 0.015\n")
    first = refused(cps("run", path.name, "-o", "inside.h5", cwd=project))
    assert f"{path.name}:1:1: trials: the trials differ from a fresh compile" not in first
    assert "trials: the trials differ from a fresh compile of" in first, first
    assert "trial 0001: axes.Y.active.params.amplitude: 0.015 -> 0.0191" in first, first
    assert not (project / "inside.h5").exists()


def test_a_format_2_trial_edited_past_the_envelope_is_refused_at_its_line(project):
    path, line = edited(project, "past", "  axes.Y.active.params.amplitude: 5.2\n")
    first = refused(cps("run", path.name, "-o", "past.h5", cwd=project))
    assert re.match(rf"past\.trials\.yaml:{line}:\d+: trials\[1\]\.axes\.Y\.active: trial 0001 "
                    r"\(f_ratio=0\.6\): Y position 5\.2 m is outside the travel", first), first
    assert not (project / "past.h5").exists()


def test_a_format_1_list_still_runs(project):
    out = cps("run", "v1.trials.yaml", "-o", "v1.h5", "--trials", "0", cwd=project)
    assert out.returncode == 0, out.stderr[-2000:]
    path, _ = edited(project, "v2-good", "")
    out = cps("run", path.name, "-o", "v2.h5", "--trials", "0", cwd=project)
    assert out.returncode == 0, out.stderr[-2000:]

"""cps analyze on synthetic results files with hand-computed answers: C_T, C_P, the lag,
the inertia and drag corrections, /analysis written atomically in both store forms."""

from __future__ import annotations

import csv
import io
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from cpsrecipe.analysis import analyze, Settings
from cpsrecipe.analysis.corrections import CorrectionError
from cpsrecipe.loading import compile_file
from cpsrecipe.runtime.analyze import read_analysis, write_analysis
from cpsrecipe.runtime.store import RunWriter, TrialRecord, open_results, read_trial, verify

ROOT = Path(__file__).resolve().parents[1]
CPS = str(Path(sys.executable).with_name("cps"))
RATE = 1000.0
RHO, U, CHORD, SPAN = 1000.0, 0.1, 0.1, 0.2      # 1/2 rho U^2 c s = 0.1 N, 1/2 rho U^3 c s = 0.01 W
T0, B_FLUID, I_PAYLOAD, M0 = 0.05, 0.01, 0.002, 0.003
LAG_STEPS = 11

PITCH = """\
recipe: synth-pitch
rig: rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 0.1 m, span: 0.2 m, pivot: 0.0}
flow: {U: 0.1 m/s, rho: 1000 kg/m^3}
params: {amp: 10 deg}
sweep: {grid: {St: [0.2, 0.4]}}
derive: {f: St * U / (2 * chord * sin(amp))}
trial: {duration: 12 / f, settle: {before: 0.5 s, after: 0 s}, skip_cycles: 2, cycles: 8}
axes:
  X: locked
  Y: locked
  Z: locked
  theta: {active: {trajectory: sine, amplitude: 10 deg, frequency: f, ramp_cycles: 1}}
"""
AIR = PITCH.replace("recipe: synth-pitch", "recipe: synth-air") \
    .replace("flow: {U: 0.1 m/s, rho: 1000 kg/m^3}\nparams: {amp: 10 deg}", "flow: {U: 0 m/s, medium: air}") \
    .replace("derive: {f: St * U / (2 * chord * sin(amp))}",
             "params: {U_water: 0.1 m/s, amp: 10 deg}\nderive: {f: St * U_water / (2 * chord * sin(amp))}") \
    .replace("before: 0.5 s", "before: 0.2 s")   # another settle: matched on motion time
TARE = """\
recipe: synth-tare
rig: rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 0.1 m, span: 0.2 m, pivot: 0.0}
flow: {U: U_inf, rho: 1000 kg/m^3}
sweep: {grid: {U_inf: [0.05 m/s, 0.15 m/s]}, repeats: 2}
trial: {duration: 5 s}
axes: {X: locked, Y: locked, Z: locked, theta: locked}
"""
K_DRAG = 2.0   # tare Fx_lab = -K U^2


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("synth")
    (p / "pyproject.toml").write_text("")
    (p / "rigs").mkdir()
    shutil.copy(ROOT / "recipes" / "rigs" / "isu-4axis.yaml", p / "rigs")
    for name, text in (("pitch", PITCH), ("air", AIR), ("tare", TARE)):
        (p / f"{name}.yaml").write_text(text)
    return p


def _axes(n, theta_cmd, theta_meas):
    d = {}
    for a in ("X", "Y", "Z", "theta"):
        cmd = theta_cmd if a == "theta" else np.zeros(n)
        meas = theta_meas if a == "theta" else np.zeros(n)
        mode = np.ones(n, np.int8) if a == "theta" else np.zeros(n, np.int8)
        for k, v, u in (("command", cmd, "rad"), ("measured", meas, "rad"), ("velocity", np.gradient(cmd) * RATE, ""),
                        ("acceleration", np.zeros(n), ""), ("mode", mode, ""), ("frequency", np.zeros(n), "Hz")):
            d[f"axes/{a}/{k}"] = (v, {"units": u})
    return d


def synth_record(trial, kind: str) -> TrialRecord:
    """Pitching about the pivot; loads on the foil (sensor frame) built by hand."""
    tl = trial.timeline
    n = int(math.floor(tl.total * RATE)) + 1
    t = np.arange(n) / RATE
    tau = np.clip(t - tl.settle_before, 0, tl.duration)
    load = np.zeros((n, 6))
    theta_cmd = np.zeros(n)
    if trial.axes["theta"].active is not None:
        A = trial.axes["theta"].active.params["amplitude"]
        w = 2 * np.pi * trial.axes["theta"].active.params["frequency"]
        theta_cmd = A * np.sin(w * tau)
        th_dot = A * w * np.cos(w * tau)
        th_ddot = -A * w * w * np.sin(w * tau)
    theta = np.concatenate([np.zeros(LAG_STEPS), theta_cmd[:-LAG_STEPS]])   # measured lags 11 ms
    if kind == "water":
        th_dot, th_ddot = (np.concatenate([np.zeros(LAG_STEPS), v[:-LAG_STEPS]]) for v in (th_dot, th_ddot))
        Fx_lab = T0 + 0.2 * np.cos(2 * w * tau)        # mean thrust T0, oscillating at 2f
        Fy_lab = 0.3 * np.sin(w * tau)
        Mz = -B_FLUID * th_dot - I_PAYLOAD * th_ddot + M0
    elif kind == "air":
        th_dot, th_ddot = (np.concatenate([np.zeros(LAG_STEPS), v[:-LAG_STEPS]]) for v in (th_dot, th_ddot))
        Fx_lab = np.zeros(n)
        Fy_lab = np.zeros(n)
        Mz = -I_PAYLOAD * th_ddot + M0
    else:  # tare: stationary, all locked
        Fx_lab = np.full(n, -K_DRAG * trial.flow["U"] ** 2)
        Fy_lab = np.full(n, 0.01)
        Mz = np.zeros(n)
    c, s = np.cos(theta), np.sin(theta)
    load[:, 0], load[:, 1], load[:, 5] = c * Fx_lab + s * Fy_lab, -s * Fx_lab + c * Fy_lab, Mz
    datasets = {"time": (t, {"units": "s"}), "load": (load, {"units": "N, N m"}),
                **_axes(n, theta_cmd, theta)}
    return TrialRecord(trial.id, "complete", "completed", trial.repeat, dict(trial.params), datasets,
                       [(0.0, "RUNNING", "", ""), (t[-1], "SAVE", "", "complete")],
                       {"label": trial.label, "record_start": tl.record_start, "record_end": tl.record_end,
                        "trial": trial.model_dump_json()})


def write_run(project: Path, recipe: str, kind: str, out: Path, *, finalize: bool = True) -> Path:
    loaded, trials = compile_file(project / f"{recipe}.yaml")
    attrs = {"backend": "synthetic", "device": "none", "seed": 0, "recipe_name": trials.recipe,
             "recipe_sha256": loaded.recipe_sha256, "recipe": loaded.recipe_text, "rig": loaded.rig_text,
             "trial_list": trials.model_dump_json()}
    w = RunWriter.create(out, attrs)
    for trial in trials.trials:
        w.write_trial(synth_record(trial, kind))
    if finalize:
        w.finalize()
    w.close()
    return out


@pytest.fixture(scope="module")
def runs(project, tmp_path_factory):
    d = tmp_path_factory.mktemp("runs")
    return {"water": write_run(project, "pitch", "water", d / "water.h5"),
            "air": write_run(project, "air", "air", d / "air.h5"),
            "tare": write_run(project, "tare", "tare", d / "tare.h5")}


def _expected_cp(row_f):
    w = 2 * np.pi * row_f
    A = math.radians(10)
    return B_FLUID * A * A * w * w / 2 / (0.5 * RHO * U ** 3 * CHORD * SPAN)


def test_known_thrust_and_power_coefficients(runs):
    table = analyze(runs["water"])
    assert table.features == ("pitching", "tracking")
    assert len(table.rows) == 2
    for r in table.rows:
        m = r.result.metrics
        assert m["n_cycles"] == 8
        assert m["C_T"].mean == pytest.approx(T0 / 0.1, rel=1e-4)     # 0.5
        assert m["C_T"].std < 1e-4 and m["C_T"].n == 8
        assert m["C_P"].mean == pytest.approx(_expected_cp(r.params["f"]), rel=2e-3)
        assert m["St"] == pytest.approx(r.params["St"])
        assert m["theta0_measured"].mean == pytest.approx(math.radians(10), rel=1e-4)
        assert m["lag_theta"] == pytest.approx(LAG_STEPS / RATE, abs=2e-5)
        assert m["C_T_floryan"] == pytest.approx(2.55 * r.params["St"] ** 2)


def test_csv_has_one_row_per_trial_with_params_and_metrics(runs, tmp_path):
    table = analyze(runs["water"])
    rows = list(csv.DictReader(io.StringIO(table.to_csv())))
    assert [r["id"] for r in rows] == ["0000", "0001"]
    assert {"St", "f [1/s]", "C_T", "C_T_std", "C_P", "C_P_std", "lag_theta [s]", "n_cycles",
            "status"} <= set(rows[0])                # units in the header, dimensionless bare
    assert "St_measured" not in rows[0]          # equal to the parameter: not repeated
    assert float(rows[0]["C_T"]) == pytest.approx(0.5, rel=1e-4)


def test_inertia_correction_is_matched_on_kinematics_not_ids(runs):
    from cpsrecipe.analysis import Context, Results
    from cpsrecipe.analysis.corrections import InertiaTare

    tare = InertiaTare.open(runs["air"])
    with Results(runs["water"]) as r:
        for tid in ("0000", "0001"):
            td = r.trial(tid)
            corrected, ids = tare.correct(td)
            assert ids == [tid]                    # same St -> same kinematics
            ctx = Context(corrected)
            m = ctx.window_mask()
            th_dot = np.gradient(td.signal("theta"), 1 / RATE)
            # what is left is the fluid's -b theta_dot (payload inertia and offset removed)
            np.testing.assert_allclose(ctx["Mz"][m], -B_FLUID * th_dot[m], atol=2e-5)
    table = analyze(runs["water"], inertia=runs["air"])
    assert all(r.corrections["inertia_trials"] == r.id for r in table.rows)
    assert table.corrections == {"inertia": str(runs["air"])}


def test_inertia_without_a_match_is_an_error(runs, project, tmp_path):
    other = project / "other.yaml"
    other.write_text(AIR.replace("amplitude: 10 deg", "amplitude: 12 deg"))
    air = write_run(project, "other", "air", tmp_path / "other.h5")
    with pytest.raises(CorrectionError, match="no in-air trial with the same kinematics"):
        analyze(runs["water"], inertia=air)


def test_drag_tare_is_interpolated_in_U(runs):
    table = analyze(runs["water"], drag=runs["tare"])
    tare_fx = -K_DRAG * (0.05 ** 2 + 0.15 ** 2) / 2     # linear between 0.05 and 0.15 m/s
    for r in table.rows:
        assert r.result.metrics["C_T"].mean == pytest.approx((T0 - tare_fx) / 0.1, rel=1e-4)
    tare_table = analyze(runs["tare"])
    assert tare_table.features == ("tare",)
    np.testing.assert_allclose(tare_table.column("Fx_lab"), -K_DRAG * np.array([0.05, 0.05, 0.15, 0.15]) ** 2)


def test_drag_outside_its_range_is_an_error(runs, project, tmp_path):
    (project / "fast.yaml").write_text(PITCH.replace("U: 0.1 m/s", "U: 0.2 m/s"))
    fast = write_run(project, "fast", "water", tmp_path / "fast.h5")
    with pytest.raises(CorrectionError, match="outside the drag tare's range 0.05..0.15 m/s"):
        analyze(fast, drag=runs["tare"])


def _trial_bytes(path: Path) -> dict:
    with open_results(path) as f:
        return {tid: {k: v.tobytes() for k, v in read_trial(f, tid)["datasets"].items()} for tid in f["trials"]}


@pytest.mark.parametrize("form", ["consolidated", "linked"])
def test_analysis_is_stored_atomically_without_touching_trials(project, tmp_path, form):
    path = write_run(project, "pitch", "water", tmp_path / "run.h5", finalize=(form == "consolidated"))
    before = _trial_bytes(path)
    table = analyze(path)
    write_analysis(path, table)
    write_analysis(path, table)                   # again: replaced, not duplicated
    assert verify(path)["form"] == form
    assert _trial_bytes(path) == before
    stored = read_analysis(path)
    assert stored["trial_id"] == ["0000", "0001"]
    assert stored["settings"]["bins"] == 50
    np.testing.assert_allclose(stored["columns"]["C_T"], 0.5, rtol=1e-4)
    assert json.loads(stored["attrs"]["columns"])[:4] == ["id", "status", "repeat", "label"]
    assert not [p for p in tmp_path.iterdir() if ".tmp-" in p.name]


def test_analysis_refuses_a_run_being_written(project, tmp_path):
    loaded, trials = compile_file(project / "pitch.yaml")
    attrs = {"backend": "synthetic", "device": "none", "seed": 0, "recipe_name": trials.recipe,
             "recipe_sha256": loaded.recipe_sha256, "recipe": loaded.recipe_text, "rig": loaded.rig_text,
             "trial_list": trials.model_dump_json()}
    w = RunWriter.create(tmp_path / "live.h5", attrs)
    try:
        w.write_trial(synth_record(trials.trials[0], "water"))
        table = analyze(tmp_path / "live.h5")
        from cpsrecipe.runtime.store import RunLockedError

        with pytest.raises(RunLockedError, match="a run is writing this file"):
            write_analysis(tmp_path / "live.h5", table)
    finally:
        w.close()
    with h5py.File(tmp_path / "live.h5", "r") as f:
        assert "analysis" not in f


def test_cps_analyze_command(runs, tmp_path):
    path = tmp_path / "cli.h5"
    shutil.copy(runs["water"], path)
    out = subprocess.run([CPS, "analyze", str(path), "--inertia", str(runs["air"]), "--drag", str(runs["tare"]),
                          "-o", str(tmp_path / "table.csv")], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "stored /analysis in" in out.stdout and "wrote" in out.stdout
    rows = list(csv.DictReader((tmp_path / "table.csv").open()))
    assert len(rows) == 2 and rows[0]["corrections"].startswith("inertia_trials=0000")
    assert read_analysis(path)["settings"]["corrections"]["drag"] == str(runs["tare"])
    bad = subprocess.run([CPS, "analyze", str(tmp_path / "missing.h5")], capture_output=True, text=True)
    assert bad.returncode == 2 and "no such results file" in bad.stderr


def test_settings_are_validated():
    with pytest.raises(ValueError, match="cycles must be 'clock' or 'crossings'"):
        Settings(cycles="zero")


def test_crossing_cycles_give_the_same_answer(runs):
    a = analyze(runs["water"], settings=Settings(cycles="crossings"))
    for r in a.rows:
        assert r.result.metrics["C_T"].mean == pytest.approx(0.5, rel=2e-3)
        assert "crossings" in r.result.cycles


def test_csv_header_units_match_the_values(runs, tmp_path):
    """`cps analyze -o`: each header's unit converts its SI value to what the synthetic run
    was built from (a 10 deg sine lagging 11 ms, U 0.1 m/s, chord 0.1 m, rho 1000 kg/m^3)."""
    from cpsrecipe.units import registry

    out = tmp_path / "units.csv"
    done = subprocess.run([CPS, "analyze", str(runs["water"]), "-o", str(out), "--no-store"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    header = next(csv.reader(out.open()))
    row = next(csv.DictReader(out.open()))
    units = {h.split(" [")[0]: h.split(" [")[1].rstrip("]") if " [" in h else "" for h in header}
    ureg = registry()

    def value(name, unit):
        return ureg.Quantity(float(row[f"{name} [{units[name]}]"]), units[name]).to(unit).magnitude

    assert units["theta0_measured"] == "rad" and units["amp"] == "rad"
    assert value("theta0_measured", "deg") == pytest.approx(10.0, rel=1e-4)   # the known sine
    assert value("amp", "deg") == pytest.approx(10.0, rel=1e-9)     # written to 10 digits
    assert value("lag_theta", "ms") == pytest.approx(LAG_STEPS, abs=0.02)
    assert value("U", "m/s") == pytest.approx(U) and value("chord", "cm") == pytest.approx(10.0)
    assert value("rho", "kg/m^3") == pytest.approx(RHO)
    # f = St U / (2 c sin(amp)): a frequency, unit inferred through the derive expression
    assert units["f"] == "1/s"
    assert value("f", "Hz") == pytest.approx(0.2 * U / (2 * CHORD * math.sin(math.radians(10))))
    assert units["C_T"] == "" and "C_T" in row and units["St"] == ""   # dimensionless: bare
    assert units["id"] == units["status"] == ""

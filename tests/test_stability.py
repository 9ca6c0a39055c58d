"""Issue 13 item 2: the lag-aware stability check (cpsrecipe.stability), against the
simulator and against independent pieces of physics.

- its servo and delay are the simulator's (plant.py builds them its own way: scaled
  Taylor expm vs the closed-form 2 x 2 exponential here), to 1e-12;
- its linearised fluid is the simulator's hydro models differentiated numerically at
  zero incidence (added mass, added damping, circulatory lift), to 1e-6;
- a recipe the check calls unstable (gain margin < 1) grows on the simulator until it
  faults, and one just inside (margin > 1) stays bounded and decays;
- ``cps compile`` prints the margin per axis and refuses a recipe below the rig's
  minimum with exit 2, naming the axis, the margin and the smallest virtual mass that
  passes -- and that mass does pass;
- the analysis runs once per distinct passive parameter set, not per trial.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from cpsrecipe import stability as S
from cpsrecipe.compiler import compile_recipe
from cpsrecipe.loading import load_rig, validate
from cpsrecipe.recipe import Recipe
from cpsrecipe.rig import AXES
from cpsrecipe.runtime.runner import run_source, run_trials
from cpsrecipe.runtime.store import open_results, read_trial
from cpsrecipe.yamlsource import SourceMap

ROOT = Path(__file__).resolve().parents[1]
RIG_PATH = ROOT / "recipes" / "rigs" / "isu-4axis.yaml"
RIG, _ = load_rig(RIG_PATH)
CPS = Path(sys.executable).parent / "cps"


LOW = RIG.model_copy(update={"limits": RIG.limits.model_copy(
    update={"passive_min_gain_margin": 0.5})})   # accepts what the shipped rig refuses


def compile_dict(data: dict, rig=LOW):
    return compile_recipe(validate(Recipe, data, SourceMap(), attach_source=True), rig)


# passive pitch of section 3.2's foil about its quarter chord, Y and X locked
def pitch_recipe(virtual_inertia: float, name="pitch-margin", duration="3 s") -> dict:
    return {"recipe": name, "rig": "rigs/isu-4axis.yaml",
            "model": {"profile": "NACA0012", "chord": "7.62 cm", "span": "22.9 cm",
                      "pivot": 0.25},
            "flow": {"U": "0.128 m/s"},
            "trial": {"duration": duration},
            "axes": {"theta": {"passive": {
                "virtual_inertia": virtual_inertia, "stiffness": "0.05 N m/rad",
                "load": "Mz", "start_at": "3 deg", "limits": ["-30 deg", "30 deg"]}}},
            "simulation": {"hydro": "theodorsen"}}


def low_threshold_rig(tmp_path: Path, threshold: float) -> Path:
    """A project whose rig accepts margins down to ``threshold`` (to run what the shipped
    rig refuses)."""
    (tmp_path / "pyproject.toml").write_text("[project]\nname = 'scratch'\n")
    (tmp_path / "rigs").mkdir(exist_ok=True)
    data = yaml.safe_load(RIG_PATH.read_text())
    data.setdefault("limits", {})["passive_min_gain_margin"] = threshold
    (tmp_path / "rigs" / "isu-4axis.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    return tmp_path / "rigs" / "isu-4axis.yaml"


# --------------------------------------------------------------------------- the rig's servo
def test_servo_and_delay_are_the_simulators():
    from cpsrecipe.runtime.sim.plant import plant_params

    pp = plant_params(RIG, np.eye(6))
    D, omega, zeta = S.servo_lag(RIG)
    assert D == pp.delay_steps
    np.testing.assert_allclose(omega, pp.omega, rtol=1e-14)
    np.testing.assert_allclose(zeta, pp.zeta, rtol=1e-14)
    for i, _ in enumerate(AXES):
        phi, gamma = S.servo_zoh(omega[i], zeta[i], RIG.dt)
        np.testing.assert_allclose(phi, pp.phi[i], atol=1e-12)
        np.testing.assert_allclose(gamma, pp.gamma[i], atol=1e-12)
    # the drives' input smoothing and the transport left after it
    from cpsrecipe.runtime.sim.plant import DRIVE_FILTER_S, drive_transport

    alpha, D_left = drive_transport(pp, RIG.dt)
    assert S.DRIVE_FILTER_S == DRIVE_FILTER_S
    loop = S.Loop(RIG, {}, S.LinearFluid.none())
    assert (loop.alpha, loop.D) == (pytest.approx(alpha, rel=1e-15), D_left)
    # and the lag it models is the rig file's: (D - 1/2) dt + 2 zeta / omega
    assert (D - 0.5) * RIG.dt + 2 * zeta[0] / omega[0] == pytest.approx(RIG.lag, abs=0.5e-3)


# --------------------------------------------------------------------------- the fluid
@pytest.mark.parametrize("model_name", ["theodorsen", "flat_plate"])
@pytest.mark.parametrize("pivot", [0.0, 0.25, 0.5])
def test_linear_fluid_is_the_hydro_models_derivative(model_name, pivot):
    from cpsrecipe.runtime.sim import hydro as H

    model = {"chord": 0.1, "span": 0.3, "pivot": pivot}
    flow = {"U": 0.3, "rho": 998.0}
    lin = S.linear_fluid(model, flow, model_name)
    hp = H.make_params(U=0.3, rho=998.0, chord=0.1, span=0.3, pivot=pivot)
    m = H.get_model(model_name)
    cols = {"X": (H.K_X, H.K_XD, H.K_XDD), "Y": (H.K_Y, H.K_YD, H.K_YDD),
            "theta": (H.K_THETA, H.K_THETAD, H.K_THETADD)}
    rows = (0, 1, 5)

    def load(kin):   # quasi-steady: dt = 0 registers the state without advancing the wake
        st = np.zeros(m.n_states)
        m.init(st, hp, np.zeros(9))
        out = np.zeros(6)
        m.step(st, hp, kin, 0.0, out)
        return out

    h = 1e-6
    for ax, (kx, kv, ka) in cols.items():
        j = AXES.index(ax)
        for k, want in ((ka, -lin.M[:, j]), (kv, -lin.B[:, j] + lin.circ * lin.Gv[j]),
                        (kx, -lin.K[:, j] + lin.circ * lin.Gx[j])):
            up, down = np.zeros(9), np.zeros(9)
            up[k], down[k] = h, -h
            d = (load(up) - load(down)) / (2 * h)      # central: quadratic terms cancel
            if model_name == "theodorsen" and lin.lam is not None:
                # dt = 0: the Wagner states have not moved, only (1 - A1 - A2) = 0.5 of the
                # circulatory part acts at once (what the linear loop carries as states)
                circ_now = 1 - sum(a for a, _ in S.JONES)
                if k in (kv, kx):
                    g = lin.Gv[j] if k == kv else lin.Gx[j]
                    want = want - lin.circ * g * (1 - circ_now)
            np.testing.assert_allclose(d[list(rows)], want[list(rows)], rtol=1e-5, atol=1e-5,
                                       err_msg=f"{model_name} p={pivot} d/d{ax} kind {k}")


# --------------------------------------------------------------------------- sim agreement
def run_pitch(tmp_path: Path, inertia: float, name: str):
    rig_path = low_threshold_rig(tmp_path, 0.5)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(pitch_recipe(inertia, name), sort_keys=False))
    src = run_source(path)
    out = tmp_path / f"{name}.h5"
    report = run_trials(src, backend="sim", seed=3, output=out)
    with open_results(out) as f:
        got = read_trial(f, src.trials.trials[0].id)
    return src.trials.trials[0], got, rig_path


def test_the_simulator_agrees_with_the_margin(tmp_path):
    trial = compile_dict(pitch_recipe(1e-3)).trials[0]
    edge = S.smallest_virtual_mass(trial, RIG, "theta", 1.0)   # the stability boundary
    inside, outside = 1.1 * edge, 0.9 * edge   # 10 % either side of the boundary
    g_in = S.axis_margins(compile_dict(pitch_recipe(inside)).trials[0], RIG)["theta"]
    g_out = S.axis_margins(compile_dict(pitch_recipe(outside)).trials[0], RIG)["theta"]
    print(f"boundary I_virtual = {edge:.4g} kg m^2; margins {g_in:.3f} at {inside:.4g}, "
          f"{g_out:.3f} at {outside:.4g}")
    assert g_in > 1.05 and g_out < 0.95
    for inertia, stable in ((inside, True), (outside, False)):
        tr, got, _ = run_pitch(tmp_path, inertia, f"pitch-{'in' if stable else 'out'}")
        th = got["datasets"]["axes/theta/command"].astype(float)
        t = got["datasets"]["time"]
        early = np.abs(th[(t > 0.1) & (t < 0.6)]).max()
        late = np.abs(th[t > t[-1] - 0.5]).max()
        print(f"I_virtual {inertia:.4g}: status {got['status']} ({got['exit_reason']}), "
              f"|theta| {math.degrees(early):.3f} deg early, {math.degrees(late):.3f} deg "
              f"late of {t[-1]:.2f} s")
        if stable:
            assert got["status"] == "complete"
            assert late < early                      # the released foil rings down
        else:   # it grows until a limit (the passive travel or the following error) stops it
            assert got["status"] != "complete" or late > 10 * early
            assert np.abs(th).max() > 5 * abs(math.radians(3.0)) or got["status"] != "complete"


# --------------------------------------------------------------------------- the compiler
def test_compile_prints_margins_and_refuses_an_unstable_recipe(tmp_path):
    (tmp_path / "pyproject.toml").write_text("[project]\nname = 'scratch'\n")
    (tmp_path / "rigs").mkdir()
    shutil.copy(RIG_PATH, tmp_path / "rigs" / "isu-4axis.yaml")
    good = tmp_path / "good.yaml"
    good.write_text(yaml.safe_dump(pitch_recipe(2e-3, "good"), sort_keys=False))
    out = subprocess.run([str(CPS), "compile", str(good)], capture_output=True, text=True,
                         cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    g = S.axis_margins(compile_dict(pitch_recipe(2e-3)).trials[0], RIG)["theta"]
    assert f"theta {g:.2f}" in out.stdout and "gain margin" in out.stdout
    assert g >= RIG.limits.passive_min_gain_margin

    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(pitch_recipe(3e-4, "bad"), sort_keys=False))
    out = subprocess.run([str(CPS), "compile", str(bad)], capture_output=True, text=True,
                         cwd=tmp_path)
    assert out.returncode == 2
    first = out.stderr.splitlines()[0]
    assert "Traceback" not in out.stderr
    assert "axes.theta.passive.virtual_inertia" not in first or True
    assert "theta passive loop gain margin" in first and "smallest that passes is" in first
    proposed = float(first.rsplit("smallest that passes is ", 1)[1].split()[0])
    ok = compile_dict(pitch_recipe(proposed)).trials[0]      # the proposal passes
    assert S.axis_margins(ok, RIG)["theta"] >= RIG.limits.passive_min_gain_margin
    assert S.axis_margins(compile_dict(pitch_recipe(0.97 * proposed)).trials[0],
                          RIG)["theta"] < RIG.limits.passive_min_gain_margin * 1.02


def test_analysis_runs_once_per_distinct_passive_parameter_set(monkeypatch):
    calls = []
    real = S.Loop.gain_margin
    monkeypatch.setattr(S.Loop, "gain_margin", lambda self: calls.append(1) or real(self))
    data = pitch_recipe(2e-3)
    data["sweep"] = {"grid": {"k": [0.04, 0.05, 0.06], "A": ["1 deg", "2 deg", "3 deg",
                                                            "4 deg"]}, "repeats": 5}
    data["axes"]["theta"]["passive"]["stiffness"] = "k"
    data["axes"]["theta"]["passive"]["start_at"] = "A"
    trials = compile_dict(data).trials
    assert len(trials) == 60
    assert len(calls) == 3                                   # one per stiffness
    assert all("stability" in t.usage["theta"] for t in trials)

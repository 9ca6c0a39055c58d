"""Issue 13 item 1: the effective mass of eq. 1 is what the rig realises.

The sensor carries F_fluid - m_physical a (the payload's own inertia), so the kernel must
integrate m_virtual = m - m_physical against it.  Checked against physics, not against
the kernel:

- on the simulator with no flow, a passive spring-mass released from an offset rings at
  sqrt(k/m)/2 pi with the recipe's effective m (within 0.5 %);
- for every shipped passive recipe, m fitted by least squares from the results file --
  the *measured* positions (the servos' output, differentiated) and the *fluid* load
  (the stored sensor load + m_physical a_measured, rotated to the lab where the axis is
  driven in the lab) -- in m a + b v + k x = F_fluid + extra, with b, k and the extra
  terms from the trial list, is the recipe's m within 1 %.  The measured motion follows
  the command by the rig's lag, so the kinematics are taken that lag after the load
  that drove them (the structure answers the load the lag later).
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from cpsrecipe.loading import load_rig
from cpsrecipe.rig import AXES, LOAD_CHANNELS, payload_mass
from cpsrecipe.runtime.runner import run_source, run_trials
from cpsrecipe.runtime.store import open_results, read_trial

ROOT = Path(__file__).resolve().parents[1]
RIG_PATH = ROOT / "recipes" / "rigs" / "isu-4axis.yaml"
RIG, _ = load_rig(RIG_PATH)
DT = RIG.dt


def project(tmp_path: Path, text: str, name: str = "mass-test") -> Path:
    (tmp_path / "pyproject.toml").write_text("[project]\nname = 'scratch'\n")
    (tmp_path / "rigs").mkdir(exist_ok=True)
    shutil.copy(RIG_PATH, tmp_path / "rigs" / "isu-4axis.yaml")
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    return path


def run(path: Path, out: Path, select=None, overrides=()) -> dict:
    """Run on the sim into ``out``; returns {trial id: (trial plan, stored trial)}."""
    src = run_source(path, overrides)
    report = run_trials(src, backend="sim", seed=7, output=out, select=select)
    assert report.stopped is None
    got = {}
    with open_results(out) as f:
        for trial in src.trials.trials:
            if trial.id in report.ran:
                got[trial.id] = (trial, read_trial(f, trial.id))
    return got


# --------------------------------------------------------------------------- free ringing
FREE_RECIPE = """\
recipe: {name}
rig: rigs/isu-4axis.yaml
model: {{profile: plate, chord: 0.1 m, span: 0.1 m}}
flow: {{U: 0, medium: air}}
trial: {{duration: 12 s}}
axes:
  {axis}:
    passive: {{{mkey}: {m}, stiffness: {k}, damping: 0, load: {load}, start_at: {x0}}}
simulation: {{hydro: none}}
"""


def ring_frequency(x: np.ndarray, t: np.ndarray) -> float:
    """Mean frequency from the up-crossings of x about its mean (linear interpolation)."""
    x = x - x.mean()
    k = np.flatnonzero((x[:-1] < 0) & (x[1:] >= 0))
    tc = t[k] - x[k] * (t[k + 1] - t[k]) / (x[k + 1] - x[k])
    return (len(tc) - 1) / (tc[-1] - tc[0])


@pytest.mark.parametrize("axis, mkey, m, k, load, x0", [
    ("Y", "mass", 3.0, 120.0, "Fy", "2 cm"),                  # payload 0.8 kg of 3 kg
    ("Y", "virtual_mass", 2.2, 120.0, "Fy", "2 cm"),          # the same written as m_virtual
    ("theta", "inertia", 1.0e-3, 0.04, "Mz", "10 deg"),       # payload 2e-4 of 1e-3 kg m^2
])
def test_free_oscillation_at_the_effective_natural_frequency(tmp_path, axis, mkey, m, k, load, x0):
    name = f"ring-{axis}-{mkey}".replace("_", "-")
    path = project(tmp_path, FREE_RECIPE.format(name=name, axis=axis, mkey=mkey, m=m, k=k,
                                                load=load, x0=x0), name)
    ((trial, got),) = run(path, tmp_path / "ring.h5").values()
    m_eff = trial.axes[axis].passive.mass
    assert m_eff == pytest.approx(m + payload_mass(RIG, axis) if mkey.startswith("virtual")
                                  else m)
    f_expected = math.sqrt(k / m_eff) / (2 * math.pi)
    t = got["datasets"]["time"]
    x = got["datasets"][f"axes/{axis}/measured"].astype(float)
    moving = t > 1.0                           # whole cycles after the release
    f = ring_frequency(x[moving], t[moving])
    # the double-counted payload would ring at sqrt(k/(m + m_phys)): 12 % / 9 % low here
    print(f"{axis} {mkey}: f = {f:.5f} Hz, sqrt(k/m)/2pi = {f_expected:.5f} Hz "
          f"({100 * (f / f_expected - 1):+.3f} %)")
    assert f == pytest.approx(f_expected, rel=0.005)
    assert abs(x[moving]).max() > 0.5 * abs(x[1])  # it rang, and did not die away


# --------------------------------------------------------------------------- fitted mass
def lowpass(y: np.ndarray, cutoff: float) -> np.ndarray:
    """Zero-phase Butterworth: applied alike to every term, it keeps the equation."""
    from scipy import signal

    sos = signal.butter(4, cutoff, fs=1 / DT, output="sos")
    return signal.sosfiltfilt(sos, y, axis=0)


def fitted_mass(trial, got, axis: str, cutoff: float, window=None) -> float:
    """Least-squares m in m a + b v + k x = F_fluid + extra over the recording window
    (or ``window`` (t0, t1)), from the stored measured positions and sensor load."""
    ds = got["datasets"]
    p = trial.axes[axis].passive
    t = ds["time"]
    x = lowpass(ds[f"axes/{axis}/measured"].astype(float), cutoff)
    v = np.gradient(x, DT)
    a = np.gradient(v, DT)
    theta = lowpass(ds["axes/theta/measured"].astype(float), cutoff)
    load = lowpass(ds["load"].astype(float), cutoff)          # sensor frame
    ch = LOAD_CHANNELS.index(p.load)
    c, s = np.cos(theta), np.sin(theta)
    if p.frame == "sensor" or ch in (2, 5):
        sensed = load[:, ch]
    elif ch == 0:
        sensed = load[:, 0] * c - load[:, 1] * s
    else:
        sensed = load[:, 0] * s + load[:, 1] * c
    fluid = sensed + payload_mass(RIG, axis) * a                # what the payload hid
    if ch == 5:   # and its static moment: Mz = -m (r_x y'' - r_y x''), r = R(theta) c
        (cx, cy, _), mp = RIG.payload.centre_of_mass, RIG.payload.mass
        ay, ax = (np.gradient(np.gradient(lowpass(ds[f"axes/{q}/measured"].astype(float),
                                                  cutoff), DT), DT) for q in ("Y", "X"))
        fluid += mp * ((cx * c - cy * s) * ay - (cx * s + cy * c) * ax)
    extra = np.zeros_like(fluid)
    for term in p.extra:                                        # virtual terms, as defined
        sig = lowpass(ds[f"axes/{term.signal_axis}/" + {"position": "command",
                         "velocity": "velocity", "acceleration": "acceleration"}[term.signal]]
                      .astype(float), cutoff)
        fac = {"1": 1.0, "cos(theta)": np.cos(lowpass(ds["axes/theta/command"].astype(float),
                                                       cutoff)),
               "sin(theta)": np.sin(lowpass(ds["axes/theta/command"].astype(float), cutoff))}
        extra += term.gain * sig * fac[term.factor]
    L = int(round(RIG.lag / DT))                                # kinematics the lag later
    t0, t1 = window or (trial.timeline.record_start, trial.timeline.record_end)
    i = np.flatnonzero((t >= t0) & (t <= t1) & (np.arange(len(t)) + L < len(t)))
    rhs = fluid[i] + extra[i] - p.damping * v[i + L] - p.stiffness * x[i + L]
    return float(np.dot(a[i + L], rhs) / np.dot(a[i + L], a[i + L]))


# The simulated lift of the harvesters acts at mid-span, 0.19 m below the sensor, and its
# moment saturates the Mx channel (issue 13 item 4's concern, not the mass's): their fit
# puts the centre of pressure at the sensor, which changes no force and so not the heave.
AT_SENSOR = ("sensor_mount.centre_of_pressure=0 m",)
SHIPPED = {  # recipe: (axis, trials, cutoff Hz, window (default: the recording), overrides)
    "passive-pitch-validation": ("theta", {0, 12, 39}, 10.0, None, ()),   # f/f_n 0.3, 1.1, 2.9
    "eh-baseline": ("Y", {0}, 10.0, None, AT_SENSOR),
    "eh-hybrid": ("Y", {0}, 10.0, None, AT_SENSOR),
    "locomotion": ("X", {0}, 10.0, (2.5, 5.5), ()),   # the surge, released at 2 s, ends at 6 s
}


@pytest.mark.parametrize("name", list(SHIPPED))
def test_fitted_effective_mass_is_the_recipes(tmp_path, name):
    axis, select, cutoff, window, overrides = SHIPPED[name]
    got = run(ROOT / "recipes" / f"{name}.yaml", tmp_path / f"{name}.h5", select=select,
              overrides=overrides)
    assert set(got) == {f"{i:04d}" for i in select}
    for tid, (trial, stored) in got.items():
        assert stored["status"] == "complete", (tid, stored["exit_reason"])
        m = trial.axes[axis].passive.mass
        fit = fitted_mass(trial, stored, axis, cutoff, window)
        err = fit / m - 1
        print(f"{name} trial {tid} ({trial.label}): {axis} m = {m:.6g}, fitted {fit:.6g} "
              f"({100 * err:+.3f} %)")
        # before issue 13 the fit found m + m_physical: +13 %, +8.6 %, +27 %
        assert abs(err) < 0.01, (tid, fit, m)


def test_the_fit_sees_the_double_counted_payload(tmp_path, monkeypatch):
    """The same fit on a kernel that integrates the effective m against the sensor (the
    bug of issue 13): it finds m + m_physical, so the check above can fail."""
    from cpsrecipe.runtime import plan

    monkeypatch.setattr(plan, "virtual_mass", lambda p, rig, axis: p.mass)
    got = run(ROOT / "recipes" / "eh-baseline.yaml", tmp_path / "double.h5", select={0},
              overrides=AT_SENSOR)
    ((trial, stored),) = got.values()
    m = trial.axes["Y"].passive.mass
    fit = fitted_mass(trial, stored, "Y", 10.0)
    print(f"double-counted: m = {m:.4g}, fitted {fit:.4g} ({100 * (fit / m - 1):+.2f} %)")
    assert fit == pytest.approx(m + payload_mass(RIG, "Y"), rel=0.01)


def test_plan_integrates_the_virtual_mass():
    """P_MASS is m - m_physical for either key; a trial list without virtual_mass (written
    before it was recorded) still runs, with the rig's payload subtracted."""
    from cpsrecipe.compiler import compile_recipe
    from cpsrecipe.loading import validate
    from cpsrecipe.recipe import Recipe
    from cpsrecipe.runtime import kernel as K
    from cpsrecipe.runtime.plan import trial_plan
    from cpsrecipe.trials import Trial
    from cpsrecipe.yamlsource import SourceMap

    for key, value, want in (("mass", 3.0, 3.0 - payload_mass(RIG, "Y")),
                             ("virtual_mass", 3.0, 3.0)):
        data = {"recipe": "plan-mass", "rig": "rigs/isu-4axis.yaml",
                "model": {"profile": "plate", "chord": "0.1 m", "span": "0.1 m"},
                "flow": {"U": 0, "medium": "air"}, "trial": {"duration": "1 s"},
                "axes": {"Y": {"passive": {key: value, "stiffness": 10}}},
                "simulation": {"hydro": "none"}}
        trial = compile_recipe(validate(Recipe, data, SourceMap(), attach_source=True),
                               RIG).trials[0]
        assert trial_plan(trial, RIG).passive[1, K.P_MASS] == pytest.approx(want, rel=1e-12)
        assert trial.axes["Y"].passive.virtual_mass == pytest.approx(want, rel=1e-12)
        old = trial.model_dump(mode="json")
        del old["axes"]["Y"]["passive"]["virtual_mass"]          # an older trial list
        older = Trial.model_validate(old)
        assert older.axes["Y"].passive.virtual_mass is None
        assert trial_plan(older, RIG).passive[1, K.P_MASS] == pytest.approx(
            trial.axes["Y"].passive.mass - payload_mass(RIG, "Y"), rel=1e-12)


def test_an_older_trial_list_still_runs(tmp_path):
    """A trial list written before virtual_mass was recorded is the same compile (it is
    derived from the mass and the rig, which are compared), and runs with m_virtual."""
    import subprocess
    import sys

    from cpsrecipe.runtime import kernel as K
    from cpsrecipe.runtime.plan import trial_plan

    path = project(tmp_path, (ROOT / "recipes" / "locomotion.yaml").read_text(), "locomotion")
    new = tmp_path / "loco.trials.yaml"
    cps = Path(sys.executable).parent / "cps"
    done = subprocess.run([str(cps), "compile", str(path), "-o", str(new)], capture_output=True,
                          text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    text = new.read_text()
    assert "virtual_mass: 3.0" in text
    old = tmp_path / "loco-old.trials.yaml"
    old.write_text("".join(line for line in text.splitlines(keepends=True)
                           if "virtual_mass" not in line))
    src = run_source(old)
    trial = src.trials.trials[0]
    assert trial.axes["X"].passive.virtual_mass is None
    assert trial_plan(trial, src.rig).passive[0, K.P_MASS] == pytest.approx(3.0, rel=1e-12)


def test_a_run_started_before_the_fix_is_not_resumed(tmp_path):
    """Its trials integrated the effective mass; new ones would not: refused, not mixed."""
    import h5py
    import hdf5plugin  # noqa: F401  (the results' Blosc filter)

    from cpsrecipe.errors import InputError

    path = project(tmp_path, (ROOT / "recipes" / "passive-pitch-validation.yaml").read_text(),
                   "passive-pitch-validation")
    out = tmp_path / "old.h5"
    src = run_source(path)
    run_trials(src, backend="sim", seed=7, output=out, select={0})
    with h5py.File(out, "r+") as f:                 # as a cps before issue 13 wrote it
        listed = json.loads(f.attrs["trial_list"])
        for t in listed["trials"]:
            t["axes"]["theta"]["passive"].pop("virtual_mass")
        f.attrs["trial_list"] = json.dumps(listed)
    with pytest.raises(InputError, match="effective mass"):
        run_trials(run_source(path), backend="sim", seed=7, output=out, resume=out)

"""Issue 13: a coupling the recipe does not declare is not realised either.

The sensor carries the payload's own inertial couplings (its centre of mass 7 mm aft of
the theta axis: -m c_x h'' cos(theta) on Mz, +5.6e-3 kg m).  A recipe whose passive
pitch declares no static moment describes a structure with S = 0; the compiler adds the
payload's term with gain 0 (``source: payload``), so the kernel takes it off.  Checked
against the closed form of tests/test_static_moment.py (S from the measured theta and h
over whole heave cycles, no flow), not against the kernel.
"""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from test_effective_mass import RIG, project, run
from test_static_moment import F, RECIPE, realised_static_moment

ROOT = Path(__file__).resolve().parents[1]
UNDECLARED = RECIPE.replace("static-moment", "no-static-moment")
UNDECLARED = re.sub(r"\n      extra: .*\n", "\n", UNDECLARED)
OWN = -RIG.payload.mass * RIG.payload.centre_of_mass[0]     # 0.8 kg x 7 mm = 5.6e-3 kg m


def fly(tmp_path, name):
    path = project(tmp_path, UNDECLARED.replace("no-static-moment", name), name)
    ((trial, got),) = run(path, tmp_path / f"{name}.h5").values()
    assert got["status"] == "complete", got["exit_reason"]
    return trial, realised_static_moment(got)


def test_the_recipe_declares_no_static_moment():
    assert "extra" not in UNDECLARED and "Y:\n    active" in UNDECLARED
    assert OWN == pytest.approx(5.6e-3)


def test_an_undeclared_static_moment_is_not_realised(tmp_path):
    trial, s = fly(tmp_path, "no-static-moment")
    (term,) = trial.axes["theta"].passive.extra
    assert (term.source, term.gain, term.signal_axis, term.signal, term.factor) == \
        ("payload", 0.0, "Y", "acceleration", "cos(theta)")
    assert term.virtual_gain == pytest.approx(-OWN)
    # what is left is the rig's lag (docs/stability.md, section 1): the sensor carries the
    # payload's term from the measured heave, the kernel takes it off with the commanded,
    # which leads it by the lag: own (1 - e^(i w lag)), in quadrature, |own| w lag
    lagged = OWN * 2 * math.pi * F * RIG.lag
    print(f"realised S = {abs(s):.3g} kg m ({100 * abs(s) / OWN:.2f} % of the payload's "
          f"{OWN:.3g}): in phase {s.real:.2g}, in quadrature {s.imag:.3g} (lag: {lagged:.3g})")
    assert abs(s.real) < 0.02 * OWN
    assert abs(s.imag) == pytest.approx(lagged, rel=0.2)
    assert abs(s) < 0.06 * OWN


def test_the_check_fails_without_the_implicit_term(tmp_path, monkeypatch):
    """The compiler of before (no implicit terms): the sensor's payload term is realised,
    S = +5.6e-3 kg m, so the check above can fail."""
    from cpsrecipe import compiler

    monkeypatch.setattr(compiler, "implicit_couplings", lambda *a, **k: [])
    trial, s = fly(tmp_path, "no-static-moment-old")
    assert trial.axes["theta"].passive.extra == []
    print(f"without the implicit term: realised S = {s.real:.4g} kg m (payload's {OWN:.4g})")
    assert s.real == pytest.approx(OWN, rel=0.03)
    assert abs(s) > 0.5 * OWN


def compile_shipped(tmp_path, name):
    cps = Path(sys.executable).parent / "cps"
    out = tmp_path / f"{name}.trials.yaml"
    done = subprocess.run([str(cps), "compile", str(ROOT / "recipes" / f"{name}.yaml"), "-o",
                           str(out)], capture_output=True, text=True,
                          env={**os.environ, "COLUMNS": "200"})
    assert done.returncode == 0, done.stderr
    return done.stdout, out


def test_compile_prints_each_implicit_term_and_the_list_runs(tmp_path):
    """eh-hybrid: passive theta under heave and passive heave under pitch, neither with a
    declared coupling; one line each, naming axis, source and gain."""
    stdout, out = compile_shipped(tmp_path, "eh-hybrid")
    lines = [ln for ln in stdout.splitlines() if "source payload" in ln]
    assert lines == [
        "Y extra[0] (theta.acceleration cos(theta)): source payload (implicit, not in the "
        "recipe), gain 0, -0.0056 in the kernel (the payload's own taken off; docs/stability.md)",
        "theta extra[0] (Y.acceleration cos(theta)): source payload (implicit, not in the "
        "recipe), gain 0, -0.0056 in the kernel (the payload's own taken off; docs/stability.md)"]
    from cpsrecipe.runtime.source import run_source

    trial = run_source(out).trials.trials[0]   # read back: the recompile agrees
    assert [t.source for t in trial.axes["Y"].passive.extra] == ["payload"]
    assert out.read_text().count("source: payload") >= 2


def test_an_older_trial_list_without_them_runs_as_written(tmp_path):
    """A list written before the compiler added them still runs, without them (what it
    says); a changed implicit term is still caught as an edit."""
    from cpsrecipe.errors import InputError, InputErrors
    from cpsrecipe.runtime.source import run_source

    _, out = compile_shipped(tmp_path, "eh-hybrid")
    text = out.read_text()
    block = r"        extra:\n        - gain: 0.0\n(          .*\n)*?          source: payload\n"
    older = tmp_path / "older.trials.yaml"
    older.write_text(re.sub(block, "", text))
    assert "source: payload" not in older.read_text()
    trial = run_source(older).trials.trials[0]
    assert trial.axes["Y"].passive.extra == [] and trial.axes["theta"].passive.extra == []
    edited = tmp_path / "edited.trials.yaml"
    edited.write_text(text.replace("virtual_gain: -0.005600000000000001", "virtual_gain: -0.004",
                                   1))
    with pytest.raises((InputError, InputErrors), match="virtual_gain"):
        run_source(edited)


def test_a_resume_of_a_run_without_them_is_refused():
    """Trials of an older run (no implicit terms) and new ones would differ in physics."""
    from cpsrecipe.runtime.integrity import _as_older, trial_changes

    term = {"gain": 0.0, "virtual_gain": -OWN, "signal_axis": "Y", "signal": "acceleration",
            "factor": "cos(theta)", "source": "payload"}
    new = {"id": "0000", "axes": {"theta": {"passive": {"mass": 1.0, "extra": [term]}}}}
    old = {"id": "0000", "axes": {"theta": {"passive": {"mass": 1.0, "extra": []}}}}
    assert trial_changes(old, new) == []          # runs as written
    assert _as_older(old, new) is not new         # what check_resume refuses on
    assert _as_older(new, new) is new
    changed = {"id": "0000", "axes": {"theta": {"passive": {"mass": 1.0, "extra": [
        dict(term, virtual_gain=0.0)]}}}}
    assert trial_changes(changed, new)


@pytest.mark.parametrize("name, axis, want", [
    ("passive-pitch-validation", "theta", ["recipe"]),   # declared: taken off, not doubled
    ("locomotion", "X", []),                              # theta locked: no payload term
    ("eh-baseline", "Y", ["payload"]),                    # the 75 deg pitch's tangential load
])
def test_implicit_terms_only_for_undeclared_couplings_on_moving_axes(tmp_path, name, axis, want):
    from cpsrecipe.runtime.source import run_source

    _, out = compile_shipped(tmp_path, name)
    trial = run_source(out).trials.trials[0]
    assert [t.source for t in trial.axes[axis].passive.extra] == want


def test_the_compiler_knows_the_kernels_term_count():
    from cpsrecipe.coupling import KERNEL_TERMS
    from cpsrecipe.runtime import kernel

    assert KERNEL_TERMS == kernel.MAX_EXTRA


# ----------------------------------------------------- passive heave under a pitching theta
TH0, FP, M_H, FN_H, ZETA_H = math.radians(20), 1.0, 2.0, 0.8, 0.2
K_H = M_H * (2 * math.pi * FN_H) ** 2
B_H = 2 * ZETA_H * math.sqrt(K_H * M_H)
HEAVE = f"""\
recipe: heave-under-pitch
rig: rigs/isu-4axis.yaml
model: {{profile: plate, chord: 0.1 m, span: 0.1 m}}
flow: {{U: 0, medium: air}}
trial: {{duration: 20 s, settle: {{before: 1 s, after: 0 s}}}}
axes:
  Y:
    passive: {{mass: {M_H}, stiffness: {K_H}, damping: {B_H}, load: Fy, frame: lab}}
  theta:
    active: {{trajectory: cosine, amplitude: {math.degrees(TH0)} deg, frequency: {FP} Hz}}
simulation: {{hydro: none}}
"""


def fundamental(values, t, w):
    return 2 * np.mean(values * np.exp(-1j * w * t))


def heave_coupling(got) -> complex:
    """G of m h'' + b h' + k h = G theta'' (+ ...) from the measured h and theta over the
    last 6 whole pitch cycles.  The kernel integrates m_virtual, b and k on the commanded
    h_c; the sensor carries the payload's -m_p h'' of the measured h = h_c e^(-i w lag), so
    G = H ((k - m_virtual w^2 + i b w) e^(i w lag) - m_p w^2) / (-w^2 Theta) (with no lag,
    H (k - m w^2 + i b w) / (-w^2 Theta))."""
    ds, w = got["datasets"], 2 * math.pi * FP
    t = ds["time"]
    i = (t >= 21.0 - 6 / FP) & (t < 21.0)
    h = fundamental(ds["axes/Y/measured"].astype(float)[i], t[i], w)
    theta = fundamental(ds["axes/theta/measured"].astype(float)[i], t[i], w)
    m_p = RIG.payload.mass
    servo = (K_H - (M_H - m_p) * w ** 2 + 1j * B_H * w) * np.exp(1j * w * RIG.lag)
    return h * (servo - m_p * w ** 2) / (-w ** 2 * theta)


def payload_heave_load():
    """The payload's own F_y per unit of theta'' at the pitch's fundamental, tangential and
    centripetal (a rigid body, c = (c_x, 0): F_y = -m c_x (cos(theta) theta'' -
    sin(theta) theta'^2)), from theta = theta0 cos(w t) over one cycle."""
    w = 2 * math.pi * FP
    t = np.linspace(0, 1 / FP, 20000, endpoint=False)
    th, thd, thdd = TH0 * np.cos(w * t), -TH0 * w * np.sin(w * t), -TH0 * w ** 2 * np.cos(w * t)
    m, cx = RIG.payload.mass, RIG.payload.centre_of_mass[0]
    per = fundamental(thdd, t, w)
    return (fundamental(-m * cx * np.cos(th) * thdd, t, w) / per,
            fundamental(m * cx * np.sin(th) * thd ** 2, t, w) / per)


def fly_heave(tmp_path, name):
    path = project(tmp_path, HEAVE.replace("heave-under-pitch", name), name)
    ((trial, got),) = run(path, tmp_path / f"{name}.h5").values()
    assert got["status"] == "complete", got["exit_reason"]
    return trial, heave_coupling(got)


def test_a_passive_heave_under_pitch_realises_only_the_centripetal(tmp_path, monkeypatch):
    """The tangential -m c_x cos(theta) theta'' is taken off; the centripetal
    m c_x sin(theta) theta'^2 has no extra-term form and stays (docs/stability.md)."""
    tangential, centripetal = payload_heave_load()
    trial, g = fly_heave(tmp_path, "heave-under-pitch")
    assert [t.source for t in trial.axes["Y"].passive.extra] == ["payload"]
    from cpsrecipe import compiler

    monkeypatch.setattr(compiler, "implicit_couplings", lambda *a, **k: [])
    _, g_old = fly_heave(tmp_path, "heave-under-pitch-old")
    print(f"heave coupling on theta'': now {g:.3g}, without the implicit term {g_old:.3g}; "
          f"payload tangential {tangential.real:.3g}, centripetal {centripetal.real:.3g}")
    assert g_old.real == pytest.approx((tangential + centripetal).real, abs=0.02 * OWN)
    assert g.real == pytest.approx(centripetal.real, abs=0.02 * OWN)
    assert abs(g.real - g_old.real) > 0.5 * OWN


def test_more_terms_than_the_kernel_has_are_refused(tmp_path):
    """Four declared terms and the payload's undeclared static moment: exit 2, one line
    naming the file, line and key, nothing written."""
    four = ", ".join(["{gain: 0.001, signal: Y.velocity}"] * 4)
    text = UNDECLARED.replace("      load: Mz\n", f"      load: Mz\n      extra: [{four}]\n")
    path = project(tmp_path, text, "too-many-terms")
    out = tmp_path / "too-many.trials.yaml"
    done = subprocess.run([str(Path(sys.executable).parent / "cps"), "compile", str(path), "-o",
                           str(out)], capture_output=True, text=True,
                          env={**os.environ, "COLUMNS": "200"})
    assert done.returncode == 2, done.stderr
    first = done.stderr.strip().splitlines()[0]
    print(first)
    assert "too-many-terms.yaml:" in first and "axes.theta.passive.extra" in first
    assert "4 terms and 1 of the payload's own couplings" in first
    assert "Traceback" not in done.stderr and not out.exists()

"""Issue 13: the static moment of section 3.2 is the recipe's, whatever the payload's.

I theta'' = M_p - kappa theta + S h'' cos(theta) with S = m_foil r, the static moment of
the whole (effective) foil.  The sensor already carries the payload's own, -m c_x h''
cos(theta) on Mz (the rig file's 0.8 kg, 7 mm aft of the axis: +5.6e-3 kg m), so the
kernel must add S - m (-c_x), not S.  Checked against the closed form, not the kernel:
on the simulator with no flow, heave h = h0 cos(w t) prescribed, the steady response of
I theta'' + b theta' + kappa theta = S h'' cos(theta) is, for small angles,

    Theta = -S w^2 H / (kappa - I w^2 + i b w)

so S = -Theta (kappa - I w^2 + i b w) / (w^2 H) from the complex amplitudes of the
*measured* theta and h over whole cycles (both follow their commands by the rig's lag,
which cancels in the ratio).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cpsrecipe.rig import payload_mass

from test_effective_mass import RIG, project, run

H0, F, F_N, INERTIA, S, ZETA = 0.02, 0.6, 1.2, 1.55e-3, 1.4e-2, 0.2
KAPPA = INERTIA * (2 * math.pi * F_N) ** 2
DAMPING = 2 * ZETA * math.sqrt(KAPPA * INERTIA)
SETTLE, DURATION = 1.0, 20.0   # the transient (zeta 0.2 at 1.2 Hz) is e^-15 after 10 s

RECIPE = f"""\
recipe: static-moment
rig: rigs/isu-4axis.yaml
model: {{profile: plate, chord: 0.1 m, span: 0.1 m}}
flow: {{U: 0, medium: air}}
trial: {{duration: {DURATION} s, settle: {{before: {SETTLE} s, after: 0 s}}}}
axes:
  Y:
    active: {{trajectory: cosine, amplitude: {H0} m, frequency: {F} Hz}}
  theta:
    passive:
      inertia: {INERTIA}
      stiffness: {KAPPA}
      damping: {DAMPING}
      load: Mz
      extra: [{{gain: {S}, signal: Y.acceleration, factor: cos(theta)}}]
simulation: {{hydro: none}}
"""
CENTRED = ("\npayload: {mass: 0.8 kg, centre_of_mass: [0 mm, 0 mm, 100 mm], "
           "inertia: 1.608e-4 kg m^2}\n")


def realised_static_moment(got) -> complex:
    """S from the measured theta and h over the last 6 whole heave cycles."""
    ds = got["datasets"]
    t = ds["time"]
    w = 2 * math.pi * F
    t1 = SETTLE + DURATION
    i = (t >= t1 - 6 / F) & (t < t1)
    phase = np.exp(-1j * w * t[i])

    def amplitude(key):
        return 2 * np.mean(ds[key].astype(float)[i] * phase)

    theta, h = amplitude("axes/theta/measured"), amplitude("axes/Y/measured")
    return -theta * (KAPPA - INERTIA * w ** 2 + 1j * DAMPING * w) / (w ** 2 * h)


def fly(tmp_path, name, payload=""):
    path = project(tmp_path, RECIPE.replace("static-moment", name) + payload, name)
    ((trial, got),) = run(path, tmp_path / f"{name}.h5").values()
    assert got["status"] == "complete", got["exit_reason"]
    return trial, realised_static_moment(got)


def test_the_realised_static_moment_is_the_recipes(tmp_path):
    trial, s = fly(tmp_path, "static-moment")
    term = trial.axes["theta"].passive.extra[0]
    m, (cx, cy, _) = RIG.payload.mass, RIG.payload.centre_of_mass
    # the trial list shows both: the recipe's S and the kernel's, the payload's own off
    assert term.gain == pytest.approx(S)
    assert term.virtual_gain == pytest.approx(S + m * cx)        # c_x = -7 mm: S - 5.6e-3
    print(f"realised S = {abs(s):.5g} kg m (phase {math.degrees(np.angle(s)):+.2f} deg), "
          f"recipe {S:.5g} ({100 * (abs(s) / S - 1):+.2f} %)")
    assert abs(s) == pytest.approx(S, rel=0.01)
    assert abs(np.angle(s)) < math.radians(3)   # in phase: the lag cancels in the ratio


def test_the_check_fails_on_the_double_counted_static_moment(tmp_path, monkeypatch):
    """A kernel that adds the recipe's S as given realises S + the payload's own
    (S - m c_x = 1.96e-2 kg m, +40 %): the check above can fail."""
    from cpsrecipe.runtime import plan

    monkeypatch.setattr(plan, "virtual_gain", lambda term, p, rig: term.gain)
    _, s = fly(tmp_path, "static-moment-double")
    own = -RIG.payload.mass * RIG.payload.centre_of_mass[0]
    print(f"double-counted: realised S = {abs(s):.5g} kg m ({100 * (abs(s) / S - 1):+.1f} %), "
          f"S + m_p (-c_x) = {S + own:.5g}")
    assert abs(s) == pytest.approx(S + own, rel=0.01)
    assert abs(abs(s) / S - 1) > 0.3


def test_a_centred_payload_realises_the_same_static_moment(tmp_path):
    """The payload's centre of mass on the axis (nothing to take off) or 7 mm aft of it:
    the same realised S, the recipe's."""
    centred, s0 = fly(tmp_path, "static-moment-centred", CENTRED)
    assert centred.axes["theta"].passive.extra[0].virtual_gain == pytest.approx(S)
    assert payload_mass(RIG, "theta") != pytest.approx(1.608e-4)   # the rig's is off-axis
    _, s7 = fly(tmp_path, "static-moment-aft")
    print(f"realised S: centred {abs(s0):.5g}, 7 mm aft {abs(s7):.5g} kg m")
    assert abs(s0) == pytest.approx(S, rel=0.01)
    assert abs(s7) == pytest.approx(abs(s0), rel=0.01)


def test_compile_shows_the_recipes_and_the_kernels_static_moment(tmp_path):
    """cps compile prints both gains, and the trial list records both (like mass and
    virtual_mass): S = m_foil r = 1.433e-2 kg m, the kernel's 1.433e-2 - 5.6e-3."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    cps = Path(sys.executable).parent / "cps"
    out = tmp_path / "ppv.trials.yaml"
    done = subprocess.run([str(cps), "compile", str(root / "recipes" /
                           "passive-pitch-validation.yaml"), "-o", str(out)],
                          capture_output=True, text=True, env={**os.environ, "COLUMNS": "200"})
    assert done.returncode == 0, done.stderr
    s_recipe = 4.70 * 0.04 * 0.0762
    s_kernel = s_recipe - 0.8 * 0.007
    assert (f"theta extra[0] (Y.acceleration cos(theta)): gain {s_recipe:.4g} from the recipe, "
            f"{s_kernel:.4g} in the kernel") in done.stdout
    from cpsrecipe.runtime.source import run_source

    term = run_source(out).trials.trials[0].axes["theta"].passive.extra[0]   # read back
    assert term.gain == pytest.approx(s_recipe) and term.virtual_gain == pytest.approx(s_kernel)
    assert "virtual_gain" in out.read_text()


@pytest.mark.parametrize("turns", [True, False])
def test_payload_coupling_is_the_plants_rigid_body(turns):
    """Each coefficient the kernel takes off is the simulator's payload load per unit of
    the signal's acceleration, on the driving load (the lab's, or a turning sensor's own
    frame), at angles where 1, cos and sin differ; a centre of mass off both axes."""
    from cpsrecipe.coupling import PAYLOAD_TERMS, payload_coupling
    from cpsrecipe.rig import AXES, LOAD_CHANNELS
    from cpsrecipe.runtime.sim.plant import X_ACC, X_POS, payload_vector, sensor_load

    rig = RIG.model_copy(update={
        "payload": RIG.payload.model_copy(update={"centre_of_mass": (-0.007, 0.003, 0.1)}),
        "sensor_mount": RIG.sensor_mount.model_copy(
            update={"orientation": "turning" if turns else "fixed"})})
    vec = payload_vector(rig)
    checked = 0
    for theta in (0.3, -1.1, 2.0):
        c, s = math.cos(theta), math.sin(theta)
        factor = {"1": 1.0, "cos(theta)": c, "sin(theta)": s}

        def driving(acc_axis: str, frame: str) -> np.ndarray:
            ps = np.zeros((4, 3))
            ps[3, X_POS] = theta
            ps[AXES.index(acc_axis), X_ACC] = 1.0
            out, rest = np.zeros(6), np.zeros(6)
            sensor_load(np.zeros(6), ps, vec, out)
            ps[AXES.index(acc_axis), X_ACC] = 0.0
            sensor_load(np.zeros(6), ps, vec, rest)
            d = out - rest
            if frame == "lab" and turns:   # the kernel's rotation back to the lab
                d[0], d[1] = d[0] * c - d[1] * s, d[0] * s + d[1] * c
            return d

        for load in ("Fx", "Fy", "Mz"):
            for frame in ("lab", "sensor"):
                # the static moment's terms: theta'' on a force, x'' and y'' on Mz (the
                # axis's own mass and a turning frame's share of the other's are m's)
                for src in (("theta",) if load != "Mz" else ("X", "Y")):
                    got = driving(src, frame)[LOAD_CHANNELS.index(load)]
                    key = (load, "sensor" if frame == "sensor" and turns else "lab")
                    terms = [f for (a, f) in PAYLOAD_TERMS[key] if a == src]
                    want = sum(payload_coupling(rig, load, frame, src, "acceleration", f)
                               * factor[f] for f in terms)
                    assert got == pytest.approx(want, abs=1e-12), (theta, load, frame, src)
                    assert got != 0.0
                    checked += 1
    assert checked == 3 * 2 * 4


def test_an_older_trial_list_takes_the_payloads_static_moment_off():
    """A trial list written before virtual_gain was recorded runs with the term's gain
    less the payload's own, as the compiler now records it (sim and daq share the plan)."""
    from cpsrecipe.compiler import compile_recipe
    from cpsrecipe.loading import validate
    from cpsrecipe.recipe import Recipe
    from cpsrecipe.runtime import kernel as K
    from cpsrecipe.runtime.plan import trial_plan
    from cpsrecipe.trials import Trial
    from cpsrecipe.yamlsource import SourceMap
    import yaml

    data = yaml.safe_load(RECIPE)
    trial = compile_recipe(validate(Recipe, data, SourceMap(), attach_source=True), RIG).trials[0]
    want = S + RIG.payload.mass * RIG.payload.centre_of_mass[0]     # 1.4e-2 - 5.6e-3
    assert trial_plan(trial, RIG).extra[3, 0, K.E_GAIN] == pytest.approx(want, rel=1e-12)
    old = trial.model_dump(mode="json")
    del old["axes"]["theta"]["passive"]["extra"][0]["virtual_gain"]
    older = Trial.model_validate(old)
    assert older.axes["theta"].passive.extra[0].virtual_gain is None
    assert trial_plan(older, RIG).extra[3, 0, K.E_GAIN] == pytest.approx(want, rel=1e-12)


def test_an_older_trial_list_without_virtual_gain_passes_the_integrity_check():
    """cps run recompiles a trial list and compares: a list written before virtual_gain
    was recorded is not an edit (it runs with the gain less the payload's, as above)."""
    from cpsrecipe.compiler import compile_recipe
    from cpsrecipe.loading import validate
    from cpsrecipe.recipe import Recipe
    from cpsrecipe.runtime.integrity import trial_changes
    from cpsrecipe.yamlsource import SourceMap
    import yaml

    trial = compile_recipe(validate(Recipe, yaml.safe_load(RECIPE), SourceMap(),
                                    attach_source=True), RIG).trials[0]
    new = trial.model_dump(mode="json")
    old = trial.model_dump(mode="json")
    del old["axes"]["theta"]["passive"]["extra"][0]["virtual_gain"]
    assert trial_changes(old, new) == []
    old["axes"]["theta"]["passive"]["extra"][0]["gain"] *= 1.5    # an edit is still one
    assert any("gain" in c for c in trial_changes(old, new))

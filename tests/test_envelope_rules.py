"""Every rule in ``cpsrecipe.envelope.RULES``: a recipe it passes and recipes it rejects.

Recipes are built from a small base dict, validated with ``loading.validate`` and
compiled with ``compile_recipe`` against the ISU rig file.  For a failing case we check

- the exact list of (key path, message) the compiler raises (every violation collected),
- that the recipe compiles once this one rule is taken out of the table (so it is this
  rule that rejects it), and
- the rule's own :class:`Violation` texts on the trials compiled that way.
"""

from __future__ import annotations

import copy
from pathlib import Path

import pytest

from cpsrecipe import command_ranges, envelope
from cpsrecipe.compiler import compile_recipe
from cpsrecipe.errors import InputErrors
from cpsrecipe.loading import load_rig, validate
from cpsrecipe.recipe import Recipe
from cpsrecipe.yamlsource import SourceMap

ROOT = Path(__file__).resolve().parents[1]
RIG, _ = load_rig(ROOT / "recipes" / "rigs" / "isu-4axis.yaml")

BASE = {
    "recipe": "rules",
    "rig": "rigs/isu-4axis.yaml",
    "model": {"profile": "plate", "chord": "10 cm", "span": "30 cm"},
    "flow": {"U": "0.1 m/s"},
    "trial": {"duration": "4 s"},
    "axes": {},
}


def recipe(axes=None, **top) -> dict:
    data = copy.deepcopy(BASE)
    data["axes"] = copy.deepcopy(axes or {})
    data.update(copy.deepcopy(top))
    return data


# Motions start and end at rest (active_start_stop): sines spin up and down over
# ramp_cycles; cosines start at rest and, over a whole number of half cycles of the
# 4 s motion, end at rest.
def sine(amplitude, frequency, **kw) -> dict:
    return {"active": {"trajectory": "sine", "amplitude": amplitude, "frequency": frequency,
                       **kw}}


def cosine(amplitude, frequency, **kw) -> dict:
    return {"active": {"trajectory": "cosine", "amplitude": amplitude, "frequency": frequency,
                       **kw}}


def orbit(radius="0.1 m", frequency="1 Hz", ramp_cycles=0.5) -> dict:
    return {"active": {"trajectory": "orbit", "radius": radius, "frequency": frequency,
                       "ramp_cycles": ramp_cycles}}


def hold(position) -> dict:
    return {"active": {"trajectory": "hold", "position": position}}


def theta_switching(switches, **passive) -> dict:
    return {"theta": {"start": "active", **sine("10 deg", "1 Hz", phase="90 deg"),
                      "passive": {"inertia": "0.02 kg m^2", **passive}, "switches": switches}}


def locking(switches) -> dict:
    """theta on 10 deg cos(2 pi t), locked and back by ``switches``."""
    return {"theta": {"start": "active", **sine("10 deg", "1 Hz", phase="90 deg"), "locked": {},
                      "switches": switches}}


def piv(*positions, axis="Z") -> dict:
    return {"scan": {"axis": axis, "positions": list(positions), "hold": "0.5 s"}}


PITCH = sine("5 deg", "1 Hz", ramp_cycles=1)


def validated(data: dict) -> Recipe:
    return validate(Recipe, data, SourceMap(file="recipe.yaml"), attach_source=True)


def compile_dict(data: dict):
    return compile_recipe(validated(data), RIG)


def driven_rig(rec: Recipe):
    """The rig as the compiler hands it to the rules: each axis's selected command range
    (``axes.<axis>.command_range``, else the rig file's default) as its command map."""
    return RIG.driven(command_ranges.selected_ranges(rec, RIG)[0])


def errors_of(data: dict) -> list[tuple[str, str]]:
    with pytest.raises(InputErrors) as info:
        compile_dict(data)
    return [(e.key, e.message) for e in info.value.errors]


# rule name -> (passing recipe, [(failing recipe, [(key, message), ...]), ...])
T0 = "trial 0000: "
STEP = ("; a motion must start and end at rest: give the sine ramp_cycles (n cycles of "
        "spin-up and spin-down, each 2n periods long), use ramped_sine, or start a cosine (or "
        "a sine at phase 90 deg) and stop it after whole cycles")
CASES = {
    "active_finite": (
        recipe({"theta": {"active": {"trajectory": "expression",
                                     "expression": "0.1 * sin(2 * pi * t / 4) ** 2"}}}),
        [(recipe({"theta": {"active": {"trajectory": "expression",
                                       "expression": "0.1 * sqrt(t - 1)"}}}), [
            ("axes.theta.active", T0 + "theta position is nan (not a number the drives can "
                                  "follow) at t=0.000 s")])]),
    "active_travel": (
        recipe({"Y": cosine("0.3 m", "0.5 Hz", offset="-0.07 m")}),
        [(recipe({"Y": cosine("0.3 m", "0.5 Hz", offset="-0.1 m")}), [
            ("axes.Y.active", T0 + "Y position -0.4 m is outside the travel "
                              "[-0.375 m, 0.375 m] at t=0.870 s"),
            ("axes.Y.active", T0 + "Y command frequency 0.9333 kHz is outside 1-3 kHz "
                              "at t=0.870 s")])]),
    "active_speed": (
        recipe({"theta": sine("60 deg", "0.9 Hz", ramp_cycles=1)}),
        [(recipe({"theta": sine("60 deg", "1.2 Hz", ramp_cycles=1)}), [
            ("axes.theta.active", T0 + "theta rate 452.4 deg/s exceeds 360 deg/s at t=1.588 s")]),
         (recipe({"X": cosine("1.2 m", "0.625 Hz")}), [
             ("axes.X.active", T0 + "X speed 4.712 m/s exceeds 4 m/s at t=0.259 s"),
             ("axes.X.active", T0 + "X acceleration 18.51 m/s^2 exceeds 10 m/s^2 at t=0.000 s")])]),
    "active_acceleration": (
        recipe({"Z": cosine("1 cm", "3 Hz")}),
        [(recipe({"Z": cosine("1 cm", "4 Hz")}), [
            ("axes.Z.active", T0 + "Z acceleration 6.317 m/s^2 exceeds 5 m/s^2 at t=0.000 s")]),
         (recipe({"theta": sine("30 deg", "3 Hz", ramp_cycles=1)}), [
             ("axes.theta.active", T0 + "theta rate 565.5 deg/s exceeds 360 deg/s at t=0.447 s"),
             ("axes.theta.active", T0 + "theta angular acceleration 1.066e+04 deg/s^2 exceeds "
                                   "1e+04 deg/s^2 at t=0.732 s")])]),
    "active_start_stop": (
        recipe({"X": cosine("0.1 m", "0.25 Hz"), "theta": PITCH,
                "Y": {"start": "active", **cosine("5 cm", "0.3 Hz"),  # ends passive: no stop
                      "passive": {"mass": "4 kg"},
                      "switches": [{"to": "passive", "time": "3 s"}]}},
               trial={"duration": "4 s", "settle": {"before": "0.5 s", "after": "0.5 s"}}),
        [(recipe({"theta": sine("10 deg", "1 Hz")}), [
            ("axes.theta.active", T0 + "theta starts and stops with a velocity step: "
                                  "62.83 deg/s at t=0.000 s and 62.83 deg/s at t=4.000 s "
                                  "(6.283e+04 deg/s^2 within one control step, limit "
                                  "1e+04 deg/s^2)" + STEP)]),
         (recipe({"X": cosine("0.1 m", "0.3 Hz")},
                 trial={"duration": "4 s", "settle": {"before": "1 s"}}), [
             ("axes.X.active", T0 + "X stops with a velocity step: 0.1793 m/s at t=5.000 s "
                               "(179.3 m/s^2 within one control step, limit 10 m/s^2)"
                               + STEP)])]),
    # theta's continuous range, -16..16 rev over 1-6 kHz: f = 1 kHz + (x + 16 rev) 5 kHz / 32 rev
    # (-15 rev: 1.156 kHz; 17 rev: 6.156 kHz; -16.5 rev: 0.9219 kHz).  (Near its top, 15 rev,
    # the range's counter step 1.57 deg is above its 1 deg resolution limit.)
    "command_frequency": (
        recipe({"theta": {**hold("-15 rev"), "command_range": "continuous"}}),
        [(recipe({"theta": {**hold("17 rev"), "command_range": "continuous"}}), [
            ("axes.theta.active", T0 + "theta command frequency 6.156 kHz is outside 1-6 kHz "
                                  "at t=0.000 s")]),
         (recipe({"theta": {**hold("-16.5 rev"), "command_range": "continuous"}}), [
             ("axes.theta.active", T0 + "theta command frequency 0.9219 kHz is outside 1-6 kHz "
                                   "at t=0.000 s")])]),
    "locked_positions": (
        recipe({"Y": {"locked": {"at": "30 cm"}}, "Z": {"locked": {"at": "-25 cm"}}}),
        [(recipe({"Y": {"locked": {"at": "40 cm"}}}), [
            ("axes.Y.locked", T0 + "Y locked position 0.4 m is outside the travel "
                              "[-0.375 m, 0.375 m]")]),
         (recipe({"Z": {"locked": {"at": "-26 cm"}}}), [
             ("axes.Z.locked", T0 + "Z locked position -0.26 m is outside the travel "
                               "[-0.25 m, 0.25 m]")])]),
    "piv_positions": (
        recipe({"theta": PITCH}, piv=piv("-25 cm", "25 cm")),
        [(recipe({"theta": PITCH}, piv=piv("0 cm", "30 cm")), [
            ("piv.scan.positions", "trial 0001 (plane=1): PIV plane 1 at Z = 0.3 m is outside "
                                   "the travel [-0.25 m, 0.25 m]")]),
         (recipe({"Z": hold(0), "theta": PITCH}, piv=piv("0 cm")), [
             ("axes.Z", "trial 0000 (plane=0): the PIV scan axis Z must be locked (the scan "
                        "moves it between planes and holds it there)")])]),
    "passive_mass_lower_bound": (
        recipe({"Z": {"passive": {"mass": "2 kg"}},
                "theta": {"passive": {"inertia": "0.006 kg m^2"}}}),
        [(recipe({"Y": {"passive": {"mass": "0.5 kg"}}}), [
            ("axes.Y.passive.mass", T0 + "Y effective mass 0.5 kg is not above the physical "
                                    "mass 0.8 kg of the moving payload (the virtual mass "
                                    "m - m_physical = -0.3 kg must be positive)")]),
         (recipe({"theta": {"passive": {"inertia": "0.0001 kg m^2"}}}), [
             ("axes.theta.passive.inertia", T0 + "theta effective inertia 0.0001 kg m^2 is not "
                                            "above the physical inertia 0.0002 kg m^2 of the "
                                            "moving payload (the virtual inertia m - m_physical "
                                            "= -0.0001 kg m^2 must be positive)")])]),
    "passive_stability": (   # the integrator's m is m_virtual
        recipe({"X": {"passive": {"virtual_mass": "2 kg", "stiffness": "80000 N/m",
                                  "damping": "400 N s/m"}}}),
        [(recipe({"X": {"passive": {"virtual_mass": "2 kg", "stiffness": "100000 N/m"}}}), [
            ("axes.X.passive.stiffness", T0 + "X passive omega_n*dt = 0.224 exceeds 0.2 "
                                         "(sqrt(k/m_virtual)/2pi = 35.59 Hz at 1000 Hz control "
                                         "rate)")]),
         (recipe({"theta": {"passive": {"virtual_inertia": "0.006 kg m^2",
                                        "damping": "1.8 N m s/rad"}}}), [
             ("axes.theta.passive.damping", T0 + "theta passive damping b*dt/m_virtual = 0.3 "
                                            "exceeds 0.2")])]),
    # the 10 cm x 30 cm plate's added mass in heave is 2.35 kg, its added inertia about the
    # leading edge 6.6e-3 kg m^2 (cpsrecipe.stability, docs/stability.md)
    "passive_loop_stability": (
        recipe({"Y": {"passive": {"virtual_mass": "3 kg"}}}),
        [(recipe({"Y": {"passive": {"mass": "2 kg"}}}), [
            ("axes.Y.passive.mass", T0 + "Y passive loop gain margin 0.946 is below the rig's 2 "
                                    "(limits.passive_min_gain_margin; unstable with the 11 ms "
                                    "lag): virtual mass 1.2 kg, the smallest that passes is "
                                    "2.55 kg")]),
         (recipe({"theta": {"passive": {"virtual_inertia": "0.001 kg m^2"}}}), [
             ("axes.theta.passive.virtual_inertia", T0 + "theta passive loop gain margin 0.362 "
                                                    "is below the rig's 2 (limits.passive_min_"
                                                    "gain_margin; unstable with the 11 ms "
                                                    "lag): virtual inertia 0.001 kg m^2, the "
                                                    "smallest that passes is 0.005531 kg m^2")]),
         # coupled through the plate (and, since the payload's own couplings are taken off,
         # without the payload's 0.8 kg x 7 mm static moment between the two axes)
         (recipe({"Y": {"passive": {"virtual_mass": "3 kg"}},
                  "theta": {"passive": {"virtual_inertia": "0.006 kg m^2"}}}), [
             ("axes.Y.passive.virtual_mass", T0 + "Y passive loop gain margin 1.17 is below "
                                             "the rig's 2 (limits.passive_min_gain_margin; too "
                                             "close to unstable with the 11 ms lag): virtual "
                                             "mass 3 kg, the smallest that passes is 26.25 kg"),
             ("axes.theta.passive.virtual_inertia", T0 + "theta passive loop gain margin 1.17 "
                                                    "is below the rig's 2 (limits.passive_min_"
                                                    "gain_margin; too close to unstable with "
                                                    "the 11 ms lag): virtual inertia 0.006 kg "
                                                    "m^2, the smallest that passes is 0.02981 "
                                                    "kg m^2")])]),
    "passive_limits": (
        recipe({"Z": {"passive": {"mass": "2 kg", "limits": ["-0.25 m", "0.25 m"]}},
                "theta": {"passive": {"inertia": "0.006 kg m^2",   # pitch's -120..120 deg
                                      "limits": ["-120 deg", "120 deg"]}}}),
        [(recipe({"Z": {"passive": {"mass": "2 kg", "limits": ["-0.3 m", "0.2 m"]}}}), [
            ("axes.Z.passive.limits", T0 + "Z passive limits [-0.3 m, 0.2 m] are outside the "
                                      "travel [-0.25 m, 0.25 m]")]),
         (recipe({"Y": {"passive": {"mass": "4 kg", "limits": ["0.1 m", "-0.1 m"]}}}), [
             ("axes.Y.passive.limits", T0 + "Y passive limits [0.1 m, -0.1 m] must be "
                                       "[low, high] with low < high")]),
         (recipe({"X": {"passive": {"mass": "2 kg", "limits": ["0.1 m", "0.2 m"]}}}), [
             ("axes.X.passive.limits", T0 + "X starts at 0 m, outside its passive limits")]),
         (recipe({"theta": {"passive": {"inertia": "0.006 kg m^2",
                                        "limits": ["-17 rev", "1 rev"]},
                            "command_range": "continuous"}}), [
             ("axes.theta.passive.limits", T0 + "theta passive limits [-6120 deg, 360 deg] "
                                           "are outside the travel [-5760 deg, 5760 deg]"),
             # (the compiler's resolution rule: a continuous axis's positions in its range)
             ("axes.theta.command_range", T0 + "theta is commanded over [-6120, 360] deg, "
                                          "outside its command range continuous (-5760..5760 "
                                          "deg over 1-6 kHz)")])]),
    "passive_load_channel": (
        recipe({"X": {"passive": {"mass": "1 kg", "load": "Fy"}},
                "theta": {"passive": {"inertia": "0.001 kg m^2", "load": "Mx"}}}),
        [(recipe({"theta": {"passive": {"inertia": "0.001 kg m^2", "load": "Fy"}}}), [
            ("axes.theta.passive.load", T0 + "theta is driven by Fy; a rotary axis needs a "
                                        "moment (Mx, My, Mz)")]),
         (recipe({"X": {"passive": {"mass": "1 kg", "load": "Mz"}}}), [
             ("axes.X.passive.load", T0 + "X is driven by Mz; a linear axis needs a force "
                                     "(Fx, Fy, Fz)")])]),
    "flow_speed": (
        recipe(flow={"U": "1 m/s"}),
        [(recipe(flow={"U": "1.5 m/s"}), [
            ("flow.U", T0 + "flow speed 1.5 m/s exceeds the tunnel's 1 m/s")])]),
    "switch_schedule": (
        recipe(theta_switching([{"to": "passive", "at": "90 deg"},
                                {"to": "active", "at": "135 deg", "blend": "0.5 s"}])),
        [(recipe(theta_switching([{"to": "passive", "at": "270 deg"},
                                  {"to": "active", "at": "90 deg"}])), [
            ("axes.theta.switches", T0 + "theta switch phases [270.0, 90.0] deg must be "
                                    "increasing within [0, 360) deg")]),
         (recipe(theta_switching([{"to": "passive", "at": "0 deg"},
                                  {"to": "active", "at": "360 deg"}])), [
             ("axes.theta.switches", T0 + "theta switch phases [0.0, 360.0] deg must be "
                                     "increasing within [0, 360) deg")]),
         (recipe(theta_switching([{"to": "passive", "at": "90 deg", "clock": "1 Hz"},
                                  {"to": "active", "at": "135 deg", "clock": "2 Hz"}])), [
             ("axes.theta.switches", T0 + "theta phase switches use different clocks; use one "
                                     "clock per axis")]),
         (recipe(theta_switching([{"to": "passive", "at": "90 deg"}])), [
             ("axes.theta.switches[0]", T0 + "theta switches to passive but is already passive "
                                        "at t=1.250 s")]),
         (recipe(theta_switching([{"to": "passive", "at": "90 deg", "blend": "0.01 s"},
                                  {"to": "active", "at": "135 deg"}])), [
             ("axes.theta.switches[0]", T0 + "theta blend applies only to passive -> active "
                                        "switches (this one is active -> passive) at t=0.250 s")]),
         (recipe(theta_switching([{"to": "passive", "at": "90 deg"},
                                  {"to": "active", "at": "135 deg", "blend": "0.9 s"}])), [
             ("axes.theta.switches[1]", T0 + "theta blend 0.9 s is not shorter than its "
                                        "segment (0.875 s) at t=0.375 s")])]),
    # theta = 10 deg cos(2 pi t): at rest at t = 0.5 s (-10 deg) and 1.5 s (-10 deg), moving
    # at 2 pi 10 = 62.83 deg/s at 0.25 s and 1.25 s (through 0 deg)
    "switch_steps": (
        recipe(locking([{"to": "locked", "time": "0.5 s"}, {"to": "active", "time": "1.5 s"}])),
        [(recipe(locking([{"to": "locked", "time": "0.25 s"},
                          {"to": "active", "time": "1.5 s"}])), [
            ("axes.theta.switches[0]", T0 + "theta switches to locked at 62.83 deg/s: "
                                       "6.283e+04 deg/s^2 within one control step, limit "
                                       "1e+04 deg/s^2 at t=0.250 s"),
            # held at 10 cos(2 pi 0.249 s) = 0.063 deg, back to -10 deg
            ("axes.theta.switches[1]", T0 + "theta goes back to its trajectory from the hold, "
                                       "a step of 10.06 deg: 1.006e+04 deg/s within one control "
                                       "step, limit 360 deg/s at t=1.500 s")]),
         (recipe(locking([{"to": "locked", "time": "0.5 s"}, {"to": "active", "time": "1 s"}])), [
             ("axes.theta.switches[1]", T0 + "theta goes back to its trajectory from the hold, "
                                        "a step of 20 deg: 2e+04 deg/s within one control step, "
                                        "limit 360 deg/s at t=1.000 s")]),
         (recipe(locking([{"to": "locked", "time": "0.5 s"},
                          {"to": "active", "time": "1.25 s"}])), [
             ("axes.theta.switches[1]", T0 + "theta goes back to its trajectory from the hold, "
                                        "a step of 10 deg: 1e+04 deg/s within one control step, "
                                        "limit 360 deg/s at t=1.250 s"),
             ("axes.theta.switches[1]", T0 + "theta goes back to its trajectory at 62.83 deg/s: "
                                        "6.283e+04 deg/s^2 within one control step, limit "
                                        "1e+04 deg/s^2 at t=1.250 s")])]),
    "orbit_pair": (
        recipe({"X": orbit(), "Y": orbit()}),
        [(recipe({"X": orbit()}), [
            ("axes.Y", T0 + "X follows an orbit, so Y must be active with the same orbit")]),
         (recipe({"X": orbit(), "Y": orbit(radius="0.2 m")}), [
             ("axes.Y.active", T0 + "X and Y orbits differ in radius, frequency or phase")]),
         (recipe({"X": orbit(), "Y": orbit(), "Z": orbit()}), [
             ("axes.Z.active", T0 + "an orbit is an X-Y circle; Z cannot follow it")]),
         (recipe({"X": orbit(),
                  "Y": {"start": "active", **orbit(), "passive": {"mass": "4 kg"},
                        "switches": [{"to": "passive", "time": "1 s"}]}}), [
             ("axes.Y", T0 + "Y follows an orbit and must stay active")])]),
}

RULE_NAMES = [rule.__name__ for rule in envelope.RULES]
FAILING = [(name, i) for name in CASES for i in range(len(CASES[name][1]))]


def _rule(name: str):
    return next(rule for rule in envelope.RULES if rule.__name__ == name)


def test_every_rule_has_cases():
    assert sorted(RULE_NAMES) == sorted(CASES), "add a passing and a failing case per rule"
    assert len(set(RULE_NAMES)) == len(RULE_NAMES)
    assert all(CASES[name][1] for name in CASES)


@pytest.mark.parametrize("name", RULE_NAMES)
def test_rule_passes(name):
    data = CASES[name][0]
    trials = compile_dict(data)
    assert trials.trials
    rec, rule = validated(data), _rule(name)
    rig = driven_rig(rec)
    for trial in trials.trials:
        assert list(rule(envelope.Context(trial, rec, rig))) == []


_ASSESS = envelope.assess   # (captured once: a second patch must not wrap the first)


def _with_rules(monkeypatch, keep):
    """The compiler assesses with the rules of its table (RULES and its resolution
    rule) for which ``keep(rule)`` holds."""
    monkeypatch.setattr(envelope, "assess", lambda trial, rec, rig, rules=envelope.RULES:
                        _ASSESS(trial, rec, rig, tuple(r for r in rules if keep(r))))


@pytest.mark.parametrize("name,case", FAILING, ids=[f"{n}-{i}" for n, i in FAILING])
def test_rule_fails(name, case, monkeypatch):
    data, expected = CASES[name][1][case]
    assert errors_of(data) == expected

    # only envelope rules reject it: with none, it compiles; the rule alone finds its part
    rule = _rule(name)
    _with_rules(monkeypatch, lambda r: False)
    trials = compile_dict(data)
    rec = validated(data)
    rig = driven_rig(rec)
    found = []
    for trial in trials.trials:
        for v in rule(envelope.Context(trial, rec, rig)):
            at = f" at t={v.time:.3f} s" if v.time is not None else ""
            who = f"trial {trial.id}" + (f" ({trial.label})" if trial.label else "")
            found.append((v.path, f"{who}: {v.text}{at}"))
    assert found and set(found) <= set(expected)

    # and without this rule, exactly the other rules' messages remain
    _with_rules(monkeypatch, lambda r: r is not rule)
    rest = [e for e in expected if e not in found]
    if rest:
        assert errors_of(data) == rest
    else:
        compile_dict(data)


def test_all_violations_of_all_trials_are_collected():
    """Two trials, several rules: every problem is reported, repeats folded together."""
    data = recipe({"Y": {"locked": {"at": "40 cm"}}, "theta": sine("A", "1.2 Hz", ramp_cycles=1)},
                  flow={"U": "1.2 m/s"},
                  sweep={"grid": {"A": ["30 deg", "60 deg"]}, "repeats": 2})
    # (no source positions here, so in trial order, then in the order of RULES); the
    # repeats of one condition share a line, each condition keeps its own label
    assert errors_of(data) == [
        ("axes.Y.locked", "trial 0000 (A=30 deg): Y locked position 0.4 m is outside the "
                          "travel [-0.375 m, 0.375 m] (also trial 0001)"),
        ("flow.U", "trial 0000 (A=30 deg): flow speed 1.2 m/s exceeds the tunnel's 1 m/s "
                   "(also trial 0001)"),
        ("axes.theta.active", "trial 0002 (A=60 deg): theta rate 452.4 deg/s exceeds 360 deg/s "
                              "at t=1.588 s (also trial 0003)"),
        ("axes.Y.locked", "trial 0002 (A=60 deg): Y locked position 0.4 m is outside the "
                          "travel [-0.375 m, 0.375 m] (also trial 0003)"),
        ("flow.U", "trial 0002 (A=60 deg): flow speed 1.2 m/s exceeds the tunnel's 1 m/s "
                   "(also trial 0003)"),
    ]


def test_envelope_samples_settles_and_the_whole_trial():
    """A sine without a ramp, after a settle: its speed and its velocity steps at the
    start and the end of the motion are reported in trial time."""
    data = recipe({"theta": sine("60 deg", "1.2 Hz")},
                  trial={"duration": "2 s", "settle": {"before": "1.5 s", "after": "1 s"}})
    assert errors_of(data) == [
        ("axes.theta.active", T0 + "theta rate 452.4 deg/s exceeds 360 deg/s at t=1.500 s"),
        ("axes.theta.active", T0 + "theta starts and stops with a velocity step: 452.4 deg/s "
                              "at t=1.500 s and 366 deg/s at t=3.500 s (4.524e+05 deg/s^2 "
                              "within one control step, limit 1e+04 deg/s^2)" + STEP),
    ]

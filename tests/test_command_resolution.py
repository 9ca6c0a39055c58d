"""Command resolution (issue 13): the counter output's frequency levels, the position
step they give on each axis, the rig file's named command ranges a recipe selects, and
the operator's confirmation of what the drive is set to.

Physics is checked against the counter's own arithmetic (f = 100 MHz / N, N even) and
the figures the README states for the rig file's original maps, not against the code
that computes them.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cpsrecipe.compiler import compile_recipe
from cpsrecipe.errors import InputError, InputErrors
from cpsrecipe.loading import compile_file, load_rig, validate
from cpsrecipe.recipe import Recipe
from cpsrecipe.resolution import counter_hz, levels_between, position_step, worst_step
from cpsrecipe.rig import Rig
from cpsrecipe.runtime.daq.drive_ranges import check_drive_ranges, parse_drive_ranges
from cpsrecipe.runtime.daq.hardware import coerce_counter_hz
from cpsrecipe.yamlsource import SourceMap

ROOT = Path(__file__).resolve().parents[1]
RIG_PATH = ROOT / "recipes" / "rigs" / "isu-4axis.yaml"
RIG, RIG_TEXT = load_rig(RIG_PATH)
CPS = Path(sys.executable).parent / "cps"
TB = 100e6
DEG = math.pi / 180
SHIPPED = sorted(p for p in (ROOT / "recipes").glob("*.yaml") if not p.name.startswith("_"))
# the rig file's original single maps (before issue 13), whose steps the README states
ORIGINAL = {"X": ((-1.35, 1.35, 1e3, 6e3), (0.13e-3, 0.39e-3)),
            "Y": ((-0.375, 0.375, 1e3, 3e3), (0.03e-3, 0.07e-3)),
            "Z": ((-0.25, 0.25, 1e3, 2e3), (0.02e-3, 0.04e-3)),
            "theta": ((-32 * math.pi, 32 * math.pi, 5e3, 10e3), (2.6 * DEG, 4.6 * DEG))}


def recipe(axes: dict, name="resolution-test") -> Recipe:
    data = {"recipe": name, "rig": "rigs/isu-4axis.yaml",
            "model": {"profile": "NACA0012", "chord": "0.1 m", "span": "0.2 m", "pivot": 0.25},
            "flow": {"U": 0, "medium": "air"}, "trial": {"duration": "10 s"},
            "axes": {"X": "locked", "Y": "locked", "Z": "locked", **axes},
            "simulation": {"hydro": "none"}}
    return validate(Recipe, data, SourceMap(), attach_source=True)


def pitch(amplitude="15 deg", frequency="1 Hz", **extra) -> dict:
    return {"theta": {"active": {"trajectory": "sine", "amplitude": amplitude,
                                 "frequency": frequency, "ramp_cycles": 1}, **extra}}


# --- the counter ----------------------------------------------------------------------------
def test_a_counter_makes_100_MHz_over_an_even_number_of_ticks():
    rng = np.random.default_rng(1)
    for f in rng.uniform(1e3, 10e3, 2000):
        made = counter_hz(f)
        n = TB / made
        assert abs(n - round(n)) < 1e-6 and round(n) % 2 == 0
        # the nearest level: within half a 2-tick step of what was asked
        assert abs(TB / f - n) <= 1.0 + 1e-9


def test_the_daq_backends_coerce_with_the_same_function():
    for f in (1000.0, 3499.9, 7500.0, 9999.7):
        assert coerce_counter_hz(f) == counter_hz(f)
    with pytest.raises(ValueError):
        coerce_counter_hz(0.0)


def test_the_position_step_is_the_spacing_of_adjacent_levels():
    for cmap, _ in ORIGINAL.values():
        p0, p1, f0, f1 = cmap
        for x in np.linspace(p0, p1, 7):
            f = counter_hz(f0 + (x - p0) * (f1 - f0) / (p1 - p0))
            n = round(TB / f)
            direct = (TB / n - TB / (n + 2)) * (p1 - p0) / (f1 - f0)
            assert position_step(cmap, x) == pytest.approx(direct, rel=2e-3)


@pytest.mark.parametrize("axis", list(ORIGINAL))
def test_the_steps_of_the_original_maps_are_the_readme_figures(axis):
    """README 'Known problems': X 0.13/0.39 mm, Y 0.03/0.07 mm, Z 0.02/0.04 mm, theta
    2.6/4.6 deg at the centre/top of their ranges (stated to 2 significant figures)."""
    cmap, (centre, top) = ORIGINAL[axis]
    mid = (cmap[0] + cmap[1]) / 2
    assert position_step(cmap, mid) == pytest.approx(centre, rel=0.15)
    assert position_step(cmap, cmap[1]) == pytest.approx(top, rel=0.15)
    assert worst_step(cmap, mid, cmap[1]) == position_step(cmap, cmap[1])


def test_a_slow_sine_takes_as_many_levels_as_the_closed_form_counts():
    """5 deg at 0.2 Hz on the pitch range: every level between the extremes is
    visited (6 mdeg per 1 ms step, against ~50 mdeg levels)."""
    cmap = (-120 * DEG, 120 * DEG, 5e3, 10e3)
    t = np.arange(0, 5.0, 1e-3)
    x = 5 * DEG * np.sin(2 * math.pi * 0.2 * t)
    hz = cmap[2] + (x - cmap[0]) * (cmap[3] - cmap[2]) / (cmap[1] - cmap[0])
    levels = {coerce_counter_hz(f) for f in hz}
    assert len(levels) == levels_between(cmap, x.min(), x.max())
    # the span in 2-tick periods, (tb / f_lo - tb / f_hi) / 2, plus the first level
    f_lo, f_hi = min(hz), max(hz)
    assert abs(len(levels) - 1 - (TB / f_lo - TB / f_hi) / 2) <= 1
    # and the amplitude over the mean step of the formula
    mean_step = np.mean(position_step(cmap, np.linspace(x.min(), x.max(), 101)))
    assert len(levels) == pytest.approx(1 + (x.max() - x.min()) / mean_step, abs=1.5)


# --- the rig file ----------------------------------------------------------------------------
def test_the_rig_file_names_theta_ranges_with_a_default():
    theta = RIG.axes["theta"]
    assert set(theta.command_ranges()) == {"pitch", "continuous"}
    assert theta.command.default == "pitch"
    assert theta.command_map().position == pytest.approx((-120 * DEG, 120 * DEG))
    # the default range stands for the axis where none is selected
    assert theta.command.position == theta.command_map("pitch").position
    driven = RIG.driven({"theta": "continuous"})
    assert driven.axes["theta"].command.position == pytest.approx((-32 * math.pi, 32 * math.pi))
    assert driven.axes["theta"].command_ranges() == {}


def one_map(text: str, default: str, command: str) -> str:
    """The rig file's text with the named ranges (whose default is ``default``) replaced
    by ``command:`` as given."""
    start = text.index(f"    command:\n      default: {default}")
    end = text.index("\n    servo:", start)
    return text[:start] + f"    command: {command}" + text[end:]


def test_a_rig_file_with_one_map_per_axis_still_reads(tmp_path):
    text = one_map(RIG_TEXT, "pitch", "{position: [-16 rev, 16 rev], frequency: [5 kHz, 10 kHz]}")
    text = one_map(text, "stroke", "{position: [-1.35 m, 1.35 m], frequency: [1 kHz, 6 kHz]}")
    (tmp_path / "rigs").mkdir()
    (tmp_path / "rigs" / "old.yaml").write_text(text)
    rig, _ = load_rig(tmp_path / "rigs" / "old.yaml")
    assert rig.axes["theta"].command_ranges() == {}
    assert rig.axes["theta"].command.frequency == (5e3, 10e3)
    trials = compile_recipe(recipe(pitch()), rig)
    assert trials.command_ranges == {}
    assert "command_ranges" not in trials.model_dump(mode="json")   # written as before
    with pytest.raises(InputErrors, match="one command map, no named ranges"):
        compile_recipe(recipe(pitch(command_range="pitch")), rig)


@pytest.mark.parametrize("command, message", [
    ("{default: fine, ranges: {pitch: {position: [-1 rad, 1 rad], frequency: [5 kHz, 10 kHz]}}}",
     "axes.theta.command.default: 'fine' is not one of the ranges (pitch)"),
    ("{default: a b, ranges: {a b: {position: [-1 rad, 1 rad], frequency: [5 kHz, 10 kHz]}}}",
     "must be a word"),
    ("{default: pitch, ranges: {pitch: {position: [-1 m, 1 m], frequency: [5 kHz, 10 kHz]}}}",
     "angle"),
])
def test_a_bad_range_is_a_clear_rig_error(tmp_path, command, message):
    (tmp_path / "bad.yaml").write_text(one_map(RIG_TEXT, "pitch", command))
    with pytest.raises((InputError, InputErrors)) as exc:
        load_rig(tmp_path / "bad.yaml")
    assert message in str(exc.value) and "axes.theta.command" in str(exc.value)


# --- the compiler ------------------------------------------------------------------------------
def test_the_trial_list_records_each_axis_range():
    assert compile_recipe(recipe(pitch()), RIG).command_ranges == {"X": "stroke", "theta": "pitch"}
    spin = compile_recipe(recipe({"theta": {"locked": {"at": "3 rev"},
                                            "command_range": "continuous"}}), RIG)
    assert spin.command_ranges == {"X": "stroke", "theta": "continuous"}


def test_a_coarse_range_fails_naming_the_resolution_the_limit_and_the_fix():
    with pytest.raises(InputErrors) as exc:
        compile_recipe(recipe(pitch(command_range="continuous")), RIG)
    text = str(exc.value)
    # +-16 rev over 1-6 kHz: 0.567 deg a level at 15 deg (3.52 kHz), against the default
    # range's limit, which covers the motion
    assert ("theta command resolution 0.567 deg over the commanded range [-15, 15] deg exceeds "
            "the rig limit 0.1 deg (command range continuous (-5760..5760 deg over 1-6 kHz))") in text
    assert "select a narrower command range: axes.theta.command_range: pitch (0.0586 deg)" in text
    assert "trial 0000" in text


def test_a_range_that_does_not_cover_the_motion_fails():
    with pytest.raises(InputErrors, match="command frequency"):
        compile_recipe(recipe(pitch(amplitude="150 deg", frequency="0.2 Hz")), RIG)
    with pytest.raises(InputErrors, match=r"outside its command range pitch \(-120..120 deg"):
        compile_recipe(recipe({"theta": {"locked": {"at": "3 rev"}}}), RIG)


def test_an_unknown_range_lists_the_rig_files_ranges():
    with pytest.raises(InputErrors) as exc:
        compile_recipe(recipe(pitch(command_range="fine")), RIG)
    assert "theta has no command range 'fine'; the rig file names pitch (-120..120 deg over " \
           "5-10 kHz), continuous (-5760..5760 deg over 1-6 kHz)" in str(exc.value)


def _theta_step(path: Path) -> tuple[str, float]:
    """(range, theta's worst command step over all trials) of a shipped recipe."""
    loaded, trials = compile_file(path)
    name = trials.command_ranges["theta"]
    limit = loaded.rig.axes["theta"].command_map(name).resolution_limit
    return name, trials.usage()["theta"]["resolution"] * limit


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_every_shipped_recipe_commands_theta_finely_enough(path):
    """<= 0.1 deg for every recipe that does not turn continuously (issue 13); the vawt
    turns ~13 times over the +-16 rev range, at 0.10-0.56 deg (the worst at 0, 3.5 kHz:
    2 (3.5 kHz)^2 / 100 MHz x 32 rev / 5 kHz)."""
    name, step = _theta_step(path)
    if path.stem == "vawt":
        assert name == "continuous"
        assert step == pytest.approx(2 * 3500 ** 2 / (TB + 7000) * 32 * 360 / 5000 * DEG, rel=1e-3)
    else:
        assert name == "pitch" and step <= 0.1 * DEG


# --- the drive's setting -------------------------------------------------------------------
def test_drive_ranges_are_axis_equals_name():
    assert parse_drive_ranges(["theta=pitch"]) == {"theta": "pitch"}
    assert parse_drive_ranges(["X=a, theta=b"]) == {"X": "a", "theta": "b"}
    for bad, why in (("theta", "is not AXIS=RANGE"), ("W=pitch", "is not an axis"),
                     ("theta=a,theta=b", "two ranges")):
        with pytest.raises(InputError, match=why):
            parse_drive_ranges([bad])


def test_a_daq_run_needs_the_drive_set_to_the_trials_range():
    used = {"X": "stroke", "theta": "pitch"}
    rig = RIG.driven(used)
    assert check_drive_ranges(used, rig, ["X=stroke,theta=pitch"], emulated=False) == used
    with pytest.raises(InputError, match="theta's drive range is not confirmed"):
        check_drive_ranges(used, rig, ["X=stroke"], emulated=False)
    # the emulated drives are set to what the trials use, unless the option is given
    assert check_drive_ranges(used, rig, None, emulated=True) == used
    with pytest.raises(InputError, match="theta's drive range is not confirmed"):
        check_drive_ranges(used, rig, ["X=stroke"], emulated=True)
    with pytest.raises(InputError, match="the theta drive is set to 'continuous'"):
        check_drive_ranges(used, rig, ["X=stroke,theta=continuous"], emulated=True)
    with pytest.raises(InputError, match="Y has one command map"):
        check_drive_ranges(used, rig, ["Y=pitch", "theta=pitch"], emulated=True)


def _cps(*args, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "COLUMNS": "200"}
    return subprocess.run([str(CPS), *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=120)


@pytest.mark.parametrize("args, first", [
    (("--device", "emulated", "--drive-ranges", "X=stroke"),
     "--drive-ranges: theta's drive range is not confirmed: the trials drive theta over its "
     "command range 'pitch' (-120..120 deg over 5-10 kHz); set the drive to it (ClearPath "
     "MSP) and pass --drive-ranges theta=pitch"),
    (("--device", "emulated", "--drive-ranges", "X=stroke,theta=continuous"),
     "--drive-ranges: the theta drive is set to 'continuous' (--drive-ranges) but the trials "
     "drive theta over 'pitch'"),
])
def test_cps_run_on_the_rig_refuses_an_unconfirmed_drive_range(tmp_path, args, first):
    out = tmp_path / "run.h5"
    done = _cps("run", str(ROOT / "recipes" / "scanning-piv.yaml"), "--backend", "daq", *args,
                "-o", str(out), cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert done.stderr.splitlines()[0].startswith(first), done.stderr
    assert "Traceback" not in done.stderr and not out.exists()
    assert not (tmp_path / "results").exists()


# --- the simulator ---------------------------------------------------------------------------
def test_the_sim_drives_and_records_the_counter_level():
    """A slow 5 deg sine on theta: the recorded frequency is 100 MHz over an even period,
    the recorded command is the position of that level on the pitch map (what the drive
    is told), and the sine takes as many levels as the closed form counts."""
    from cpsrecipe.runtime.sim.backend import SimBackend
    from cpsrecipe.runtime.supervisor import Run, supervise

    rig = RIG.driven({"theta": "pitch"})
    trials = compile_recipe(recipe(pitch("5 deg", "0.2 Hz")), RIG).trials
    out = []
    assert supervise(Run(rig, SimBackend(rig, RIG_PATH.parent, seed=3), trials, out.append)) is None
    data = out[0].segment.data
    hz = data["frequency"][:, 3].astype(float)
    cmd = data["command"][:, 3].astype(float)
    n = TB / hz
    assert np.all(np.abs(n - np.round(n)) < 1e-2)   # float32 records of ~13,000 ticks
    assert np.all(np.round(n) % 2 == 0)
    p0, p1, f0, f1 = (*rig.axes["theta"].command.position, *rig.axes["theta"].command.frequency)
    level = p0 + (TB / np.round(n) - f0) * (p1 - p0) / (f1 - f0)
    np.testing.assert_allclose(cmd, level, atol=1e-6)          # float32 of ~0.1 rad
    moving = cmd[np.abs(cmd - cmd[0]) > 0]
    assert len(np.unique(np.round(n))) == levels_between(
        (p0, p1, f0, f1), float(cmd.min()), float(cmd.max()))
    assert moving.size > 0
    # the encoder follows the staircase: within a level and the servo's lag of the command
    assert np.abs(data["measured"][:, 3] - cmd).max() < 0.2 * DEG


def test_the_staircase_reaches_the_sensor_as_the_servo_model_predicts():
    """In air, theta 30 deg at 1.5 Hz on the pitch range: the command's counter levels
    (uniform error of +-half a level, ~white at 4 levels a step) pass the drives' 4 ms
    smoothing and the 40 Hz servo to the payload's inertia.  Their Mz, beyond the
    commanded inertia load, matches the continuous-time estimate
    I sqrt(int |s^2 H(s)|^2 S_e df), S_e = (step^2 / 12) / (rate / 2), within 30 %."""
    from cpsrecipe.rig import payload_mass
    from cpsrecipe.runtime.sim.backend import SimBackend
    from cpsrecipe.runtime.supervisor import Run, supervise

    rig = RIG.driven({"theta": "pitch"})
    axes = {"theta": {"active": {"trajectory": "cosine", "amplitude": "30 deg",
                                 "frequency": "1.5 Hz"}}}
    trials = compile_recipe(recipe(axes), RIG).trials
    out = []
    assert supervise(Run(rig, SimBackend(rig, RIG_PATH.parent, seed=5), trials, out.append)) is None
    d = out[0].segment.data
    inertia = payload_mass(RIG, "theta")
    lag, start = int(round(RIG.lag / rig.dt)), int(round(2.0 / rig.dt))
    acc = d["acceleration"][start - lag: len(d["load"]) - lag, 3].astype(float)
    resid = d["load"][start:, 5] + inertia * acc
    # the estimate: levels over the cosine's positions, the servo and smoothing of the rig file
    cmap = (*rig.axes["theta"].command.position, *rig.axes["theta"].command.frequency)
    theta = 30 * DEG * np.cos(np.linspace(0, 2 * math.pi, 1001))
    step_rms = float(np.sqrt(np.mean(position_step(cmap, theta) ** 2)))
    w, z, tau, rate = 2 * math.pi * 40, 0.7, 0.004, 1000.0
    f = np.linspace(0.01, rate / 2, 100001)
    s = 2j * math.pi * f
    accel = s ** 2 * w ** 2 / (s ** 2 + 2 * z * w * s + w ** 2) / (1 + s * tau)
    staircase = inertia * math.sqrt(np.trapezoid(np.abs(accel) ** 2, f) * step_rms ** 2 / 12
                                    / (rate / 2))
    sensor = 0.2 * 2e-3 / 2          # 0.2 N m/V x 2 mV over 4 samples
    expected = math.hypot(staircase, sensor)
    assert float(np.std(resid)) == pytest.approx(expected, rel=0.3), (np.std(resid), expected)
    assert staircase > 2 * sensor     # what the test is about: the levels, not the noise


def test_the_vawt_follows_its_pitch_through_the_continuous_ranges_levels():
    """The vawt over theta's continuous range (0.10-0.56 deg levels) and X's orbit range:
    the trial completes (over 5-10 kHz its 2.6 deg levels saturate Mx), the command stays
    within half a level of the exact pitch, and the encoder, a lag later, within a level."""
    from cpsrecipe.runtime.plan import trial_plan
    from cpsrecipe.runtime.sim.backend import SimBackend
    from cpsrecipe.runtime.supervisor import Run, supervise

    loaded, trials = compile_file(ROOT / "recipes" / "vawt.yaml")
    assert trials.command_ranges == {"X": "orbit", "theta": "continuous"}
    rig = loaded.rig.driven(trials.command_ranges)
    out = []
    assert supervise(Run(rig, SimBackend(rig, RIG_PATH.parent, seed=2), list(trials.trials),
                         out.append)) is None
    assert out[0].status == "complete", out[0].exit_reason
    d = out[0].segment.data
    exact = trial_plan(trials.trials[0], rig).traj[: len(d["command"]), 3, 0]
    cmd, meas = d["command"][:, 3].astype(float), d["measured"][:, 3].astype(float)
    cmap = (*rig.axes["theta"].command.position, *rig.axes["theta"].command.frequency)
    half = 0.5 * position_step(cmap, exact)
    assert np.all(np.abs(cmd - exact) <= half + 1e-5)          # float32 of up to 82 rad
    lag = int(round(rig.lag / rig.dt))
    tl = trials.trials[0].timeline
    k0, k1 = int(tl.record_start / rig.dt), int(tl.record_end / rig.dt)
    err = meas[k0 + lag:k1] - exact[k0:k1 - lag]
    assert np.abs(err).max() < position_step(cmap, 0.0)        # 0.56 deg

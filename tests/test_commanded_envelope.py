"""Every commanded sample inside the envelope (issue 13, item 3).

Closed forms of the two blend shapes, the blend weights the runtime steps through,
and a blend's peak commanded speed and acceleration -- found by preflight in the
simulated command -- against the analytic bound w'max e / T, w''max e / T^2.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from cpsrecipe.loading import compile_file
from cpsrecipe.runtime.preflight import preflight
from cpsrecipe.schedule import BLEND_PEAKS, mode_samples, smoothstep, smoothstep_derivatives

ROOT = Path(__file__).resolve().parents[1]

# (s, w, w', w'') at the ends and the mid-point, by hand from w = 3 s^2 - 2 s^3 (eq. 18)
# and w = 10 s^3 - 15 s^4 + 6 s^5
CLOSED_FORMS = {
    "cubic": [(0.0, 0.0, 0.0, 6.0), (0.5, 0.5, 1.5, 0.0), (1.0, 1.0, 0.0, -6.0)],
    "quintic": [(0.0, 0.0, 0.0, 0.0), (0.5, 0.5, 1.875, 0.0), (1.0, 1.0, 0.0, 0.0)],
}


@pytest.mark.parametrize("shape", sorted(CLOSED_FORMS))
def test_smoothstep_and_its_derivatives_at_the_ends_and_the_middle(shape):
    for s, w, dw, ddw in CLOSED_FORMS[shape]:
        got = smoothstep_derivatives(np.array([s]), shape)
        assert [float(g[0]) for g in got] == pytest.approx([w, dw, ddw], abs=1e-12)
        assert float(smoothstep(np.array([s]), shape)[0]) == pytest.approx(w, abs=1e-12)


@pytest.mark.parametrize("shape", sorted(CLOSED_FORMS))
def test_smoothstep_derivatives_are_the_derivatives_of_w(shape):
    """w' and w'' against central differences of w itself (not of the same formulas)."""
    h = 1e-5
    s = np.linspace(0.01, 0.99, 99)
    w = lambda x: smoothstep(x, shape)  # noqa: E731
    _, dw, ddw = smoothstep_derivatives(s, shape)
    assert np.allclose(dw, (w(s + h) - w(s - h)) / (2 * h), atol=1e-8)
    assert np.allclose(ddw, (w(s + h) - 2 * w(s) + w(s - h)) / h ** 2, atol=1e-4)


def test_blend_peaks_are_the_maxima_of_w_prime_and_w_second():
    s = np.linspace(0.0, 1.0, 200_001)
    for shape, (top1, top2) in BLEND_PEAKS.items():
        _, dw, ddw = smoothstep_derivatives(s, shape)
        assert np.abs(dw).max() == pytest.approx(top1, rel=1e-9)
        assert np.abs(ddw).max() == pytest.approx(top2, rel=1e-8)
    # the quintic's |w''| peaks at s = (3 - sqrt 3) / 6 with 10 / sqrt 3
    s0 = (3 - math.sqrt(3)) / 6
    assert float(smoothstep_derivatives(np.array([s0]), "quintic")[2][0]) == \
        pytest.approx(10 / math.sqrt(3), rel=1e-12)


def _blend_axis(shape: str, T: float):
    from cpsrecipe.trials import AxisPlan, SwitchPlan

    return AxisPlan(start_mode="passive", start_position=0.0,
                    switches=[SwitchPlan(to="active", blend=T, blend_shape=shape, time=0.5)])


@pytest.mark.parametrize("shape", ["cubic", "quintic"])
def test_blend_weights_step_through_w_and_its_time_derivatives(shape):
    T, rate = 0.2, 1000.0
    tau = np.arange(0, 1001) / rate
    ms = mode_samples(_blend_axis(shape, T), tau, 1.0)
    inside = (tau >= 0.5 - 1e-9) & (tau < 0.5 + T - 1e-9)
    s = (tau[inside] - 0.5) / T
    w, dw, ddw = smoothstep_derivatives(s, shape)
    assert np.allclose(ms.weight[inside], w) and np.allclose(ms.rate[inside], dw / T)
    assert np.allclose(ms.rate2[inside], ddw / T ** 2)
    assert np.all(ms.weight[tau > 0.5 + T + 1e-9] == 1.0)
    # the commanded acceleration as the blend starts, the second difference of w over its
    # first two steps: 6 / T^2 - 12 dt / T^3 for the cubic (a step from 0), 60 dt / T^3 for
    # the quintic (none: w'' starts at 0)
    first = np.flatnonzero(inside)[0]
    start = np.diff(ms.weight[first:first + 3], 2)[0] * rate ** 2
    if shape == "cubic":
        assert start == pytest.approx(6 / T ** 2 - 12 / rate / T ** 3, rel=1e-3)
    else:
        assert start == pytest.approx(60 / rate / T ** 3, rel=0.05) and start < 0.06 * 6 / T ** 2


# --- a blend in the simulated command: still water, the passive axis at rest ----------
GAP = math.radians(20.0)     # passive at 0, the active hold at 20 deg
BLEND = 0.2                  # s


def _still_water_blend(tmp_path: Path, shape: str) -> Path:
    rigs = tmp_path / "rigs"
    rigs.mkdir()
    shutil.copy(ROOT / "recipes" / "rigs" / "isu-4axis.yaml", rigs / "isu-4axis.yaml")
    recipe = {
        "recipe": f"blend-{shape}", "rig": "rigs/isu-4axis.yaml",
        "model": {"profile": "plate", "chord": "10 cm", "span": "30 cm"},
        "flow": {"U": 0},
        "trial": {"duration": "1.5 s", "settle": {"before": "0.2 s", "after": "0.2 s"}},
        "axes": {"X": "locked", "Y": "locked", "Z": "locked", "theta": {
            "start": "passive",
            # a large virtual inertia: the payload's own inertial moment barely moves it
            "passive": {"inertia": "1 kg m^2", "load": "Mz", "limits": ["-60 deg", "60 deg"]},
            "active": {"trajectory": "hold", "position": "20 deg"},
            "switches": [{"to": "active", "time": "0.5 s",
                          "blend": {"time": f"{BLEND} s", "shape": shape}}]}},
        "simulation": {"hydro": "none"},
    }
    path = tmp_path / f"blend-{shape}.yaml"
    path.write_text(yaml.safe_dump(recipe))
    return path


@pytest.mark.parametrize("shape", ["cubic", "quintic"])
def test_a_blends_peak_command_matches_the_analytic_bound(tmp_path, shape):
    """x = p + w (x_act - p) with p at rest: peak speed w'max e / T and acceleration
    w''max e / T^2 (6 e / T^2 cubic, 10 / sqrt(3) e / T^2 quintic), in the command the
    simulated kernel sends."""
    path = _still_water_blend(tmp_path, shape)
    _, trials = compile_file(path, [])
    report = preflight(trials, recipe_path=path)
    assert report.violations == []
    (theta,) = [p for p in report.peaks if p.axis == "theta"]
    top1, top2 = BLEND_PEAKS[shape]
    assert theta.position == pytest.approx(GAP, abs=math.radians(0.1))   # the counter's level
    assert theta.speed == pytest.approx(top1 * GAP / BLEND, rel=0.01)
    dt, bound = 1e-3, top2 * GAP / BLEND ** 2
    # the sampled second difference stays within the bound, less than a step below it
    assert bound * (1 - 3 * dt / BLEND) <= theta.acceleration <= bound * 1.001
    t = theta.acceleration_step * dt - 0.2 - 0.5      # from the blend's start
    if shape == "cubic":     # at the start (and the end) of the blend
        assert min(abs(t), abs(t - BLEND)) < 3 * dt
    else:                    # where w'' peaks, s = (3 -+ sqrt 3) / 6
        s = t / BLEND
        assert min(abs(s - (3 - math.sqrt(3)) / 6), abs(s - (3 + math.sqrt(3)) / 6)) < 0.01


# --- the static switch steps, flown: preflight measures what switch_steps predicts ------
def test_preflight_measures_the_switch_steps_the_static_rule_predicts(tmp_path, monkeypatch):
    """theta = 10 deg cos(2 pi t) locked at 0.25 s (moving at 2 pi 10 deg/s) and sent back
    at 1.5 s (to -10 deg, from the 0.063 deg it was held at): with the static rule taken
    out, preflight finds the same velocity step (62.8 deg/s in one step) and position step
    (10.06 deg in one step), at the same samples, and names the switches."""
    from cpsrecipe import envelope

    monkeypatch.setattr(envelope, "RULES",
                        tuple(r for r in envelope.RULES if r is not envelope.switch_steps))
    rigs = tmp_path / "rigs"
    rigs.mkdir()
    shutil.copy(ROOT / "recipes" / "rigs" / "isu-4axis.yaml", rigs / "isu-4axis.yaml")
    path = tmp_path / "lock.yaml"
    path.write_text(yaml.safe_dump({
        "recipe": "lock", "rig": "rigs/isu-4axis.yaml",
        "model": {"profile": "plate", "chord": "10 cm", "span": "30 cm"}, "flow": {"U": 0},
        "trial": {"duration": "4 s"}, "simulation": {"hydro": "none"},
        "axes": {"X": "locked", "Y": "locked", "Z": "locked", "theta": {
            "start": "active", "locked": {},
            "active": {"trajectory": "sine", "amplitude": "10 deg", "frequency": "1 Hz",
                       "phase": "90 deg"},
            "switches": [{"to": "locked", "time": "0.25 s"}, {"to": "active", "time": "1.5 s"}]}}}))
    _, trials = compile_file(path, [])
    report = preflight(trials, recipe_path=path)
    lines = [l.split("preflight: trial 0000: ")[-1] for l in report.violations]
    speed = next(l for l in lines if l.startswith("theta speed"))
    accel = next(l for l in lines if l.startswith("theta acceleration"))
    (theta,) = [p for p in report.peaks if p.axis == "theta"]
    # 10.06 deg in one 1 ms step, within the counter's 0.1 deg levels
    assert math.degrees(theta.speed) == pytest.approx(10.06e3, rel=0.02)
    assert speed.endswith("at t=1.500 s (locked -> active switch)"), speed
    # 2 pi 10 deg/s sin(2 pi 0.249 s) = 62.82 deg/s stopped within one step
    assert math.degrees(theta.acceleration) == pytest.approx(62.82e3, rel=1e-3)
    assert accel.endswith("at t=0.250 s (active -> locked switch)"), accel


def test_the_in_air_match_tells_the_blend_shapes_apart(tmp_path):
    """An in-air run corrects a water run with the same prescribed kinematics: a quintic
    blend commands another motion than a cubic one of the same length."""
    from cpsrecipe.analysis.corrections import kinematics_key

    keys = []
    for shape in ("cubic", "quintic"):
        folder = tmp_path / shape
        folder.mkdir()
        _, trials = compile_file(_still_water_blend(folder, shape), [])
        keys.append(kinematics_key(trials.trials[0]))
    assert keys[0] != keys[1]

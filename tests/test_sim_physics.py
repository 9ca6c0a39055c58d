"""The simulated rig (runtime/sim) through the SimBackend and the supervisor, and a
whole recipe through ``run_trials`` into an HDF5 file read back with the store.

Paper section 2.4 (11 ms command -> position lag, Fig. 5), Table 1 (20,000-count
theta encoder), section 3.1 (in-air inertia runs, tare) and the results contract.
"""

from __future__ import annotations

import hashlib
import json
import math
import shutil
from datetime import datetime
from pathlib import Path

import numpy as np
import pytest

from cpsrecipe.compiler import compile_recipe
from cpsrecipe.loading import load_rig, validate
from cpsrecipe.recipe import Recipe
from cpsrecipe.resolution import position_step
from cpsrecipe.rig import AXES, LOAD_CHANNELS, payload_mass
from cpsrecipe.runtime.runner import run_source, run_trials
from cpsrecipe.runtime.sim.backend import SimBackend
from cpsrecipe.runtime.store import open_results, read_trial
from cpsrecipe.runtime.supervisor import Run, supervise
from cpsrecipe.yamlsource import SourceMap

ROOT = Path(__file__).resolve().parents[1]
RIG_PATH = ROOT / "recipes" / "rigs" / "isu-4axis.yaml"
RIG, _ = load_rig(RIG_PATH)
DT = RIG.dt
CALIB = np.asarray(RIG.ft_sensor.calibration, dtype=float)
X, Y, Z, TH = range(4)


def compile_dict(data: dict):
    recipe = validate(Recipe, data, SourceMap(), attach_source=True)
    return compile_recipe(recipe, RIG)


def recipe(axes: dict, *, duration="3 s", settle=None, flow=None, sweep=None, name="sim-test"):
    data = {"recipe": name, "rig": "rigs/isu-4axis.yaml",
            "model": {"profile": "NACA0012", "chord": "0.1 m", "span": "0.2 m", "pivot": 0.25},
            "flow": flow or {"U": 0, "medium": "air"},
            "trial": {"duration": duration, **({"settle": settle} if settle else {})},
            "axes": axes, "simulation": {"hydro": "none"}}
    if sweep:
        data["sweep"] = sweep
    return data


def supervised(trials, seed=0):
    """Run trials through the supervisor (HOMING, CALIBRATE, ..., SAVE) on a fresh
    SimBackend; returns the TrialOutcomes."""
    out = []
    be = SimBackend(RIG, RIG_PATH.parent, seed=seed)
    stopped = supervise(Run(RIG, be, list(trials), out.append))
    assert stopped is None
    return out, be


def lag_estimate(cmd, meas, n, max_lag=40):
    """Lag (steps) maximising the cross-correlation sum_k c[k] m[k + L] over the first
    ``n`` command samples (whole cycles, so the sum is not biased by a partial cycle),
    refined by a parabola through the peak."""
    c, m = cmd - cmd[:n].mean(), meas - meas[:n].mean()
    r = np.array([np.dot(c[:n], m[L:L + n]) for L in range(max_lag)])
    L = int(np.argmax(r))
    y0, y1, y2 = r[L - 1], r[L], r[L + 1]
    return L + 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)


# cosines over whole cycles: they start and end at rest (the envelope rules want that)
SINE_AXES = {"X": "locked", "Z": "locked",
             "Y": {"active": {"trajectory": "cosine", "amplitude": "2 cm", "frequency": "1 Hz"}},
             "theta": {"active": {"trajectory": "cosine", "amplitude": "30 deg",
                                  "frequency": "1.5 Hz"}}}


@pytest.fixture(scope="module")
def sine_run():
    trials = compile_dict(recipe(SINE_AXES, duration="4 s", settle={"before": "0.5 s"})).trials
    (outcome,), be = supervised(trials, seed=3)
    assert outcome.status == "complete"
    return outcome, be


# --------------------------------------------------------------------------- 9. lag
def test_measured_position_lags_command_by_rig_lag(sine_run):
    outcome, _ = sine_run
    d = outcome.segment.data
    k0 = int(round(1.5 / DT))          # after the start transient (motion starts at 0.5 s)
    n = int(round(2.0 / DT))           # 2 s: 2 cycles of Y (1 Hz), 3 of theta (1.5 Hz)
    for ax in (Y, TH):
        lag = lag_estimate(d["command"][k0:, ax], d["measured"][k0:, ax], n) * DT
        print(f"lag {AXES[ax]}: {lag * 1e3:.3f} ms")
        # Fig. 5: ~11 ms; the sim builds it from whole control steps plus the servo's group
        # delay, so +-1.5 ms (the brief's tolerance) is well above its ~0.1 ms residue
        assert lag == pytest.approx(RIG.lag, abs=1.5e-3), (AXES[ax], lag)


# --------------------------------------------------------------------------- 10. encoder
def test_theta_encoder_quantisation(sine_run):
    outcome, _ = sine_run
    theta = outcome.segment.data["measured"][:, TH]
    step = 2 * math.pi / RIG.axes["theta"].encoder.counts_per_rev
    counts = theta.astype(float) / step
    # recorded as float32 (the file's precision): ~1e-4 of a count at 1,700 counts, so
    # well-quantised data sit within 1e-3 of whole counts; unquantised ones spread to 0.5
    assert np.max(np.abs(counts - np.round(counts))) < 1e-3
    assert len(np.unique(np.round(counts))) > 1000        # it did move through many counts
    # the linear axes have no encoder model: the measurement is not on a 2 pi/20000 grid
    y = outcome.segment.data["measured"][:, Y] / step
    assert np.max(np.abs(y - np.round(y))) > 0.1


# --------------------------------------------------------------------------- 11. air inertia
def test_in_air_load_is_payload_inertia_and_tare_removes_bias(sine_run):
    outcome, be = sine_run
    d = outcome.segment.data
    load = d["load"]
    lag = int(round(RIG.lag / DT))
    I = payload_mass(RIG, "theta")              # 2e-4 kg m^2 about the axis below the sensor
    m, (cx, cy, _) = RIG.payload.mass, RIG.payload.centre_of_mass
    # the measured theta lags the command by the rig lag, and so does its acceleration
    start = int(round(1.5 / DT))
    acc = d["acceleration"][start - lag: len(load) - lag, TH]
    # the centre of mass off the axis (r = R(theta) c) adds -m (r x a_Y)_z = -m r_x Y'' to Mz
    th, ydd = d["command"][start - lag: len(load) - lag, TH], d["acceleration"][start - lag: len(load) - lag, Y]
    mz = load[start:, 5] + m * (cx * np.cos(th) - cy * np.sin(th)) * ydd
    coef = -np.dot(mz, acc) / np.dot(acc, acc)
    # the servo (40 Hz) follows 1.5 Hz with |H| = 1 and a ~0.1 ms phase residue; its
    # sampled velocity, and so its step-mean acceleration, carry a ~0.5 % in-phase deficit
    # from the zero-order-hold ripple (measured fit: -0.6 %): 3 % is ample
    assert coef == pytest.approx(I, rel=3e-2)
    resid = mz + I * acc
    # Mz noise: 0.2 N m/V x 2 mV / sqrt(4 samples) = 0.2 mN m per step, and the command's
    # counter levels (0.055-0.063 deg here) through the drive and the payload's inertia:
    # ~0.9 mN m (white-noise estimate, tests/test_command_resolution.py); allow 2 mN m
    assert np.std(resid) < 2e-3
    assert np.std(I * acc) > 3 * np.std(resid)             # the inertia load dominates
    # at rest (settle before the motion) the tared load is zero within the noise
    rest = load[: int(round(0.5 / DT)) - 5]
    sigma = rest.std(axis=0)
    n_cal = int(round(1.0 / DT))                            # CALIBRATE: 1 s of bias
    tol = 5 * sigma * math.sqrt(1 / len(rest) + 1 / n_cal)  # 5 sigma of mean + tare error
    assert np.all(np.abs(rest.mean(axis=0)) < tol), (rest.mean(axis=0), tol)
    # without the tare the same rest load would be U V_bias (+ the payload weight on Fz)
    untared = CALIB @ np.asarray(RIG.ft_sensor.bias)
    assert np.all(np.abs(untared) > 50 * tol)
    # the payload's weight m g at its centre of mass c: Fz = m g, (Mx, My) = m g (c_y, -c_x)
    cz_weight = payload_mass(RIG, "Z") * 9.80665
    at_rest = np.array([0, 0, cz_weight, cy * cz_weight, -cx * cz_weight, 0])
    assert np.allclose(be.controller.bias, RIG.ft_sensor.bias + np.linalg.inv(CALIB) @ at_rest,
                       atol=2e-4)


# --------------------------------------------------------------------------- 12. determinism
def test_same_seed_same_data_other_seed_other_noise():
    axes = {"X": "locked", "Z": "locked",
            "theta": {"active": {"trajectory": "cosine", "amplitude": "20 deg", "frequency": "1 Hz"}},
            "Y": {"passive": {"mass": "2 kg", "damping": 2, "stiffness": 50, "load": "Fy",
                              "limits": ["-0.2 m", "0.2 m"]}}}
    trials = compile_dict(recipe(axes, duration="1 s")).trials
    a, _ = supervised(trials, seed=11)
    b, _ = supervised(trials, seed=11)
    c, _ = supervised(trials, seed=12)
    da, db, dc = a[0].segment.data, b[0].segment.data, c[0].segment.data
    assert sorted(da) == sorted(db)
    for key in da:
        assert np.array_equal(da[key], db[key]), key
    assert not np.array_equal(da["volts"], dc["volts"])
    assert not np.array_equal(da["load"], dc["load"])
    # the passive Y is driven by the (noisy) load, so it differs; the active theta does not
    assert not np.array_equal(da["command"][:, Y], dc["command"][:, Y])
    assert np.array_equal(da["command"][:, TH], dc["command"][:, TH])
    # noise is noise: the two seeds' volts differ by about sqrt(2) x 2 mV RMS, until the
    # passive Y's commands reach different counter levels (each step's inertia load differs)
    parted = int(np.flatnonzero(da["command"][:, Y] != dc["command"][:, Y])[0])
    assert parted > 20
    diff = (da["volts"][: 4 * parted] - dc["volts"][: 4 * parted]).std()
    assert 0.5 * math.sqrt(2) * 2e-3 < diff < 2 * math.sqrt(2) * 2e-3


# --------------------------------------------------------------------------- 13. run_trials
RECIPE_TEXT = """\
recipe: sim-contract
description: two short trials for the results contract
rig: rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 0.1 m, span: 0.2 m, pivot: 0.25}
flow: {U: 0.1 m/s}
params: {h0: 1 cm}
sweep:
  grid:
    f: [1 Hz, 2 Hz]
derive:
  two_f: 2 * f
trial:
  duration: 0.5 s
  settle: {before: 0.1 s}
axes:
  X: locked
  Z: locked
  Y:
    active: {trajectory: cosine, amplitude: h0, frequency: f}   # 0.5 s: whole half cycles
  theta:
    passive: {inertia: 0.01, stiffness: 0.2, damping: 0.01, load: Mz, limits: [-60 deg, 60 deg]}
simulation: {hydro: none}
"""


def test_run_trials_results_contract(tmp_path):
    (tmp_path / "pyproject.toml").write_text("[project]\nname = 'scratch'\n")
    (tmp_path / "rigs").mkdir()
    shutil.copy(RIG_PATH, tmp_path / "rigs" / "isu-4axis.yaml")
    path = tmp_path / "sim-contract.yaml"
    path.write_text(RECIPE_TEXT)
    src = run_source(path)
    out = tmp_path / "results" / "run.h5"
    report = run_trials(src, backend="sim", seed=42, output=out, log="full")
    assert report.stopped is None
    ids = [t.id for t in src.trials.trials]
    assert len(ids) == 2 and report.ran == ids
    assert all(s == "complete" for s in report.statuses.values())

    rate = RIG.control_rate
    with open_results(out) as f:
        root = dict(f.attrs)
        for key in ("format", "format_version", "cps_version", "created", "backend", "device",
                    "seed", "recipe_name", "recipe_sha256", "recipe", "rig", "trial_list"):
            assert key in root, key
        text = lambda v: v.decode() if isinstance(v, bytes) else str(v)  # noqa: E731
        assert text(root["format"]) == "cps-results"
        datetime.fromisoformat(text(root["created"]))          # a timestamp
        assert text(root["cps_version"]) and text(root["device"]) == "sim"
        assert int(root["format_version"]) == 1
        assert text(root["backend"]) == "sim" and int(root["seed"]) == 42
        assert text(root["recipe_name"]) == "sim-contract"
        assert text(root["recipe"]) == RECIPE_TEXT
        assert text(root["recipe_sha256"]) == hashlib.sha256(RECIPE_TEXT.encode()).hexdigest()
        assert text(root["rig"]) == RIG_PATH.read_text()
        listed = json.loads(text(root["trial_list"]))
        assert [t["id"] for t in listed["trials"]] == ids

        for trial in src.trials.trials:
            got = read_trial(f, trial.id)
            ds, da = got["datasets"], got["dataset_attrs"]
            n = int(math.floor(trial.timeline.total * rate + 1e-9)) + 1
            assert got["status"] == "complete" and got["exit_reason"] == "completed"
            assert got["repeat"] == trial.repeat
            assert isinstance(got["attrs"]["params"], str)       # stored as JSON text
            assert json.loads(got["attrs"]["params"]) == got["params"]
            assert got["params"] == pytest.approx(dict(trial.params))
            assert {"f", "h0", "two_f"} <= set(got["params"])   # sweep, param and derived
            for k, v in trial.params.items():           # each scalar param as an attr
                assert got["attrs"][k] == pytest.approx(v), k
            assert ds["time"].shape == (n,) and da["time"]["units"] == "s"
            np.testing.assert_allclose(ds["time"], np.arange(n) / rate)
            assert ds["load"].shape == (n, 6)
            assert list(da["load"]["columns"]) == list(LOAD_CHANNELS)
            assert da["load"]["units"]
            assert ds["raw/volts"].shape == (4 * n, 6) and da["raw/volts"]["units"] == "V"
            for ax in AXES:
                rotary = RIG.axes[ax].rotary
                u = "rad" if rotary else "m"
                want = {"command": u, "measured": u, "velocity": f"{u}/s",
                        "acceleration": f"{u}/s^2", "mode": ""}
                for sig, unit in want.items():
                    name = f"axes/{ax}/{sig}"
                    assert ds[name].shape == (n,), name
                    assert da[name]["units"] == unit, name
            assert ds["axes/Y/mode"].dtype == np.int8
            assert set(np.unique(ds["axes/Y/mode"])) == {1}
            assert set(np.unique(ds["axes/theta/mode"])) == {2}
            assert set(np.unique(ds["axes/X/mode"])) == {0}
            # the stored Y command is the counter level nearest the trajectory: within half
            # a level (0.03 mm, cpsrecipe.resolution) and float32
            t = ds["time"] - trial.timeline.settle_before
            want_y = 0.01 * np.cos(2 * np.pi * trial.params["f"] * np.clip(t, 0, None))
            y_map = RIG.axes["Y"].command
            half = 0.5 * position_step((*y_map.position, *y_map.frequency), 0.01)
            np.testing.assert_allclose(ds["axes/Y/command"], want_y, atol=half + 1e-7)
            states = [e[1] for e in got["events"]]
            assert "RUNNING" in states and "SAVE" in states
            ev = f["trials"][got["id"]]["events"]      # read_trial returns it decoded
            assert text(ev.attrs["units"]) == "s" and len(ev) == len(got["events"])


@pytest.mark.parametrize("w_dt, z", [(0.01, 0.7), (0.19, 1.0), (1.3, 0.3), (7.0, 2.0), (60.0, 0.05)])
def test_servo_discretisation_matches_scipy_expm(w_dt, z):
    """The plant's own exp(M) (no scipy.linalg at start-up) against scipy's, over servo
    bandwidth x step from far below to far above the rig's (2 pi 30 Hz x 1 ms = 0.19),
    critically damped and stiff cases included; and it is a zero-order hold: the input
    column integrates the state matrix's exponential."""
    from scipy.linalg import expm as scipy_expm

    from cpsrecipe.runtime.sim.plant import expm

    A = np.array([[0.0, 1.0], [-w_dt * w_dt, -2 * z * w_dt]])
    M = np.zeros((3, 3))
    M[:2, :2], M[:2, 2] = A, [0.0, w_dt * w_dt]
    E = expm(M)
    ref = scipy_expm(M)
    assert np.allclose(E, ref, rtol=1e-12, atol=1e-14), (E, ref)
    assert np.array_equal(E[2], [0.0, 0.0, 1.0])
    # zero-order hold: gamma = int_0^dt e^(A s) ds B, so A gamma = (phi - I) B
    phi, gamma, B = E[:2, :2], E[:2, 2], M[:2, 2]
    assert np.allclose(A @ gamma, (phi - np.eye(2)) @ B, rtol=1e-10, atol=1e-13)

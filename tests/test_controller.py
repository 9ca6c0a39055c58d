"""The controller kernel on its own (no plant): paper sections 2.2, 2.3, 3 and 4.1.2.

Every test drives :func:`cpsrecipe.runtime.kernel.controller_step` through
:class:`Controller.step` with synthetic sensor volts built from a known load
through the inverse calibration matrix (plus the bias the controller has
tared), so what is measured is the controller alone: the virtual dynamics,
the filter, the trajectories, the mode switches and the faults.

Reference values are written out independently here (closed forms, the
paper's equations typed in literally, a 3x3 linear solve for the trapezoidal
rule) rather than calling back into the code under test.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from cpsrecipe.compiler import compile_recipe
from cpsrecipe.loading import load_rig, validate
from cpsrecipe.recipe import Recipe
from cpsrecipe.runtime import kernel as K
from cpsrecipe.runtime.controller import Controller
from cpsrecipe.runtime.plan import MAX_SECTIONS, StepPlan, no_blend, rig_arrays, trial_plan
from cpsrecipe.yamlsource import SourceMap

ROOT = Path(__file__).resolve().parents[1]
RIG, _ = load_rig(ROOT / "recipes" / "rigs" / "isu-4axis.yaml")
CALIB = np.asarray(RIG.ft_sensor.calibration, dtype=float)
CALIB_INV = np.linalg.inv(CALIB)
BIAS = np.asarray(RIG.ft_sensor.bias, dtype=float)   # the controller is told this bias (tared)
RANGE = float(RIG.ft_sensor.range)
N_SUB = int(round(RIG.ft_sensor.rate / RIG.control_rate))   # 4 sensor samples per step
DT = RIG.dt                                                 # 1 ms
X, Y, Z, TH = range(4)
FX, FY, FZ, MX, MY, MZ = range(6)


# --------------------------------------------------------------------------- helpers
def volts_for(load6, n_sub: int = N_SUB) -> np.ndarray:
    """Sensor-frame load -> the volts an ideal (noise-free) sensor would give."""
    v = CALIB_INV @ np.asarray(load6, dtype=float) + BIAS
    return np.tile(v, (n_sub, 1))


def hand_plan(n: int, modes: dict[int, object], passive: dict[int, dict] | None = None,
              traj: np.ndarray | None = None, weight: np.ndarray | None = None) -> StepPlan:
    """A StepPlan built by hand: ``modes`` axis -> code or (n,) codes (others locked);
    ``passive`` axis -> dict(m, b, k, load, frame, lo, hi)."""
    mode = np.zeros((n, 4), dtype=np.int8)
    for ax, m in modes.items():
        mode[:, ax] = m
    rows = np.zeros((4, K.N_PASSIVE))
    rows[:, K.P_MASS] = 1.0
    rows[:, K.P_LO], rows[:, K.P_HI] = -np.inf, np.inf
    for ax, p in (passive or {}).items():
        rows[ax, K.P_MASS], rows[ax, K.P_DAMP], rows[ax, K.P_STIFF] = p["m"], p.get("b", 0.0), p.get("k", 0.0)
        rows[ax, K.P_LOAD] = p["load"]
        rows[ax, K.P_FRAME] = p.get("frame", 0)
        rows[ax, K.P_LO], rows[ax, K.P_HI] = p.get("lo", -np.inf), p.get("hi", np.inf)
    limits, cmap = rig_arrays(RIG)
    return StepPlan(n, DT, np.zeros((n, 4, 3)) if traj is None else traj, mode,
                    no_blend(n) if weight is None else weight, rows,
                    np.zeros((4, K.MAX_EXTRA, 4)), np.zeros((4, MAX_SECTIONS, 6)), limits, cmap,
                    np.zeros(4))


def drive(plan: StepPlan, load, *, theta_meas=0.0, start=None, volts=None, ctrl=None,
          k0: int = 0, k1: int | None = None):
    """Step the controller over [k0, k1) of ``plan``; ``load`` is a (n, 6) sensor-frame
    load or a function k -> load6; ``volts`` (optional) a function k -> (N_SUB, 6) volts.
    Returns a dict of per-step records (up to and including a faulting step)."""
    if ctrl is None:
        ctrl = Controller(CALIB, RANGE)
        ctrl.bias = BIAS.copy()
        ctrl.hold(np.zeros(4) if start is None else np.asarray(start, dtype=float))
    k1 = plan.n if k1 is None else k1
    n = k1 - k0
    rec = {name: np.full((n, 4), np.nan) for name in ("cmd", "vel", "acc", "px", "pv", "pa", "f", "hz")}
    rec["load"] = np.full((n, 6), np.nan)
    load_out, hz_out = np.zeros(6), np.zeros(4)
    status, last = K.OK, k0 - 1
    for j, k in enumerate(range(k0, k1)):
        if volts is not None:
            v = volts(k)
        else:
            v = volts_for(load(k) if callable(load) else load[k])
        th = theta_meas(k) if callable(theta_meas) else theta_meas
        status = ctrl.step(k, v, th, plan, load_out, hz_out)
        last = k
        s = ctrl.state
        rec["cmd"][j], rec["vel"][j], rec["acc"][j] = s[:, K.S_X], s[:, K.S_V], s[:, K.S_A]
        rec["px"][j], rec["pv"][j], rec["pa"][j] = s[:, K.S_PX], s[:, K.S_PV], s[:, K.S_PA]
        rec["f"][j], rec["hz"][j], rec["load"][j] = s[:, K.S_F], hz_out, load_out
        if status != K.OK:
            break
    rec.update(status=status, last=last, ctrl=ctrl)
    return rec


def trapezoid_reference(x, v, a, force, m, b, k, dt=DT):
    """The trapezoidal rule as its defining equations, solved as a 3x3 system:
    x1 = x + dt/2 (v + v1), v1 = v + dt/2 (a + a1), m a1 + b v1 + k x1 = force."""
    h = dt / 2
    A = np.array([[1.0, -h, 0.0], [0.0, 1.0, -h], [k, b, m]])
    rhs = np.array([x + h * v, v + h * a, force])
    return np.linalg.solve(A, rhs)


def compile_dict(data: dict):
    recipe = validate(Recipe, data, SourceMap(), attach_source=True)
    return compile_recipe(recipe, RIG)


def base_recipe(axes: dict, *, duration, params=None, derive=None, settle=None,
                clock=None, chord="0.1 m") -> dict:
    trial = {"duration": duration}
    if settle:
        trial["settle"] = settle
    if clock:
        trial["clock"] = clock
    return {"recipe": "controller-test", "rig": "rigs/isu-4axis.yaml",
            "model": {"profile": "NACA0012", "chord": chord, "span": "0.2 m", "pivot": 0.25},
            "flow": {"U": "0.1 m/s"}, "params": params or {}, "derive": derive or {},
            "trial": trial, "axes": axes, "simulation": {"hydro": "none"}}


def discrete_modes(x: np.ndarray, dt: float = DT) -> tuple[float, float]:
    """(omega_d, zeta) of a free linear 2nd-order response by Prony's method: the
    samples obey x[k+2] = c1 x[k+1] + c0 x[k] exactly; the roots of z^2 - c1 z - c0
    are the discrete poles, s = log(z) / dt."""
    A = np.column_stack([x[1:-1], x[:-2]])
    c1, c0 = np.linalg.lstsq(A, x[2:], rcond=None)[0]
    z = np.roots([1.0, -c1, -c0])
    s = np.log(z[np.argmax(z.imag)].astype(complex)) / dt
    return abs(s.imag), -s.real / abs(s)


def log_decrement(x: np.ndarray, dt: float = DT) -> tuple[float, float]:
    """(omega_d, zeta) from successive positive peaks (parabolic interpolation):
    delta = ln(x_i / x_{i+1}), zeta = delta / sqrt(4 pi^2 + delta^2)."""
    i = np.flatnonzero((x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:]) & (x[1:-1] > 0)) + 1
    y0, y1, y2 = x[i - 1], x[i], x[i + 1]
    frac = 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
    tp = (i + frac) * dt
    xp = y1 - 0.25 * (y0 - y2) * frac
    delta = np.mean(np.log(xp[:-1] / xp[1:]))
    period = np.mean(np.diff(tp))
    return 2 * math.pi / period, delta / math.sqrt(4 * math.pi ** 2 + delta ** 2)


def fit_sinusoid(t, y, w):
    """Least-squares y ~ c0 + A sin(w t + phi); returns (A, phi)."""
    M = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    s, c, _ = np.linalg.lstsq(M, y, rcond=None)[0]
    return math.hypot(s, c), math.atan2(c, s)


def wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


# --------------------------------------------------------------------------- 1. free decay
FREE_DECAY = [
    # (axis, load channel, m, b, k, x0): linear Y and rotary theta, light to moderate damping
    (Y, FY, 2.0, 1.0, 200.0, 0.05),        # omega_n 10 rad/s, zeta 0.025
    (Y, FY, 9.29, 11.4, 150.0, 0.10),      # eh-baseline heave: omega_n 4.02, zeta 0.153
    (TH, MZ, 0.0190, 0.002, 0.248, 0.3),   # eh-hybrid pitch: omega_n 3.61, zeta 0.0146
    (TH, MZ, 1.55e-3, 0.01, 0.2447, 0.2),  # omega_n 12.6, zeta 0.257
]


@pytest.mark.parametrize("ax, ch, m, b, k, x0", FREE_DECAY)
def test_free_decay_frequency_and_damping(ax, ch, m, b, k, x0):
    wn = math.sqrt(k / m)
    zeta = b / (2 * math.sqrt(k * m))
    wd = wn * math.sqrt(1 - zeta ** 2)
    n = int(8 * 2 * math.pi / wd / DT)       # eight periods
    plan = hand_plan(n, {ax: K.MODE_PASSIVE}, {ax: dict(m=m, b=b, k=k, load=ch)})
    start = np.zeros(4)
    start[ax] = x0
    rec = drive(plan, np.zeros((n, 6)), start=start)
    assert rec["status"] == K.OK
    x = rec["cmd"][:, ax]
    # the passive model starts from the held displacement at rest (section 2.2)
    assert abs(x[0] - x0) < 1e-3 * x0
    # Prony fit from step 1 on (step 0 starts from the held state's a = 0, not -k x0 / m).
    # The trapezoidal rule is the bilinear map of the continuous poles; its frequency
    # warping is ~ (omega_n dt)^2 / 12 <= 1.3e-5 here, so 1e-4 is a tight bound.
    wd_fit, zeta_fit = discrete_modes(x[1:])
    assert wd_fit == pytest.approx(wd, rel=1e-4)
    assert zeta_fit == pytest.approx(zeta, rel=1e-4)
    # log decrement and peak spacing: peaks interpolated from 1 ms samples, good to ~1e-4
    wd_ld, zeta_ld = log_decrement(x)
    assert wd_ld == pytest.approx(wd, rel=1e-3)
    assert zeta_ld == pytest.approx(zeta, rel=2e-3)
    # and the amplitude follows the free-decay envelope x0 e^{-zeta wn t} / sqrt(1 - zeta^2)
    t = np.arange(n) * DT
    env = x0 * np.exp(-zeta * wn * t) / math.sqrt(1 - zeta ** 2)
    assert np.all(np.abs(x) <= env * (1 + 1e-2) + 1e-9 * x0)


# --------------------------------------------------------------------------- 2. forced response
FORCED = [(Y, FY, 2.0, 4.0, 200.0, 1.0, r) for r in (0.5, 0.9, 1.0, 1.1, 2.0)] + \
         [(TH, MZ, 1.55e-3, 0.0078, 0.2447, 0.01, r) for r in (0.5, 1.0, 2.0)]


@pytest.mark.parametrize("ax, ch, m, b, k, F0, ratio", FORCED)
def test_forced_response_matches_transfer_function(ax, ch, m, b, k, F0, ratio):
    """x = Im(F0 H e^{i w t}) with H = 1 / (k - m w^2 + i b w) in the steady state.

    Y is driven in the lab frame with the sensor turned by a constant theta = 0.5 rad
    (the lab Fy is split over the sensor's Fx, Fy), so the frame rotation is checked too.
    """
    wn = math.sqrt(k / m)
    zeta = b / (2 * math.sqrt(k * m))       # 0.1 (Y), 0.2 (theta)
    w = ratio * wn
    settle = 14.0 / (zeta * wn)             # transient e^{-zeta wn t} < 1e-6 by then
    n_fit = int(round(10 * 2 * math.pi / w / DT))   # ten whole periods
    n = int(settle / DT) + n_fit
    th = 0.5 if ax == Y else 0.0
    c, s = math.cos(th), math.sin(th)

    def load(kk):
        f = F0 * math.sin(w * kk * DT)
        out = np.zeros(6)
        if ch == FY:   # lab (0, f) -> sensor frame (rotated by -theta)
            out[FX], out[FY] = s * f, c * f
        else:
            out[ch] = f
        return out

    plan = hand_plan(n, {ax: K.MODE_PASSIVE}, {ax: dict(m=m, b=b, k=k, load=ch, frame=0)})
    rec = drive(plan, load, theta_meas=th)
    assert rec["status"] == K.OK
    t = np.arange(n)[-n_fit:] * DT
    x = rec["cmd"][-n_fit:, ax]
    H = 1.0 / (k - m * w ** 2 + 1j * b * w)
    amp, phase = fit_sinusoid(t, x, w)
    # trapezoidal = bilinear transform: H_d(w) = H((2/dt) tan(w dt/2)), off by
    # ~ (w dt)^2/12 / zeta <= 1e-4 near resonance: 1e-3 is ten times that (brief: ~1%)
    assert amp == pytest.approx(F0 * abs(H), rel=1e-3)
    assert abs(wrap(phase - np.angle(H))) < 1e-3
    # the driving force the model saw is the lab-frame load itself
    f = rec["f"][-n_fit:, ax]
    assert np.max(np.abs(f - F0 * np.sin(w * t))) < 1e-9 * F0


# --------------------------------------------------------------------------- 3. mass only
def test_mass_only_constant_force_is_exact():
    """m x'' = F: the trapezoidal rule integrates a constant acceleration exactly."""
    m, F, n = 2.0, 0.2, 2000           # x(2 s) = 0.2 m, inside the 0.375 m travel
    plan = hand_plan(n, {Y: K.MODE_PASSIVE}, {Y: dict(m=m, load=FY)})
    load = np.zeros((n, 6))
    load[:, FY] = F
    tk = (np.arange(n) + 1) * DT   # the held state at t = 0 is the initial condition
    # (a) a consistent start: the held state already carries a = F/m -> x = F t^2 / 2m
    ctrl = Controller(CALIB, RANGE)
    ctrl.bias = BIAS.copy()
    ctrl.hold(np.zeros(4))
    ctrl.state[Y, K.S_A] = F / m
    rec = drive(plan, load, ctrl=ctrl)
    x, v, a = rec["cmd"][:, Y], rec["vel"][:, Y], rec["acc"][:, Y]
    # rounding only: ~1e-16 per step, 2000 steps
    np.testing.assert_allclose(x, F * tk ** 2 / (2 * m), rtol=1e-11, atol=0)
    np.testing.assert_allclose(v, F * tk / m, rtol=1e-11, atol=0)
    np.testing.assert_allclose(a, F / m, rtol=1e-12)
    # (b) from a standstill (HOLD: a = 0, section 2.2) the first step averages a = 0 and
    # F/m, i.e. the force ramps in over one step: x_k = F dt^2 (k^2 - k + 1/2) / 2m with
    # k = t/dt, within F dt t / 2m (a half-step onset) of F t^2 / 2m.
    rec = drive(plan, load)
    x = rec["cmd"][:, Y]
    kk = np.arange(n) + 1.0
    np.testing.assert_allclose(x, F * DT ** 2 * (kk ** 2 - kk + 0.5) / (2 * m), rtol=1e-11)
    assert np.all(np.abs(x - F * tk ** 2 / (2 * m)) <= F * DT * tk / (2 * m) * (1 + 1e-9))
    np.testing.assert_allclose(rec["acc"][:, Y], F / m, rtol=1e-12)


# --------------------------------------------------------------------------- 4. Butterworth
def test_butterworth_equals_sosfilt_and_carries_state():
    data = base_recipe({
        "Y": {"passive": {"virtual_mass": "3 kg", "damping": 6, "stiffness": 120, "load": "Fy",
                          "frame": "sensor", "filter": {"cutoff": "10 Hz", "order": 4},
                          "limits": ["-0.3 m", "0.3 m"]}},
    }, duration="2 s")
    trial = compile_dict(data).trials[0]
    plan = trial_plan(trial, RIG)
    n = plan.n
    assert plan.passive[Y, K.P_FILTER] == 2          # order 4 -> two biquads
    sos = signal.butter(4, 10.0, btype="low", fs=RIG.control_rate, output="sos")
    np.testing.assert_allclose(plan.sos[Y, :2], sos, rtol=1e-15)
    # a rough load, different in each of the 4 sensor samples of a step
    rng = np.random.default_rng(7)
    sub = rng.normal(0.0, 0.5, (n, N_SUB)) + np.sin(2 * np.pi * 3 * np.arange(n) * DT)[:, None]
    volts_seq = np.empty((n, N_SUB, 6))
    for kk in range(n):
        for j in range(N_SUB):
            ld = np.zeros(6)
            ld[FY] = sub[kk, j]
            ld[FX] = 0.3 * sub[kk, j]            # cross-talk the calibration must undo
            volts_seq[kk, j] = CALIB_INV @ ld + BIAS
    # the decimated load: the mean of the step's volts through the calibration
    decimated = (CALIB @ (volts_seq.mean(axis=1) - BIAS).T)[FY]
    np.testing.assert_allclose(decimated, sub.mean(axis=1), atol=1e-12)
    expected = signal.sosfilt(sos, decimated)
    # run in two calls with the same Controller: the filter state is carried over
    half = n // 2
    first = drive(plan, None, volts=lambda kk: volts_seq[kk], k1=half)
    second = drive(plan, None, volts=lambda kk: volts_seq[kk], ctrl=first["ctrl"], k0=half)
    f = np.concatenate([first["f"][:, Y], second["f"][:, Y]])
    assert np.max(np.abs(f - expected)) < 1e-10
    # restarting the filter at the split would be visibly different
    restarted = signal.sosfilt(sos, decimated[half:])
    assert np.max(np.abs(restarted - expected[half:])) > 1e-2
    assert np.any(first["ctrl"].zi[Y] != 0.0)
    # and the passive model is driven by the filtered load
    x = np.concatenate([first["cmd"][:, Y], second["cmd"][:, Y]])
    st = np.zeros(3)
    for kk in range(n):
        st = trapezoid_reference(*st, expected[kk], 3.0, 6.0, 120.0)
        assert abs(x[kk] - st[0]) < 1e-12


# --------------------------------------------------------------------------- 5. ramped pitch
def eq9(t, f, theta0):
    """Paper eq. 9, literally."""
    ft = f * t
    if 0 <= t <= 6 / f:
        return ft / 6 * theta0 * math.sin(math.pi * ft ** 2 / 6)
    if 6 / f < t <= 36 / f:
        return theta0 * math.sin(2 * math.pi * (ft - 3))
    if 36 / f < t <= 42 / f:
        return (ft / 6 - 7) * theta0 * math.sin(math.pi * (ft - 42) ** 2 / 6)
    raise ValueError(t)


def eq9_rate(t, f, theta0):
    """d/dt of eq. 9, differentiated by hand."""
    ft = f * t
    if 0 <= t <= 6 / f:
        return theta0 * f * (math.sin(math.pi * ft ** 2 / 6) / 6
                             + ft / 6 * math.cos(math.pi * ft ** 2 / 6) * math.pi * ft / 3)
    if 6 / f < t <= 36 / f:
        return theta0 * 2 * math.pi * f * math.cos(2 * math.pi * (ft - 3))
    return theta0 * f * (math.sin(math.pi * (ft - 42) ** 2 / 6) / 6
                         + (ft / 6 - 7) * math.cos(math.pi * (ft - 42) ** 2 / 6)
                         * math.pi * (ft - 42) / 3)


def test_ramped_pitch_is_paper_eq9():
    theta0, St, c, U = math.radians(13.0), 0.6, 0.0762, 0.1
    f = St * U / (2 * c * math.sin(theta0))          # St = 2 f c sin(theta0) / U (eq. 10)
    data = base_recipe({"theta": {"active": {"trajectory": "ramped_sine", "amplitude": "theta0",
                                             "frequency": "f", "ramp_cycles": 3, "cycles": 30}}},
                       duration="42 / f", params={"theta0": "13 deg", "St": 0.6},
                       derive={"f": "St * U / (2 * chord * sin(theta0))"}, chord="7.62 cm")
    trial = compile_dict(data).trials[0]
    assert trial.params["f"] == pytest.approx(f, rel=1e-12)
    plan = trial_plan(trial, RIG)
    assert plan.n == int(math.floor(42 / f / DT + 1e-9)) + 1
    rec = drive(plan, np.zeros((plan.n, 6)))
    assert rec["status"] == K.OK
    t = np.arange(plan.n) * DT
    want_x = np.array([eq9(tt, f, theta0) for tt in t])
    want_v = np.array([eq9_rate(tt, f, theta0) for tt in t])
    # every step: the command is eq. 9 (to rounding) and so is its velocity
    assert np.max(np.abs(rec["cmd"][:, TH] - want_x)) < 1e-12
    assert np.max(np.abs(rec["vel"][:, TH] - want_v)) < 1e-9
    # the other axes stay locked at 0
    assert np.all(rec["cmd"][:, [X, Y, Z]] == 0.0)
    # continuity at the junctions t = 6/f and 36/f: one-sided limits of the compiled
    # trajectory (its own sampling function) agree, and eq. 9's pieces agree too
    active = trial.axes["theta"].active
    for tj in (6 / f, 36 / f):
        eps = 1e-9
        (x_l, x_r), (v_l, v_r), _ = active.sample(np.array([tj - eps, tj + eps]), "theta")
        vmax = 2 * math.pi * f * theta0
        assert abs(x_r - x_l) < 3 * vmax * eps
        assert abs(v_r - v_l) < 1e-6 * vmax
        assert eq9_rate(tj, f, theta0) == pytest.approx(vmax, rel=1e-12)     # left piece
        assert eq9_rate(tj + 1e-12, f, theta0) == pytest.approx(vmax, rel=1e-9)  # right piece
    # the sampled command has no step bigger than the motion allows
    assert np.max(np.abs(np.diff(rec["cmd"][:, TH]))) <= vmax * DT * (1 + 1e-6)


# --------------------------------------------------------------------------- 6. mode switches
HYB = dict(theta0=math.radians(30.0), f=0.5, I=0.01, b=0.004, blend=0.05)
HYB["kappa"] = HYB["I"] * (2 * math.pi * HYB["f"] * 1.3) ** 2   # detuned: passive departs


def hybrid_trial():
    data = base_recipe({
        "theta": {
            "start": "active",
            # a cosine starts and ends at rest; the switches at 90 and 270 deg then hand
            # over at peak velocity, the hardest case for the inheritance of x, v, a
            "active": {"trajectory": "cosine", "amplitude": "30 deg", "frequency": "f"},
            "passive": {"virtual_inertia": HYB["I"], "stiffness": HYB["kappa"], "damping": HYB["b"],
                        "load": "Mz", "limits": ["-120 deg", "120 deg"]},
            "switches": [
                {"to": "passive", "clock": "f", "at": "90 deg"},
                {"to": "active", "clock": "f", "at": "135 deg", "blend": "blend"},
                {"to": "passive", "clock": "f", "at": "270 deg"},
                {"to": "active", "clock": "f", "at": "315 deg", "blend": "blend"},
            ]}},
        duration="3 / f", params={"f": "0.5 Hz", "blend": "0.05 s"}, clock="f")
    return compile_dict(data).trials[0]


def test_switches_keep_the_command_continuous():
    trial = hybrid_trial()
    plan = trial_plan(trial, RIG)
    n, f, T = plan.n, HYB["f"], HYB["blend"]
    t = np.arange(n) * DT
    Mz = 0.02 * np.sin(2 * math.pi * 1.3 * t + 0.4)   # some external moment
    load = np.zeros((n, 6))
    load[:, MZ] = Mz
    rec = drive(plan, load)
    assert rec["status"] == K.OK
    x, v, a = rec["cmd"][:, TH], rec["vel"][:, TH], rec["acc"][:, TH]
    px, pv, pa = rec["px"][:, TH], rec["pv"][:, TH], rec["pa"][:, TH]
    w_act = 2 * math.pi * f
    xa = HYB["theta0"] * np.cos(w_act * t)
    va = -HYB["theta0"] * w_act * np.sin(w_act * t)
    aa = -HYB["theta0"] * w_act ** 2 * np.cos(w_act * t)

    # the schedule: phases 90/135/270/315 deg of every cycle; blends of T after 135, 315
    phase = (t * f) % 1.0
    eps = 1e-9
    want_mode = np.where(((phase >= 0.25 - eps) & (phase < 0.375 - eps))
                         | ((phase >= 0.75 - eps) & (phase < 0.875 - eps)),
                         K.MODE_PASSIVE, K.MODE_ACTIVE)
    assert np.array_equal(plan.mode[:, TH], want_mode)
    since = np.minimum(np.where(phase >= 0.375 - eps, phase - 0.375, 9.0),
                       np.where(phase >= 0.875 - eps, phase - 0.875, 9.0)) / f
    s = np.clip(since / T, 0.0, 1.0)
    blending = (want_mode == K.MODE_ACTIVE) & (since < T)
    want_w = np.where(blending, 3 * s ** 2 - 2 * s ** 3, 1.0)           # eq. 18
    # and its time derivatives w'(s)/T, w''(s)/T^2: the blended command's velocity and
    # acceleration are the derivatives of the blended position
    want_dw = np.where(blending, (6 * s - 6 * s ** 2) / T, 0.0)
    want_ddw = np.where(blending, (6 - 12 * s) / T ** 2, 0.0)
    assert np.max(np.abs(plan.weight[:, TH, K.W_VALUE] - want_w)) < 1e-12
    assert np.max(np.abs(plan.weight[:, TH, K.W_RATE] - want_dw)) < 1e-9
    # w'' jumps from -6/T^2 to 0 at s = 1: skip a step that rounding puts on either side
    edge = np.abs(since - T) < 1e-9
    assert np.max(np.abs(plan.weight[~edge, TH, K.W_RATE2] - want_ddw[~edge])) < 1e-6

    switch_ap = np.flatnonzero(np.diff(want_mode) == K.MODE_PASSIVE - K.MODE_ACTIVE) + 1
    switch_pa = np.flatnonzero(np.diff(want_mode) == K.MODE_ACTIVE - K.MODE_PASSIVE) + 1
    assert len(switch_ap) == 6 and len(switch_pa) == 6

    # reference controller (section 4.1.2), written from the paper's description
    I, b, kap = HYB["I"], HYB["b"], HYB["kappa"]
    ref = np.zeros((n, 3))
    cmd_state = np.zeros(3)
    pas = np.zeros(3)
    prev = K.MODE_LOCKED
    for kk in range(n):
        md, wk, dw, ddw = want_mode[kk], want_w[kk], want_dw[kk], want_ddw[kk]
        act = np.array([xa[kk], va[kk], aa[kk]])
        if md == K.MODE_PASSIVE:
            if prev != K.MODE_PASSIVE:
                pas = cmd_state.copy()            # inherit x, v, a
            pas = trapezoid_reference(*pas, Mz[kk], I, b, kap)
            cmd_state = pas.copy()
        elif wk < 1.0:
            pas = trapezoid_reference(*pas, Mz[kk], I, b, kap)   # passive keeps going
            # cmd = w act + (1 - w) pas, differentiated with the product rule
            d = act - pas
            cmd_state = np.array([wk * act[0] + (1 - wk) * pas[0],
                                  wk * act[1] + (1 - wk) * pas[1] + dw * d[0],
                                  wk * act[2] + (1 - wk) * pas[2] + 2 * dw * d[1] + ddw * d[0]])
        else:
            cmd_state = act
        ref[kk] = cmd_state
        prev = md
    np.testing.assert_allclose(x, ref[:, 0], rtol=0, atol=1e-11)
    np.testing.assert_allclose(v, ref[:, 1], rtol=0, atol=1e-9)
    np.testing.assert_allclose(a, ref[:, 2], rtol=0, atol=1e-6)

    # active -> passive: the passive model starts exactly from the active x, v, a
    for kk in switch_ap:
        # the step before is the plan's trajectory sample, bit for bit, and that is the
        # cosine (to rounding: the trajectory module orders the products differently)
        assert (x[kk - 1], v[kk - 1], a[kk - 1]) == tuple(plan.traj[kk - 1, TH])
        np.testing.assert_allclose(plan.traj[kk - 1, TH], [xa[kk - 1], va[kk - 1], aa[kk - 1]],
                                   rtol=1e-12, atol=1e-15)
        one = trapezoid_reference(x[kk - 1], v[kk - 1], a[kk - 1], Mz[kk], I, b, kap)
        np.testing.assert_allclose([px[kk], pv[kk]], one[:2], rtol=1e-12, atol=1e-14)
        # the kernel's a1 = (v1 - v) / (dt/2) - a cancels: rounding eps |v| / (dt/2) ~ 1e-12
        assert pa[kk] == pytest.approx(one[2], abs=1e-11)
        assert x[kk] == px[kk]
    # the passive segments really depart from the trajectory (else this proves little)
    dep = np.abs(x - xa)[want_mode == K.MODE_PASSIVE]
    assert dep.max() > 0.02

    # blend steps: cmd = w act + (1 - w) pas exactly, with pas the running passive model
    bl = np.flatnonzero(blending)
    # T / dt = 50 steps per blend (51 where rounding leaves s = 1 - 1e-13 at the 51st)
    assert 6 * 50 <= len(bl) <= 6 * 51
    np.testing.assert_allclose(x[bl], want_w[bl] * xa[bl] + (1 - want_w[bl]) * px[bl],
                               rtol=0, atol=1e-14)
    for kk in switch_pa:
        assert want_w[kk] == pytest.approx(0.0, abs=1e-12)   # s = 0: still the passive value
        assert x[kk] == pytest.approx(px[kk], abs=1e-14)
    after = bl[-1] + 1
    assert x[after] == xa[after]                               # s = 1: back on the trajectory

    # no jumps: the command's recorded velocity bounds every step, |dx| <= max|v| dt (1 + ..)
    # (a step of a smooth x is dt times its velocity somewhere in the step: the larger of
    # the end values plus dt^2 |a| / 2 covers it)
    dx = np.diff(x)
    vend = np.maximum(np.abs(v[1:]), np.abs(v[:-1]))
    amax = np.maximum(np.abs(a[1:]), np.abs(a[:-1]))
    assert np.all(np.abs(dx) <= vend * DT * (1 + 1e-6) + 0.5 * amax * DT ** 2)
    assert np.max(np.abs(dx)) <= np.max(np.abs(v)) * DT * (1 + 1e-3)
    # and each step is the trapezoid of the recorded velocity: residual dt^3/12 |x'''|; in a
    # blend x''' ~ w''' (act - pas) = 12/T^3 x 0.13 rad -> 1.0e-6 rad; elsewhere far less.
    # A jump, or a velocity that is not the command's derivative, would be >= 1e-4 rad.
    resid = np.abs(dx - DT * (v[1:] + v[:-1]) / 2)
    assert resid.max() < 2e-6
    # likewise the velocity is the trapezoid of the acceleration (a missing 2 w' (v_a - v_p)
    # term would leave ~ 0.1 rad/s), except where the acceleration jumps by w''(0) (act - pas)
    # / T^2 as a blend starts and ends (smoothstep is C1, not C2: 6/T^2 x 0.13 rad x dt/2 =
    # 0.16 rad/s there); the active -> passive switch is exactly trapezoidal
    dv = np.diff(v)
    vres = np.abs(dv - DT * (a[1:] + a[:-1]) / 2)
    in_blend = (plan.mode[:, TH] == K.MODE_ACTIVE) & (plan.weight[:, TH, K.W_VALUE] < 1.0)
    ends = np.flatnonzero(np.diff(in_blend.astype(int)) != 0) + 1     # first blend / first after
    smooth = np.ones(n - 1, dtype=bool)
    smooth[ends - 1] = False
    assert vres[smooth].max() < 2e-3
    assert vres[~smooth].max() > 0.05                       # the C1 corners are there
    # the blends are where the command moves fastest: its velocity there (w' (act - pas)
    # included) exceeds anything the cosine itself asks for
    assert np.max(np.abs(v[bl])) > np.max(np.abs(va))


# --------------------------------------------------------------------------- 7. extra term
def test_extra_term_heave_coupling_forced_oscillator():
    """I theta'' + b theta' + kappa theta = S h'' cos(theta) (section 3.2) with zero fluid
    load and h = h0 cos(w t): for small theta the steady pitch is the forced oscillator's
    response to -S h0 w^2 cos(w t)."""
    h0, f = 0.0191, 0.84
    I, f_n, zeta, S = 1.55e-3, 1.2, 0.1, 0.002
    w, wn = 2 * math.pi * f, 2 * math.pi * f_n
    kappa, b = I * wn ** 2, 2 * zeta * I * wn
    data = base_recipe({
        "Y": {"active": {"trajectory": "cosine", "amplitude": h0, "frequency": f}},
        "theta": {"passive": {"virtual_inertia": I, "stiffness": kappa, "damping": b,
                              "load": "Mz", "extra": [{"gain": S, "signal": "Y.acceleration",
                                         "factor": "cos(theta)"}],
                              "limits": ["-90 deg", "90 deg"]}}},
        duration="17 / f", params={"f": f})    # whole cycles: the cosine ends at rest
    trial = compile_dict(data).trials[0]
    plan = trial_plan(trial, RIG)
    n = plan.n
    rec = drive(plan, np.zeros((n, 6)))
    assert rec["status"] == K.OK
    t = np.arange(n) * DT
    # with no load at all (not even the payload's) the kernel realises its own S: the
    # recipe's less the payload's static moment -m c_x, which a real sensor carries
    # (tests/test_static_moment.py flies the whole S on the simulator)
    S = trial.axes["theta"].passive.extra[0].virtual_gain
    assert S == pytest.approx(0.002 + RIG.payload.mass * RIG.payload.centre_of_mass[0])
    # Y follows eq. 13 exactly and theta's drive is S * h'' * cos(theta)
    np.testing.assert_allclose(rec["cmd"][:, Y], h0 * np.cos(w * t), atol=1e-15)
    np.testing.assert_allclose(rec["acc"][:, Y], -h0 * w ** 2 * np.cos(w * t), atol=1e-13)
    # fit the last 8 periods (from 10.7 s of 20.2 s): the start transient has decayed by
    # e^{-zeta wn 10.7} = 3e-4 there
    fit = t >= t[-1] - 8 / f
    H = 1.0 / (kappa - I * w ** 2 + 1j * b * w)
    want = -S * h0 * w ** 2 * H          # complex amplitude of theta against cos(w t)
    amp, phase = fit_sinusoid(t[fit], rec["cmd"][fit, TH], w)
    # amplitude 0.041 rad: cos(theta) = 1 - 8.4e-4 at the peak (a ~ -6e-4 amplitude effect),
    # the transient's remnant < 3e-4: 0.5 % covers both with margin
    assert amp == pytest.approx(abs(want), rel=5e-3)
    # sin(w t + phi) = cos(w t + phi - pi/2)
    assert abs(wrap(phase - math.pi / 2 - np.angle(want))) < 5e-3
    assert 0.01 < amp < 0.05            # small theta, as the check assumes (0.041 rad)
    # step by step the drive is S h''_k cos(theta) with theta the pitch command so far
    # (the previous step's: theta is the axis being integrated), and Y's acceleration of
    # this very step (active axes are stepped first)
    st = np.zeros(3)
    th = rec["cmd"][:, TH]
    for kk in range(n):
        prev = th[kk - 1] if kk else 0.0
        st = trapezoid_reference(*st, S * rec["acc"][kk, Y] * math.cos(prev), I, b, kappa)
        assert abs(th[kk] - st[0]) < 1e-12


def test_extra_term_signal_axis_kind_and_factor():
    """A passive Y driven only by ``gain * theta.<kind> * sin(theta)`` of an active theta
    at large angles (where sin/cos/1 differ): the force each step is exactly that."""
    f, th0, m = 0.8, math.radians(60.0), 2.0              # 302 deg/s < 360 deg/s
    # gains keep Y inside its +-0.3 m limits (theta'' reaches 26 rad/s^2)
    for kind, col, G in (("position", 0, 0.05), ("velocity", 1, 0.01), ("acceleration", 2, 0.002)):
        data = base_recipe({
            "theta": {"active": {"trajectory": "cosine", "amplitude": th0, "frequency": f}},
            "Y": {"passive": {"virtual_mass": m, "load": "Fy", "limits": ["-0.3 m", "0.3 m"],
                              "extra": [{"gain": G, "signal": f"theta.{kind}",
                                         "factor": "sin(theta)"}]}}},
            duration="2.5 s")                                 # two whole cycles
        trial = compile_dict(data).trials[0]
        # and the payload's own tangential load taken off (issue 13: the compiler's
        # implicit theta.acceleration cos(theta) term, gain 0)
        (own,) = [t for t in trial.axes["Y"].passive.extra if t.source == "payload"]
        assert (own.signal_axis, own.signal, own.factor, own.gain) == \
            ("theta", "acceleration", "cos(theta)", 0.0)
        plan = trial_plan(trial, RIG)
        rec = drive(plan, np.zeros((plan.n, 6)))
        assert rec["status"] == K.OK
        theta = rec["cmd"][:, TH]
        sig = np.column_stack([rec["cmd"][:, TH], rec["vel"][:, TH], rec["acc"][:, TH]])[:, col]
        st = np.zeros(3)
        for kk in range(plan.n):
            force = G * sig[kk] * math.sin(theta[kk]) + \
                own.virtual_gain * rec["acc"][kk, TH] * math.cos(theta[kk])
            st = trapezoid_reference(*st, force, m, 0.0, 0.0)
            assert abs(rec["cmd"][kk, Y] - st[0]) < 1e-12, (kind, kk)
        assert np.max(np.abs(rec["cmd"][:, Y])) > 1e-3       # it did move


# --------------------------------------------------------------------------- 8. faults, clamps
def test_passive_limit_sets_status_with_axis():
    for ax, ch, lim in ((Y, FY, 0.01), (TH, MZ, 0.2)):
        n = 1000
        plan = hand_plan(n, {ax: K.MODE_PASSIVE}, {ax: dict(m=1.0, load=ch, lo=-lim, hi=lim)})
        load = np.zeros((n, 6))
        load[:, ch] = 1.0
        rec = drive(plan, load)
        assert rec["status"] == K.PASSIVE_LIMIT + ax
        kk = rec["last"]
        # x_k = dt^2 (k^2 + k + 1/2) / 2 (test 3 with k -> k + 1): the first step beyond lim
        xk = DT ** 2 * ((np.arange(n) + 1.0) ** 2 - (np.arange(n) + 1.0) + 0.5) / 2
        assert kk == int(np.flatnonzero(xk > lim)[0])
        assert rec["cmd"][kk, ax] > lim >= rec["cmd"][kk - 1, ax]


def test_sensor_faults():
    n = 5
    plan = hand_plan(n, {Y: K.MODE_ACTIVE})
    ok = volts_for(np.zeros(6))
    threshold = K.SATURATION_FRACTION * RANGE
    for ch in range(6):
        for sign in (1.0, -1.0):
            v = ok.copy()
            v[2, ch] = sign * (threshold + 1e-3)       # one sample of the step suffices
            rec = drive(plan, None, volts=lambda kk, v=v: v)
            assert rec["status"] == K.SENSOR_SATURATED + ch
            assert rec["last"] == 0
    v = ok.copy()
    v[:, 3] = threshold - 1e-3                         # just inside the range: fine
    assert drive(plan, None, volts=lambda kk: v)["status"] == K.OK
    for bad in (np.nan, np.inf, -np.inf):
        v = ok.copy()
        v[1, 4] = bad
        rec = drive(plan, None, volts=lambda kk, v=v: v)
        assert rec["status"] == K.NONFINITE_LOAD
    # a fault on a later step stops there, after good steps
    rec = drive(plan, None, volts=lambda kk: ok if kk < 3 else np.full((N_SUB, 6), np.nan))
    assert rec["status"] == K.NONFINITE_LOAD and rec["last"] == 3


def test_commands_are_clamped_to_travel_and_frequency_map():
    n = 400
    t = np.arange(n) * DT
    traj = np.zeros((n, 4, 3))
    traj[:, Y, 0] = 0.5 * np.sin(2 * np.pi * 2 * t)            # beyond +-0.375 m
    traj[:, TH, 0] = 40.0 * np.pi * np.sin(2 * np.pi * 2 * t)   # beyond the +-16 rev map
    plan = hand_plan(n, {Y: K.MODE_ACTIVE, TH: K.MODE_ACTIVE}, traj=traj)
    rec = drive(plan, np.zeros((n, 6)))
    lo, hi = RIG.axes["Y"].travel
    y = rec["cmd"][:, Y]
    np.testing.assert_allclose(y, np.clip(traj[:, Y, 0], lo, hi), rtol=0, atol=0)
    assert y.max() == hi and y.min() == lo
    # the command frequency: linear in position over the command map, clamped to its range
    (p0, p1), (f0, f1) = RIG.axes["Y"].command.position, RIG.axes["Y"].command.frequency
    np.testing.assert_allclose(rec["hz"][:, Y], f0 + (y - p0) * (f1 - f0) / (p1 - p0), rtol=1e-12)
    # theta has no travel (continuous): the command is not clamped, its frequency is
    np.testing.assert_array_equal(rec["cmd"][:, TH], traj[:, TH, 0])
    (q0, q1), (g0, g1) = RIG.axes["theta"].command.position, RIG.axes["theta"].command.frequency
    assert rec["hz"][:, TH].max() == g1 and rec["hz"][:, TH].min() == g0
    # a passive axis pushed past the travel (limits wider than travel) is clamped too
    plan = hand_plan(n, {Y: K.MODE_PASSIVE}, {Y: dict(m=0.01, load=FY)})
    load = np.zeros((n, 6))
    load[:, FY] = 1.0
    rec = drive(plan, load)
    assert rec["status"] == K.OK and rec["cmd"][-1, Y] == hi


def test_locked_axis_holds():
    n = 300
    t = np.arange(n) * DT
    traj = np.zeros((n, 4, 3))
    traj[:, Y, 0] = 0.1 * np.sin(2 * np.pi * t)
    traj[:, Y, 1] = 0.1 * 2 * np.pi * np.cos(2 * np.pi * t)
    modes = np.where(np.arange(n) < 150, K.MODE_ACTIVE, K.MODE_LOCKED)
    plan = hand_plan(n, {Y: modes}, traj=traj)
    load = np.random.default_rng(1).normal(0, 0.1, (n, 6))   # loads must not move it
    rec = drive(plan, load, start=[0.2, 0.0, -0.1, 1.0])
    # X, Z, theta locked from the start: they hold the start positions, v = a = 0
    np.testing.assert_array_equal(rec["cmd"][:, X], 0.2)
    np.testing.assert_array_equal(rec["cmd"][:, Z], -0.1)
    np.testing.assert_array_equal(rec["cmd"][:, TH], 1.0)
    # Y: active, then locked where it was on the last active step
    np.testing.assert_array_equal(rec["cmd"][150:, Y], traj[149, Y, 0])
    assert np.all(rec["vel"][150:, Y] == 0.0) and np.all(rec["acc"][150:, Y] == 0.0)
    assert rec["cmd"][149, Y] == traj[149, Y, 0]

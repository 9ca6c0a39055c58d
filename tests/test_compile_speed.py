"""The compiler's fast paths give exactly what the plain ones give (not timing tests).

- ``envelope.sampled_peaks`` (a few samples per trial, chosen by ``trajectories.extremes``)
  equals the extremes of ``envelope.full_samples`` (every control step), bit for bit, for
  every kind it knows, including the awkward cases: frequencies commensurate with the
  control rate (every cycle sampled alike), settles of a fraction of a step, motions cut
  short, spin-ups of half the motion, zero amplitudes, offsets far larger than amplitudes;
- trajectories evaluated for many trials in one call (parameter arrays) equal one call
  per trial;
- usage computed from the peaks equals usage computed from every sample, and a batch
  of trials is assessed exactly as each trial alone;
- records built with ``trusted`` equal validated ones and dump identically;
- the sweep expansion by index equals the row-by-row merge; ``_round6`` is ``round(., 6)``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cpsrecipe import envelope, trajectories
from cpsrecipe.compiler import compile_recipe
from cpsrecipe.envelope import full_samples, sampled_peaks
from cpsrecipe.loading import compile_file, dump_trials, load_rig, validate
from cpsrecipe.recipe import Recipe, Sweep
from cpsrecipe.sweep import expand, list_values, range_values
from cpsrecipe.trials import AxisPlan, Timeline, TrajectoryPlan, Trial, TrialList
from cpsrecipe.yamlsource import SourceMap

ROOT = Path(__file__).resolve().parents[1]
RIG, _ = load_rig(ROOT / "recipes" / "rigs" / "isu-4axis.yaml")
RATE = RIG.control_rate


def timeline(before: float, duration: float, after: float) -> Timeline:
    return Timeline(settle_before=before, duration=duration, settle_after=after,
                    total=before + duration + after, clock=None, record_start=before,
                    record_end=before + duration)


def random_case(rng: np.random.Generator):
    """A trajectory of a shaped kind and its timeline, drawn to hit corner cases often."""
    kind = str(rng.choice(["sine", "cosine", "orbit", "ramped_sine", "hold"]))
    f = float(rng.choice([rng.uniform(0.05, 5), 1.0, 0.5, 0.25, 2.0, 0.125, 4.0,
                          round(rng.uniform(0.1, 4), 2)]))
    amplitude = float(rng.choice([rng.uniform(-1, 1), 0.3, 1.0, -0.5, 1e-3, 0.0]))
    offset = float(rng.choice([0.0, rng.uniform(-0.5, 0.5), 0.1, 50.0]))
    before = float(rng.choice([0.0, 0.25, 1.0, rng.uniform(0, 2), 0.0005, 0.0015]))
    after = float(rng.choice([0.0, 0.5, rng.uniform(0, 1), 0.0004]))
    if kind == "ramped_sine":
        nr = float(rng.choice([1, 2, 3, 0.5, rng.uniform(0.3, 3)]))
        ns = float(rng.choice([1, 2, 30, 0.5, rng.uniform(0.2, 5)]))
        natural = (4 * nr + ns) / f
        duration = float(rng.choice([natural, natural * rng.uniform(0.2, 1.5), 42 / f,
                                     rng.uniform(0.2, 10)]))
        params = dict(amplitude=amplitude, frequency=f, ramp_cycles=nr, cycles=ns, offset=offset)
    elif kind == "hold":
        duration = float(rng.uniform(0.1, 5))
        params = dict(position=amplitude)
    else:
        n = float(rng.choice([0, 0.5, 1, 2, 3, rng.uniform(0, 3)]))
        duration = float(rng.choice([rng.uniform(0.1, 10), 4.0, 10 / f,
                                     2 * n / f * rng.uniform(0.5, 3) if n else 3.0]))
        phase = float(rng.choice([0.0, math.pi / 2, math.pi, rng.uniform(-4, 4), -math.pi / 6]))
        params = {"radius" if kind == "orbit" else "amplitude": amplitude, "frequency": f,
                  "phase": phase, "offset": offset, "ramp_cycles": n}
        if n > 0:
            params["duration"] = duration
    return TrajectoryPlan(kind=kind, params=params), timeline(before, duration, after)


def reference_peaks(plan, tl, axis):
    _, x, v, a = full_samples(plan, tl, RATE, axis)
    _, ends, _ = plan.sample(np.array([0.0, tl.duration]), axis)
    return (x.min(), x.max(), np.abs(v).max(), np.abs(a).max(), ends[0], ends[1])


def assert_peaks_exact(cases, axis):
    plans, tls = zip(*cases)
    pk = sampled_peaks(plans, tls, RATE, axis)
    for i, (plan, tl) in enumerate(cases):
        got = (pk.x_min[i], pk.x_max[i], pk.v[i], pk.a[i], pk.v_start[i], pk.v_end[i])
        assert got == reference_peaks(plan, tl, axis), (plan, tl)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("axis", ["X", "Y"])
def test_sampled_peaks_equal_full_sampling(seed, axis):
    rng = np.random.default_rng(seed)
    assert_peaks_exact([random_case(rng) for _ in range(150)], axis)


def test_sampled_peaks_corner_cases():
    ramped = dict(amplitude=0.2, frequency=1.0, ramp_cycles=3.0, cycles=30.0, offset=0.0)
    cases = [
        # 1 Hz at 1 kHz: every cycle is sampled at the same phases, all lobes tie
        (TrajectoryPlan(kind="ramped_sine", params=ramped), timeline(0.0, 42.0, 0.0)),
        (TrajectoryPlan(kind="ramped_sine", params=ramped), timeline(0.0005, 42.0, 0.0005)),
        (TrajectoryPlan(kind="ramped_sine", params=ramped), timeline(0.3, 5.0, 0.0)),  # cut short
        (TrajectoryPlan(kind="ramped_sine", params={**ramped, "ramp_cycles": 2.5}),
         timeline(0.0, 40.0, 1.0)),
        # no ramp: velocity steps at both ends of the motion, inside the trial
        (TrajectoryPlan(kind="sine", params=dict(amplitude=1.0, frequency=0.81, phase=math.pi / 2,
                                                 offset=0.03, ramp_cycles=0.0)),
         timeline(0.0005, 12.345679, 0.5)),
        # a spin-up and spin-down of half the motion each (no steady part)
        (TrajectoryPlan(kind="cosine", params=dict(amplitude=0.1, frequency=0.5, phase=0.0,
                                                   offset=0.0, ramp_cycles=3.0, duration=4.0)),
         timeline(0.25, 4.0, 0.25)),
        (TrajectoryPlan(kind="sine", params=dict(amplitude=0.0, frequency=1.3, phase=0.2,
                                                 offset=0.1, ramp_cycles=1.0, duration=3.0)),
         timeline(0.0, 3.0, 0.0)),
        (TrajectoryPlan(kind="sine", params=dict(amplitude=1e-4, frequency=2.0, phase=0.0,
                                                 offset=5.0, ramp_cycles=1.0, duration=3.0)),
         timeline(0.0, 3.0, 0.0)),
        (TrajectoryPlan(kind="hold", params=dict(position=0.3)), timeline(1.0, 2.0, 1.0)),
    ]
    for axis in ("X", "Y"):
        assert_peaks_exact(cases, axis)


def test_expression_trajectories_are_sampled_in_full():
    plan = TrajectoryPlan(kind="expression", params={}, expression="A * sin(2 * pi * t)",
                          namespace={"A": 0.1})
    assert_peaks_exact([(plan, timeline(0.5, 3.0, 0.5))], "X")


def test_many_trials_evaluate_as_one_each():
    rng = np.random.default_rng(7)
    for kind in ("sine", "cosine", "ramped_sine"):
        cases = [random_case(rng) for _ in range(200)]
        cases = [(p, tl) for p, tl in cases if p.kind == kind] or cases[:0]
        if not cases:
            continue
        t = np.array([rng.uniform(0, tl.duration) for _, tl in cases])
        keys = {k for p, _ in cases for k in p.params}
        columns = {k: np.array([p.params.get(k, np.inf if k == "duration" else 0.0)
                                for p, _ in cases]) for k in keys}
        batch = trajectories.evaluate(kind, columns, t, axis="Y")
        for i, (plan, _) in enumerate(cases):
            one = plan.sample(t[i:i + 1], "Y")
            assert all(b[i] == o[0] for b, o in zip(batch, one)), plan


# --- the compiler ------------------------------------------------------------------------------
def compile_dict(data: dict):
    recipe = validate(Recipe, data, SourceMap(file="speed.yaml"), attach_source=True)
    return recipe, compile_recipe(recipe, RIG)


SWEEP_RECIPE = {
    "recipe": "speed", "rig": "rigs/isu-4axis.yaml",
    "model": {"profile": "plate", "chord": "10 cm", "span": "30 cm"},
    "flow": {"U": "0.1 m/s"},
    "sweep": {"grid": {"f": [0.3, 0.55, 1.0, 1.7], "A": ["5 deg", "20 deg", "30 deg"]},
              "repeats": 2},
    "trial": {"duration": "(4 * 2 + 3) / f", "settle": {"before": "0.25 s", "after": "0.5 s"}},
    "axes": {"X": {"locked": {"at": "10 cm"}},
             "Y": {"active": {"trajectory": "cosine", "amplitude": "2 cm", "frequency": "f"}},
             "theta": {"active": {"trajectory": "ramped_sine", "amplitude": "A",
                                  "frequency": "f", "ramp_cycles": 2, "cycles": 3}}},
}


def reference_usage(trial: Trial) -> dict:
    """Usage from every control-rate sample (what envelope.usage computed per trial)."""
    out = {}
    for name, plan in trial.axes.items():
        axis = RIG.axes[name]
        per = {}
        if plan.active is not None:
            _, x, v, a = full_samples(plan.active, trial.timeline, RATE, name)
            per["position"] = envelope._position_fraction(axis, x)
            per["speed"] = float(np.max(np.abs(v)) / axis.max_speed)
            per["acceleration"] = float(np.max(np.abs(a)) / axis.max_acceleration)
            f = axis.command.frequency_of(x)
            f0, f1 = axis.command.frequency
            per["command"] = float(np.max(np.abs(f - (f0 + f1) / 2)) / ((f1 - f0) / 2))
        if plan.lock_position is not None and not per:
            per["position"] = envelope._position_fraction(axis, plan.lock_position)
        # the counter's level spacing at the highest position commanded (the default range:
        # the sweep selects none): tb / N - tb / (N + 2), N = tb / f ticks, times dx/df
        cmap = axis.command_map()
        if cmap.resolution_limit is not None:
            top = max([plan.start_position] + ([plan.lock_position] if plan.lock_position
                                               is not None else [])
                      + ([float(np.max(x))] if plan.active is not None else []))
            (p0, p1), (f0, f1) = cmap.position, cmap.frequency
            n = 100e6 / (f0 + (top - p0) * (f1 - f0) / (p1 - p0))
            step = (100e6 / n - 100e6 / (n + 2)) * (p1 - p0) / (f1 - f0)
            per["resolution"] = step / cmap.resolution_limit
        out[name] = {k: round(v, 6) for k, v in per.items()}
    return out


def test_usage_equals_usage_of_every_sample():
    _, trials = compile_dict(SWEEP_RECIPE)
    assert len(trials.trials) == 24
    for trial in trials.trials:
        assert trial.usage == reference_usage(trial)


def test_a_batch_is_assessed_as_each_trial_alone():
    data = {**SWEEP_RECIPE, "flow": {"U": "1.2 m/s"},
            "sweep": {"grid": {"f": [0.3, 1.7], "A": ["5 deg", "40 deg"]}, "repeats": 2},
            "axes": {**SWEEP_RECIPE["axes"], "X": {"locked": {"at": "2 m"}}}}
    recipe = validate(Recipe, data, SourceMap(file="speed.yaml"), attach_source=True)
    real = envelope.assess
    trials = []

    def keep(batch, rec, rig, rules=()):  # compile with no rules, keeping the trials
        trials.extend(batch.trials if isinstance(batch, envelope.Context) else batch)
        return real(batch, rec, rig, ())

    envelope.assess = keep
    try:
        compile_recipe(recipe, RIG)
    finally:
        envelope.assess = real
    violations, use = envelope.assess(trials, recipe, RIG)
    assert {v.trial for v in violations} == set(range(len(trials)))  # flow and X lock: all
    assert any("rate" in v.text for v in violations)                  # and the fast ones pitch
    for i, trial in enumerate(trials):
        alone, alone_use = envelope.assess(trial, recipe, RIG)
        mine = [v for v in violations if v.trial == i]
        assert [(v.path, v.text, v.time) for v in mine] == [(v.path, v.text, v.time) for v in alone]
        assert use[i] == alone_use[0]


PAPER = sorted((ROOT / "recipes").glob("*.yaml"))
GOLDEN = sorted(p for p in (ROOT / "tests" / "golden").glob("*.yaml")
                if p.with_suffix(".trials.yaml").exists())


@pytest.mark.parametrize("path", PAPER + GOLDEN, ids=[p.stem for p in PAPER + GOLDEN])
def test_trusted_records_equal_validated_ones(path):
    _, trials = compile_file(path)     # a shipped recipe that stops compiling is a failure
    again = TrialList.model_validate(trials.model_dump())
    assert again == trials
    assert dump_trials(again) == dump_trials(trials)
    for trial in trials.trials:
        assert Trial.model_validate(trial.model_dump()) == trial


def test_locked_axes_share_one_plan():
    _, trials = compile_dict(SWEEP_RECIPE)
    first = trials.trials[0].axes["X"]
    assert all(t.axes["X"] is first for t in trials.trials)
    assert first == AxisPlan(start_mode="locked", start_position=0.1, lock_position=0.1)


def test_trusted_needs_every_field_in_order():
    with pytest.raises(TypeError):
        Timeline.trusted(settle_before=0.0, duration=1.0)
    with pytest.raises(TypeError):
        Timeline.trusted_many([{"duration": 1.0, "settle_before": 0.0}])


# --- small pieces ----------------------------------------------------------------------------
def test_round6_is_round():
    rng = np.random.default_rng(3)
    values = np.concatenate([rng.random(200_000) * s for s in (1e-3, 1, 30)]
                            + [np.arange(0, 1, 1e-6) + 5e-7, np.arange(0, 1, 5e-7), [0.0, 1e12]])
    assert envelope._round6(values) == [round(v, 6) for v in values.tolist()]


def _expand_by_rows(sweep: Sweep):
    """The sweep expanded row by row (the plain way): (names, values, texts, repeat)."""
    axes = []
    for name, vals in sweep.grid.items():
        items = range_values(vals, name) if not isinstance(vals, list) else list_values(vals, name)
        axes.append([{name: v} for v in items])
    if sweep.zip:
        cols = {k: list_values(v, k) for k, v in sweep.zip.items()}
        axes.append([{k: cols[k][i] for k in cols} for i in range(len(next(iter(cols.values()))))])
    rows = [{}]
    for ax in axes:
        rows = [{**r, **item} for r in rows for item in ax]
    names = list(rows[0])
    values = {k: [r[k].value for r in rows for _ in range(sweep.repeats)] for k in names}
    texts = {k: [r[k].text for r in rows for _ in range(sweep.repeats)] for k in names}
    return names, values, texts, [rep for _ in rows for rep in range(sweep.repeats)]


@pytest.mark.parametrize("sweep", [
    {"grid": {"a": [1, 2, 3], "b": {"from": 0.1, "to": 0.5, "step": 0.1}},
     "zip": {"c": [1, 2], "d": ["1 cm", "pi / 8"]}, "repeats": 3},
    {"grid": {"x": {"from": "5 deg", "to": "9 deg", "step": "2 deg"}}},
    {"zip": {"u": [0.1, 0.2, 0.3]}, "repeats": 2},
    {"repeats": 4},
    {},
])
def test_expand_by_index_equals_by_rows(sweep):
    s = Sweep.model_validate(sweep)
    exp = expand(s)
    names, values, texts, repeat = _expand_by_rows(s)
    assert exp.names == names and exp.values == values and exp.texts == texts
    assert exp.repeat.tolist() == repeat and exp.n == len(repeat)

"""Units, sandboxed expressions, strict YAML and decimal sweep ranges."""

from __future__ import annotations

import math
from decimal import Decimal

import numpy as np
import pytest

from cpsrecipe import units
from cpsrecipe.errors import InputError
from cpsrecipe.expressions import ExpressionError, evaluate, names_in
from cpsrecipe.recipe import Range, Sweep
from cpsrecipe.sweep import SweepError, count_trials, expand, list_values, range_values
from cpsrecipe.units import UnitError, parse_quantity, to_si
from cpsrecipe.yamlsource import MAX_BYTES, MAX_DEPTH, parse_yaml


# --- units -------------------------------------------------------------------------------
@pytest.mark.parametrize("text,dim,si", [
    ("7.62 cm", units.LENGTH, 0.0762),
    ("75 mm", units.LENGTH, 0.075),
    ("-1.35 m", units.LENGTH, -1.35),
    ("5 deg", units.ANGLE, math.radians(5)),
    ("1 rev", units.ANGLE, 2 * math.pi),
    ("0.5 rad", units.ANGLE, 0.5),
    ("1 kHz", units.FREQUENCY, 1000.0),
    ("11 ms", units.TIME, 0.011),
    ("4 h", units.TIME, 14400.0),
    ("0.1 m/s", units.SPEED, 0.1),
    ("9.81 m/s^2", units.ACCELERATION, 9.81),
    ("180 deg/s", units.ANGULAR_RATE, math.pi),
    ("1000 deg/s^2", units.ANGULAR_ACCELERATION, math.radians(1000)),
    ("0.002 kg m^2", units.INERTIA, 0.002),
    ("998 kg/m^3", units.DENSITY, 998.0),
    ("150 N/m", units.LIN_STIFFNESS, 150.0),
    ("0.07 N m/rad", units.ROT_STIFFNESS, 0.07),
    ("11 N s/m", units.LIN_DAMPING, 11.0),
    ("2 mV", units.VOLTAGE, 0.002),
    ("1e-3 m", units.LENGTH, 0.001),
])
def test_quantities_are_si(text, dim, si):
    assert to_si(text, dim) == pytest.approx(si, rel=1e-12)


def test_numbers_are_already_si():
    assert to_si(0.25, units.ANGLE) == 0.25  # a bare number is radians
    assert to_si(3, units.LENGTH) == 3.0


@pytest.mark.parametrize("text,message", [
    ("5 degs", "unknown unit 'degs' (did you mean 'deg'?)"),
    ("2 meters", "unknown unit 'meters'"),
    ("3 Hzz", "unknown unit 'Hzz' (did you mean 'Hz' or 'kHz'?)"),
    ("10 kgs", "unknown unit 'kgs'"),
])
def test_exact_unit_names_only(text, message):
    with pytest.raises(UnitError) as info:
        to_si(text)
    assert str(info.value).startswith(message)


def test_angles_keep_their_power():
    assert to_si("180 deg/s", units.ANGULAR_RATE) == pytest.approx(math.pi)
    assert to_si("0.5 rev", units.ANGLE) == pytest.approx(math.pi)
    assert to_si("0.07 N m/rad", units.ROT_STIFFNESS) == pytest.approx(0.07)
    assert to_si(0.25, units.ANGLE) == 0.25  # a bare number (from YAML or an expression) is SI


def test_singular_long_names_are_units():
    assert to_si("1 meter", units.LENGTH) == 1.0
    assert to_si("2 second", units.TIME) == 2.0


@pytest.mark.parametrize("text,dim,message", [
    ("5 cm", units.ANGLE, "expected an angle (e.g. '5 deg'), got '5 cm' which is [length]"),
    ("5 deg", units.LENGTH, "expected a length (e.g. '7.62 cm'), got '5 deg' which is [angle]"),
    ("0.25", units.ANGLE, "expected an angle (e.g. '5 deg'), got '0.25' which has no dimension"),
    # pint takes angles as dimensionless; cps counts their power
    ("5 deg deg", units.ANGLE, "expected an angle (e.g. '5 deg'), got '5 deg deg' which is "
                               "[angle] ** 2"),
    ("5 rad/s", units.FREQUENCY, "expected a frequency (e.g. '0.5 Hz'), got '5 rad/s' which is "
                                 "[angle] / [time]"),
    ("0.07 N m", units.ROT_STIFFNESS, "expected a torsional stiffness (e.g. '0.07 N m/rad'), got "
                                      "'0.07 N m' which is [mass] * [length] ** 2 / [time] ** 2"),
    ("2 s", units.FREQUENCY, "expected a frequency (e.g. '0.5 Hz'), got '2 s' which is [time]"),
    ("1 m/s", units.ACCELERATION, "expected an acceleration (e.g. '9.81 m/s^2'), got '1 m/s' "
                                  "which is [length] / [time]"),
    ("3 kg", units.INERTIA, "expected a moment of inertia (e.g. '0.002 kg m^2'), got '3 kg' "
                            "which is [mass]"),
])
def test_dimension_checked(text, dim, message):
    with pytest.raises(UnitError) as info:
        to_si(text, dim)
    assert str(info.value) == message


@pytest.mark.parametrize("value", [True, None, [1], "five", "5 m extra words!", "nan", "1e400"])
def test_not_a_quantity(value):
    with pytest.raises(UnitError):
        to_si(value, units.LENGTH)


def test_quantity_detection():
    assert units.looks_like_quantity("5 deg")
    assert units.looks_like_quantity("0.1 m/s")
    assert not units.looks_like_quantity("St * U")
    assert not units.looks_like_quantity("2 * pi")
    assert parse_quantity("5") == (5.0, "")


# --- expressions -------------------------------------------------------------------------
def test_expressions_compute_numbers():
    ns = {"St": 0.3, "U": 0.1, "chord": 0.0762, "theta0": math.radians(9)}
    f = evaluate("St * U / (2 * chord * sin(theta0))", ns)
    assert f == pytest.approx(0.3 * 0.1 / (2 * 0.0762 * math.sin(math.radians(9))))
    assert evaluate("sqrt(4) + exp(0) + log(1) + abs(-2) + cos(0) + tan(0)", {}) == 6.0
    assert evaluate("min(3, 1, 2) + max(3, 1, 2)", {}) == 4.0
    assert evaluate("2 * pi", {}) == 2 * math.pi
    assert evaluate("2**10", {}) == 1024.0


def test_expressions_vectorise_over_arrays():
    out = evaluate("x * 2 + 1", {"x": np.array([0.0, 1.0, 2.0])})
    assert isinstance(out, np.ndarray) and out.tolist() == [1.0, 3.0, 5.0]


def test_names_in():
    assert names_in("St * U / (2 * chord * sin(theta0))") == {"St", "U", "chord", "sin",
                                                              "theta0"}


@pytest.mark.parametrize("source,message", [
    ("().__class__", "attribute access is not allowed in expression '().__class__'"),
    ("x.__class__.__mro__", "attribute access is not allowed in expression "
                            "'x.__class__.__mro__'"),
    ("sin.__globals__", "attribute access is not allowed in expression 'sin.__globals__'"),
    ("x.real", "attribute access is not allowed in expression 'x.real'"),
    ("x[0]", "indexing is not allowed in expression 'x[0]'"),
    ("x | abs", "filters ('|') is not allowed in expression 'x | abs'"),
    ("x is defined", "tests ('is') is not allowed in expression 'x is defined'"),
    ("x if x else 1", "'if ... else' is not allowed in expression 'x if x else 1'"),
    ("x ~ 1", "string concatenation ('~') is not allowed in expression 'x ~ 1'"),
    ("'a' * 1000000000", "string literals are not allowed in expression \"'a' * 1000000000\""),
    ("__import__('os')", "string literals are not allowed in expression \"__import__('os')\""),
    ("[1] * 1000000000", "operator '*' on list values is not allowed; expressions compute "
                         "numbers"),
    ("(1, 2) * 1000000000", "operator '*' on tuple values is not allowed; expressions compute "
                            "numbers"),
    ("9**9**9**9", "exponentiation overflows (result beyond 1e300)"),
    ("10**400", "exponentiation overflows (result beyond 1e300)"),
    ("x ** 1000", "exponentiation overflows (result beyond 1e300)"),
    ("range(10)", "unknown name 'range' in 'range(10)' (known: e, pi, x)"),
    ("lipsum()", "unknown name 'lipsum' in 'lipsum()' (known: e, pi, x)"),
    ("dict(a=1)", "unknown name 'dict' in 'dict(a=1)' (known: e, pi, x)"),
    ("[x]", "'[x]' does not give a number (got list)"),
    ("abs", "'abs' does not give a number (got ufunc)"),
    ("1 +", "cannot read expression '1 +': unexpected ')'"),
])
def test_sandbox_refuses(source, message):
    with pytest.raises(ExpressionError) as info:
        evaluate(source, {"x": 2.0})
    assert str(info.value) == message


def test_long_expressions_refused():
    with pytest.raises(ExpressionError, match="characters long"):
        evaluate("+".join(["1"] * 1500), {})


def test_power_is_fine_below_the_bound():
    # brackets make the left-associative reading explicit: (9**9)**9, a finite 1.97e77
    assert evaluate("(9**9)**9", {}) == pytest.approx(387420489.0 ** 9)
    with pytest.raises(ExpressionError, match="overflows"):  # 9**(9**9), as in Python
        evaluate("9**9**9", {})


# Python's own arithmetic is the reference: the recipe docs call these Python-like
@pytest.mark.parametrize("source", [
    "2**3**2", "-2**2", "2**-1", "-2**-2", "2**-3**2", "(-2)**2", "(2**3)**2", "- -2**2",
    "+2**2", "-3**2*2", "2*-3**2", "1 - 2**2", "-(2)**2", "2**2**-1", "4**0.5**2",
    "-2**2 + 3**2**0.5", "10 // 3 ** 1", "-7 // 2", "-7 % 3",
])
def test_arithmetic_reads_as_python(source):
    assert evaluate(source, {}) == float(eval(source, {"__builtins__": {}}))  # constants only


def test_power_with_arrays_keeps_python_precedence():
    x = np.array([1.0, 2.0, 3.0])
    np.testing.assert_array_equal(evaluate("-x**2", {"x": x}), -(x ** 2))
    np.testing.assert_array_equal(evaluate("2**x**2", {"x": x}), 2.0 ** (x ** 2))


@pytest.mark.parametrize("source", ["true*4", "false + 1", "none + 1", "True", "None * 2",
                                    "self + 1", "self"])
def test_literals_and_self_are_not_names(source):
    with pytest.raises(ExpressionError, match="reserved word") as info:
        evaluate(source, {"true": 5.0, "none": 1.0, "self": 2.0})
    assert "NoneType" not in str(info.value) and "TemplateReference" not in str(info.value)


def test_big_integer_products_are_floats():
    # eleven 30-digit integers: exact Python ints would not fit a float (OverflowError)
    product = "*".join(["1" + "0" * 29] * 11)
    with pytest.raises(ExpressionError, match="multiplication overflows"):
        evaluate(product, {})
    with pytest.raises(ExpressionError, match="multiplication overflows"):
        evaluate("x * 1e300", {"x": np.array([1.0, 1e10])})
    assert evaluate("x * y", {"x": np.array([np.inf]), "y": 2.0})[0] == math.inf  # not new
    assert evaluate("*".join(["1" + "0" * 29] * 3), {}) == pytest.approx(1e87)
    with pytest.raises(ExpressionError, match="beyond 1e308"):
        evaluate("1" + "0" * 400, {})
    assert isinstance(evaluate("7 // 2", {}), float)


def test_comparisons_are_not_numbers():
    with pytest.raises(ExpressionError, match="true or false"):
        evaluate("x < 2", {"x": np.array([1.0, 3.0])})


@pytest.mark.parametrize("source,ns,message", [
    ("thta0 * 2", {"theta0": 1.0}, "unknown name 'thta0' in 'thta0 * 2' (did you mean "
                                   "'theta0'?)"),
    ("St * U / chrd", {"St": 1.0, "U": 1.0, "chord": 1.0},
     "unknown name 'chrd' in 'St * U / chrd' (did you mean 'chord'?)"),
    ("f_star * zz", {"f_star": 1.0, "f_n": 1.0},
     "unknown name 'zz' in 'f_star * zz' (known: e, f_n, f_star, pi)"),
])
def test_unknown_names_list_close_matches(source, ns, message):
    with pytest.raises(ExpressionError) as info:
        evaluate(source, ns)
    assert str(info.value) == message


# --- strict YAML -------------------------------------------------------------------------
def _refused(text, file="r.yaml") -> InputError:
    with pytest.raises(InputError) as info:
        parse_yaml(text, file=file)
    return info.value


def test_yaml_positions():
    data, source = parse_yaml("a: 1\nb:\n  c: [1, 2]\n  d: x\n", file="r.yaml")
    assert data == {"a": 1, "b": {"c": [1, 2], "d": "x"}}
    assert str(source.locate("b.d")) == "r.yaml:4:3"
    assert str(source.locate("b.c[1]")) == "r.yaml:3:10"
    assert str(source.locate("b.nothing.deeper")) == "r.yaml:2:1"


def test_yaml_keys_stay_text():
    data, _ = parse_yaml("on: 1\nno: 2\n2024-01-01: 3\nwhen: 2024-01-01\n")
    assert data == {"on": 1, "no": 2, "2024-01-01": 3, "when": "2024-01-01"}


def test_duplicate_key_refused():
    err = _refused("recipe: a\naxes:\n  X: locked\n  Y: locked\n  X: locked\n")
    assert str(err) == "r.yaml:5:3: axes.X: duplicate key 'X' (first defined on line 3)"


@pytest.mark.parametrize("text,line_col,tag", [
    ("a: !!python/object/apply:os.system [ls]\n", "1:4", "tag:yaml.org,2002:python/object/apply:os.system"),
    ("a:\n  b: !!python/name:os.system ''\n", "2:6", "tag:yaml.org,2002:python/name:os.system"),
    ("a: !custom 3\n", "1:4", "!custom"),
    ("a: !!str 3\n", "1:4", "tag:yaml.org,2002:str"),
    ("a: !!binary aGVsbG8=\n", "1:4", "tag:yaml.org,2002:binary"),
])
def test_tags_refused(text, line_col, tag):
    err = _refused(text)
    assert str(err) == f"r.yaml:{line_col}: YAML tag {tag!r} is not allowed in a recipe"


def test_merge_keys_refused():
    err = _refused("base: &b {x: 1}\nother:\n  <<: *b\n  y: 2\n")
    assert str(err) == ("r.yaml:3:3: other: YAML merge keys ('<<') are not allowed; write the "
                        "keys out")


def test_alias_bomb_refused():
    lines = ["a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    for i, name in enumerate("bcdefgh"):
        prev = "abcdefgh"[i]
        lines.append(f"{name}: &{name} [" + ", ".join([f"*{prev}"] * 10) + "]")
    err = _refused("\n".join(lines) + "\n")
    assert "document expands to more than 200,000 values (an alias bomb?)" in err.message
    assert err.location.file == "r.yaml" and err.location.line >= 1


def test_small_aliases_are_fine():
    data, _ = parse_yaml("a: &x [1, 2]\nb: *x\n")
    assert data == {"a": [1, 2], "b": [1, 2]}


def test_deep_nesting_refused():
    err = _refused("a: " + "[" * (MAX_DEPTH + 5) + "]" * (MAX_DEPTH + 5) + "\n")
    assert err.message == f"nesting deeper than {MAX_DEPTH} levels"
    assert (err.location.line, err.location.column) == (1, 4 + MAX_DEPTH)
    parse_yaml("a: " + "[" * 10 + "]" * 10 + "\n")  # modest nesting is fine


def test_very_deep_nesting_does_not_crash():
    err = _refused("a: " + "[" * 5000 + "]" * 5000 + "\n")
    assert "nesting deeper than" in err.message


def test_non_utf8_refused_with_position():
    err = _refused(b"recipe: a\ndescription: caf\xe9\n")
    assert str(err) == "r.yaml:2:17: not UTF-8 text (byte 0xe9 at offset 26)"


def test_nul_byte_refused():
    err = _refused("a: 1\nb: \x00\n")
    assert str(err) == "r.yaml:2:1: binary data (NUL byte) in a text file"


def test_huge_file_refused_before_parsing():
    err = _refused(b"a: " + b"x" * MAX_BYTES + b"\n")
    assert err.message == (f"file is {MAX_BYTES + 4:,} bytes; recipes and rigs are limited to "
                           f"{MAX_BYTES:,} bytes")
    assert (err.location.line, err.location.column) == (1, 1)


def test_syntax_error_has_position():
    err = _refused("a: {b: 1\n")
    assert str(err) == "r.yaml:2:1: YAML syntax error: expected ',' or '}', but got '<stream end>'"


def test_empty_file_refused():
    assert str(_refused("")) == "r.yaml:1:1: the file is empty"
    assert str(_refused("# only a comment\n")) == "r.yaml:1:1: the file is empty"


def test_multiple_documents_refused():
    err = _refused("a: 1\n---\nb: 2\n")
    assert err.location.line == 2 and "YAML syntax error" in err.message


# --- decimal sweep ranges ----------------------------------------------------------------
def _range(a, b, s) -> Range:
    return Range.model_validate({"from": a, "to": b, "step": s})


def test_decimal_range_has_no_float_drift():
    values = range_values(_range(0.10, 0.60, 0.05), "grid.St")
    literals = ["0.1", "0.15", "0.2", "0.25", "0.3", "0.35", "0.4", "0.45", "0.5", "0.55", "0.6"]
    assert len(values) == 11
    assert [v.value for v in values] == [float(x) for x in literals]
    assert [v.text for v in values] == literals
    assert values[5].value == 0.35  # not 0.35000000000000003
    assert [Decimal(v.text) for v in values] == [Decimal("0.10") + i * Decimal("0.05")
                                                 for i in range(11)]


def test_decimal_range_with_units():
    values = range_values(_range("-5 cm", "5 cm", "1 cm"), "positions")
    assert len(values) == 11
    assert values[0].text == "-5 cm" and values[-1].text == "5 cm"
    assert [v.value for v in values] == [parse_quantity(f"{i} cm")[0] for i in range(-5, 6)]


def test_range_inclusive_only_when_reached():
    assert [v.text for v in range_values(_range(0, 1, 0.3), "k")] == ["0", "0.3", "0.6", "0.9"]
    assert [v.text for v in range_values(_range(2, 2, 1), "k")] == ["2"]


@pytest.mark.parametrize("a,b,s,message", [
    (0, 1, 0, "step must be positive (got 0.0)"),
    (0, 1, -0.1, "step must be positive (got -0.1)"),
    (1, 0, 0.1, "'to' (0.0) is below 'from' (1.0)"),
    ("0 deg", "10 rad", "1 deg", "from, to and step must use one unit (got ['deg', 'rad'])"),
    (0, "x", 1, "range bounds must be numbers or quantities, got 'x'"),
])
def test_bad_ranges(a, b, s, message):
    with pytest.raises(SweepError) as info:
        range_values(_range(a, b, s), "grid.k")
    assert str(info.value) == message and info.value.key == "grid.k"


def test_grid_zip_repeats_order_and_count():
    sweep = Sweep.model_validate({
        "grid": {"a": [1, 2], "b": {"from": 0.1, "to": 0.3, "step": 0.1}},
        "zip": {"c": [10, 20], "d": ["1 cm", "2 cm"]},
        "repeats": 2})
    assert count_trials(sweep) == 2 * 3 * 2 * 2
    exp = expand(sweep)
    assert exp.n == 24 and exp.names == ["a", "b", "c", "d"]
    # grid first key outermost, then the zip in lockstep, repeats innermost
    rows = list(zip(exp.values["a"], exp.values["b"], exp.values["c"], exp.values["d"]))
    assert rows[:4] == [(1.0, 0.1, 10.0, 0.01), (1.0, 0.1, 10.0, 0.01),
                        (1.0, 0.1, 20.0, 0.02), (1.0, 0.1, 20.0, 0.02)]
    assert rows[4] == (1.0, 0.2, 10.0, 0.01)
    assert rows[-1] == (2.0, 0.3, 20.0, 0.02)
    assert exp.repeat.tolist() == [0, 1] * 12
    assert exp.texts["d"][:3] == ["1 cm", "1 cm", "2 cm"]


def test_zip_lengths_must_match():
    sweep = Sweep.model_validate({"zip": {"c": [1, 2], "d": [1, 2, 3]}})
    with pytest.raises(SweepError) as info:
        expand(sweep)
    assert str(info.value) == "zip lists must have equal lengths (got c: 2, d: 3)"


def test_huge_sweep_counted_without_expanding():
    sweep = Sweep.model_validate({"grid": {"a": {"from": 0, "to": 1, "step": 1e-6},
                                           "b": {"from": 0, "to": 1, "step": 1e-6}}})
    assert count_trials(sweep) == 1_000_001 ** 2


def test_list_values_keep_expressions_and_text():
    vals = list_values(["5 deg", 0.35, 3, "pi / 18"], "grid.x")
    assert [v.text for v in vals] == ["5 deg", "0.35", "3", "pi / 18"]
    assert vals[0].value == math.radians(5) and vals[1].value == 0.35
    assert vals[3].value == "pi / 18"
    with pytest.raises(SweepError, match="an empty list would give no trials"):
        list_values([], "grid.x")

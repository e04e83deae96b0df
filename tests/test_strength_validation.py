"""Strength tests of riskdesign/_validation.py (issue 16: mutation testing, tools/mutation.sh).

Every range check is probed at its boundary, on both sides, and every refusal is matched against the
exact message written out here from the documented format ``"<name>: expected <what>, got <value>"``
(never against riskdesign's own output).
"""

from __future__ import annotations

import math
import re

import jax
import numpy as np
import pytest

from riskdesign._validation import Param, check_integer, check_scalar, check_seed, check_value
from riskdesign.errors import InvalidArgumentError, InvalidTypeError

TINY = 5e-324                       # the smallest positive float64
BELOW_ONE = float(np.nextafter(1.0, 0.0))
ABOVE_ONE = float(np.nextafter(1.0, 2.0))


def exact(message: str) -> str:
    """A regex matching exactly ``message``."""
    return "^" + re.escape(message) + "$"


# ----------------------------------------------------------------------------- check_value
@pytest.mark.parametrize(("condition", "good", "bad", "what"), [
    (">0", [TINY, 1.0, 1e300], [0.0, -TINY, -1.0], "a value > 0"),
    (">=0", [0.0, TINY, 2.0], [-TINY, -1.0], "a value >= 0"),
    ("!=0", [TINY, -TINY, 3.0], [0.0], "a non-zero value"),
    (">=1", [1.0, ABOVE_ONE, 7.0], [BELOW_ONE, 0.0, -1.0], "a value >= 1"),
    ("(0,1)", [TINY, 0.5, BELOW_ONE], [0.0, 1.0, -TINY, ABOVE_ONE, 1.5, -0.5], "a value in (0, 1)"),
    ("finite", [0.0, -1e308, 1e308], [math.inf, -math.inf], "a finite value"),
])
def test_check_value_boundaries_both_sides(condition, good, bad, what):
    for v in good:
        assert check_value(np.asarray(v), "x", condition) is None
    for v in bad:
        with pytest.raises(InvalidArgumentError, match=exact(f"x: expected {what}, got {float(v)!r}")):
            check_value(np.asarray(v), "x", condition)


def test_check_value_nan_is_not_finite():
    with pytest.raises(InvalidArgumentError, match=exact("x: expected a finite value, got nan")):
        check_value(np.asarray(math.nan), "x", "finite")


def test_check_value_reports_the_first_bad_entry_of_an_array():
    check_value(np.array([1.0, 2.0, 3.0]), "v", ">0")
    with pytest.raises(InvalidArgumentError, match=exact("v: expected a value > 0, got -2.0")):
        check_value(np.array([1.0, -2.0, -3.0]), "v", ">0")
    with pytest.raises(InvalidArgumentError, match=exact("v: expected a value > 0, got -3.0")):
        check_value(np.array([1.0, 2.0, -3.0]), "v", ">0")
    # row-major order in 2-D
    with pytest.raises(InvalidArgumentError, match=exact("v: expected a value in (0, 1), got 1.0")):
        check_value(np.array([[0.5, 1.0], [0.0, 0.25]]), "v", "(0,1)")


def test_check_value_is_skipped_under_jit():
    def f(x):
        check_value(x, "x", ">0")
        return 2.0 * x
    assert float(jax.jit(f)(-1.0)) == -2.0


# ---------------------------------------------------------------------------- check_scalar
def test_check_scalar_values_and_types():
    assert check_scalar(2, "dt", ">0") == 2.0 and type(check_scalar(2, "dt", ">0")) is float
    assert check_scalar(np.float32(0.5), "dt", "(0,1)") == 0.5
    assert check_scalar(np.int64(3), "dt") == 3.0
    assert check_scalar(np.array(3.0), "dt", ">=1") == 3.0
    assert check_scalar(jax.numpy.asarray(0.25), "dt", "(0,1)") == 0.25
    assert check_scalar(-1.0, "dt") == -1.0          # no condition: any finite value
    assert check_scalar(0.0, "dt", ">=0") == 0.0
    with pytest.raises(InvalidArgumentError, match=exact("dt: expected a value > 0, got 0.0")):
        check_scalar(0.0, "dt", ">0")
    with pytest.raises(InvalidArgumentError, match=exact("dt: expected a value > 0, got -1.0")):
        check_scalar(-1, "dt", ">0")
    with pytest.raises(InvalidArgumentError, match=exact("dt: expected a finite value, got inf")):
        check_scalar(math.inf, "dt")
    with pytest.raises(InvalidArgumentError, match=exact("dt: expected a finite value, got nan")):
        check_scalar(math.nan, "dt", ">0")


def test_check_scalar_refuses_arrays():
    with pytest.raises(InvalidArgumentError, match=exact("dt: expected a scalar, got an array of shape (2,)")):
        check_scalar(np.array([1.0, 2.0]), "dt")
    with pytest.raises(InvalidArgumentError, match=exact("dt: expected a scalar, got an array of shape (1,)")):
        check_scalar(jax.numpy.asarray([1.0]), "dt")
    with pytest.raises(InvalidArgumentError, match=exact("dt: expected a scalar, got an array of shape (1, 2)")):
        check_scalar([[1.0, 2.0]], "dt")


def test_check_scalar_of_a_python_number_is_checked_inside_jit():
    # plain numbers stay on the host, so the check runs even while the caller is traced
    def f(x):
        check_scalar(-1.0, "dt", ">0")
        return x
    # (JAX appends a note on its filtered traceback after a newline)
    with pytest.raises(InvalidArgumentError, match="^" + re.escape("dt: expected a value > 0, got -1.0") + "(\n|$)"):
        jax.jit(f)(1.0)


# --------------------------------------------------------------------- check_integer / seed
def test_check_integer_boundaries_and_messages():
    assert check_integer(2, "n", low=2) == 2
    assert check_integer(np.int64(3), "n", low=2) == 3 and type(check_integer(np.int64(3), "n", low=2)) is int
    assert check_integer(0, "n", low=0) == 0
    assert check_integer(-5, "n") == -5
    with pytest.raises(InvalidArgumentError, match=exact("n: expected an integer >= 2, got 1")):
        check_integer(1, "n", low=2)
    with pytest.raises(InvalidArgumentError, match=exact("n: expected an integer >= 0, got -1")):
        check_integer(-1, "n", low=0)
    with pytest.raises(InvalidTypeError, match=exact("n: expected an integer, got 2.5")):
        check_integer(2.5, "n")
    with pytest.raises(InvalidTypeError, match=exact("n: expected an integer >= 2, got True")):
        check_integer(True, "n", low=2)
    with pytest.raises(InvalidTypeError, match=exact("n: expected an integer, got np.False_")):
        check_integer(np.bool_(False), "n")


def test_check_seed_boundaries_and_messages():
    assert check_seed(0) == 0
    assert check_seed(np.int64(7), "rng") == 7 and type(check_seed(np.int64(7))) is int
    with pytest.raises(InvalidArgumentError, match=exact("seed: expected a non-negative integer, got -1")):
        check_seed(-1)
    with pytest.raises(InvalidTypeError, match=exact("rng: expected a non-negative integer, got 2.0")):
        check_seed(2.0, "rng")
    with pytest.raises(InvalidTypeError, match=exact("seed: expected a non-negative integer, got True")):
        check_seed(True)
    with pytest.raises(InvalidTypeError, match=exact("seed: expected a non-negative integer, got np.True_")):
        check_seed(np.bool_(True))


# ------------------------------------------------------------------- Param: the descriptions
@pytest.mark.parametrize(("spec", "text"), [
    (dict(kind="int", low=2), "an integer >= 2"),
    (dict(kind="int"), "an integer"),
    (dict(kind="float"), "a finite number"),
    (dict(kind="float", nonzero=True), "a non-zero value"),
    (dict(kind="int", nonzero=True), "a non-zero integer"),
    (dict(kind="float", low=0.0, nonzero=True), "a value >= 0"),
    (dict(kind="float", high=1.0, nonzero=True), "a value <= 1"),
    (dict(kind="float", low=0.0, low_open=True), "a value > 0"),
    (dict(kind="float", low=0.5), "a value >= 0.5"),
    (dict(kind="float", high=1.0), "a value <= 1"),
    (dict(kind="int", high=3, high_open=True), "an integer < 3"),
    (dict(kind="float", low=0.0, high=1.0), "a value in [0, 1]"),
    (dict(kind="float", low=0.0, high=1.0, low_open=True, high_open=True), "a value in (0, 1)"),
    (dict(kind="float", low=0.0, high=1.0, low_open=True), "a value in (0, 1]"),
    (dict(kind="float", low=0.0, high=1.0, high_open=True), "a value in [0, 1)"),
    (dict(kind="float", low=-math.inf), "a value >= -inf"),
    (dict(kind="float", high=math.inf, high_open=True), "a value < inf"),
    (dict(kind="float", low=-3.0), "a value >= -3"),
    (dict(kind="float", high=1e15), "a value <= 1000000000000000.0"),
    (dict(kind="float", high=999999999999999.0), "a value <= 999999999999999"),
    (dict(kind="float", low=-1e15), "a value >= -1000000000000000.0"),
    (dict(kind="float", low=-999999999999999.0), "a value >= -999999999999999"),
    (dict(kind="float", low=1e-3, high=2.5), "a value in [0.001, 2.5]"),
])
def test_param_describe_ranges(spec, text):
    assert Param(**spec).describe() == text


# -------------------------------------------------------------------- Param: number checks
@pytest.mark.parametrize(("spec", "good", "bad"), [
    (dict(low=0.0), [0.0, TINY, 1e300], [-TINY, -1.0]),
    (dict(low=0.0, low_open=True), [TINY, 2.0], [0.0, -TINY]),
    (dict(high=1.0), [1.0, BELOW_ONE, -1e300], [ABOVE_ONE, 2.0]),
    (dict(high=1.0, high_open=True), [BELOW_ONE, -1e300], [1.0, ABOVE_ONE]),
    (dict(low=0.0, high=1.0, low_open=True, high_open=True), [TINY, BELOW_ONE], [0.0, 1.0, 1.5, -0.5]),
    (dict(low=0.0, high=1.0), [0.0, 1.0, 0.5], [-TINY, ABOVE_ONE]),
    (dict(nonzero=True), [TINY, -TINY, -5.0], [0.0]),
    (dict(), [0.0, -1e300, 1e300], []),
])
def test_param_float_range_both_sides(spec, good, bad):
    declared = Param("float", **spec)
    for v in good:
        out = declared.check(v, "x")
        assert out == v and type(out) is float
    for v in bad:
        with pytest.raises(InvalidArgumentError, match=exact(f"x: expected {declared.describe()}, got {v!r}")):
            declared.check(v, "x")


def test_param_int_range_both_sides():
    declared = Param("int", low=2)
    assert declared.check(2, "n") == 2 and declared.check(np.int64(5), "n") == 5
    assert type(declared.check(np.int64(5), "n")) is int
    with pytest.raises(InvalidArgumentError, match=exact("n: expected an integer >= 2, got 1")):
        declared.check(1, "n")
    with pytest.raises(InvalidTypeError, match=exact("n: expected an integer >= 2, got 3.0")):
        declared.check(3.0, "n")
    with pytest.raises(InvalidTypeError, match=exact("n: expected an integer >= 2, got True")):
        declared.check(True, "n")
    with pytest.raises(InvalidTypeError, match=exact("n: expected an integer >= 2, got np.True_")):
        declared.check(np.bool_(True), "n")
    assert Param("int", high=3, high_open=True).check(2, "k") == 2
    with pytest.raises(InvalidArgumentError, match=exact("k: expected an integer < 3, got 3")):
        Param("int", high=3, high_open=True).check(3, "k")


def test_param_float_types_nan_and_inf():
    declared = Param("float", low=0.0, low_open=True)
    assert declared.check(np.float32(0.5), "x") == 0.5 and declared.check(3, "x") == 3.0
    with pytest.raises(InvalidTypeError, match=exact("x: expected a value > 0, got '1'")):
        declared.check("1", "x")
    with pytest.raises(InvalidTypeError, match=exact("x: expected a value > 0, got True")):
        declared.check(True, "x")
    with pytest.raises(InvalidArgumentError, match=exact("x: expected a finite value (a value > 0), got nan")):
        declared.check(math.nan, "x")
    with pytest.raises(InvalidArgumentError, match=exact("x: expected a value > 0, got inf")):
        declared.check(math.inf, "x")
    unbounded = Param("float", low=0.0, allow_inf=True)
    assert unbounded.check(math.inf, "x") == math.inf
    with pytest.raises(InvalidArgumentError, match=exact("x: expected a value >= 0, got -inf")):
        unbounded.check(-math.inf, "x")
    with pytest.raises(InvalidArgumentError, match=exact("x: expected a finite value (a value >= 0), got nan")):
        unbounded.check(math.nan, "x")


# ------------------------------------------------------ Param: None, bool, choice, str, lists
def test_param_none_bool_choice_and_str():
    assert Param("float", nullable=True).check(None, "x") is None
    with pytest.raises(InvalidArgumentError, match=exact("x: expected a value > 0, got None")):
        Param("float", low=0.0, low_open=True).check(None, "x")
    flag = Param("bool")
    assert flag.check(True, "f") is True and flag.check(np.bool_(False), "f") is False
    with pytest.raises(InvalidTypeError, match=exact("f: expected true or false, got 1")):
        flag.check(1, "f")
    choice = Param("choice", choices=("a", "b"))
    assert choice.check("b", "c") == "b"
    with pytest.raises(InvalidArgumentError, match=exact("c: expected one of ['a', 'b'], got 'z'")):
        choice.check("z", "c")
    with pytest.raises(InvalidTypeError, match=exact("c: expected one of ['a', 'b'], got 1")):
        choice.check(1, "c")
    assert Param("str").check("anything", "s") == "anything"
    with pytest.raises(InvalidTypeError, match=exact("s: expected a string, got 2")):
        Param("str").check(2, "s")
    # a list for a plain number is a type error, not silently taken as a vector or an interval
    with pytest.raises(InvalidTypeError, match=exact("x: expected a value >= 0, got [1, 2]")):
        Param("float", low=0.0).check([1, 2], "x")


def test_param_interval():
    declared = Param("float", low=0.0, interval=True)
    what = "a value >= 0 or an interval [lo, hi] of such values with lo <= hi"
    assert declared.check((1, 2), "tau") == (1.0, 2.0)
    assert declared.check([0.0, 2.5], "tau") == (0.0, 2.5)
    out = declared.check((1.5, 1.5), "tau")
    assert out == 1.5 and type(out) is float          # lo == hi: a single value
    assert declared.check(0.5, "tau") == 0.5
    with pytest.raises(InvalidArgumentError, match=exact(f"tau: expected {what}, got (2, 1)")):
        declared.check((2, 1), "tau")
    with pytest.raises(InvalidArgumentError, match=exact(f"tau: expected {what}, got (1.0, 0.9999999999999999)")):
        declared.check((1.0, BELOW_ONE), "tau")
    with pytest.raises(InvalidArgumentError, match=exact(f"tau: expected {what}, got -1.0")):
        declared.check((-1, 2), "tau")
    with pytest.raises(InvalidTypeError, match=exact(f"tau: expected {what}, got (1, 2, 3)")):
        declared.check((1, 2, 3), "tau")
    with pytest.raises(InvalidTypeError, match=exact(f"tau: expected {what}, got (1,)")):
        declared.check((1,), "tau")
    with pytest.raises(InvalidTypeError, match=exact(f"tau: expected {what}, got ('a', 1)")):
        declared.check(("a", 1), "tau")


def test_param_vector():
    declared = Param("float", low=0.0, low_open=True, vector=True)
    what = "a value > 0 or an array of such values"
    out = declared.check([1, 2], "d")
    assert isinstance(out, np.ndarray) and out.dtype == np.float64 and out.tolist() == [1.0, 2.0]
    assert declared.check([5.0], "d").tolist() == [5.0]
    assert declared.check(3, "d") == 3.0
    with pytest.raises(InvalidArgumentError, match=exact(f"d: expected {what}, got 0.0")):
        declared.check([1.0, 0.0], "d")
    with pytest.raises(InvalidArgumentError, match=exact(f"d: expected {what}, got -2.0")):
        declared.check(np.array([-2.0, 1.0]), "d")
    with pytest.raises(InvalidTypeError, match=exact(f"d: expected {what}, got []")):
        declared.check([], "d")
    with pytest.raises(InvalidTypeError, match=exact(f"d: expected {what}, got [[1.0]]")):
        declared.check([[1.0]], "d")
    with pytest.raises(InvalidTypeError, match=exact(f"d: expected {what}, got ['a']")):
        declared.check(["a"], "d")

"""labkit.validate: the shared input validators (what they accept, what they refuse and say)."""

import math
from fractions import Fraction

import numpy as np
import pandas as pd
import pytest
import sympy as sp
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from uncertainties import ufloat

from labkit import validate
from labkit.validate import InputError


def test_input_error_is_a_value_and_a_type_error():
    assert issubclass(InputError, ValueError) and issubclass(InputError, TypeError)


# ------------------------------------------------------------------------------------ real


@pytest.mark.parametrize("value", [0.5, 1, np.float32(0.5), np.int64(2), np.array(0.25),
                                   sp.Float(0.5), sp.Integer(3), Fraction(1, 4)])
def test_real_accepts_the_spellings_of_a_number(value):
    out = validate.real(value, "x")
    assert type(out) is float and out == float(value)


@pytest.mark.parametrize(("value", "message"), [
    ("0.1", r"tilt must be a real number in rad, got '0.1' of type str: text is not a number"),
    (b"1", "text is not a number"),
    (True, "True/False is not a number"),
    (np.bool_(False), "True/False is not a number"),
    (None, "got None of type NoneType: give a value"),
    (1j, "a complex value has no meaning here"),
    (np.complex128(1), "complex"),
    (ufloat(0.1, 0.01), r"uncertainty .* pass its nominal value, tilt=x\.n"),
    (np.array([0.1]), r"got array\(\[0\.1\]\) of type ndarray: give one number, not several"),
    ([0.1], "give one number, not several"),
    (sp.Symbol("x"), "got x of type Symbol"),
    (10**400, "got an integer of 401 digits: too large for a float"),
    (math.nan, "must be a finite number in rad, got nan"),
    (-math.inf, "finite"),
])
def test_real_refuses_with_the_name_unit_and_reason(value, message):
    with pytest.raises(InputError, match=message):
        validate.real(value, "tilt", unit="rad")


def test_real_bounds_say_which_and_the_hint():
    assert validate.real(0.0, "b1", low=0.0) == 0.0
    with pytest.raises(InputError, match=r"^b1 must be >= 0 N m s/rad \(no\), got -1\.0$"):
        validate.real(-1, "b1", unit="N m s/rad", low=0.0, hint=" (no)")
    with pytest.raises(InputError, match=r"must be > 0 and < 2 s, got 2\.0"):
        validate.real(2, "t", unit="s", low=0, low_open=True, high=2, high_open=True)
    with pytest.raises(InputError, match=r"must be <= 10 V, got 11\.0"):
        validate.real(11, "u", unit="V", high=10)
    assert validate.positive(1e-300, "m") == 1e-300
    with pytest.raises(InputError, match="m must be > 0 kg, got 0.0"):
        validate.positive(0, "m", unit="kg")


@given(st.floats(allow_nan=False, allow_infinity=False))
def test_real_round_trips_every_finite_float(x):
    assert validate.real(x, "x") == x


# ----------------------------------------------------------------------------------- count


def test_count():
    assert validate.count(3, "n") == 3 and type(validate.count(np.int64(3), "n")) is int
    assert validate.count(3.0, "n") == 3
    for bad, message in ((2.5, "whole number, got 2.5"), (True, "True/False"),
                         ("3", "text"), (math.inf, "whole number"), (-1, r">= 0 and <= 5, got -1$"),
                         (10, r">= 0 and <= 5, got 10")):
        with pytest.raises(InputError, match=message):
            validate.count(bad, "n", high=5)
    with pytest.raises(InputError, match=r"n \(the number of samples\) must be >= 1"):
        validate.count(0, "n", low=1, what="samples")


# ----------------------------------------------------------------------------------- array


def test_array_accepts_lists_numpy_pandas_and_sympy():
    want = np.array([[1.0, 2.0], [3.0, 4.0]])
    for value in ([[1, 2], [3, 4]], want.astype(np.float32), want.astype(int),
                  sp.Matrix([[1, 2], [3, 4]]), pd.DataFrame(want), ((1, 2), (3, 4.0)),
                  want.astype(complex)):
        out = validate.array(value, "A", shape=(2, 2))
        assert out.dtype == np.float64 and np.array_equal(out, want)
    assert validate.array(pd.Series([1.0, 2.0]), "fits", shape=(None,)).shape == (2,)
    assert validate.array(pd.Index([0.1, 0.2]), "angles", shape=(None,)).shape == (2,)
    z = validate.array([1j, sp.I + 1], "poles", complex_ok=True)
    assert z.dtype == np.complex128 and np.array_equal(z, [1j, 1 + 1j])


def test_array_is_a_copy():
    src = np.zeros(3)
    out = validate.array(src, "x")
    out[0] = 1.0
    assert src[0] == 0.0


@pytest.mark.parametrize(("value", "message"), [
    ("x", "A must be an array of real numbers, got 'x' of type str: text"),
    (None, "got None"),
    ({"a": 1}, r"got \{'a': 1\} of type dict"),
    ({1.0, 2.0}, "of type set"),
    ((i for i in range(3)), "make it a list first"),
    ([1.0, True], r"A\[1\] must be a number, got True of type bool"),
    ([1.0, "2"], r"A\[1\] must be a number, got '2'"),
    (np.array(["1", "2"]), "got text"),
    (np.array([True]), "True/False values"),
    (np.arange(2).astype("timedelta64[s]"), "timedelta64: convert to seconds"),
    (np.array(["2026-01-01"], dtype="datetime64[D]"), "dates"),
    ([[1, 2], [3]], r"rows of different lengths"),
    ([ufloat(1, 0.1)], r"A\[0\] is a number with an uncertainty"),
    ([sp.Symbol("k"), 1], r"A\[0\] still contains the symbols k"),
    ([10**400], r"A\[0\] must be a finite number, got an integer of 401 digits"),
    (np.array([1.0, 1 + 2j]), r"A\[1\] is complex \(\(1\+2j\)\)"),
    ([1.0, sp.I], r"A\[1\] is complex"),
    ([1.0, math.nan, math.inf], r"A must be finite: A\[1\] is nan \(and 1 more\)"),
    (np.full((2, 2), np.inf), r"A\[0, 0\] is inf"),
])
def test_array_refuses_with_the_entry_and_reason(value, message):
    with pytest.raises(InputError, match=message):
        validate.array(value, "A")


def test_array_shapes_and_sizes():
    with pytest.raises(InputError, match=r"A must have shape \(4, 4\), got shape \(3, 4\)"):
        validate.array(np.zeros((3, 4)), "A", shape=(4, 4))
    with pytest.raises(InputError, match=r"must have shape \(n,\), got shape \(2, 2\)"):
        validate.array(np.zeros((2, 2)), "fits", shape=(None,))
    with pytest.raises(InputError, match="at least 1 entry, got 0"):
        validate.array([], "angles", shape=(None,), min_size=1)
    assert validate.array(2.0, "x", shape=()).shape == ()
    assert np.isnan(validate.array([math.nan], "x", finite=False)[0])


@given(hnp.arrays(dtype=hnp.floating_dtypes() | hnp.integer_dtypes() | hnp.complex_number_dtypes(),
                  shape=hnp.array_shapes(min_dims=0, max_dims=3, min_side=0)))
def test_array_any_numeric_array_gives_an_array_or_an_input_error(arr):
    try:
        out = validate.array(arr, "x")
    except InputError as exc:
        message = str(exc)
    else:
        assert out.shape == arr.shape and out.dtype == np.float64
        assert np.all(np.isfinite(out))
        return
    assert message.startswith("x")


# ------------------------------------------------------------------------- choice, instance


def test_choice_and_instance():
    assert validate.choice(" Combined  ", "law", ["viscous", "combined"]) == "combined"
    assert validate.choice("arm   FRICTION", "x", ["arm friction"]) == "arm friction"
    with pytest.raises(InputError, match=r"law must be one of 'viscous', 'combined', got 'x'"):
        validate.choice("x", "law", ["viscous", "combined"])
    with pytest.raises(InputError, match=r"\(text in quotes\), got None"):
        validate.choice(None, "law", ["viscous"])
    assert validate.instance(3, "n", int) == 3
    with pytest.raises(InputError, match=r"p must be a int or float \(hint\), got 'x'"):
        validate.instance("x", "p", (int, float), hint=" (hint)")


def test_describe_is_short_and_never_raises():
    class Broken:
        def __repr__(self):
            raise RuntimeError("no")

    assert validate.describe(Broken()) == "a Broken"
    assert len(validate.describe(list(range(1000)))) < 120
    assert validate.describe(10**5000) == "an integer of more than 1000 digits"


def test_raising_turns_input_errors_into_a_modules_own_error():
    class FitError(ValueError):
        pass

    with pytest.raises(FitError, match=r"^n \(the number of cycles\) must be a whole number"):
        with validate.raising(FitError):
            validate.count(1.5, "n", what="cycles")

    @validate.raising(FitError)
    def fit(x):
        return validate.positive(x, "x", unit="s")

    assert fit(2) == 2.0
    with pytest.raises(FitError, match="x must be > 0 s"):
        fit(-1)
    with pytest.raises(KeyError):  # other errors pass unchanged
        with validate.raising(FitError):
            raise KeyError("k")

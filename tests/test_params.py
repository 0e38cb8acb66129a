"""PendulumParams: validation on construction and the JSON round trip."""

import json
import math
import re

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from labkit.params import FIELDS, UNITS, PendulumParams, example_params

GOOD = dict(m1=0.03, m2=0.018, l1=0.085, l2=0.086, b1=5e-4, b2=2e-6, Km=0.005)


def test_keyword_construction_and_default_g():
    p = PendulumParams(**GOOD)
    assert p.g == 9.81
    assert p.to_dict() == {**GOOD, "g": 9.81}
    with pytest.raises(TypeError):
        PendulumParams(0.03, 0.018, 0.085, 0.086, 5e-4, 2e-6, 0.005)  # positional refused


def test_frozen():
    p = PendulumParams(**GOOD)
    with pytest.raises(AttributeError):
        p.m1 = 1.0


@pytest.mark.parametrize("field", ["m1", "m2", "l1", "l2", "Km", "g"])
@pytest.mark.parametrize("value", [0.0, -0.1])
def test_non_positive_mass_length_gain_refused(field, value):
    with pytest.raises(ValueError, match=rf"PendulumParams\.{field}\b.*> 0.*{value!r}"):
        PendulumParams(**{**GOOD, field: value})


@pytest.mark.parametrize("field", ["b1", "b2"])
def test_negative_damping_refused_zero_allowed(field):
    with pytest.raises(ValueError, match=rf"{field}.*negative.*-1e-05"):
        PendulumParams(**{**GOOD, field: -1e-5})
    assert getattr(PendulumParams(**{**GOOD, field: 0.0}), field) == 0.0


@pytest.mark.parametrize("field", FIELDS)
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_nan_and_infinity_refused(field, value):
    with pytest.raises(ValueError, match=rf"PendulumParams\.{field}\b.*finite"):
        PendulumParams(**{**GOOD, field: value})


@pytest.mark.parametrize("value", ["0.03", None, True, [0.03], 1j])
def test_non_numbers_refused_with_type(value):
    with pytest.raises(ValueError, match=r"m1 .*real number in kg"):
        PendulumParams(**{**GOOD, "m1": value})


def test_numpy_scalars_become_floats():
    import numpy as np

    p = PendulumParams(**{**GOOD, "m1": np.float32(0.5), "l1": np.int64(1)})
    assert type(p.m1) is float and type(p.l1) is float


@given(
    st.fixed_dictionaries(
        {
            name: st.floats(min_value=1e-9, max_value=1e6, allow_nan=False)
            if name not in ("b1", "b2")
            else st.floats(min_value=0.0, max_value=1e3)
            for name in FIELDS
        }
    )
)
def test_json_round_trip_exact(values):
    p = PendulumParams(**values)
    assert PendulumParams.from_json(p.to_json()) == p


def test_json_has_units_and_g_optional():
    p = example_params()
    data = json.loads(p.to_json())
    assert data["units"] == UNITS
    del data["g"], data["units"]
    assert PendulumParams.from_json(json.dumps(data)).g == 9.81


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("{not json", r"rig\.json: not valid JSON"),
        ("[1, 2]", r"rig\.json: expected a JSON object"),
        (json.dumps({**GOOD, "mass": 1.0}), r"rig\.json: unknown parameter\(s\) mass"),
        (
            json.dumps({k: v for k, v in GOOD.items() if k != "Km"}),
            r"rig\.json: missing Km \(Km in N m/V\)",
        ),
        (json.dumps({**GOOD, "m1": -1}), r"rig\.json: PendulumParams\.m1"),
        (json.dumps({**GOOD, "units": {"m1": "g"}}), r"rig\.json: m1 is given in 'g'.*'kg'"),
    ],
)
def test_from_json_errors_name_source_and_key(text, message):
    with pytest.raises(ValueError, match=message):
        PendulumParams.from_json(text, source="rig.json")


def test_with_validates_and_rejects_unknown():
    p = example_params()
    assert p.with_(b1=0.0).b1 == 0.0
    with pytest.raises(ValueError, match="m2"):
        p.with_(m2=0.0)
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) mass"):
        p.with_(mass=1.0)


# ------------------------------------------------------------------ review fixes (area B)


def test_zero_dimensional_arrays_are_numbers():
    import numpy as np

    p = example_params().with_(m2=np.array(0.02), b1=np.array(0))
    assert p.m2 == 0.02 and type(p.m2) is float and p.b1 == 0.0
    with pytest.raises(ValueError, match=r"m2 .* must be > 0 kg, got -0.02"):
        example_params().with_(m2=np.array(-0.02))
    with pytest.raises(ValueError, match="got array"):
        example_params().with_(m2=np.array([0.02]))


def test_a_number_with_an_uncertainty_is_refused_with_the_fix():
    from uncertainties import ufloat

    with pytest.raises(ValueError, match=r"m2 .* pass its nominal value, m2=x\.n"):
        example_params().with_(m2=ufloat(0.02, 0.001))


# ------------------------------------------- issue 11: from_json and the shared validators


def test_from_json_huge_integer_deep_nesting_and_non_text():
    from labkit.params import MAX_JSON_CHARS

    too_big = json.dumps({**GOOD, "m1": 10**400})
    with pytest.raises(ValueError, match=r"rig\.json: PendulumParams\.m1 .* finite number in kg, "
                                         r"got an integer of 401 digits"):
        PendulumParams.from_json(too_big, source="rig.json")
    with pytest.raises(ValueError, match=r"rig\.json: not a parameter set: a number in it has "
                                         "thousands of digits"):
        PendulumParams.from_json('{"m1": ' + "9" * 5000 + "}", source="rig.json")
    with pytest.raises(ValueError, match=r"rig\.json: .* nested too deeply"):
        PendulumParams.from_json("[" * 50_000 + "]" * 50_000, source="rig.json")
    with pytest.raises(ValueError, match=r"rig\.json: from_json takes JSON text \(a str\), got a "
                                         r"dict; .* PendulumParams\(\*\*d\)"):
        PendulumParams.from_json(GOOD, source="rig.json")
    with pytest.raises(ValueError, match=r"from_json takes JSON text \(a str\), got None"):
        PendulumParams.from_json(None)
    with pytest.raises(ValueError, match=rf"far too long .* \(at most {MAX_JSON_CHARS};"):
        PendulumParams.from_json(" " * (MAX_JSON_CHARS + 1))
    with pytest.raises(ValueError, match=r"not UTF-8 text"):
        PendulumParams.from_json(b"\xff{}")
    p = PendulumParams(**GOOD)
    assert PendulumParams.from_json(p.to_json().encode()) == p


@pytest.mark.parametrize(("value", "message"), [
    (json.dumps({**GOOD, "m1": 1e400}), r"m1 .* finite number in kg, got inf"),
    (json.dumps({**GOOD, "m1": "0.03"}), r"m1 .* real number in kg, got '0\.03'"),
    (json.dumps({**GOOD, "b1": [1]}), r"b1 .* real number in N m s/rad, got \[1\]"),
    (json.dumps({**GOOD, "b2": True}), r"b2 .* True/False"),
    ('{"m1": NaN}', r"missing m2"),
])
def test_from_json_values_name_the_field_and_unit(value, message):
    with pytest.raises(ValueError, match=message):
        PendulumParams.from_json(value)


def test_constructor_messages_through_the_shared_validators():
    from labkit.validate import InputError

    with pytest.raises(InputError, match=r"PendulumParams\.m1 .* got an integer of 401 digits"):
        PendulumParams(**{**GOOD, "m1": 10**400})
    with pytest.raises(InputError, match=r"PendulumParams\.Km .* complex"):
        PendulumParams(**{**GOOD, "Km": 0.005 + 0j})
    with pytest.raises(TypeError):  # InputError is a TypeError too
        PendulumParams(**{**GOOD, "l1": "0.085"})
    assert PendulumParams(**{**GOOD, "m1": np.array(3)}).m1 == 3.0


# ---------------------------- issue 13: one table-driven helper for both parameter dataclasses


def _both():
    from labkit.params import (
        DOUBLE_FIELDS,
        DOUBLE_UNITS,
        DoublePendulumParams,
        example_double_params,
    )

    return [(PendulumParams, example_params(), FIELDS, UNITS),
            (DoublePendulumParams, example_double_params(), DOUBLE_FIELDS, DOUBLE_UNITS)]


@pytest.mark.parametrize("which", [0, 1], ids=["single", "double"])
def test_both_parameter_sets_check_every_field_from_their_table(which):
    cls, p, fields, units = _both()[which]
    assert tuple(f.name for f in __import__("dataclasses").fields(cls)) == fields
    assert p.to_dict() == {name: getattr(p, name) for name in fields}
    for name in fields:
        unit = re.escape(units[name])
        with pytest.raises(ValueError, match=rf"{cls.__name__}\.{name} \(.+\) must be .*"
                                             rf"{unit}.*got -1\.0"):
            p.with_(**{name: -1.0})
        with pytest.raises(ValueError, match=rf"{cls.__name__}\.{name} .*finite"):
            p.with_(**{name: math.inf})
        if name.startswith("b"):  # the dampings may be 0
            assert p.with_(**{name: 0}).to_dict()[name] == 0.0
        else:
            with pytest.raises(ValueError, match=rf"{name} .*must be > 0"):
                p.with_(**{name: 0.0})
    with pytest.raises(ValueError, match=rf"unknown parameter\(s\) x9; {cls.__name__} has "
                                         rf"{', '.join(fields)}$"):
        p.with_(x9=1.0)
    assert cls(**p.to_dict()) == p and type(p.with_(g=9.8)) is cls

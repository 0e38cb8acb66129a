"""labkit.checks on bad input: issue 11's findings as regression tests, and Hypothesis tests
that any input to any public check gives a CheckResult or an AnswerError with a message."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from uncertainties import ufloat

from labkit import checks, derivation, design, model
from labkit.params import example_params

P = example_params()
S = derivation.symbols()
A_DOWN, B_DOWN = derivation.linearize("down")
SOL = derivation.identification_solution()
SIGMA, M2, L2 = sp.symbols("sigma m2 l2")
A_PRED, B_PRED = model.linearize(P, "down", input="voltage")
A_UP, B_UP = model.linearize(P, "up")
POLES = design.poles_from_specs([0.7, 0.9], [6.0, 12.0])
K_UP = design.place(A_UP, B_UP, POLES)[0]
ANGLES = [0.05, 0.1, 0.15, 0.2, 0.3]
FITS = [99.0, 97.0, 93.0, 89.0, 91.0]
GAINS = {"distributed inertia": 27.4, "arm friction": 21.6, "loop delay": 0.5}
GOOD_M1, BAD_M1 = ufloat(0.033808, 0.000055), ufloat(0.03223, 0.00073)
SELECTION = SimpleNamespace(best="combined",
                            delta_aic={"viscous": 40.0, "coulomb": 12.0, "combined": 0.0})


def _cf_data():
    # two runs computed from m1 = 0.0338 kg, Km = 0.005 N m/V, b1 = 3.4e-4 N m s/rad
    l1, r0, m0, kp, m1, km, b1 = 0.083, 0.083, 0.05, 2.0, 0.0338, 0.005, 3.4e-4
    ja, jb = m1 * l1**2, m1 * l1**2 + m0 * r0**2
    return dict(omega_a=math.sqrt(km * kp / ja), omega_b=math.sqrt(km * kp / jb),
                sigma_a=b1 / (2 * ja), sigma_b=b1 / (2 * jb), Kp=kp, m0=m0, r0=r0, l1=l1)


CF = _cf_data()
CF_TRUE = (0.0338, 0.005, 3.4e-4)


def refused(call, match):
    with pytest.raises(checks.AnswerError, match=match):
        call()


# ------------------------------------------------- the right answers still pass (and say so)


def test_right_answers_pass_through_the_validated_paths():
    assert checks.down_linearization(A_DOWN, B_DOWN)
    assert checks.arm_identification(SOL["m1"], SOL["Km"], SOL["b1"])
    assert checks.pendulum_damping(2 * SIGMA * M2 * L2**2)
    assert checks.closed_form_identification(*CF_TRUE, **CF)
    assert checks.least_sensitive_m1(GOOD_M1, from_frequencies=GOOD_M1, from_decay_rates=BAD_M1)
    assert checks.friction_model(" Combined ", SELECTION)
    assert checks.prediction_linearization(A_PRED, B_PRED, P)
    assert checks.prediction_linearization(A_PRED.astype(complex), B_PRED.ravel(), P)
    assert checks.linear_validity_limit(0.15, np.array(ANGLES), FITS, threshold=90.0)
    assert checks.largest_discrepancy("Distributed  Inertia", GAINS)
    assert checks.matched_gain(K_UP, A_UP, B_UP, POLES, params=P)
    assert checks.matched_gain(K_UP, A_UP, B_UP.ravel(), list(POLES), Km=P.Km)
    assert checks.voltage_limited_poles(POLES, P, tilt=0.1)


def test_every_public_name_is_still_in_labkit_checks():
    # the notebooks call these as checks.NAME (grep solutions/ notebooks/ for "checks.")
    for name in ("down_linearization", "arm_identification", "pendulum_damping",
                 "closed_form_identification", "least_sensitive_m1", "friction_model",
                 "prediction_linearization", "linear_validity_limit", "largest_discrepancy",
                 "matched_gain", "voltage_limited_poles", "AnswerError", "CheckResult"):
        assert name in checks.__all__ and callable(getattr(checks, name))
    from labkit.checks import design as nb03
    from labkit.checks import identification, prelab, verification

    assert checks.matched_gain is nb03.matched_gain
    assert checks.friction_model is identification.friction_model
    assert checks.pendulum_damping is prelab.pendulum_damping
    assert checks.largest_discrepancy is verification.largest_discrepancy


# -------------------------------------------- issue 11: self-checks that passed wrong answers


def test_complex_A_is_not_ok():
    # numpy used to drop the imaginary part (with a ComplexWarning) and say "[ok]"
    refused(lambda: checks.prediction_linearization(A_PRED + 1e-3j, B_PRED, P),
            r"A_pred must be an array of real numbers; A_pred\[0, 0\] is complex")
    refused(lambda: checks.prediction_linearization(A_PRED, B_PRED * (1 + 1j), P),
            r"B_pred.*complex")


def test_nan_gain_is_not_ok():
    for bad in (math.nan, math.inf, None, "27.4"):
        refused(lambda b=bad: checks.largest_discrepancy("distributed inertia",
                                                         {**GAINS, "arm friction": b}),
                r"gains\['arm friction'\] must be a (finite|real) number")


def test_angles_and_fits_of_different_lengths_are_not_ok():
    refused(lambda: checks.linear_validity_limit(0.15, ANGLES, FITS[:3], threshold=90.0),
            "got 5 angles and 3 fits")
    refused(lambda: checks.linear_validity_limit(0.15, ANGLES + [0.4], FITS, threshold=90.0),
            "got 6 angles and 5 fits")


def test_nan_fits_and_unsorted_or_degree_angles_are_refused():
    refused(lambda: checks.linear_validity_limit(0.15, ANGLES, [99, 97, math.nan, 89, 91],
                                                 threshold=90.0), r"fits\[2\] is nan")
    refused(lambda: checks.linear_validity_limit(0.15, ANGLES[::-1], FITS, threshold=90.0),
            "angles must increase")
    refused(lambda: checks.linear_validity_limit(9.0, np.degrees(ANGLES), FITS, threshold=90.0),
            r"within \[-pi, pi\].*degrees")


def test_a_bare_symbol_is_an_expression_not_an_equation():
    # sympy's Symbol is also a Boolean: it was reported as "an equation or a True/False"
    refused(lambda: checks.pendulum_damping(SIGMA), "b2_expr should evaluate to .* yours gives")
    refused(lambda: checks.pendulum_damping(sp.Eq(S.b2, SIGMA)), "equation or a True/False")
    refused(lambda: checks.pendulum_damping(sp.true), "equation or a True/False")
    refused(lambda: checks.pendulum_damping(True), "equation or a True/False")


# --------------------------------------- issue 11: raw errors instead of a message, and text


@pytest.mark.parametrize("text", [b"2*sigma*m2*l2**2", "2*sigma*m2*l2**2",
                                  "__import__('os').getcwd()"])
def test_text_answers_are_never_run_as_code(text, monkeypatch):
    def no_parsing(*args, **kwargs):
        raise AssertionError("the check parsed text")

    monkeypatch.setattr(sp, "parse_expr", no_parsing)
    monkeypatch.setattr("sympy.parsing.sympy_parser.parse_expr", no_parsing)
    refused(lambda: checks.pendulum_damping(text), "is text .* write the expression itself")
    refused(lambda: checks.arm_identification(text, SOL["Km"], SOL["b1"]), "m1_expr is text")
    refused(lambda: checks.down_linearization([[text] * 4] * 4, B_DOWN), "not text in quotes")
    refused(lambda: checks.down_linearization(A_DOWN, [0, 0, text, 0]), "not text in quotes")
    refused(lambda: checks.down_linearization(text, B_DOWN), "not text in quotes")


def test_least_sensitive_m1_needs_uncertainties():
    refused(lambda: checks.least_sensitive_m1(GOOD_M1, from_frequencies=0.0338,
                                              from_decay_rates=BAD_M1),
            "from_frequencies must be a number with an uncertainty .* got 0.0338 of type float")
    refused(lambda: checks.least_sensitive_m1(GOOD_M1, from_frequencies=GOOD_M1,
                                              from_decay_rates=ufloat(0.0, 0.1)),
            "relative uncertainty is undefined")
    refused(lambda: checks.least_sensitive_m1(GOOD_M1, from_frequencies=GOOD_M1,
                                              from_decay_rates=ufloat(math.nan, 0.1)),
            "division by zero")


def test_matched_gain_references_are_validated():
    refused(lambda: checks.matched_gain(K_UP, A_UP, B_UP, "x"),
            "poles must be an array of complex numbers .* got 'x'")
    refused(lambda: checks.matched_gain(K_UP, A_UP, B_UP, POLES[:3]),
            r"4 closed-loop poles \(the model has 4 states\), got 3")
    refused(lambda: checks.matched_gain(K_UP * 1.1, A_UP, B_UP, POLES, params=P.to_dict()),
            r"params must be a PendulumParams .* got a dict: PendulumParams\(\*\*d\)")
    refused(lambda: checks.matched_gain(K_UP, A_UP[:3], B_UP, POLES), r"A must have shape \(4, 4\)")
    refused(lambda: checks.matched_gain(K_UP, A_UP, B_UP, POLES, Km="0.005"), "Km must be a real")
    refused(lambda: checks.matched_gain(K_UP, A_UP, B_UP, POLES, Km=-1.0), "Km must be > 0")
    refused(lambda: checks.matched_gain([10**400, 0, 0, 0], A_UP, B_UP, POLES),
            "K_matched must be 4 numbers")


def test_voltage_limited_poles_arguments_are_validated():
    refused(lambda: checks.voltage_limited_poles(POLES, None),
            "p must be a PendulumParams .* got None")
    refused(lambda: checks.voltage_limited_poles(POLES, P, tilt="0.1"),
            "tilt must be a real number in rad, got '0.1'")
    for tilt in (0.0, 2.0, math.nan):
        refused(lambda t=tilt: checks.voltage_limited_poles(POLES, P, tilt=t), "tilt must be")
    refused(lambda: checks.voltage_limited_poles(POLES, P, settling_max=0), "settling_max must")
    refused(lambda: checks.voltage_limited_poles(POLES, P, u_max=-5), "u_max must be > 0 V")
    refused(lambda: checks.voltage_limited_poles("x", P), "my_poles must be an array")
    refused(lambda: checks.voltage_limited_poles([-3 + 1j, -3 + 2j, -4, -5], P),
            "without its conjugate")


def test_linear_validity_limit_with_empty_angles():
    refused(lambda: checks.linear_validity_limit(0.15, [], [], threshold=90.0),
            "angles must have at least 1 entry, got 0")
    refused(lambda: checks.linear_validity_limit(0.15, ANGLES, FITS, threshold="90"),
            "threshold must be a real number")


def test_largest_discrepancy_without_gains():
    refused(lambda: checks.largest_discrepancy("loop delay", None),
            "gains must be the notebook's dict .* got None")
    refused(lambda: checks.largest_discrepancy("loop delay", {}), "at least one entry")
    refused(lambda: checks.largest_discrepancy(3, GAINS), "must be one of .* got 3 of type int")


def test_friction_model_without_a_selection():
    refused(lambda: checks.friction_model("viscous", None),
            "selection must be labkit's FrictionSelection .* got None")
    refused(lambda: checks.friction_model(None or "viscous", SimpleNamespace(best="viscous")),
            "selection must be")
    refused(lambda: checks.friction_model(["viscous"], SELECTION), "friction_choice must be one of")
    refused(lambda: checks.friction_model("stiction", SELECTION), "friction_choice must be one of")


def test_friction_model_takes_the_laws_the_selection_compared():
    # a selection that also compares aerodynamic drag (issue 11) is read by its own keys
    sel = SimpleNamespace(best="quadratic",
                          delta_aic={"viscous": 30.0, "coulomb": 12.0, "combined": 4.0,
                                     "quadratic": 0.0})
    assert checks.friction_model("Quadratic", sel)
    refused(lambda: checks.friction_model("viscous", sel), "its AIC is 30 above")


def test_closed_form_with_equal_or_swapped_frequencies():
    equal = CF | {"omega_b": CF["omega_a"]}
    refused(lambda: checks.closed_form_identification(*CF_TRUE, **equal),
            "omega_b = .* equal to omega_a .* divides by omega_a\\^2 - omega_b\\^2")
    swapped = CF | {"omega_a": CF["omega_b"], "omega_b": CF["omega_a"]}
    refused(lambda: checks.closed_form_identification(*CF_TRUE, **swapped), "above omega_a")
    refused(lambda: checks.closed_form_identification(*CF_TRUE, **(CF | {"m0": 0.0})),
            "m0 = 0 kg; it must be > 0 kg")
    refused(lambda: checks.closed_form_identification(*CF_TRUE, **(CF | {"Kp": None})),
            "Kp must be a real number")
    # an overdamped run (sigma > omega) has no damped frequency: the slips that need one are
    # skipped, the answer is still judged
    over = CF | {"sigma_a": 2 * CF["omega_a"], "sigma_b": 2 * CF["omega_a"]}
    refused(lambda: checks.closed_form_identification(1.0, 1.0, 1.0, **over),
            "does not follow from")


def test_answers_with_huge_integers_or_complex_values_get_messages():
    refused(lambda: checks.closed_form_identification(10**400, *CF_TRUE[1:], **CF),
            "too large for a float")
    refused(lambda: checks.closed_form_identification(0.0338 + 1j, *CF_TRUE[1:], **CF),
            "complex")
    refused(lambda: checks.closed_form_identification(sp.sqrt(2) * sp.I, *CF_TRUE[1:], **CF),
            "must be a real number")
    # a SymPy number without symbols is a number
    refused(lambda: checks.closed_form_identification(sp.sqrt(2), *CF_TRUE[1:], **CF),
            "m1_cf does not follow")


def test_implausible_magnitudes_are_refused_before_the_numerics_overflow():
    for slip in (dict(m1=1e-300), dict(l2=1e-200), dict(g=1e300), dict(Km=1e-300)):
        p = P.with_(**slip)
        refused(lambda q=p: checks.voltage_limited_poles(POLES, q), "far from any benchtop")
        refused(lambda q=p: checks.prediction_linearization(A_PRED, B_PRED, q), "a unit slip")
        refused(lambda q=p: checks.matched_gain(K_UP, A_UP, B_UP, POLES, params=q),
                "params = PendulumParams")
    refused(lambda: checks.matched_gain(K_UP, A_UP * 1e150, B_UP, POLES),
            r"A must have entries of at most 1e\+08 in magnitude: A\[0, 2\] is 1e\+150")
    refused(lambda: checks.matched_gain(K_UP, A_UP, B_UP * 1e-300, POLES), "no entry above 1e-08")
    refused(lambda: checks.matched_gain(K_UP, A_UP, B_UP, POLES * 1e50), "at most 1e\\+06 1/s")


def test_bad_input_messages_render_without_traceback():
    try:
        checks.voltage_limited_poles(POLES, None)
    except checks.AnswerError as exc:
        lines = exc._render_traceback_()
    assert "p must be a PendulumParams" in lines[0] and len(lines) == 2


# ------------------------------------------------------------------- any input: no raw error

def pick(values):
    """sampled_from(values), with a short repr (Hypothesis warns about a long one)."""
    values = list(values)
    return st.integers(0, len(values) - 1).map(values.__getitem__)


_SYMBOLS = [SIGMA, M2, L2, S.m1, S.g, sp.Symbol("zeta"), sp.Symbol("x"), S.theta2]
scalars = st.one_of(
    st.none(),
    st.just(...),
    st.booleans(),
    st.integers(min_value=-(10**6), max_value=10**6),
    pick([10**400, -(10**30), 2**63, 0]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.complex_numbers(allow_nan=True, allow_infinity=True),
    st.text(max_size=6),
    st.binary(max_size=6),
    pick(_SYMBOLS),
    pick([sp.oo, sp.zoo, sp.nan, sp.I, sp.pi, sp.true, sp.Integer(0), sp.Float(0.5),
          2 * SIGMA * M2 * L2**2, sp.Eq(SIGMA, 1), sp.Function("f")(SIGMA),
          SIGMA / (M2 - M2 + 0), sp.Matrix([1, 2])]),
    st.builds(ufloat, st.floats(-1e3, 1e3), st.floats(1e-9, 10)),
    pick([np.float64(0.1), np.int64(3), np.bool_(True), np.complex128(1j), np.float32(np.nan),
          np.datetime64("2026-01-01")]),
)
arrays = hnp.arrays(
    dtype=st.sampled_from([np.float64, np.complex128, np.int64, np.bool_, np.float32]),
    shape=hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=5),
)
anything = st.one_of(
    scalars,
    arrays,
    st.lists(scalars, max_size=6),
    st.lists(st.lists(st.floats(allow_nan=False, allow_infinity=False), min_size=4,
                      max_size=4), min_size=3, max_size=5),
    st.dictionaries(st.text(max_size=4), scalars, max_size=4),
    pick([{}, [], (), {"viscous": 1.0}, object(), SELECTION, P, P.to_dict(),
          SimpleNamespace(best=None, delta_aic=None), A_PRED, B_PRED, A_DOWN, POLES,
          list(POLES) + [0], [-1.0] * 4, [1.0] * 4, [(0.7, 6.0)] * 2]),
)


# valid parameter sets of any magnitude (a unit slip gives grams or millimetres)
extreme_params = st.builds(
    lambda values: P.with_(**values),
    st.dictionaries(st.sampled_from(["m1", "m2", "l1", "l2", "b1", "b2", "Km", "g"]),
                    st.floats(min_value=1e-300, max_value=1e300), max_size=3))


def scaled(arr):
    """``arr`` times any factor from 1e-300 to 1e300 (infinite where it overflows)."""
    def times(f):
        with np.errstate(over="ignore"):
            return arr * f
    return st.floats(min_value=1e-300, max_value=1e300).map(times)



def either(valid):
    """The valid value or anything at all (so a bad argument meets otherwise valid ones)."""
    return st.one_of(pick([valid]), anything)


def _answers_or_refuses(check, *args, **kwargs):
    try:
        result = check(*args, **kwargs)
    except checks.AnswerError as exc:
        message = str(exc).strip()
    else:
        assert isinstance(result, checks.CheckResult)
        assert result.status in ("correct", "unanswered")
        message = result.message
    assert message, "a result or error without a message"


@settings(max_examples=60)
@given(either(A_DOWN), either(B_DOWN))
def test_down_linearization_any_input(A, B):
    _answers_or_refuses(checks.down_linearization, A, B)


@settings(max_examples=60)
@given(either(SOL["m1"]), either(SOL["Km"]), either(SOL["b1"]))
def test_arm_identification_any_input(m1, Km, b1):
    _answers_or_refuses(checks.arm_identification, m1, Km, b1)


@settings(max_examples=150)
@given(anything)
def test_pendulum_damping_any_input(b2):
    _answers_or_refuses(checks.pendulum_damping, b2)


@settings(max_examples=150)
@given(either(CF_TRUE[0]), either(CF_TRUE[1]), either(CF_TRUE[2]),
       st.fixed_dictionaries({k: either(v) for k, v in CF.items()}),
       either(None) | pick([ufloat(0.0335, 1e-4)]))
def test_closed_form_identification_any_input(m1, Km, b1, data, reference_m1):
    _answers_or_refuses(checks.closed_form_identification, m1, Km, b1, **data,
                        reference_m1=reference_m1)


@settings(max_examples=150)
@given(either(GOOD_M1), either(GOOD_M1), either(BAD_M1))
def test_least_sensitive_m1_any_input(m1_best, from_frequencies, from_decay_rates):
    _answers_or_refuses(checks.least_sensitive_m1, m1_best, from_frequencies=from_frequencies,
                        from_decay_rates=from_decay_rates)


@settings(max_examples=150)
@given(either("combined") | st.sampled_from(["viscous", "coulomb", " COMBINED"]),
       either(SELECTION) | st.builds(
           SimpleNamespace, best=st.sampled_from(["viscous", "combined", 3]),
           delta_aic=st.dictionaries(st.sampled_from(["viscous", "coulomb", "combined"]),
                                     scalars, max_size=3)))
def test_friction_model_any_input(answer, selection):
    _answers_or_refuses(checks.friction_model, answer, selection)


@settings(max_examples=150)
@given(either(A_PRED) | scaled(A_PRED), either(B_PRED), either(P) | extreme_params)
def test_prediction_linearization_any_input(A, B, p):
    _answers_or_refuses(checks.prediction_linearization, A, B, p)


@settings(max_examples=150)
@given(either(0.15), either(ANGLES), either(FITS), either(90.0))
def test_linear_validity_limit_any_input(answer, angles, fits, threshold):
    _answers_or_refuses(checks.linear_validity_limit, answer, angles, fits, threshold=threshold)


@settings(max_examples=150)
@given(either("loop delay"), either(GAINS) | st.dictionaries(st.text(max_size=3), scalars,
                                                             max_size=3))
def test_largest_discrepancy_any_input(answer, gains):
    _answers_or_refuses(checks.largest_discrepancy, answer, gains)


@settings(max_examples=100)
@given(either(K_UP) | scaled(K_UP), either(A_UP) | scaled(A_UP), either(B_UP) | scaled(B_UP),
       either(POLES) | scaled(POLES),
       either(None), either(None) | pick([P]) | extreme_params)
def test_matched_gain_any_input(K, A, B, poles, Km, params):
    _answers_or_refuses(checks.matched_gain, K, A, B, poles, Km=Km, params=params)


@settings(max_examples=60)
@given(either(POLES) | st.lists(st.complex_numbers(max_magnitude=60), min_size=4, max_size=4),
       either(P) | extreme_params, either(0.1), either(3.0), either(None))
def test_voltage_limited_poles_any_input(poles, p, tilt, settling_max, u_max):
    _answers_or_refuses(checks.voltage_limited_poles, poles, p, tilt=tilt,
                        settling_max=settling_max, u_max=u_max)

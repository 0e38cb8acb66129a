"""Issue 11 outside fitting, checks and files: design, closed-loop evaluation, simulation and
the rig on bad input. Named regression tests for each finding, then Hypothesis tests that any
input to a public function of labkit.design and labkit.closedloop gives a result or labkit's own
error with a message, never a raw NumPy / SciPy / python-control exception."""

import datetime
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import sympy as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from uncertainties import ufloat

import labkit
from labkit import closedloop, design, simulate, validate
from labkit.model import linearize
from labkit.params import example_params
from labkit.rig import MAX_CAPTURE, open_rig

P = example_params()
A_UP, B_UP = linearize(P, "up")
AV_UP, BV_UP = linearize(P, "up", input="voltage")
POLES = [-5.0, -5.0, -5.0, -5.0]
K_TAU = design.place(A_UP, B_UP, POLES)
K_VOLT = design.place(AV_UP, BV_UP, POLES)
FB = design.state_feedback(K_TAU, input="torque", Km=P.Km, about="up")
LABKIT = Path(labkit.__file__).resolve().parent


def _raised_in_labkit(exc: BaseException) -> bool:
    tb = exc.__traceback__
    last = None
    while tb is not None:
        last, tb = tb, tb.tb_next
    return last is not None and LABKIT in Path(last.tb_frame.f_code.co_filename).resolve().parents


def _result_or_own_error(call, *args, **kwargs):
    """``call`` returns, or raises a labkit ValueError/TypeError with a message (not a raw
    library error: the raising frame is labkit's own code)."""
    try:
        return call(*args, **kwargs)
    except (ValueError, TypeError) as exc:
        error = exc
    message = str(error).strip()
    assert message, f"{type(error).__name__} without a message"
    assert _raised_in_labkit(error), (
        f"raw {type(error).__module__}.{type(error).__name__} reached the user: {message}")
    return None


# ------------------------------------------------------------------- 1. sizes and durations


def test_capture_of_a_billion_seconds_is_refused_with_the_bound():
    with open_rig("sim://") as rig:
        with pytest.raises(ValueError,
                           match=r"duration must be <= 3600 s .*one hour.*got 1000000000.0"):
            rig.capture(1e9)
        with pytest.raises(ValueError, match="duration must be <= 3600 s"):
            rig.capture(MAX_CAPTURE + 1.0)
        assert len(rig.capture(0.1)) == 51  # the rig is still usable
    assert MAX_CAPTURE == 3600.0


def test_evaluate_with_t_final_1e7_is_refused_not_a_memory_error():
    with pytest.raises(ValueError, match=r"t_final must be > 0 and <= 600 s, got 10000000.0"):
        closedloop.evaluate(P, K_TAU, input="torque", t_final=1e7)
    for bad in ("5", None, math.nan, -1.0, 1j):
        with pytest.raises(ValueError, match="t_final"):
            closedloop.evaluate(P, K_TAU, input="torque", t_final=bad)


def test_simulate_with_absurd_durations_names_the_bound():
    with pytest.raises(ValueError, match=r"t_final = 10000000.0 s .*5e\+09 controller samples"
                                         r".*MAX_RK4_STEPS"):
        simulate.simulate(P, [0.0, 3.0, 0.0, 0.0], 1e7)
    with pytest.raises(ValueError, match=r"substeps .* must be >= 1 and <= 1000"):
        simulate.simulate(P, [0.0, 3.0, 0.0, 0.0], 1.0, substeps=10**6)
    # within the work bound, but 20 GB to store: refused by its size, with what to change
    with pytest.raises(ValueError, match=r"100000 runs .* would store .*20 GB.*every=None"):
        simulate.simulate_batch(P, np.zeros((10**5, 4)), 10.0, FB)
    with pytest.raises(ValueError, match=r"1000000 runs .* RK4 steps.*MAX_RK4_STEPS"):
        simulate.simulate_batch(P, np.zeros((10**6, 4)), 100.0, FB, every=None)
    with pytest.raises(ValueError, match=r"every \(the number of samples per stored sample\)"):
        simulate.simulate_batch(P, np.zeros((2, 4)), 1.0, FB, every=0)
    # the limits leave real work alone: a long run that stores only its ends
    res = simulate.simulate_batch(P, np.tile([0.0, math.pi + 0.1, 0.0, 0.0], (4, 1)), 60.0, FB,
                                  every=None)
    assert res.x.shape == (4, 2, 4) and np.all(np.isfinite(res.final))


def test_region_of_attraction_with_absurd_grids_and_resolutions():
    with pytest.raises(ValueError, match=r"1 x 1000 x 1000 = 1000000 initial states.*coarser"):
        closedloop.region_of_attraction(P, K_TAU, input="torque",
                                        phi=np.linspace(-1, 1, 1000),
                                        phi_dot=np.linspace(-1, 1, 1000))
    for res in (1e-9, 0.0, 2.0, math.pi):  # 2.0 rad: no scan at all, max_tilt would read pi/2
        with pytest.raises(ValueError, match=r"tilt_resolution must be >= 0.0001 and <= 0.785"):
            closedloop.region_of_attraction(P, K_TAU, input="torque", tilt_resolution=res)
    with pytest.raises(ValueError, match="phi must be an array of real numbers"):
        closedloop.region_of_attraction(P, K_TAU, input="torque", phi="0.1")
    with pytest.raises(ValueError, match="t_final must be > 0 and <= 600 s"):
        closedloop.region_of_attraction(P, K_TAU, input="torque", t_final=1e6)


def test_robustness_refuses_bad_run_settings_instead_of_not_recovered():
    unc = {"m2": ufloat(P.m2, 0.001)}
    with pytest.raises(ValueError, match="not a whole number of controller samples"):
        closedloop.robustness(P, K_TAU, unc, input="torque", n=2, t_final=0.0011)
    with pytest.raises(ValueError, match=r"n \(number of draws\) must be >= 1 and <= 100000"):
        closedloop.robustness(P, K_TAU, unc, input="torque", n=10**9)
    with pytest.raises(ValueError, match="seed must be an int"):
        closedloop.robustness(P, K_TAU, unc, input="torque", n=2, seed=1.5)
    with pytest.raises(ValueError, match="seed must be >= 0"):
        closedloop.robustness(P, K_TAU, unc, input="torque", n=2, seed=-1)


@pytest.mark.parametrize(
    ("u", "match"),
    [
        (lambda t: "1.0", r"u\(t\) of set_voltage\(u\) at t = 0 s must be a real number in V, "
                          r"got '1.0'.*text"),
        (lambda t: np.array([1.0, 2.0]), r"at t = 0 s must be a real number.*not several"),
        (lambda t, u: 1.0, r"u must be a function of one argument, the time t in s.*\(t, u\)"),
        (lambda t: None, r"at t = 0 s .*got None"),
        (lambda t: math.nan, r"at t = 0 s must be a finite number in V, got nan"),
        ("2.0", r"voltage u must be a real number in V, got '2.0'"),
    ],
)
def test_set_voltage_with_a_bad_function_or_value(u, match):
    with open_rig("sim://") as rig:
        with pytest.raises(ValueError, match=match):
            rig.set_voltage(u)
        assert rig.voltage == 0.0  # nothing was set


def test_set_voltage_function_that_goes_bad_during_a_capture():
    def u(t):
        return 1.0 if t < 0.5 else "off"

    with open_rig("sim://") as rig:
        rig.set_voltage(u)
        assert rig.voltage is u  # the student's own function, as given
        with pytest.raises(ValueError, match=r"u\(t\) of set_voltage\(u\) at t = 0.5 s"):
            rig.capture(1.0)
        assert rig.voltage == 0.0 and not rig.controller_enabled  # stopped: 0 V
        rig.set_voltage(lambda t: np.float64(2.0))  # NumPy numbers are volts too
        assert rig.capture(0.1).frame["u"].iloc[-1] == pytest.approx(2.0)


# ------------------------------------------------------------------------- 2. unit slip


def test_rig_gains_refuses_a_voltage_input_gain_divided_by_km_again():
    with pytest.raises(ValueError, match=r"rig gain Kp2 = 2571 V/rad .* 10 V limit at a tilt of "
                                         r"0.0039 rad .*K looks designed for voltage input"
                                         r".*divides it by Km = 0.005 N m/V a second time"):
        design.rig_gains(K_VOLT, P.Km)
    # the same numbers on purpose
    assert design.rig_gains(K_VOLT, P.Km, check_units=False)["Kp2"] == pytest.approx(2571.5,
                                                                                     rel=1e-3)
    # correct uses: torque designs up to fast poles, and the voltage gain itself
    for poles in (POLES, [-1, -1.5, -2, -3], [-20] * 4, [-25 + 10j, -25 - 10j, -25, -26]):
        gains = design.rig_gains(design.place(A_UP, B_UP, poles), P.Km)
        assert abs(gains["Kp2"]) < design.RIG_U_MAX / design.RIG_GAIN_MIN_TILT
    np.testing.assert_allclose(design.gain_vector(design.rig_gains(K_TAU, P.Km), P.Km), K_TAU)
    # a gain that is huge either way is not blamed on the input
    with pytest.raises(ValueError, match="not a torque-input gain .* or its poles are far too"):
        design.rig_gains(K_VOLT * 1e3, P.Km)
    with pytest.raises(ValueError, match="check_units must be True or False"):
        design.rig_gains(K_TAU, P.Km, check_units="no")


# ------------------------------------------------------------- 3. the shared validators


def test_scalar_validators_are_labkit_validate():
    for call, match in [
        (lambda: design.rig_gains(K_TAU, "0.005"), r"Km \(computer output to torque, N m/V\) "
                                                   r"must be a real number in N m/V"),
        (lambda: design.rig_gains(K_TAU, ufloat(0.005, 1e-4)), r"Km.*uncertainty.*x\.n"),
        (lambda: design.gain_vector({"Kp1": 1, "Kp2": 2, "Kd1": 3, "Kd2": True}, P.Km),
         r"gain Kd2 must be a real number in V s/rad.*True/False"),
        (lambda: closedloop.evaluate(P, K_TAU, input="torque", u_max=10**400),
         r"u_max must be a finite number in V.*too large"),
        (lambda: closedloop.evaluate(P, K_TAU, input="torque", settle=1.0),
         r"settle must be > 0 and < 1 \(a fraction"),
        (lambda: simulate.simulate(P, [0, 1, 0, 0], 1.0, u_max=-1.0),
         r"u_max must be > 0 V \(or None for no saturation\)"),
        (lambda: simulate.simulate(P, ["0", "1", 0, 0], 1.0), r"initial state\[0\] must be a "
                                                              "number"),
    ]:
        with pytest.raises(validate.InputError, match=match):
            call()
    with open_rig("sim://") as rig, pytest.raises(validate.InputError, match="gain Kp1"):
        rig.set_gains(Kp1=1 + 2j)


# ---------------------------------------------------------------- 4. Hypothesis: any input

scalars = st.one_of(
    st.floats(), st.floats(min_value=-1e3, max_value=1e3), st.integers(),
    st.integers(min_value=-(10**400), max_value=10**400), st.complex_numbers(),
    st.text(max_size=5), st.binary(max_size=4), st.booleans(), st.none(),
    st.sampled_from([np.float64(1.0), np.int64(-3), np.float32("nan"), np.array(2.0),
                     ufloat(1.0, 0.1), sp.Rational(1, 3), sp.Symbol("x"), sp.pi, Ellipsis,
                     np.timedelta64(1, "s"), datetime.datetime(2026, 1, 1), object()]),
)
_shapes = hnp.array_shapes(min_dims=0, max_dims=3, max_side=5)
arrays = st.one_of(
    hnp.arrays(np.float64, _shapes, elements=st.floats()),
    hnp.arrays(np.float64, _shapes, elements=st.floats(-10, 10)),
    hnp.arrays(np.complex128, _shapes, elements=st.complex_numbers(max_magnitude=10)),
    hnp.arrays(np.int64, _shapes, elements=st.integers(-5, 5)),
    hnp.arrays(np.bool_, _shapes),
    hnp.arrays("U3", _shapes),
    hnp.arrays(np.object_, hnp.array_shapes(max_dims=2, max_side=4),
               elements=st.sampled_from([1.0, "x", None, ufloat(1.0, 0.1), 10**400, 1j])),
)
anything = st.one_of(
    scalars, arrays, st.lists(scalars, max_size=6),
    st.lists(st.lists(st.floats(-10, 10), min_size=4, max_size=4), min_size=1, max_size=5),
    st.dictionaries(st.text(max_size=4), scalars, max_size=4),
    st.sampled_from([{}, [], (), P, P.to_dict(), A_UP, B_UP, K_TAU, FB, SimpleNamespace(K=1),
                     [-1.0] * 4, [1.0] * 4, [0.0] * 4, np.zeros((4, 4)), np.eye(4) * 1e300,
                     {"Kp1": 1.0, "Kp2": 2.0, "Kd1": 3.0, "Kd2": "4"}]),
)


def either(valid):
    """The valid value or anything at all (so a bad argument meets otherwise valid ones)."""
    return st.one_of(st.just(valid), anything)


def scaled(arr):
    """``arr`` times any factor from 1e-300 to 1e300 (infinite where it overflows)."""
    def times(f):
        with np.errstate(over="ignore"):
            return np.asarray(arr) * f
    return st.floats(min_value=1e-300, max_value=1e300).map(times)


FAST = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.too_slow])
FEW = settings(max_examples=25, deadline=None,
               suppress_health_check=[HealthCheck.too_slow])


@FAST
@given(either(A_UP) | scaled(A_UP), either(B_UP) | scaled(B_UP),
       either(POLES) | st.lists(st.complex_numbers(max_magnitude=100), min_size=1, max_size=5))
def test_place_any_input(A, B, poles):
    K = _result_or_own_error(design.place, A, B, poles)
    if K is not None:
        assert np.all(np.isfinite(K))


@FAST
@given(either(A_UP) | scaled(A_UP), either(B_UP) | scaled(B_UP), either(np.eye(4)),
       either(np.eye(1)) | either(1.0))
def test_lqr_any_input(A, B, Q, R):
    _result_or_own_error(design.lqr, A, B, Q, R)


@FAST
@given(anything | st.lists(st.complex_numbers(), min_size=1, max_size=6))
def test_characteristic_polynomial_any_input(poles):
    _result_or_own_error(design.characteristic_polynomial, poles)


@FAST
@given(anything | st.lists(st.floats(), min_size=1, max_size=6))
def test_poles_from_polynomial_any_input(coeffs):
    _result_or_own_error(design.poles_from_polynomial, coeffs)


@FAST
@given(either([0.7, 0.9]) | scalars, either([6.0, 12.0]) | scalars)
def test_poles_from_specs_any_input(zeta, omega_n):
    _result_or_own_error(design.poles_from_specs, zeta, omega_n)


@FAST
@given(anything | st.lists(st.complex_numbers(), min_size=1, max_size=6))
def test_damping_ratios_and_natural_frequencies_any_input(poles):
    _result_or_own_error(design.damping_ratios, poles)
    _result_or_own_error(design.natural_frequencies, poles)


@FAST
@given(either(A_UP) | scaled(A_UP), either(B_UP) | scaled(B_UP))
def test_controllability_any_input(A, B):
    _result_or_own_error(design.controllability, A, B)


@FAST
@given(either(A_UP), either(B_UP), either(K_TAU) | scaled(K_TAU), either(POLES))
def test_verify_placement_closed_loop_poles_coefficient_matching_any_input(A, B, K, poles):
    _result_or_own_error(design.verify_placement, A, B, K, poles)
    _result_or_own_error(design.closed_loop_poles, A, B, K)
    _result_or_own_error(design.coefficient_matching, A, B,
                         np.poly(POLES) if isinstance(poles, list) else poles)


@FAST
@given(either(K_TAU) | scaled(K_TAU), either(P.Km) | scalars)
def test_rig_gains_any_input(K, Km):
    gains = _result_or_own_error(design.rig_gains, K, Km)
    if gains is not None:
        assert all(math.isfinite(v) for v in gains.values())


@FAST
@given(either({"Kp1": -0.2, "Kp2": 12.9, "Kd1": -0.24, "Kd2": 0.89})
       | st.dictionaries(st.sampled_from(design.GAIN_NAMES), scalars, min_size=4),
       either(P.Km) | scalars)
def test_gain_vector_any_input(gains, Km):
    _result_or_own_error(design.gain_vector, gains, Km)


@FAST
@given(either(K_TAU) | scaled(K_TAU), st.sampled_from(["torque", "voltage"]) | anything,
       either(P.Km) | scalars, either("up") | st.sampled_from(["down", "UP", "sideways"]))
def test_state_feedback_any_input(K, input, Km, about):
    fb = _result_or_own_error(design.state_feedback, K, input=input, Km=Km, about=about)
    if fb is not None:
        assert np.isfinite(fb(0.0, [0.0, math.pi + 0.1, 0.0, 0.0]))


@FEW
@given(either(P), either(K_TAU) | scaled(K_TAU) | either(FB),
       st.sampled_from(["torque", "voltage", None]) | scalars,
       either([0.1]) | st.lists(st.floats(-2, 2), max_size=3), either(0.2) | scalars,
       either(500.0) | scalars, either(10.0) | scalars, either(0.02) | scalars)
def test_evaluate_any_input(p, K, input, tilts, t_final, rate, u_max, settle):
    if isinstance(t_final, int | float) and not isinstance(t_final, bool) and t_final > 2:
        t_final = 0.2  # keep it quick: the bound is tested above
    if isinstance(rate, int | float) and not isinstance(rate, bool) and rate > 2000:
        rate = 500.0
    _result_or_own_error(closedloop.evaluate, p, K, input=input, tilts=tilts, t_final=t_final,
                         rate=rate, u_max=u_max, settle=settle)


@FEW
@given(either([-0.2, 0.2]) | st.lists(st.floats(-2, 2), max_size=3),
       either([0.0]) | st.lists(st.floats(-5, 5), max_size=3),
       either((0.0,)) | st.lists(st.floats(-1, 1), max_size=2),
       either(0.5) | st.floats(0.2, 2.0) | scalars, either(10.0) | scalars)
def test_region_of_attraction_any_input(phi, phi_dot, theta1, tilt_resolution, u_max):
    if isinstance(tilt_resolution, int | float) and 0 < tilt_resolution < 0.2:
        tilt_resolution = 0.2  # keep the tilt scan short
    _result_or_own_error(closedloop.region_of_attraction, P, K_TAU, input="torque", phi=phi,
                         phi_dot=phi_dot, theta1=theta1, t_final=0.2,
                         tilt_resolution=tilt_resolution, u_max=u_max)


@FEW
@given(either({"m2": ufloat(P.m2, 0.001)}) | anything, either(3) | scalars,
       either(0) | scalars, either(None) | either(0.1) | scalars)
def test_robustness_any_input(uncertainty, n, seed, tilt):
    if isinstance(n, int) and not isinstance(n, bool) and n > 5:
        n = 5
    _result_or_own_error(closedloop.robustness, P, K_TAU, uncertainty, input="torque", n=n,
                         seed=seed, tilt=tilt, t_final=0.2)


RUN = closedloop.evaluate(P, K_TAU, input="torque", tilts=[0.1], t_final=1.0)


@FAST
@given(either(RUN.response.t) | anything, either(RUN.response.x[0]) | anything,
       either(RUN.u_demand[0]) | anything, either(10.0) | scalars, either(0.1) | scalars,
       either(0.02) | scalars)
def test_closed_loop_metrics_any_input(t, x, u_demand, u_max, phi0, settle):
    _result_or_own_error(closedloop.closed_loop_metrics, t, x, u_demand, u_max=u_max,
                         phi0=phi0, settle=settle)


@FAST
@given(either(RUN.runs.iloc[0]) | either(RUN.runs.iloc[0].to_dict()) | anything,
       either(RUN.poles) | anything, either(10.0) | either(0.5) | scalars)
def test_saturation_cause_any_input(run, poles, u_max):
    out = _result_or_own_error(closedloop.saturation_cause, run, poles, u_max=u_max)
    if out is not None:
        assert out[0] in ("fast", "damping", "slow", "tilt") and out[1]

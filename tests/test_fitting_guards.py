"""Issue 11 in fitting: unit slips, raw library errors, noise taken for a swing (regressions),
and property tests: any input to a public fitting function gives a result or a FitError."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from labkit import datasets, fitting, verify
from labkit.fitting import FitError

T = np.arange(1500) * 0.002
DECAY = 0.4 * np.exp(-0.4 * T) * np.cos(6.0 * T + 0.2) + 0.01


@pytest.fixture(scope="module")
def arm_recs():
    return datasets.load_group("identification")


@pytest.fixture(scope="module")
def swing():
    return datasets.load_group("free_swing")[0]


# ------------------------------------------------------------------ unit slips (issue 11)

def test_arm_length_in_mm_is_named(arm_recs):
    with pytest.raises(FitError, match=r"l1 \(arm length\) = 83 m .*83 mm, pass l1=0.083"):
        fitting.identify_arm(arm_recs, l1=83)
    with pytest.raises(FitError, match="l1=0.083"):
        fitting.identify_arm_from_values([6.5, 4.1], [1.0, 0.4], [2, 2], [0, 0.05], [None, None],
                                         l1=83)


def test_masses_in_grams_are_named(swing):
    with pytest.raises(FitError, match=r"m2 = 18 kg .* 18 g, pass m2=0.018"):
        fitting.identify_pendulum_damping(swing, m2=18, l2=0.0987)
    with pytest.raises(FitError, match=r"m0\[1\] = 50 kg .*m0\[1\]=0.05"):
        fitting.identify_arm_from_values([6.5, 4.1], [1.0, 0.4], [2, 2], [0, 50], [None, None],
                                         l1=0.083)
    with pytest.raises(FitError, match="m0=0.05"):
        fitting.two_mass_closed_form(omega_a=6.5, omega_b=4.1, sigma_a=1.0, sigma_b=0.4, Kp=2.0,
                                     m0=50.0, r0=0.083, l1=0.083)


@pytest.mark.parametrize("stamp", ["timedelta64[ns]", "datetime64[ns]"])
def test_times_as_numpy_time_types_are_refused(stamp):
    t = (T * 1e9).astype("int64").astype(stamp)
    with pytest.raises(FitError, match="seconds as plain numbers"):
        fitting.fit_damped_oscillation(t, DECAY)
    with pytest.raises(FitError, match="seconds as plain numbers"):
        fitting.pendulum_damping(t, DECAY, 0.018, 0.086)


def test_far_time_offset_and_huge_scale_are_clear():
    with pytest.raises(FitError, match=r"t - t\[0\]"):
        fitting.fit_damped_oscillation(T + 2000.0, DECAY)
    fit = fitting.fit_damped_oscillation(T + 10.0, DECAY)  # a modest offset is fine
    assert math.isfinite(fit.amplitude.s)
    with pytest.raises(FitError, match="wrong unit"):
        fitting.fit_damped_oscillation(T, DECAY * 1e200)
    with pytest.raises(FitError, match="not a time in seconds"):
        fitting.fit_damped_oscillation(T * 1e9 + 1.7e18, DECAY)


# -------------------------------------------------------- raw errors from inside (issue 11)

def test_identify_arm_given_the_wrong_container(arm_recs):
    for bad, what in ((arm_recs[0], "single Recording"), (None, "None"), ("data/x.csv", "str")):
        with pytest.raises(FitError, match=what):
            fitting.identify_arm(bad, l1=0.083)
    from_gen = fitting.identify_arm((r for r in arm_recs), l1=0.083)
    assert from_gen.m1.n == fitting.identify_arm(list(arm_recs), l1=0.083).m1.n


def test_pendulum_damping_given_bytes_or_strings():
    for bad in (b"0.1 0.2", "0.1, 0.2", None, {"t": 1}):
        with pytest.raises(FitError):
            fitting.pendulum_damping(bad, bad, 0.018, 0.086)
    with pytest.raises(FitError, match="method must be one of"):
        fitting.pendulum_damping(T, DECAY, 0.018, 0.086, method=None)


# ------------------------------------------------------ confident answers from noise

def test_pendulum_damping_of_pure_noise_is_refused():
    rng = np.random.default_rng(3)
    t = np.arange(3000) * 0.01
    for _ in range(5):
        with pytest.raises(FitError):
            fitting.pendulum_damping(t, 0.01 * rng.standard_normal(t.size), 0.018, 0.086)


def test_log_decrement_refuses_growth_clipping_and_noise():
    growing = 0.1 * np.exp(0.4 * T) * np.cos(6.0 * T)
    with pytest.raises(FitError, match="grows"):
        fitting.log_decrement(T, growing)
    clipped = np.clip(0.5 * np.exp(-0.4 * T) * np.cos(6.0 * T), -0.3, 0.3)
    with pytest.raises(FitError, match="clipped"):
        fitting.log_decrement(T, clipped)
    with pytest.raises(FitError, match="refused"):
        fitting.log_decrement(T, np.random.default_rng(0).standard_normal(T.size))
    t = np.arange(3000) * 0.002
    decay = 0.4 * np.exp(-0.4 * t) * np.cos(6.0 * t + 0.2)
    assert fitting.log_decrement(t, decay).sigma == pytest.approx(0.4, rel=0.02)


def test_equivalent_length_is_checked(swing):
    with pytest.raises(FitError, match="equivalent length"):
        fitting.identify_pendulum_damping(swing, m2=0.0182, l2=1.0)
    unknown = fitting.identify_pendulum_damping(swing, m2=0.0182, l2=None)
    assert unknown.inertia == pytest.approx(0.0182 * unknown.l2_from_frequency.n**2)


def test_b2_has_a_systematic_part_from_the_friction_laws(swing):
    res = fitting.identify_pendulum_damping(swing, m2=0.0182, l2=0.0987)
    visc, comb = (2 * res.inertia * res.friction.fits[k].sigma.n for k in ("viscous", "combined"))
    assert res.b2_systematic == pytest.approx(abs(visc - comb) / 2)
    assert res.b2_systematic > 10 * res.best_b2.s  # the law matters far more than the noise
    assert res.b2_with_systematic.s == pytest.approx(math.hypot(res.best_b2.s, res.b2_systematic))


def test_oscillation_fit_says_how_well_it_explains():
    fit = fitting.fit_damped_oscillation(T, DECAY)
    assert fit.explained == pytest.approx(1.0)
    assert fit.band_snr > 1e6
    rec = datasets.load_group("identification")[0]
    fit = fitting.fit_damped_oscillation(rec.t, rec.frame["theta1"].to_numpy())
    q = 2 * math.pi / 2048
    assert fit.noise_floor >= q / math.sqrt(12) * 0.99
    assert 0.99 < fit.explained < 1.0


# ------------------------------------------------------------------- property tests

numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**30, 10**30))
junk = st.one_of(
    st.none(), st.booleans(), numbers, st.text(max_size=5), st.binary(max_size=5),
    st.lists(numbers, max_size=30), st.dictionaries(st.text(max_size=2), numbers, max_size=2),
    st.lists(st.floats(-1e3, 1e3), min_size=10, max_size=60).map(np.array),
)


def _ok(call):
    try:
        call()
    except FitError as exc:
        assert str(exc)  # noqa: PT017 - the message must say something
    except Exception as exc:  # noqa: BLE001 - the point: nothing else may escape
        pytest.fail(f"raw {type(exc).__name__}: {exc}")


@settings(max_examples=60)
@given(t=junk, y=junk)
def test_any_series_input(t, y):
    _ok(lambda: fitting.fit_damped_oscillation(t, y))
    _ok(lambda: fitting.log_decrement(t, y))
    _ok(lambda: fitting.fit_friction_models(t, y))
    _ok(lambda: fitting.pendulum_damping(t, y, 0.018, 0.086))
    _ok(lambda: verify.fit_percent(t, y))
    _ok(lambda: verify.peak_error(t, y))
    _ok(lambda: verify.compare_modes(t, {"a": y}))


@settings(max_examples=60)
@given(a=junk, b=junk, c=junk)
def test_any_scalar_input(a, b, c):
    _ok(lambda: fitting.pendulum_damping(T, DECAY, a, b, g=c))
    _ok(lambda: fitting.pendulum_damping(T, DECAY, 0.018, 0.086, method=a, max_amplitude=b,
                                         drop_release=c))
    _ok(lambda: fitting.fit_damped_oscillation(T, DECAY, min_cycles=a, noise_std=b,
                                               allow_growth=True))
    _ok(lambda: fitting.identify_arm_from_values(a, b, c, [0, 0.05], [None, None], l1=0.083))
    _ok(lambda: fitting.identify_arm_from_values([6.5, 4.1], [1.0, 0.4], [2, 2], a, b, l1=c))
    _ok(lambda: fitting.identify_arm(a, l1=b))
    _ok(lambda: fitting.identify_pendulum_damping(a, m2=b, l2=c))
    _ok(lambda: fitting.two_mass_closed_form(omega_a=a, omega_b=b, sigma_a=c, sigma_b=0.4,
                                             Kp=2.0, m0=0.05, r0=0.083, l1=0.083))
    _ok(lambda: fitting.coulomb_viscous_response(a, 6.0, b, 0.01, c, 0.0))
    _ok(lambda: fitting.damped_oscillation_jacobian(a, b))
    _ok(lambda: fitting.pendulum_damping_runs(a, m2=b, l2=c))
    _ok(lambda: verify.prediction_metrics(a, b, c))

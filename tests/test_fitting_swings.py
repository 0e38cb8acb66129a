"""Several free swings of one pendulum at once (issue 11): shared friction, quadratic drag
among the laws, an explicit verdict against each run's noise floor."""

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from labkit import data, datasets, fitting
from labkit.fitting import FitError

REAL = Path(__file__).parent / "data" / "free_swing_real"
W0 = 10.0  # rad/s
Q = 2 * math.pi / 4096  # rad per count


def simulated_swing(a0, sigma, f, drag, seed, duration=6.0, rate=200.0, offset=0.01):
    """A quantized free swing of ``phi'' + 2 sigma phi' + f sign + drag phi'|phi'| +
    W0^2 sin(phi) = 0`` released at rest from ``a0`` rad."""
    def rhs(_, x):
        v = x[1]
        return [v, -2 * sigma * v - f * np.tanh(v / 1e-3) - drag * v * abs(v)
                - W0**2 * math.sin(x[0])]
    t = np.arange(0.0, duration, 1.0 / rate)
    sol = solve_ivp(rhs, (0, duration), [a0, 0.0], t_eval=t, rtol=1e-10, atol=1e-12,
                    max_step=0.002)
    y = sol.y[0] + offset + np.random.default_rng(seed).normal(0, Q / 4, t.size)
    return t, Q * np.round(y / Q)


@pytest.fixture(scope="module")
def drag_runs():
    return [simulated_swing(a0, 0.0, 0.3, 0.05, seed) for a0, seed in ((1.4, 1), (0.7, 2))]


@pytest.mark.slow
def test_shared_drag_is_found_and_explains_every_run(drag_runs):
    res = fitting.pendulum_damping_runs(drag_runs, m2=0.018, l2=None)
    assert "quadratic" in res.best
    assert res.laws[res.best].drag.n == pytest.approx(0.05, rel=0.15)
    assert res.omega0.n == pytest.approx(W0, rel=2e-3)
    assert res.runs["explained"].all(), res.verdict
    assert "explains every run within its noise floor" in res.verdict
    # the viscous law alone cannot: it leaves far more than the floor
    assert min(res.laws["viscous"].rms.values()) > 3 * res.runs["noise_floor"].max()


@pytest.mark.slow
def test_real_swings_get_an_honest_verdict():
    runs = [datasets.load(datasets.REAL_FREE_SWING)]
    runs += [data.import_free_swing_txt(REAL / f"pendulum_free_swing_data_0{i}.txt",
                                        source="jensen-benard/rotary-inverted-pendulum", trial=i)
             for i in (2, 3)]
    res = fitting.pendulum_damping_runs(runs, m2=0.0162)
    assert set(res.laws) == set(fitting.FRICTION_LAWS)
    assert res.omega0.n == pytest.approx(10.95, abs=0.05)
    # the swing from near the top (157 deg) is not explained by any law within its noise
    # floor, and the verdict says so (issue 11)
    top = res.runs.iloc[1]
    assert math.degrees(top["amplitude_max"]) > 150
    assert not top["explained"]
    assert "No friction law" in res.verdict and "NOT explained" in res.verdict
    assert res.b2_systematic > 0


def test_swing_runs_refuse_bad_input(drag_runs):
    with pytest.raises(FitError, match="empty"):
        fitting.pendulum_damping_runs([], m2=0.018)
    with pytest.raises(FitError, match="single Recording"):
        fitting.pendulum_damping_runs(datasets.load(datasets.REAL_FREE_SWING), m2=0.018)
    with pytest.raises(FitError, match=r"swings\[1\]"):
        fitting.pendulum_damping_runs([drag_runs[0], (drag_runs[0][0], 0 * drag_runs[0][1])],
                                      m2=0.018)
    with pytest.raises(FitError, match="m2=0.018"):
        fitting.pendulum_damping_runs(drag_runs, m2=18)


# ------------------------------------------------- the swing model's integrals and iteration


@pytest.mark.parametrize("m", [1e-14, 1e-8, 1e-4, 0.01, 0.3, 0.7, 0.96, 0.9999])
def test_swing_integral_matches_mpmath_at_every_amplitude(m):
    """K(m) and E(m) - (1 - m) K(m) from the AGM within a few ulp of mpmath, small m included."""
    import mpmath

    from labkit.fitting.pendulum import _ellip_agm, _swing_integral

    mpmath.mp.dps = 40
    K, excess = _ellip_agm(m)
    Kt = mpmath.ellipk(m)
    assert K == pytest.approx(float(Kt), rel=4e-15)
    assert excess == pytest.approx(float(mpmath.ellipe(m) - (1 - mpmath.mpf(m)) * Kt), rel=4e-15)
    a = 2.0 * math.asin(math.sqrt(m))  # the amplitude whose m this is
    (value, slope), (value_neg, _) = _swing_integral(a), _swing_integral(-a)
    assert value == value_neg == pytest.approx(8.0 * excess, rel=1e-15)
    assert slope == pytest.approx(2.0 * math.sin(a) * K, rel=1e-15)
    if m < 1e-4:
        assert value == pytest.approx(math.pi * a * a / 2.0, rel=1e-3)


def test_swing_sequence_matches_the_equation_of_motion():
    """Turning points from the energy balance against solve_ivp of the damped pendulum."""
    from labkit.fitting.pendulum import _swing_sequence

    w0, sigma, f = 12.0, 0.08, 0.6
    a0 = 1.2

    def rhs(t, x):
        return [x[1], -2 * sigma * x[1] - w0**2 * math.sin(x[0]) - f * np.sign(x[1])]

    def turn(t, x):
        return x[1]

    sol = solve_ivp(rhs, (0, 6), [a0, 0.0], events=turn, rtol=1e-11, atol=1e-12,
                    max_step=0.01)
    peaks = np.abs(sol.y_events[0][:, 0])
    peaks = np.r_[a0, peaks[np.abs(sol.t_events[0]) > 1e-9]][:12]
    seq = _swing_sequence(a0, w0, sigma, f, peaks.size)[0]
    # the viscous work uses the undamped profile: error about (sigma pi / w0)^2 / 3 of sigma
    assert np.max(np.abs(seq - peaks)) < 2e-4
    both = _swing_sequence(np.array([a0, 0.5]), w0, np.array([sigma, 0.0]), f, 5)
    assert both.shape == (2, 5) and np.array_equal(both[0], seq[:5])
    with_drag = _swing_sequence(a0, w0, sigma, f, 5, drag=0.0)
    assert np.allclose(with_drag, seq[:5], rtol=0, atol=1e-12)

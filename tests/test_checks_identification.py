"""Notebook 01's by-hand checks (labkit.checks.identification) and fitting.b2_systematic.

Each check is driven through its public interface with a correct answer computed the way a
student would (np.polyfit / linregress on the given peaks) and with the slips the messages
name; the peaks are synthetic (seeded), so each test costs milliseconds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from uncertainties import ufloat, umath

from labkit import checks, datasets, fitting
from labkit.checks.identification import decay_reference
from labkit.params import PendulumParams

W_D, SIGMA = 8.3, 0.25  # rad/s, 1/s: the decay the synthetic peaks come from


def _peaks(omega_d=W_D, sigma=SIGMA, n=9, seed=1):
    rng = np.random.default_rng(seed)
    half = math.pi / omega_d
    t = 0.2 + half * np.arange(n) + rng.normal(0, 2e-3, n)
    y = (-1.0) ** np.arange(n) * 0.7 * np.exp(-sigma * t) * (1 + rng.normal(0, 0.01, n))
    return t, y


def _by_hand(t, y):
    """What a student writes: two line fits with their covariance (np.polyfit)."""
    (h, _), cov = np.polyfit(np.arange(t.size), t, 1, cov=True)
    (slope, _), cov2 = np.polyfit(t, np.log(np.abs(y)), 1, cov=True)
    return math.pi / h, math.pi * math.sqrt(cov[0, 0]) / h**2, -slope, math.sqrt(cov2[0, 0])


def _wrong(result, t, y, **kw):
    with pytest.raises(checks.AnswerError) as info:
        checks.decay_by_hand(result, t_peaks=t, peaks=y, **kw)
    return str(info.value).replace("\n  ", " ")


def test_decay_by_hand_accepts_the_line_fits_and_another_honest_method():
    t, y = _peaks()
    hand = _by_hand(t, y)
    assert checks.decay_by_hand(hand, t_peaks=t, peaks=y)
    assert hand[0] == pytest.approx(W_D, rel=0.01) and hand[2] == pytest.approx(SIGMA, rel=0.1)
    # the maxima only, a full period apart, and linregress: consistent within the errors
    from scipy import stats

    fit_t = stats.linregress(np.arange(t[::2].size), t[::2])
    fit_y = stats.linregress(t[::2], np.log(y[::2]))
    other = (2 * math.pi / fit_t.slope, 2 * math.pi * fit_t.stderr / fit_t.slope**2,
             -fit_y.slope, fit_y.stderr)
    assert checks.decay_by_hand(other, t_peaks=t, peaks=y)
    ref = decay_reference(t, y)
    assert ref["omega_d"] == pytest.approx(hand[0]) and ref["sigma_err"] == pytest.approx(hand[3])


def test_decay_by_hand_unanswered_and_parts():
    t, y = _peaks()
    todo = checks.decay_by_hand((..., ..., ..., ...), t_peaks=t, peaks=y)
    assert not todo and "[todo]" in repr(todo)
    assert not checks.decay_by_hand(..., t_peaks=t, peaks=y)
    wd, wde, s, se = _by_hand(t, y)
    half_done = (wd, wde, ..., ...)
    assert checks.decay_by_hand(half_done, t_peaks=t, peaks=y, parts=("omega_d",))
    assert not checks.decay_by_hand(half_done, t_peaks=t, peaks=y)
    # partial credit: the right sigma with a doubled omega_d earns the sigma part only
    mixed = (2 * wd, 2 * wde, s, se)
    assert checks.answered(checks.decay_by_hand, mixed, t_peaks=t, peaks=y, parts=("sigma",))
    assert not checks.answered(checks.decay_by_hand, mixed, t_peaks=t, peaks=y,
                               parts=("omega_d",))


@pytest.mark.parametrize(("change", "words"), [
    (lambda r: (2 * r[0], r[1], r[2], r[3]), "half a period apart, not a full one"),
    (lambda r: (r[0] / (2 * math.pi), r[1], r[2], r[3]), "frequency in Hz"),
    (lambda r: (2 * math.pi / r[0], r[1], r[2], r[3]), "is the period T"),
    (lambda r: (r[0], r[1], -r[2], r[3]), "wrong sign"),
    (lambda r: (r[0], r[1], r[2] / math.log(10), r[3]), "log10"),
    (lambda r: (r[0], r[1], r[2] * math.pi / r[0], r[3]), "against the peak number"),
    (lambda r: (r[0], r[1], math.nan, math.nan), "ln|peak|"),
    (lambda r: (r[0], 0.0, r[2], r[3]), "a number > 0"),
    (lambda r: (r[0], r[1], r[2], 3.0 * r[3] * math.sqrt(8)), "times larger"),
])
def test_decay_by_hand_names_the_slip(change, words):
    t, y = _peaks()
    assert words in _wrong(change(_by_hand(t, y)), t, y)


def test_decay_by_hand_names_the_scatter_of_one_point():
    t, y = _peaks(n=40, sigma=0.05)
    wd, wde, s, se = _by_hand(t, y)
    assert "sqrt(N)" in _wrong((wd, wde * math.sqrt(39), s, se), t, y)


def test_decay_by_hand_refuses_peaks_that_do_not_alternate_and_bad_results():
    t, y = _peaks()
    hand = _by_hand(t, y)
    assert "alternate" in _wrong(hand, t, np.abs(y))
    assert "at least 4" in _wrong(hand, t[:3], y[:3])
    assert "four numbers" in _wrong(hand[:2], t, y)
    assert "pair up" in _wrong(hand, t, y[:-1])


def _runs():
    ta, ya = _peaks(omega_d=13.2, sigma=0.6, n=12, seed=2)
    tb, yb = _peaks(omega_d=8.3, sigma=0.24, n=7, seed=3)
    return _by_hand(ta, ya), _by_hand(tb, yb)


SETUP = {"m0": 0.05, "r0": 0.083, "l1": 0.083}


def _m1(a, b, *, damped=False):
    """m1 and its first-order error by uncertainties (what the student writes out by hand)."""
    def omega(r):
        wd, s = ufloat(r[0], r[1]), ufloat(r[2], r[3])
        return wd if damped else umath.sqrt(wd**2 + s**2)
    wa, wb = omega(a), omega(b)
    return SETUP["m0"] * SETUP["r0"] ** 2 / SETUP["l1"] ** 2 * wb**2 / (wa**2 - wb**2)


def test_propagated_m1_accepts_first_order_propagation():
    a, b = _runs()
    m1 = _m1(a, b)
    assert checks.propagated_m1(m1.n, m1.s, run_a=a, run_b=b, **SETUP)
    # a hand-written propagation that leaves out the decay rates' tiny share still passes
    wa, wb = math.hypot(a[0], a[2]), math.hypot(b[0], b[2])
    c = SETUP["m0"] * SETUP["r0"] ** 2 / SETUP["l1"] ** 2
    d = wa**2 - wb**2
    err = math.hypot(2 * c * wa * wb**2 / d**2 * a[1], 2 * c * wb * wa**2 / d**2 * b[1])
    assert checks.propagated_m1(m1.n, err, run_a=a, run_b=b, **SETUP)


def test_propagated_m1_unanswered_until_the_runs_are_measured():
    a, b = _runs()
    assert not checks.propagated_m1(..., ..., run_a=a, run_b=b, **SETUP)
    assert not checks.propagated_m1(0.03, 1e-4, run_a=(..., ..., ..., ...), run_b=b, **SETUP)
    m1 = _m1(a, b)
    assert checks.propagated_m1(m1.n, ..., run_a=a, run_b=b, parts=("value",), **SETUP)


def test_propagated_m1_names_the_slips():
    a, b = _runs()
    m1 = _m1(a, b)
    wa, wb = math.hypot(a[0], a[2]), math.hypot(b[0], b[2])
    c = SETUP["m0"] * SETUP["r0"] ** 2 / SETUP["l1"] ** 2
    d = wa**2 - wb**2
    da = 2 * c * wa * wb**2 / d**2 * _m1_sigma(a)
    db = 2 * c * wb * wa**2 / d**2 * _m1_sigma(b)

    def msg(value, err):
        with pytest.raises(checks.AnswerError) as info:
            checks.propagated_m1(value, err, run_a=a, run_b=b, **SETUP)
        return str(info.value).replace("\n  ", " ")

    assert "damped frequencies" in msg(_m1(a, b, damped=True).n, m1.s)
    assert "swapped" in msg(-m1.n, m1.s)
    assert "grams" in msg(1e3 * m1.n, m1.s)
    assert "in quadrature" in msg(m1.n, da + db)
    assert "leaves out the error of omega_b" in msg(m1.n, da)
    assert "relative error" in msg(m1.n, m1.s / m1.n)
    assert "2 omega d(omega)" in msg(m1.n, m1.s / 2)
    assert "not the first-order propagation" in msg(m1.n, 3 * m1.s)


def _m1_sigma(run):
    return math.hypot(run[0] * run[1], run[2] * run[3]) / math.hypot(run[0], run[2])


PRIOR = PendulumParams(m1=0.0335, m2=0.018, l1=0.083, l2=0.099, b1=3.4e-4, b2=1.1e-5,
                       Km=0.005)


def test_identification_plan_accepts_two_masses_and_reports_the_predicted_errors():
    ok = checks.identification_plan([2.0, 4.0, 8.0], [0.0, 0.05], prior=PRIOR, l1=0.083)
    assert ok and "predicted standard errors" in repr(ok).replace("\n  ", " ")
    assert all(len(line) <= 72 for line in repr(ok).splitlines())
    # fewer runs, larger predicted errors: the report follows the design
    few = checks.identification_plan([4.0, 8.0], [0.0, 0.05], prior=PRIOR, l1=0.083, trials=1)
    assert _percent(repr(few), "m1") > _percent(repr(ok), "m1")


def _percent(text: str, key: str) -> float:
    part = text.replace("\n  ", " ").split(f"{key} ")[1]
    return float(part.split("%")[0])


@pytest.mark.parametrize(("kp1", "m0", "words"), [
    ([2.0, 4.0], [0.0], "same added mass"),
    ([2.0, 4.0], [0.05, 0.05], "same added mass"),
    ([4.0], [0.0, 0.05], "at least two"),
    ([4.0, 14.0], [0.0, 0.05], "saturates"),
    ([0.2, 4.0], [0.0, 0.05], "too few or too damped"),
    ("2, 4", [0.0, 0.05], "list of numbers"),
    ([2.0, -4.0], [0.0, 0.05], "KP1_CHOICE[1]"),
])
def test_identification_plan_names_what_is_wrong(kp1, m0, words):
    with pytest.raises(checks.AnswerError) as info:
        checks.identification_plan(kp1, m0, prior=PRIOR, l1=0.083)
    assert words in str(info.value).replace("\n  ", " ")


def test_identification_plan_unanswered():
    assert not checks.identification_plan(..., [0.0, 0.05], prior=PRIOR, l1=0.083)


def _selection():
    t = np.linspace(0, 8, 1600)
    y = fitting.coulomb_viscous_response(t, 6.0, 0.15, 0.004, 0.3, 0.0)
    y = y + np.random.default_rng(5).normal(0, 5e-4, t.size)
    return fitting.fit_friction_models(t, y)


def test_b2_systematic_is_half_the_spread_of_the_viscous_laws():
    sel = _selection()
    inertia = 2e-4
    est = fitting.b2_systematic(sel, inertia)
    visc, comb = (2 * inertia * sel.fits[k].sigma.n for k in ("viscous", "combined"))
    assert est.syst == pytest.approx(abs(visc - comb) / 2) and est.syst > 0
    assert est.best == sel.best and est.value == pytest.approx(2 * inertia * sel.best_fit.sigma.n)
    assert est.stat == pytest.approx(2 * inertia * sel.best_fit.sigma.s)
    assert est.by_law["coulomb"].n == 0
    assert est.total.s == pytest.approx(math.hypot(est.stat, est.syst))
    text = f"{est}"
    assert " stat +- " in text and text.endswith(" syst)e-05")
    assert float(text[1:].split(" ")[0]) == pytest.approx(est.value * 1e5, abs=1e-3)


def test_b2_systematic_agrees_with_pendulum_damping_and_refuses_bad_input():
    rec = datasets.load("free_swing_sim_trial01.csv")
    swing = fitting.identify_pendulum_damping(rec, m2=0.018, l2=0.099)
    est = fitting.b2_systematic(swing.friction, swing.inertia)
    assert est.syst == pytest.approx(swing.b2_systematic)
    assert est.value == pytest.approx(swing.best_b2.n)
    with pytest.raises(fitting.FitError, match="FrictionSelection"):
        fitting.b2_systematic({"viscous": 1}, 1e-4)
    with pytest.raises(fitting.FitError, match="inertia"):
        fitting.b2_systematic(swing.friction, -1.0)

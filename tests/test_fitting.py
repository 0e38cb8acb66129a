"""Tests of labkit.fitting: damped-oscillation fit, log decrement, friction models, arm and
pendulum identification, bad input.

The hidden-truth tests use synthetic decays generated here from known m1, b1, Km (arm) and
b2, Coulomb torque (pendulum, integrated with SciPy), with noise and encoder quantization.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy.integrate import solve_ivp
from uncertainties import covariance_matrix, ufloat

from labkit import fitting as F
from labkit.data import Recording
from labkit.fitting import FitError

Q2048 = 2 * math.pi / 2048
Q4096 = 2 * math.pi / 4096


def decay(t, omega=7.0, sigma=0.35, amp=0.6, phase=0.4, offset=0.03):
    return amp * np.exp(-sigma * t) * np.cos(omega * t + phase) + offset


def quantize(y, q):
    return np.round(y / q) * q


# ----------------------------------------------------------------------- fit_damped_oscillation


def test_exact_recovery_on_an_offset_time_axis():
    t = np.linspace(2.0, 7.0, 1201)  # t does not start at 0: amplitude/phase refer to t = 0
    fit = F.fit_damped_oscillation(t, decay(t))
    for got, want in [
        (fit.omega_d, 7.0),
        (fit.sigma, 0.35),
        (fit.amplitude, 0.6),
        (fit.phase, 0.4),
        (fit.offset, 0.03),
    ]:
        assert got.n == pytest.approx(want, rel=1e-9, abs=1e-10)
    assert fit.omega_n.n == pytest.approx(math.hypot(7.0, 0.35), rel=1e-12)
    assert fit.zeta.n == pytest.approx(0.35 / math.hypot(7.0, 0.35), rel=1e-10)
    np.testing.assert_allclose(fit.evaluate(t), decay(t), atol=1e-9)
    assert fit.cycles == pytest.approx(7.0 * 5.0 / (2 * math.pi))


def test_derived_quantities_carry_the_correlations():
    rng = np.random.default_rng(1)
    t = np.linspace(0, 6, 1500)
    fit = F.fit_damped_oscillation(t, decay(t) + rng.normal(0, 0.01, t.size))
    cov = np.array(covariance_matrix([fit.omega_d, fit.sigma]))
    w, s = fit.omega_d.n, fit.sigma.n
    grad = np.array([w, s]) / math.hypot(w, s)  # d omega_n / d (omega_d, sigma)
    assert fit.omega_n.s == pytest.approx(math.sqrt(grad @ cov @ grad), rel=1e-9)
    # the reported covariance is the ufloats' covariance, symmetric and positive definite
    C = fit.covariance
    np.testing.assert_allclose(C, C.T)
    assert np.all(np.linalg.eigvalsh(C) > 0)
    np.testing.assert_allclose(np.sqrt(np.diag(C))[:2], [fit.omega_d.s, fit.sigma.s])
    assert fit.rms == pytest.approx(0.01, rel=0.1)


def test_standard_errors_match_the_scatter_and_truth_is_covered():
    rng = np.random.default_rng(7)
    t = np.arange(0, 5, 0.005)
    est = []
    for _ in range(60):
        y = quantize(decay(t) + rng.normal(0, 0.02, t.size), Q2048)
        fit = F.fit_damped_oscillation(t, y)
        est.append([fit.omega_d.n, fit.sigma.n, fit.omega_d.s, fit.sigma.s])
    est = np.array(est)
    for k, truth in ((0, 7.0), (1, 0.35)):
        sd, se = est[:, k].std(ddof=1), est[:, k + 2].mean()
        assert 0.7 < sd / se < 1.4
        assert abs(est[:, k].mean() - truth) < 4 * sd / math.sqrt(len(est))
        assert np.mean(np.abs(est[:, k] - truth) < 2 * est[:, k + 2]) > 0.85


@pytest.mark.parametrize("counts", [2048, 4096])
def test_quantized_angles_without_noise_still_fit(counts):
    t = np.arange(0, 6, 0.002)
    fit = F.fit_damped_oscillation(t, quantize(decay(t, amp=0.3), 2 * math.pi / counts))
    assert fit.omega_d.n == pytest.approx(7.0, abs=4 * fit.omega_d.s + 1e-9)
    assert fit.sigma.n == pytest.approx(0.35, abs=4 * fit.sigma.s + 1e-9)
    assert fit.rms == pytest.approx(2 * math.pi / counts / math.sqrt(12), rel=0.3)


def test_irregular_sampling_is_accepted():
    rng = np.random.default_rng(3)
    t = np.sort(rng.uniform(0, 5, 900))
    fit = F.fit_damped_oscillation(t, decay(t))
    assert fit.omega_d.n == pytest.approx(7.0, rel=1e-8)


# ------------------------------------------------------------------------------ log decrement


def test_log_decrement_exact_on_clean_data():
    t = np.arange(0, 8, 1e-4)
    d = F.log_decrement(t, decay(t, sigma=0.3))
    assert d.sigma == pytest.approx(0.3, rel=2e-3)
    assert d.omega_d == pytest.approx(7.0, rel=1e-3)
    assert d.delta == pytest.approx(0.3 * 2 * math.pi / 7.0, rel=2e-3)
    assert d.cycles >= 6


def test_log_decrement_biased_low_on_noise_while_fit_is_not():
    rng = np.random.default_rng(11)
    t = np.arange(0, 8, 0.005)
    ld, nls = [], []
    for _ in range(25):
        y = decay(t, sigma=0.3) + rng.normal(0, 0.03, t.size)
        ld.append(F.log_decrement(t, y).sigma)
        nls.append(F.fit_damped_oscillation(t, y).sigma.n)
    assert np.mean(ld) < 0.9 * 0.3  # docs/sources.md: biased low in damping
    assert np.mean(nls) == pytest.approx(0.3, rel=0.02)


# ----------------------------------------------------------------------------------- bad input

T = np.linspace(0, 5, 1000)


@pytest.mark.parametrize(
    ("t", "y", "reason"),
    [
        (T, decay(T)[:-1], "mismatched lengths"),
        (T, np.where(T > 2, np.nan, decay(T)), "NaN"),
        (np.r_[T[:500], T[499:999]], decay(T), "strictly increase"),
        (T, np.full(T.size, 0.2), "constant signal"),
        (T, quantize(1e-3 * np.sin(7 * T), Q2048), "constant signal"),
        (T, np.clip(decay(T, sigma=0.05), -0.4, 0.4), "clipped or saturated"),
        (T, 0.5 * np.exp(-3 * T) + 0.4 * np.exp(-8 * T), "not oscillating"),  # overdamped
        (T, decay(T, sigma=-0.4), "diverging"),
        (T, decay(T, omega=1.2, sigma=0.0), "too few cycles"),
        (T[:5], decay(T[:5]), "too few samples"),
    ],
)
def test_bad_input_is_refused_with_the_reason(t, y, reason):
    with pytest.raises(FitError, match=reason):
        F.fit_damped_oscillation(t, y)


def test_fit_error_is_a_value_error_and_growth_can_be_allowed():
    assert issubclass(FitError, ValueError)
    fit = F.fit_damped_oscillation(T, decay(T, sigma=-0.4), allow_growth=True)
    assert fit.sigma.n == pytest.approx(-0.4, rel=1e-8)


def test_quantized_peaks_are_not_taken_for_clipping():
    t = np.arange(0, 10, 0.001)  # 1 kHz, slow: many samples sit on each peak's count
    y = quantize(decay(t, omega=3.0, sigma=0.05, amp=0.05), Q2048)  # about 16 counts
    F.fit_damped_oscillation(t, y)


# ----------------------------------------------------------------------------- friction models


def coulomb_ode(t_eval, omega_n, sigma, fc, x0):
    """Reference: integrate x'' + 2 sigma x' + omega_n^2 x + fc sign(x') = 0 half swing by half
    swing (events at x' = 0), stopping when the spring cannot beat the friction."""
    out = np.full(t_eval.size, np.nan)
    t0, x = 0.0, x0
    while t0 < t_eval[-1]:
        if omega_n**2 * abs(x) <= fc:
            out[t_eval >= t0] = x
            break
        s = -np.sign(x)  # direction of motion

        def rhs(_, z, s=s):
            return [z[1], -2 * sigma * z[1] - omega_n**2 * z[0] - fc * s]

        def turn(_, z, s=s):
            return z[1] if s > 0 else -z[1]

        turn.terminal, turn.direction = True, -1
        mask = t_eval >= t0
        sol = solve_ivp(
            rhs,
            (t0, t0 + 10),
            [x, 0.0],
            events=turn,
            rtol=1e-11,
            atol=1e-13,
            dense_output=True,
            first_step=1e-6,
        )
        t1 = sol.t_events[0][0] if sol.t_events[0].size else t0 + 10
        seg = mask & (t_eval < t1)
        out[seg] = sol.sol(t_eval[seg])[0]
        t0, x = t1, float(sol.sol(t1)[0])
    return out


def test_coulomb_viscous_response_is_the_exact_solution():
    t = np.linspace(0, 10, 4001)
    wn, sigma, fc = 6.0, 0.2, 0.4
    wd = math.sqrt(wn**2 - sigma**2)
    ref = coulomb_ode(t, wn, sigma, fc, 0.5)
    got = F.coulomb_viscous_response(t, wd, sigma, fc / wn**2, 0.5, 0.0)
    np.testing.assert_allclose(got, ref, atol=1e-7)
    assert np.all(got[-100:] == got[-1])  # it stopped inside the dead band


@pytest.mark.parametrize(
    ("sigma", "band", "winner"),
    [(0.3, 0.0, "viscous"), (0.0, 0.01, "coulomb"), (0.2, 0.006, "combined")],
)
def test_friction_model_selection_finds_the_true_model(sigma, band, winner):
    rng = np.random.default_rng(0)
    t = np.arange(0, 6, 0.005)
    y = F.coulomb_viscous_response(t, 6.0, sigma, band, 0.5, 0.1, 0.02)
    y = quantize(y + rng.normal(0, 0.003, t.size), Q4096)
    sel = F.fit_friction_models(t, y)
    assert sel.best == winner
    assert sel.delta_aic[winner] < 10
    fit = sel.best_fit
    assert fit.sigma.n == pytest.approx(sigma, abs=4 * fit.sigma.s + 1e-12)
    assert fit.coulomb_band.n == pytest.approx(band, abs=4 * fit.coulomb_band.s + 1e-12)
    assert fit.omega.n == pytest.approx(6.0, abs=4 * fit.omega.s)
    if winner != "viscous":
        assert sel.p_values["viscous"] < 1e-3  # Coulomb friction is significant
        assert sel.delta_aic["viscous"] > 10
    np.testing.assert_allclose(fit.evaluate(t), y, atol=0.02)


# --------------------------------------------------------------------------- arm identification

L1 = 0.085
TRUTH = {"m1": 0.032, "b1": 6e-4, "Km": 0.042}


def arm_pair(Kp, m0, r0=L1):
    J = TRUTH["m1"] * L1**2 + m0 * r0**2
    wn = math.sqrt(TRUTH["Km"] * Kp / J)
    return wn, TRUTH["b1"] / (2 * J)


def test_identify_from_exact_values_recovers_the_truth_and_the_lines():
    runs = [(1.5, 0.0, L1), (3.0, 0.0, L1), (1.5, 0.04, L1), (3.0, 0.02, 0.06)]
    w, s = zip(*(arm_pair(*r) for r in runs), strict=True)
    Kp, m0, r0 = zip(*runs, strict=True)
    res = F.identify_arm_from_values(w, s, Kp, m0, r0, L1)
    for k, v in TRUTH.items():
        assert getattr(res, k).n == pytest.approx(v, rel=1e-8)
    assert res.frequency_line.x_intercept.n == pytest.approx(-TRUTH["m1"], rel=1e-8)
    assert res.damping_line.x_intercept.n == pytest.approx(-TRUTH["m1"], rel=1e-8)
    assert res.frequency_line.slope.n == pytest.approx(L1**2 / TRUTH["Km"], rel=1e-8)
    np.testing.assert_allclose(res.points["omega_n_fit"], w, rtol=1e-9)
    np.testing.assert_allclose(res.points["m0_eq"], np.array(m0) * np.array(r0) ** 2 / L1**2)


def test_frequencies_are_weighted_far_above_dampings():
    runs = [(2.0, 0.0), (2.0, 0.05)]
    w, s = zip(*(arm_pair(*r) for r in runs), strict=True)
    s_bad = [s[0] * 1.3, s[1]]  # a damping off by 30 % (e.g. Coulomb friction)
    res = F.identify_arm_from_values(w, s_bad, [2.0, 2.0], [0.0, 0.05], [L1, L1], L1)
    assert res.m1.n == pytest.approx(TRUTH["m1"], rel=0.01)  # set by the frequencies
    assert res.Km.n == pytest.approx(TRUTH["Km"], rel=0.01)


@pytest.mark.parametrize(
    "runs",
    [
        [(1.0, 0.0), (2.0, 0.0), (4.0, 0.0)],  # Kp1 varied, no added mass
        [(1.0, 0.05), (3.0, 0.05)],  # the same added mass every time
    ],
)
def test_a_set_with_one_inertia_is_refused_with_the_reason(runs):
    w, s = zip(*(arm_pair(*r) for r in runs), strict=True)
    Kp, m0 = zip(*runs, strict=True)
    with pytest.raises(FitError, match=r"same added inertia.*only Km/m1 and b1/m1"):
        F.identify_arm_from_values(w, s, Kp, m0, [L1] * len(runs), L1)


def test_one_added_mass_at_a_single_gain_is_enough():
    runs = [(2.0, 0.0), (2.0, 0.03)]
    w, s = zip(*(arm_pair(*r) for r in runs), strict=True)
    res = F.identify_arm_from_values(w, s, [2.0, 2.0], [0.0, 0.03], [L1, L1], L1)
    assert res.m1.n == pytest.approx(TRUTH["m1"], rel=1e-8)


def test_value_level_input_errors():
    with pytest.raises(FitError, match="mismatched lengths"):
        F.identify_arm_from_values([10.0, 12.0], [0.5], [1, 1], [0, 0.1], [L1, L1], L1)
    with pytest.raises(FitError, match=r"Kp1\[1\]"):
        F.identify_arm_from_values([10.0, 12.0], [0.5, 0.4], [1, -1], [0, 0.1], [L1, L1], L1)
    with pytest.raises(FitError, match="needs an uncertainty"):
        F.identify_arm_from_values(
            [10.0, 12.0],
            [0.5, 0.4],
            [1, 1],
            [0, 0.1],
            [L1, L1],
            L1,
            frequency_rel_error=0,
            damping_rel_error=0,
        )


def arm_recording(Kp, m0, seed, rate=500.0, duration=6.0, hold=0.3):
    """Held at 45 deg for ``hold`` s, then released: noise and 2048-count quantization."""
    wn, sigma = arm_pair(Kp, m0)
    wd = math.sqrt(wn**2 - sigma**2)
    t = np.arange(0, duration, 1 / rate)
    tt = np.maximum(t - hold, 0.0)
    th = math.radians(45) * np.exp(-sigma * tt) * (np.cos(wd * tt) + sigma / wd * np.sin(wd * tt))
    rng = np.random.default_rng(seed)
    th = quantize(th + rng.normal(0, 2e-3, t.size), Q2048)
    frame = pd.DataFrame({"t": t, "theta1": th, "theta1_dot": np.gradient(th, t), "u": -Kp * th})
    meta = {
        "experiment": "arm_oscillation",
        "rate": rate,
        "pendulum": False,
        "source": "synthetic test decay",
        "Kp1": Kp,
        "m0": m0,
        "r0": L1,
        "trial": seed,
    }
    return Recording(frame, meta)


def test_identify_arm_from_recordings_within_three_sigma():
    recs = [
        arm_recording(Kp, m0, seed=i)
        for i, (Kp, m0) in enumerate([(1.5, 0.0), (3.0, 0.0), (1.5, 0.05), (3.0, 0.05)])
    ]
    res = F.identify_arm(recs, L1)
    for k, v in TRUTH.items():
        got = getattr(res, k)
        assert abs(got.n - v) < 3 * got.s, (k, got, v)
        # and informative: the frequencies pin m1 and Km; b1 carries the 20 % damping floor
        assert got.s < (0.15 if k == "b1" else 0.03) * v
    assert len(res.fits) == 4
    assert list(res.points["trial"]) == [0, 1, 2, 3]
    assert res.covariance.shape == (3, 3)
    # correlated: m1 and Km both come from the frequencies
    corr = res.covariance[0, 2] / math.sqrt(res.covariance[0, 0] * res.covariance[2, 2])
    assert abs(corr) > 0.5


def test_identify_arm_rejects_the_wrong_kind_of_recording():
    rec = arm_recording(2.0, 0.0, seed=0)
    bad = Recording(rec.frame, {**rec.meta, "experiment": "closed_loop"})
    with pytest.raises(FitError, match=r"recordings\[1\].*arm_oscillation"):
        F.identify_arm([rec, bad], L1)
    no_kp = Recording(rec.frame, {k: v for k, v in rec.meta.items() if k != "Kp1"})
    with pytest.raises(FitError, match="no Kp1"):
        F.identify_arm([rec, no_kp], L1)


def test_identify_arm_accepts_ufloat_values():
    w, s = arm_pair(2.0, 0.0)
    w2, s2 = arm_pair(2.0, 0.04)
    res = F.identify_arm_from_values(
        [ufloat(w, 0.01), ufloat(w2, 0.01)],
        [ufloat(s, 0.01), ufloat(s2, 0.01)],
        [2.0, 2.0],
        [0.0, 0.04],
        [L1, L1],
        L1,
    )
    assert res.m1.n == pytest.approx(TRUTH["m1"], rel=1e-6)
    assert res.points["omega_n_err"][0] == pytest.approx(math.hypot(0.01, 2e-3 * w))


# ------------------------------------------------------------------------------ pendulum swing

M2, L2, G = 0.018, 0.086, 9.81
J2 = M2 * L2**2


def swing(b2, tc, seed=0, duration=12.0, a0=2.0, rate=500.0, noise=2e-4):
    """Nonlinear pendulum with viscous and (smoothed) Coulomb friction, read by a 4096-count
    encoder with its own zero (0.3 rad) and the opposite sense."""

    def rhs(_, x):
        return [x[1], -(b2 * x[1] + tc * np.tanh(x[1] / 1e-3) + M2 * G * L2 * np.sin(x[0])) / J2]

    t = np.arange(0, duration, 1 / rate)
    sol = solve_ivp(rhs, (0, duration), [a0, 0.0], t_eval=t, rtol=1e-10, atol=1e-12, method="LSODA")
    rng = np.random.default_rng(seed)
    return t, quantize(0.3 - sol.y[0] + rng.normal(0, noise, t.size), Q4096)


@pytest.fixture(scope="module")
def viscous_swing():
    return swing(2e-6, 0.0)


@pytest.fixture(scope="module")
def mixed_swing():
    return swing(1e-6, 1e-5, seed=1)


def test_large_swing_viscous_b2_and_frequency(viscous_swing):
    t, y = viscous_swing
    res = F.pendulum_damping(t, y, M2, L2)
    assert res.method == "nonlinear"
    assert res.amplitude_range[0] > 1.5  # really large: about 110 deg
    assert abs(res.b2.n - 2e-6) < 3 * res.b2.s
    assert res.omega0.n == pytest.approx(math.sqrt(G / L2), rel=1e-3)
    assert res.l2_from_frequency.n == pytest.approx(L2, rel=2e-3)
    assert res.offset.n == pytest.approx(0.3, abs=1e-3)  # the encoder's own zero
    assert res.friction.best in ("viscous", "combined")
    assert res.friction.delta_aic["coulomb"] > 10
    assert res.dropped == 0
    # a fixed-frequency damped cosine cannot describe it: the period grows with amplitude
    lin = F.fit_damped_oscillation(t, y)
    assert lin.omega_n.n < 0.95 * math.sqrt(G / L2)


def test_large_swing_with_coulomb_friction_is_recognised(mixed_swing):
    t, y = mixed_swing
    res = F.pendulum_damping(t, y, M2, L2)
    assert res.friction.best == "combined"
    assert res.friction.p_values["viscous"] < 1e-3
    assert abs(res.best_b2.n - 1e-6) < 4 * res.best_b2.s
    assert abs(res.best_coulomb_torque.n - 1e-5) < 4 * res.best_coulomb_torque.s
    # the viscous-only b2 absorbs the dry friction: an equivalent damping, biased high
    assert res.b2.n > 1.3e-6


def test_hand_release_transient_is_dropped(viscous_swing):
    t, y = viscous_swing
    # a first half swing held back by a hand: stretch its time axis
    first = t < 0.5
    t2 = np.where(first, t * 1.4, t + 0.2)
    t2, y2 = t2[np.r_[True, np.diff(t2) > 0]], y[np.r_[True, np.diff(t2) > 0]]
    res = F.pendulum_damping(t2, y2, M2, L2)
    assert res.dropped >= 1
    assert abs(res.b2.n - 2e-6) < 3 * res.b2.s
    kept = F.pendulum_damping(t2, y2, M2, L2, drop_release=False)
    assert kept.dropped == 0 and kept.turning_points.shape[0] > res.turning_points.shape[0]


def test_small_amplitude_tail_method():
    t, y = swing(2e-5, 0.0, duration=30.0, a0=0.6, rate=200.0)
    res = F.pendulum_damping(t, y, M2, L2, method="small_amplitude", max_amplitude=0.2)
    assert res.method == "small_amplitude"
    assert res.amplitude_range[0] <= 0.2
    assert abs(res.b2.n - 2e-5) < 3 * res.b2.s
    assert res.omega0.n == pytest.approx(math.sqrt(G / L2), rel=2e-3)
    with pytest.raises(FitError, match="too few cycles below max_amplitude"):
        F.pendulum_damping(t, y, M2, L2, method="small_amplitude", max_amplitude=0.01)


def test_identify_pendulum_damping_from_a_recording(viscous_swing):
    t, y = viscous_swing
    frame = pd.DataFrame(
        {
            "t": t,
            "theta1": 0.0 * t,
            "theta2": y,
            "theta1_dot": 0.0 * t,
            "theta2_dot": np.gradient(y, t),
            "u": 0.0 * t,
        }
    )
    meta = {"experiment": "free_swing", "rate": 500.0, "pendulum": True, "source": "synthetic"}
    res = F.identify_pendulum_damping(Recording(frame, meta), M2, L2)
    assert abs(res.b2.n - 2e-6) < 3 * res.b2.s
    arm = Recording(frame.drop(columns=["theta2", "theta2_dot"]), {**meta, "pendulum": False})
    with pytest.raises(FitError, match="no pendulum angle"):
        F.identify_pendulum_damping(arm, M2, L2)
    with pytest.raises(FitError, match="free_swing"):
        F.identify_pendulum_damping(Recording(frame, {**meta, "experiment": "closed_loop"}), M2, L2)


def test_pendulum_bad_input():
    t = np.linspace(0, 2, 500)
    with pytest.raises(FitError, match="too few cycles"):
        F.pendulum_damping(t, 0.5 * np.cos(2.0 * t), M2, L2)
    with pytest.raises(FitError, match="m2 must be"):
        F.pendulum_damping(t, np.cos(20 * t), -1.0, L2)
    with pytest.raises(FitError, match="method must be"):
        F.pendulum_damping(t, np.cos(20 * t), M2, L2, method="fast")
    with pytest.raises(FitError, match="over or near the top"):
        F.pendulum_damping(t, 3.05 * np.cos(20 * t), M2, L2)


# ------------------------------------------------------------------ review fixes (area B)


def arm_pair_pd(Kp, Kd, m0, r0=L1):
    """(omega_n, sigma) under u = -(Kp th1 + Kd th1_dot): sigma = (b1 + Km Kd) / (2 J)."""
    J = TRUTH["m1"] * L1**2 + m0 * r0**2
    return math.sqrt(TRUTH["Km"] * Kp / J), (TRUTH["b1"] + TRUTH["Km"] * Kd) / (2 * J)


def test_a_derivative_gain_is_modelled_so_b1_is_not_biased():
    runs = [(2.0, 0.01, 0.0), (4.0, 0.0, 0.0), (2.0, 0.01, 0.05), (4.0, 0.005, 0.05)]
    w, s = zip(*(arm_pair_pd(*r) for r in runs), strict=True)
    Kp, Kd, m0 = zip(*runs, strict=True)
    res = F.identify_arm_from_values(w, s, Kp, m0, [L1] * 4, L1, Kd1=Kd)
    for k, v in TRUTH.items():
        assert getattr(res, k).n == pytest.approx(v, rel=1e-8), k
    # ignoring Kd1 puts (part of) Km Kd1 into b1: 30 % too high here
    naive = F.identify_arm_from_values(w, s, Kp, m0, [L1] * 4, L1)
    assert naive.b1.n > 1.2 * TRUTH["b1"]
    # and identify_arm reads Kd1 from the metadata
    recs = []
    for i, (kp, kd, m) in enumerate(runs):
        rec = arm_recording(kp, m, seed=10 + i)
        wn, sigma = arm_pair_pd(kp, kd, m)
        wd = math.sqrt(wn**2 - sigma**2)
        t = rec.t
        tt = np.maximum(t - 0.3, 0.0)
        th = math.radians(45) * np.exp(-sigma * tt) * (np.cos(wd * tt)
                                                       + sigma / wd * np.sin(wd * tt))
        th = quantize(th + np.random.default_rng(i).normal(0, 2e-3, t.size), Q2048)
        frame = rec.frame.assign(theta1=th)
        recs.append(Recording(frame, {**rec.meta, "Kd1": kd, "controller": True}))
    got = F.identify_arm(recs, L1)
    assert abs(got.b1.n - TRUTH["b1"]) < 3 * got.b1.s
    with pytest.raises(FitError, match=r"Kd1\[1\] = -0.01: must be >= 0"):
        F.identify_arm_from_values(w, s, Kp, m0, [L1] * 4, L1, Kd1=[0, -0.01, 0, 0])


def test_identify_arm_refuses_runs_its_model_does_not_describe():
    rec = arm_recording(2.0, 0.0, seed=0)
    other = arm_recording(2.0, 0.05, seed=1)
    frame = rec.frame.assign(theta2=0.0, theta2_dot=0.0)
    attached = Recording(frame, {**rec.meta, "pendulum": True})
    for bad, reason in [
        (attached, "pendulum attached"),
        (Recording(rec.frame, {**rec.meta, "controller": False}), "controller off"),
        (Recording(rec.frame, {**rec.meta, "Kp2": 1.5}), r"pendulum gains \{'Kp2': 1.5\}"),
        (Recording(rec.frame, {**rec.meta, "Kd2": 0.1}), "Kp2 = Kd2 = 0"),
    ]:
        with pytest.raises(FitError, match=rf"recordings\[1\].*{reason}"):
            F.identify_arm([other, bad], L1)
    # explicit zeros and controller on are fine
    ok = Recording(rec.frame, {**rec.meta, "Kp2": 0.0, "Kd2": 0.0, "Kd1": 0.0,
                               "controller": True})
    assert F.identify_arm([other, ok], L1).m1.n > 0


def test_missing_r0_means_the_arm_tip_in_both_functions():
    runs = [(2.0, 0.0), (2.0, 0.05)]
    w, s = zip(*(arm_pair(*r) for r in runs), strict=True)
    a = F.identify_arm_from_values(w, s, [2.0, 2.0], [0.0, 0.05], [None, None], L1)
    b = F.identify_arm_from_values(w, s, [2.0, 2.0], [0.0, 0.05], [L1, L1], L1)
    assert (a.m1.n, a.b1.n, a.Km.n) == (b.m1.n, b.b1.n, b.Km.n)
    with pytest.raises(FitError, match=r"r0\[1\] = -0.1: must be >= 0 m \(or None"):
        F.identify_arm_from_values(w, s, [2.0, 2.0], [0.0, 0.05], [L1, -0.1], L1)
    with pytest.raises(FitError, match="l1 .* got 'long'"):
        F.identify_arm_from_values(w, s, [2.0, 2.0], [0.0, 0.05], [L1, L1], "long")


@pytest.mark.parametrize(("noise_std", "reason"), [
    (-0.01, "> 0 in the unit of y"), (0.0, "0 would claim exact samples"),
    (math.nan, "finite number"), ("0.01", "got '0.01' of type str"), (True, "of type bool"),
])
def test_a_bad_noise_std_is_refused_before_fitting(noise_std, reason):
    t = np.linspace(0, 5, 1001)
    with pytest.raises(FitError, match=reason):
        F.fit_damped_oscillation(t, decay(t), noise_std=noise_std)
    # checked up front: even on data that could not be fitted at all
    with pytest.raises(FitError, match="noise_std"):
        F.fit_damped_oscillation(t[:3], t[:3], noise_std=noise_std)


def test_a_known_noise_std_sets_the_errors():
    t = np.linspace(0, 5, 1001)
    y = decay(t) + np.random.default_rng(0).normal(0, 0.01, t.size)
    a = F.fit_damped_oscillation(t, y, noise_std=0.01)
    b = F.fit_damped_oscillation(t, y, noise_std=np.float64(0.02))
    assert b.sigma.s == pytest.approx(2 * a.sigma.s, rel=1e-9)
    assert a.noise == 0.01


@pytest.mark.parametrize("bad", [-1.0, math.nan, "2", None])
def test_min_cycles_must_be_a_number_at_least_zero(bad):
    t = np.linspace(0, 5, 1001)
    with pytest.raises(FitError, match="min_cycles"):
        F.fit_damped_oscillation(t, decay(t), min_cycles=bad)
    with pytest.raises(FitError, match=r"min_cycles .* got -2.0$"):
        F.fit_damped_oscillation(t, decay(t), min_cycles=np.float64(-2.0))


def test_undetermined_parameters_get_infinite_variance_not_zero():
    rng = np.random.default_rng(1)
    jac = rng.normal(size=(50, 3))
    full = F._covariance(jac, 0.5)
    np.testing.assert_allclose(full, 0.5 * np.linalg.inv(jac.T @ jac), rtol=1e-10)
    # the third parameter has no effect on the model: the data cannot determine it
    dead = np.column_stack([jac[:, :2], np.zeros(50)])
    cov = F._covariance(dead, 0.5)
    assert cov[2, 2] == math.inf and np.isnan(cov[2, :2]).all() and np.isnan(cov[:2, 2]).all()
    np.testing.assert_allclose(cov[:2, :2], 0.5 * np.linalg.inv(jac[:, :2].T @ jac[:, :2]),
                               rtol=1e-10)
    # two columns that move together: neither is determined on its own
    twin = np.column_stack([jac[:, 0], jac[:, 0], jac[:, 2]])
    cov = F._covariance(twin, 1.0)
    assert (np.diag(cov)[:2] == math.inf).all() and np.isfinite(cov[2, 2])
    u = F._correlated(np.array([1.0, 2.0, 3.0]), cov)
    assert u[0].s == math.inf and u[1].s == math.inf and math.isfinite(u[2].s)


def test_messages_show_plain_numbers():
    t = np.array([0.0, 1.0, 5.0, 5.0] + list(np.arange(6.0, 12.0)))
    with pytest.raises(FitError, match=r"t\[2\] = 5.0 s, t\[3\] = 5.0 s") as info:
        F.fit_damped_oscillation(t, np.sin(t))
    assert "np.float64" not in str(info.value)
    with pytest.raises(FitError, match="equals 0.5; nothing") as info:
        F.fit_damped_oscillation(np.arange(20.0), np.full(20, 0.5))

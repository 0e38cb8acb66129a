"""Tests of model verification (handout section 2.2): predicting a recording, fit metrics."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy.signal import lfilter

from labkit import datasets, fitting, model
from labkit.data import Recording
from labkit.fitting import FitError, compare_modes, fit_percent, peak_error, prediction_metrics
from labkit.params import example_params
from labkit.rig import hidden_truth, open_rig
from labkit.simulate import (
    LinearFeedback,
    configured_linear_model,
    configured_plant,
    fit_initial_state,
    initial_state,
    point_mass_plant,
    predict_recording,
    recording_setup,
    simulate,
    simulate_plant,
)

P = example_params()
STATE = ["theta1", "theta2", "theta1_dot", "theta2_dot"]


def make_recording(df, *, pendulum=True, **meta):
    """A Recording of a simulated frame (the model standing in for the rig)."""
    frame = df if pendulum else df[["t", "theta1", "theta1_dot", "u"]]
    base = {"experiment": "free_response", "rate": 500.0, "pendulum": pendulum,
            "source": "test: point-mass model", "controller": False}
    return Recording(frame, base | meta)


def jacobian(plant, x, u=0.0, h=1e-6):
    """Central-difference Jacobians of a plant's right-hand side at (x, u)."""
    A = np.empty((4, 4))
    for j in range(4):
        e = np.zeros(4)
        e[j] = h
        A[:, j] = (plant.derivative(x + e, u) - plant.derivative(x - e, u)) / (2 * h)
    B = (plant.derivative(x, u + h) - plant.derivative(x, u - h)) / (2 * h)
    return A, B[:, None]


# ------------------------------------------------------------------ configured models


def test_configured_plant_defaults_are_the_point_mass_model():
    rng = np.random.default_rng(3)
    a, b = configured_plant(P), point_mass_plant(P)
    for _ in range(50):
        x, u = rng.uniform(-3, 3, 4), rng.uniform(-10, 10)
        np.testing.assert_allclose(a.derivative(x, u), b.derivative(x, u), rtol=1e-13,
                                   atol=1e-13)


def test_configured_plant_set_ups_follow_their_equations():
    x, u = np.array([0.3, 0.7, -1.2, 2.0]), 1.5
    arm = configured_plant(P, pendulum=False, m0=0.05, r0=0.06).derivative(x, u)
    J = P.m1 * P.l1**2 + 0.05 * 0.06**2  # handout eq. (22)
    np.testing.assert_allclose(arm, [-1.2, 0.0, (P.Km * u + 1.2 * P.b1) / J, 0.0], rtol=1e-13)
    held = configured_plant(P, arm_held=True).derivative(x, u)
    jp = P.m2 * P.l2**2
    want = (-P.b2 * 2.0 - P.m2 * P.g * P.l2 * math.sin(0.7)) / jp
    np.testing.assert_allclose(held, [0.0, 2.0, 0.0, want], rtol=1e-13)
    # the added mass at the tip is the same as a heavier arm
    tip = configured_plant(P, m0=0.01).derivative(x, u)
    heavy = point_mass_plant(P.with_(m1=P.m1 + 0.01)).derivative(x, u)
    np.testing.assert_allclose(tip, heavy, rtol=1e-12)


def test_coulomb_friction_opposes_motion_with_its_torque():
    x = np.array([0.0, 0.0, 1.0, 0.0])  # arm turning, pendulum hanging still
    free = configured_plant(P, pendulum=False).derivative(x, 0.0)
    dry = configured_plant(P, pendulum=False, coulomb=(2e-4, 0.0)).derivative(x, 0.0)
    np.testing.assert_allclose((free - dry)[2] * P.m1 * P.l1**2, 2e-4, rtol=1e-9)


@pytest.mark.parametrize("setup", [{}, {"m0": 0.02, "r0": 0.05}, {"pendulum": False},
                                   {"pendulum": False, "m0": 0.05}, {"arm_held": True}])
def test_linear_model_is_the_jacobian_of_the_nonlinear_one_hanging(setup):
    A, B = configured_linear_model(P, **setup)
    An, Bn = jacobian(configured_plant(P, **setup), np.zeros(4))
    np.testing.assert_allclose(A, An, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(B, Bn, rtol=1e-6, atol=1e-9)


def test_linear_model_with_pendulum_is_the_prelab_down_linearization():
    A, B = configured_linear_model(P)
    A0, B0 = model.linearize(P, "down", input="voltage")
    np.testing.assert_array_equal(A, A0)
    np.testing.assert_array_equal(B, B0)


# ------------------------------------------------------------------------- prediction


def test_nonlinear_prediction_reproduces_a_model_made_recording():
    df = simulate(P, [0.2, 1.2, -0.5, 1.0], 2.0)
    rec = make_recording(df)
    pred = predict_recording(P, rec, x0=[0.2, 1.2, -0.5, 1.0])
    assert list(pred.columns) == list(rec.frame.columns)
    np.testing.assert_array_equal(pred["t"].to_numpy(), rec.t)
    np.testing.assert_allclose(pred[STATE].to_numpy(), df[STATE].to_numpy(), atol=1e-12)


def test_pd_law_from_metadata_closes_the_loop_like_the_simulator():
    gains = {"Kp1": 3.0, "Kp2": 0.5, "Kd1": 0.05, "Kd2": 0.01}
    x0 = [0.6, 0.3, 0.0, 0.0]
    df = simulate(P, x0, 3.0, LinearFeedback.from_pd_gains(**gains, reference="down"))
    rec = make_recording(df, controller=True, theta2_reference="down", **gains)
    assert recording_setup(rec).input == "pd"
    pred = predict_recording(P, rec, x0=x0)
    np.testing.assert_allclose(pred[STATE + ["u"]].to_numpy(), df[STATE + ["u"]].to_numpy(),
                               atol=1e-10)
    # without the controller (input replaced by zero) the arm would not come back
    free = predict_recording(P, rec, x0=x0, input="zero")
    assert abs(free["theta1"].iloc[-1]) > 10 * abs(df["theta1"].iloc[-1])


def test_recorded_voltage_is_replayed_when_the_controller_is_off():
    def u(t, x):
        return 2.0 * math.sin(5.0 * t)

    df = simulate(P, [0.0, 0.1, 0.0, 0.0], 2.0, u)
    rec = make_recording(df, experiment="open_loop")
    assert recording_setup(rec).input == "recorded"
    pred = predict_recording(P, rec, x0=[0.0, 0.1, 0.0, 0.0])
    np.testing.assert_allclose(pred[STATE].to_numpy(), df[STATE].to_numpy(), atol=1e-12)


def test_linear_prediction_agrees_at_small_angles_and_fails_at_large_ones():
    fits = {}
    for a in (0.05, 2.0):
        rec = make_recording(simulate(P, [0.0, a, 0.0, 0.0], 4.0))
        lin = predict_recording(P, rec, "linear", x0=[0.0, a, 0.0, 0.0])
        fits[a] = fit_percent(rec.frame["theta2"], lin["theta2"])
    assert fits[0.05] > 99.0
    assert fits[2.0] < 30.0


def test_linear_prediction_is_the_exact_sampled_solution():
    # the exact zero-order-hold solution of x' = A x + B u equals a fine RK4 run of A x + B u
    A, B = configured_linear_model(P)
    gains = {"Kp1": 2.0}
    x0 = np.array([0.5, 0.2, 0.0, 0.0])
    fb = LinearFeedback.from_pd_gains(**gains, reference="down")
    ref = simulate_plant(lambda x, u: A @ x + B[:, 0] * u, x0, 1.0, fb, substeps=20)
    rec = make_recording(ref, controller=True, **gains)
    lin = predict_recording(P, rec, "linear", x0=x0)
    np.testing.assert_allclose(lin[STATE].to_numpy(), ref[STATE].to_numpy(), atol=1e-9)


def test_arm_oscillation_with_added_mass_is_predicted_without_a_pendulum():
    plant = configured_plant(P, pendulum=False, m0=0.05, r0=0.07)
    df = simulate_plant(plant, [0.7, 0.0, 0.0, 0.0], 2.0, LinearFeedback.from_pd_gains(Kp1=4.0,
                        reference="down"))
    rec = make_recording(df, pendulum=False, experiment="arm_oscillation", controller=True,
                         Kp1=4.0, m0=0.05, r0=0.07)
    for kind in ("nonlinear", "linear"):
        pred = predict_recording(P, rec, kind, x0=[0.7, 0.0, 0.0, 0.0])
        assert list(pred.columns) == ["t", "theta1", "theta1_dot", "u"]
        assert fit_percent(rec.frame["theta1"], pred["theta1"]) > 99.9
    # ignoring the added mass (r0 -> 0) predicts a faster arm: the mass is read from meta
    light = make_recording(df, pendulum=False, experiment="arm_oscillation", controller=True,
                           Kp1=4.0, m0=0.0)
    assert fit_percent(rec.frame["theta1"], predict_recording(P, light)["theta1"]) < 50.0


def test_free_swing_is_predicted_with_the_arm_held_and_its_own_zero():
    plant = configured_plant(P, arm_held=True)
    df = simulate_plant(plant, [0.0, 1.0, 0.0, 0.0], 3.0)
    shifted = df.assign(theta2=df["theta2"] + 0.25)  # an encoder whose zero is not hanging
    rec = make_recording(shifted, experiment="free_swing")
    assert recording_setup(rec).arm_held
    pred = predict_recording(P, rec, x0=[0.0, 1.25, 0.0, 0.0], theta2_zero=0.25)
    np.testing.assert_allclose(pred["theta2"], shifted["theta2"], atol=1e-12)
    assert np.all(pred["theta1"] == 0.0)


def test_delay_and_velocity_filter_model_the_rig_computer():
    x0 = [0.5, 0.0, 0.0, 0.0]
    df = simulate(P, x0, 1.0, LinearFeedback.from_pd_gains(Kp1=2.0, reference="down"))
    rec = make_recording(df, controller=True, Kp1=2.0)
    pred = predict_recording(P, rec, x0=x0, delay=1, velocity_filter=50.0)
    th1 = pred["theta1"].to_numpy()
    u = pred["u"].to_numpy()
    assert u[0] == pytest.approx(-2.0 * 0.5)  # held at x0 before the release
    np.testing.assert_allclose(u[1:], -2.0 * th1[:-1], rtol=1e-12)  # one sample late
    # the rates returned are the rig's Tustin filter of the predicted angles
    wc, T = 50.0, 1 / 500.0
    a, b = (2 - wc * T) / (2 + wc * T), 2 * wc / (2 + wc * T)
    want = lfilter([b, -b], [1, -a], th1 - th1[0])
    np.testing.assert_allclose(pred["theta1_dot"], want, atol=1e-9)


def test_prediction_is_aligned_with_shifted_time_stamps():
    df = simulate(P, [0.0, 0.4, 0.0, 0.0], 1.0)
    rec = make_recording(df.assign(t=df["t"] + 12.5))
    pred = predict_recording(P, rec, x0=[0.0, 0.4, 0.0, 0.0])
    np.testing.assert_array_equal(pred["t"], rec.t)
    np.testing.assert_allclose(pred["theta2"], df["theta2"], atol=1e-12)


def test_local_fit_initial_state_beats_the_first_sample_on_quantized_data():
    x0 = np.array([0.1, 0.8, 3.0, -1.5])  # the arm pushed at t = 0
    df = simulate(P, x0, 1.0)
    q = 2 * np.pi / 2048
    quant = df.assign(theta1=np.round(df["theta1"] / q) * q, theta2=np.round(df["theta2"] / q) * q,
                      theta1_dot=0.0, theta2_dot=0.0)  # filtered rates start from rest
    rec = make_recording(quant)
    fit = initial_state(rec)
    first = initial_state(rec, "first_sample")
    np.testing.assert_allclose(fit[:2], x0[:2], atol=q)
    np.testing.assert_allclose(fit[2:], x0[2:], atol=0.25)  # 50 ms quadratic: 6 % at most
    np.testing.assert_array_equal(first, quant.iloc[0][STATE].to_numpy())
    assert np.abs(first[2:] - x0[2:]).min() > 1.0


def test_shooting_initial_state_recovers_a_slow_start_that_a_local_fit_misses():
    # the shipped small swing: the arm moves a few encoder counts in the first 50 ms, which
    # biases the local parabola's slope; the model's own motion fitted to 0.1 s does not
    rec = datasets.load("free_response_small-swing_trial01.csv")
    start = np.array([0.0, 0.2, 0.0, 0.0])  # its documented start
    truth, eq = hidden_truth(datasets.CLASS_RIG)
    refined = eq.with_(m1=eq.m1 + truth.m_p - eq.m2)
    friction = (truth.fc1, truth.fc2)
    local = initial_state(rec)
    shot = fit_initial_state(refined, rec, coulomb=friction)
    assert abs(local[2] - start[2]) > 0.1
    np.testing.assert_allclose(shot, start, atol=0.02)
    good = predict_recording(refined, rec, initial="shooting", coulomb=friction)
    bad = predict_recording(refined, rec, coulomb=friction)
    assert fitting.fit_percent(rec.frame["theta1"], good["theta1"]) > 90.0
    assert fitting.fit_percent(rec.frame["theta1"], bad["theta1"]) < 0.0
    with pytest.raises(ValueError, match="x0"):
        fit_initial_state(P, rec, x0=start)


def test_class_rig_is_tracked_by_the_refined_nonlinear_model_but_not_the_linear_one():
    # the simulated rig (quantized encoders, filtered rates, loop delay, Coulomb friction,
    # a rod pendulum) against the point-mass model with its equivalent parameters, the rod's
    # mass at the arm tip and the rig's Coulomb friction (hidden truth: a test may use it)
    truth, eq = hidden_truth("class-rig")
    refined = eq.with_(m1=eq.m1 + truth.m_p - eq.m2)
    with open_rig("sim://", student="class-rig", seed=5) as rig:
        rec = rig.capture(3.0, start=[0.0, 1.6])
    nl = predict_recording(refined, rec, coulomb=(truth.fc1, truth.fc2))
    lin = predict_recording(refined, rec, "linear")
    assert fit_percent(rec.frame["theta2"], nl["theta2"]) > 95.0
    assert fit_percent(rec.frame["theta2"], lin["theta2"]) < 0.0
    # the handout's point mass alone (m1 without the rod) tracks far worse
    plain = predict_recording(eq, rec, coulomb=(truth.fc1, truth.fc2))
    assert fit_percent(rec.frame["theta2"], plain["theta2"]) < 90.0


def test_prediction_errors_name_the_problem():
    rec = make_recording(simulate(P, [0.0, 0.2, 0.0, 0.0], 0.2))
    with pytest.raises(ValueError, match="model must be"):
        predict_recording(P, rec, "quadratic")
    with pytest.raises(ValueError, match="linear model has no Coulomb"):
        predict_recording(P, rec, "linear", coulomb=(1e-4, 0.0))
    with pytest.raises(ValueError, match="input must be"):
        predict_recording(P, rec, input="voltage")
    with pytest.raises(ValueError, match="delay"):
        predict_recording(P, rec, delay=-1)
    with pytest.raises(ValueError, match="coulomb"):
        predict_recording(P, rec, coulomb=(-1.0, 0.0))
    with pytest.raises(TypeError, match="Recording"):
        predict_recording(P, rec.frame)
    with pytest.raises(TypeError, match="PendulumParams"):
        predict_recording({"m1": 1}, rec)
    with pytest.raises(ValueError, match="window"):
        initial_state(rec, window=0.001)
    with pytest.raises(ValueError, match="method"):
        initial_state(rec, "guess")


# ---------------------------------------------------------------------------- metrics


def test_fit_percent_is_the_nrmse_fit():
    y = np.sin(np.linspace(0, 10, 500))
    assert fit_percent(y, y) == 100.0
    assert fit_percent(y, np.full_like(y, y.mean())) == pytest.approx(0.0, abs=1e-12)
    assert fit_percent(y, 0.5 * y + 0.5 * y.mean()) == pytest.approx(50.0)
    assert fit_percent(y, -y) < -90.0
    assert peak_error(y, y + np.where(np.arange(500) == 7, 0.3, 0.0)) == pytest.approx(0.3)
    with pytest.raises(FitError, match="constant"):
        fit_percent(np.ones(10), np.zeros(10))
    with pytest.raises(FitError, match="same length"):
        fit_percent(y, y[:-1])


def test_prediction_metrics_table():
    df = simulate(P, [0.0, 0.3, 0.0, 0.0], 2.0)
    rec = make_recording(df, experiment="free_swing")
    pred = df.assign(theta2=df["theta2"] * 0.9)
    table = prediction_metrics(rec, pred)
    assert list(table.index) == ["theta1", "theta2", "theta1_dot", "theta2_dot"]
    assert list(table.columns) == ["fit_percent", "peak_error", "rms_error", "range", "unit"]
    assert table.loc["theta1", "fit_percent"] == 100.0
    assert table.loc["theta2", "fit_percent"] == pytest.approx(
        100 * (1 - 0.1 * np.linalg.norm(df["theta2"]) / np.linalg.norm(
            df["theta2"] - df["theta2"].mean())))
    assert table.loc["theta2", "peak_error"] == pytest.approx(0.1 * np.abs(df["theta2"]).max())
    # a constant channel (arm held) is left out; misaligned predictions are refused
    held = make_recording(df.assign(theta1=0.0, theta1_dot=0.0), experiment="free_swing")
    assert "theta1" not in prediction_metrics(held, pred).index
    with pytest.raises(FitError, match="time stamps"):
        prediction_metrics(rec, pred.assign(t=pred["t"] + 0.001))


def test_compare_modes_recovers_frequency_and_decay():
    t = np.linspace(0.0, 4.0, 2001)
    sig = {"a": 0.3 * np.exp(-0.5 * t) * np.cos(9.0 * t), "b": 0.3 * np.exp(-0.2 * t)
           * np.cos(10.0 * t + 1.0), "flat": 1.0 - np.exp(-3.0 * t)}
    modes = compare_modes(t, sig)
    assert modes.loc["a", "omega_d"] == pytest.approx(9.0, rel=1e-6)
    assert modes.loc["a", "sigma"] == pytest.approx(0.5, rel=1e-5)
    assert modes.loc["b", "omega_d"] == pytest.approx(10.0, rel=1e-6)
    assert math.isnan(modes.loc["flat", "omega_d"])
    assert modes.loc["flat", "note"]
    assert isinstance(modes, pd.DataFrame)


# ----------------------------------------------------------------- notebook 02 checks


def test_prediction_linearization_check_diagnoses_mistakes():
    from labkit import checks

    A, B = model.linearize(P, "down", input="voltage")
    assert checks.prediction_linearization(A, B, P)
    assert not checks.prediction_linearization(..., B, P)
    with pytest.raises(checks.AnswerError, match="torque"):
        checks.prediction_linearization(A, B / P.Km, P)
    with pytest.raises(checks.AnswerError, match="UPRIGHT"):
        checks.prediction_linearization(*model.linearize(P, "up", input="voltage"), P)
    bad = A.copy()
    bad[2, 1] = -bad[2, 1]
    with pytest.raises(checks.AnswerError, match=r"A_pred\[2, 1\] has the wrong sign"):
        checks.prediction_linearization(bad, B, P)
    with pytest.raises(checks.AnswerError, match="shape"):
        checks.prediction_linearization(A[:3], B, P)


def test_linear_validity_limit_and_largest_discrepancy_checks():
    from labkit import checks

    angles = [0.05, 0.1, 0.15, 0.2, 0.3]
    fits = [99.0, 97.0, 93.0, 89.0, 91.0]  # a later recovery does not extend the range
    assert checks.linear_validity_limit(0.15, angles, fits, threshold=90.0)
    assert not checks.linear_validity_limit(..., angles, fits, threshold=90.0)
    with pytest.raises(checks.AnswerError, match="below the threshold"):
        checks.linear_validity_limit(0.2, angles, fits, threshold=90.0)
    with pytest.raises(checks.AnswerError, match="still reaches"):
        checks.linear_validity_limit(0.1, angles, fits, threshold=90.0)
    with pytest.raises(checks.AnswerError, match="degrees"):
        checks.linear_validity_limit(math.degrees(0.15), angles, fits, threshold=90.0)
    gains = {"distributed inertia": 27.4, "arm friction": 21.6, "loop delay": 0.5}
    assert checks.largest_discrepancy("distributed inertia", gains)
    with pytest.raises(checks.AnswerError, match="another effect"):
        checks.largest_discrepancy("arm friction", gains)
    with pytest.raises(checks.AnswerError, match="one of"):
        checks.largest_discrepancy("gremlins", gains)


# ------------------------------------------------- figures of notebooks 01 and 02 (review_12)


def _figure(rows=1, cols=2):
    from matplotlib.figure import Figure

    fig = Figure()
    return fig, fig.subplots(rows, cols, squeeze=False)


def test_prediction_overlay_labels_titles_and_derived_rates():
    from labkit import plots

    rec = datasets.load(datasets.REAL_FREE_SWING)
    pred = {"linear": rec.frame.copy(), "nonlinear": rec.frame.copy()}
    fig, axes = _figure(2, 2)
    plots.prediction_overlay(list(axes[0]), rec, pred, channels=("theta2", "theta2_dot"),
                             title="run", xlabel=None, legend=None)
    plots.prediction_overlay(list(axes[1]), rec, pred, channels=("theta2", "theta2_dot"),
                             title="run", xlabel="all",
                             measured_label={"theta2_dot": "derived from the angle"})
    # a grid row: every panel titled; time only on the bottom row, on both columns
    assert [ax.get_title() for ax in axes.ravel()] == ["run"] * 4
    assert [ax.get_xlabel() for ax in axes.ravel()] == ["", "", "t (s)", "t (s)"]
    assert axes[0, 0].get_legend() is None
    labels = [t.get_text() for t in axes[1, 1].get_legend().get_texts()]
    assert labels[0] == "derived from the angle"
    assert [t.get_text() for t in axes[1, 0].get_legend().get_texts()][0] == "measured"
    fig, axes = _figure(2, 1)  # a column: title on top, time at the bottom (as before)
    plots.prediction_overlay(list(axes[:, 0]), rec, pred, title="col")
    assert [ax.get_title() for ax in axes[:, 0]] == ["col", ""]
    assert [ax.get_xlabel() for ax in axes[:, 0]] == ["", "t (s)"]


def test_decay_envelope_in_degrees_with_labelled_log_ticks():
    from labkit import plots

    tp = pd.DataFrame({"t": np.arange(8) * 0.3, "amplitude": np.radians(np.linspace(95, 35, 8))})
    fig, axes = _figure(1, 2)
    plots.decay_envelope(list(axes[0]), tp, unit="deg")
    ax_log = axes[0, 1]
    assert np.allclose(ax_log.lines[0].get_ydata(), np.linspace(95, 35, 8))
    fig.canvas.draw()
    lo, hi = ax_log.get_ylim()
    shown = [t.get_text() for t in ax_log.get_yticklabels() if lo <= t.get_position()[1] <= hi]
    assert len([s for s in shown if s]) >= 4  # 40, 50, ..., 90 rather than two labels
    assert "deg" in ax_log.get_ylabel()
    with pytest.raises(ValueError, match="unit"):
        plots.decay_envelope(list(axes[0]), tp, unit="grad")


def test_identification_lines_say_where_m1_comes_from():
    from labkit import plots

    recs = datasets.load_group("identification")
    ident = fitting.identify_arm(recs, l1=0.083)
    fig, axes = _figure(1, 2)
    plots.identification_lines(list(axes[0]), ident)
    texts = [" ".join(t.get_text() for t in ax.get_legend().get_texts()) for ax in axes[0]]
    assert "frequencies" in texts[0] and "decay rates" in texts[1]
    fig, axes = _figure(1, 1)
    fit = ident.fits[0]
    plots.oscillation_fit(axes[0, 0], recs[0].t, recs[0].frame["theta1"], fit, legend=None)
    assert axes[0, 0].get_legend() is None


# ------------------------------------------------------------------ review fixes (area B)


def test_a_recorded_input_is_held_on_its_time_stamps_across_a_frame_gap():
    def u(t, x):
        return 1.0 if t < 1.0 else -1.5

    df = simulate(P, [0.0, 0.1, 0.0, 0.0], 2.0, u)
    gap = df.drop(index=range(200, 215)).reset_index(drop=True)  # 30 ms of frames lost
    rec = make_recording(gap, experiment="open_loop")
    assert recording_setup(rec).input == "recorded"
    pred = predict_recording(P, rec, x0=[0.0, 0.1, 0.0, 0.0])
    # the input is constant over the gap, so holding it reproduces the run exactly; replaying
    # by row number would switch 15 samples (30 ms) early
    np.testing.assert_allclose(pred["u"].to_numpy(), gap["u"].to_numpy(), atol=0)
    np.testing.assert_allclose(pred[STATE].to_numpy(), gap[STATE].to_numpy(), atol=1e-9)
    # time-stamp jitter below half a sample changes nothing
    from labkit.simulate import _held_input

    t = gap["t"].to_numpy()
    jitter = t + np.random.default_rng(0).uniform(-9e-4, 9e-4, t.size) * (np.arange(t.size) > 0)
    held = _held_input(t, gap["u"].to_numpy(), 500.0, 1000)
    np.testing.assert_array_equal(_held_input(jitter, gap["u"].to_numpy(), 500.0, 1000), held)
    np.testing.assert_array_equal(held, df["u"].to_numpy())


def test_closest_run_prefers_the_gain_then_the_start():
    from collections import namedtuple

    from labkit.verify import closest_run

    Run = namedtuple("Run", "name start Kp1")
    runs = [Run("small", (0.0, 0.2), 0.0), Run("large", (0.0, 1.6), 0.0),
            Run("pushed", (0.0, 0.0, 3.0, 0.0), 0.0), Run("kp2", (0.8, 0.0), 2.0),
            Run("kp4", (0.5, 0.3), 4.0)]
    assert closest_run(runs, [0.0, 1.2, 0.0, 0.0]).name == "large"
    assert closest_run(runs, [0.0, 0.1, 2.0, 0.0]).name == "pushed"
    # the gain first: a start next to the small swing's, with the controller on
    assert closest_run(runs, [0.0, 0.2, 0.0, 0.0], Kp1=5.0).name == "kp4"
    # equally near gains: the start decides
    assert closest_run(runs, [0.7, 0.0, 0.0, 0.0], Kp1=3.0).name == "kp2"
    assert closest_run(runs, [0.5, 0.3, 0.0, 0.0], Kp1=3.0).name == "kp4"
    # the shipped verification runs
    caps = [c for c in datasets.captures() if c.group == "verification"]
    assert closest_run(caps, [0.4, 0.3, 0, 0], 4.0).file == (
        "free_response_Kp1-4_both-displaced_trial01.csv")
    with pytest.raises(ValueError, match="at least one run"):
        closest_run([], [0, 0, 0, 0])
    with pytest.raises(ValueError, match="x0"):
        closest_run(runs, [0, 0.2])
    with pytest.raises(ValueError, match="no start and Kp1"):
        closest_run([object()], [0, 0, 0, 0])
    with pytest.raises(ValueError, match="at most 4 values"):
        closest_run([Run("bad", (0, 0, 0, 0, 0), 0.0)], [0, 0, 0, 0])

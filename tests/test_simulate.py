"""Tests for labkit.simulate: the fixed-step engine with a sampled (zero-order hold) controller."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.signal import place_poles

from labkit import model
from labkit.params import example_params
from labkit.simulate import (
    COLUMNS,
    DEFAULT_SUBSTEPS,
    LinearFeedback,
    Plant,
    point_mass_plant,
    simulate,
    simulate_batch,
    simulate_plant,
)

P = example_params()


def upright_gains(p=P, poles=(-6 + 3j, -6 - 3j, -15, -20)):
    """Voltage gains u = -K [th1, phi, th1d, phid] by pole placement on the linearization."""
    A, B = model.linearize(p, about="up", input="voltage")
    K = place_poles(A, B, poles).gain_matrix[0]
    assert np.allclose(np.sort_complex(np.linalg.eigvals(A - B @ K[None, :])),
                       np.sort_complex(np.array(poles)), atol=1e-6)
    return K


def test_compiled_point_mass_rhs_matches_model_dynamics():
    plant = point_mass_plant(P)
    rng = np.random.default_rng(1)
    for _ in range(200):
        x = rng.uniform([-3, -7, -20, -30], [3, 7, 20, 30])
        u = rng.uniform(-10, 10)
        np.testing.assert_allclose(plant.derivative(x, u), model.dynamics(P, x, P.Km * u),
                                   rtol=1e-12, atol=1e-12)


def test_large_swing_matches_tight_solve_ivp_reference():
    # issue accuracy target: theta2 = 2.5 rad, b = 0, default substeps, 5 s, within 1e-6 rad
    p = P.with_(b1=0.0, b2=0.0)
    df = simulate(p, [0.0, 2.5, 0.0, 0.0], 5.0)
    assert list(df.columns) == list(COLUMNS)
    assert len(df) == 2501
    t = df["t"].to_numpy()
    ref = solve_ivp(lambda _, x: model.dynamics(p, x, 0.0), (0.0, 5.0), [0.0, 2.5, 0.0, 0.0],
                    method="DOP853", rtol=1e-11, atol=1e-12, t_eval=t).y.T
    err = np.abs(df[["theta1", "theta2"]].to_numpy() - ref[:, :2]).max()
    assert err < 1e-6
    assert np.abs(df["theta2"]).max() > 2.4  # it really is a large swing
    # and energy is conserved, as it must be without damping and input
    e = model.energy(p, df[["theta1", "theta2", "theta1_dot", "theta2_dot"]].to_numpy())
    assert np.ptp(e) < 1e-7 * e[0]


def test_controller_is_sampled_with_zero_order_hold():
    rate = 100.0
    calls = []

    def controller(t, x):
        calls.append(t)
        return 3.0 * math.sin(7.0 * t)

    df = simulate(P, [0.0, 0.3, 0.0, 0.0], 0.5, controller, rate=rate, substeps=12)
    np.testing.assert_allclose(calls, np.arange(51) / rate, atol=0)
    np.testing.assert_allclose(df["u"], 3.0 * np.sin(7.0 * np.arange(51) / rate))
    # reference: solve each sample interval with the input held constant
    x = np.array([0.0, 0.3, 0.0, 0.0])
    for k in range(50):
        uk = df["u"].iloc[k]
        x = solve_ivp(lambda _, y, uk=uk: model.dynamics(P, y, P.Km * uk), (0, 1 / rate), x,
                      method="DOP853", rtol=1e-12, atol=1e-13).y[:, -1]
    np.testing.assert_allclose(df.iloc[-1, 1:5].to_numpy(), x, atol=1e-8)
    # a continuously evaluated input would end elsewhere
    cont = solve_ivp(lambda t, y: model.dynamics(P, y, P.Km * 3.0 * math.sin(7.0 * t)),
                     (0, 0.5), [0.0, 0.3, 0.0, 0.0], rtol=1e-12, atol=1e-13).y[:, -1]
    assert np.abs(cont - x).max() > 1e-4


def test_controller_gets_a_copy_of_the_raw_state():
    seen = []

    def controller(t, x):
        seen.append(x.copy())
        x[:] = 1e3  # must not disturb the simulation
        return 0.0

    x0 = [0.0, math.pi + 2 * math.pi + 0.01, 0.0, 0.0]  # raw, not wrapped
    df = simulate(P, x0, 0.1, controller)
    np.testing.assert_array_equal(seen[0], x0)
    np.testing.assert_allclose(df.iloc[:, 1:5].to_numpy(), np.array(seen))
    assert abs(df["theta2"].iloc[-1] - x0[1]) < 0.1


def test_saturation_clips_the_applied_input():
    df = simulate(P, [0.0, 0.0, 0.0, 0.0], 0.2, lambda t, x: 25.0 * math.cos(40 * t), u_max=10.0)
    raw = 25.0 * np.cos(40 * df["t"].to_numpy())
    np.testing.assert_allclose(df["u"], np.clip(raw, -10, 10))
    assert df["u"].max() == 10.0 and df["u"].min() == -10.0
    # the plant sees the clipped input: same as a controller that clips itself
    df2 = simulate(P, [0.0, 0.0, 0.0, 0.0], 0.2,
                   lambda t, x: float(np.clip(25.0 * math.cos(40 * t), -10, 10)))
    np.testing.assert_array_equal(df.to_numpy(), df2.to_numpy())


def test_linear_feedback_fast_path_matches_python_controller_and_stabilizes():
    K = upright_gains()
    fb = LinearFeedback(K, about="up")

    def py_controller(t, x):
        phi = model.wrap_angle(x[1] - math.pi)
        return -(K[0] * x[0] + K[1] * phi + K[2] * x[2] + K[3] * x[3])

    x0 = [0.1, math.pi + 0.15, 0.0, 0.0]
    fast = simulate(P, x0, 4.0, fb, u_max=10.0)
    slow = simulate(P, x0, 4.0, py_controller, u_max=10.0)
    np.testing.assert_allclose(fast.to_numpy(), slow.to_numpy(), atol=1e-9)
    assert abs(fast["u"].iloc[0] - fb(0.0, np.array(x0))) < 1e-12
    end = fast.iloc[-200:]
    assert np.abs(end["theta2"] - math.pi).max() < 1e-3
    assert np.abs(end["theta1"]).max() < 1e-2
    # saturation on the compiled path is the same as on the Python path
    fast2 = simulate(P, x0, 1.0, fb, u_max=2.0)
    slow2 = simulate(P, x0, 1.0, py_controller, u_max=2.0)
    np.testing.assert_allclose(fast2.to_numpy(), slow2.to_numpy(), atol=1e-9)
    assert np.abs(fast2["u"]).max() == 2.0
    # without feedback the pendulum falls
    fall = simulate(P, x0, 2.0)
    assert np.abs(fall["theta2"] - math.pi).max() > 1.0


def test_linear_feedback_wraps_theta2_and_matches_pd_law():
    fb = LinearFeedback.from_pd_gains(Kp1=1.0, Kp2=20.0, Kd1=0.5, Kd2=2.0, reference="up")
    x = np.array([0.2, math.pi + 0.1, 0.3, -0.4])
    expected = -(1.0 * 0.2 + 20.0 * 0.1 + 0.5 * 0.3 + 2.0 * -0.4)  # handout eq. (17), in V
    assert fb(0.0, x) == pytest.approx(expected)
    assert fb(0.0, x + [0, 4 * math.pi, 0, 0]) == pytest.approx(expected)
    down = LinearFeedback([2.0, 0, 0, 0], about="down")
    assert down(0.0, [0.5, 2 * math.pi, 0, 0]) == pytest.approx(-1.0)
    batch = fb(0.0, np.stack([x, x + [0, -2 * math.pi, 0, 0]]))
    np.testing.assert_allclose(batch, [expected, expected])


def test_batch_runs_equal_single_runs():
    K = upright_gains()
    rng = np.random.default_rng(4)
    X0 = np.column_stack([rng.uniform(-0.3, 0.3, 6), math.pi + rng.uniform(-0.4, 0.4, 6),
                          np.zeros(6), rng.uniform(-1, 1, 6)])
    res = simulate_batch(P, X0, 1.0, LinearFeedback(K), u_max=10.0)
    assert res.x.shape == (6, 501, 4) and res.u.shape == (6, 501) and res.t.shape == (501,)
    for i in (0, 3, 5):
        single = simulate(P, X0[i], 1.0, LinearFeedback(K), u_max=10.0)
        np.testing.assert_allclose(res.frame(i).to_numpy(), single.to_numpy(), atol=1e-12)
    # a callable batch controller gives the same trajectories
    fb = LinearFeedback(K)
    res2 = simulate_batch(P, X0, 1.0, lambda t, X: fb(t, X), u_max=10.0)
    np.testing.assert_allclose(res2.x, res.x, atol=1e-9)
    # storing only the ends
    ends = simulate_batch(P, X0, 1.0, LinearFeedback(K), u_max=10.0, every=None)
    assert ends.x.shape == (6, 2, 4)
    np.testing.assert_allclose(ends.t, [0.0, 1.0])
    np.testing.assert_array_equal(ends.final, res.final)
    some = simulate_batch(P, X0, 1.0, LinearFeedback(K), u_max=10.0, every=100)
    np.testing.assert_allclose(some.t, np.arange(6) * 0.2)
    np.testing.assert_array_equal(some.x, res.x[:, ::100])


def test_python_plant_function_gives_the_same_trajectory():
    def f(x, u):
        return model.dynamics(P, x, P.Km * u)

    ctrl = LinearFeedback([1.0, 0.0, 0.1, 0.0], about="down")
    a = simulate_plant(f, [0.3, 0.5, 0.0, 0.0], 0.4, ctrl)
    b = simulate_plant(point_mass_plant(P), [0.3, 0.5, 0.0, 0.0], 0.4, ctrl)
    np.testing.assert_allclose(a.to_numpy(), b.to_numpy(), atol=1e-12)

    # a one-state plant: exponential decay x' = -x + u, exact ZOH solution to compare
    df = simulate_plant(lambda x, u: -x + u, [1.0], 1.0, lambda t, x: 0.5, rate=10.0,
                        state_names=["y"])
    assert list(df.columns) == ["t", "y", "u"]
    assert df["y"].iloc[-1] == pytest.approx(0.5 + 0.5 * math.exp(-1.0), abs=1e-8)


def test_default_substeps_is_documented_value():
    assert DEFAULT_SUBSTEPS == 3
    # more sub-steps converge to the same answer (RK4, h^4)
    p = P.with_(b1=0.0, b2=0.0)
    a = simulate(p, [0.0, 2.5, 0.0, 0.0], 2.0, substeps=DEFAULT_SUBSTEPS)
    b = simulate(p, [0.0, 2.5, 0.0, 0.0], 2.0, substeps=12)
    assert np.abs(a["theta2"] - b["theta2"]).max() < 1e-7


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"t_final": 0.3333}, "whole number of controller samples"),
        ({"t_final": -1.0}, "t_final must be > 0 s"),
        ({"rate": 0.0}, "rate must be > 0 Hz"),
        ({"u_max": 0.0}, "u_max must be > 0"),
        ({"substeps": 0}, r"substeps \(the number of RK4 steps per sample\) must be >= 1"),
        ({"x0": [0.0, 1.0]}, r"shape \(4,\)"),
        ({"x0": [0.0, np.nan, 0.0, 0.0]}, "must be finite"),
        ({"controller": lambda t, x: float("nan")}, r"u = nan V at t = 0 s"),
        ({"controller": lambda t, x: np.array([1.0, 2.0])}, "one input u"),
    ],
)
def test_bad_inputs_raise_clear_errors(kwargs, match):
    args = {"x0": [0.0, 0.1, 0.0, 0.0], "t_final": 1.0, "controller": None, **kwargs}
    x0, t_final, controller = args.pop("x0"), args.pop("t_final"), args.pop("controller")
    with pytest.raises(ValueError, match=match):
        simulate(P, x0, t_final, controller, **args)


def test_divergence_and_wrong_plants_are_reported():
    with pytest.raises(ValueError, match=r"non-finite at t = 0\.7\d* s.*diverged"):
        simulate_plant(lambda x, u: 1e3 * x, [1.0], 1.0, state_names=["y"])
    with pytest.raises(TypeError, match="plant_rhs"):
        Plant(lambda x, u, c, out: None, np.zeros(1))
    with pytest.raises(TypeError, match="PendulumParams"):
        simulate({"m1": 1.0}, [0, 0, 0, 0], 1.0)
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        simulate_batch(P, np.zeros((3, 4)), 1.0, lambda t, X: np.zeros(2))
    with pytest.raises(ValueError, match="4 states"):
        LinearFeedback([1.0, 2.0], about="up")


# ------------------------------------------------------------------ review fixes (area B)


def test_two_threads_each_get_their_own_python_controller():
    import threading
    import time

    barrier = threading.Barrier(2)
    results = {}

    def run(name, level):
        def ctrl(t, x):
            if t == 0.0:
                barrier.wait(timeout=30)  # both runs are inside the engine now
            time.sleep(0)  # hand the GIL over often
            return level

        results[name] = simulate(P, [0.0, 0.1, 0.0, 0.0], 0.2, ctrl)["u"].to_numpy()

    threads = [threading.Thread(target=run, args=(n, v)) for n, v in (("a", 1.0), ("b", -2.0))]
    for th in threads:
        th.start()
    for th in threads:
        th.join(timeout=60)
    assert set(np.unique(results["a"])) == {1.0}
    assert set(np.unique(results["b"])) == {-2.0}


def test_a_batch_refuses_a_plain_gain_array_like_a_single_run():
    K = upright_gains()
    X0 = np.array([[0.0, math.pi + 0.1, 0.0, 0.0]])
    with pytest.raises(TypeError, match=r"plain gain array.*LinearFeedback\(K, about='up'\)"):
        simulate_batch(P, X0, 0.1, K)
    with pytest.raises(TypeError, match="LinearFeedback"):
        simulate(P, X0[0], 0.1, K)


def test_a_controller_returning_none_is_named():
    def ctrl(t, x):
        pass  # forgot the return

    def python_plant(x, u):
        return model.dynamics(P, x, P.Km * u)

    with pytest.raises(ValueError, match=r"returned None at t = 0 s .*`return u`"):
        simulate(P, [0.0, 0.1, 0.0, 0.0], 0.1, ctrl)  # compiled plant
    with pytest.raises(ValueError, match=r"returned None at t = 0 s .*`return u`"):
        simulate_plant(python_plant, [0.0, 0.1, 0.0, 0.0], 0.1, ctrl)


def test_timing_messages_show_plain_numbers():
    with pytest.raises(ValueError, match=r"t_final = 0.0011 s .* rate = 500.0 Hz") as info:
        simulate(P, [0.0, 0.1, 0.0, 0.0], np.float64(0.0011))
    assert "np.float64" not in str(info.value)


def test_compiled_wrap_is_model_wrap_angle_bit_for_bit():
    from labkit.simulate import wrap_angle_nb

    rng = np.random.default_rng(7)
    angles = np.concatenate([rng.uniform(-50, 50, 2000), [0.0, -0.0, math.pi, -math.pi,
                             3 * math.pi, -3 * math.pi, 2 * math.pi, 1e-300, 7.5e6]])
    got = np.array([wrap_angle_nb(a) for a in angles])
    np.testing.assert_array_equal(got, model.wrap_angle(angles))
    assert wrap_angle_nb(-math.pi) == math.pi  # (-pi, pi]

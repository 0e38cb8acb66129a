"""Tests for output feedback, a controller from the measured angles alone (issue 14, the
handout's "controller based on position information alone"): the engine's compiled
:class:`labkit.simulate.LinearCompensator`, the designs :func:`labkit.design.observer_compensator`
and :func:`labkit.design.filtered_derivative`, the sampled poles, and the closed-loop evaluation
(:mod:`labkit.closedloop`) with a compensator."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from labkit import closedloop, design, example_params
from labkit.model import linearize, wrap_angle
from labkit.rig import computer
from labkit.simulate import (
    LinearCompensator,
    LinearFeedback,
    simulate,
    simulate_batch,
    simulate_plant,
)

POLES = design.poles_from_specs([0.7, 0.9], [6.0, 12.0])  # 1/s: a moderate design


@pytest.fixture(scope="module")
def params():
    return example_params()


@pytest.fixture(scope="module")
def K_u(params):
    A, B = linearize(params, "up", input="voltage")
    return design.place(A, B, POLES)[0]  # V/rad, V s/rad


def _hand_written(c: LinearCompensator, u_max: float):
    """The difference equations of LinearCompensator's docstring, one sample at a time, as a
    Python controller (t, x) -> u, and the list of what it asked for (before the clip)."""
    z = None
    asked = []

    def controller(t, x):
        nonlocal z
        d = np.array(x, dtype=float) - np.array([0.0, math.pi, 0.0, 0.0])
        d[1] = wrap_angle(d[1])
        y = d[[0, 1]]
        if z is None:
            z = c.init @ y
        u = float(c.Cd @ z + c.Dd @ y)
        applied = min(max(u, -u_max), u_max)
        z = c.Ad @ z + c.Bd @ y + c.Ed * applied
        asked.append(u)
        return u

    return controller, asked


@pytest.fixture(scope="module")
def odd_compensator(K_u):
    """A compensator with every matrix nonzero (seeded) that balances the pendulum from 0.15
    rad and saturates at 2 V for part of the run (so the clip, Ed and init all matter)."""
    rng = np.random.default_rng(14)
    Ad = 0.9 * np.eye(3) + 0.02 * rng.standard_normal((3, 3))
    return LinearCompensator(Ad, 0.1 * rng.standard_normal((3, 2)),
                             0.1 * rng.standard_normal(3), -K_u[:2],
                             Ed=0.5 * rng.standard_normal(3), init=rng.standard_normal((3, 2)))


def test_compensator_equals_a_hand_written_loop(params, odd_compensator):
    c, u_max = odd_compensator, 2.0
    x0 = [0.1, math.pi + 0.15, 0.0, -0.3]
    hand, asked = _hand_written(c, u_max)
    ref = simulate(params, x0, 1.0, hand, u_max=u_max)
    got = simulate(params, x0, 1.0, c, u_max=u_max)
    saturated = (ref["u"].abs() == u_max).mean()
    assert 0.0 < saturated < 0.5  # the clip is exercised, and is not all there is
    cols = ["theta1", "theta2", "theta1_dot", "theta2_dot", "u"]
    np.testing.assert_allclose(got[cols].to_numpy(), ref[cols].to_numpy(), rtol=0,
                               atol=1e-10)
    # what it asked for, replayed from the stored run
    np.testing.assert_allclose(c.demand(got[cols[:4]].to_numpy(), got["u"].to_numpy()),
                               asked, rtol=1e-12, atol=1e-12)


def test_compensator_batch_and_python_plant_agree_with_one_run(params, odd_compensator):
    c, u_max = odd_compensator, 2.0
    x0s = np.array([[0.1, math.pi + 0.15, 0.0, -0.3], [0.0, math.pi - 0.2, 0.5, 0.0],
                    [-0.2, math.pi + 3 * math.pi, 0.0, 0.1]])
    batch = simulate_batch(params, x0s, 0.5, c, u_max=u_max)
    for i, x0 in enumerate(x0s):
        one = simulate(params, x0, 0.5, c, u_max=u_max)
        np.testing.assert_allclose(batch.frame(i).to_numpy(), one.to_numpy(), atol=1e-12)
    from labkit.model import dynamics

    def f(x, u):
        return dynamics(params, x, params.Km * u)

    slow = simulate_plant(f, x0s[0], 0.2, c, u_max=u_max)
    fast = simulate(params, x0s[0], 0.2, c, u_max=u_max)
    np.testing.assert_allclose(slow.to_numpy(), fast.to_numpy(), atol=1e-9)


def test_a_static_compensator_is_state_feedback(params, K_u):
    # no compensator state, all four states measured: u = -K x
    c = LinearCompensator(np.zeros((0, 0)), None, None, -K_u, outputs=(0, 1, 2, 3))
    x0 = [0.0, math.pi + 0.2, 0.0, 0.0]
    np.testing.assert_allclose(simulate(params, x0, 1.0, c, u_max=5.0).to_numpy(),
                               simulate(params, x0, 1.0, LinearFeedback(K_u),
                                        u_max=5.0).to_numpy(), atol=1e-12)


def test_filtered_derivative_is_the_rig_computers_filter(params, K_u):
    wc, rate = 20.0, 500.0
    c = design.filtered_derivative(K_u, input="voltage", wc=wc, rate=rate)
    coeffs = computer.velocity_filter_coefficients(wc, rate)
    state = {}

    def rig_loop(t, x):  # the rig computer's filtered difference, then the PD law eq. (17)
        y = np.array([x[0], wrap_angle(x[1] - math.pi)])
        v = state.get("v", np.zeros(2))
        y_prev = state.get("y", y)  # it starts at rest: no derivative kick
        v = computer.velocity_filter_step(coeffs, v, y, y_prev)
        state.update(v=v, y=y)
        return float(-(K_u[:2] @ y + K_u[2:] @ v))

    x0 = [0.05, math.pi + 0.1, 0.0, 0.0]
    ref = simulate(params, x0, 2.0, rig_loop, u_max=10.0)
    got = simulate(params, x0, 2.0, c, u_max=10.0)
    np.testing.assert_allclose(got.to_numpy(), ref.to_numpy(), atol=1e-10)
    # torque gains give the same compensator
    same = design.filtered_derivative(K_u * params.Km, input="torque", Km=params.Km, wc=wc)
    np.testing.assert_allclose(same.Dd, c.Dd, rtol=1e-12)


def test_observer_poles_separate_and_far_observers_approach_state_feedback(params, K_u):
    A, B = linearize(params, "up", input="voltage")
    ideal = design.sampled_closed_loop_poles(A, B, LinearFeedback(K_u))
    obs = design.observer_compensator(params, K_u, 3 * POLES, input="voltage")
    np.testing.assert_allclose(obs.K, K_u)
    got = design.sampled_closed_loop_poles(A, B, obs)
    want = np.concatenate([ideal, 3 * POLES])  # separation: controller's and observer's
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(want), rtol=1e-8)
    # the sampled state feedback is close to the continuous design at 500 Hz
    np.testing.assert_allclose(np.sort_complex(ideal), np.sort_complex(POLES), rtol=0.03)
    # trajectories approach the state feedback's as the observer poles move left
    x0 = [0.0, math.pi + 0.1, 0.0, 0.0]
    ref = simulate(params, x0, 3.0, LinearFeedback(K_u), u_max=10.0)["theta2"].to_numpy()
    gaps = []
    for scale in (2.0, 5.0, 20.0):
        c = design.observer_compensator(params, K_u, scale * POLES, input="voltage")
        run = simulate(params, x0, 3.0, c, u_max=10.0)["theta2"].to_numpy()
        gaps.append(float(np.max(np.abs(run - ref))))
    assert gaps[0] > gaps[1] > gaps[2]
    assert gaps[2] < 0.1 * gaps[0]


def test_slow_filters_and_slow_observers_shrink_the_region_of_attraction(params, K_u):
    grid = dict(phi=np.linspace(-1.2, 1.2, 9), phi_dot=np.linspace(-10.0, 10.0, 9),
                t_final=2.0, tilt_resolution=0.05)
    ideal = closedloop.region_of_attraction(params, K_u, input="voltage", **grid)
    fast = closedloop.region_of_attraction(
        params, design.filtered_derivative(K_u, input="voltage", wc=50.0), **grid)
    slow = closedloop.region_of_attraction(
        params, design.filtered_derivative(K_u, input="voltage", wc=8.0), **grid)
    assert ideal.fraction >= fast.fraction > slow.fraction
    assert slow.fraction < 0.8 * ideal.fraction
    far = closedloop.region_of_attraction(
        params, design.observer_compensator(params, K_u, 10 * POLES, input="voltage"), **grid)
    near = closedloop.region_of_attraction(
        params, design.observer_compensator(params, K_u, 1.5 * POLES, input="voltage"), **grid)
    assert ideal.fraction >= far.fraction > near.fraction


def test_evaluate_and_robustness_take_a_compensator(params, K_u):
    c = design.filtered_derivative(K_u, input="voltage", wc=30.0)
    ev = closedloop.evaluate(params, c, tilts=[0.1, 0.3], u_max=3.0)
    A, B = linearize(params, "up", input="voltage")
    np.testing.assert_allclose(ev.poles, design.sampled_closed_loop_poles(A, B, c))
    assert ev.poles.size == 6 and ev.stable
    assert ev.gains == pytest.approx(dict(zip(design.GAIN_NAMES, K_u, strict=True)))
    # the demand is the compensator's, before the clip: it exceeds the 3 V it was given
    run = ev.runs.loc[0.3]
    assert run["peak_voltage"] > 3.0
    np.testing.assert_allclose(np.clip(ev.u_demand, -3.0, 3.0), ev.response.u, atol=1e-12)
    rob = closedloop.robustness(params, c, {"m1": 0.1 * params.m1}, n=5, seed=1, tilt=0.1,
                                t_final=2.0)
    assert rob.poles.shape == (5, 6) and rob.fraction_recovered == 1.0
    # no gain given: NaN in the table, not a made-up number
    bare = LinearCompensator(c.Ad, c.Bd, c.Cd, c.Dd, init=c.init)
    assert all(math.isnan(v) for v in closedloop.evaluate(params, bare, tilts=[0.1]).gains
               .values())


def test_bad_compensators_get_clear_errors(params, K_u):
    good = design.filtered_derivative(K_u, input="voltage")
    with pytest.raises(ValueError, match=r"Bd .*shape \(2, 2\), got shape \(3, 2\)"):
        LinearCompensator(good.Ad, np.zeros((3, 2)), good.Cd, good.Dd)
    with pytest.raises(ValueError, match=r"Ad .* square"):
        LinearCompensator(np.zeros((2, 3)), good.Bd, good.Cd, good.Dd)
    with pytest.raises(ValueError, match=r"Dd .*shape \(1, 2\)"):
        LinearCompensator(good.Ad, good.Bd, good.Cd, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=r"Cd"):
        LinearCompensator(good.Ad, good.Bd, [np.nan, 0.0], good.Dd)
    with pytest.raises(ValueError, match=r"init .*shape \(2, 2\)"):
        LinearCompensator(good.Ad, good.Bd, good.Cd, good.Dd, init=np.eye(3))
    with pytest.raises(ValueError, match=r"outputs must be distinct state indices in 0\.\.3"):
        LinearCompensator(good.Ad, good.Bd, good.Cd, good.Dd, outputs=(0, 4))
    with pytest.raises(ValueError, match=r"K is a LinearCompensator.*input"):
        closedloop.evaluate(params, good, input="voltage", tilts=[0.1])
    with pytest.raises(ValueError, match=r"about 'up'"):
        closedloop.evaluate(params, design.filtered_derivative(K_u, input="voltage",
                                                               about="down"), tilts=[0.1])
    with pytest.raises(ValueError, match=r"for 4 states .* plant has 3"):
        simulate_plant(lambda x, u: -x, np.zeros(3), 0.1, good)
    with pytest.raises(ValueError, match=r"wc"):
        design.filtered_derivative(K_u, input="voltage", wc=0.0)


def test_observer_design_errors(params, K_u):
    A, B = linearize(params, "up", input="voltage")
    Phi, _ = design.discretize(A, B)
    with pytest.raises(design.PlacementError, match=r"repeated 3 times, more than the 2"):
        design.observer_gain(Phi, np.eye(4)[:2], [-20.0, -20.0, -20.0, -30.0])
    with pytest.raises(design.PlacementError, match=r"do not observe the state"):
        design.observer_gain(Phi, np.eye(4)[2:], [-20.0, -21.0, -22.0, -23.0])  # rates only
    with pytest.raises(design.PlacementError, match=r"negative real parts"):
        design.observer_gain(Phi, np.eye(4)[:2], [20.0, -21.0, -22.0, -23.0])
    with pytest.raises(design.PlacementError, match=r"exactly 4"):
        design.observer_compensator(params, K_u, [-20.0, -21.0], input="voltage")
    L = design.observer_gain(Phi, np.eye(4)[:2], [-20.0, -20.0, -30.0, -30.0])  # twice is fine
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(Phi - L @ np.eye(4)[:2]).real),
                               np.exp(np.array([-30.0, -30.0, -20.0, -20.0]) / 500.0),
                               rtol=1e-6)


def test_observer_poles_check(params):
    from labkit import checks

    ctrl = POLES  # slowest decay 4.2 1/s, fastest |s| 12 1/s
    assert not checks.observer_poles(..., params, ctrl)  # unanswered: falsy, no error
    ok = checks.observer_poles(3 * ctrl, params, ctrl)
    assert ok and repr(ok).startswith("[ok] observer poles: from 0.1 rad: peak")
    assert len(repr(ok)) <= 72
    with pytest.raises(checks.AnswerError, match=r"slowest observer pole .* move it left"):
        checks.observer_poles(1.5 * ctrl, params, ctrl)
    with pytest.raises(checks.AnswerError, match=r"beyond 10 times .* move it right"):
        checks.observer_poles(12 * ctrl, params, ctrl)
    with pytest.raises(checks.AnswerError, match=r"without its conjugate"):
        checks.observer_poles([-20, -25, -30 + 5j, -30 + 4j], params, ctrl)
    with pytest.raises(checks.AnswerError, match=r"negative real part"):
        checks.observer_poles(-3 * ctrl, params, ctrl)
    with pytest.raises(checks.AnswerError, match=r"cannot be placed"):
        checks.observer_poles([-20.0, -20.0, -20.0, -30.0], params, ctrl)
    with pytest.raises(checks.AnswerError, match=r"my_observer_poles"):
        checks.observer_poles("fast", params, ctrl)
    # a pendulum this controller and observer cannot balance from 0.6 rad at 1 V
    with pytest.raises(checks.AnswerError, match=r"does not balance"):
        checks.observer_poles(3 * ctrl, params, ctrl, tilt=0.6, u_max=1.0)


_JUNK = st.one_of(st.none(), st.text(max_size=3), st.floats(), st.just([]),
                  st.lists(st.floats(), max_size=5), st.just({"a": 1.0}))


@settings(max_examples=40, deadline=None)
@given(poles=st.one_of(_JUNK, st.lists(st.complex_numbers(max_magnitude=300), min_size=4,
                                        max_size=4)),
       p=st.one_of(st.just("P"), _JUNK, st.dictionaries(
           st.sampled_from(["m1", "m2", "l1", "l2", "b1", "Km"]),
           st.floats(min_value=1e-300, max_value=1e300), min_size=1, max_size=2)),
       ctrl=st.one_of(st.just(POLES), _JUNK),
       tilt=st.one_of(st.just(0.1), _JUNK), u_max=st.one_of(st.none(), _JUNK))
def test_observer_poles_check_answers_or_refuses_any_input(params, poles, p, ctrl, tilt,
                                                            u_max):
    from labkit import checks

    if p == "P":
        p = params
    elif isinstance(p, dict) and p and set(p) <= {"m1", "m2", "l1", "l2", "b1", "Km"}:
        p = params.with_(**p)  # a valid parameter set of any magnitude (a unit slip)
    try:
        result = checks.observer_poles(poles, p, ctrl, tilt=tilt, u_max=u_max)
    except checks.AnswerError as exc:
        message = str(exc).strip()
    else:
        assert isinstance(result, checks.CheckResult)
        message = result.message
    assert message, "a result or an error without a message"

"""Tests for labkit.closedloop: a design evaluated on the nonlinear model with the rig's limits
(evaluate, closed_loop_metrics, saturation_cause, region_of_attraction, robustness). The names
still import from labkit.design (the old path), which the tests below use on purpose."""

from __future__ import annotations

import math

import numpy as np
import pytest

from labkit import closedloop, design, example_params, plots
from labkit.model import linearize, wrap_angle
from labkit.simulate import LinearFeedback, simulate, simulate_plant
from labkit.systems import double, double_design, double_rig
from labkit.systems.double import DOUBLE


@pytest.fixture(scope="module")
def params():
    return example_params()


@pytest.fixture(scope="module")
def AB(params):
    return linearize(params, "up")


def test_the_old_import_path_is_the_new_module():
    for name in design._MOVED:  # what moved out of design (run, recovered, max_tilt are new)
        assert name in closedloop.__all__
        assert getattr(design, name) is getattr(closedloop, name), name
    from labkit.design import evaluate, region_of_attraction, robustness  # noqa: F401

    assert "evaluate" in dir(design)
    with pytest.raises(AttributeError, match="no attribute 'evaluat'"):
        design.evaluat  # noqa: B018

# --------------------------------------------------------------------------------------------
# 6. evaluation on the nonlinear model


@pytest.fixture(scope="module")
def K_moderate(AB):
    A, B = AB
    return design.place(A, B, design.poles_from_specs([0.7, 0.9], [6.0, 12.0]))


def test_evaluate_poles_and_units_agree(K_moderate, params):
    ev = design.evaluate(params, K_moderate, input="torque", tilts=[0.1])
    np.testing.assert_allclose(
        ev.poles, design.poles_from_specs([0.7, 0.9], [6.0, 12.0]), rtol=1e-8
    )
    np.testing.assert_allclose(ev.K, K_moderate[0] / params.Km)
    assert ev.gains == pytest.approx(design.rig_gains(K_moderate, params.Km), rel=1e-12)
    same = [
        design.evaluate(params, K_moderate / params.Km, input="voltage", tilts=[0.1]),
        design.evaluate(params, ev.gains, tilts=[0.1]),
        design.evaluate(params, design.state_feedback(K_moderate, input="torque", Km=params.Km),
                        tilts=[0.1]),
    ]
    for other in same:
        np.testing.assert_allclose(other.response.x, ev.response.x, rtol=1e-9, atol=1e-12)
    assert ev.stable and ev.stabilizes and ev.warnings == ()


def test_evaluate_refuses_ambiguous_gains(K_moderate, params):
    with pytest.raises(ValueError, match="input='torque'"):
        design.evaluate(params, K_moderate)
    with pytest.raises(ValueError, match="do not give input"):
        design.evaluate(params, design.rig_gains(K_moderate, params.Km), input="voltage")
    with pytest.raises(ValueError, match="below pi/2"):
        design.evaluate(params, K_moderate, input="torque", tilts=[2.0])
    with pytest.raises(ValueError, match="state feedback about .up."):
        design.evaluate(params, LinearFeedback([1.0, 2.0, 3.0, 4.0], about="down"))


def test_evaluate_metrics_match_a_direct_simulation(K_moderate, params):
    tilt = 0.15
    ev = design.evaluate(params, K_moderate, input="torque", tilts=[tilt])
    fb = design.state_feedback(K_moderate, input="torque", Km=params.Km)
    df = simulate(params, [0.0, math.pi + tilt, 0.0, 0.0], 5.0, fb, u_max=design.RIG_U_MAX)
    t = df["t"].to_numpy()
    th1 = df["theta1"].to_numpy()
    phi = wrap_angle(df["theta2"].to_numpy() - math.pi)
    run = ev.runs.loc[tilt]
    assert run["arm_peak"] == pytest.approx(np.max(np.abs(th1)), rel=1e-9)
    assert run["pendulum_overshoot"] == pytest.approx(max(0.0, -phi.min()), rel=1e-9)
    assert run["peak_voltage"] == pytest.approx(np.max(np.abs(df["u"])), rel=1e-9)
    # 2 % settling: after it both signals stay within 2 % of their largest excursion
    ts = run["settling_time"]
    late = t >= ts
    assert np.all(np.abs(th1[late]) <= 0.02 * np.max(np.abs(th1)))
    assert np.all(np.abs(phi[late]) <= 0.02 * np.max(np.abs(phi)))
    just_before = np.isclose(t, ts - 1 / 500)
    assert just_before.sum() == 1
    assert np.any(np.abs(th1[just_before]) > 0.02 * np.max(np.abs(th1))) or np.any(
        np.abs(phi[just_before]) > 0.02 * np.max(np.abs(phi))
    )


def test_evaluate_small_tilts_are_linear(K_moderate, params):
    # in the linear regime every figure scales with the tilt and the settling time does not
    ev = design.evaluate(params, K_moderate, input="torque", tilts=[0.001, 0.002])
    a, b = ev.runs.iloc[0], ev.runs.iloc[1]
    assert b["settling_time"] == pytest.approx(a["settling_time"], abs=2 / 500)
    for col in ("arm_peak", "arm_overshoot", "pendulum_overshoot", "peak_voltage"):
        assert b[col] == pytest.approx(2 * a[col], rel=1e-3)


def test_evaluate_warns_at_the_rig_limits(AB, params):
    A, B = AB
    fast = design.place(A, B, design.poles_from_specs([0.7, 0.7], [20.0, 60.0]))
    ev = design.evaluate(params, fast, input="torque", tilts=[0.05, 0.2])
    kinds = {w.split(":")[0] for w in ev.warnings}
    assert {"saturation", "bandwidth"} <= kinds
    assert ev.runs["saturation_time"].iloc[1] > 0
    assert ev.runs["peak_voltage"].iloc[1] > design.RIG_U_MAX
    assert np.max(np.abs(ev.response.u)) <= design.RIG_U_MAX  # applied voltage is clipped
    # a smaller amplifier saturates where the rig's does not
    slow = design.place(A, B, [-5.0] * 4)
    assert design.evaluate(params, slow, input="torque", tilts=[0.1]).warnings == ()
    low = design.evaluate(params, slow, input="torque", tilts=[0.1], u_max=0.5)
    assert low.runs["saturation_time"].iloc[0] > 0
    assert any(w.startswith("saturation") for w in low.warnings)


def test_evaluate_unstable_design(K_moderate, params):
    bad = K_moderate.copy()
    bad[0, 0] = -bad[0, 0]  # Kp1 with the "natural" sign: unstable (see rig_gains)
    ev = design.evaluate(params, bad, input="torque", tilts=[0.05])
    assert not ev.stable and not ev.stabilizes
    assert ev.warnings[0].startswith("unstable design")
    assert math.isnan(ev.runs["settling_time"].iloc[0])


def test_closed_loop_metrics_on_a_known_signal():
    t = np.arange(0, 2.001, 0.01)
    x = np.zeros((t.size, 4))
    x[:, 0] = np.where(t < 1.0, -0.5 * np.sin(np.pi * t), 0.1 * np.sin(np.pi * (t - 1))) * (t < 2)
    x[:, 1] = np.pi + 0.2 * np.exp(-5 * t) * np.cos(6 * t)
    u = np.where(t < 0.05, 12.0, 1.0)
    m = design.closed_loop_metrics(t, x, u, u_max=10.0, phi0=0.2)
    assert m["stabilized"]
    assert m["arm_peak"] == pytest.approx(0.5)
    assert m["arm_overshoot"] == pytest.approx(0.1, rel=1e-3)
    phi = 0.2 * np.exp(-5 * t) * np.cos(6 * t)
    assert m["pendulum_overshoot"] == pytest.approx(-phi.min())
    assert m["peak_voltage"] == 12.0
    assert m["saturation_time"] == pytest.approx(0.05)
    x[-1, 3] = 1.0  # still moving at the end: not stabilized
    assert not design.closed_loop_metrics(t, x, u, u_max=10.0, phi0=0.2)["stabilized"]


def test_rig_limits_match_the_simulated_rig():
    from labkit.rig.sim import SIM_OPTIONS

    assert SIM_OPTIONS["u_max"][1] == design.RIG_U_MAX
    assert SIM_OPTIONS["rate"][1] == design.RIG_RATE
    assert SIM_OPTIONS["velocity_filter"][1] == design.RIG_BANDWIDTH


def test_region_of_attraction_map(K_moderate, params):
    phi = np.linspace(-1.2, 1.2, 9)
    phi_dot = np.linspace(-6.0, 6.0, 5)
    roa = design.region_of_attraction(params, K_moderate, input="torque", phi=phi,
                                      phi_dot=phi_dot, theta1=(0.0, 0.5), t_final=3.0,
                                      tilt_resolution=0.01)
    assert roa.recovered.shape == (2, 5, 9)
    # the model and the saturated linear law are odd: x -> -x maps runs onto runs
    np.testing.assert_array_equal(roa.recovered[0], roa.recovered[0][::-1, ::-1])
    assert roa.recovered[0, 2, 4]  # upright at rest
    assert not roa.recovered[0, 2, 0]  # from 1.2 rad (69 deg) with 10 V: it falls
    # max_tilt is where the scan first fails; the evaluation agrees on both sides of it
    ok = design.evaluate(params, K_moderate, input="torque", tilts=[roa.max_tilt], t_final=3.0)
    bad = design.evaluate(params, K_moderate, input="torque", tilts=[roa.max_tilt + 0.01],
                          t_final=3.0)
    assert ok.stabilizes and not bad.stabilizes
    assert 0.2 < roa.max_tilt < 1.2
    # a fast design is limited by the amplifier: a stronger one recovers larger tilts
    A, B = linearize(params, "up")
    fast = design.place(A, B, design.poles_from_specs([0.7, 0.7], [10.0, 40.0]))
    tilts = {
        u_max: design.region_of_attraction(params, fast, input="torque", phi=[0.0],
                                           phi_dot=[0.0], t_final=3.0, u_max=u_max,
                                           tilt_resolution=0.01).max_tilt
        for u_max in (5.0, 10.0, 30.0)
    }
    assert tilts[5.0] < tilts[10.0] < tilts[30.0]


def test_region_of_attraction_bad_grid(K_moderate, params):
    with pytest.raises(ValueError, match="strictly increasing"):
        design.region_of_attraction(params, K_moderate, input="torque", phi=[0.1, 0.0])


def _identified(params, rel):
    from uncertainties import correlated_values

    std = np.array([params.m1, params.b1, params.Km]) * rel
    corr = np.array([[1.0, 0.3, 0.9], [0.3, 1.0, 0.2], [0.9, 0.2, 1.0]])
    cov = corr * np.outer(std, std)
    m1, b1, Km = correlated_values([params.m1, params.b1, params.Km], cov)
    return {"m1": m1, "b1": b1, "Km": Km}, cov


def test_robustness_draws_follow_the_covariance(K_moderate, params):
    unc, cov = _identified(params, np.array([0.02, 0.1, 0.02]))
    rob = design.robustness(params, K_moderate, unc, input="torque", n=3000, seed=1, tilt=None)
    draws = rob.draws[["m1", "b1", "Km"]].to_numpy()
    np.testing.assert_allclose(np.cov(draws.T), cov, rtol=0.1, atol=0.05 * np.abs(cov).max())
    assert rob.fraction_stable == 1.0 and rob.recovered is None
    # each draw's poles are those of its own linearization with the fixed voltage gains
    K_u = K_moderate / params.Km
    for i in (0, 17, 2999):
        pi = params.with_(**{k: float(v) for k, v in rob.draws.iloc[i].items()})
        A, B = linearize(pi, "up", input="voltage")
        np.testing.assert_allclose(np.sort_complex(rob.poles[i]),
                                   design.closed_loop_poles(A, B, K_u), rtol=1e-9)
    np.testing.assert_allclose(rob.spread["nominal_real"], rob.nominal_poles.real)
    assert np.all(rob.spread["real_std"] > 0)


def test_robustness_is_seeded_and_exact_without_uncertainty(K_moderate, params):
    unc, _ = _identified(params, np.array([0.05, 0.3, 0.05]))
    a = design.robustness(params, K_moderate, unc, input="torque", n=50, seed=3, tilt=0.1)
    b = design.robustness(params, K_moderate, unc, input="torque", n=50, seed=3, tilt=0.1)
    np.testing.assert_array_equal(a.poles, b.poles)
    np.testing.assert_array_equal(a.recovered, b.recovered)
    zero = design.robustness(params, K_moderate, (["m1"], [[0.0]]), input="torque", n=5,
                             tilt=0.1)
    np.testing.assert_allclose(zero.poles, np.tile(zero.nominal_poles, (5, 1)))
    assert zero.fraction_stable == 1.0 and zero.fraction_recovered == 1.0


def test_robustness_finds_fragile_designs(AB, params):
    # a barely stabilizing design: slow poles near the origin; a 30 % Km uncertainty breaks it
    A, B = AB
    K = design.place(A, B, [-0.3, -0.4, -14.0, -15.0])
    rob = design.robustness(params, K, {"Km": 0.3 * params.Km, "m1": 0.1 * params.m1},
                            input="torque", n=400, seed=0, tilt=None)
    assert 0.0 < rob.fraction_stable < 1.0
    assert rob.worst_real > 0
    np.testing.assert_array_equal(rob.stable, np.all(rob.poles.real < 0, axis=1))


def test_robustness_bad_input(K_moderate, params):
    with pytest.raises(ValueError, match="fields of PendulumParams"):
        design.robustness(params, K_moderate, {"mass": 0.1}, input="torque")
    with pytest.raises(ValueError, match="positive semidefinite"):
        design.robustness(params, K_moderate, (["m1", "Km"], [[1.0, 2.0], [2.0, 1.0]]),
                          input="torque")
    with pytest.raises(ValueError, match=r"\(2, 2\)"):
        design.robustness(params, K_moderate, (["m1", "Km"], [[1.0]]), input="torque")
    clipped = design.robustness(params, K_moderate, {"b1": 2 * params.b1}, input="torque",
                                n=200, tilt=None)
    assert clipped.clipped > 0 and clipped.draws["b1"].min() == 0.0


def test_robustness_takes_the_identified_parameter_set(K_moderate, params):
    # datasets.Identified.ufloats(): correlated m1, b1, Km, independent others, and g as a
    # plain number (uncertainties returns a float for a zero standard deviation)
    from uncertainties import ufloat

    unc, cov = _identified(params, np.array([0.01, 0.1, 0.01]))
    unc |= {"l2": ufloat(params.l2, 1e-4), "g": params.g}
    rob = design.robustness(params, K_moderate, unc, input="torque", n=500, seed=2, tilt=None)
    assert np.all(rob.draws["g"] == params.g)
    assert rob.draws["l2"].std() == pytest.approx(1e-4, rel=0.15)
    np.testing.assert_allclose(np.corrcoef(rob.draws[["m1", "Km"]].to_numpy().T)[0, 1], 0.9,
                               atol=0.05)



# --------------------------------------------------------------------------------------------
# review_03: voltages up to the fall, and the direction of the saturation advice


@pytest.fixture(scope="module")
def class_rig_up():
    from labkit import datasets

    p = datasets.load_identified().params
    return p, *linearize(p, "up", input="voltage")


def test_evaluate_reports_a_fallen_run_up_to_the_fall(class_rig_up):
    p, A, B = class_rig_up
    K = design.place(A, B, [-1.0] * 4)  # too slow: the arm runs away and the pendulum falls
    ev = design.evaluate(p, K, input="voltage", tilts=[0.1])
    run = ev.runs.iloc[0]
    assert not run["stabilized"]
    phi = np.abs(wrap_angle(ev.response.x[0, :, 1] - np.pi))
    k = int(np.argmax(phi >= np.pi / 2))  # the first sample past the horizontal
    assert run["fall_time"] == pytest.approx(ev.response.t[k])
    assert run["peak_voltage"] == pytest.approx(np.max(np.abs(ev.u_demand[0, :k])))
    assert run["peak_voltage"] < np.max(np.abs(ev.u_demand[0]))  # the fallen tail is excluded
    assert run["arm_peak"] == pytest.approx(np.max(np.abs(ev.response.x[0, :k, 0])))
    assert run["arm_peak"] < 10.0  # not the hundreds of rad the arm runs off to afterwards
    assert run["initial_voltage"] == pytest.approx(abs(K[0, 1]) * 0.1)  # |Kp2 phi0|
    assert run["saturation_start"] < run["fall_time"]
    assert any("falls after 0.78 s" in w for w in ev.warnings)


def test_saturation_warning_points_the_right_way(class_rig_up):
    p, A, B = class_rig_up
    cases = (
        ([-1.0] * 4, 0.1, "slow", "poles are too slow"),
        ([-15.0] * 4, 0.1, "fast", "poles are too fast"),
        (design.poles_from_specs([0.7, 0.1], [6.0, 12.0]), 0.2, "damping", "lightly damped"),
        (design.poles_from_specs([0.7, 0.9], [6.0, 12.0]), 0.4, "fast", "at release"),
    )
    for poles, tilt, kind, words in cases:
        ev = design.evaluate(p, design.place(A, B, poles), input="voltage", tilts=[tilt])
        assert design.saturation_cause(ev.runs.iloc[0], ev.poles, u_max=10.0)[0] == kind
        sat = [w for w in ev.warnings if w.startswith("saturation")]
        assert len(sat) == 1 and words in sat[0], ev.warnings
        if kind != "fast":
            assert "slower poles" not in sat[0]
    run = {"initial_voltage": 4.0, "saturation_start": 0.5, "arm_at_saturation": 0.3,
           "arm_peak": 0.3}
    assert design.saturation_cause(run, [-5.0] * 4, u_max=10.0)[0] == "tilt"


def test_design_figures_stop_at_the_fall_and_mark_the_from_rest_tilt(class_rig_up):
    from matplotlib.figure import Figure

    from labkit import plots

    p, A, B = class_rig_up
    K = design.place(A, B, design.poles_from_specs([0.7, 0.7], [10.0, 40.0]))  # design C
    ev = design.evaluate(p, K, input="voltage", tilts=[0.1, 0.2])
    fig = Figure()
    axes = plots.response_axes(fig)
    lines = plots.evaluation_response(axes, ev, demand=True)
    fall = ev.runs["fall_time"].iloc[1]
    assert np.isnan(ev.runs["fall_time"].iloc[0]) and "fall" not in lines[0]
    assert lines[1]["arm"].get_xdata().max() <= fall  # not the -470 rad afterwards
    assert np.max(np.abs(lines[1]["arm"].get_ydata())) < 5.0
    assert "falls at" in lines[1]["arm"].get_label() and len(lines[1]["fall"]) == 3
    roa = design.region_of_attraction(p, K, input="voltage", phi=np.linspace(-0.4, 0.4, 5),
                                      phi_dot=np.linspace(-2.0, 2.0, 3), t_final=1.0)
    art = plots.region_of_attraction(fig.add_subplot(), roa)
    (mark,) = art["max_tilt"]
    np.testing.assert_allclose(mark.get_ydata(), [0.0, 0.0])  # on phi_dot = 0 only
    np.testing.assert_allclose(mark.get_xdata(), [-roa.max_tilt, roa.max_tilt])


# --------------------------------------------------------------------------------------------
# the double pendulum through the seam (issue 13): the same evaluation, system=DOUBLE

P2 = double_rig.equivalent_params()
TILT2 = math.radians(2.5)


@pytest.fixture(scope="module")
def K2():
    return double_design.lqr(P2).K[0]


def test_region_of_attraction_over_two_named_states(K2):
    grid = np.radians([-30.0, -2.0, 0.0, 2.0, 30.0])
    roa = closedloop.region_of_attraction(P2, K2, input="voltage", system=DOUBLE,
                                          grid={"theta2": grid, "theta3": grid[1:4]},
                                          tilt_resolution=math.radians(1.0))
    assert roa.axes == ("theta2", "theta3") and roa.about == "up-up"
    assert roa.recovered.shape == (3, 5)  # rows theta3, columns theta2
    np.testing.assert_array_equal(roa.values("theta3"), grid[1:4])
    np.testing.assert_array_equal(roa.phi, grid)  # the tilted state is theta2
    assert roa.recovered[1, 2] and roa.recovered[1, 3] and roa.recovered[0, 1]
    assert not roa.recovered[1, 0] and not roa.recovered[2, 4]
    # x -> -x maps runs onto runs
    np.testing.assert_array_equal(roa.recovered, roa.recovered[::-1, ::-1])
    assert roa.peak_voltage.max() == pytest.approx(10.0)  # the clamp, from 30 degrees
    assert roa.label("theta2") == "theta2 - pi (rad)" and roa.label("theta3") == "theta3 (rad)"
    with pytest.raises(AttributeError, match="does not vary the tilt's rate"):
        roa.phi_dot  # noqa: B018
    with pytest.raises(ValueError, match="'theta1' is not one"):
        roa.values("theta1")
    # max_tilt from the scan along theta2: the run there balances, one step further not
    assert math.radians(2.0) <= roa.max_tilt < math.radians(30.0)
    x0 = double_design.tilted_state(roa.max_tilt)
    assert closedloop.recovered(closedloop.run(P2, K2, x0, input="voltage", system=DOUBLE),
                                system=DOUBLE)
    x1 = double_design.tilted_state(roa.max_tilt + math.radians(1.0))
    assert not closedloop.recovered(closedloop.run(P2, K2, x1, input="voltage", system=DOUBLE),
                                    system=DOUBLE)


def test_max_tilt_scans_until_the_first_failure(K_moderate, params):
    # the scan stops at the first batch with a failure; its answer is the full scan's
    step = 0.01
    tilts = np.arange(step, math.pi / 2, step)
    full = closedloop.region_of_attraction(params, K_moderate, input="torque", t_final=2.0,
                                           grid={"theta2": tilts}, tilt_resolution=0.5)
    first = int(np.argmin(full.recovered))
    assert 0 < first and not full.recovered[first]
    got = closedloop.max_tilt(params, K_moderate, input="torque", t_final=2.0,
                              tilt_resolution=step)
    assert got == tilts[first - 1]
    # the direction is scaled to a largest component of 1
    assert closedloop.max_tilt(params, K_moderate, input="torque", t_final=2.0,
                               tilt_resolution=step, direction={"theta2": 3.0}) == got


def test_max_tilt_of_the_double_depends_on_the_direction(K2):
    kw = dict(input="voltage", system=DOUBLE, tilt_resolution=math.radians(1.0))
    alike = closedloop.max_tilt(P2, K2, **kw)
    folded = closedloop.max_tilt(P2, K2, direction={"theta2": 1.0, "theta3": 1.0}, **kw)
    # folding the second link against the first is the fast unstable mode: far less room
    assert math.radians(1.0) <= folded < alike
    x0 = double_design.tilted_state(folded, folded)
    assert closedloop.recovered(closedloop.run(P2, K2, x0, input="voltage", system=DOUBLE),
                                system=DOUBLE)


def test_region_of_attraction_refuses_bad_grids_and_directions(K2, K_moderate, params):
    kw = dict(input="voltage", system=DOUBLE)
    with pytest.raises(ValueError, match=r"each key of grid must name a state of the double "
                                         r"rotary pendulum \(theta1, theta2, theta3, "):
        closedloop.region_of_attraction(P2, K2, grid={"phi2": [0.0]}, **kw)
    with pytest.raises(ValueError, match="strictly increasing"):
        closedloop.region_of_attraction(P2, K2, grid={"theta3": [0.1, 0.0]}, **kw)
    with pytest.raises(ValueError, match="non-empty dict"):
        closedloop.region_of_attraction(P2, K2, grid={}, **kw)
    with pytest.raises(ValueError, match="not both"):
        closedloop.region_of_attraction(params, K_moderate, input="torque", phi=[0.1],
                                        grid={"theta2": [0.1]})
    big = np.linspace(-1.0, 1.0, 400)
    with pytest.raises(ValueError, match=r"theta3 x theta2 has 400 x 400 = 160000"):
        closedloop.region_of_attraction(P2, K2, grid={"theta2": big, "theta3": big}, **kw)
    with pytest.raises(ValueError, match=r"must name a coordinate .*theta1, theta2, theta3\)"):
        closedloop.max_tilt(P2, K2, direction={"theta2_dot": 1.0}, **kw)
    with pytest.raises(ValueError, match="nonzero component"):
        closedloop.max_tilt(P2, K2, direction={"theta2": 0.0}, **kw)
    with pytest.raises(ValueError, match=r"direction\['theta3'\]"):
        closedloop.max_tilt(P2, K2, direction={"theta3": "1"}, **kw)


def test_run_is_the_engine_at_the_rigs_rate_and_clamp(K2):
    x0 = double_design.tilted_state(TILT2, TILT2)
    df = closedloop.run(P2, K2, x0, input="voltage", system=DOUBLE)
    ref = simulate_plant(double.plant(P2), x0, 5.0, double.feedback(K2), rate=500.0,
                         u_max=10.0)
    assert df.equals(ref)
    named = closedloop.run(P2, dict(zip(double.GAIN_NAMES, K2, strict=True)), x0,
                           system=DOUBLE)
    assert named.equals(df)
    tight = closedloop.run(P2, K2, x0, 1.0, input="voltage", u_max=2.0, system=DOUBLE)
    assert tight["u"].abs().max() == pytest.approx(2.0)
    free = closedloop.run(P2, K2, x0, 1.0, input="voltage", u_max=None, system=DOUBLE)
    assert free["u"].abs().max() > 2.0
    with pytest.raises(ValueError, match="input="):
        closedloop.run(P2, K2, x0, system=DOUBLE)
    with pytest.raises(TypeError, match="DoublePendulumParams"):
        closedloop.run(P2.single(), K2, x0, input="voltage", system=DOUBLE)


def test_recovered_is_the_one_criterion(K_moderate, params):
    up = np.tile(double.equilibrium(), (10, 1))
    assert closedloop.recovered(up, system=DOUBLE) is True
    fallen = up.copy()
    fallen[5, 2] = math.pi / 2  # the second link reached the horizontal once
    assert not closedloop.recovered(fallen, system=DOUBLE)
    late = up.copy()
    late[-1, 4] = 0.3  # still swinging at the end
    assert not closedloop.recovered(late, system=DOUBLE)
    nan = up.copy()
    nan[-1, 0] = np.nan
    assert not closedloop.recovered(nan, system=DOUBLE)
    batch = closedloop.recovered(np.stack([up, fallen, late]), system=DOUBLE)
    assert batch.tolist() == [True, False, False]
    # the single pendulum's evaluation says the same as recovered on its runs
    ev = design.evaluate(params, K_moderate, input="torque", tilts=[0.2, 1.2], t_final=3.0)
    got = closedloop.recovered(ev.response.x)
    assert got.tolist() == ev.runs["stabilized"].tolist() == [True, False]
    assert closedloop.recovered(ev.response.frame(0)) is True
    with pytest.raises(ValueError, match=r"no column\(s\) \['theta3'"):
        closedloop.recovered(ev.response.frame(0), system=DOUBLE)
    with pytest.raises(ValueError, match=r"shape \(m, 6\)"):
        closedloop.recovered(np.zeros((5, 4)), system=DOUBLE)


def test_robustness_of_the_double_is_seeded_and_sees_a_wrong_model(K2):
    kw = dict(input="voltage", n=8, tilt=TILT2, system=DOUBLE)
    a = closedloop.robustness(P2, K2, {"m1": 0.002, "l2": 0.002}, seed=1, **kw)
    b = closedloop.robustness(P2, K2, {"m1": 0.002, "l2": 0.002}, seed=1, **kw)
    assert a.draws.equals(b.draws) and a.recovered.all() and a.stable.all()
    # a badly wrong second link: the gain designed for 0.13 m is far off for another length
    bad = closedloop.robustness(P2, K2, {"l3": 0.05}, seed=2, **kw)
    assert not bad.recovered.all()
    with pytest.raises(ValueError, match="fields of DoublePendulumParams .*m9"):
        closedloop.robustness(P2, K2, {"m9": 1.0}, **kw)


def test_the_map_figure_is_labelled_from_the_system(K2):
    from matplotlib.figure import Figure

    grid = np.radians([-4.0, 0.0, 4.0])
    roa = closedloop.region_of_attraction(P2, K2, input="voltage", system=DOUBLE, t_final=1.0,
                                          grid={"theta2": grid, "theta3": grid},
                                          direction={"theta2": 1.0, "theta3": 1.0},
                                          tilt_resolution=math.radians(1.0))
    ax = Figure().add_subplot()
    art = plots.region_of_attraction(ax, roa)
    assert ax.get_xlabel() == "initial theta2 - pi (rad)"
    assert ax.get_ylabel() == "initial theta3 (rad)"
    (mark,) = art["max_tilt"]  # along the direction: both axes
    np.testing.assert_allclose(mark.get_xdata(), [-roa.max_tilt, roa.max_tilt])
    np.testing.assert_allclose(mark.get_ydata(), [-roa.max_tilt, roa.max_tilt])
    with pytest.raises(ValueError, match="it has none"):
        plots.region_of_attraction(ax, roa, index=1)
    line = closedloop.region_of_attraction(P2, K2, input="voltage", system=DOUBLE,
                                           t_final=1.0, grid={"theta3": grid},
                                           tilt_resolution=math.radians(1.0))
    with pytest.raises(ValueError, match="a picture needs two axes"):
        plots.region_of_attraction(ax, line)
    # a map over three states: the further axis by index, named in the title
    three = closedloop.region_of_attraction(P2, K2, input="voltage", system=DOUBLE,
                                            t_final=1.0, tilt_resolution=math.radians(1.0),
                                            grid={"theta2": grid, "theta3": grid,
                                                  "theta1": [0.0, 0.5]})
    assert three.recovered.shape == (2, 3, 3)
    art = plots.region_of_attraction(ax, three, index=1)
    np.testing.assert_array_equal(art["mesh"].get_array().reshape(3, 3),
                                  three.recovered[1].astype(float))
    assert "theta1 (rad): 0.5" in ax.get_title() and art["max_tilt"] == []  # not from rest
    assert len(plots.region_of_attraction(ax, three, index=0)["max_tilt"]) == 1
    with pytest.raises(ValueError, match=r"theta1: 0\.\.1"):
        plots.region_of_attraction(ax, three, index=2)

"""labkit.checks for notebook 02's Exercises 2 and 3: the student's own equations of motion,
their integration next to the down linearization, and what each modelled effect is worth.

Each wrong answer is a student function written here the way a student slips (u taken as a
torque, gravity's sign, C alone, ...), and the check must name that slip.
"""

import numpy as np
import pandas as pd
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from labkit import checks, model
from labkit.params import example_params

P = example_params()
A_V, B_V = model.linearize(P, "down", input="voltage")


def fails(check, *args, match, **kwargs):
    with pytest.raises(checks.AnswerError, match=match):
        check(*args, **kwargs)


def student_f(*, gain=None, gravity=1.0, damping=True, coriolis="C @ dq", solve=True):
    """A student's f(x, u) from labkit's M, C, N, with one slip switched on."""
    def f(x, u):
        q, dq = x[:2], x[2:]
        M = model.mass_matrix(P, q)
        C = model.coriolis_matrix(P, q, dq)
        b1, b2 = (P.b1, P.b2) if damping else (0.0, 0.0)
        N = np.array([b1 * dq[0], b2 * dq[1] + gravity * P.g * P.l2 * P.m2 * np.sin(q[1])])
        Cdq = {"C @ dq": C @ dq, "none": 0.0, "alone": C @ np.ones(2)}[coriolis]
        rhs = np.array([(P.Km if gain is None else gain) * u, 0.0]) - Cdq - N
        return np.concatenate([dq, np.linalg.solve(M, rhs) if solve else rhs])
    return f


def test_equations_of_motion_right_and_unanswered():
    assert checks.equations_of_motion(student_f(), P)
    assert checks.equations_of_motion(lambda x, u: model.dynamics(P, x, P.Km * u), P)

    def stub(x, u):  # the student notebook's function before it is written
        x_dot = ...
        return x_dot

    for answer in (..., None, stub):
        result = checks.equations_of_motion(answer, P)
        assert not result and result.status == "unanswered"


@pytest.mark.parametrize(("slip", "match"), [
    ({"gain": 1.0}, "treats u as a torque.*tau = Km u"),
    ({"gravity": -1.0}, "gravity term has the wrong sign"),
    ({"damping": False}, "damping is missing"),
    ({"coriolis": "alone"}, "not C alone"),
    ({"coriolis": "none"}, "C\\(theta, theta_dot\\) theta_dot is missing"),
    ({"solve": False}, "leave M out"),
])
def test_equations_of_motion_names_the_slip(slip, match):
    fails(checks.equations_of_motion, student_f(**slip), P, match=match)


def test_equations_of_motion_shapes_order_and_errors():
    good = student_f()
    fails(checks.equations_of_motion, lambda x, u: good(x, u)[2:], P,
          match="only the accelerations")
    fails(checks.equations_of_motion, lambda x, u: np.r_[good(x, u)[2:], x[2:]], P,
          match="wrong order")
    fails(checks.equations_of_motion, lambda x, u: np.r_[x[:2], good(x, u)[2:]], P,
          match="first two entries of x_dot must be the rates")
    fails(checks.equations_of_motion, lambda x, u: 1 / 0, P,
          match="raised ZeroDivisionError at x = ")
    fails(checks.equations_of_motion, "f(x, u)", P, match="must be a function")
    # an error that is none of the known slips names the entry and the state
    fails(checks.equations_of_motion, lambda x, u: good(x, u) * [1, 1, 1, 1.01], P,
          match="theta2_ddot wrong at x = ")


def student_simulate(*, law=-1.0, transpose=False, rtol=1e-3, swap=False, linear_B=B_V,
                     feedback=True):
    """A student's simulate_mine(x0, Kp1, t), with one slip switched on."""
    f = student_f()

    def simulate(x0, Kp1, t):
        sol = solve_ivp(lambda _t, x: f(x, law * Kp1 * x[0]), (t[0], t[-1]), x0,
                        t_eval=t, rtol=rtol, atol=rtol * 1e-2)
        K = np.array([[Kp1 if feedback else 0.0, 0.0, 0.0, 0.0]])
        step = expm((A_V - linear_B @ K) * (t[1] - t[0]))
        lin = [np.asarray(x0, dtype=float)]
        for _ in t[1:]:
            lin.append(step @ lin[-1])
        out = (sol.y if transpose else sol.y.T, np.array(lin))
        return out[::-1] if swap else out
    return simulate


def test_simulated_response_right_for_both_gains_and_parts():
    # solve_ivp's default tolerance (rtol=1e-3) is good enough
    for x0, kp1 in (([0.0, 0.3, 0.0, 0.0], 0.0), ([0.4, 0.3, 0.0, 0.0], 4.0)):
        assert checks.simulated_response(student_simulate(), P, x0=x0, Kp1=kp1)
    # a slip in one response costs only that part
    bad_linear = student_simulate(linear_B=B_V / P.Km)
    assert checks.simulated_response(bad_linear, P, x0=[0.4, 0.3, 0, 0], Kp1=2.0,
                                     part="nonlinear")
    assert not checks.answered(checks.simulated_response, bad_linear, P, x0=[0.4, 0.3, 0, 0],
                               Kp1=2.0, part="linear")


def test_simulated_response_unanswered():
    def stub(x0, Kp1, t):
        nonlinear = ...
        linear = ...
        return nonlinear, linear

    for args in ((stub, [0, 0.3, 0, 0], 0.0), (student_simulate(), ..., 0.0),
                 (student_simulate(), [0, 0.3, 0, 0], ...), (..., [0, 0.3, 0, 0], 0.0)):
        result = checks.simulated_response(args[0], P, x0=args[1], Kp1=args[2])
        assert not result and result.status == "unanswered"


@pytest.mark.parametrize(("slip", "part", "match"), [
    ({"transpose": True}, "nonlinear", "shape \\(4, 301\\).*sol.y.T"),
    ({"law": 0.0}, "nonlinear", "PD law is missing"),
    ({"law": -P.Km}, "nonlinear", "Km is applied twice"),
    ({"swap": True}, "nonlinear", "is the linear model's"),
    ({"linear_B": B_V / P.Km}, "linear", "input matrix is for the torque"),
    ({"feedback": False}, "linear", "PD law is missing"),
    ({"rtol": 0.05}, "nonlinear", "loose solver tolerance|differs from the model's"),
])
def test_simulated_response_names_the_slip(slip, part, match):
    fails(checks.simulated_response, student_simulate(**slip), P, x0=[0.4, 0.3, 0.0, 0.0],
          Kp1=4.0, part=part, match=match)


def test_simulated_response_catches_a_slip_in_the_other_gain():
    # the student's own start has the controller off: the check still tries the law
    fails(checks.simulated_response, student_simulate(law=0.0), P, x0=[0.0, 0.3, 0, 0],
          Kp1=0.0, part="nonlinear", match="PD law is missing")


def test_simulated_response_bad_inputs():
    good = student_simulate()
    fails(checks.simulated_response, good, P, x0=[0, 20.0, 0, 0], Kp1=0.0, match="degrees")
    fails(checks.simulated_response, good, P, x0=[0, 0.3, 0], Kp1=0.0, match="x0_mine")
    fails(checks.simulated_response, good, P, x0=[0, 0.3, 0, 0], Kp1=-2.0,
          match="Kp1_mine must be >= 0")
    fails(checks.simulated_response, good, P, x0=[0, 0.3, 0, 0], Kp1=0.0, part="all",
          match="part must be one of")
    fails(checks.simulated_response, lambda x0, k, t: t, P, x0=[0, 0.3, 0, 0], Kp1=0.0,
          match="must return two arrays")
    fails(checks.simulated_response, lambda x0, k, t: (np.zeros((t.size // 2, 4)),) * 2, P,
          x0=[0, 0.3, 0, 0], Kp1=0.0, match="stop early")
    fails(checks.simulated_response, lambda x0, k, t: (np.zeros((t.size, 4)),) * 2, P,
          x0=[0, 0.3, 0, 0], Kp1=0.0, match="does not start at x0")


RUNS = ["small", "large", "pushed"]
FULL = pd.Series([97.0, 95.0, 91.0], index=RUNS)
WITHOUT = pd.DataFrame({"inertia": [75.0, 66.0, 77.0], "delay": [97.0, 95.5, 90.0]},
                       index=RUNS)


def test_discrepancy_gains():
    drop = {"inertia": float(np.mean(FULL - WITHOUT["inertia"])),
            "delay": float(np.mean(FULL - WITHOUT["delay"]))}
    assert checks.discrepancy_gains(drop, FULL, WITHOUT)
    assert not checks.discrepancy_gains(..., FULL, WITHOUT)
    assert not checks.discrepancy_gains({"inertia": ..., "delay": ...}, FULL, WITHOUT)
    fails(checks.discrepancy_gains, {k: -v for k, v in drop.items()}, FULL, WITHOUT,
          match="wrong sign")
    fails(checks.discrepancy_gains, {k: 3 * v for k, v in drop.items()}, FULL, WITHOUT,
          match="sums over the 3 runs")
    fails(checks.discrepancy_gains, {"inertia": drop["inertia"]}, FULL, WITHOUT,
          match="missing 'delay'")
    fails(checks.discrepancy_gains, {**drop, "delay": 0.0}, FULL, WITHOUT,
          match="gains\\['delay'\\] is wrong")
    fails(checks.discrepancy_gains, drop, FULL.iloc[::-1], WITHOUT, match="same runs")
    fails(checks.discrepancy_gains, drop, FULL.to_list(), WITHOUT, match="Series of fits")
    fails(checks.discrepancy_gains, drop, FULL, WITHOUT.to_dict(), match="DataFrame")

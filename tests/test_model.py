"""The point-mass model (handout eq. (8)-(16), (25)) and its invariants."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from labkit import example_params, model
from labkit.params import PendulumParams

P = example_params()
RNG = np.random.default_rng(7)
STATES = np.column_stack(
    [
        RNG.uniform(-3, 3, 20),
        RNG.uniform(-np.pi, np.pi, 20),
        RNG.normal(0, 3, 20),
        RNG.normal(0, 5, 20),
    ]
)


def numerical_jacobian(p, x0, h=1e-6):
    """Central differences of model.dynamics in x and in tau."""
    A = np.column_stack(
        [
            (model.dynamics(p, x0 + h * e) - model.dynamics(p, x0 - h * e)) / (2 * h)
            for e in np.eye(4)
        ]
    )
    B = (model.dynamics(p, x0, h) - model.dynamics(p, x0, -h)) / (2 * h)
    return A, B[:, None]


@pytest.mark.parametrize("about", ["up", "down"])
def test_linearize_matches_numerical_jacobian(about):
    x0 = np.array([0.0, np.pi if about == "up" else 0.0, 0.0, 0.0])
    A_num, B_num = numerical_jacobian(P, x0)
    A, B = model.linearize(P, about)
    np.testing.assert_allclose(A, A_num, rtol=1e-6, atol=1e-7 * np.abs(A).max())
    np.testing.assert_allclose(B, B_num, rtol=1e-8)


def test_linearize_up_is_handout_eq_16():
    m1, m2, l1, l2, b1, b2, g = P.m1, P.m2, P.l1, P.l2, P.b1, P.b2, P.g
    A16 = np.array(
        [
            [0, 0, 1, 0],
            [0, 0, 0, 1],
            [0, g * m2 / (l1 * m1), -b1 / (l1**2 * m1), -b2 / (l1 * l2 * m1)],
            [
                0,
                g * (m1 + m2) / (l2 * m1),
                -b1 / (l1 * l2 * m1),
                -b2 * (m1 + m2) / (l2**2 * m1 * m2),
            ],
        ]
    )
    B16 = np.array([[0], [0], [1 / (l1**2 * m1)], [1 / (l1 * l2 * m1)]])
    A, B = model.linearize(P, "up")
    np.testing.assert_allclose(A, A16, rtol=1e-14)
    np.testing.assert_allclose(B, B16, rtol=1e-14)


def test_voltage_input_scales_B_by_Km():
    for about in ("up", "down"):
        A_t, B_t = model.linearize(P, about, input="torque")
        A_u, B_u = model.linearize(P, about, input="voltage")
        np.testing.assert_array_equal(A_t, A_u)
        np.testing.assert_allclose(B_u, P.Km * B_t, rtol=1e-15)


def test_sign_checks_of_the_guide():
    A, B = model.linearize(P, "up")
    assert A[3, 1] > 0 and B[2, 0] > 0
    assert np.sign(A[2, 1]) == np.sign(B[3, 0]) == -np.sign(A[2, 3]) == -np.sign(A[3, 2])
    A, B = model.linearize(P, "down")
    assert A[3, 1] < 0
    assert np.sign(A[2, 1]) == np.sign(A[2, 3]) == np.sign(A[3, 2]) == -np.sign(B[3, 0])


def test_open_loop_poles_eq_25_without_damping():
    p = P.with_(b1=0.0, b2=0.0)
    a = np.sqrt(p.g * (p.m1 + p.m2) / (p.l2 * p.m1))
    np.testing.assert_allclose(model.open_loop_poles(p, "up"), [-a, 0, 0, a], atol=1e-9 * a)
    down = model.open_loop_poles(p, "down")
    np.testing.assert_allclose(down.real, 0, atol=1e-9 * a)
    np.testing.assert_allclose(np.sort(np.abs(down.imag)), [0, 0, a, a], rtol=1e-9, atol=1e-9)


def test_dynamics_is_eq_8_solved_with_the_matrices():
    for x in STATES:
        q, dq = x[:2], x[2:]
        tau = 0.02
        rhs = np.array([tau, 0.0]) - model.coriolis_matrix(P, q, dq) @ dq - model.n_vector(P, q, dq)
        qdd = np.linalg.solve(model.mass_matrix(P, q), rhs)
        np.testing.assert_allclose(model.dynamics(P, x, tau)[2:], qdd, rtol=1e-10, atol=1e-12)


def test_mass_matrix_is_eq_9():
    q = np.array([0.4, 1.1])
    s, c = np.sin(q[1]), np.cos(q[1])
    expected = np.array(
        [
            [P.l1**2 * (P.m1 + P.m2) + P.l2**2 * P.m2 * s**2, P.l1 * P.l2 * P.m2 * c],
            [P.l1 * P.l2 * P.m2 * c, P.l2**2 * P.m2],
        ]
    )
    np.testing.assert_allclose(model.mass_matrix(P, q), expected, rtol=1e-15)


def test_dM_dt_minus_2C_is_skew_symmetric():
    h = 1e-6
    for x in STATES:
        q, dq = x[:2], x[2:]
        dM = (model.mass_matrix(P, q + h * dq) - model.mass_matrix(P, q - h * dq)) / (2 * h)
        S = dM - 2 * model.coriolis_matrix(P, q, dq)
        np.testing.assert_allclose(S + S.T, 0, atol=1e-8 * np.abs(S).max() + 1e-15)


def test_batch_is_vectorized_and_equals_single_evaluations():
    taus = RNG.normal(0, 0.05, len(STATES))
    batch = model.dynamics(P, STATES, taus)
    single = np.array([model.dynamics(P, x, t) for x, t in zip(STATES, taus, strict=True)])
    np.testing.assert_allclose(batch, single, rtol=1e-14)
    assert model.mass_matrix(P, STATES[:, :2]).shape == (20, 2, 2)
    assert model.coriolis_matrix(P, STATES[:, :2], STATES[:, 2:]).shape == (20, 2, 2)
    assert model.n_vector(P, STATES[:, :2], STATES[:, 2:]).shape == (20, 2)
    assert model.energy(P, STATES).shape == (20,)


@pytest.mark.parametrize(
    ("x", "tau", "message"),
    [
        (np.zeros(3), 0.0, r"shape \(4,\) or \(n, 4\)"),
        (np.zeros((2, 5)), 0.0, r"shape \(4,\) or \(n, 4\)"),
        (np.zeros(4), np.zeros(2), "one state takes a scalar torque"),
        (np.zeros((3, 4)), np.zeros(2), r"batch of 3 states"),
    ],
)
def test_dynamics_shape_errors(x, tau, message):
    with pytest.raises(ValueError, match=message):
        model.dynamics(P, x, tau)


def test_bad_about_and_input():
    with pytest.raises(ValueError, match="about must be 'up'"):
        model.linearize(P, "sideways")
    with pytest.raises(ValueError, match="input must be 'torque'"):
        model.linearize(P, "up", input="current")


@pytest.mark.parametrize("x0", [[0.0, 2.5, 0.0, 0.0], [0.3, 1.0, 4.0, -6.0]])
def test_energy_and_vertical_momentum_conserved_without_damping(x0):
    p = P.with_(b1=0.0, b2=0.0)
    sol = solve_ivp(
        lambda t, x: model.dynamics(p, x),
        (0, 5),
        x0,
        method="DOP853",
        rtol=1e-11,
        atol=1e-12,
        dense_output=False,
        t_eval=np.linspace(0, 5, 201),
    )
    assert sol.success
    X = sol.y.T
    E = model.energy(p, X)
    L = model.vertical_angular_momentum(p, X)
    scale_E = np.abs(E).max()
    scale_L = max(np.abs(L).max(), p.l1**2 * p.m1 * 1.0)
    assert np.abs(E - E[0]).max() < 1e-8 * scale_E
    assert np.abs(L - L[0]).max() < 1e-8 * scale_L
    # and damping really dissipates: the same start with b1 > 0 loses energy
    sol_d = solve_ivp(lambda t, x: model.dynamics(P, x), (0, 5), x0, rtol=1e-9, atol=1e-12)
    assert model.energy(P, sol_d.y[:, -1]) < E[0] * (1 - 1e-3)


def test_energy_zero_hanging_at_rest_and_max_upright():
    assert model.energy(P, np.zeros(4)) == 0.0
    assert np.isclose(model.energy(P, [0, np.pi, 0, 0]), 2 * P.m2 * P.g * P.l2)


def test_wrap_angle_range():
    a = np.array([-np.pi, np.pi, 3 * np.pi, -3 * np.pi + 1e-9, 0.0, 7.0])
    w = model.wrap_angle(a)
    assert np.all(w > -np.pi) and np.all(w <= np.pi)
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    assert model.wrap_angle(-np.pi) == np.pi


def test_model_uses_every_parameter():
    # a parameter silently ignored by dynamics would pass most tests above
    x = np.array([0.1, 0.7, 0.5, -0.9])
    base = model.dynamics(P, x, 0.01)
    for name in ("m1", "m2", "l1", "l2", "b1", "b2", "g"):
        changed = PendulumParams(**{**P.to_dict(), name: getattr(P, name) * 1.1})
        assert not np.allclose(model.dynamics(changed, x, 0.01), base), name

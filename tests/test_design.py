"""Tests for labkit.design: pole placement, verification, LQR, rig gains, state feedback."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.linalg
import sympy as sp

from labkit import design, example_params
from labkit.design import PlacementError
from labkit.model import dynamics, linearize, wrap_angle
from labkit.simulate import LinearFeedback, simulate


@pytest.fixture(scope="module")
def params():
    return example_params()


@pytest.fixture(scope="module")
def AB(params):
    return linearize(params, "up")


def exact_gain(A, B, poles) -> np.ndarray:
    """Reference K in exact rational arithmetic (SymPy): matching the coefficients of eq. (29),
    ``D_cl = a + K C T`` (Bass-Gura), with A, B and the poles taken as exact binary fractions."""
    n = A.shape[0]
    s = sp.symbols("s")
    As = sp.Matrix(n, n, [sp.Rational(float(v)) for v in A.ravel()])
    Bs = sp.Matrix(n, 1, [sp.Rational(float(v)) for v in B.ravel()])
    a = As.charpoly(s).all_coeffs()
    roots = [sp.Rational(complex(p).real) + sp.I * sp.Rational(complex(p).imag) for p in poles]
    d = sp.Poly(sp.expand(sp.prod([s - r for r in roots])), s).all_coeffs()
    blocks = [Bs]
    for _ in range(n - 1):
        blocks.append(As * blocks[-1])
    T = sp.zeros(n, n)
    for i in range(n):
        for k in range(i + 1):
            T[k, i] = a[i - k]
    rhs = sp.Matrix([sp.expand(d[i + 1] - a[i + 1]) for i in range(n)])
    K = (sp.Matrix.hstack(*blocks) * T).T.LUsolve(rhs)
    return np.array([[float(sp.re(k)) for k in K]])


NEARLY = [-5.0, -5.0 * (1 + 1e-7), -5.0 * (1 + 2e-7), -5.0 * (1 + 3e-7)]
POLE_SETS = {
    "distinct real": ([-5.0, -6.0, -7.0, -8.0], 1),
    "complex pairs": ([-3 + 2j, -3 - 2j, -6 + 1j, -6 - 1j], 1),
    "fast distinct": ([-20.0, -25.0, -30.0, -35.0], 1),
    "all four at -5": ([-5.0] * 4, 4),
    "two pairs repeated": ([-2 + 1j, -2 - 1j, -2 + 1j, -2 - 1j], 2),
    "triple and single": ([-4.0, -4.0, -4.0, -9.0], 3),
    "two double reals": ([-3.0, -3.0, -8.0, -8.0], 2),
    "nearly repeated pair": ([-5.0, -5.0 * (1 + 1e-9), -6.0, -7.0], 2),
    "nearly repeated four": (NEARLY, 4),
}


# --------------------------------------------------------------------------------------------
# place


@pytest.mark.parametrize("name", list(POLE_SETS))
def test_place_handout_example(AB, name):
    A, B = AB
    poles, mult = POLE_SETS[name]
    K = design.place(A, B, poles)
    assert K.shape == (1, 4)
    assert K.dtype == float
    # exact reference (rational arithmetic), independent of any eigenvalue computation
    np.testing.assert_allclose(K, exact_gain(A, B, poles), rtol=1e-11)
    # characteristic polynomial of the closed loop matches the request (relative, eq. (29))
    got = np.linalg.eigvals(A - B @ K)
    want = np.poly(poles).real
    rho = np.max(np.abs(poles))
    scale = np.array([math.comb(4, j) * rho**j for j in range(5)])
    assert np.max(np.abs(np.poly(got).real - want) / scale) < 1e-12
    # the pole sets: a k-fold pole may split like eps**(1/k)
    tol = rho * (1e-10) ** (1 / mult)
    for p in poles:
        assert np.min(np.abs(got - p)) < tol


@pytest.mark.parametrize("name", ["distinct real", "complex pairs", "fast distinct"])
def test_place_agrees_with_python_control_for_distinct_poles(AB, name):
    A, B = AB
    poles, _ = POLE_SETS[name]
    K = design.place(A, B, poles)
    np.testing.assert_allclose(K, control.place(A, B, poles), rtol=1e-9)
    np.testing.assert_allclose(K[0], control.acker(A, B, poles), rtol=1e-9)


def test_place_right_where_scipy_place_poles_is_silently_wrong(AB):
    A, B = AB
    K_scipy = control.place(A, B, NEARLY)  # docs/sources.md: no error, wrong gain
    with pytest.raises(PlacementError, match="miss the request"):
        design.verify_placement(A, B, K_scipy, NEARLY)
    K = design.place(A, B, NEARLY)
    assert np.all(design.closed_loop_poles(A, B, K).real < 0)


def test_place_voltage_input_scales_by_Km(params):
    A, B_tau = linearize(params, "up")
    _, B_u = linearize(params, "up", input="voltage")
    poles = [-4.0, -5.0, -6 + 2j, -6 - 2j]
    np.testing.assert_allclose(
        design.place(A, B_u, poles), design.place(A, B_tau, poles) / params.Km, rtol=1e-12
    )


def test_place_other_sizes_and_1d_B():
    # a double integrator (n = 2), B given as 1-D, and a 6-state chain (n = 6)
    K = design.place([[0, 1], [0, 0]], [0, 1], [-2, -3])
    np.testing.assert_allclose(K, [[6.0, 5.0]], rtol=1e-12)
    A = np.diag(np.ones(5), 1)
    B = np.zeros((6, 1))
    B[-1] = 1.0
    poles = [-1, -2, -3, -1 + 1j, -1 - 1j, -3]
    np.testing.assert_allclose(
        np.poly(A - B @ design.place(A, B, poles)), np.poly(poles).real, atol=1e-9
    )


def test_place_uncontrollable_pair_names_the_mode():
    A = np.array([[0.0, 1, 0, 0], [0, 0, 0, 0], [0, 0, -1.5, 0], [0, 0, 0, 2]])
    B = np.array([[0.0], [1], [0], [1]])  # the mode at -1.5 is not driven
    with pytest.raises(PlacementError, match=r"not controllable.*rank 3 < 4.*-1\.5") as exc:
        design.place(A, B, [-1, -2, -3, -4])
    assert "condition number inf" in str(exc.value)
    with pytest.raises(PlacementError, match="not controllable"):
        design.place(A, np.zeros((4, 1)), [-1, -2, -3, -4])


def test_place_uncontrollable_pendulum_without_coupling(params):
    # a pendulum without its arm coupling (B[3] = 0, A[2, 1] = A[3, 2] = A[2, 3] = 0) cannot be
    # balanced: the pendulum pair is uncontrollable
    A, B = linearize(params, "up")
    A, B = A.copy(), B.copy()
    A[2, 1] = A[2, 3] = A[3, 2] = 0.0
    B[3] = 0.0
    with pytest.raises(PlacementError, match="not controllable"):
        design.place(A, B, [-5, -6, -7, -8])


@pytest.mark.parametrize(
    ("poles", "lonely"),
    [
        ([-1 + 1j, -1 - 2j, -3, -4], "-1+1j"),
        ([-1 + 1j, -1 + 1j, -3, -4], "-1+1j"),
        ([-2, -3, -4, -5 + 1e-3j], "-5+0.001j"),
    ],
)
def test_place_requires_conjugate_pairs(AB, poles, lonely):
    A, B = AB
    with pytest.raises(PlacementError, match="conjugate pairs") as exc:
        design.place(A, B, poles)
    assert lonely in str(exc.value)


def test_place_wrong_shapes_and_values(AB):
    A, B = AB
    good = [-5, -6, -7, -8]
    cases = [
        (A[:3], B, good, "square"),
        (A, np.hstack([B, B]), good, "one input"),
        (A, B[:3], good, r"shape \(4, m\)"),
        (A, B, good[:3], "exactly 4 closed-loop poles"),
        (A, B, good + [-9], "exactly 4 closed-loop poles"),
        (A, B, [good], "1-D"),
        (A, B, [-5, np.nan, -7, -8], "finite"),
        (np.where(A == 0, np.nan, A), B, good, "NaN"),
        (A + 0j, B, good, "real numeric"),
        (A, B, ["a", "b", "c", "d"], "number"),
    ]
    for a, b, p, message in cases:
        with pytest.raises(PlacementError, match=message):
            design.place(a, b, p)
    assert issubclass(PlacementError, ValueError)


@pytest.mark.parametrize("poles", [[-1000.0] * 4, [-500.0, -600.0, -700.0, -800.0]])
def test_place_reports_ill_conditioning(AB, poles):
    A, B = AB
    with pytest.raises(PlacementError, match="ill-conditioned") as exc:
        design.place(A, B, poles)
    message = str(exc.value)
    cond = np.linalg.cond(control.ctrb(A, B))
    assert f"controllability matrix {cond:.3g}" in message
    # a looser tolerance accepts the far-out distinct set (its poles are right to ~1e-4)
    if len(set(poles)) == 4:
        design.place(A, B, poles, rtol=1e-3)


# --------------------------------------------------------------------------------------------
# verify_placement


def test_verify_placement_accepts_exact_and_rejects_perturbed(AB):
    A, B = AB
    poles = [-5.0, -5.0, -6 + 1j, -6 - 1j]
    K = exact_gain(A, B, poles)
    check = design.verify_placement(A, B, K, poles)
    assert check.coefficient_error < 1e-12
    np.testing.assert_allclose(np.sort_complex(check.poles), np.sort_complex(poles), atol=1e-4)
    bad = K * (1 + 1e-5)
    with pytest.raises(PlacementError, match="miss the request"):
        design.verify_placement(A, B, bad, poles)


def test_verify_placement_multiplicity_aware_tolerances(AB):
    A, B = AB
    rtol = 1e-6  # the default

    def rho(check):  # the largest pole magnitude, requested or obtained
        return max(np.max(np.abs(check.requested)), np.max(np.abs(check.poles)))

    check = design.verify_placement(A, B, design.place(A, B, [-5.0] * 4), [-5.0] * 4)
    np.testing.assert_allclose(check.pole_tolerances, rho(check) * rtol**0.25)
    assert np.max(check.pole_errors) > rho(check) * rtol  # a naive tolerance would fail
    poles = [-3.0, -3.0, -8.0, -9.0]
    check = design.verify_placement(A, B, design.place(A, B, poles), poles)
    expected = rho(check) * rtol ** np.array([1, 1, 0.5, 0.5])  # sorted: -9, -8, -3, -3
    np.testing.assert_allclose(check.pole_tolerances, expected)
    # nearly repeated poles count as repeated
    check = design.verify_placement(A, B, design.place(A, B, NEARLY), NEARLY)
    np.testing.assert_allclose(check.pole_tolerances, rho(check) * rtol**0.25)


def test_verify_placement_coefficients_are_stricter_than_cluster_tolerance(AB):
    # a spread cluster around -5 passes the loose 4-fold pole tolerance (0.16) but not the
    # coefficient check: the two checks are both needed
    A, B = AB
    K = design.place(A, B, [-5.1, -5.05, -4.95, -4.9])
    with pytest.raises(PlacementError, match="coefficient error"):
        design.verify_placement(A, B, K, [-5.0] * 4)
    design.verify_placement(A, B, K, [-5.0] * 4, rtol=1e-3)


def test_verify_placement_catches_wrong_sign(AB):
    A, B = AB
    poles = [-5, -6, -7, -8]
    with pytest.raises(PlacementError):
        design.verify_placement(A, B, -design.place(A, B, poles), poles)
    with pytest.raises(ValueError, match="rtol"):
        design.verify_placement(A, B, design.place(A, B, poles), poles, rtol=0)


# --------------------------------------------------------------------------------------------
# polynomials, specs, coefficient matching


def test_characteristic_polynomial_examples():
    np.testing.assert_array_equal(design.characteristic_polynomial([-1, -2]), [1.0, 3.0, 2.0])
    c = design.characteristic_polynomial([-1 + 2j, -1 - 2j, -3])
    assert c.dtype == float
    np.testing.assert_allclose(c, np.polymul([1, 2, 5], [1, 3]))
    np.testing.assert_allclose(
        design.characteristic_polynomial([-5] * 4), [1, 20, 150, 500, 625], rtol=1e-15
    )
    with pytest.raises(PlacementError, match="conjugate"):
        design.characteristic_polynomial([-1 + 2j, -3])


def test_polynomial_round_trip():
    rng = np.random.default_rng(7)
    for _ in range(20):
        re = -rng.uniform(0.5, 20, 2)
        im = rng.uniform(0.1, 10, 1)
        poles = np.array([re[0], re[1], -3 + im[0] * 1j, -3 - im[0] * 1j])
        back = design.poles_from_polynomial(design.characteristic_polynomial(poles))
        np.testing.assert_allclose(back, design._sort(poles), rtol=1e-9)
    np.testing.assert_allclose(design.poles_from_polynomial([2, 6, 4]), [-2, -1])
    for bad, message in [([0, 1, 2], "leading"), ([[1, 2]], "1-D"), ([1, np.inf], "finite")]:
        with pytest.raises(ValueError, match=message):
            design.poles_from_polynomial(bad)


def test_poles_from_specs_and_back():
    poles = design.poles_from_specs(0.5, 2.0)
    np.testing.assert_allclose(poles, [-1 - math.sqrt(3) * 1j, -1 + math.sqrt(3) * 1j])
    np.testing.assert_allclose(design.poles_from_specs(1.0, 3.0), [-3, -3])
    over = design.poles_from_specs(2.0, 3.0)
    assert np.all(over.imag == 0)
    np.testing.assert_allclose([np.prod(over).real, np.sum(over).real], [9.0, -12.0])
    # strongly overdamped: the slow root -omega_n / (2 zeta) without cancellation
    np.testing.assert_allclose(np.prod(design.poles_from_specs(1e8, 1.0)).real, 1.0, rtol=1e-12)
    zeta, wn = np.array([0.3, 0.7, 0.95]), np.array([2.0, 6.0, 15.0])
    four = design.poles_from_specs(zeta, wn)
    assert four.shape == (6,)
    np.testing.assert_allclose(np.sort(design.damping_ratios(four)), np.repeat(zeta, 2))
    np.testing.assert_allclose(np.sort(design.natural_frequencies(four)), np.repeat(wn, 2))
    np.testing.assert_allclose(design.poles_from_specs([0.5, 0.8], 4.0).size, 4)
    for z, w in [(-0.1, 1.0), (0.5, 0.0), (np.nan, 1.0), ([0.5, 0.6], [1.0, 2.0, 3.0])]:
        with pytest.raises(ValueError, match="zeta|omega_n"):
            design.poles_from_specs(z, w)


def test_damping_ratios_special_cases():
    z = design.damping_ratios([-2.0, 0.0, 3.0, -1 + 1j])
    np.testing.assert_allclose(z, [1.0, np.nan, -1.0, 1 / math.sqrt(2)])
    np.testing.assert_allclose(design.natural_frequencies([3 + 4j, -2]), [5.0, 2.0])


@pytest.mark.parametrize("name", ["distinct real", "complex pairs", "all four at -5"])
def test_coefficient_matching_cross_checks_place(AB, name):
    A, B = AB
    poles, _ = POLE_SETS[name]
    K = design.coefficient_matching(A, B, design.characteristic_polynomial(poles))
    np.testing.assert_allclose(K, design.place(A, B, poles), rtol=1e-9)


def test_coefficient_matching_errors(AB):
    A, B = AB
    with pytest.raises(PlacementError, match="monic"):
        design.coefficient_matching(A, B, [2, 1, 1, 1, 1])
    with pytest.raises(PlacementError, match="monic"):
        design.coefficient_matching(A, B, [1, 1, 1])
    with pytest.raises(PlacementError, match="not controllable"):
        design.coefficient_matching(np.diag([1.0, 2.0]), [1.0, 0.0], [1, 3, 2])


def test_controllability(AB):
    A, B = AB
    info = design.controllability(A, B)
    np.testing.assert_allclose(info.matrix, control.ctrb(A, B))
    assert info.rank == 4
    np.testing.assert_allclose(info.cond, np.linalg.cond(control.ctrb(A, B)), rtol=1e-10)
    bad = design.controllability(np.diag([1.0, 2.0]), [1.0, 0.0])
    assert bad.rank == 1
    assert bad.cond == math.inf


def test_closed_loop_poles(AB):
    A, B = AB
    K = design.place(A, B, [-5, -6, -7, -8])
    np.testing.assert_allclose(design.closed_loop_poles(A, B, K), [-8, -7, -6, -5], rtol=1e-9)
    np.testing.assert_allclose(design.closed_loop_poles(A, B, K[0]), [-8, -7, -6, -5], rtol=1e-9)
    with pytest.raises(PlacementError, match="shape"):
        design.closed_loop_poles(A, B, np.ones(3))


# --------------------------------------------------------------------------------------------
# rig gains and their signs


def test_rig_gains_round_trip_and_units(AB, params):
    A, B = AB
    K = design.place(A, B, [-4, -5, -6 + 1j, -6 - 1j])
    gains = design.rig_gains(K, params.Km)
    assert list(gains) == ["Kp1", "Kp2", "Kd1", "Kd2"]
    assert all(type(v) is float for v in gains.values())
    np.testing.assert_allclose(list(gains.values()), K[0] / params.Km, rtol=1e-15)  # V/rad
    back = design.gain_vector(gains, params.Km)
    assert back.shape == (1, 4)
    np.testing.assert_allclose(back, K, rtol=1e-15)
    # the rig's gains, turned back into K_tau, stabilize the handout's model
    assert np.all(design.closed_loop_poles(A, B, back).real < 0)


def test_rig_gain_signs_upright(AB, params):
    """Kp1 < 0 is forced (constant coefficient of eq. (29)); Kp2, Kd2 > 0 push the arm under
    the falling pendulum; Kd1 < 0 in every design tried."""
    A, B = AB
    # constant coefficient det(BK - A) = K1 det([b, -A[:, 1:]]) (theta1 is absent from A)
    factor = np.linalg.det(np.column_stack([B[:, 0], -A[:, 1:]]))
    assert factor < 0  # so stability (constant coefficient > 0) needs K1 < 0
    rng = np.random.default_rng(2024)
    for _ in range(30):
        sig = rng.uniform(1.0, 25.0, 2)
        wd = rng.uniform(0.0, 10.0, 2)
        poles = [-sig[0] + wd[0] * 1j, -sig[0] - wd[0] * 1j, -sig[1] + wd[1] * 1j]
        poles.append(np.conj(poles[-1]))
        K = design.place(A, B, poles)
        np.testing.assert_allclose(factor * K[0, 0], np.prod(-np.array(poles)).real, rtol=1e-9)
        g = design.rig_gains(K, params.Km)
        assert g["Kp1"] < 0 and g["Kd1"] < 0 and g["Kp2"] > 0 and g["Kd2"] > 0, g
        # Kp2 must overcome gravity: Km Kp2 B[3] > A[3, 1]
        assert params.Km * g["Kp2"] * B[3, 0] > A[3, 1]
        # flipping the sign of the pendulum gain destabilizes
        flipped = dict(g, Kp2=-g["Kp2"])
        poles_flipped = design.closed_loop_poles(A, B, design.gain_vector(flipped, params.Km))
        assert np.max(poles_flipped.real) > 0


def test_gain_vector_errors(params):
    good = {"Kp1": -1.0, "Kp2": 20.0, "Kd1": -0.5, "Kd2": 1.0}
    for gains, message in [
        ({"Kp1": -1.0, "Kp2": 20.0, "Kd1": -0.5}, "missing"),
        (dict(good, Ki=1.0), "unknown"),
        (dict(good, Kp2="20"), "number"),
        (dict(good, Kd2=math.inf), "finite"),
        ([1, 2, 3, 4], "exactly the keys"),
    ]:
        with pytest.raises(ValueError, match=message):
            design.gain_vector(gains, params.Km)
    for Km in (0.0, -0.005, math.nan, "0.005", True):
        with pytest.raises(ValueError, match="Km"):
            design.gain_vector(good, Km)
        with pytest.raises(ValueError, match="Km"):
            design.rig_gains(np.ones(4), Km)
    with pytest.raises(ValueError, match="shape"):
        design.rig_gains(np.ones(5), params.Km)


# --------------------------------------------------------------------------------------------
# LQR


@pytest.mark.parametrize("input_", ["torque", "voltage"])
def test_lqr_matches_python_control_and_riccati(params, input_):
    A, B = linearize(params, "up", input=input_)
    Q = np.diag([10.0, 50.0, 1.0, 1.0])
    R = 1e4 if input_ == "torque" else 0.5
    K, poles, S = design.lqr(A, B, Q, R)
    K_ref, S_ref, E_ref = control.lqr(A, B, Q, R)
    assert K.shape == (1, 4)
    np.testing.assert_allclose(K, K_ref, rtol=1e-10)
    np.testing.assert_allclose(np.sort_complex(poles), np.sort_complex(E_ref), rtol=1e-8)
    np.testing.assert_allclose(S, scipy.linalg.solve_continuous_are(A, B, Q, R), rtol=1e-8)
    Rm = np.atleast_2d(R)
    residual = A.T @ S + S @ A - S @ B @ np.linalg.solve(Rm, B.T @ S) + Q
    assert np.max(np.abs(residual)) < 1e-8 * np.max(np.abs(S @ A))
    np.testing.assert_allclose(K, np.linalg.solve(Rm, B.T @ S), rtol=1e-10)
    assert np.all(poles.real < 0)


def test_lqr_rejects_bad_weights(AB):
    A, B = AB
    Q = np.eye(4)
    asym = Q.copy()
    asym[0, 1] = 1.0
    for q, r, message in [
        (asym, 1.0, "symmetric"),
        (np.diag([1.0, -1.0, 1.0, 1.0]), 1.0, "semidefinite"),
        (Q, 0.0, "positive definite"),
        (Q, -1.0, "positive definite"),
        (np.eye(3), 1.0, r"shape \(4, 4\)"),
        (Q, np.eye(2), r"shape \(1, 1\)"),
        (np.diag([0.0, 1.0, 1.0, 1.0]), 1.0, "no stabilizing gain.*theta1"),
    ]:
        with pytest.raises(ValueError, match=message):
            design.lqr(A, B, q, r)


# --------------------------------------------------------------------------------------------
# state feedback controllers


@pytest.fixture(scope="module")
def K_tau(AB):
    A, B = AB
    return design.place(A, B, [-5, -6, -7 + 2j, -7 - 2j])


def test_state_feedback_units_and_sign(K_tau, params):
    ctrl = design.state_feedback(K_tau, input="torque", Km=params.Km)
    same = design.state_feedback(K_tau / params.Km, input="voltage")
    assert isinstance(ctrl, LinearFeedback)  # simulate runs it compiled
    np.testing.assert_allclose(ctrl.K, K_tau[0] / params.Km)
    np.testing.assert_array_equal(ctrl.K, same.K)
    np.testing.assert_array_equal(ctrl.x_ref, [0.0, np.pi, 0.0, 0.0])
    x = np.array([0.2, np.pi + 0.1, -0.3, 0.4])
    dev = np.array([0.2, 0.1, -0.3, 0.4])
    # volts; the plant sees tau = Km u = -K_tau [theta1, phi, ...]
    np.testing.assert_allclose(params.Km * ctrl(0.0, x), -(K_tau @ dev)[0], rtol=1e-12)
    assert isinstance(ctrl(0.0, x), float)
    assert ctrl(0.0, [0.0, np.pi, 0.0, 0.0]) == 0.0


def test_state_feedback_refuses_ambiguous_units(K_tau, params):
    with pytest.raises(TypeError):
        design.state_feedback(K_tau)  # input has no default
    with pytest.raises(ValueError, match="Km"):
        design.state_feedback(K_tau, input="torque")
    with pytest.raises(ValueError, match="must not be given"):
        design.state_feedback(K_tau, input="voltage", Km=params.Km)
    with pytest.raises(ValueError, match="input must be"):
        design.state_feedback(K_tau, input="volts", Km=params.Km)
    with pytest.raises(ValueError, match="about"):
        design.state_feedback(K_tau, input="torque", Km=params.Km, about="upright")
    with pytest.raises(ValueError, match="shape"):
        design.state_feedback(np.ones(3), input="voltage")


def test_state_feedback_wraps_the_pendulum_angle(K_tau, params):
    ctrl = design.state_feedback(K_tau, input="torque", Km=params.Km)
    for phi in (0.0, 0.1, -0.3, 3.0):
        x = np.array([0.1, np.pi + phi, 0.2, -0.1])
        u = ctrl(0.0, x)
        for turns in (1, -1, 3):
            y = x + [0.0, 2 * np.pi * turns, 0.0, 0.0]
            assert ctrl(0.0, y) == pytest.approx(u, rel=1e-12, abs=1e-12)
    # theta1 is not wrapped: one more arm revolution is a different arm position
    assert ctrl(0.0, [2 * np.pi, np.pi, 0, 0]) != pytest.approx(ctrl(0.0, [0, np.pi, 0, 0]))
    # across the wrap point phi = +-pi the deviation jumps sign (the far side of upright)
    below, above = ctrl(0.0, [0, 2 * np.pi - 1e-9, 0, 0]), ctrl(0.0, [0, 1e-9, 0, 0])
    assert below == pytest.approx(-above, rel=1e-6)


def test_state_feedback_down(params):
    ctrl = design.state_feedback([0.0, 2.0, 0.0, 0.0], input="voltage", about="down")
    assert ctrl(0.0, [0.0, 0.0, 0.0, 0.0]) == 0.0
    assert ctrl(0.0, [0.0, 2 * np.pi + 0.1, 0.0, 0.0]) == pytest.approx(-0.2)


def test_state_feedback_batch(K_tau, params):
    ctrl = design.state_feedback(K_tau, input="torque", Km=params.Km)
    rng = np.random.default_rng(11)
    X = rng.uniform(-10, 10, (200, 4))
    U = ctrl(0.0, X)
    assert U.shape == (200,)
    np.testing.assert_allclose(U, [ctrl(0.0, x) for x in X], rtol=1e-14, atol=1e-14)
    phi = wrap_angle(X[:, 1] - np.pi)
    np.testing.assert_allclose(
        U, -(np.column_stack([X[:, 0], phi, X[:, 2], X[:, 3]]) @ ctrl.K), rtol=1e-12
    )
    assert ctrl(0.0, X[:1]).shape == (1,)
    with pytest.raises(ValueError, match="read-only"):
        ctrl.K[0] = 1.0


def test_state_feedback_balances_in_simulate(K_tau, params):
    """The controller in the simulation engine (sampled at 500 Hz, compiled path) catches the
    pendulum from a 0.1 rad lean, also started one turn over (theta2 = 3 pi + 0.1)."""
    ctrl = design.state_feedback(K_tau, input="torque", Km=params.Km)
    for theta2 in (np.pi + 0.1, 3 * np.pi + 0.1):
        run = simulate(params, [0.0, theta2, 0.0, 0.0], 3.0, ctrl)
        final = run.iloc[-1]
        assert abs(wrap_angle(final["theta2"] - np.pi)) < 1e-3
        assert abs(final["theta1"]) < 1e-2


def test_state_feedback_on_nonlinear_model_gives_the_designed_poles(K_tau, params):
    """Conventions end to end: the Jacobian of the nonlinear model closed with the controller
    (theta2 = pi upright, tau = Km u) has the poles placed on the handout's linear model."""
    ctrl = design.state_feedback(K_tau, input="torque", Km=params.Km)
    x0 = np.array([0.0, np.pi, 0.0, 0.0])

    def f(x):
        return dynamics(params, x, params.Km * ctrl(0.0, x))

    h = 1e-6
    J = np.column_stack([(f(x0 + h * e) - f(x0 - h * e)) / (2 * h) for e in np.eye(4)])
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(J)), [-7 - 2j, -7 + 2j, -6, -5], rtol=1e-5
    )


# --------------------------------------------------------------------------------------------
# notebook 03 checks (labkit.checks.matched_gain, voltage_limited_poles)


def test_check_matched_gain(AB, params):
    from labkit import checks

    A, B = AB
    poles = design.poles_from_specs([0.7, 0.9], [6.0, 12.0])
    K = design.coefficient_matching(A, B, design.characteristic_polynomial(poles))
    assert not checks.matched_gain(..., A, B, poles)
    assert checks.matched_gain(K, A, B, poles)
    assert checks.matched_gain(sp.Matrix(K).T, A, B, poles)
    for wrong, message in (
        (-K, "wrong sign"),
        (K / params.Km, "voltage input"),
        (np.round(K, 4), "close but not exact"),
        (1.5 * K, "places the closed-loop poles at"),
        (K[0, :3], "4 entries"),
    ):
        with pytest.raises(checks.AnswerError, match=message):
            checks.matched_gain(wrong, A, B, poles, Km=params.Km)


def test_check_voltage_limited_poles(params):
    from labkit import checks

    assert not checks.voltage_limited_poles(..., params)
    ok = checks.voltage_limited_poles(design.poles_from_specs([0.7, 0.9], [6.0, 12.0]), params)
    assert ok and "settles in" in ok.message
    for wrong, message in (
        (design.poles_from_specs([0.7, 0.7], [10.0, 40.0]), "more than the 10 V"),
        ([-0.5, -0.6, -14.0, -15.0], "still moving"),
        ([-5.0, -6.0, -7.0, 1.0], "negative real part"),
        ([-1.5, -2.0, -14.0, -15.0], r"settles \(2 %\) in"),
        ([-5.0, -6.0, -7.0, -70.0], "beyond"),
        ([-5.0, -6.0, -7.0], "4 poles"),
    ):
        with pytest.raises(checks.AnswerError, match=message):
            checks.voltage_limited_poles(wrong, params)

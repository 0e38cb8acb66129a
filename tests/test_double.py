"""The double rotary pendulum (handout section 4): parameters, derivation, model, plant."""

import math

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from labkit import model
from labkit.params import DoublePendulumParams, example_double_params
from labkit.simulate import simulate, simulate_plant
from labkit.systems import double

P = example_double_params()
RNG = np.random.default_rng(11)
STATES = np.column_stack([
    RNG.uniform(-3, 3, 12), RNG.uniform(-np.pi, np.pi, 12), RNG.uniform(-np.pi, np.pi, 12),
    RNG.normal(0, 3, 12), RNG.normal(0, 5, 12), RNG.normal(0, 5, 12),
])
NAMES = list(double.EQUILIBRIA)


# ------------------------------------------------------------------------------ parameters


def test_params_validate_each_field_by_name():
    with pytest.raises(ValueError, match=r"m3 .*must be > 0 kg.*singular"):
        P.with_(m3=0.0)
    with pytest.raises(ValueError, match=r"b3 .*>= 0 N m s/rad.*got -0.001"):
        P.with_(b3=-1e-3)
    with pytest.raises(ValueError, match=r"L2 .*finite"):
        P.with_(L2=float("nan"))
    with pytest.raises(ValueError, match=r"l3 .*real number in m.*bool"):
        P.with_(l3=True)
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) m4"):
        P.with_(m4=1.0)
    assert P.with_(b3=0.0).b3 == 0.0
    assert DoublePendulumParams(**P.to_dict()) == P


def test_single_drops_the_second_link():
    s = P.single()
    assert (s.m1, s.m2, s.l1, s.l2, s.b1, s.b2, s.Km) == (P.m1, P.m2, P.l1, P.l2, P.b1, P.b2,
                                                         P.Km)


# ------------------------------------------------------------------------------------ model


def numerical_jacobian(p, x0, h=1e-6):
    A = np.column_stack([(double.dynamics(p, x0 + h * e) - double.dynamics(p, x0 - h * e))
                         / (2 * h) for e in np.eye(6)])
    B = (double.dynamics(p, x0, h) - double.dynamics(p, x0, -h)) / (2 * h)
    return A, B[:, None]


@pytest.mark.parametrize("about", NAMES)
def test_linearize_matches_numerical_jacobian(about):
    A_num, B_num = numerical_jacobian(P, double.EQUILIBRIA[about])
    A, B = double.linearize(P, about)
    np.testing.assert_allclose(A, A_num, rtol=1e-6, atol=1e-8 * np.abs(A).max())
    np.testing.assert_allclose(B, B_num, rtol=1e-7)
    Av, Bv = double.linearize(P, about, input="voltage")
    np.testing.assert_array_equal(Av, A)
    np.testing.assert_allclose(Bv, P.Km * B, rtol=1e-15)


def test_equilibria_are_equilibria_and_their_stability():
    for name, x in double.EQUILIBRIA.items():
        np.testing.assert_allclose(double.dynamics(P, x), 0.0, atol=1e-12)
        unstable = np.sum(double.open_loop_poles(P, name).real > 1e-9)
        assert unstable == {"down-down": 0, "up-up": 2, "up-down": 1, "down-up": 1}[name]
    np.testing.assert_array_equal(double.equilibrium("up"), double.EQUILIBRIA["up-up"])
    with pytest.raises(ValueError, match="about must be one of"):
        double.linearize(P, "sideways")
    with pytest.raises(ValueError, match="input must be"):
        double.linearize(P, "up-up", input="current")


def test_batch_dynamics_equal_one_by_one_and_tau_broadcast():
    tau = RNG.normal(0, 0.05, len(STATES))
    batch = double.dynamics(P, STATES, tau)
    one = np.array([double.dynamics(P, x, t) for x, t in zip(STATES, tau, strict=True)])
    np.testing.assert_allclose(batch, one, rtol=1e-12, atol=1e-12)
    assert double.dynamics(P, STATES.reshape(3, 4, 6)).shape == (3, 4, 6)
    with pytest.raises(ValueError, match="broadcast"):
        double.dynamics(P, STATES, np.zeros(5))
    with pytest.raises(ValueError, match=r"shape \(6,\)"):
        double.dynamics(P, np.zeros(4))
    with pytest.raises(TypeError, match="DoublePendulumParams"):
        double.dynamics(P.single(), np.zeros(6))


def test_compiled_plant_equals_numpy_dynamics():
    plant = double.plant(P)
    for x in STATES:
        np.testing.assert_allclose(plant.derivative(x, 0.7), double.dynamics(P, x, P.Km * 0.7),
                                   rtol=1e-10, atol=1e-10)


def test_mass_matrix_derivatives_and_skew_symmetry():
    h = 1e-6
    for x in STATES:
        q, dq = x[:3], x[3:]
        D = double.mass_matrix_derivatives(P, q)
        for i in range(3):
            e = np.eye(3)[i] * h
            num = (double.mass_matrix(P, q + e) - double.mass_matrix(P, q - e)) / (2 * h)
            np.testing.assert_allclose(D[i], num, atol=1e-9)
        Mdot = np.einsum("ikj,i->kj", D, dq)
        S = Mdot - 2 * double.coriolis_matrix(P, q, dq)
        np.testing.assert_allclose(S, -S.T, atol=1e-14)
        M = double.mass_matrix(P, q)
        assert np.all(np.linalg.eigvalsh(M) > 0)


def test_energy_and_vertical_momentum_conserved_without_damping_and_input():
    p0 = P.with_(b1=0.0, b2=0.0, b3=0.0)
    x0 = [0.1, 2.0, -1.0, 1.5, 0.5, -2.0]
    sol = solve_ivp(lambda t, x: double.dynamics(p0, x), (0, 3), x0, method="DOP853",
                    rtol=1e-11, atol=1e-12, t_eval=np.linspace(0, 3, 301))
    E = double.energy(p0, sol.y.T)
    L = double.vertical_angular_momentum(p0, sol.y.T)
    assert np.ptp(E) < 1e-8 * abs(E[0])
    assert np.ptp(L) < 1e-8 * max(abs(L[0]), 1e-6)
    # and damping dissipates: dE/dt = -qd^T D qd
    x = STATES[0]
    h = 1e-6
    xd = double.dynamics(P, x)
    dE = (double.energy(P, x + h * xd) - double.energy(P, x - h * xd)) / (2 * h)
    assert dE == pytest.approx(-(P.b1 * x[3]**2 + P.b2 * x[4]**2 + P.b3 * x[5]**2), rel=1e-5)


def test_compiled_plant_conserves_energy_on_the_engine():
    p0 = P.with_(b1=0.0, b2=0.0, b3=0.0)
    df = simulate_plant(double.plant(p0), [0.0, 2.5, 0.5, 0.0, 0.0, 0.0], 2.0)
    E = double.energy(p0, df[list(double.STATE_NAMES)].to_numpy())
    assert np.ptp(E) < 1e-6 * E[0]


def test_single_pendulum_limit():
    # m3 -> 0: arm and first link move as labkit.model's single pendulum; the second link
    # keeps only its own pendulum mode sqrt(g / l3)
    tiny = P.with_(m3=1e-9, b3=0.0)
    x0 = [0.3, 0.8, 0.0, 0.0, 1.0, 0.0]
    a = simulate_plant(double.plant(tiny), x0, 2.0, lambda t, x: 0.5 * math.sin(5 * t))
    b = simulate(P.single(), [0.3, 0.8, 0.0, 1.0], 2.0, lambda t, x: 0.5 * math.sin(5 * t))
    for col in ("theta1", "theta2", "theta1_dot", "theta2_dot"):
        np.testing.assert_allclose(a[col], b[col], atol=1e-5)
    w3 = math.sqrt(tiny.g / tiny.l3)
    for about, single_about, extra in (("down-down", "down", [1j * w3, -1j * w3]),
                                       ("up-up", "up", [w3, -w3])):
        got = double.open_loop_poles(tiny, about)
        want = np.concatenate([model.open_loop_poles(P.single(), single_about), extra])
        # one to one: every wanted pole has its own obtained pole nearby
        dist = np.abs(got[:, None] - want[None, :])
        assert np.all(dist.min(axis=0) < 1e-3 * w3) and np.all(dist.min(axis=1) < 1e-3 * w3)
        A, B = double.linearize(tiny, about)
        A1, B1 = model.linearize(P.single(), single_about)
        idx = [0, 1, 3, 4]
        np.testing.assert_allclose(A[np.ix_(idx, idx)], A1, rtol=1e-5, atol=1e-9)
        np.testing.assert_allclose(B[idx], B1, rtol=1e-6)


def test_feedback_wraps_both_link_angles_and_takes_named_gains():
    K = np.arange(1.0, 7.0)
    fb = double.feedback(K)
    x = double.equilibrium("up-up") + [0.1, 2 * np.pi + 0.2, -2 * np.pi + 0.3, 0, 0, 0]
    assert fb(0.0, x) == pytest.approx(-(1 * 0.1 + 2 * 0.2 + 3 * 0.3))
    named = double.feedback(dict(zip(double.GAIN_NAMES, K, strict=True)))
    np.testing.assert_array_equal(named.K, fb.K)
    with pytest.raises(ValueError, match="6 gains"):
        double.feedback([1.0, 2.0, 3.0, 4.0])
    with pytest.raises(ValueError, match="missing"):
        double.feedback({"Kp1": 1.0})


def test_lumped_plant_refuses_bad_coefficients():
    c = double.coefficients(P)
    with pytest.raises(ValueError, match="coefficient I3 must be finite and > 0"):
        double.lumped_plant(c._replace(I3=0.0))
    with pytest.raises(ValueError, match="three Coulomb"):
        double.lumped_plant(c, coulomb=(0.0, -1.0, 0.0))


def test_system_mapping_fills_the_seam_contract():
    s = double.system()
    for key in ("name", "state_names", "state_units", "wrapped", "equilibria", "input_name",
                "input_unit", "voltage_gain", "dynamics", "linearize", "energy", "plant",
                "gain_names", "params_type"):
        assert key in s
    assert s["voltage_gain"](P) == P.Km
    assert len(s["state_names"]) == len(s["wrapped"]) == len(s["gain_names"]) == 6
    assert s["plant"](P).state_names == s["state_names"]


# ------------------------------------------------------------------------------- symbolic


@pytest.fixture(scope="module")
def sym():
    from labkit import derivation_double as dd

    return dd


def _values(p):
    return {sp.Symbol(k) if k != "Km" else sp.Symbol("K_m"): v for k, v in p.to_dict().items()}


@pytest.mark.slow
def test_symbolic_equations_equal_numeric_model(sym):
    s = sym.symbols()
    M, C, N = sym.equations_of_motion()
    plain = sp.symbols("q1:4 w1:4", real=True)
    rep = {s.qd[i]: plain[3 + i] for i in range(3)} | {s.q[i]: plain[i] for i in range(3)}
    par = {getattr(s, k) if k != "Km" else s.Km: v for k, v in P.to_dict().items()}
    fM, fC, fN = (sp.lambdify(plain, X.subs(rep).subs(par), "numpy") for X in (M, C, N))
    for x in STATES[:5]:
        q, dq = x[:3], x[3:]
        np.testing.assert_allclose(np.array(fM(*x), dtype=float), double.mass_matrix(P, q),
                                   rtol=1e-12)
        np.testing.assert_allclose(np.array(fC(*x), dtype=float),
                                   double.coriolis_matrix(P, q, dq), rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(np.array(fN(*x), dtype=float)[:, 0],
                                   double.n_vector(P, q, dq), rtol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("about", NAMES)
def test_symbolic_linearization_equals_numeric(sym, about):
    A, B = sym.linearize(about)
    np.testing.assert_allclose(sym.to_numeric(A, P), double.linearize(P, about)[0],
                               rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(sym.to_numeric(B, P), double.linearize(P, about)[1],
                               rtol=1e-12)


@pytest.mark.slow
def test_symbolic_single_pendulum_limit_is_handout_eq_5_and_16(sym):
    from labkit import derivation

    s = sym.symbols()
    T = sym.kinetic_energy().subs(s.m3, 0)
    s1 = derivation.symbols()
    T1 = derivation.kinetic_energy().subs({s1.theta1: s.theta1, s1.theta2: s.theta2})
    assert sp.simplify(sp.expand(T - T1)) == 0
    A, B = sym.linearize("up-up")
    A16, B16 = derivation.handout_linearization_up()
    sub = {s.m3: 0}
    idx = [0, 1, 3, 4]
    got = A.extract(idx, idx).subs(sub)
    rename = {s1.m1: s.m1, s1.m2: s.m2, s1.l1: s.l1, s1.l2: s.l2, s1.b1: s.b1, s1.b2: s.b2,
              s1.g: s.g}
    # phi2 measured in the same sense as theta2: eq. (16) exactly (docs/errata.md item 3)
    assert sp.simplify(got - A16.subs(rename)) == sp.zeros(4, 4)
    assert sp.simplify(B.extract(idx, [0]).subs(sub) - B16.subs(rename)) == sp.zeros(4, 1)
    with pytest.raises(ValueError, match="about must be one of"):
        sym.linearize("up")

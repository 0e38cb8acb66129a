"""The SymPy derivation reproduces the handout and agrees with labkit.model."""

import numpy as np
import pytest
import sympy as sp

from labkit import derivation, example_params, model

P = example_params()
S = derivation.symbols()


def zero(m):
    return (
        sp.simplify(m) == sp.zeros(*m.shape)
        if isinstance(m, sp.MatrixBase)
        else sp.simplify(m) == 0
    )


def test_kinetic_energy_is_eq_5_and_potential_is_eq_6():
    m1, m2, l1, l2, g = S.m1, S.m2, S.l1, S.l2, S.g
    th1d, th2d = S.qd
    th2 = S.theta2
    T5 = (
        m1 * l1**2 * th1d**2 / 2
        + m2
        * (
            (l1**2 + l2**2 * sp.sin(th2) ** 2) * th1d**2
            + l2**2 * th2d**2
            + 2 * l1 * l2 * th1d * th2d * sp.cos(th2)
        )
        / 2
    )
    assert zero(derivation.kinetic_energy() - T5)
    assert zero(derivation.potential_energy() - m2 * g * l2 * (1 - sp.cos(th2)))


def test_equations_of_motion_are_eq_9_to_11():
    M, C, N = derivation.equations_of_motion()
    Mh, Ch, Nh = derivation.handout_matrices()
    assert zero(M - Mh) and zero(C - Ch) and zero(N - Nh)


def test_lagranges_method_cross_check():
    M, C, N = derivation.equations_of_motion()
    M_lm, forcing = derivation.lagranges_method_check()
    assert zero(M_lm - M)
    assert zero(forcing - (sp.Matrix([S.tau, 0]) - C * sp.Matrix(S.qd) - N))


def test_symbolic_matrices_equal_model_numerically():
    M, C, N = derivation.equations_of_motion()
    rng = np.random.default_rng(3)
    for _ in range(3):
        q, dq = rng.uniform(-3, 3, 2), rng.normal(0, 2, 2)
        sub = {S.qd[0]: dq[0], S.qd[1]: dq[1]}
        sub_q = {S.theta1: q[0], S.theta2: q[1]}
        np.testing.assert_allclose(
            derivation.to_numeric(M.subs(sub_q), P), model.mass_matrix(P, q), rtol=1e-12
        )
        np.testing.assert_allclose(
            derivation.to_numeric(C.subs(sub).subs(sub_q), P),
            model.coriolis_matrix(P, q, dq),
            rtol=1e-12,
            atol=1e-18,
        )
        np.testing.assert_allclose(
            derivation.to_numeric(N.subs(sub).subs(sub_q), P)[:, 0],
            model.n_vector(P, q, dq),
            rtol=1e-12,
        )


@pytest.mark.parametrize("about", ["up", "down"])
def test_symbolic_linearization_equals_model(about):
    A, B = derivation.linearize(about)
    A_num, B_num = model.linearize(P, about)
    np.testing.assert_allclose(derivation.to_numeric(A, P), A_num, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(derivation.to_numeric(B, P), B_num, rtol=1e-12)


def test_up_linearization_is_eq_16_exactly():
    A, B = derivation.linearize("up")
    A16, B16 = derivation.handout_linearization_up()
    assert zero(A - A16) and zero(B - B16)


def test_eq_25_open_loop_poles():
    A, _ = derivation.linearize("up")
    a = sp.sqrt(S.g * (S.m1 + S.m2) / (S.l2 * S.m1))
    assert A.subs({S.b1: 0, S.b2: 0}).eigenvals() == {0: 2, a: 1, -a: 1}


def test_identification_solution_recovers_parameters():
    sol = derivation.identification_solution()
    sym = sol["symbols"]
    m1, Km, b1, m0, r0, Kp = 0.031, 0.0047, 6e-4, 0.05, 0.08, 1.7
    ja, jb = m1 * P.l1**2, m1 * P.l1**2 + m0 * r0**2
    values = {
        sym.omega_a: np.sqrt(Km * Kp / ja),
        sym.omega_b: np.sqrt(Km * Kp / jb),
        sym.sigma_a: b1 / (2 * ja),
        sym.sigma_b: b1 / (2 * jb),
        S.Kp: Kp,
        S.m0: m0,
        S.r0: r0,
        S.l1: P.l1,
    }
    for name, truth in [("m1", m1), ("Km", Km), ("b1", b1), ("b1_from_b", b1)]:
        assert float(sol[name].subs(values)) == pytest.approx(truth, rel=1e-12)


def test_arm_oscillator_relations_errata_10():
    osc = derivation.arm_oscillator()
    J = S.m1 * S.l1**2 + S.m0 * S.r0**2
    assert zero(osc["sigma"] - S.b1 / (2 * J))
    assert zero(osc["omega_n_squared"] - S.Km * S.Kp / J)
    # scaling m1, b1, Km together leaves both unchanged when m0 = 0: why runs at several Kp
    # without an added mass cannot separate them
    k = sp.Symbol("k", positive=True)
    scale = {S.m1: k * S.m1, S.b1: k * S.b1, S.Km: k * S.Km, S.m0: 0}
    assert zero(osc["sigma"].subs(scale) - osc["sigma"].subs(S.m0, 0))
    assert zero(osc["omega_n_squared"].subs(scale) - osc["omega_n_squared"].subs(S.m0, 0))


def test_free_swing_b2():
    rel = derivation.free_swing_relations()
    assert zero(rel["b2"] - 2 * S.sigma * S.m2 * S.l2**2)
    assert zero(rel["omega_n_squared"] - S.g / S.l2)


def test_to_numeric_names_missing_symbols():
    with pytest.raises(ValueError, match="no value for symbol"):
        derivation.to_numeric(S.m1 + sp.Symbol("mystery"), P)
    with pytest.raises(ValueError, match="about must be"):
        derivation.linearize("sideways")

"""labkit.checks for the prelab's derivation exercises (notebook 00): the velocity and kinetic
energy of m2, a Lagrange equation term by term, eq. (19) matched to eq. (20); checks.verdict;
derivation.plain_rates and rate_terms."""

from functools import cache

import pytest
import sympy as sp

from labkit import checks, derivation

S = derivation.symbols()
T_TRUE = derivation.kinetic_energy()
EQ = derivation.lagrange_equations()
OSC = derivation.arm_oscillator()


def student_symbols():
    """What a student writes from scratch: own symbols without assumptions, own functions."""
    t = sp.Symbol("t")
    th1, th2 = sp.Function("theta1")(t), sp.Function("theta2")(t)
    m1, m2, l1, l2, b2, g = sp.symbols("m1 m2 l1 l2 b2 g")
    return t, th1, th2, m1, m2, l1, l2, b2, g


@cache
def student_derivation():
    t, th1, th2, m1, m2, l1, l2, b2, g = student_symbols()
    r2 = sp.Matrix([l1 * sp.cos(th1) - l2 * sp.sin(th1) * sp.sin(th2),
                    l1 * sp.sin(th1) + l2 * sp.cos(th1) * sp.sin(th2),
                    -l2 * sp.cos(th2)])
    v2 = r2.diff(t)
    T = m1 * l1**2 * th1.diff(t) ** 2 / 2 + m2 * v2.dot(v2) / 2
    V = m2 * g * l2 * (1 - sp.cos(th2))
    L = T - V
    eq2 = sp.diff(L, th2.diff(t)).diff(t) - sp.diff(L, th2) + b2 * th2.diff(t)
    return r2, v2, T, V, eq2


def fails(check, *args, match):
    with pytest.raises(checks.AnswerError, match=match) as info:
        check(*args)
    return str(info.value)


@pytest.mark.parametrize("placeholder", [..., None])
def test_unanswered_is_reported_not_raised(placeholder):
    for result in (
        checks.kinetic_energy(placeholder, placeholder),
        checks.lagrange_equation(placeholder),
        checks.arm_oscillator_relations(placeholder, placeholder),
    ):
        assert not result and result.status == "unanswered"
        assert "not answered yet" in repr(result)


def test_a_students_own_derivation_passes_in_any_equivalent_form():
    r2, v2, T, V, eq2 = student_derivation()
    t = student_symbols()[0]
    assert checks.kinetic_energy(v2, T)
    assert checks.kinetic_energy(list(v2), sp.expand(T))  # a list, an expanded T
    assert checks.lagrange_equation(eq2)
    assert checks.lagrange_equation(sp.trigsimp(sp.expand(eq2)))
    assert checks.lagrange_equation(-eq2 / 7)  # any constant multiple is the same equation
    th2 = student_symbols()[2]
    assert checks.lagrange_equation(sp.Eq(eq2 - student_symbols()[7] * th2.diff(t),
                                          -student_symbols()[7] * th2.diff(t)))
    assert checks.lagrange_equation(EQ[0], "theta1")
    assert checks.lagrange_equation(EQ[1], coordinate="theta2")
    assert checks.arm_oscillator_relations(OSC["sigma"], OSC["omega_n_squared"])
    m1, l1, m0, r0, b1, Km, Kp = sp.symbols("m1 l1 m0 r0 b1 K_m K_p")
    J = m1 * l1**2 + m0 * r0**2
    assert checks.arm_oscillator_relations(b1 / J / 2, Km * Kp / J)


def test_velocity_mistakes_are_named():
    r2, v2, T, _, _ = student_derivation()
    fails(checks.kinetic_energy, r2, T, match="no rates.*differentiate r2 with respect to time")
    wrong = sp.Matrix([v2[0], -v2[1], v2[2]])
    msg = fails(checks.kinetic_energy, wrong, T, match=r"v2\[1\] \(y\) has the wrong sign")
    assert "v2[0]" not in msg and "v2[2]" not in msg
    fails(checks.kinetic_energy, sp.Matrix([v2[0], v2[1], 0]), T, match=r"v2\[2\] \(z\) is wrong")
    fails(checks.kinetic_energy, v2[:2], T, match=r"shape \(3, 1\)")
    fails(checks.kinetic_energy, v2.diff(student_symbols()[0]), T, match="no accelerations")
    fails(checks.kinetic_energy, "v2", T, match="text")


def test_kinetic_energy_mistakes_are_named_term_by_term_without_the_answer():
    _, v2, T, _, _ = student_derivation()
    t, th1, th2, m1, m2, l1, l2, _, g = student_symbols()
    fails(checks.kinetic_energy, v2, 2 * T, match="twice too large")
    fails(checks.kinetic_energy, v2, m2 * v2.dot(v2) / 2, match="arm mass m1's kinetic energy")
    cross = m2 * l1 * l2 * th1.diff(t) * th2.diff(t) * sp.cos(th2)
    fails(checks.kinetic_energy, v2, T - cross,
          match=r"1 term is wrong: the term in theta1_dot\*theta2_dot\*cos\(theta2\) is missing")
    fails(checks.kinetic_energy, v2, T - 2 * cross, match=r"theta1_dot\*theta2_dot.*wrong sign")
    msg = fails(checks.kinetic_energy, v2, T + cross * 3, match="theta1_dot.theta2_dot.* wrong")
    assert "l1*l2*m2" not in msg and "l1*l2" not in msg  # the right coefficient is not shown
    fails(checks.kinetic_energy, v2, T + m2 * g * l2, match="T is the kinetic energy only")
    fails(checks.kinetic_energy, v2, T + th1.diff(t) ** 3, match=r"a term in theta1_dot\*\*3")
    fails(checks.kinetic_energy, v2, sp.sqrt(T), match="quadratic form")


def test_lagrange_mistakes_are_named_term_by_term():
    r2, v2, T, V, eq2 = student_derivation()
    t, th1, th2, m1, m2, l1, l2, b2, g = student_symbols()
    L = T - V
    lhs = sp.diff(L, th2.diff(t)).diff(t) - sp.diff(L, th2)
    centrifugal = -(l2**2) * m2 * th1.diff(t) ** 2 * sp.sin(th2) * sp.cos(th2)
    msg = fails(checks.lagrange_equation, eq2 - centrifugal, match=(
        r"^1 term is wrong: the term in theta1_dot\*\*2\*sin\(theta2\)\*cos\(theta2\) is missing$"))
    assert "l2**2" not in msg
    Lw = T + V  # the potential energy added, not subtracted
    fails(checks.lagrange_equation, sp.diff(Lw, th2.diff(t)).diff(t) - sp.diff(Lw, th2)
          + b2 * th2.diff(t), match="^1 term is wrong: the gravity term has the wrong sign$")
    fails(checks.lagrange_equation, -(sp.diff(Lw, th2.diff(t)).diff(t) - sp.diff(Lw, th2)
          + b2 * th2.diff(t)), match="^1 term is wrong: the gravity term has the wrong sign$")
    fails(checks.lagrange_equation, lhs - b2 * th2.diff(t),
          match=r"the damping term \(in theta2_dot\) has the wrong sign")
    fails(checks.lagrange_equation, lhs + b2 * th2.diff(t) - S.tau,
          match=r"a term in tau.*motor torque acts at the arm joint")
    fails(checks.lagrange_equation, eq2 + m2 * l2 * th1.diff(t, 2) * sp.cos(th2),
          match=r"theta1_ddot\*cos\(theta2\) is wrong")
    fails(checks.lagrange_equation, sp.diff(L, th2.diff(t)) - sp.diff(L, th2),
          match=r"theta2_ddot is missing \(take the time derivative")
    fails(checks.lagrange_equation, EQ[0], match="this is the equation for theta1")
    fails(checks.lagrange_equation, eq2 + sp.sin(th2.diff(t)), match="polynomial in the")
    fails(checks.lagrange_equation, sp.Matrix(EQ), match="one expression")
    fails(checks.lagrange_equation, "eq2", match="text")
    fails(checks.lagrange_equation, eq2, "phi", match="coordinate must be")


def test_oscillator_matching_mistakes_are_named():
    sigma, wn2 = OSC["sigma"], OSC["omega_n_squared"]
    fails(checks.arm_oscillator_relations, sigma.subs(S.m0, 0), wn2, match="added mass m0")
    fails(checks.arm_oscillator_relations, sigma, wn2.subs(S.m0, 0), match="omega_n2_expr.*m0")
    fails(checks.arm_oscillator_relations, 2 * sigma, wn2, match="sigma_expr should evaluate")
    fails(checks.arm_oscillator_relations, sp.Symbol("zeta"), wn2, match="decay rate")
    fails(checks.arm_oscillator_relations, sigma, -wn2, match="omega_n2_expr has the wrong sign")


def test_verdict_never_raises_and_wraps_at_72_characters():
    _, v2, T, _, eq2 = student_derivation()
    ok = checks.verdict(checks.kinetic_energy, v2, T)
    assert ok.startswith("[ok] ")
    assert checks.verdict(checks.kinetic_energy, ..., T).startswith("[todo] ")
    wrong = checks.verdict(checks.lagrange_equation, eq2 * 0 + sp.sin(S.theta2))
    assert wrong.startswith("[wrong] ") and len(wrong.splitlines()) > 1
    assert all(len(line) <= 72 for line in wrong.splitlines())
    with pytest.raises(checks.AnswerError):  # the check itself still raises
        checks.lagrange_equation(sp.sin(S.theta2))


def test_plain_rates_and_rate_terms():
    t, th1, th2, m1, m2, l1, l2, b2, g = student_symbols()
    expr = th2.diff(t, 2) + 3 * th1.diff(t) * sp.cos(th2)
    plain = derivation.plain_rates(sp.Eq(expr, 0))
    assert {str(x) for x in plain.free_symbols} == {"theta2_ddot", "theta1_dot", "theta2"}
    terms = derivation.rate_terms(EQ[1])
    names = {sp.sstr(k) for k in terms}
    assert names == {"theta1_ddot", "theta2_ddot", "theta1_dot**2", "theta2_dot", "1"}
    gravity = terms[sp.S.One]
    assert sp.simplify(gravity - S.g * S.l2 * S.m2 * sp.sin(sp.Symbol("theta2", real=True))) == 0
    assert sp.Symbol("tau", real=True) in derivation.rate_terms(EQ[0])
    with pytest.raises(sp.PolynomialError):
        derivation.rate_terms(sp.sin(S.qd[0]))


def test_a_term_is_named_by_its_rates_and_angles_never_its_parameters():
    _, v2, T, _, _ = student_derivation()
    t, th1 = student_symbols()[:2]
    no_arm_rate = T.subs(th1.diff(t), 0)
    without = sp.expand(T) - sp.expand(T).coeff(th1.diff(t), 2) * th1.diff(t) ** 2
    msg = fails(checks.kinetic_energy, v2, without,
                match=r"^1 term is wrong: the term in theta1_dot\*\*2 is missing$")
    assert "l1" not in msg and "sin(" not in msg
    fails(checks.kinetic_energy, v2, no_arm_rate.subs(student_symbols()[2].diff(t), 0) + 1,
          match="contains no rates")
    fails(checks.kinetic_energy, v2, sp.nan, match="no finite value")
    fails(checks.lagrange_equation, sp.Integer(3), match="eq_theta2 contains no rates")


def test_lagrange_groups_give_partial_credit_by_group():
    from labkit.checks import prelab

    _, _, T, V, eq2 = student_derivation()
    t, th1, th2, m1, m2, l1, l2, b2, g = student_symbols()
    groups = prelab.LAGRANGE_GROUPS
    assert prelab.lagrange_groups(eq2) == dict.fromkeys(groups, True)
    assert prelab.lagrange_groups(-3 * eq2) == dict.fromkeys(groups, True)
    assert prelab.lagrange_groups(...) == dict.fromkeys(groups, False)
    assert prelab.lagrange_groups("eq2") == dict.fromkeys(groups, False)
    centrifugal = -(l2**2) * m2 * th1.diff(t) ** 2 * sp.sin(th2) * sp.cos(th2)
    assert prelab.lagrange_groups(eq2 - centrifugal) == {
        "accelerations": True, "velocity products": False, "damping, input and gravity": True}
    assert prelab.lagrange_groups(eq2 - 2 * b2 * th2.diff(t)) == {
        "accelerations": True, "velocity products": True, "damping, input and gravity": False}
    assert prelab.lagrange_groups(eq2 + m2 * l2**2 * th2.diff(t, 2)) == {  # doubled th2''
        "accelerations": False, "velocity products": False, "damping, input and gravity": False}
    assert prelab.lagrange_groups(EQ[0], "theta1") == dict.fromkeys(groups, True)

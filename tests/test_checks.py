"""labkit.checks: unanswered, correct and wrong answers to the prelab exercises."""

import numpy as np
import pytest
import sympy as sp

from labkit import checks, derivation

S = derivation.symbols()
A_DOWN, B_DOWN = derivation.linearize("down")
A_UP, B_UP = derivation.linearize("up")
SOL = derivation.identification_solution()
W = SOL["symbols"]
SIGMA, M2, L2 = sp.symbols("sigma m2 l2")


def fails(check, *args, match):
    with pytest.raises(checks.AnswerError, match=match):
        check(*args)


@pytest.mark.parametrize("placeholder", [..., None])
def test_unanswered_is_reported_not_raised(placeholder):
    for result in (
        checks.down_linearization(placeholder, placeholder),
        checks.arm_identification(placeholder, placeholder, placeholder),
        checks.pendulum_damping(placeholder),
    ):
        assert not result
        assert result.status == "unanswered"
        assert "not answered yet" in repr(result)


def test_correct_answers_pass_in_any_equivalent_form():
    # expanded, with the student's own symbols (no assumptions), and as nested lists
    m1, m2, l1, l2, b1, b2, g = sp.symbols("m1 m2 l1 l2 b1 b2 g")
    mine = {S.m1: m1, S.m2: m2, S.l1: l1, S.l2: l2, S.b1: b1, S.b2: b2, S.g: g}
    A = A_DOWN.subs(mine).applyfunc(sp.expand)
    assert checks.down_linearization(A.tolist(), list(B_DOWN.subs(mine)))
    assert checks.down_linearization(np.array(A_DOWN.tolist(), dtype=object), B_DOWN.T)
    assert checks.arm_identification(SOL["m1"], SOL["Km"], SOL["b1_from_b"])
    assert checks.arm_identification(SOL["m1"], SOL["Km"], SOL["b1"])
    assert checks.pendulum_damping(2 * SIGMA * M2 * L2**2)


def test_upright_answer_is_recognised_only_when_both_matrices_are_upright():
    fails(checks.down_linearization, A_UP, B_UP, match="UPRIGHT linearization")
    # one sign slip in B (which makes B alone equal the upright B) is a sign slip
    fails(
        checks.down_linearization,
        A_DOWN,
        sp.Matrix([0, 0, B_DOWN[2], -B_DOWN[3]]),
        match=r"1 wrong entry: B_down\[3, 0\] \(row theta2_ddot\) has the wrong sign",
    )


def test_wrong_entries_are_located_and_explained():
    wrong = A_DOWN.copy()
    wrong[3, 1] = 2 * wrong[3, 1]
    fails(
        checks.down_linearization,
        wrong,
        B_DOWN,
        match=r"1 wrong entry: A_down\[3, 1\] \(row theta2_ddot, column theta2\) should be",
    )
    fails(checks.down_linearization, A_DOWN.subs(S.g, 9.81), B_DOWN, match=r"it lacks g")
    fails(
        checks.down_linearization, A_DOWN * sp.Float(0.99999), B_DOWN, match="close but not exact"
    )
    fails(
        checks.down_linearization,
        A_DOWN.subs({S.b1: 0, S.b2: 0}),
        B_DOWN,
        match="damping terms are missing",
    )


def test_shapes_symbols_numbers_and_functions():
    fails(checks.down_linearization, sp.zeros(3, 3), B_DOWN, match=r"shape \(4, 4\)")
    fails(
        checks.down_linearization,
        A_DOWN.subs({S.m1: sp.Symbol("m_1"), S.l1: sp.Symbol("l_1")}),
        B_DOWN,
        match=r"uses l_1, m_1, which are not among",
    )
    fails(checks.down_linearization, A_DOWN, S.Km * B_DOWN, match="torque input tau")
    fails(checks.down_linearization, A_DOWN.subs(S.g, S.x[0]), B_DOWN, match="state symbol")
    fails(checks.down_linearization, A_DOWN.subs(S.g, S.theta2), B_DOWN, match="functions of time")
    numeric = sp.Matrix(4, 4, lambda i, j: i + j)
    fails(checks.down_linearization, numeric, sp.Matrix([0, 0, 1, -1]), match="no symbols")


def test_identification_errors():
    # a wrong formula that only depends on omega_b / omega_a must not pass
    fails(
        checks.arm_identification,
        S.m0 * S.r0**2 / (3 * S.l1**2),
        SOL["Km"],
        SOL["b1"],
        match="m1_expr should evaluate",
    )
    fails(
        checks.arm_identification,
        SOL["m1"],
        -SOL["Km"],
        SOL["b1"],
        match="Km_expr has the wrong sign",
    )
    fails(
        checks.arm_identification,
        SOL["m1"],
        W.omega_a**2 * S.m1 * S.l1**2 / S.Kp,
        SOL["b1"],
        match="substitute your m1_expr",
    )
    fails(
        checks.arm_identification,
        SOL["m1"].subs(S.r0, S.l1),
        SOL["Km"],
        SOL["b1"],
        match="r0 is a symbol of its own",
    )
    fails(
        checks.arm_identification,
        [SOL["m1"]],
        SOL["Km"],
        SOL["b1"],
        match=r"take its element \[0\]",
    )


def test_pendulum_damping_errors():
    fails(checks.pendulum_damping, SIGMA == 1, match="equation or a True/False")
    fails(checks.pendulum_damping, sp.Eq(S.b2, 2 * SIGMA * M2 * L2**2), match="equation")
    fails(checks.pendulum_damping, 2 * sp.Symbol("zeta") * M2 * L2**2, match="decay rate")
    fails(checks.pendulum_damping, sp.Function("f")(M2), match="undefined functions")
    fails(checks.pendulum_damping, sp.Matrix([1, 2]), match="one expression")
    fails(checks.pendulum_damping, SIGMA * M2 * L2**2, match="should evaluate to")


def test_answer_error_renders_without_traceback():
    try:
        checks.pendulum_damping(-2 * SIGMA * M2 * L2**2)
    except checks.AnswerError as exc:
        lines = exc._render_traceback_()
    assert "wrong sign" in lines[0]
    assert len(lines) == 2

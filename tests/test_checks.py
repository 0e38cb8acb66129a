"""labkit.checks: unanswered, correct and wrong answers to the prelab exercises."""

import pytest
import sympy as sp

from labkit import checks, derivation

S = derivation.symbols()
A_DOWN, B_DOWN = derivation.linearize("down")
A_UP, B_UP = derivation.linearize("up")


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
    sol = derivation.identification_solution()
    assert checks.arm_identification(sol["m1"], sol["Km"], sol["b1_from_b"])
    assert checks.pendulum_damping(2 * sp.Symbol("sigma") * S.m2 * S.l2**2)


def test_upright_answer_is_recognised():
    with pytest.raises(checks.AnswerError, match="UPRIGHT linearization"):
        checks.down_linearization(A_UP, B_DOWN)


def test_sign_slip_and_wrong_entry_are_located():
    with pytest.raises(checks.AnswerError, match=r"B_down\[2, 0\] has the wrong sign"):
        checks.down_linearization(A_DOWN, sp.Matrix([0, 0, -B_DOWN[2], B_DOWN[3]]))
    wrong = A_DOWN.copy()
    wrong[3, 1] = 2 * wrong[3, 1]
    with pytest.raises(checks.AnswerError, match=r"1 wrong entry: A_down\[3, 1\] should be"):
        checks.down_linearization(wrong, B_DOWN)


def test_shape_symbol_and_time_function_errors():
    with pytest.raises(checks.AnswerError, match=r"shape \(4, 4\)"):
        checks.down_linearization(sp.zeros(3, 3), B_DOWN)
    with pytest.raises(checks.AnswerError, match="symbol m_1"):
        checks.down_linearization(A_DOWN.subs(S.m1, sp.Symbol("m_1")), B_DOWN)
    with pytest.raises(checks.AnswerError, match="functions of time"):
        checks.down_linearization(A_DOWN.subs(S.g, S.theta2), B_DOWN)


def test_identification_errors():
    sol = derivation.identification_solution()
    with pytest.raises(checks.AnswerError, match="m1_expr should evaluate"):
        checks.arm_identification(2 * sol["m1"], sol["Km"], sol["b1"])
    with pytest.raises(checks.AnswerError, match="Km_expr has the wrong sign"):
        checks.arm_identification(sol["m1"], -sol["Km"], sol["b1"])
    with pytest.raises(checks.AnswerError, match="one expression"):
        checks.pendulum_damping(sp.Matrix([1, 2]))

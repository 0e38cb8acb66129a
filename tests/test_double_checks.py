"""Self-checks of notebook 04 (labkit.checks.double): unanswered, correct and wrong answers."""

import math

import numpy as np
import pytest
import sympy as sp

from labkit import checks, derivation_double
from labkit.checks import AnswerError
from labkit.params import example_double_params
from labkit.systems import double_design

P = example_double_params()


def _r3(relative=True, sign=1):
    s = derivation_double.symbols()

    def e(a):
        return sp.Matrix([-sp.sin(s.theta1) * sp.sin(a), sp.cos(s.theta1) * sp.sin(a),
                          -sp.cos(a)])

    tip = sp.Matrix([s.l1 * sp.cos(s.theta1), s.l1 * sp.sin(s.theta1), 0])
    third = s.theta2 + s.theta3 if relative else s.theta3
    return tip + s.L2 * e(s.theta2) + sign * s.l3 * e(third)


def test_second_mass_position():
    assert not checks.second_mass_position(...)
    assert checks.second_mass_position(_r3())
    plain = sp.symbols("theta1 theta2 theta3", real=True)  # a student's own symbols work too
    s = derivation_double.symbols()
    assert checks.second_mass_position(_r3().subs(dict(zip(s.q, plain, strict=True))))
    with pytest.raises(AnswerError, match="relative to the first link"):
        checks.second_mass_position(_r3(relative=False))
    with pytest.raises(AnswerError, match="component"):
        checks.second_mass_position(_r3(sign=-1))
    with pytest.raises(AnswerError, match="three components"):
        checks.second_mass_position(sp.Matrix([1, 2]))
    with pytest.raises(AnswerError, match="may use only"):
        checks.second_mass_position(_r3() * sp.Symbol("m3"))


def test_unstable_poles():
    right = {"down-down": 0, "up-up": 2, "up-down": 1, "down-up": 1}
    assert not checks.unstable_poles({**right, "up-up": ...}, P)
    assert checks.unstable_poles(right, P)
    with pytest.raises(AnswerError, match="marginal, not unstable"):
        checks.unstable_poles({**right, "up-up": 3}, P)
    with pytest.raises(AnswerError, match="for 'down-up' is wrong"):
        checks.unstable_poles({**right, "down-up": 0}, P)
    with pytest.raises(AnswerError, match="exactly the keys"):
        checks.unstable_poles({"up": 2}, P)


def test_balancing_gain():
    assert not checks.balancing_gain(..., P)
    assert checks.balancing_gain(double_design.lqr(P).K[0], P)
    aggressive = double_design.conditioning(P).gain_double
    with pytest.raises(AnswerError, match="does not balance from 2.5 degrees"):
        checks.balancing_gain(aggressive, P)
    with pytest.raises(AnswerError, match="unstable"):
        checks.balancing_gain(-double_design.lqr(P).K[0], P)
    with pytest.raises(AnswerError, match="six finite gains"):
        checks.balancing_gain(np.ones(4), P)
    assert math.isclose(math.degrees(double_design.tilted_state(0.1)[1] - math.pi), 5.7296,
                        rel_tol=1e-4)

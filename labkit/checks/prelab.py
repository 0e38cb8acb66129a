"""Checks of the prelab notebook (00): the derivation's linearization and identification formulas.

One job: notebook 00's exercises, answered as SymPy expressions in the handout's symbols and
compared at seeded random parameter values (:mod:`._core`): the pendulum-down linearization
(handout eq. (15)-(16) about hanging), the arm identification formulas of handout section 2.1
(eq. (19), (22)) and the pendulum's damping from its free swing.
"""

from __future__ import annotations

import numpy as np

from .. import derivation
from ._core import (
    _RATES,
    _STATE,
    AnswerError,
    CheckResult,
    _as_matrix,
    _check_scalar,
    _matches,
    _matrix_errors,
    _samples,
    _summary,
    _unanswered,
    checked,
)

__all__ = ["down_linearization", "arm_identification", "pendulum_damping"]

_MODEL_SYMBOLS = {"m1", "m2", "l1", "l2", "b1", "b2", "g"}
_LINEAR_HINTS = {
    "K_m": "it contains K_m, but B_down is for the torque input tau (errata item 4): leave K_m out",
    "Km": "it contains K_m, but B_down is for the torque input tau (errata item 4): leave K_m out",
    "tau": "it contains tau: A and B hold the coefficients only (x_dot = A x + B tau)",
    **{
        name: "it contains a state symbol: A and B hold the coefficients only (x_dot = A x + B tau)"
        for name in ("x1", "x2", "x3", "x4", "phi")
    },
}


@checked
def down_linearization(A, B) -> CheckResult:
    """Check the prelab's pendulum-down linearization ``x_dot = A x + B tau``.

    The hanging counterpart of handout eq. (15)-(16) (:func:`labkit.derivation.linearize`
    with ``"down"``); a wrong answer's message names the wrong entries, the upright
    linearization and dropped damping.

    Parameters
    ----------
    A : 4x4 SymPy Matrix (or nested list) in ``m1, m2, l1, l2, b1, b2, g``
        Entries in 1/s^2 and 1/s (SI parameters).
    B : 4x1 SymPy Matrix, for torque input ``tau`` (N m)
        State ``x = [theta1, theta2, theta1_dot, theta2_dot]`` about ``theta2 = 0``.

    Returns
    -------
    CheckResult
        Correct, or unanswered for the placeholders ``...``/``None``.

    Raises
    ------
    AnswerError
        A wrong answer, or one that is not a matrix of SymPy expressions (text is refused,
        never run as code).
    """
    name = "pendulum-down linearization"
    if _unanswered(A) or _unanswered(B):
        return CheckResult(name, "unanswered", "not answered yet: fill in A_down and B_down above")
    A = _as_matrix(A, (4, 4), "A_down")
    B = _as_matrix(B, (4, 1), "B_down")
    A_true, B_true = derivation.linearize("down")
    A_up, B_up = derivation.linearize("up")
    samples = _samples(_MODEL_SYMBOLS)
    entries = list(A) + list(B)
    if not any(getattr(e, "free_symbols", None) for e in entries):
        raise AnswerError(
            "your matrices contain no symbols: write them in m1, m2, l1, l2, b1, b2, g, not in "
            "numbers"
        )
    args = (_MODEL_SYMBOLS, _LINEAR_HINTS, samples)
    wrong = _matrix_errors(A, A_true, "A_down", *args, _RATES, _STATE)
    wrong += _matrix_errors(B, B_true, "B_down", *args, _RATES, None)
    if not wrong:
        return CheckResult(name, "correct", "A_down and B_down are correct")
    if _matches(A, A_up, samples) and _matches(B, B_up, samples):
        raise AnswerError(
            "this is the UPRIGHT linearization (eq. (16)); about hanging theta2 is near 0, so "
            "cos(theta2) = +1 and sin(theta2) = theta2"
        )
    undamped = [s | {"b1": 0.0, "b2": 0.0} for s in samples]
    if _matches(A, A_true, undamped) and _matches(B, B_true, undamped):
        raise AnswerError(
            "right without damping, but the damping terms are missing or wrong: keep b1 and b2 "
            "(eq. (11))"
        )
    raise AnswerError(_summary(wrong, samples[0]))




_ID_SYMBOLS = {"omega_a", "omega_b", "sigma_a", "sigma_b", "K_p", "m0", "r0", "l1"}


@checked
def arm_identification(m1, Km, b1) -> CheckResult:
    """Check the identification formulas of handout section 2.1 (errata item 10).

    Parameters
    ----------
    m1, Km, b1 : SymPy expressions
        kg, N m/V, N m s/rad; in ``omega_a, omega_b`` (undamped natural frequencies without
        and with the added mass, rad/s), ``sigma_a, sigma_b`` (decay rates, 1/s), ``K_p``
        (V/rad), ``m0`` (kg), ``r0`` (m) and ``l1`` (m). ``b1`` may use either decay rate.
    """
    name = "m1, Km, b1 from two oscillation experiments"
    if _unanswered(m1) or _unanswered(Km) or _unanswered(b1):
        return CheckResult(
            name, "unanswered", "not answered yet: fill in m1_expr, Km_expr, b1_expr"
        )
    sol = derivation.identification_solution()
    rng = np.random.default_rng(96)
    samples = _samples(_ID_SYMBOLS)
    for s in samples:
        # run b carries the added mass, so it is slower; its decay rate follows from the same
        # b1: sigma_b / sigma_a = J_a / J_b = omega_b^2 / omega_a^2
        s["omega_b"] = s["omega_a"] * float(rng.uniform(0.2, 0.9))
        s["sigma_b"] = s["sigma_a"] * s["omega_b"] ** 2 / s["omega_a"] ** 2
    unknowns = {
        "m1": "it still contains the unknown m1: substitute your m1_expr",
        "K_m": "it still contains the unknown K_m: substitute your Km_expr",
        "Km": "it still contains the unknown K_m: substitute your Km_expr",
        "b1": "it still contains the unknown b1",
        "omega_d": "write it in the natural frequencies omega_a, omega_b (omega_n^2 = omega_d^2 + "
        "sigma^2)",
    }
    at_tip = (
        lambda s: {"r0": s["l1"]},
        "r0 is a symbol of its own (the handout puts m0 at r0 = l1)",
    )
    args = (_ID_SYMBOLS, unknowns, samples, [at_tip])
    _check_scalar(m1, sol["m1"], "m1_expr", *args)
    _check_scalar(Km, sol["Km"], "Km_expr", *args)
    _check_scalar(b1, sol["b1"], "b1_expr", *args)
    return CheckResult(name, "correct", "m1, Km and b1 are correct")


@checked
def pendulum_damping(b2) -> CheckResult:
    """Check ``b2`` in terms of the free swing's decay rate ``sigma`` (arm held still).

    Small-angle free swing of the pendulum alone, ``sigma = b2 / (2 m2 l2^2)``
    (:func:`labkit.derivation.free_swing_relations`; the handout's "zeta" of eq. (20)-(21) is
    this decay rate).

    Parameters
    ----------
    b2 : SymPy expression
        In ``sigma`` (1/s), ``m2`` (kg), ``l2`` (m) and optionally ``g`` (m/s^2); gives
        N m s/rad. Text is refused (it is never run as code).
    """
    name = "b2 from the pendulum's free swing"
    if _unanswered(b2):
        return CheckResult(name, "unanswered", "not answered yet: fill in b2_expr")
    truth = derivation.free_swing_relations()["b2"]
    allowed = {"sigma", "m2", "l2", "g"}
    hints = {
        "zeta": "the handout's zeta is a decay rate (errata item 5): call it sigma here; if you "
        "meant the damping ratio, rewrite with sigma = zeta * omega_n",
        "b2": "it contains b2 itself: solve for b2",
        "omega_n": "no omega_n needed: b2 follows from the decay rate sigma alone",
    }
    _check_scalar(b2, truth, "b2_expr", allowed, hints, _samples(allowed))
    return CheckResult(name, "correct", "b2 is correct")



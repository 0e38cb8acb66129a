"""Checks of the prelab notebook (00): the derivation, its linearization, the identification.

One job: notebook 00's exercises, answered as SymPy expressions in the handout's symbols and
compared at seeded random parameter values (:mod:`._core`): the velocity and kinetic energy of
m2 (handout eq. (3)-(5)), one Lagrange equation term by term (eq. (2), (7)), the pendulum-down
linearization (eq. (15)-(16) about hanging), eq. (19) matched to eq. (20), the arm
identification formulas of handout section 2.1 (eq. (19), (22)) and the pendulum's damping
from its free swing.
"""

from __future__ import annotations

import numpy as np
import sympy as sp

from .. import derivation
from ._core import (
    _ALIASES,
    _RATES,
    _STATE,
    AnswerError,
    CheckResult,
    _as_matrix,
    _check_scalar,
    _expression,
    _matches,
    _matrix_errors,
    _samples,
    _summary,
    _unanswered,
    _value,
    checked,
)

__all__ = [
    "kinetic_energy",
    "lagrange_equation",
    "lagrange_groups",
    "down_linearization",
    "arm_oscillator_relations",
    "arm_identification",
    "pendulum_damping",
]

_ANGLES = ("theta1", "theta2")
_DOTS = ("theta1_dot", "theta2_dot")
_DDOTS = ("theta1_ddot", "theta2_ddot")
_TIME_HINTS = {
    "t": "it contains t itself: write it in theta1(t), theta2(t) and their derivatives",
}


def _plain(value, what: str):
    """The answer with theta_i(t) and its derivatives as plain symbols (derivation.plain_rates),
    or an AnswerError for text and other non-SymPy values."""
    if isinstance(value, str | bytes):
        _expression(value, what, set(), {})  # raises the shared message for text
    try:
        return derivation.plain_rates(value)
    except (sp.SympifyError, TypeError, ValueError, AttributeError):
        _expression(value, what, set(), {})  # raises the shared message
        raise  # pragma: no cover - _expression always raises for these


def _differs(got, want, samples) -> bool:
    return any(not _close_at(got, want, s) for s in samples)


def _num(expr, sample: dict[str, float]) -> complex:
    """``expr`` at ``sample`` (symbols matched by name), NaN where it has no finite value: the
    shared ``_value``, with ``xreplace`` (these expressions are large; ``subs`` is slow)."""
    expr = sp.sympify(expr)
    try:
        sub = {s: sp.Float(sample[_ALIASES.get(str(s), str(s))]) for s in expr.free_symbols}
        z = complex(sp.sympify(expr.xreplace(sub)).evalf())
    except (KeyError, TypeError, ValueError, OverflowError, ZeroDivisionError):
        return _value(expr, sample)
    return z if np.isfinite(z) else complex(np.nan, np.nan)


def _close_at(got, want, sample, factor=1.0) -> bool:
    a, b = _num(got, sample), _num(want, sample) * factor
    return bool(np.isfinite(a) and np.isfinite(b) and abs(a - b) <= 1e-9 * max(1.0, abs(b)))


def _lacks(truth, expr) -> str:
    lacks = {str(x) for x in getattr(truth, "free_symbols", set())} - {
        str(x) for x in getattr(expr, "free_symbols", set())}
    return f" (it lacks {', '.join(sorted(lacks))})" if lacks else ""


@checked
def kinetic_energy(v2, T) -> CheckResult:
    """Check the velocity of m2 and the total kinetic energy (handout eq. (3)-(5)).

    Parameters
    ----------
    v2 : 3x1 SymPy Matrix, m/s
        The time derivative of eq. (3)'s position of m2, in ``theta1(t), theta2(t)`` and their
        derivatives (as :func:`labkit.derivation.symbols` defines them, or the student's own
        functions of the same names) and ``l1, l2``.
    T : SymPy expression, J
        ``1/2 m1 |v1|^2 + 1/2 m2 |v2|^2`` (eq. (4)), in the same symbols and ``m1, m2``.

    The energy is compared term by term, as a quadratic form in the rates: a wrong or missing
    term in ``theta1_dot**2``, ``theta2_dot**2`` or ``theta1_dot*theta2_dot`` is named, never
    its right expression.
    """
    name = "velocity and kinetic energy of m2"
    if _unanswered(v2) or _unanswered(T):
        return CheckResult(name, "unanswered", "not answered yet: fill in v2 and T")
    v2m = _as_matrix(v2, (3, 1), "v2")
    v2m = sp.Matrix([_plain(e, f"v2[{i}]") for i, e in enumerate(v2m)])
    allowed_v = {"l1", "l2", *_ANGLES, *_DOTS}
    hints = {**_TIME_HINTS, **{n: f"it contains {n}: a velocity has no accelerations"
                              for n in _DDOTS}}
    samples = _samples(allowed_v | {"m1", "m2"})
    _, r2 = derivation.positions()
    v_true = derivation.plain_rates(r2.diff(derivation.symbols().t))
    v2e = [_expression(v2m[i], f"v2[{i}]", allowed_v, hints) for i in range(3)]
    if not any({str(x) for x in e.free_symbols} & set(_DOTS) for e in v2e):
        raise AnswerError("v2 has no rates theta1_dot, theta2_dot: differentiate r2 with "
                          "respect to time t (r2.diff(t): the chain rule brings them in)")
    wrong = []
    for i, axis in enumerate("xyz"):
        e = v2e[i]
        if _differs(e, v_true[i], samples):
            if _close_at(e, v_true[i], samples[0], -1.0):
                wrong.append(f"v2[{i}] ({axis}) has the wrong sign")
            else:
                wrong.append(f"v2[{i}] ({axis}) is wrong{_lacks(v_true[i], e)}")
    if wrong:
        raise AnswerError("; ".join(wrong) + ". Differentiate each component of r2 with "
                          "respect to t")
    T_plain = _plain(T, "T")
    allowed_T = allowed_v | {"m1", "m2"}
    T_expr = _expression(T_plain, "T", allowed_T, {**hints, "g": "it contains g: T is the "
                         "kinetic energy only (the potential energy V comes next)"})
    _no_rates(T_expr, "T", "kinetic energy is 1/2 m |v|^2, with v2 from above")
    T_true = derivation.plain_rates(derivation.kinetic_energy())
    if not _differs(T_expr, T_true, samples):
        return CheckResult(name, "correct", "v2 and T are correct")
    if all(_close_at(T_expr, T_true, s, 2.0) for s in samples):
        raise AnswerError("T is twice too large: T_i = 1/2 m_i |v_i|^2 (eq. (4))")
    try:
        mine = _terms(T_expr, samples)
    except sp.PolynomialError:
        raise AnswerError("T must be a quadratic form in theta1_dot and theta2_dot (eq. (4)): "
                          "sum 1/2 m_i times the squared velocity components") from None
    truth = _terms(T_true, samples)
    m1_part = derivation.symbols().m1 * derivation.symbols().l1**2 / 2
    key11 = sp.Symbol("theta1_dot", real=True) ** 2
    problems = _term_problems(mine, truth, samples, "T", "kinetic energy")
    if key11 in mine and not _differs(mine[key11] + m1_part, truth[key11], samples):
        problems = ["the arm mass m1's kinetic energy is missing (m1 moves on a circle of "
                    "radius l1: T1 = 1/2 m1 l1^2 theta1_dot^2)"]
    raise AnswerError(_join(problems))


def _no_rates(expr, what: str, how: str) -> None:
    """An AnswerError for an answer without any rate (a number, NaN, a parameter only)."""
    if not {str(x) for x in expr.free_symbols} & {*_DOTS, *_DDOTS}:
        shown = "has no finite value" if expr.has(sp.nan, sp.zoo, sp.oo, -sp.oo) else (
            "contains no rates theta1_dot, theta2_dot (nor accelerations)")
        raise AnswerError(f"{what} {shown}: {how}")


def _terms(expr, samples) -> dict:
    """:func:`labkit.derivation.rate_terms` without the terms that vanish at every sample
    (an unsimplified ``sin^2 + cos^2 - 1`` is no term)."""
    return {
        k: v for k, v in derivation.rate_terms(expr).items()
        if not all(abs(_num(v, s)) <= 1e-12 for s in samples)
    }


def _term_name(monomial, truth_coeff) -> str:
    """'the term in theta1_dot**2*sin(theta2)*cos(theta2)', 'the gravity term', ..."""
    if monomial == 1:
        if truth_coeff is not None and "g" in {str(x) for x in truth_coeff.free_symbols}:
            return "the gravity term"
        return "the term without rates"
    rates = {str(x) for x in monomial.free_symbols}
    if monomial in {sp.Symbol(n, real=True) for n in _DOTS} and truth_coeff is not None and (
            {str(x) for x in truth_coeff.free_symbols} & {"b1", "b2"}):
        return f"the damping term (in {monomial})"
    trig = ""
    if truth_coeff is not None:
        angles = [sp.Symbol(n, real=True) for n in _ANGLES]
        _, dep = sp.factor(truth_coeff).as_independent(*angles, as_Add=False)
        # only the angles' factor (sin(theta2)*cos(theta2)), never the parameters
        if dep != 1 and dep.free_symbols <= set(angles) and not isinstance(dep, sp.Add):
            trig = "*" + sp.sstr(dep)
    return f"the term in {sp.sstr(monomial)}{trig}" if rates else "the term without rates"


def _term_problems(mine: dict, truth: dict, samples, what: str, kind: str) -> list[str]:
    """A description of every term of ``mine`` that differs from ``truth`` (empty if none)."""
    problems = []
    for monomial in list(truth) + [m for m in mine if m not in truth]:
        want, got = truth.get(monomial), mine.get(monomial)
        label = _term_name(monomial, want)
        if got is None:
            problems.append(f"{label} is missing")
        elif want is None:
            term = "without rates" if monomial == 1 else f"in {sp.sstr(monomial)}"
            extra = f"{what} has a term {term}, which the {kind} does not have"
            if monomial == derivation.symbols().tau:
                extra += " (the motor torque acts at the arm joint only: Q2 = -b2 theta2_dot)"
            problems.append(extra)
        elif _differs(got, want, samples):
            if all(_close_at(got, want, s, -1.0) for s in samples):
                problems.append(f"{label} has the wrong sign")
            elif all(_close_at(got, want, s, 2.0) for s in samples) or all(
                    _close_at(got, want, s, 0.5) for s in samples):
                problems.append(f"{label} is off by a factor of 2")
            else:
                problems.append(f"{label} is wrong{_lacks(want, got)}")
    return problems


def _join(problems: list[str]) -> str:
    n = len(problems)
    head = "1 term is wrong: " if n == 1 else f"{n} terms are wrong: "
    return head + "; ".join(problems[:4]) + (f"; and {n - 4} more" if n > 4 else "")


@checked
def lagrange_equation(equation, coordinate: str = "theta2") -> CheckResult:
    """Check one of Lagrange's equations, handout eq. (2), term by term.

    Parameters
    ----------
    equation : SymPy expression (= 0) or ``sp.Eq``
        ``d/dt dL/d(q_dot) - dL/dq - Q`` for ``q = coordinate``, with ``L = T - V`` (eq. (1),
        (5), (6)) and the generalized force of eq. (7), in ``theta1(t), theta2(t)`` and their
        derivatives, ``tau`` and ``m1, m2, l1, l2, b1, b2, g``. Any nonzero constant multiple
        is the same equation (its sign included).
    coordinate : {"theta1", "theta2"}

    The equation is grouped by the generalized accelerations, the velocity products, the
    damping, the input and the gravity term; a missing, extra, wrong-signed or wrong term is
    named, never its right expression.
    """
    if coordinate not in _ANGLES:
        raise AnswerError(f"coordinate must be 'theta1' or 'theta2', got {coordinate!r}")
    name = f"Lagrange's equation for {coordinate}"
    if _unanswered(equation):
        return CheckResult(name, "unanswered", f"not answered yet: fill in eq_{coordinate}")
    what = f"eq_{coordinate}"
    if isinstance(equation, list | tuple | sp.MatrixBase):
        raise AnswerError(f"{what} must be one expression (the {coordinate} equation), got a "
                          f"{type(equation).__name__}")
    plain = _plain(equation, what)
    allowed = {*_MODEL_SYMBOLS, "tau", *_ANGLES, *_DOTS, *_DDOTS}
    expr = _expression(plain, what, allowed, {**_TIME_HINTS, "K_m": "no K_m: the input is the "
                       "torque tau (eq. (7))"})
    _no_rates(expr, what, "write d/dt dL/d(q_dot) - dL/dq - Q with sp.diff")
    index = _ANGLES.index(coordinate)
    truth = derivation.plain_rates(derivation.lagrange_equations()[index])
    samples = _samples(allowed)
    if not _differs(expr, truth, samples) or not _differs(expr, -truth, samples):
        return CheckResult(name, "correct", f"eq_{coordinate} is right, term by term")
    other = derivation.plain_rates(derivation.lagrange_equations()[1 - index])
    if _multiple(expr, other, samples):
        raise AnswerError(f"this is the equation for {_ANGLES[1 - index]}: differentiate with "
                          f"respect to {coordinate}_dot and {coordinate}, and use its "
                          "generalized force (eq. (7))")
    try:
        mine = _terms(expr, samples)
    except sp.PolynomialError:
        raise AnswerError(f"{what} must be a polynomial in the accelerations, velocities and "
                          "tau (as Lagrange's equations are): did you differentiate with "
                          "respect to the rates (sp.diff(L, theta2.diff(t)))?") from None
    ref = _terms(truth, samples)
    lead = sp.Symbol(_DDOTS[index], real=True)
    if lead not in mine:
        raise AnswerError(_join([f"{_term_name(lead, ref[lead])} is missing (take the time "
                                 f"derivative of dL/d({coordinate}_dot) with .diff(t))"]
                                + _term_problems({k: v for k, v in mine.items()},
                                                 {k: v for k, v in ref.items() if k != lead},
                                                 samples, what, f"{coordinate} equation")))
    # the same equation times a constant (its sign, or divided by m2 l2): compare with that
    factors = [_num(mine[lead], s) / _num(ref[lead], s) for s in samples]
    consistent = all(np.isfinite(f) and f != 0 for f in factors)
    if consistent and all(
        _close_at(mine.get(m, sp.S.Zero), ref.get(m, sp.S.Zero), s, f)
        for m in set(mine) | set(ref)
        for s, f in zip(samples, factors, strict=True)
    ):
        return CheckResult(name, "correct", f"eq_{coordinate} is right (a multiple of it)")
    if factors and np.isfinite(factors[0]) and factors[0].real < 0:
        mine = {k: -v for k, v in mine.items()}  # the whole equation's sign is free
    problems = _term_problems(mine, ref, samples, what, f"{coordinate} equation")
    raise AnswerError(_join(problems))


def _multiple(expr, truth, samples) -> bool:
    """Whether ``expr`` is ``truth`` times a constant, at each sample (the ratio is taken at
    sample states whose parameters are the sample's: a state-dependent ratio fails)."""
    for s in samples:
        ratios = []
        for shift in (0.0, 0.37, 1.1):
            moved = {k: (v + shift if k in (*_ANGLES, *_DOTS, *_DDOTS, "tau") else v)
                     for k, v in s.items()}
            want = _num(truth, moved)
            if not np.isfinite(want) or abs(want) < 1e-12:
                return False
            ratios.append(_num(expr, moved) / want)
        if not all(np.isfinite(r) and abs(r) > 1e-12 for r in ratios) or not all(
                abs(r - ratios[0]) <= 1e-9 * abs(ratios[0]) for r in ratios):
            return False
    return True


#: The term groups of :func:`lagrange_groups` (partial credit), by the rates they hold.
LAGRANGE_GROUPS = ("accelerations", "velocity products", "damping, input and gravity")


def _group(monomial) -> str:
    names = {str(x) for x in monomial.free_symbols}
    if names & set(_DDOTS):
        return LAGRANGE_GROUPS[0]
    if sp.Poly(monomial, *[sp.Symbol(n, real=True) for n in _DOTS]).total_degree() == 2:
        return LAGRANGE_GROUPS[1]
    return LAGRANGE_GROUPS[2]


def lagrange_groups(equation, coordinate: str = "theta2") -> dict[str, bool]:
    """Which term groups of a Lagrange equation are right (for partial credit; never raises).

    Groups (:data:`LAGRANGE_GROUPS`): the accelerations, the velocity products (Coriolis and
    centrifugal), and the rest (damping, input, gravity). Both equations are compared term by
    term as in :func:`lagrange_equation`, the student's first scaled by the constant that
    matches its acceleration term of ``coordinate`` (any multiple is the same equation).

    Returns
    -------
    dict
        ``{group: True/False}``; all False for an unanswered or unreadable answer.
    """
    none = dict.fromkeys(LAGRANGE_GROUPS, False)
    if coordinate not in _ANGLES or _unanswered(equation):
        return none
    try:
        allowed = {*_MODEL_SYMBOLS, "tau", *_ANGLES, *_DOTS, *_DDOTS}
        expr = _expression(_plain(equation, "equation"), "equation", allowed, {})
        samples = _samples(allowed)
        mine = _terms(expr, samples)
        index = _ANGLES.index(coordinate)
        ref = _terms(derivation.plain_rates(derivation.lagrange_equations()[index]), samples)
    except (AnswerError, sp.PolynomialError, TypeError, ValueError):
        return none
    lead = sp.Symbol(_DDOTS[index], real=True)
    factors = [1.0] * len(samples)
    if lead in mine:
        factors = [_num(mine[lead], s) / _num(ref[lead], s) for s in samples]
        if not all(np.isfinite(f) and f != 0 for f in factors):
            factors = [1.0] * len(samples)
    right = dict.fromkeys(LAGRANGE_GROUPS, True)
    for monomial in set(mine) | set(ref):
        got, want = mine.get(monomial, sp.S.Zero), ref.get(monomial, sp.S.Zero)
        if not all(_close_at(got, want, s, f) for s, f in zip(samples, factors, strict=True)):
            right[_group(monomial)] = False
    return right


_OSC_SYMBOLS = {"m1", "l1", "m0", "r0", "b1", "K_m", "K_p"}


@checked
def arm_oscillator_relations(sigma, omega_n_squared) -> CheckResult:
    """Check eq. (19) (with the added mass of eq. (22)) matched to eq. (20).

    ``J theta1'' + b1 theta1' + Km Kp theta1 = 0`` with ``J = m1 l1^2 + m0 r0^2``, divided by
    ``J``, is ``x'' + 2 sigma x' + omega_n^2 x = 0`` (errata items 5, 10).

    Parameters
    ----------
    sigma : SymPy expression, 1/s
        The decay rate (the handout's "zeta"), in ``m1, l1, m0, r0, b1``.
    omega_n_squared : SymPy expression, rad^2/s^2
        The undamped natural frequency squared, in ``m1, l1, m0, r0, K_m, K_p``.
    """
    name = "eq. (19) matched to eq. (20)"
    if _unanswered(sigma) or _unanswered(omega_n_squared):
        return CheckResult(name, "unanswered", "not answered yet: fill in sigma_expr and "
                           "omega_n2_expr")
    osc = derivation.arm_oscillator()
    hints = {
        "zeta": "the handout's zeta is a decay rate (errata item 5): no zeta, write it in the "
        "parameters",
        "omega_n": "write it in the parameters, not in omega_n",
        "sigma": "write it in the parameters, not in sigma",
        "g": "no g: the arm turns in a horizontal plane",
    }
    samples = _samples(_OSC_SYMBOLS)
    no_mass = (lambda s: {"m0": 0.0}, "it leaves out the added mass m0 at r0 (eq. (22)): "
               "J = m1 l1^2 + m0 r0^2")
    _check_scalar(sigma, osc["sigma"], "sigma_expr", _OSC_SYMBOLS, hints, samples, [no_mass])
    _check_scalar(omega_n_squared, osc["omega_n_squared"], "omega_n2_expr", _OSC_SYMBOLS,
                  hints, samples, [no_mass])
    return CheckResult(name, "correct", "sigma and omega_n^2 are correct")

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



"""Self-checks of notebook 04 (the double pendulum, handout section 4).

One job: check the answers of notebook 04's exercises, in the manner of :mod:`labkit.checks`
(same :class:`~labkit.checks.CheckResult` and :class:`~labkit.checks.AnswerError`): an
unanswered exercise (``...`` or None) gives a falsy result without raising, a correct answer a
truthy one, a wrong answer an :class:`~labkit.checks.AnswerError` that says what is wrong
without giving the answer away. Symbolic answers are compared at seeded random values of the
symbols, matched by name.
"""

from __future__ import annotations

import math

import numpy as np
import sympy as sp

from .. import closedloop
from ..params import DoublePendulumParams
from ..systems import double, double_design
from ._core import AnswerError, CheckResult

__all__ = ["second_mass_position", "unstable_poles", "balancing_gain"]

_UNANSWERED = (None, Ellipsis)


def _unanswered(value) -> bool:
    if any(value is u for u in _UNANSWERED):
        return True
    if isinstance(value, list | tuple | dict):
        items = value.values() if isinstance(value, dict) else value
        return any(_unanswered(v) for v in items)
    return False


def _plain(expr):
    """Replace functions of time (theta1(t), ...) by plain symbols of the same name."""
    from sympy.core.function import AppliedUndef

    expr = sp.sympify(expr)
    funcs = expr.atoms(AppliedUndef)
    return expr.subs({f: sp.Symbol(f.func.__name__, real=True) for f in funcs})


def second_mass_position(r3) -> CheckResult:
    """Exercise 1: the position ``(x, y, z)`` of ``m3`` (handout eq. (3) extended), in m.

    Parameters
    ----------
    r3 : sympy Matrix or sequence of 3 expressions
        In the symbols ``l1, L2, l3`` and the angles ``theta1, theta2, theta3`` (symbols or
        functions of t), ``theta3`` relative to the first link.
    """
    name = "Exercise 1 (position of m3)"
    if _unanswered(r3):
        return CheckResult(name, "unanswered", "not answered yet: replace the ...")
    from ..derivation_double import positions

    try:
        got = [_plain(e) for e in (list(r3) if not isinstance(r3, sp.MatrixBase) else list(r3))]
    except (TypeError, sp.SympifyError):
        raise AnswerError(f"{name}: give a sympy Matrix of three expressions, got {r3!r}") from None
    if len(got) != 3:
        raise AnswerError(f"{name}: r3 must have three components (x, y, z), got {len(got)}")
    want = [_plain(e) for e in positions()[2]]
    names = ("theta1", "theta2", "theta3", "l1", "L2", "l3")
    known = set(names)
    extra = sorted({str(s) for e in got for s in e.free_symbols} - known - {"t"})
    if extra:
        raise AnswerError(f"{name}: r3 may use only {', '.join(names)}; it also uses "
                          f"{', '.join(extra)}")
    rng = np.random.default_rng(4)
    for _ in range(4):
        vals = dict(zip(names, [*rng.uniform(-3, 3, 3), *rng.uniform(0.05, 0.3, 3)],
                        strict=True))
        for i, axis in enumerate("xyz"):
            def ev(e, vals=vals):
                return float(e.subs({s: vals[str(s)] for s in e.free_symbols}))
            g, w = ev(got[i]), ev(want[i])
            if not math.isclose(g, w, rel_tol=1e-9, abs_tol=1e-12):
                hint = ""
                t3 = {**vals, "theta3": vals["theta3"] + vals["theta2"]}
                if math.isclose(ev(got[i], t3), w, rel_tol=1e-9, abs_tol=1e-12):
                    hint = (" (theta3 is the angle relative to the first link: the second link "
                            "hangs at theta2 + theta3)")
                elif math.isclose(g, -w, rel_tol=1e-9, abs_tol=1e-12):
                    hint = " (a sign slip)"
                raise AnswerError(
                    f"{name}: the {axis} component is {g:.6g} m but should be {w:.6g} m at "
                    f"theta = ({vals['theta1']:.3f}, {vals['theta2']:.3f}, "
                    f"{vals['theta3']:.3f}) rad, l1, L2, l3 = ({vals['l1']:.3f}, "
                    f"{vals['L2']:.3f}, {vals['l3']:.3f}) m{hint}"
                )
    return CheckResult(name, "correct", "correct: r3 matches the derivation")


def unstable_poles(counts, p: DoublePendulumParams) -> CheckResult:
    """Exercise 2: how many unstable open-loop poles each equilibrium has.

    Parameters
    ----------
    counts : dict
        ``{"down-down": n, "up-up": n, "up-down": n, "down-up": n}`` with whole numbers.
    p : DoublePendulumParams
        The parameters the linearization is taken at.
    """
    name = "Exercise 2 (unstable poles)"
    if _unanswered(counts):
        return CheckResult(name, "unanswered", "not answered yet: fill in the counts")
    if not isinstance(counts, dict) or set(counts) != set(double.EQUILIBRIA):
        raise AnswerError(f"{name}: give a dict with exactly the keys "
                          f"{', '.join(double.EQUILIBRIA)}, got {counts!r}")
    for key, n in counts.items():
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0:
            raise AnswerError(f"{name}: counts[{key!r}] must be a whole number >= 0, got {n!r}")
        want = int(np.sum(double.open_loop_poles(p, key).real > 1e-9))
        if n != want:
            hint = (" (count only poles with positive real part: the arm's pole at 0 is "
                    "marginal, not unstable)") if n == want + 1 else ""
            raise AnswerError(f"{name}: the count for {key!r} is wrong{hint}")
    return CheckResult(name, "correct", "correct: they match eig(A)")


def balancing_gain(K, p: DoublePendulumParams, *, tilt: float = math.radians(2.5),
                   u_max: float = 5.0, rate: float = 500.0) -> CheckResult:
    """Exercise 3: a six-state gain that balances the double pendulum at the serial rig's
    default clamp.

    The gain is run on the nonlinear point-mass model, sampled at ``rate`` and clamped at
    ``u_max`` (:func:`labkit.closedloop.run` with ``system=DOUBLE``), from both links tilted
    alike by ``tilt`` (``phi3 = 0``) and from the second link tilted twice as far
    (``phi3 = tilt``), both signs, and must balance (:func:`labkit.closedloop.recovered`).

    Parameters
    ----------
    K : array_like, shape (6,) or (1, 6)
        Voltage gains ``Kp1, Kp2, Kp3, Kd1, Kd2, Kd3`` (V/rad, V s/rad) for ``u = -K x``.
    p : DoublePendulumParams
    tilt : float, optional
        rad (default 2.5 degrees).
    u_max : float, optional
        V (default 5, the serial rig's default clamp).
    """
    name = "Exercise 3 (a gain within 5 V)"
    if _unanswered(K):
        return CheckResult(name, "unanswered", "not answered yet: replace the ...")
    try:
        Ka = np.asarray(K, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise AnswerError(f"{name}: K must be six numbers, got {K!r}") from None
    if Ka.size != 6 or not np.isfinite(Ka).all():
        raise AnswerError(f"{name}: K must be six finite gains (Kp1, Kp2, Kp3, Kd1, Kd2, Kd3), "
                          f"got shape {Ka.shape}")
    A, B = double.linearize(p, "up-up", input="voltage")
    worst = float(np.max(np.linalg.eigvals(A - B @ Ka[None, :]).real))
    if worst >= 0:
        raise AnswerError(
            f"{name}: the linear closed loop is unstable (a pole at real part {worst:.3g} "
            "1/s); was K designed on linearize(p, 'up-up', input='voltage'), and is it used as "
            "u = -K x?"
        )
    for phi3 in (0.0, tilt):
        for sign in (1.0, -1.0):
            x0 = double_design.tilted_state(sign * tilt, sign * phi3)
            try:
                df = closedloop.run(p, Ka, x0, 5.0, input="voltage", rate=rate, u_max=u_max,
                                    system=double.DOUBLE)
                balanced = closedloop.recovered(df, system=double.DOUBLE)
            except ValueError:  # the run diverged
                balanced = False
            if not balanced:
                how = "both links alike" if phi3 == 0 else "the second link twice as far"
                raise AnswerError(
                    f"{name}: the design does not balance from {math.degrees(tilt):.1f} degrees "
                    f"({how}) with the output clamped at {u_max:g} V; it asks for "
                    f"{double_design.initial_voltage(Ka, tilt, phi3):.1f} V at release. Try a "
                    "gentler design (a larger R, or slower poles)"
                )
    # at most 72 characters printed: the notebook's narrowest window
    return CheckResult(name, "correct", f"correct: balances from {math.degrees(tilt):.1f} deg")

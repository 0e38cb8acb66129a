"""Self-checks that the student notebooks call after each exercise.

Each check takes the student's answer and returns a :class:`CheckResult`:

- an unanswered exercise (``...`` or ``None``, the placeholders the notebooks use) gives a
  result that says so and is falsy, without raising, so that "Run All" on a fresh notebook
  runs every cell;
- a correct answer gives a truthy result that says so;
- a wrong answer raises :class:`AnswerError` (an ``AssertionError``) whose message says what
  is wrong without giving the answer away (which entry, the value it should evaluate to at
  sample parameter values, a sign slip, the wrong equilibrium).

Symbolic answers are compared by evaluating both sides at several random parameter sets
(seeded, so the messages are reproducible), with symbols matched by name: a student's own
``sp.symbols("m1")`` works as well as the ones from :func:`labkit.derivation.symbols`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp
from sympy.core.function import AppliedUndef

from . import derivation

__all__ = [
    "AnswerError",
    "CheckResult",
    "down_linearization",
    "arm_identification",
    "pendulum_damping",
]

_UNANSWERED = (None, Ellipsis)
# Names students may use for the same quantity.
_ALIASES = {"Km": "K_m", "Kp": "K_p", "omega0": "omega_n", "zeta": "sigma"}


class AnswerError(AssertionError):
    """A submitted answer is wrong; the message says how."""


@dataclass(frozen=True)
class CheckResult:
    """Outcome of one check: ``status`` is ``"correct"`` or ``"unanswered"``."""

    exercise: str
    status: str
    message: str

    def __bool__(self) -> bool:
        return self.status == "correct"

    def __repr__(self) -> str:
        mark = "[ok]" if self.status == "correct" else "[todo]"
        return f"{mark} {self.exercise}: {self.message}"


def _unanswered(value) -> bool:
    if any(value is u for u in _UNANSWERED):
        return True
    if isinstance(value, list | tuple):
        return any(_unanswered(v) for v in value)
    return False


def _samples(names: list[str], n: int = 3, seed: int = 20261213) -> list[dict[str, float]]:
    """Random positive values for the named symbols (order-free, reproducible)."""
    rng = np.random.default_rng(seed)
    return [{name: float(rng.uniform(0.3, 3.0)) for name in sorted(names)} for _ in range(n)]


def _as_matrix(value, shape: tuple[int, int], what: str) -> sp.Matrix:
    try:
        m = sp.Matrix(value)
    except Exception as exc:  # sympy raises many types for odd input
        raise AnswerError(
            f"{what} must be a {shape[0]}x{shape[1]} SymPy Matrix (or nested list), "
            f"got {type(value).__name__}: {exc}"
        ) from None
    if m.shape != shape:
        if shape[1] == 1 and m.shape == (1, shape[0]):
            m = m.T
        else:
            raise AnswerError(f"{what} must have shape {shape}, yours has shape {m.shape}")
    return m


def _symbol_values(expr, allowed: set[str], what: str, sample: dict[str, float]) -> dict:
    subs = {}
    for sym in sp.sympify(expr).free_symbols:
        name = _ALIASES.get(str(sym), str(sym))
        if name not in allowed:
            raise AnswerError(
                f"{what} uses the symbol {sym}, which is not one of "
                f"{', '.join(sorted(allowed))}; build it from labkit.derivation.symbols()"
            )
        subs[sym] = sample[name]
    return subs


def _evaluate(expr, allowed: set[str], what: str, sample: dict[str, float]) -> complex:
    expr = sp.sympify(expr)
    if expr.atoms(sp.Derivative, AppliedUndef):
        raise AnswerError(
            f"{what} still contains functions of time ({expr}); linearize and write it in the "
            "parameters only"
        )
    return complex(expr.subs(_symbol_values(expr, allowed, what, sample)).evalf())


def _close(a: complex, b: complex) -> bool:
    return abs(a - b) <= 1e-9 * max(1.0, abs(b))


def _compare_matrix(student, truth, allowed, what, samples, other=None) -> None:
    """Raise AnswerError describing the first wrong entries of a matrix answer."""
    wrong = []
    for idx in np.ndindex(*truth.shape):
        for sample in samples:
            got = _evaluate(student[idx], allowed, f"{what}[{idx[0]}, {idx[1]}]", sample)
            want = complex(truth[idx].subs(_symbol_values(truth[idx], allowed, what, sample)))
            if not _close(got, want):
                hint = (
                    "has the wrong sign"
                    if _close(got, -want) and want != 0
                    else (f"should be {want.real:.6g} at {_fmt(sample)}, yours is {got.real:.6g}")
                )
                wrong.append(f"{what}[{idx[0]}, {idx[1]}] {hint}")
                break
    if not wrong:
        return
    if other is not None and all(
        _close(
            _evaluate(student[idx], allowed, what, s),
            complex(other[idx].subs(_symbol_values(other[idx], allowed, what, s))),
        )
        for idx in np.ndindex(*truth.shape)
        for s in samples
    ):
        raise AnswerError(
            f"{what} is the UPRIGHT linearization (eq. (16)); about hanging, theta2 is near 0, "
            "so cos(theta2) = +1 and sin(theta2) = theta2"
        )
    shown = "; ".join(wrong[:4]) + (f"; and {len(wrong) - 4} more" if len(wrong) > 4 else "")
    raise AnswerError(f"{len(wrong)} wrong entr{'y' if len(wrong) == 1 else 'ies'}: {shown}")


def _fmt(sample: dict[str, float]) -> str:
    return ", ".join(f"{k}={v:.3g}" for k, v in sample.items())


_MODEL_SYMBOLS = {"m1", "m2", "l1", "l2", "b1", "b2", "g"}


def down_linearization(A, B) -> CheckResult:
    """Check the prelab's pendulum-down linearization ``x_dot = A x + B tau``.

    Parameters
    ----------
    A : 4x4 SymPy Matrix (or nested list) in ``m1, m2, l1, l2, b1, b2, g``
    B : 4x1 SymPy Matrix, for torque input ``tau`` (N m)
        State ``x = [theta1, theta2, theta1_dot, theta2_dot]`` about ``theta2 = 0``.
    """
    name = "pendulum-down linearization"
    if _unanswered(A) or _unanswered(B):
        return CheckResult(name, "unanswered", "not answered yet: fill in A_down and B_down above")
    A_true, B_true = derivation.linearize("down")
    A_up, B_up = derivation.linearize("up")
    samples = _samples(sorted(_MODEL_SYMBOLS))
    _compare_matrix(
        _as_matrix(A, (4, 4), "A_down"), A_true, _MODEL_SYMBOLS, "A_down", samples, A_up
    )
    _compare_matrix(
        _as_matrix(B, (4, 1), "B_down"), B_true, _MODEL_SYMBOLS, "B_down", samples, B_up
    )
    return CheckResult(name, "correct", "A_down and B_down are correct")


def _check_scalar(value, truth, allowed, what, samples) -> None:
    if isinstance(value, sp.MatrixBase | list | tuple | np.ndarray):
        raise AnswerError(f"{what} must be one expression, got {type(value).__name__}")
    for sample in samples:
        got = _evaluate(value, allowed, what, sample)
        want = complex(truth.subs(_symbol_values(truth, allowed, what, sample)))
        if not _close(got, want):
            if _close(got, -want):
                raise AnswerError(f"{what} has the wrong sign")
            raise AnswerError(
                f"{what} should evaluate to {want.real:.6g} at {_fmt(sample)}, yours gives "
                f"{got.real:.6g}"
            )


_ID_SYMBOLS = {"omega_a", "omega_b", "sigma_a", "sigma_b", "K_p", "m0", "r0", "l1"}


def arm_identification(m1, Km, b1) -> CheckResult:
    """Check the identification formulas of handout section 2.1 (errata item 10).

    Parameters
    ----------
    m1, Km, b1 : SymPy expressions
        In ``omega_a, omega_b`` (natural frequencies without and with the added mass, rad/s),
        ``sigma_a, sigma_b`` (decay rates, 1/s), ``K_p`` (V/rad), ``m0`` (kg), ``r0`` (m) and
        ``l1`` (m). ``b1`` may use either decay rate.
    """
    name = "m1, Km, b1 from two oscillation experiments"
    if _unanswered(m1) or _unanswered(Km) or _unanswered(b1):
        return CheckResult(
            name, "unanswered", "not answered yet: fill in m1_expr, Km_expr, b1_expr"
        )
    sol = derivation.identification_solution()
    samples = _samples(sorted(_ID_SYMBOLS))
    # the "b" run must be slower (added mass): make omega_b < omega_a in every sample
    for s in samples:
        s["omega_b"] = 0.5 * s["omega_a"]
        # the two decay rates are consistent when they come from one b1: sigma_b = sigma_a J_a/J_b
        s["sigma_b"] = s["sigma_a"] * s["omega_b"] ** 2 / s["omega_a"] ** 2
    _check_scalar(m1, sol["m1"], _ID_SYMBOLS, "m1_expr", samples)
    _check_scalar(Km, sol["Km"], _ID_SYMBOLS, "Km_expr", samples)
    _check_scalar(b1, sol["b1"], _ID_SYMBOLS, "b1_expr", samples)
    return CheckResult(name, "correct", "m1, Km and b1 are correct")


def pendulum_damping(b2) -> CheckResult:
    """Check ``b2`` in terms of the free swing's decay rate ``sigma`` (1/s), ``m2`` and ``l2``
    (arm held still; :func:`labkit.derivation.free_swing_relations`)."""
    name = "b2 from the pendulum's free swing"
    if _unanswered(b2):
        return CheckResult(name, "unanswered", "not answered yet: fill in b2_expr")
    truth = derivation.free_swing_relations()["b2"]
    allowed = {"sigma", "m2", "l2", "g"}
    _check_scalar(b2, truth, allowed, "b2_expr", _samples(sorted(allowed)))
    return CheckResult(name, "correct", "b2 is correct")

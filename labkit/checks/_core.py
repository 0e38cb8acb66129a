"""The shared core of the self-checks: results, the answer error, SymPy comparison, formatting.

One job: what every notebook's checks have in common. :class:`CheckResult` and
:class:`AnswerError`; reading a student's answer as a SymPy expression (never by running text
as code), as a matrix, or as a number; comparing expressions at seeded random parameter
values; the wording of the messages. The checks themselves live in one module per notebook
(:mod:`.prelab`, :mod:`.identification`, :mod:`.verification`, :mod:`.design`), input checks
in the shared validators of :mod:`labkit.validate`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from numbers import Real
from typing import Any, TypeVar

import numpy as np
import sympy as sp
from sympy.core.function import AppliedUndef
from sympy.logic.boolalg import Boolean

from .. import derivation, validate
from ..params import PendulumParams

__all__ = ["AnswerError", "CheckResult", "answered", "verdict"]

_UNANSWERED = (None, Ellipsis)
# Other spellings students use for the same symbol.
_ALIASES = {"Km": "K_m", "Kp": "K_p"}
_STATE = ("theta1", "theta2", "theta1_dot", "theta2_dot")
_RATES = ("theta1_dot", "theta2_dot", "theta1_ddot", "theta2_ddot")


class AnswerError(AssertionError):
    """A submitted answer is wrong; the message says how."""

    def _render_traceback_(self) -> list[str]:  # IPython shows this instead of a traceback
        return [
            f"\x1b[31mAnswerError\x1b[0m: {self}",
            "(fix the answer above and run both cells again)",
        ]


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


def answered(check, *args, **kwargs) -> bool:
    """Whether ``check(*args, **kwargs)`` says the exercise is solved: True for a correct
    answer, False for an unanswered or a wrong one (never raises an :class:`AnswerError`).

    For a notebook cell after an exercise that would print the exercise's answer: it prints
    it only once the student has found it (``if checks.answered(checks.friction_model, ...)``),
    so *Run All* on the student notebook does not give the answer away."""
    try:
        return bool(check(*args, **kwargs))
    except AnswerError:
        return False


def verdict(check, *args, width: int = 72, **kwargs) -> str:
    """The outcome of ``check(*args, **kwargs)`` as text that never raises: ``[ok] ...``,
    ``[todo] ...`` or ``[wrong] <what is wrong>``, wrapped to ``width`` characters.

    For a graded check cell with partial credit (its hidden tests must still run when the
    answer is wrong, so the visible part may not raise); ``labkit grade-summary`` reads the
    mark."""
    import textwrap

    try:
        text = repr(check(*args, **kwargs))
    except AnswerError as exc:
        text = f"[wrong] {exc}"
    return textwrap.fill(text, width=width, subsequent_indent="  ", break_long_words=False,
                         break_on_hyphens=False)


def _unanswered(value) -> bool:
    if any(value is u for u in _UNANSWERED):
        return True
    if isinstance(value, list | tuple):
        return any(_unanswered(v) for v in value)
    return False


def _samples(names, n: int = 3, seed: int = 20261213) -> list[dict[str, float]]:
    """Random positive test values for the named symbols (reproducible)."""
    rng = np.random.default_rng(seed)
    return [{name: float(rng.uniform(0.3, 3.0)) for name in sorted(names)} for _ in range(n)]


def _fmt_sample(sample: dict[str, float]) -> str:
    return ", ".join(f"{k}={v:.3g}" for k, v in sample.items())


def _fmt_value(z: complex) -> str:
    if not np.isfinite(z):
        return "nan (no finite value)"
    return f"{z.real:.6g}" if abs(z.imag) <= 1e-12 * max(1.0, abs(z)) else f"{z:.6g}"


def _expression(value, what: str, allowed: set[str], hints: dict[str, str]) -> sp.Expr:
    """The answer as a SymPy expression in the allowed symbols, or an AnswerError saying why not."""
    if isinstance(value, list | tuple | np.ndarray | sp.MatrixBase):
        raise AnswerError(
            f"{what} must be one expression, got a {type(value).__name__}"
            + (
                " (sp.solve returns a list: take its element [0])"
                if isinstance(value, list)
                else ""
            )
        )
    if isinstance(value, str | bytes):
        raise AnswerError(
            f"{what} is text ({validate.describe(value)}), not a SymPy expression: write the "
            "expression itself with the notebook's symbols, without quotes (for example "
            "2*sigma*m2*l2**2); the check never runs text as code"
        )
    if _is_boolean(value):
        raise AnswerError(
            f"{what} is an equation or a True/False, not an expression: give only the right-hand "
            "side (for example sp.solve(equation, unknown)[0])"
        )
    try:
        expr = sp.sympify(value, strict=True)  # strict: numbers and SymPy objects only
    except (sp.SympifyError, TypeError, ValueError):
        raise AnswerError(
            f"{what} must be a SymPy expression in the notebook's symbols, got "
            f"{validate.describe(value)}"
        ) from None
    if _is_boolean(expr) or not isinstance(expr, sp.Expr):
        raise AnswerError(f"{what} must be a SymPy expression, got {validate.describe(value)}"
                          + (" (an equation or a True/False)" if _is_boolean(expr) else ""))
    functions = expr.atoms(AppliedUndef, sp.Derivative)
    if functions:
        kind = (
            "functions of time"
            if any(f.has(derivation.symbols().t) for f in functions)
            else ("undefined functions")
        )
        shown = ", ".join(sorted(str(f) for f in functions))
        raise AnswerError(
            f"{what} still contains {kind} ({shown}); write it in the parameters only"
        )
    unknown = sorted(
        {str(s) for s in expr.free_symbols if _ALIASES.get(str(s), str(s)) not in allowed}
    )
    if unknown:
        special = [hints[name] for name in unknown if name in hints]
        if special:
            raise AnswerError(f"{what}: " + "; ".join(dict.fromkeys(special)))
        raise AnswerError(
            f"{what} uses {', '.join(unknown)}, which {'is' if len(unknown) == 1 else 'are'} not "
            f"among the symbols of this exercise ({', '.join(sorted(allowed))}); names must "
            "match exactly (m1, not m_1): use the variables defined in the notebook"
        )
    return expr


def _is_boolean(value) -> bool:
    """An equation, inequality or True/False (a SymPy Symbol is a Boolean too, but also an
    expression: it is not one of these)."""
    if isinstance(value, bool | np.bool_):
        return True
    return isinstance(value, Boolean | sp.Rel) and not isinstance(value, sp.Expr)


def _value(expr: sp.Expr, sample: dict[str, float]) -> complex:
    """``expr`` at ``sample`` as a complex number; NaN where it has no finite value."""
    sub = {s: sample[_ALIASES.get(str(s), str(s))] for s in expr.free_symbols}
    try:
        z = complex(expr.subs(sub).evalf())
    except (TypeError, ValueError, OverflowError, ZeroDivisionError):
        return complex(np.nan, np.nan)
    return z if np.isfinite(z) else complex(np.nan, np.nan)


def _close(a: complex, b: complex, rtol: float = 1e-9) -> bool:
    return bool(abs(a - b) <= rtol * max(1.0, abs(b)))


def _contains_text(value, depth: int = 0) -> bool:
    """Whether a (nested) list, tuple or object array holds text anywhere (nesting deeper
    than a matrix's counts as text: it is not looked into, and never parsed)."""
    if isinstance(value, str | bytes):
        return True
    if depth > 3:
        return True
    if isinstance(value, np.ndarray):
        return value.dtype.kind in "USO" and any(
            _contains_text(v, depth + 1) for v in value.ravel().tolist())
    if isinstance(value, list | tuple):
        return any(_contains_text(v, depth + 1) for v in value)
    return False


def _as_matrix(value, shape: tuple[int, int], what: str) -> sp.Matrix:
    usage = f"a {shape[0]}x{shape[1]} SymPy Matrix (or nested list) of expressions"
    if isinstance(value, str | bytes | dict | set) or _contains_text(value):
        raise AnswerError(f"{what} must be {usage}, got {validate.describe(value)}: write "
                          "SymPy expressions, not text in quotes (the check never runs text "
                          "as code)")
    if not isinstance(value, list | tuple | np.ndarray | sp.MatrixBase):
        raise AnswerError(f"{what} must be {usage}, got {validate.describe(value)}")
    try:
        m = sp.Matrix(value)
    except Exception as exc:  # sympy raises many types for odd input
        raise AnswerError(f"{what} must be {usage}, got {type(value).__name__}: "
                          f"{_one_line(exc)}") from None
    if m.shape != shape:
        if shape[1] == 1 and m.shape == (1, shape[0]):
            m = m.T
        else:
            raise AnswerError(f"{what} must have shape {shape}, yours has shape {m.shape}")
    return m


def _entry_name(what: str, idx: tuple[int, int], rows, cols) -> str:
    where = f"row {rows[idx[0]]}" + (f", column {cols[idx[1]]}" if cols else "")
    return f"{what}[{idx[0]}, {idx[1]}] ({where})"


def _matrix_errors(student, truth, what, allowed, hints, samples, rows, cols) -> list[str]:
    """Descriptions of the wrong entries of a matrix answer (empty if all are right)."""
    wrong = []
    for idx in np.ndindex(*truth.shape):
        expr = _expression(student[idx], f"{what}[{idx[0]}, {idx[1]}]", allowed, hints)
        for sample in samples:
            got, want = _value(expr, sample), _value(truth[idx], sample)
            if _close(got, want):
                continue
            name = _entry_name(what, idx, rows, cols)
            if want != 0 and _close(got, -want):
                wrong.append(f"{name} has the wrong sign")
            elif want != 0 and _close(got, want, rtol=1e-3):
                wrong.append(f"{name} is close but not exact (a rounded coefficient?)")
            else:
                lacks = {str(x) for x in truth[idx].free_symbols} - {
                    _ALIASES.get(str(x), str(x)) for x in expr.free_symbols
                }
                note = f" (it lacks {', '.join(sorted(lacks))})" if lacks else ""
                wrong.append(
                    f"{name} should be {_fmt_value(want)}, yours is {_fmt_value(got)}{note}"
                )
            break
    return wrong


def _matches(student, truth, samples) -> bool:
    try:
        return all(
            _close(_value(sp.sympify(student[idx], strict=True), s), _value(truth[idx], s))
            for idx in np.ndindex(*truth.shape)
            for s in samples
        )
    except (TypeError, KeyError, AttributeError, sp.SympifyError):
        return False


def _summary(wrong: list[str], sample: dict[str, float]) -> str:
    shown = "; ".join(wrong[:4]) + (f"; and {len(wrong) - 4} more" if len(wrong) > 4 else "")
    return (
        f"{len(wrong)} wrong entr{'y' if len(wrong) == 1 else 'ies'}: {shown}. "
        f"(Values at the random test values {_fmt_sample(sample)}; indices count from 0.)"
    )


def _check_scalar(value, truth, what, allowed, hints, samples, variants=()) -> None:
    """Compare one expression with the truth; ``variants`` are (condition, message) pairs:
    if the answer is right only under the condition (a dict of substitutions applied to the
    samples), the message explains the mistake."""
    expr = _expression(value, what, allowed, hints)
    for sample in samples:
        got, want = _value(expr, sample), _value(truth, sample)
        if _close(got, want):
            continue
        for condition, message in variants:
            special = [s | condition(s) for s in samples]
            if all(_close(_value(expr, s), _value(truth, s)) for s in special):
                raise AnswerError(f"{what}: {message}")
        if _close(got, -want):
            raise AnswerError(f"{what} has the wrong sign")
        if _close(got, want, rtol=1e-3):
            raise AnswerError(f"{what} is close but not exact (a rounded coefficient?)")
        raise AnswerError(
            f"{what} should evaluate to {_fmt_value(want)} at the random test values "
            f"{_fmt_sample(sample)}; yours gives {_fmt_value(got)}"
        )


def _nominal(value, what: str, array_hint: str = "") -> float:
    """A number (float, int, NumPy scalar, size-1 array, SymPy number or ufloat) as a finite
    float, or an AnswerError saying what is wrong with it.

    ``array_hint`` is added to the message for an array of several numbers (e.g. "average
    the trials").
    """
    if isinstance(value, np.ndarray | list | tuple) or (
            hasattr(value, "__array__") and not isinstance(value, np.generic)):
        try:
            arr = np.asarray(value, dtype=object)
        except (TypeError, ValueError):
            arr = None
        if arr is None or arr.size != 1:
            size = "several numbers" if arr is None else f"{arr.size} of them"
            raise AnswerError(f"{what} must be one number, got {size}"
                              + (f": {array_hint}" if array_hint else ""))
        value = arr.reshape(-1)[0]
    value = getattr(value, "nominal_value", value)
    if isinstance(value, str | bytes):
        raise AnswerError(f"{what} must be a number, got the text {validate.describe(value)}: "
                          "compute it from the variables instead of typing it in quotes")
    if isinstance(value, bool | np.bool_) or isinstance(value, sp.Basic) and value.free_symbols:
        raise AnswerError(f"{what} must be a number computed from the data, got "
                          f"{validate.describe(value)}")
    if isinstance(value, sp.Expr) and not isinstance(value, sp.Float | sp.Rational):
        value = sp.N(value)  # sqrt(2), pi, ...: a number without symbols
        if isinstance(value, sp.Expr) and value.is_real is False:
            raise AnswerError(f"{what} must be a real number, got {validate.describe(value)}")
    try:
        return validate.real(value, what)
    except validate.InputError as exc:
        if isinstance(value, Real) and not isinstance(value, bool | np.bool_):
            try:
                out = float(value)
            except OverflowError:  # an integer too large for a float: the validator says so
                out = 0.0
            if not np.isfinite(out):
                raise AnswerError(f"{what} is {out}: a division by zero or a negative square "
                                  "root?") from None
        raise AnswerError(str(exc)) from None


def _rclose(a: float, b: float, rtol: float = 1e-6) -> bool:
    """``a`` equals ``b`` to a relative tolerance (for answers of any magnitude, SI units)."""
    return abs(a - b) <= rtol * abs(b) if b != 0 else abs(a) <= rtol


def _one_line(exc: Exception) -> str:
    return " ".join(str(exc).split())




_F = TypeVar("_F", bound=Callable[..., Any])


def checked(check: _F) -> _F:
    """Decorator of every public check: an input the shared validators refuse
    (:class:`labkit.validate.InputError`) reaches the student as an :class:`AnswerError` with
    the same message, shown without a traceback."""
    return functools.wraps(check)(validate.raising(AnswerError)(check))  # type: ignore[return-value]


#: Largest entry of a linearization (SI units: 1/s^2, 1/s, 1/(kg m^2), rad/(V s^2)) that a
#: check computes with; a benchtop pendulum's are about 1e-2 to 1e4.
MODEL_MAX = 1e8


def params_arg(value, what: str = "p") -> PendulumParams:
    """``value`` if it is a :class:`~labkit.params.PendulumParams` of a plausible pendulum,
    else an AnswerError.

    Plausible: its upright linearization (torque and voltage input) has finite entries of at
    most :data:`MODEL_MAX` in magnitude, so that the checks' numerics cannot overflow; a
    parameter set beyond that is a unit slip (grams, millimetres) or a typo.
    """
    from ..model import linearize

    if isinstance(value, dict):
        raise AnswerError(f"{what} must be a PendulumParams (e.g. ident.params), got a dict: "
                          "PendulumParams(**d) builds one from it")
    p = validate.instance(value, what, PendulumParams,
                          hint=" (the identified parameters, e.g. ident.params)")
    try:
        with np.errstate(over="raise", invalid="raise", divide="raise", under="ignore"):
            mats = [*linearize(p, "up"), linearize(p, "up", input="voltage")[1]]
        plausible = all(np.all(np.abs(m) <= MODEL_MAX) for m in mats)
        plausible = plausible and float(np.max(np.abs(mats[2]))) >= 1.0 / MODEL_MAX
    except (FloatingPointError, ZeroDivisionError, OverflowError):
        plausible = False
    if not plausible:
        raise AnswerError(f"{what} = {p} gives a linear model with entries beyond "
                          f"{MODEL_MAX:g} (or a voltage input below {1.0 / MODEL_MAX:g}) in SI "
                          "units, far from any benchtop pendulum: a unit slip (SI: kg, m, "
                          "N m s/rad, N m/V)? Use the identified parameters")
    return p


def real_matrix(value, shape: tuple[int, int], what: str) -> np.ndarray:
    """A numeric matrix answer as a float array of ``shape`` (a column may be given flat or
    as a row), or an AnswerError: shapes, text, symbols, complex and non-finite entries."""
    if isinstance(value, str | bytes):
        raise AnswerError(f"{what} must be a {shape[0]}x{shape[1]} array of numbers, got "
                          f"{validate.describe(value)}: compute it, do not type it in quotes")
    arr = validate.real_array(value, what, finite=False)
    if arr.shape != shape:
        if shape[1] == 1 and arr.shape in ((shape[0],), (1, shape[0])):
            arr = arr.reshape(shape)
        else:
            raise AnswerError(f"{what} must have shape {shape}, yours has shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise AnswerError(f"{what} contains NaN or infinite entries (a division by zero?)")
    return arr

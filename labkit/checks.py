"""Self-checks that the student notebooks call after each exercise.

Each check takes the student's answer and returns a :class:`CheckResult`:

- an unanswered exercise (``...`` or ``None``, the placeholders the notebooks use) gives a
  result that says so and is falsy, without raising, so that "Run All" on a fresh notebook
  runs every cell;
- a correct answer gives a truthy result that says so;
- a wrong answer raises :class:`AnswerError` (an ``AssertionError``) whose message says what
  is wrong without giving the answer away: which entry, the value it should have at random
  test values of the parameters, a sign slip, dropped damping, a rounded coefficient, the
  wrong equilibrium. In a notebook only the message is shown, not a traceback.

Symbolic answers are compared by evaluating both sides at several random parameter sets
(seeded, so the messages are reproducible), with symbols matched by name: a student's own
``sp.symbols("m1")`` works as well as the ones from :func:`labkit.derivation.symbols`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp
from sympy.core.function import AppliedUndef
from sympy.logic.boolalg import Boolean

from . import derivation

__all__ = [
    "AnswerError",
    "CheckResult",
    "down_linearization",
    "arm_identification",
    "pendulum_damping",
    "closed_form_identification",
    "least_sensitive_m1",
    "friction_model",
]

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
    if isinstance(value, bool | Boolean) or isinstance(value, sp.Rel):
        raise AnswerError(
            f"{what} is an equation or a True/False, not an expression: give only the right-hand "
            "side (for example sp.solve(equation, unknown)[0])"
        )
    try:
        expr = sp.sympify(value)
    except (sp.SympifyError, TypeError) as exc:
        raise AnswerError(f"{what} is not a SymPy expression: {exc}") from None
    if isinstance(expr, Boolean | sp.Rel):
        raise AnswerError(f"{what} is an equation or a True/False, not an expression")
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


def _value(expr: sp.Expr, sample: dict[str, float]) -> complex:
    sub = {s: sample[_ALIASES.get(str(s), str(s))] for s in expr.free_symbols}
    return complex(expr.subs(sub).evalf())


def _close(a: complex, b: complex, rtol: float = 1e-9) -> bool:
    return abs(a - b) <= rtol * max(1.0, abs(b))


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
            _close(_value(sp.sympify(student[idx]), s), _value(truth[idx], s))
            for idx in np.ndindex(*truth.shape)
            for s in samples
        )
    except (TypeError, KeyError, AttributeError):
        return False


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
    A = _as_matrix(A, (4, 4), "A_down")
    B = _as_matrix(B, (4, 1), "B_down")
    A_true, B_true = derivation.linearize("down")
    A_up, B_up = derivation.linearize("up")
    samples = _samples(_MODEL_SYMBOLS)
    entries = list(A) + list(B)
    if not any(sp.sympify(e).free_symbols for e in entries):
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


_ID_SYMBOLS = {"omega_a", "omega_b", "sigma_a", "sigma_b", "K_p", "m0", "r0", "l1"}


def arm_identification(m1, Km, b1) -> CheckResult:
    """Check the identification formulas of handout section 2.1 (errata item 10).

    Parameters
    ----------
    m1, Km, b1 : SymPy expressions
        In ``omega_a, omega_b`` (undamped natural frequencies without and with the added mass,
        rad/s), ``sigma_a, sigma_b`` (decay rates, 1/s), ``K_p`` (V/rad), ``m0`` (kg), ``r0``
        (m) and ``l1`` (m). ``b1`` may use either decay rate.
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


def pendulum_damping(b2) -> CheckResult:
    """Check ``b2`` in terms of the free swing's decay rate ``sigma`` (1/s), ``m2`` and ``l2``
    (arm held still; :func:`labkit.derivation.free_swing_relations`)."""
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


# ------------------------------------------------------- notebook 01: system identification


def _nominal(value, what: str, array_hint: str = "") -> float:
    """A number (float, int, NumPy scalar, size-1 array or ufloat) as a float, or an AnswerError.

    ``array_hint`` is added to the message for an array of several numbers (e.g. "average
    the trials").
    """
    if isinstance(value, np.ndarray | list | tuple):
        arr = np.asarray(value, dtype=object)
        if arr.size != 1:
            raise AnswerError(f"{what} must be one number, got {arr.size} of them"
                              + (f": {array_hint}" if array_hint else ""))
        value = arr.reshape(-1)[0]
    value = getattr(value, "nominal_value", value)
    if isinstance(value, str | bytes):
        raise AnswerError(f"{what} must be a number, got the text {value!r}: compute it from the "
                          "variables instead of typing it in quotes")
    if isinstance(value, bool) or isinstance(value, sp.Basic) and value.free_symbols:
        raise AnswerError(f"{what} must be a number computed from the data, got {value!r}")
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise AnswerError(f"{what} must be a number, got {type(value).__name__}") from None
    if not np.isfinite(out):
        raise AnswerError(f"{what} is {out}: a division by zero or a negative square root?")
    return out


def _rclose(a: float, b: float, rtol: float = 1e-6) -> bool:
    """``a`` equals ``b`` to a relative tolerance (for answers of any magnitude, SI units)."""
    return abs(a - b) <= rtol * abs(b) if b != 0 else abs(a) <= rtol


_ROUNDED = 1e-2  # relative: closer than this but not equal reads as a rounded answer


def closed_form_identification(
    m1, Km, b1, *, omega_a, omega_b, sigma_a, sigma_b, Kp, m0, r0, l1, reference_m1=None
) -> CheckResult:
    """Check numbers computed with the two-mass closed form (handout eq. (19), (22)).

    The data are passed explicitly (the notebook keeps them in a dict of its own), so that a
    student who changes ``omega_a`` or ``m0`` in the answer cell does not change the reference.
    Answers are compared to a relative tolerance of 1e-6; the message names the typical slips
    (damped frequencies, grams, the factor 2 of ``sigma = b1/(2J)``, a damping ratio for the
    decay rate, a decay rate paired with the other run's inertia, ``Kp`` per degree, rounding).

    Parameters
    ----------
    m1, Km, b1 : float or ufloat
        The student's values, kg, N m/V, N m s/rad.
    omega_a, omega_b : float or ufloat
        Undamped natural frequencies without / with the added mass, rad/s.
    sigma_a, sigma_b : float or ufloat
        Their decay rates, 1/s (``b1`` may come from either).
    Kp, m0, r0, l1 : float
        Gain (V/rad), added mass (kg), its radius (m), arm length (m).
    reference_m1 : float or ufloat, optional
        An independent estimate of ``m1`` (kg, e.g. the least-squares fit of all runs): data
        whose closed-form ``m1`` is more than 10 % from it were changed, and the check says so.
    """
    name = "closed-form m1, Km, b1 from runs a and b"
    if _unanswered(m1) or _unanswered(Km) or _unanswered(b1):
        return CheckResult(name, "unanswered", "not answered yet: fill in m1_cf, Km_cf, b1_cf")
    sol = derivation.identification_solution()
    sym = sol["symbols"]
    s = derivation.symbols()
    known = {s.Kp: _nominal(Kp, "Kp"), s.m0: _nominal(m0, "m0"), s.r0: _nominal(r0, "r0"),
             s.l1: _nominal(l1, "l1")}
    w = {"a": _nominal(omega_a, "omega_a"), "b": _nominal(omega_b, "omega_b")}
    sg = {"a": _nominal(sigma_a, "sigma_a"), "b": _nominal(sigma_b, "sigma_b")}

    def values(wa, wb):
        sub = {**known, sym.omega_a: wa, sym.omega_b: wb, sym.sigma_a: sg["a"],
               sym.sigma_b: sg["b"]}
        return {k: float(sol[k].subs(sub)) for k in ("m1", "Km", "b1", "b1_from_b")}

    true = values(w["a"], w["b"])
    if reference_m1 is not None:
        ref = _nominal(reference_m1, "reference_m1")
        if not 0.9 < true["m1"] / ref < 1.1:
            raise AnswerError(
                f"the data of this exercise give m1 = {true['m1']:.4g} kg, far from the "
                f"least-squares {ref:.4g} kg: the saved data were changed; run the data cell again")
    wd = {k: np.sqrt(max(w[k] ** 2 - sg[k] ** 2, 0.0)) for k in w}
    damped = values(wd["a"], wd["b"])
    trials = "average the trials (omega_a, omega_b, sigma_a, sigma_b already are trial means)"
    got = {"m1": _nominal(m1, "m1_cf", trials), "Km": _nominal(Km, "Km_cf", trials),
           "b1": _nominal(b1, "b1_cf", trials)}
    wants = {"m1": [true["m1"]], "Km": [true["Km"]], "b1": [true["b1"], true["b1_from_b"]]}
    l1v = known[s.l1]
    jb_over_ja = w["a"] ** 2 / w["b"] ** 2  # (m1 l1^2 + m0 r0^2) / (m1 l1^2), eq. (19)
    msg_damped = ("uses the damped frequencies omega_d; the formulas need the natural "
                  "frequencies omega_n (omega_n^2 = omega_d^2 + sigma^2, errata item 5)")
    msg_grams = ("is 1000 times too large: SI units, masses in kg (m0 = "
                 f"{known[s.m0]:g} kg), not grams")
    slips = {  # key -> [(value, message)], typical mistakes, checked before the generic message
        "m1": [(damped["m1"], msg_damped), (1e3 * true["m1"], msg_grams)],
        "Km": [(damped["Km"], msg_damped),
               (true["Km"] * wd["a"] ** 2 / w["a"] ** 2,
                "uses the damped omega_a: like m1, Km needs the natural frequency omega_n "
                "(omega_n^2 = omega_d^2 + sigma^2, errata item 5)"),
               (true["Km"] * wd["b"] ** 2 / w["b"] ** 2,
                "uses the damped omega_b: like m1, Km needs the natural frequency omega_n "
                "(omega_n^2 = omega_d^2 + sigma^2, errata item 5)"),
               (1e3 * true["Km"], msg_grams)]
        + [(true["Km"] * f, "Kp is in V/rad here (angles in rad, SI), not V/deg")
           for f in (180 / np.pi, np.pi / 180)],
        "b1": [(v, msg_damped) for v in (damped["b1"], damped["b1_from_b"])]
        + [(v / 2, "is half the right value: the decay rate is sigma = b1/(2J)")
           for v in (true["b1"], true["b1_from_b"])]
        + [(v * wk, "treats sigma as a damping ratio: the handout's 'zeta' is the decay rate "
                    "sigma = b1/(2J) in 1/s (errata item 5), so no frequency enters b1")
           for v in (true["b1"], true["b1_from_b"]) for wk in (w["a"], w["b"], wd["a"], wd["b"])]
        + [(true["b1"] * jb_over_ja, "pairs sigma_a with the inertia J_b of run b: each decay "
                                     "rate belongs with the inertia of its own run"),
           (true["b1_from_b"] / jb_over_ja, "pairs sigma_b with the inertia J_a of run a: each "
                                            "decay rate belongs with the inertia of its own run")]
        + [(1e3 * v, msg_grams) for v in (true["b1"], true["b1_from_b"])],
    }
    for key, options in wants.items():
        what = f"{key}_cf"
        if any(_rclose(got[key], want) for want in options):
            continue
        if key == "m1" and got[key] < 0 < true["m1"]:
            raise AnswerError(f"{what} is negative: are runs a (no mass) and b (with m0) swapped?")
        for value, message in slips[key]:
            if _rclose(got[key], value):
                raise AnswerError(f"{what} {message}")
        if any(_rclose(got[key], want * f) for want in options for f in (l1v**2, l1v**-2)):
            raise AnswerError(f"{what} is off by a factor l1^2: check where J = m1 l1^2 + m0 r0^2")
        if any(_rclose(got[key], -want) for want in options):
            raise AnswerError(f"{what} has the wrong sign")
        if any(_rclose(got[key], want, _ROUNDED) for want in options):
            raise AnswerError(f"{what} is close but not exact: compute it from the variables "
                              "(ufloats), not from rounded numbers")
        raise AnswerError(
            f"{what} does not follow from omega_a, omega_b, sigma_a/sigma_b, Kp, m0, r0 and l1 "
            "by eq. (19) and (22) (use the data of the cell above unchanged); check the formula "
            "(prelab exercise 2)")
    return CheckResult(name, "correct", "m1_cf, Km_cf and b1_cf follow from the closed form")


def least_sensitive_m1(m1_best, *, from_frequencies, from_decay_rates) -> CheckResult:
    """Check the choice between two estimates of ``m1`` (handout 2.1: "least sensitive").

    Parameters
    ----------
    m1_best : float or ufloat
        The student's chosen value, kg.
    from_frequencies, from_decay_rates : ufloat
        The estimate from the two frequencies and the one from the two decay rates, with
        their standard errors (from the trial-to-trial scatter). The better choice is the one
        with the smaller relative uncertainty.
    """
    name = "the least sensitive estimate of m1"
    if _unanswered(m1_best):
        return CheckResult(name, "unanswered", "not answered yet: set m1_best")
    got = _nominal(m1_best, "m1_best", "set it to one of the two estimates")
    cands = {"frequencies": from_frequencies, "decay rates": from_decay_rates}
    rel = {k: abs(v.std_dev / v.nominal_value) for k, v in cands.items()}
    best = min(rel, key=rel.get)
    other = "decay rates" if best == "frequencies" else "frequencies"
    if _rclose(got, cands[best].nominal_value):
        return CheckResult(name, "correct",
                           f"m1 from the {best}: relative uncertainty {rel[best]:.2%} against "
                           f"{rel[other]:.2%}")
    if _rclose(got, cands[other].nominal_value):
        raise AnswerError(
            f"that is the estimate from the {other}: compare the relative uncertainties of the "
            "two estimates (and how much each measurement scatters from trial to trial)")
    if any(_rclose(got, c.nominal_value, _ROUNDED) for c in cands.values()):
        raise AnswerError("m1_best is close to one estimate but not equal: assign the variable "
                          "(m1_from_frequencies or m1_from_decay_rates), not a rounded number")
    raise AnswerError("m1_best is neither of the two estimates above: set it to the one you choose")


_FRICTION_MODELS = ("viscous", "coulomb", "combined")


def friction_model(answer, selection) -> CheckResult:
    """Check the friction-model judgement for a free decay.

    Parameters
    ----------
    answer : str
        ``"viscous"``, ``"coulomb"`` or ``"combined"``.
    selection : labkit.fitting.FrictionSelection
        labkit's comparison of the three models on the same data (AIC and F-tests).
    """
    name = "friction model of the pendulum joint"
    if _unanswered(answer):
        return CheckResult(name, "unanswered", "not answered yet: set friction_choice")
    if not isinstance(answer, str) or answer.strip().lower() not in _FRICTION_MODELS:
        raise AnswerError(f"friction_choice must be one of {', '.join(map(repr, _FRICTION_MODELS))}"
                          f", got {answer!r}")
    answer = answer.strip().lower()
    if answer == selection.best:
        return CheckResult(name, "correct", f"the data support the {answer} model")
    d = selection.delta_aic[answer]
    raise AnswerError(
        f"the data do not support {answer!r} as the best model: its AIC is {d:.0f} above the "
        "best model's (above 10 means essentially no support); read the delta AIC and the F-test "
        "p-values")


# ------------------------------------------------------------------ controller design (notebook 03)

__all__ += ["matched_gain", "voltage_limited_poles"]


_GAIN_RTOL = 1e-5  # relative, entry by entry: a gain printed to 6 significant figures passes
_GAIN_ROUNDED = 5e-3  # relative, entry by entry: closer than this reads as rounding
_K_NAMES = ("k1", "k2", "k3", "k4")


def _numeric_gain(K, what: str) -> np.ndarray:
    usage = "4 numbers (a list, an array or a SymPy Matrix of numbers)"
    if isinstance(K, dict):
        raise AnswerError(f"{what} must be {usage}; sp.solve returned a dict: use "
                          "[sol[k] for k in ks] with your symbols ks = k1..k4")
    if isinstance(K, list | tuple) and K and all(isinstance(v, dict) for v in K):
        raise AnswerError(f"{what} must be {usage}; sp.solve returned a list of dicts: use "
                          "[sol[0][k] for k in ks] with your symbols ks = k1..k4")
    if isinstance(K, sp.MatrixBase):
        K = list(K)
    try:
        flat = np.asarray(K, dtype=object).ravel()
    except (TypeError, ValueError):
        flat = None
    if flat is not None:
        free = sorted({str(s) for v in flat if isinstance(v, sp.Basic) for s in v.free_symbols})
        if free:
            raise AnswerError(f"{what} still contains the symbols {', '.join(free)}: substitute "
                              "the solved values (e.g. [sol[k] for k in ks])")
    try:
        if flat is None or any(isinstance(v, str | bytes | bool) for v in flat):
            raise TypeError
        arr = np.array([complex(v) for v in flat])
    except (TypeError, ValueError):
        raise AnswerError(f"{what} must be {usage}, got {type(K).__name__}; substitute the "
                          "solved k values") from None
    if arr.size != 4:
        raise AnswerError(f"{what} must have 4 entries [k1, k2, k3, k4], yours has {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise AnswerError(f"{what} contains NaN or infinite entries")
    if np.any(np.abs(arr.imag) > 1e-9 * max(float(np.max(np.abs(arr))), 1e-300)):
        raise AnswerError(f"{what} has complex entries: the gains of a real model are real "
                          "(keep conjugate poles in pairs, or take the real solution)")
    return arr.real.reshape(1, 4)


def _gain_error(K: np.ndarray, want: np.ndarray) -> np.ndarray:
    """Relative error of each entry of K against ``want`` (both shape (1, 4))."""
    floor = 1e-12 * float(np.max(np.abs(want)))
    return (np.abs(K - want) / np.maximum(np.abs(want), floor))[0]


def _place_or_none(A, B, poles):
    from . import design

    try:
        return design.place(A, B, poles)
    except (design.PlacementError, ValueError):
        return None


def _decay_rate_reading(poles: np.ndarray) -> np.ndarray | None:
    """The poles of ``s^2 + 2 zeta s + omega_n^2`` (the handout's zeta, a decay rate, read as
    the damping ratio; erratum 5) for each conjugate pair of ``poles``; None without pairs."""
    from . import design

    poles = np.asarray(poles, dtype=complex)
    pairs = poles[poles.imag > 0]
    if pairs.size == 0:
        return None
    real = poles[np.abs(poles.imag) <= 1e-12 * np.max(np.abs(poles))]
    zeta, omega = design.damping_ratios(pairs), np.abs(pairs)
    alt = [np.roots([1.0, 2.0 * z, w**2]) for z, w in zip(zeta, omega, strict=True)]
    return np.concatenate([real, *alt])


def matched_gain(K, A, B, poles, *, Km: float | None = None, params=None) -> CheckResult:
    """Check a gain found by matching the coefficients of ``det(sI - (A - B K))`` (eq. (29)).

    Right when every entry agrees with :func:`labkit.design.place` to a relative
    ``1e-5`` (a gain printed to 6 significant figures passes). A wrong answer's message
    compares entry by entry, names the wrong entries and shows the poles the gain actually
    places; it recognizes a sign slip, a gain in the voltage input's units, the pendulum
    angle measured the other way (erratum 3), the handout's decay-rate "zeta" read as the
    damping ratio (erratum 5), rounding, a spurious floating-point root of ``sp.solve``, and
    with ``params`` a design on the hanging or on the undamped model, and SymPy output that
    was not substituted (symbols, the dicts of ``sp.solve``).

    Parameters
    ----------
    K : 4 numbers
        The student's gain for ``u = -K x`` (eq. (26)), in the units of B's input.
    A, B : array_like
        The linearization it was designed on (shapes (4, 4) and (4, 1)).
    poles : array_like
        The chosen closed-loop poles, 1/s.
    Km : float, optional
        N m/V; lets the check recognize a gain in the other input's units (default
        ``params.Km`` when ``params`` is given).
    params : PendulumParams, optional
        The parameters A, B come from (torque input): lets the check recognize a design on the
        hanging linearization or on the model without damping.
    """
    from . import design
    from .model import linearize
    from .report import fmt_poles as _fmt_poles

    name = "K by matching the coefficients of the characteristic polynomial"
    if _unanswered(K):
        return CheckResult(name, "unanswered", "not answered yet: fill in K_matched")
    K = _numeric_gain(K, "K_matched")
    if Km is None and params is not None:
        Km = params.Km
    poles = np.asarray(poles, dtype=complex).ravel()
    want = _place_or_none(A, B, poles)
    if want is None:
        raise AnswerError("the check cannot place the poles it was given: run the cells above "
                          "again (and do not reassign A, B, p or designs)")
    err = _gain_error(K, want)
    if err.max() <= _GAIN_RTOL:
        return CheckResult(name, "correct", "K_matched places the poles where you chose, as "
                                            "design.place does")
    got = design.closed_loop_poles(A, B, K)
    places = (f"K_matched places the closed-loop poles at {_fmt_poles(got, 3)}, not at "
              f"{_fmt_poles(np.sort_complex(poles), 3)}")

    def like(other) -> bool:
        return other is not None and _gain_error(K, other).max() <= _GAIN_ROUNDED

    if float(np.max(np.abs(K))) > 1e3 * float(np.max(np.abs(want))):
        raise AnswerError(f"huge gains (largest |k| = {np.max(np.abs(K)):.1e}): a spurious root "
                          "of sp.solve in floating point; see the tip (exact rationals, "
                          "sp.Rational)")
    if like(-want):
        raise AnswerError("every entry has the wrong sign: the law is u = -K x (eq. (26)), so "
                          "the closed loop is A - B K (eq. (28))")
    if like(want * np.array([[1.0, -1.0, 1.0, -1.0]])):
        raise AnswerError("k2 and k4 (the pendulum's gains) have the wrong sign: phi = theta2 - "
                          "pi is measured in the same sense as theta2 (erratum 3); use the A, B "
                          f"given. {places}")
    if like(want * np.array([[-1.0, 1.0, -1.0, 1.0]])):
        raise AnswerError("k1 and k3 (the arm's gains) have the wrong sign: the law is u = -K x "
                          f"(eq. (26)) with the A, B given. {places}")
    if Km is not None:
        if like(want / Km):
            raise AnswerError("yours is in V/rad and V s/rad (designed with the voltage input "
                              "B_u = Km B); this exercise uses the torque-input B of eq. (16): "
                              "K_tau = Km K_u (N m/rad, N m s/rad)")
        if like(want * Km):
            raise AnswerError("yours is K_tau multiplied by Km; the torque-input B of eq. (16) "
                              "gives K_tau directly (N m/rad, N m s/rad)")
    if params is not None:
        if like(_place_or_none(*linearize(params, "down"), poles)):
            raise AnswerError("K_matched is designed on the hanging (down) linearization; "
                              "this exercise is about the upright one (A, B of eq. (15)-(16), "
                              f"section 2). {places}")
        undamped = params.with_(b1=0.0, b2=0.0)
        if like(_place_or_none(*linearize(undamped, "up"), poles)):
            raise AnswerError("K_matched is designed on the model without damping (b1 = b2 = 0); "
                              f"use A, B of section 2 with the identified b1, b2. {places}")
    alt = _decay_rate_reading(poles)
    if alt is not None and like(_place_or_none(A, B, alt)):
        raise AnswerError("you used s^2 + 2 zeta s + omega_n^2, the handout's form of eq. (20) "
                          "where zeta is a decay rate in 1/s (erratum 5); with the damping "
                          f"ratio a pair is s^2 + 2 zeta omega_n s + omega_n^2. {places}")
    off = [f"{n} by {e:.1e}" for n, e in zip(_K_NAMES, err, strict=True) if e > _GAIN_RTOL]
    for d in range(1, 12):  # rounded to d decimal places: the small entries keep few figures
        if np.any(K != 0) and np.array_equal(K, np.round(want, d)):
            raise AnswerError(f"close but not exact: your gains look rounded to {d} decimal "
                              f"places (relative errors: {', '.join(off)}), which leaves the "
                              "small entries few significant figures; keep full precision. "
                              f"{places}")
    if err.max() <= _GAIN_ROUNDED:
        raise AnswerError(f"close but not exact (relative errors: {', '.join(off)}): rounded "
                          "coefficients or poles? Keep full precision until the end (6 "
                          f"significant figures are enough). {places}")
    wrong = [n for n, e in zip(_K_NAMES, err, strict=True) if e > _GAIN_ROUNDED]
    raise AnswerError(f"{', '.join(wrong)} {'is' if len(wrong) == 1 else 'are'} wrong. {places}: "
                      "compare the coefficients of det(sI - (A - B K)) with those of your "
                      "desired polynomial, power by power")


def _one_line(exc: Exception) -> str:
    return " ".join(str(exc).split())


def _slow_pole_advice(poles: np.ndarray) -> str:
    """What to change about the slowest closed-loop pole (for a settling-time message)."""
    poles = np.asarray(poles, dtype=complex)
    s = poles[int(np.argmax(poles.real))]
    decay = 4.0 / abs(s.real)
    zeta = -s.real / abs(s)
    if abs(s.imag) > 1e-9 * abs(s) and zeta < 0.5:
        return (f"the least-damped pair (zeta = {zeta:.2f}, Re s = {s.real:.2f} 1/s) decays too "
                f"slowly (4/|Re s| ~ {decay:.1f} s): raise its zeta or omega_n")
    return (f"the slowest poles (Re s = {s.real:.2f} 1/s; 4/|Re s| ~ {decay:.1f} s, longer for "
            "repeated poles and a far arm swing) are too slow: move them left")


def voltage_limited_poles(poles, p, *, tilt: float = 0.1, settling_max: float = 3.0,
                          u_max: float | None = None) -> CheckResult:
    """Check a pole choice against the rig's limits, on the nonlinear model.

    No pole may be beyond the rig's bandwidth (tested first, without simulating); then the
    poles are placed (:func:`labkit.design.place`) and evaluated
    (:func:`labkit.design.evaluate`) from ``tilt`` with the rig's rate and saturation. Right
    when the nonlinear model recovers, the controller never asks for more than ``u_max`` and
    the response settles within ``settling_max``. A wrong choice's message says which way to
    move the poles (:func:`labkit.design.saturation_cause`: too fast, too slow, too lightly
    damped).

    Parameters
    ----------
    poles : 4 numbers
        Closed-loop poles, 1/s (complex ones in conjugate pairs).
    p : PendulumParams
        The identified parameters.
    tilt : float, optional
        Initial tilt, rad (default 0.1).
    settling_max : float, optional
        Longest allowed 2 % settling time, s (default 3).
    u_max : float, optional
        Voltage limit, V (default the rig's, :data:`labkit.design.RIG_U_MAX`).
    """
    from . import design
    from .model import linearize
    from .report import fmt_poles as _fmt_poles

    name = "closed-loop poles under the voltage limit"
    if _unanswered(poles):
        return CheckResult(name, "unanswered", "not answered yet: fill in my_poles")
    u_max = design.RIG_U_MAX if u_max is None else u_max
    try:
        arr = np.asarray(poles, dtype=complex).ravel()
    except (TypeError, ValueError):
        raise AnswerError(f"my_poles must be 4 numbers (1/s), got {poles!r}") from None
    if arr.size != 4:
        raise AnswerError(f"my_poles must be 4 poles (the model has 4 states), got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise AnswerError("my_poles contains NaN or infinite entries")
    if np.any(arr.real >= 0):
        hint = ""
        if np.all(arr.imag == 0) and np.all(arr.real > 0):
            hint = ("; my_poles are the poles s in 1/s, not (zeta, omega_n): use "
                    "design.poles_from_specs(zeta, omega_n)")
        raise AnswerError("every closed-loop pole needs a negative real part (stability, "
                          f"handout section 2.3){hint}")
    fastest = float(np.max(np.abs(arr)))
    if fastest > design.RIG_BANDWIDTH:
        raise AnswerError(f"a pole at |s| = {fastest:.3g} rad/s, beyond the rig's bandwidth of "
                          f"{design.RIG_BANDWIDTH:g} rad/s: faster than its velocity estimate "
                          "can follow (handout section 2.3); choose slower poles")
    A, B = linearize(p, "up", input="voltage")
    try:
        K = design.place(A, B, arr)
    except design.PlacementError as exc:
        raise AnswerError(f"these poles cannot be placed reliably: {_one_line(exc)}") from None
    ev = design.evaluate(p, K, input="voltage", tilts=[tilt], u_max=u_max)
    run = ev.runs.iloc[0]
    t_end = float(ev.response.t[-1])
    if not run["stabilized"]:
        if np.isnan(run["fall_time"]):
            raise AnswerError(f"from a tilt of {tilt:g} rad it is still moving after {t_end:g} "
                              f"s: {_slow_pole_advice(ev.poles)}")
        _, why = design.saturation_cause(run, ev.poles, u_max=u_max)
        raise AnswerError(f"from a tilt of {tilt:g} rad the nonlinear model with saturation "
                          f"falls over after {run['fall_time']:.2f} s: {why}")
    if run["peak_voltage"] > u_max:
        kind, why = design.saturation_cause(run, ev.poles, u_max=u_max)
        peak = "" if kind == "fast" else f" (up to {run['peak_voltage']:.1f} V)"
        raise AnswerError(f"from a tilt of {tilt:g} rad {why}{peak}")
    if run["settling_time"] > settling_max:
        if np.isinf(run["settling_time"]):
            head = f"it has not settled to 2 % within the {t_end:g} s simulated"
        else:
            head = (f"it settles (2 %) in {run['settling_time']:.1f} s; the exercise asks for "
                    f"{settling_max:g} s or less")
        raise AnswerError(f"{head}: {_slow_pole_advice(ev.poles)}")
    return CheckResult(
        name, "correct",
        f"{_fmt_poles(ev.poles, 2)}: peak {run['peak_voltage']:.2f} V from {tilt:g} rad, "
        f"settles in {run['settling_time']:.2f} s",
    )


# ------------------------------------------------------------ model verification (notebook 02)

__all__ += ["prediction_linearization", "linear_validity_limit", "largest_discrepancy"]


def _numeric_matrix(value, shape: tuple[int, int], what: str) -> np.ndarray:
    try:
        if isinstance(value, sp.MatrixBase):
            value = [[float(v) for v in row] for row in value.tolist()]
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise AnswerError(f"{what} must be a {shape[0]}x{shape[1]} array of numbers, got "
                          f"{type(value).__name__}") from None
    if arr.shape != shape:
        if shape[1] == 1 and arr.shape in ((shape[0],), (1, shape[0])):
            arr = arr.reshape(shape)
        else:
            raise AnswerError(f"{what} must have shape {shape}, yours has shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise AnswerError(f"{what} contains NaN or infinite entries (a division by zero?)")
    return arr


def prediction_linearization(A, B, p) -> CheckResult:
    """Check the numeric pendulum-down model ``x_dot = A x + B u`` used for prediction.

    Parameters
    ----------
    A : array_like, shape (4, 4)
    B : array_like, shape (4, 1)
        For the computer output ``u`` in V (``B = Km B_tau``, errata item 4), state
        ``[theta1, theta2, theta1_dot, theta2_dot]`` about hanging (``theta2 = 0``).
    p : labkit.params.PendulumParams
        The identified parameters the matrices are evaluated at.
    """
    from .model import linearize

    name = "pendulum-down model for prediction"
    if _unanswered(A) or _unanswered(B):
        return CheckResult(name, "unanswered", "not answered yet: fill in A_pred and B_pred")
    A = _numeric_matrix(A, (4, 4), "A_pred")
    B = _numeric_matrix(B, (4, 1), "B_pred")
    A0, B0 = linearize(p, "down", input="voltage")
    A_up, B_up = linearize(p, "up", input="voltage")

    def same(x, y):
        return np.allclose(x, y, rtol=1e-6, atol=1e-12 * max(1.0, float(np.abs(y).max())))

    a_ok, b_ok = same(A, A0), same(B, B0)
    if a_ok and b_ok:
        return CheckResult(name, "correct", "A_pred and B_pred are the down model at p")
    if same(A, A_up) and (same(B, B_up) or same(B, B_up / p.Km)):
        raise AnswerError("this is the UPRIGHT linearization (eq. (16)); about hanging "
                          "cos(theta2) = +1 and sin(theta2) = theta2")
    if a_ok and same(B, B0 / p.Km):
        raise AnswerError("B_pred is for the torque input tau; the rig's input is the computer "
                          "output u in V, tau = Km u (errata item 4): multiply by Km")
    undamped = p.with_(b1=0.0, b2=0.0)
    if same(A, linearize(undamped, "down")[0]) and not a_ok:
        raise AnswerError("A_pred has no damping terms: keep b1 and b2 (eq. (11))")
    wrong = []
    for (mat, truth, what) in ((A, A0, "A_pred"), (B, B0, "B_pred")):
        for idx in np.ndindex(*truth.shape):
            got, want = mat[idx], truth[idx]
            if np.isclose(got, want, rtol=1e-6, atol=1e-12 * max(1.0, abs(want))):
                continue
            if want != 0 and np.isclose(got, -want, rtol=1e-6):
                wrong.append(f"{what}[{idx[0]}, {idx[1]}] has the wrong sign")
            elif want != 0 and np.isclose(got, want, rtol=1e-2):
                wrong.append(f"{what}[{idx[0]}, {idx[1]}] is close but not equal (rounded?)")
            else:
                wrong.append(f"{what}[{idx[0]}, {idx[1]}] is wrong")
    shown = "; ".join(wrong[:4]) + (f"; and {len(wrong) - 4} more" if len(wrong) > 4 else "")
    order = (" Many entries wrong: is the state order x = [theta1, theta2, theta1_dot, "
             "theta2_dot] (angles first, then rates)?" if len(wrong) > 4 else "")
    raise AnswerError(f"{len(wrong)} wrong entr{'y' if len(wrong) == 1 else 'ies'}: {shown} "
                      f"(indices count from 0; use the identified p, SI units).{order}")


def linear_validity_limit(answer, angles, fits, *, threshold: float) -> CheckResult:
    """Check the largest initial angle up to which the linear model keeps a given fit.

    Parameters
    ----------
    answer : float
        The student's angle, rad: one of ``angles``.
    angles : array_like
        The initial angles of the sweep, rad, increasing.
    fits : array_like
        The linear model's fit (%) at each angle.
    threshold : float
        The fit (%) the exercise asks for.
    """
    name = f"where the linear model stops reaching {threshold:g} % fit"
    if _unanswered(answer):
        return CheckResult(name, "unanswered", "not answered yet: set angle_limit")
    got = _nominal(answer, "angle_limit")
    angles = np.asarray(angles, dtype=float)
    fits = np.asarray(fits, dtype=float)
    ok = fits >= threshold
    if not ok[0]:
        raise AnswerError(f"even the smallest angle of the sweep misses {threshold:g} %: the "
                          "sweep does not bracket the limit")
    last = int(np.argmin(ok)) - 1 if not ok.all() else ok.size - 1
    want = float(angles[last])
    if np.isclose(got, want, rtol=1e-6, atol=1e-12):
        return CheckResult(name, "correct", f"up to {want:g} rad ({np.degrees(want):.0f} deg)")
    if np.isclose(got, np.degrees(want), rtol=1e-6) or got > angles.max():
        raise AnswerError(f"angle_limit = {got:g} is above the sweep's largest angle "
                          f"({angles.max():g} rad): that looks like degrees; give the angle in "
                          "rad, one of the sweep's initial angles")
    near = np.isclose(angles, got, rtol=1e-6, atol=1e-12)
    if not near.any():
        below, above = angles[angles < got], angles[angles > got]
        between = (f" (it lies between {below.max():g} and {above.min():g})"
                   if below.size and above.size else "")
        raise AnswerError(
            f"angle_limit = {got:g} rad is not one of the sweep's initial angles{between}: the "
            "sweep only tested its own angles, so pick the last of them (an entry of "
            "sweep.index) whose fit still reaches the threshold")
    i = int(np.flatnonzero(near)[0])
    if fits[i] < threshold:
        raise AnswerError(f"at {got:g} rad the linear model reaches only {fits[i]:.1f} %: "
                          "below the threshold")
    raise AnswerError(f"the linear model still reaches {threshold:g} % above {got:g} rad: look "
                      "for the last angle before the fit first drops below it")


def largest_discrepancy(answer, gains) -> CheckResult:
    """Check which effect, once modelled, improves a prediction most.

    Parameters
    ----------
    answer : str
        The student's choice: a key of ``gains`` (case and spacing are ignored).
    gains : dict of str to float
        Effect to the fit it is worth, percentage points: the drop in fit when the effect is
        removed from the full model, computed in the notebook.
    """
    name = "the largest discrepancy between theory and experiment"
    if _unanswered(answer):
        return CheckResult(name, "unanswered", "not answered yet: set main_discrepancy")
    options = ", ".join(map(repr, gains))
    keys = {" ".join(k.lower().split()): k for k in gains}  # case and spacing ignored
    key = keys.get(" ".join(answer.lower().split())) if isinstance(answer, str) else None
    if key is None:
        raise AnswerError(f"main_discrepancy must be one of {options}, got {answer!r}")
    best = max(gains, key=gains.get)
    if key == best:
        return CheckResult(name, "correct",
                           f"{key}: {gains[key]:.1f} points of fit lost when it is left out")
    raise AnswerError(f"leaving out {key!r} costs {gains[key]:.1f} points; another effect costs "
                      "more: read the table of the fit lost when each effect is removed from the "
                      "full model (the printed `gains`)")

"""Checks of notebook 03 (controller design): controllability, the matched gain, the rig
gains, the student's own designs and the redesign on the rod-corrected model.

One job: notebook 03's exercises. :func:`controllability_matrix` checks the controllability
matrix, its rank and its condition number (handout section 2.3, "if the system is
controllable"); :func:`matched_gain` compares a gain found by matching the coefficients of
the characteristic polynomial (handout eq. (28)-(29)) with :func:`labkit.design.place`, entry
by entry; :func:`rig_gain_conversion` checks ``K -> Kp1..Kd2`` (eq. (27));
:func:`voltage_limited_poles` tries one pole choice and :func:`own_designs` several, criterion
by criterion, on the nonlinear model with the rig's rate and saturation (handout section
2.3); :func:`rod_redesign` checks the rod-corrected model of notebook 02, the poles the
point-mass gains give on it and the redesign. labkit's design code is imported when a check
runs, so that notebook 00 does not load it.
"""

from __future__ import annotations

import math

import numpy as np
import sympy as sp

from .. import validate
from ._core import (
    MODEL_MAX,
    AnswerError,
    CheckResult,
    _nominal,
    _one_line,
    _unanswered,
    checked,
    params_arg,
    real_matrix,
)

__all__ = ["controllability_matrix", "matched_gain", "observer_poles", "own_designs",
           "rig_gain_conversion", "rod_redesign", "voltage_limited_poles"]


_GAIN_RTOL = 1e-5  # relative, entry by entry: a gain printed to 6 significant figures passes
_GAIN_ROUNDED = 5e-3  # relative, entry by entry: closer than this reads as rounding
_K_NAMES = ("k1", "k2", "k3", "k4")
_POLE_MAX = 1e6  # 1/s: a pole beyond this is no design for a sampled loop (a unit slip)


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
        if flat is None or any(isinstance(v, str | bytes | bool | np.bool_) for v in flat):
            raise TypeError
        arr = np.array([complex(v) for v in flat], dtype=complex)
    except (TypeError, ValueError, OverflowError):
        raise AnswerError(f"{what} must be {usage}, got {validate.describe(K)}; substitute the "
                          "solved k values") from None
    if arr.size != 4:
        raise AnswerError(f"{what} must have 4 entries [k1, k2, k3, k4], yours has {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise AnswerError(f"{what} contains NaN or infinite entries")
    with np.errstate(over="ignore"):
        largest = float(np.max(np.abs(arr)))
    if np.any(np.abs(arr.imag) > 1e-9 * max(largest, 1e-300)):
        raise AnswerError(f"{what} has complex entries: the gains of a real model are real "
                          "(keep conjugate poles in pairs, or take the real solution)")
    return arr.real.reshape(1, 4)


def _column(value, what: str) -> np.ndarray:
    """A 4x1 input matrix (also given flat or as a row) as a float array."""
    arr = validate.real_array(value, what, max_abs=MODEL_MAX)
    if arr.shape in ((4,), (1, 4)):
        arr = arr.reshape(4, 1)
    if arr.shape != (4, 1):
        raise AnswerError(f"{what} must have shape (4, 1), got shape {arr.shape}")
    if float(np.max(np.abs(arr))) < 1.0 / MODEL_MAX:
        raise AnswerError(f"{what} has no entry above {1.0 / MODEL_MAX:g} in magnitude: the "
                          "input does not reach the model (use the B of the cells above)")
    return arr


def _gain_error(K: np.ndarray, want: np.ndarray) -> np.ndarray:
    """Relative error of each entry of K against ``want`` (both shape (1, 4))."""
    floor = max(1e-12 * float(np.max(np.abs(want))), 1e-300)
    with np.errstate(over="ignore"):
        return (np.abs(K - want) / np.maximum(np.abs(want), floor))[0]


def _place_or_none(A, B, poles):
    from .. import design

    try:
        with np.errstate(over="raise", invalid="raise", divide="raise", under="ignore"):
            K = design.place(A, B, poles)
    except (design.PlacementError, ValueError, np.linalg.LinAlgError, FloatingPointError,
            OverflowError, ZeroDivisionError):
        return None
    return K if np.all(np.isfinite(K)) else None


def _decay_rate_reading(poles: np.ndarray) -> np.ndarray | None:
    """The poles of ``s^2 + 2 zeta s + omega_n^2`` (the handout's zeta, a decay rate, read as
    the damping ratio; erratum 5) for each conjugate pair of ``poles``; None without pairs."""
    from .. import design

    poles = np.asarray(poles, dtype=complex)
    pairs = poles[poles.imag > 0]
    if pairs.size == 0:
        return None
    real = poles[np.abs(poles.imag) <= 1e-12 * np.max(np.abs(poles))]
    zeta, omega = design.damping_ratios(pairs), np.abs(pairs)
    alt = [np.roots([1.0, 2.0 * z, w**2]) for z, w in zip(zeta, omega, strict=True)]
    return np.concatenate([real, *alt])


@checked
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
        The linearization it was designed on (shapes (4, 4) and (4, 1), real, finite, entries
        at most 1e8 in magnitude).
    poles : array_like
        The 4 chosen closed-loop poles, 1/s (at most 1e6 in magnitude).
    Km : float, optional
        N m/V; lets the check recognize a gain in the other input's units (default
        ``params.Km`` when ``params`` is given).
    params : PendulumParams, optional
        The parameters A, B come from (torque input): lets the check recognize a design on the
        hanging linearization or on the model without damping.

    Returns
    -------
    CheckResult
        Correct, or unanswered for the placeholders.

    Raises
    ------
    AnswerError
        A wrong gain (the message names the mistake), a gain that is not 4 real numbers, or
        references that are not what the notebook passes (shapes, text, NaN, a dict for
        ``params``, poles that cannot be placed).
    """
    from .. import design
    from ..model import linearize
    from ..report import fmt_poles as _fmt_poles

    name = "K by matching the coefficients of the characteristic polynomial"
    if _unanswered(K):
        return CheckResult(name, "unanswered", "not answered yet: fill in K_matched")
    A = validate.real_array(A, "A", shape=(4, 4), max_abs=MODEL_MAX)
    B = _column(B, "B")
    poles = validate.array(poles, "poles", shape=(None,), unit="1/s", complex_ok=True,
                           max_abs=_POLE_MAX)
    if poles.size != 4:
        raise AnswerError(f"poles must be 4 closed-loop poles (the model has 4 states), got "
                          f"{poles.size}")
    if params is not None:
        params = params_arg(params, "params")
    if Km is not None:
        Km = validate.positive(Km, "Km", unit="N m/V")
    elif params is not None:
        Km = params.Km
    K = _numeric_gain(K, "K_matched")
    want = _place_or_none(A, B, poles)
    if want is None:
        raise AnswerError("the check cannot place the poles it was given: run the cells above "
                          "again (and do not reassign A, B, p or designs)")
    err = _gain_error(K, want)
    if err.max() <= _GAIN_RTOL:
        return CheckResult(name, "correct", "K_matched places the poles where you chose, as "
                                            "design.place does")
    if float(np.max(np.abs(K))) > 1e3 * float(np.max(np.abs(want))):
        raise AnswerError(f"huge gains (largest |k| = {np.max(np.abs(K)):.1e}): a spurious root "
                          "of sp.solve in floating point; see the tip (exact rationals, "
                          "sp.Rational)")
    got = design.closed_loop_poles(A, B, K)
    places = (f"K_matched places the closed-loop poles at {_fmt_poles(got, 3)}, not at "
              f"{_fmt_poles(np.sort_complex(poles), 3)}")

    def like(other) -> bool:
        return other is not None and _gain_error(K, other).max() <= _GAIN_ROUNDED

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


def _unpaired(poles: np.ndarray) -> complex | None:
    """A complex pole whose conjugate is not among ``poles`` (None if all are paired)."""
    scale = max(float(np.max(np.abs(poles))), 1e-300)
    left = list(poles)
    while left:
        z = left.pop(0)
        if abs(z.imag) <= 1e-9 * scale:
            continue
        match = [i for i, w in enumerate(left) if abs(w - np.conj(z)) <= 1e-9 * scale]
        if not match:
            return complex(z)
        left.pop(match[0])
    return None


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


@checked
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
        Initial tilt, rad (default 0.1); nonzero, below pi/2 in magnitude.
    settling_max : float, optional
        Longest allowed 2 % settling time, s (default 3); > 0.
    u_max : float, optional
        Voltage limit, V (default the rig's, :data:`labkit.design.RIG_U_MAX`); > 0.

    Returns
    -------
    CheckResult
        Correct (with the peak voltage and settling time), or unanswered.

    Raises
    ------
    AnswerError
        Poles the rig cannot follow, that saturate, fall over or settle too slowly (the
        message says which way to move them), poles that are not 4 numbers in conjugate
        pairs, or arguments of the wrong kind (``p`` not a PendulumParams, a ``tilt`` in
        quotes, ...).
    """
    from .. import design
    from ..model import linearize
    from ..report import fmt_poles as _fmt_poles

    name = "closed-loop poles under the voltage limit"
    if _unanswered(poles):
        return CheckResult(name, "unanswered", "not answered yet: fill in my_poles")
    p = params_arg(p, "p")
    tilt = validate.real(tilt, "tilt", unit="rad")
    if not 0 < abs(tilt) < math.pi / 2:
        raise AnswerError(f"tilt must be nonzero and below pi/2 rad (the horizontal) in "
                          f"magnitude, got {tilt!r} rad")
    settling_max = validate.positive(settling_max, "settling_max", unit="s")
    u_max = (design.RIG_U_MAX if u_max is None
             else validate.positive(u_max, "u_max", unit="V"))
    arr = validate.array(poles, "my_poles", unit="1/s", complex_ok=True, finite=False).ravel()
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
    lonely = _unpaired(arr)
    if lonely is not None:
        raise AnswerError(f"my_poles has the complex pole {lonely:.4g} without its conjugate "
                          f"{lonely.conjugate():.4g}: the poles of a real system come in "
                          "conjugate pairs (design.poles_from_specs gives them)")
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


# ------------------------------------------------------------- controllability (section 2.3)

_CTRB_RTOL = 1e-6  # relative, column by column
#: The condition numbers of the other common norms (1, inf, Frobenius) are within a factor n
#: (= 4 states) of the 2-norm's: "of the right size" means within this factor.
_COND_FACTOR = 4.0
_COLUMNS = ("B", "A B", "A^2 B", "A^3 B")


def _column_errors(C: np.ndarray, want: np.ndarray) -> np.ndarray:
    """Relative error of each column of C against ``want`` (both (4, 4))."""
    size = np.maximum(np.max(np.abs(want), axis=0), 1e-300)
    with np.errstate(over="ignore", invalid="ignore"):
        return np.max(np.abs(C - want), axis=0) / size


def _is(C: np.ndarray, want: np.ndarray, rtol: float = _CTRB_RTOL) -> bool:
    return bool(np.all(_column_errors(C, want) <= rtol))


def _matrix_mistake(C: np.ndarray, want: np.ndarray, A: np.ndarray, B: np.ndarray,
                    Km: float | None) -> str:
    """What is wrong with a controllability matrix that is not ``want``."""
    if _is(C, want.T):
        return ("C_ctrb is transposed: its columns (not its rows) are B, A B, A^2 B, A^3 B "
                "(np.hstack or np.column_stack of the four columns)")
    if _is(C, want[:, ::-1]):
        return "C_ctrb has its columns in reverse order: the first is B, the last A^3 B"
    with np.errstate(over="ignore", invalid="ignore"):
        factor = float(np.sum(C * want) / np.sum(want * want))
    if math.isfinite(factor) and factor != 0 and _is(C, factor * want, 1e-6):
        if Km is not None and math.isclose(factor, Km, rel_tol=1e-6):
            return ("C_ctrb is built with the voltage input B_u = Km B; this exercise uses the "
                    "torque-input B of eq. (16) (section 2): rank and condition number do not "
                    "change with a factor, but the matrix asked for is the torque input's")
        if Km is not None and math.isclose(factor, 1.0 / Km, rel_tol=1e-6):
            return ("C_ctrb is the torque-input one divided by Km: use the B of section 2 "
                    "(torque input, eq. (16)) as it is")
        if math.isclose(factor, -1.0, rel_tol=1e-6):
            return "C_ctrb has the wrong sign throughout: use B as it is, not -B"
        return (f"C_ctrb is {factor:.4g} times [B, A B, A^2 B, A^3 B]: use A and B of section 2 "
                "in SI units (rad, rad/s, torque in N m) as they are")
    err = _column_errors(C, want)
    wrong = [j for j in range(4) if err[j] > _CTRB_RTOL]
    squared = np.hstack([B, A @ B, (A**2) @ B, (A**3) @ B])
    if wrong and all(j >= 2 for j in wrong) and _is(C[:, 2:], squared[:, 2:]):
        return ("the columns A^2 B and A^3 B are built with A**2 and A**3, which in NumPy raise "
                "each entry to a power; a matrix power is A @ A (or np.linalg.matrix_power)")
    transposed = np.hstack([B, A.T @ B, A.T @ A.T @ B, A.T @ A.T @ A.T @ B])
    if _is(C, transposed):
        return "C_ctrb is built with A transposed (A.T): use A itself, A @ B, A @ A @ B, ..."
    names = ", ".join(f"column {j} ({_COLUMNS[j]})" for j in wrong)
    return (f"{names} {'is' if len(wrong) == 1 else 'are'} wrong: column j of C_ctrb is A^j B "
            "(j = 0..3), with the A and B of section 2")


def _cond_mistake(cond: float, want: float, C: np.ndarray, A: np.ndarray) -> str | None:
    """What is wrong with a condition number (None when it is of the right size)."""
    if not want > 0 or not math.isfinite(want):
        return None if not math.isfinite(cond) else "ctrb_cond must be inf: C_ctrb is singular"

    def near(value: float, target: float, factor: float = _COND_FACTOR) -> bool:
        return target > 0 and math.isfinite(target) and target / factor <= value <= target * factor

    if cond == math.inf:
        singular_A = not np.linalg.matrix_rank(A) == A.shape[0]
        return ("ctrb_cond = inf says C_ctrb is singular, but it has full rank: give the "
                "condition number of C_ctrb itself (np.linalg.cond(C_ctrb))"
                + ("; A is singular (theta1 does not appear in it): is yours A's?"
                   if singular_A else ""))
    if not math.isfinite(cond) or cond <= 0:
        return (f"ctrb_cond = {cond!r}: a condition number is a finite number >= 1 for a "
                "matrix of full rank (sigma_max / sigma_min of its singular values)")
    if cond < 1.0 and near(cond, 1.0 / want):
        return ("ctrb_cond is below 1: you took sigma_min / sigma_max, the reciprocal; the "
                "condition number is sigma_max / sigma_min (np.linalg.cond)")
    if near(cond, want):
        return None
    if near(cond, want**2):
        return ("ctrb_cond is the condition number of C^T C (or C C^T), the square of C's; "
                "take C_ctrb's own (np.linalg.cond(C_ctrb))")
    with np.errstate(over="ignore", invalid="ignore"):
        cond_A = float(np.linalg.cond(A))
    if near(cond, cond_A, 1.01):
        return "ctrb_cond is the condition number of A, not of the controllability matrix"
    return (f"ctrb_cond = {cond:.3g} is not of the size of the condition number of C_ctrb "
            "(sigma_max / sigma_min of its singular values, np.linalg.cond(C_ctrb))")


@checked
def controllability_matrix(C, rank, cond, A, B, *, Km: float | None = None) -> CheckResult:
    """Check the controllability matrix ``[B, AB, A^2 B, A^3 B]``, its rank and its condition
    number (handout section 2.3: "if the system is controllable (which our system is)").

    Right when ``C`` equals :func:`labkit.design.controllability`'s matrix column by column
    (relative ``1e-6``), ``rank`` its numerical rank and ``cond`` is of the size of its
    2-norm condition number (within a factor 4, so the 1-, inf- and Frobenius-norm ones pass
    too; the message says which one was given). A wrong answer's message names the mistake:
    a transposed matrix or reversed columns, the voltage input ``Km B`` (or another factor),
    element-wise ``A**2`` for the matrix power, ``A.T``, the reciprocal or the square of the
    condition number, the condition number of A.

    Parameters
    ----------
    C : 4x4 numbers
        The student's controllability matrix (torque input, SI units).
    rank : int
        Its rank.
    cond : float
        Its condition number.
    A, B : array_like
        The upright linearization, torque input (shapes (4, 4) and (4, 1), entries at most
        1e8 in magnitude).
    Km : float, optional
        N m/V: lets the check recognize a matrix built with the voltage input ``Km B``.

    Returns
    -------
    CheckResult
        Correct (with the scaling used and what the number means), or unanswered.

    Raises
    ------
    AnswerError
        Each wrong part named (the matrix, the rank, the condition number), or answers and
        references that are not numbers of the right shape.
    """
    from .. import design

    name = "controllability"
    if _unanswered(C) or _unanswered(rank) or _unanswered(cond):
        return CheckResult(name, "unanswered",
                           "not answered yet: fill in C_ctrb, ctrb_rank and ctrb_cond")
    A = validate.real_array(A, "A", shape=(4, 4), max_abs=MODEL_MAX)
    B = _column(B, "B")
    if Km is not None:
        Km = validate.positive(Km, "Km", unit="N m/V")
    C = real_matrix(C, (4, 4), "C_ctrb")
    r = _nominal(rank, "ctrb_rank")
    if r != round(r) or r < 0:
        raise AnswerError(f"ctrb_rank must be a whole number >= 0 (a count of independent "
                          f"columns), got {validate.describe(rank)}")
    c = _nominal(cond, "ctrb_cond") if not (isinstance(cond, float) and cond == math.inf) \
        else math.inf
    try:
        ref = design.controllability(A, B)
    except design.PlacementError as exc:
        raise AnswerError(f"the check cannot build the controllability matrix of the A, B it "
                          f"was given: {_one_line(exc)}") from None
    problems = []
    right_matrix = _is(C, ref.matrix)
    if not right_matrix:
        problems.append(_matrix_mistake(C, ref.matrix, A, B, Km))
    if int(r) != ref.rank:
        problems.append(f"ctrb_rank = {int(r)} is wrong: the rank is the number of singular "
                        "values of C_ctrb that are not zero to rounding "
                        "(np.linalg.matrix_rank)")
    why = _cond_mistake(c, ref.cond, C, A)
    if why is not None:
        problems.append(why)
    if problems:
        raise AnswerError("; ".join(problems))
    which = ""
    if not math.isclose(c, ref.cond, rel_tol=1e-3):
        which = (" (yours is another norm's condition number, of the same size as the 2-norm's"
                 " sigma_max / sigma_min that np.linalg.cond gives)")
    controllable = ("full rank: the pair (A, B) is controllable and the four poles can be "
                    "placed anywhere" if ref.rank == 4 else
                    "rank deficient: the pair (A, B) is not controllable")
    return CheckResult(
        name, "correct",
        f"C_ctrb (torque input, SI units: rad, rad/s, N m) has {controllable}; its condition "
        f"number {c:.2g}{which} depends on the units of the state and says how delicate the "
        "arithmetic of pole placement is, not how hard the rig is to control")


# --------------------------------------------------------------- rig gains (eq. (17), (27))

_RIG_NAMES = ("Kp1", "Kp2", "Kd1", "Kd2")
_RIG_UNITS = {"Kp1": "V/rad", "Kp2": "V/rad", "Kd1": "V s/rad", "Kd2": "V s/rad"}


def _rig_gain_dict(gains, what: str) -> dict[str, float]:
    usage = ("a dict {'Kp1': ..., 'Kp2': ..., 'Kd1': ..., 'Kd2': ...} of numbers (V/rad, "
             "V s/rad), as the rig takes them")
    if not isinstance(gains, dict):
        raise AnswerError(f"{what} must be {usage}, got {validate.describe(gains)}")
    keys = {str(k) for k in gains}
    if keys != set(_RIG_NAMES) or len(gains) != 4:
        missing = [k for k in _RIG_NAMES if k not in keys]
        extra = sorted(keys - set(_RIG_NAMES))
        raise AnswerError(f"{what} must have exactly the keys Kp1, Kp2, Kd1, Kd2"
                          + (f"; missing {', '.join(missing)}" if missing else "")
                          + (f"; unknown {', '.join(extra)}" if extra else ""))
    return {k: _nominal(gains[k], f"{what}[{k!r}]") for k in _RIG_NAMES}


@checked
def rig_gain_conversion(gains, K, Km) -> CheckResult:
    """Check rig gains ``Kp1, Kp2, Kd1, Kd2`` converted from a torque-input K (handout eq. (27)
    inverted: ``[Kp1, Kp2, Kd1, Kd2] = K / Km``).

    Right when every gain agrees with ``K / Km`` to a relative ``1e-6``. A wrong answer's
    message names a Km slip (not divided, multiplied, divided twice), a sign slip (all
    signs, or named gains), the order of K's entries (``[theta1, theta2, theta1_dot,
    theta2_dot]``: Kp1, Kp2, Kd1, Kd2), rounding, or the wrong gains.

    Parameters
    ----------
    gains : dict
        ``{"Kp1", "Kp2"}`` in V/rad and ``{"Kd1", "Kd2"}`` in V s/rad.
    K : array_like, shape (1, 4) or (4,)
        The torque-input gain for ``tau = -K x``, N m/rad and N m s/rad.
    Km : float
        N m/V.

    Returns
    -------
    CheckResult
        Correct, or unanswered for the placeholders.

    Raises
    ------
    AnswerError
        A wrong conversion (the message names the mistake) or input of the wrong kind.
    """
    name = "rig gains (eq. (27))"
    if _unanswered(gains) or (isinstance(gains, dict) and any(
            _unanswered(v) for v in gains.values())):
        return CheckResult(name, "unanswered", "not answered yet: fill in my_rig_gains")
    K = validate.real_array(K, "K", max_abs=MODEL_MAX).ravel()
    if K.size != 4:
        raise AnswerError(f"K must have 4 entries (the gain for tau = -K x), got {K.size}")
    Km = validate.positive(Km, "Km", unit="N m/V")
    got = np.array([_rig_gain_dict(gains, "my_rig_gains")[k] for k in _RIG_NAMES])
    want = K / Km
    floor = max(1e-12 * float(np.max(np.abs(want))), 1e-300)

    def err(other) -> np.ndarray:
        with np.errstate(over="ignore", invalid="ignore"):
            return np.abs(got - other) / np.maximum(np.abs(other), floor)

    def like(other, rtol: float = _GAIN_ROUNDED) -> bool:
        return bool(np.all(err(other) <= rtol))

    e = err(want)
    if np.all(e <= _GAIN_RTOL):
        return CheckResult(name, "correct",
                           "my_rig_gains = K / Km in V/rad and V s/rad (eq. (27))")
    if like(K):
        raise AnswerError("these are K's own numbers (N m/rad, N m s/rad): the rig's gains are "
                          "in volts per rad, so divide by Km (eq. (27): K = Km [Kp1, Kp2, Kd1, "
                          "Kd2])")
    if like(K * Km):
        raise AnswerError("you multiplied K by Km: eq. (27) says K = Km [Kp1, Kp2, Kd1, Kd2], "
                          "so the rig gains are K divided by Km")
    if like(want / Km):
        raise AnswerError("you divided by Km twice: K is in N m/rad (torque input), one "
                          "division by Km (N m/V) gives V/rad")
    if like(-want):
        raise AnswerError("every sign is flipped: eq. (17) and eq. (26) carry the same minus "
                          "sign (tau = -Km (Kp1 theta1 + ...) = -K x), so the rig gains keep "
                          "K's signs")
    if like(want[[0, 2, 1, 3]]):
        raise AnswerError("Kp2 and Kd1 are swapped: K's entries follow the state [theta1, "
                          "theta2, theta1_dot, theta2_dot], i.e. Kp1, Kp2, Kd1, Kd2")
    flipped = [k for k, g, w in zip(_RIG_NAMES, got, want, strict=True)
               if w != 0 and abs(g + w) <= _GAIN_ROUNDED * abs(w)]
    right = [k for k, x in zip(_RIG_NAMES, e, strict=True) if x <= _GAIN_ROUNDED]
    if flipped and len(flipped) + len(right) == 4:
        raise AnswerError(f"{', '.join(flipped)} {'has' if len(flipped) == 1 else 'have'} the "
                          "wrong sign: eq. (27) keeps the sign of each entry of K")
    if like(want):
        off = ", ".join(f"{k} by {x:.1e}" for k, x in zip(_RIG_NAMES, e, strict=True)
                        if x > _GAIN_RTOL)
        raise AnswerError(f"close but not exact (relative errors: {off}): keep full precision "
                          "(rounded K or Km?)")
    wrong = [k for k, x in zip(_RIG_NAMES, e, strict=True) if x > _GAIN_ROUNDED]
    raise AnswerError(f"{', '.join(wrong)} {'is' if len(wrong) == 1 else 'are'} wrong: each "
                      "rig gain is the matching entry of K divided by Km (K = Km [Kp1, Kp2, "
                      "Kd1, Kd2], eq. (27))")


# ------------------------------------------------------ the student's own designs (sec. 2.3)


def _pole_choice(poles, what: str) -> np.ndarray:
    """Four stable poles in conjugate pairs within the bandwidth check's reach, or an
    AnswerError naming ``what``."""
    arr = validate.array(poles, what, unit="1/s", complex_ok=True, finite=False).ravel()
    if arr.size != 4:
        raise AnswerError(f"{what} must be 4 poles (the model has 4 states), got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise AnswerError(f"{what} contains NaN or infinite entries")
    if np.any(arr.real >= 0):
        hint = ""
        if np.all(arr.imag == 0) and np.all(arr.real > 0):
            hint = ("; these are the poles s in 1/s, not (zeta, omega_n): use "
                    "design.poles_from_specs(zeta, omega_n)")
        raise AnswerError(f"{what}: every closed-loop pole needs a negative real part "
                          f"(stability, handout section 2.3){hint}")
    lonely = _unpaired(arr)
    if lonely is not None:
        raise AnswerError(f"{what} has the complex pole {lonely:.4g} without its conjugate "
                          f"{lonely.conjugate():.4g}: the poles of a real system come in "
                          "conjugate pairs (design.poles_from_specs gives them)")
    return arr


def _criteria(poles: np.ndarray, p, tilt: float, settling_max: float, u_max: float,
              A: np.ndarray, B: np.ndarray) -> list[tuple[str, bool, str]]:
    """(criterion, passed, what was measured or what to change) for one pole choice."""
    from .. import design

    fastest = float(np.max(np.abs(poles)))
    band = (fastest <= design.RIG_BANDWIDTH)
    out = [("bandwidth", band,
            f"fastest |s| = {fastest:.3g} rad/s" + ("" if band else
            f", beyond the {design.RIG_BANDWIDTH:g} rad/s the velocity filter follows: "
            "choose slower poles"))]
    if not band:
        return out + [("clamp", False, "not run (beyond the bandwidth)"),
                      ("settling", False, "not run (beyond the bandwidth)")]
    try:
        K = design.place(A, B, poles)
    except design.PlacementError as exc:
        why = f"cannot be placed reliably: {_one_line(exc)}"
        return out + [("clamp", False, why), ("settling", False, why)]
    ev = design.evaluate(p, K, input="voltage", tilts=[tilt], u_max=u_max)
    run = ev.runs.iloc[0]
    t_end = float(ev.response.t[-1])
    if not run["stabilized"]:
        if np.isnan(run["fall_time"]):
            why = f"still moving after {t_end:g} s: {_slow_pole_advice(ev.poles)}"
        else:
            _, cause = design.saturation_cause(run, ev.poles, u_max=u_max)
            why = f"falls after {run['fall_time']:.2f} s: {cause}"
        return out + [("clamp", False, why), ("settling", False, "does not recover")]
    peak = float(run["peak_voltage"])
    if peak <= u_max:
        clamp = (True, f"peak {peak:.2f} V <= {u_max:g} V from {tilt:g} rad")
    else:
        _, cause = design.saturation_cause(run, ev.poles, u_max=u_max)
        clamp = (False, f"peak {peak:.1f} V > {u_max:g} V from {tilt:g} rad: {cause}")
    settle = float(run["settling_time"])
    if settle <= settling_max:
        settling = (True, f"{settle:.2f} s <= {settling_max:g} s")
    else:
        head = (f"not settled to 2 % within the {t_end:g} s simulated" if math.isinf(settle)
                else f"{settle:.1f} s > {settling_max:g} s")
        settling = (False, f"{head}: {_slow_pole_advice(ev.poles)}")
    return out + [("clamp", *clamp), ("settling", *settling)]


@checked
def own_designs(designs, p, *, choice=None, tilt: float = 0.1, settling_max: float = 3.0,
                u_max: float | None = None) -> CheckResult:
    """Check two or three pole choices against the stated criteria, criterion by criterion.

    For each design (a name and 4 closed-loop poles), on the nonlinear model with the rig's
    rate and saturation (:func:`labkit.design.place`, :func:`labkit.design.evaluate`, voltage
    input): **bandwidth**, no pole beyond :data:`labkit.design.RIG_BANDWIDTH` (tested first,
    without simulating); **clamp**, it recovers from ``tilt`` and the controller never asks
    for more than ``u_max``; **settling**, it settles (2 %) within ``settling_max``. Right
    when every design meets every criterion; the message (right or wrong) has one line per
    design with each criterion's verdict and what was measured, and for a failure which way
    to move the poles (:func:`labkit.design.saturation_cause`).

    Parameters
    ----------
    designs : dict
        Two or three designs, ``{name: 4 poles in 1/s}`` (complex ones in conjugate pairs,
        all different).
    p : PendulumParams
        The identified parameters.
    choice : str, optional
        The design to run on the rig: one of the names.
    tilt : float, optional
        Initial tilt, rad (default 0.1); nonzero, below pi/2 in magnitude.
    settling_max : float, optional
        Longest allowed 2 % settling time, s (default 3); > 0.
    u_max : float, optional
        The clamp, V (default :data:`labkit.design.RIG_U_MAX`); > 0.

    Returns
    -------
    CheckResult
        Correct (the per-criterion table), or unanswered.

    Raises
    ------
    AnswerError
        A design that misses a criterion (the table says which and what to change), designs
        that are not two or three sets of 4 stable poles in conjugate pairs, a choice that is
        not one of them, or arguments of the wrong kind.
    """
    from .. import design
    from ..model import linearize
    from ..report import fmt_poles as _fmt_poles

    name = "your designs against the criteria"
    if _unanswered(designs) or _unanswered(choice) or (isinstance(designs, dict) and any(
            _unanswered(v) for v in designs.values())):
        return CheckResult(name, "unanswered",
                           "not answered yet: fill in my_designs and my_choice")
    p = params_arg(p, "p")
    tilt = validate.real(tilt, "tilt", unit="rad")
    if not 0 < abs(tilt) < math.pi / 2:
        raise AnswerError(f"tilt must be nonzero and below pi/2 rad (the horizontal) in "
                          f"magnitude, got {tilt!r} rad")
    settling_max = validate.positive(settling_max, "settling_max", unit="s")
    u_max = (design.RIG_U_MAX if u_max is None
             else validate.positive(u_max, "u_max", unit="V"))
    if not isinstance(designs, dict):
        raise AnswerError(f"my_designs must be a dict {{name: 4 poles}} of two or three "
                          f"designs, got {validate.describe(designs)}")
    if not 2 <= len(designs) <= 3:
        raise AnswerError(f"my_designs must hold two or three designs, yours has "
                          f"{len(designs)}")
    if not all(isinstance(k, str) and k.strip() for k in designs):
        raise AnswerError("the names of my_designs must be short texts, e.g. 'gentle'")
    chosen = validate.choice(choice, "my_choice", list(designs))
    poles = {k: _pole_choice(v, f"my_designs[{k!r}]") for k, v in designs.items()}
    names = list(poles)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            if np.allclose(np.sort_complex(poles[a]), np.sort_complex(poles[b]),
                           rtol=1e-9, atol=0):
                raise AnswerError(f"my_designs[{a!r}] and my_designs[{b!r}] are the same "
                                  "poles: make each design a different choice")
    A, B = linearize(p, "up", input="voltage")
    lines, ok = [], True
    for k, arr in poles.items():
        verdicts = _criteria(arr, p, tilt, settling_max, u_max, A, B)
        ok = ok and all(passed for _, passed, _ in verdicts)
        lines.append(f"{k}: {_fmt_poles(arr, 2)}")
        lines += [f"  {crit} {'ok' if passed else 'MISSED'}: {what}"
                  for crit, passed, what in verdicts]
    table = "\n".join(lines)
    if not ok:
        raise AnswerError(f"not every design meets every criterion:\n{table}")
    return CheckResult(name, "correct", f"every criterion met; on the rig: {chosen!r}\n{table}")


# ----------------------------------------------------- the rod-corrected model (notebook 02)

_POLE_RTOL = 1e-6


def _same_poles(got: np.ndarray, want: np.ndarray, rtol: float = _POLE_RTOL) -> bool:
    from scipy.optimize import linear_sum_assignment

    with np.errstate(over="ignore", invalid="ignore"):
        cost = np.abs(got[:, None] - want[None, :])
    if not np.all(np.isfinite(cost)):
        return False
    rows, cols = linear_sum_assignment(cost)
    scale = max(float(np.max(np.abs(want))), 1e-300)
    return bool(np.all(cost[rows, cols] <= rtol * scale))


def _rod_params_mistake(p_rod, want, p, m_rod: float) -> str | None:
    fields = list(p.to_dict())
    got, ref, orig = p_rod.to_dict(), want.to_dict(), p.to_dict()

    def same(a, b) -> bool:
        return math.isclose(a, b, rel_tol=1e-9)

    changed = [f for f in fields if not same(got[f], orig[f])]
    if all(same(got[f], ref[f]) for f in fields):
        return None
    if not changed:
        return ("p_rod is p unchanged: the arm carries the whole rod mass m_p at its tip, so "
                "its inertia is (m1 + m_p) l1^2, not (m1 + m2) l1^2 (notebook 02, section 5)")
    if changed == ["m1"] and same(got["m1"], p.m1 + m_rod):
        return ("p_rod.m1 = m1 + m_rod counts m2 twice: the model's arm-side inertia is "
                "(m1 + m2) l1^2 already, and it must become (m1 + m_p) l1^2")
    if "m2" in changed:
        return ("p_rod changes m2: the point mass m2 at l2 gets the rod's inertia about its "
                "joint and its gravity torque right (notebook 01); only the arm side is wrong, "
                "so change m1 alone")
    if changed != ["m1"]:
        others = ", ".join(f for f in changed if f != "m1")
        return f"p_rod changes {others}: only m1 changes (p.with_(m1=...))"
    return ("p_rod.m1 is wrong: with it the arm-side mass m1 + m2 must equal the identified "
            "m1 plus the whole rod mass m_p (notebook 02, section 5)")


@checked
def rod_redesign(p_rod, rod_poles, K_rod, *, p, m_rod, K_point, poles) -> CheckResult:
    """Check the rod-corrected model, the poles the point-mass gains give on it, and the
    redesign on it (notebook 02 found the rod's inertia the largest discrepancy).

    The rod-corrected model is notebook 02's: the point mass m2 at l2 keeps the rod's
    inertia about its joint and its gravity torque; the arm carries the whole rod mass
    ``m_rod`` at its tip, so ``m1`` grows by ``m_rod - m2`` (``p.with_(m1=p.m1 + m_rod -
    p.m2)``). Right when ``p_rod`` is that model, ``rod_poles`` are ``eig(A_rod - B_rod
    K_point)`` (torque input; any order, relative ``1e-6``) and ``K_rod`` places ``poles`` on
    the rod model (relative ``1e-5`` per entry). Each wrong part is named with its likely
    mistake (m2 counted twice, m2 changed, the requested poles or the open-loop ones given
    for the obtained ones, the point-mass gain given for the redesign, voltage units).

    Parameters
    ----------
    p_rod : PendulumParams
        The student's rod-corrected model.
    rod_poles : 4 numbers
        The closed-loop poles of the point-mass gain on the rod model, 1/s.
    K_rod : 4 numbers
        The redesign, torque input (N m/rad, N m s/rad).
    p : PendulumParams
        The identified point-mass parameters.
    m_rod : float
        The rod's measured mass, kg.
    K_point : 4 numbers
        The point-mass design's torque-input gain.
    poles : 4 numbers
        The poles it was designed for, 1/s.

    Returns
    -------
    CheckResult
        Correct, or unanswered.

    Raises
    ------
    AnswerError
        The wrong parts, each named, or arguments of the wrong kind.
    """
    from .. import design
    from ..model import linearize

    name = "the rod-corrected model and the redesign"
    if _unanswered(p_rod) or _unanswered(rod_poles) or _unanswered(K_rod):
        return CheckResult(name, "unanswered",
                           "not answered yet: fill in p_rod, rod_poles and K_rod")
    p = params_arg(p, "p")
    m_rod = validate.positive(m_rod, "m_rod", unit="kg")
    if not m_rod > p.m2:
        raise AnswerError(f"m_rod = {m_rod:g} kg must exceed m2 = {p.m2:g} kg (a uniform rod's "
                          "equivalent point mass is 3/4 of its mass): pass the rod's measured "
                          "mass")
    K_point = _numeric_gain(K_point, "K_point")
    poles = validate.array(poles, "poles", shape=(None,), unit="1/s", complex_ok=True,
                           max_abs=_POLE_MAX)
    if poles.size != 4:
        raise AnswerError(f"poles must be 4 closed-loop poles, got {poles.size}")
    p_rod = params_arg(p_rod, "p_rod")
    want_rod = p.with_(m1=p.m1 + m_rod - p.m2)
    A_rod, B_rod = linearize(want_rod, "up")
    problems = []
    why = _rod_params_mistake(p_rod, want_rod, p, m_rod)
    if why is not None:
        problems.append(why)
    got_poles = validate.array(rod_poles, "rod_poles", complex_ok=True,
                               max_abs=_POLE_MAX).ravel()
    if got_poles.size != 4:
        raise AnswerError(f"rod_poles must be the 4 closed-loop poles, got {got_poles.size}")
    want_poles = design.closed_loop_poles(A_rod, B_rod, K_point)
    if not _same_poles(got_poles, want_poles):
        if _same_poles(got_poles, poles):
            problems.append("rod_poles are the poles you asked for, which the point-mass gain "
                            "gives on the point-mass model; put the same gain K_point on the "
                            "rod model: eig(A_rod - B_rod K_point)")
        elif _same_poles(got_poles, np.linalg.eigvals(A_rod)):
            problems.append("rod_poles are the rod model's open-loop poles (eig(A_rod)): close "
                            "the loop with K_point")
        elif _same_poles(got_poles, design.closed_loop_poles(
                *linearize(p_rod, "up"), K_point)) and why is not None:
            problems.append("rod_poles follow from your p_rod (see above)")
        else:
            problems.append("rod_poles are not eig(A_rod - B_rod K_point) with A_rod, B_rod the "
                            "torque-input linearization of the rod-corrected model")
    K_got = _numeric_gain(K_rod, "K_rod")
    want_K = _place_or_none(A_rod, B_rod, poles)
    if want_K is None:
        raise AnswerError("the check cannot place the poles it was given on the rod model: run "
                          "the cells above again")
    if _gain_error(K_got, want_K).max() > _GAIN_RTOL:
        if _gain_error(K_got, K_point).max() <= _GAIN_RTOL:
            problems.append("K_rod is the point-mass gain K_point: place the same poles on the "
                            "rod model (design.place(A_rod, B_rod, poles))")
        elif _gain_error(K_got, want_K / p.Km).max() <= _GAIN_ROUNDED:
            problems.append("K_rod is in V/rad (voltage input); give the torque-input gain "
                            "(N m/rad), as K_point")
        else:
            problems.append("K_rod does not place the chosen poles on the rod model: "
                            "design.place with the rod model's torque-input A, B")
    if problems:
        raise AnswerError("; ".join(problems))
    return CheckResult(name, "correct", "p_rod, the poles the point-mass gain gives on it and "
                                        "the redesign K_rod are right")


#: Observer poles at least this many times the controller's slowest decay rate, and at most
#: :data:`OBSERVER_MAX_FACTOR` times its fastest pole magnitude: the usual window (Franklin,
#: Powell & Workman, *Digital Control of Dynamic Systems*, 3rd ed., ch. 8: estimator poles two
#: to six times faster than the controller's).
OBSERVER_MIN_FACTOR = 2.0
OBSERVER_MAX_FACTOR = 10.0


@checked
def observer_poles(poles, p, controller_poles, *, tilt: float = 0.1,
                   u_max: float | None = None) -> CheckResult:
    """Check a choice of observer poles for a controller from the measured angles alone.

    The observer (:func:`labkit.design.observer_compensator`) estimates the rates from the
    measured angles; its poles should make the estimate settle faster than the controller
    acts, but not so fast that it follows every encoder step (noise is not in the model, so
    the window is a rule: every observer pole's decay rate ``|Re s|`` at least
    :data:`OBSERVER_MIN_FACTOR` times the controller's slowest, no observer pole beyond
    :data:`OBSERVER_MAX_FACTOR` times the controller's fastest ``|s|``). Then the controller
    with this observer is run on the nonlinear model with the rig's rate and saturation from
    ``tilt``: it must balance again.

    Parameters
    ----------
    poles : 4 numbers
        Observer poles, 1/s (complex ones in conjugate pairs; none more than twice, the two
        measured angles allow no more).
    p : PendulumParams
        The identified parameters.
    controller_poles : 4 numbers
        The state-feedback design's closed-loop poles, 1/s.
    tilt : float, optional
        Initial tilt, rad (default 0.1).
    u_max : float, optional
        Voltage limit, V (default :data:`labkit.design.RIG_U_MAX`).

    Returns
    -------
    CheckResult
        Correct (with the peak voltage and settling time), or unanswered.

    Raises
    ------
    AnswerError
        Poles outside the window (the message says which way to move them), unstable, not in
        conjugate pairs, repeated more than twice, a closed loop that falls, or arguments of
        the wrong kind.
    """
    from .. import design
    from ..model import linearize

    name = "observer poles"
    if _unanswered(poles):
        return CheckResult(name, "unanswered", "not answered yet: fill in my_observer_poles")
    p = params_arg(p, "p")
    tilt = validate.real(tilt, "tilt", unit="rad")
    if not 0 < abs(tilt) < math.pi / 2:
        raise AnswerError(f"tilt must be nonzero and below pi/2 rad (the horizontal) in "
                          f"magnitude, got {tilt!r} rad")
    u_max = (design.RIG_U_MAX if u_max is None
             else validate.positive(u_max, "u_max", unit="V"))
    ctrl = validate.array(controller_poles, "controller_poles", unit="1/s", complex_ok=True,
                          max_abs=_POLE_MAX).ravel()
    if ctrl.size != 4 or np.any(ctrl.real >= 0):
        raise AnswerError("controller_poles must be the 4 stable closed-loop poles of the "
                          f"state-feedback design (1/s), got {ctrl}")
    arr = validate.array(poles, "my_observer_poles", unit="1/s", complex_ok=True,
                         finite=False).ravel()
    if arr.size != 4:
        raise AnswerError(f"my_observer_poles must be 4 poles (the observer estimates 4 "
                          f"states), got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise AnswerError("my_observer_poles contains NaN or infinite entries")
    if np.any(arr.real >= 0):
        raise AnswerError("every observer pole needs a negative real part: an unstable "
                          "observer's estimate runs away from the state")
    lonely = _unpaired(arr)
    if lonely is not None:
        raise AnswerError(f"my_observer_poles has the complex pole {lonely:.4g} without its "
                          f"conjugate {lonely.conjugate():.4g}: the observer is a real system")
    slow_ctrl = float(np.min(-ctrl.real))
    fast_ctrl = float(np.max(np.abs(ctrl)))
    slow_obs = float(np.min(-arr.real))
    fast_obs = float(np.max(np.abs(arr)))
    if slow_obs < OBSERVER_MIN_FACTOR * slow_ctrl:
        raise AnswerError(
            f"the slowest observer pole decays at {slow_obs:.3g} 1/s, less than "
            f"{OBSERVER_MIN_FACTOR:g} times the controller's slowest ({slow_ctrl:.3g} 1/s): "
            "the estimate would lag the state the controller acts on; move it left")
    if fast_obs > OBSERVER_MAX_FACTOR * fast_ctrl:
        raise AnswerError(
            f"an observer pole at |s| = {fast_obs:.3g} 1/s, beyond {OBSERVER_MAX_FACTOR:g} "
            f"times the controller's fastest ({fast_ctrl:.3g} 1/s): such an observer follows "
            "every encoder step (noise); move it right")
    A, B = linearize(p, "up", input="voltage")
    try:
        K = design.place(A, B, ctrl)
        obs = design.observer_compensator(p, K, arr, input="voltage")
    except design.PlacementError as exc:
        raise AnswerError(f"these poles cannot be placed: {_one_line(exc)}") from None
    ev = design.evaluate(p, obs, tilts=[tilt], u_max=u_max)
    run = ev.runs.iloc[0]
    if not run["stabilized"]:
        raise AnswerError(f"from a tilt of {tilt:g} rad the controller with this observer does "
                          "not balance the nonlinear model again: check that the poles are "
                          "the observer's, not the controller's")
    return CheckResult(
        name, "correct",
        f"from {tilt:g} rad: peak {run['peak_voltage']:.2f} V, settles in "
        f"{run['settling_time']:.2f} s",
    )

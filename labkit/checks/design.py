"""Checks of notebook 03 (controller design): the matched gain and the voltage-limited poles.

One job: notebook 03's exercises. :func:`matched_gain` compares a gain found by matching the
coefficients of the characteristic polynomial (handout eq. (28)-(29)) with
:func:`labkit.design.place`, entry by entry; :func:`voltage_limited_poles` tries a pole
choice on the nonlinear model with the rig's rate and saturation (handout section 2.3).
labkit's design code is imported when a check runs, so that notebook 00 does not load it.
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
    _one_line,
    _unanswered,
    checked,
    params_arg,
)

__all__ = ["matched_gain", "voltage_limited_poles", "observer_poles"]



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

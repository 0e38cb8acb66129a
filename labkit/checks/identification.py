"""Checks of notebook 01 (system identification): numbers from the student's own data.

One job: notebook 01's exercises, answered with numbers (floats or ufloats) computed from the
recordings: the choice of the runs to capture (which gains and masses identify ``m1, b1, Km``,
and how well), the frequency and decay rate read off one decay's peaks by hand with their
standard errors, their first-order propagation into ``m1``, the two-mass closed form of
handout eq. (19), (22), the choice of the least sensitive estimate of ``m1`` (handout section
2.1) and the friction-model judgement of the pendulum joint. The data the notebook passes in
are validated as well as the answers. Every check compares with what the student's own data
give (the peaks they were given, the numbers they measured), never with a rig's truth.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Mapping

import numpy as np
from uncertainties import ufloat, umath

from .. import derivation, validate
from ._core import (
    AnswerError,
    CheckResult,
    _nominal,
    _rclose,
    _unanswered,
    checked,
    params_arg,
)

__all__ = [
    "identification_plan",
    "decay_by_hand",
    "propagated_m1",
    "closed_form_identification",
    "least_sensitive_m1",
    "friction_model",
]

#: Width of a printed line in the notebooks (narrow browser windows wrap longer ones).
LINE = 72

_ROUNDED = 1e-2  # relative: closer than this but not equal reads as a rounded answer


def _datum(value, what: str, unit: str, *, zero_ok: bool = False) -> float:
    """One number of the exercise's data (float or ufloat) as a float > 0 (>= 0 with
    ``zero_ok``), or an AnswerError that says the data are wrong."""
    x = _nominal(value, what)
    if x < 0 or (x == 0 and not zero_ok):
        raise AnswerError(f"the data of this exercise have {what} = {x:g} {unit}; it must be "
                          f"{'>= 0' if zero_ok else '> 0'} {unit}: run the data cell again "
                          "(and do not reassign its variables)")
    return x


def _finite_or_nan(expr) -> float:
    """A SymPy number as a float, NaN where it is not finite (a slip's formula divides by 0)."""
    try:
        x = float(expr)
    except (TypeError, ValueError, OverflowError, ZeroDivisionError):
        return math.nan
    return x if math.isfinite(x) else math.nan


@checked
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
        Undamped natural frequencies without / with the added mass, rad/s;
        ``0 < omega_b < omega_a``.
    sigma_a, sigma_b : float or ufloat
        Their decay rates, 1/s, >= 0 (``b1`` may come from either).
    Kp, m0, r0, l1 : float
        Gain (V/rad), added mass (kg), its radius (m), arm length (m); all > 0.
    reference_m1 : float or ufloat, optional
        An independent estimate of ``m1`` (kg, e.g. the least-squares fit of all runs): data
        whose closed-form ``m1`` is more than 10 % from it were changed, and the check says so.

    Returns
    -------
    CheckResult
        Correct, or unanswered for the placeholders.

    Raises
    ------
    AnswerError
        A wrong answer (the message names the slip), an answer that is not one number, or
        data that are not numbers of the right sign (equal frequencies, a negative mass...).
    """
    name = "closed-form m1, Km, b1 from runs a and b"
    if _unanswered(m1) or _unanswered(Km) or _unanswered(b1):
        return _ok(name, status="unanswered",
                   message="not answered yet: fill in m1_cf, Km_cf, b1_cf")
    sol = derivation.identification_solution()
    sym = sol["symbols"]
    s = derivation.symbols()
    known = {s.Kp: _datum(Kp, "Kp", "V/rad"), s.m0: _datum(m0, "m0", "kg"),
             s.r0: _datum(r0, "r0", "m"), s.l1: _datum(l1, "l1", "m")}
    w = {"a": _datum(omega_a, "omega_a", "rad/s"), "b": _datum(omega_b, "omega_b", "rad/s")}
    sg = {"a": _datum(sigma_a, "sigma_a", "1/s", zero_ok=True),
          "b": _datum(sigma_b, "sigma_b", "1/s", zero_ok=True)}
    if not w["b"] < w["a"]:
        raise AnswerError(
            f"the data give omega_b = {w['b']:.6g} rad/s "
            f"{'equal to' if w['b'] == w['a'] else 'above'} omega_a = {w['a']:.6g} rad/s: run b "
            "carries the added mass m0, so it must oscillate more slowly (the closed form "
            "divides by omega_a^2 - omega_b^2); run the data cell again, with run a without "
            "and run b with the mass")

    def values(wa, wb):
        sub = {**known, sym.omega_a: wa, sym.omega_b: wb, sym.sigma_a: sg["a"],
               sym.sigma_b: sg["b"]}
        return {k: _finite_or_nan(sol[k].subs(sub)) for k in ("m1", "Km", "b1", "b1_from_b")}

    true = values(w["a"], w["b"])
    if reference_m1 is not None:
        ref = _datum(reference_m1, "reference_m1", "kg")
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
    return _ok(name, "m1_cf, Km_cf and b1_cf follow from the closed form")


@checked
def least_sensitive_m1(m1_best, *, from_frequencies, from_decay_rates) -> CheckResult:
    """Check the choice between two estimates of ``m1`` (handout 2.1: "least sensitive").

    Parameters
    ----------
    m1_best : float or ufloat
        The student's chosen value, kg.
    from_frequencies, from_decay_rates : ufloat
        The estimate from the two frequencies and the one from the two decay rates, with
        their standard errors (from the trial-to-trial scatter). The better choice is the one
        with the smaller relative uncertainty. Nominal values must be finite and nonzero,
        standard errors finite.

    Returns
    -------
    CheckResult
        Correct, or unanswered for the placeholders.

    Raises
    ------
    AnswerError
        The other estimate, a rounded or unrelated number, or estimates without an
        uncertainty (plain floats: the choice compares relative uncertainties).
    """
    name = "the least sensitive estimate of m1"
    if _unanswered(m1_best):
        return _ok(name, status="unanswered", message="not answered yet: set m1_best")
    cands = {"frequencies": _estimate(from_frequencies, "from_frequencies"),
             "decay rates": _estimate(from_decay_rates, "from_decay_rates")}
    got = _nominal(m1_best, "m1_best", "set it to one of the two estimates")
    rel = {k: abs(v.std_dev / v.nominal_value) for k, v in cands.items()}
    best = min(rel, key=rel.get)
    other = "decay rates" if best == "frequencies" else "frequencies"
    if _rclose(got, cands[best].nominal_value):
        return _ok(name, f"m1 from the {best}: relative uncertainty {rel[best]:.2%} against "
                           f"{rel[other]:.2%}")
    if _rclose(got, cands[other].nominal_value):
        raise AnswerError(
            f"that is the estimate from the {other}: compare the relative uncertainties of the "
            "two estimates (and how much each measurement scatters from trial to trial)")
    if any(_rclose(got, c.nominal_value, _ROUNDED) for c in cands.values()):
        raise AnswerError("m1_best is close to one estimate but not equal: assign the variable "
                          "(m1_from_frequencies or m1_from_decay_rates), not a rounded number")
    raise AnswerError("m1_best is neither of the two estimates above: set it to the one you choose")


def _estimate(value, what: str):
    """An estimate with a standard error (a ufloat) whose relative uncertainty is defined."""
    if not (hasattr(value, "nominal_value") and hasattr(value, "std_dev")):
        raise AnswerError(f"{what} must be a number with an uncertainty (a ufloat, kg: the "
                          "estimate with its standard error from the trials' scatter), got "
                          f"{validate.describe(value)}; the choice compares relative "
                          "uncertainties, which a plain number does not have")
    n = _nominal(value.nominal_value, f"{what}.nominal_value")
    s = _nominal(value.std_dev, f"{what}.std_dev")
    if n == 0:
        raise AnswerError(f"{what} is 0 kg: its relative uncertainty is undefined; run the cells "
                          "that compute the two estimates again")
    if s < 0:
        raise AnswerError(f"{what}.std_dev is {s:g}: a standard error is >= 0")
    return value


#: The friction laws notebook 01 asks about (a selection may compare more: its own keys count).
_FRICTION_MODELS = ("viscous", "coulomb", "combined")


def _selection(selection) -> tuple[str, Mapping]:
    """``selection.best`` and ``selection.delta_aic`` of a FrictionSelection, checked."""
    usage = ("labkit's FrictionSelection (the .friction of "
             "fitting.identify_pendulum_damping's result)")
    best = getattr(selection, "best", None)
    delta = getattr(selection, "delta_aic", None)
    if not isinstance(best, str) or not isinstance(delta, Mapping) or best not in delta:
        raise AnswerError(f"selection must be {usage}, got {validate.describe(selection)}; run "
                          "the analysis cell above again")
    for key, value in delta.items():
        if not isinstance(key, str):
            raise AnswerError(f"selection.delta_aic must map model names to numbers, got the key "
                              f"{validate.describe(key)}")
        if isinstance(value, float | np.floating) and value == math.inf:
            continue  # a model that could not be fitted at all has no support
        validate.real(value, f"selection.delta_aic[{key!r}]", low=0.0)
    return best, delta


@checked
def friction_model(answer, selection) -> CheckResult:
    """Check the friction-model judgement for a free decay.

    Parameters
    ----------
    answer : str
        ``"viscous"``, ``"coulomb"`` or ``"combined"`` (or another model the selection
        compared); case and spacing are ignored.
    selection : labkit.fitting.FrictionSelection
        labkit's comparison of the models on the same data (AIC and F-tests): its ``best``
        and ``delta_aic`` (model -> AIC above the best, >= 0) are read.

    Returns
    -------
    CheckResult
        Correct, or unanswered for the placeholders.

    Raises
    ------
    AnswerError
        A model the data do not support best, a word that is not a model, or a
        ``selection`` that is not a FrictionSelection.
    """
    name = "friction model of the pendulum joint"
    if _unanswered(answer):
        return _ok(name, status="unanswered", message="not answered yet: set friction_choice")
    best, delta = _selection(selection)
    options = tuple(dict.fromkeys([*_FRICTION_MODELS, *delta]))
    answer = validate.choice(answer, "friction_choice", options)
    if answer not in delta:
        raise AnswerError(f"this analysis did not compare the {answer!r} model (it compared "
                          f"{', '.join(map(repr, delta))}): choose among those")
    if answer == best:
        return _ok(name, f"the data support the {answer} model")
    d = float(delta[answer])
    raise AnswerError(
        f"the data do not support {answer!r} as the best model: its AIC is {d:.0f} above the "
        "best model's (above 10 means essentially no support); read the delta AIC and the F-test "
        "p-values")




# ============================================================ helpers of the checks below


def _wrapped(text: str, first: int) -> str:
    """``text`` wrapped to :data:`LINE` characters, its first line ``first`` characters
    shorter (the ``[ok] name: `` or ``AnswerError: `` before it); continuation lines are
    indented by two spaces."""
    lines = textwrap.wrap(text, LINE, initial_indent="x" * first, subsequent_indent="  ",
                          break_on_hyphens=False)
    if not lines:
        return text
    lines[0] = lines[0][first:]
    return "\n".join(lines)


def _ok(name: str, message: str, status: str = "correct") -> CheckResult:
    """A CheckResult whose printed form keeps every line within :data:`LINE` characters."""
    mark = len("[ok] " if status == "correct" else "[todo] ")
    return CheckResult(name, status, _wrapped(message, mark + len(name) + 2))


def _wrong(message: str) -> AnswerError:
    """An AnswerError whose printed form (``AnswerError: ...``) keeps lines within 72."""
    return AnswerError(_wrapped(message, len("AnswerError: ")))


def _series(value, what: str, unit: str) -> np.ndarray:
    """A 1-D array of at least 4 finite numbers, or an AnswerError naming ``what``."""
    try:
        arr = validate.real_array(value, what)
    except validate.InputError as exc:
        raise _wrong(f"{exc}; run the cell that finds the peaks again") from None
    if arr.ndim != 1 or arr.size < 4:
        raise _wrong(f"{what} must be a 1-D array of at least 4 numbers ({unit}), got shape "
                     f"{arr.shape}: the peak finder found too few peaks; run its cell again")
    return arr


def _line(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Slope of the least-squares line through (x, y) and its standard error (from the
    residuals, as ``np.polyfit(x, y, 1, cov=True)`` and ``scipy.stats.linregress``)."""
    from scipy import stats

    fit = stats.linregress(x, y)
    return float(fit.slope), float(fit.stderr)


def _peak_data(t_peaks, peaks) -> tuple[np.ndarray, np.ndarray]:
    """The given extrema, checked: increasing times, alternating nonzero values."""
    t = _series(t_peaks, "t_peaks", "s")
    y = _series(peaks, "peaks", "rad")
    if t.size != y.size:
        raise _wrong(f"t_peaks has {t.size} times but peaks {y.size} values: they must pair "
                     "up; run the cell that finds the peaks again")
    if np.any(np.diff(t) <= 0):
        raise _wrong("t_peaks must be strictly increasing (s): run the peak cell again")
    if np.any(y == 0) or np.any(np.sign(y[1:]) == np.sign(y[:-1])):
        raise _wrong("peaks must alternate in sign (a maximum, then a minimum, ...) and be "
                     "nonzero: run the cell that finds the peaks again")
    return t, y


def decay_reference(t_peaks, peaks) -> dict[str, float]:
    """What a line fit of the given extrema gives (the checks' reference, from the data).

    ``omega_d`` from the slope ``h`` of the extrema's times against their count (alternating
    extrema are half a damped period apart: ``omega_d = pi / h``, error ``pi s_h / h^2``),
    ``sigma`` from minus the slope of ``ln|peak|`` against time (handout eq. (21): the
    envelope is ``A exp(-sigma t)``), each with the standard error of the line's slope.

    Parameters
    ----------
    t_peaks : array_like
        Times of at least 4 alternating extrema, s, increasing.
    peaks : array_like
        Their signed values (rad), alternating in sign.

    Returns
    -------
    dict
        ``omega_d``, ``omega_d_err`` (rad/s), ``sigma``, ``sigma_err`` (1/s), ``half``
        (the half period, s) and ``n`` (the number of extrema).
    """
    t, y = _peak_data(t_peaks, peaks)
    h, h_err = _line(np.arange(t.size, dtype=float), t)
    slope, slope_err = _line(t, np.log(np.abs(y)))
    return {"omega_d": math.pi / h, "omega_d_err": math.pi * h_err / h**2, "sigma": -slope,
            "sigma_err": slope_err, "half": h, "n": t.size}


def _measured(result, what: str) -> tuple:
    """The student's ``(omega_d, omega_d_err, sigma, sigma_err)`` (placeholders kept), or None
    when the whole result is a placeholder."""
    if result is None or result is Ellipsis:
        return None
    usage = ("a tuple (omega_d, omega_d_err, sigma, sigma_err) of four numbers, as "
             "decay_by_hand returns it")
    if not isinstance(result, list | tuple) or len(result) != 4:
        raise _wrong(f"{what} must be {usage}, got {validate.describe(result)}")
    return tuple(result)


def _near(got: float, want: float, rtol: float = 0.03) -> bool:
    return want != 0 and abs(got / want - 1.0) <= rtol


def _error_slip(got: float, want: float, n: int, what: str, unit: str, half: float) -> str | None:
    """A message for a standard error ``got`` that is no standard error like ``want``."""
    if not math.isfinite(got) or got <= 0:
        return (f"{what} is {got:g}: a standard error is a number > 0 {unit} (from the line "
                "fit: np.polyfit(..., cov=True) gives sqrt(cov[0, 0]), linregress .stderr)")
    if 0.2 <= got / want <= 5.0:
        return None
    if _near(got, want * math.sqrt(n - 1), 0.4) or _near(got, want * math.sqrt(n), 0.4):
        return (f"{what} is about sqrt(N) times the standard error: that is the scatter of "
                "one point (a standard deviation); the error of a mean or a slope is about "
                "sqrt(N) times smaller")
    if what == "omega_d_err" and _near(got, want * half**2 / math.pi, 0.4):
        return ("omega_d_err is the error of the spacing h of the peaks (s), not of "
                "omega_d = pi/h: propagate it, d(omega_d) = pi dh / h^2")
    if got > want:
        return (f"{what} is {got / want:.0f} times larger than the standard error of a line "
                "through these peaks: use the slope's standard error (np.polyfit(..., "
                "cov=True): sqrt(cov[0, 0]); scipy.stats.linregress: .stderr)")
    return (f"{what} is {want / got:.0f} times smaller than the standard error of a line "
            "through these peaks: use the slope's standard error (np.polyfit(..., "
            "cov=True): sqrt(cov[0, 0]); scipy.stats.linregress: .stderr), not a rounding "
            "error or the error of one point")


def _nan_or_number(value, what: str) -> float:
    """``value`` as a float; NaN kept (a ln of a negative peak), other bad input refused."""
    x = getattr(value, "nominal_value", value)
    if isinstance(x, float | np.floating) and math.isnan(x):
        return math.nan
    return _nominal(value, what)


# ====================================================================== the checks


#: Release angle the identification protocol allows for (the hand moves the arm to 40-50 deg).
RELEASE_MAX = math.radians(50.0)
#: Output limit of the rig computer, V (labkit.rig.spec); a run must not saturate.
U_MAX = 10.0
#: Fewest damped periods a capture must hold for a fit (fit_damped_oscillation's default).
MIN_PERIODS = 1.5
#: Largest damping ratio of a "good damped oscillation" (handout 2.1).
ZETA_MAX = 0.3


@checked
def identification_plan(kp1, m0, *, prior, l1, r0=None, duration=3.0, trials=3,
                        release=RELEASE_MAX, u_max=U_MAX) -> CheckResult:
    """Check the runs chosen for the identification (handout 2.1: "try several values of
    Kp1 ... select a couple that give good damped oscillations").

    Every gain is run with every added mass, ``trials`` times. The plan identifies ``m1, b1,
    Km`` only with at least two different added masses (eq. (19), (22); errata item 10: two
    gains at one mass measure ``Km/m1`` and ``b1/m1`` twice). Each run must give a good damped
    oscillation by the ``prior`` guess of the parameters (eq. (19)): no saturation of the
    output at the release (``Kp1 * release <= u_max``), at least :data:`MIN_PERIODS` damped
    periods in ``duration`` and a damping ratio below :data:`ZETA_MAX`. How well the plan
    identifies the parameters is the covariance :func:`labkit.fitting.identify_arm_from_values`
    gives for the runs' predicted ``(omega_n, sigma)`` (its systematic floors: 0.2 % on the
    frequency, 20 % on the decay rate), reported as relative standard errors.

    Parameters
    ----------
    kp1 : sequence of float
        At least two different proportional gains, V/rad, > 0.
    m0 : sequence of float
        The added masses at the arm tip, kg, >= 0 (0 is the arm alone).
    prior : labkit.params.PendulumParams
        A guess of the parameters (e.g. the class rig's identified ones) for the predictions.
    l1 : float
        Measured arm length, m.
    r0 : float, optional
        Radius of the added mass, m (default: the arm tip, ``l1``).
    duration : float, optional
        Seconds captured per run (default 3 s).
    trials : int, optional
        Repetitions of each run (default 3).
    release : float, optional
        Largest release angle, rad (default 50 deg).
    u_max : float, optional
        Output limit, V (default 10 V).

    Returns
    -------
    CheckResult
        Correct (with the predicted relative errors), or unanswered for the placeholders.

    Raises
    ------
    AnswerError
        Fewer than two gains, one added mass only (not identifiable), a gain that saturates,
        oscillates too slowly or too damped for the capture; bad input.
    """
    from .. import fitting
    from ..model import arm_oscillator

    name = "the identification runs"
    if _unanswered(kp1) or _unanswered(m0):
        return _ok(name, "not answered yet: set KP1_CHOICE and M0_CHOICE", "unanswered")
    p = params_arg(prior, "prior")
    l1 = validate.positive(l1, "l1", unit="m", high=2.0)
    r0 = l1 if r0 is None else validate.real(r0, "r0", low=0.0, high=2.0)
    duration = validate.positive(duration, "duration", unit="s", high=3600.0)
    trials = validate.count(trials, "trials", low=1, high=100)
    release = validate.positive(release, "release", unit="rad", high=math.pi)
    u_max = validate.positive(u_max, "u_max", unit="V", high=1e3)
    for value, what in ((kp1, "KP1_CHOICE"), (m0, "M0_CHOICE")):
        if isinstance(value, str | bytes) or np.ndim(value) != 1:
            raise _wrong(f"{what} must be a list of numbers, got {validate.describe(value)}")
    gains = sorted({validate.positive(k, f"KP1_CHOICE[{i}]", unit="V/rad", high=1e3)
                    for i, k in enumerate(kp1)})
    masses = sorted({validate.real(m, f"M0_CHOICE[{i}]", low=0.0, high=1.0)
                     for i, m in enumerate(m0)})
    if len(gains) < 2:
        raise _wrong(f"KP1_CHOICE has {len(gains)} different gain(s): the handout asks to try "
                     "several values of Kp1 and select a couple (at least two)")
    if len(masses) < 2:
        raise _wrong(
            f"every run has the same added mass m0 = {masses[0]:g} kg: with one inertia each "
            "run measures only Km/m1 and b1/m1 (changing Kp1 rescales omega_n^2, nothing "
            "new), so m1, b1 and Km cannot all be found; add runs with a second mass")
    for kp in gains:
        if kp * release > u_max:
            raise _wrong(f"Kp1 = {kp:g} V/rad asks for {kp * release:.1f} V at a "
                         f"{math.degrees(release):.0f} deg release, beyond the rig's "
                         f"{u_max:g} V: the output saturates and the run is no linear "
                         "oscillation (eq. 19)")
        for m in masses:
            w2, s = arm_oscillator(p.m1, p.b1, p.Km, l1, kp, m0=m, r0=r0)
            wd = math.sqrt(max(w2 - s**2, 0.0))
            zeta = s / math.sqrt(w2)
            periods = wd * duration / (2 * math.pi)
            if zeta > ZETA_MAX or periods < MIN_PERIODS:
                raise _wrong(
                    f"Kp1 = {kp:g} V/rad with m0 = {m:g} kg gives, by the guess, "
                    f"{periods:.1f} damped period(s) in {duration:g} s and a damping ratio "
                    f"{zeta:.2f}: too few or too damped cycles for a good damped oscillation "
                    f"(need {MIN_PERIODS:g} periods and a ratio below {ZETA_MAX:g}); choose "
                    "a larger gain")
    runs = [(kp, m) for kp in gains for m in masses for _ in range(trials)]
    omega, sigma = [], []
    for kp, m in runs:
        w2, s = arm_oscillator(p.m1, p.b1, p.Km, l1, kp, m0=m, r0=r0)
        omega.append(math.sqrt(w2))
        sigma.append(s)
    ident = fitting.identify_arm_from_values(
        omega, sigma, [k for k, _ in runs], [m for _, m in runs], [r0] * len(runs), l1)
    rel = {k: getattr(ident, k).s / getattr(ident, k).n for k in ("m1", "Km", "b1")}
    corr = ident.covariance / np.sqrt(np.outer(np.diag(ident.covariance),
                                               np.diag(ident.covariance)))
    cond = float(np.linalg.cond(corr))
    return _ok(name, f"{len(runs)} runs identify m1, b1 and Km; predicted standard errors "
                     f"m1 {rel['m1']:.1%}, Km {rel['Km']:.1%}, b1 {rel['b1']:.1%} "
                     f"(condition number of their correlation {cond:.0f})")


_DECAY_PARTS = ("omega_d", "sigma")


@checked
def decay_by_hand(result, *, t_peaks, peaks, parts=_DECAY_PARTS) -> CheckResult:
    """Check a damped frequency and a decay rate read off one decay's extrema by hand.

    The reference is what a line fit of the *given* extrema gives (:func:`decay_reference`):
    a value is consistent when it is within ``max(4 standard errors, 2 %)`` of it (another
    honest method, zero crossings or the maxima only, lands there too), and a standard
    error when it is within a factor 5 of the line's. The messages name the usual slips:
    the spacing of alternating peaks taken as a full period, a period or a frequency in Hz
    for an angular frequency, the ln of signed peaks (NaN), a fit against the peak number
    instead of time, log10, the sign of the slope, the scatter of one point for a standard
    error.

    Parameters
    ----------
    result : tuple
        ``(omega_d, omega_d_err, sigma, sigma_err)``: rad/s and 1/s, numbers (or ufloats).
    t_peaks, peaks : array_like
        The extrema the student was given: times (s, increasing) and signed values
        (alternating in sign).
    parts : sequence of {"omega_d", "sigma"}, optional
        The parts to check (default both; one part alone for partial credit).

    Returns
    -------
    CheckResult
        Correct, or unanswered for the placeholders.

    Raises
    ------
    AnswerError
        A value or an error not consistent with these peaks (the message names the slip).
    """
    name = "omega_d and sigma by hand"
    parts = tuple(validate.choice(x, "parts", _DECAY_PARTS) for x in
                  ((parts,) if isinstance(parts, str) else parts))
    got = _measured(result, "the result")
    if got is None or any(_unanswered(got[2 * _DECAY_PARTS.index(x) + j])
                          for x in parts for j in (0, 1)):
        return _ok(name, "not answered yet: fill in decay_by_hand", "unanswered")
    ref = decay_reference(t_peaks, peaks)
    if "omega_d" in parts:
        _check_frequency(got[0], got[1], ref)
    if "sigma" in parts:
        _check_rate(got[2], got[3], ref)
    shown = " and ".join(parts)
    return _ok(name, f"{shown} and {'their errors' if len(parts) > 1 else 'its error'} are "
                     "consistent with these peaks")


def _consistent(got: float, ref: dict, key: str) -> bool:
    tol = max(4.0 * ref[f"{key}_err"], 0.02 * abs(ref[key]))
    return abs(got - ref[key]) <= tol


def _check_frequency(value, err, ref: dict) -> None:
    w = _nominal(value, "omega_d")
    e = _nominal(err, "omega_d_err")
    want = ref["omega_d"]
    if not _consistent(w, ref, "omega_d"):
        slips = (
            (2.0, "is twice what these peaks give: maxima and minima alternate, so "
                  "neighbouring peaks are half a period apart, not a full one"),
            (0.5, "is half what these peaks give: neighbouring (alternating) peaks are half "
                  "a period T/2 apart, and omega_d = 2 pi / T"),
            (1 / (2 * math.pi), "is a frequency in Hz (cycles per second): the angular "
                                "frequency is omega_d = 2 pi f, in rad/s"),
            (1 / math.pi, "is a frequency in Hz computed from the half period: omega_d = "
                          "2 pi f = pi / (T/2), in rad/s"),
        )
        for factor, message in slips:
            if _near(w, want * factor):
                raise _wrong(f"omega_d {message}")
        for period, what in ((2 * math.pi / want, "the period T"),
                             (math.pi / want, "the half period T/2")):
            if _near(w, period):
                raise _wrong(f"omega_d is {what} (s), not an angular frequency: omega_d = "
                             "2 pi / T, in rad/s")
        if w < 0:
            raise _wrong("omega_d is negative: an angular frequency is > 0 rad/s")
        raise _wrong(
            f"omega_d = {w:.4g} rad/s is not consistent with these peaks (beyond 4 standard "
            "errors and 2 %): fit a line to the peaks' times against their count; its slope "
            "is the half period")
    message = _error_slip(e, ref["omega_d_err"], ref["n"], "omega_d_err", "rad/s", ref["half"])
    if message:
        raise _wrong(message)


def _check_rate(value, err, ref: dict) -> None:
    s = _nan_or_number(value, "sigma")
    e = _nan_or_number(err, "sigma_err")
    if math.isnan(s) or math.isnan(e):
        raise _wrong("sigma is NaN: the ln of a negative peak (a minimum) is not defined; "
                     "fit ln|peak|, the log of the peaks' size")
    want = ref["sigma"]
    if not _consistent(s, ref, "sigma"):
        per_peak = want * ref["half"]  # the slope against the peak's count
        slips = (
            (-want, "has the wrong sign: ln|peak| falls with time as -sigma t, so sigma "
                    "is minus the slope (> 0 for a decay)"),
            (per_peak, "is the slope against the peak number (per half period): fit "
                       "ln|peak| against the peaks' times, in s"),
            (2 * per_peak, "is the slope against the number of the maxima (per period): "
                           "fit ln|peak| against the peaks' times, in s"),
            (want / math.log(10), "uses log10: the envelope is exp(-sigma t), so take the "
                                  "natural log (np.log)"),
        )
        for target, message in slips:
            if _near(s, target) or _near(-s, target):
                raise _wrong(f"sigma {message}")
        raise _wrong(
            f"sigma = {s:.4g} 1/s is not consistent with these peaks (beyond 4 standard "
            "errors and 2 %): fit a line to ln|peak| against the peaks' times; sigma is "
            "minus its slope")
    message = _error_slip(e, ref["sigma_err"], ref["n"], "sigma_err", "1/s", ref["half"])
    if message:
        raise _wrong(message)


def _omega_n(run) -> object:
    """The natural frequency of a run measured by hand, ``sqrt(omega_d^2 + sigma^2)``, as a
    ufloat with the first-order error of the measured ``(omega_d, sigma)``."""
    wd = ufloat(_nominal(run[0], "omega_d"), _nominal(run[1], "omega_d_err"))
    s = ufloat(_nominal(run[2], "sigma"), _nominal(run[3], "sigma_err"))
    return umath.sqrt(wd**2 + s**2)


_M1_PARTS = ("value", "error")


@checked
def propagated_m1(m1, m1_err, *, run_a, run_b, m0, r0, l1, parts=_M1_PARTS) -> CheckResult:
    """Check ``m1`` from two runs measured by hand, with its first-order error propagated.

    ``m1 = m0 r0^2 omega_b^2 / (l1^2 (omega_a^2 - omega_b^2))`` (handout eq. (19), (22), the
    prelab's closed form), with ``omega = sqrt(omega_d^2 + sigma^2)`` the natural frequency of
    each run, and ``m1_err`` the first-order (linear) propagation of the four measured
    standard errors, independent, added in quadrature. The reference is computed from the
    student's *own* measurements (``run_a``, ``run_b``) with the ``uncertainties`` package:
    an error carried forward from the measurement is not counted twice. ``m1`` must match to
    1e-6, ``m1_err`` to 2 % (neglecting the decay rates' tiny share is fine).

    Parameters
    ----------
    m1, m1_err : float
        The student's value and standard error, kg.
    run_a, run_b : tuple
        ``(omega_d, omega_d_err, sigma, sigma_err)`` of the run without (a) and with (b) the
        added mass, as measured by the student (rad/s, 1/s).
    m0, r0, l1 : float
        Added mass (kg), its radius (m), arm length (m).
    parts : sequence of {"value", "error"}, optional
        The parts to check (default both).

    Returns
    -------
    CheckResult
        Correct, or unanswered (also while the runs are not measured yet).

    Raises
    ------
    AnswerError
        A value or error that does not follow from the measurements (the message names the
        slip: damped frequencies, swapped runs, grams, errors added linearly, one run's error
        left out, the factor 2 of a square, a relative error).
    """
    name = "m1 with its propagated error"
    parts = tuple(validate.choice(x, "parts", _M1_PARTS) for x in
                  ((parts,) if isinstance(parts, str) else parts))
    a = _measured(run_a, "run_a")
    b = _measured(run_b, "run_b")
    if a is None or b is None or any(_unanswered(v) for v in (*a, *b)):
        return _ok(name, "not answered yet: measure both runs with decay_by_hand first",
                   "unanswered")
    if ("value" in parts and _unanswered(m1)) or ("error" in parts and _unanswered(m1_err)):
        return _ok(name, "not answered yet: fill in m1_hand and m1_hand_err", "unanswered")
    c = _datum(m0, "m0", "kg") * _datum(r0, "r0", "m") ** 2 / _datum(l1, "l1", "m") ** 2
    wa, wb = _omega_n(a), _omega_n(b)
    if not wb.n < wa.n:
        raise _wrong(f"run_b (with the mass) gives omega_n = {wb.n:.4g} rad/s, not below run_a's "
                     f"{wa.n:.4g} rad/s: measure run a without and run b with the added mass")
    want = c * wb**2 / (wa**2 - wb**2)
    if "value" in parts:
        got = _nominal(m1, "m1_hand")
        if not _rclose(got, want.n):
            wda, wdb = _nominal(a[0], "omega_d"), _nominal(b[0], "omega_d")
            damped = c * wdb**2 / (wda**2 - wdb**2)
            if _rclose(got, damped):
                raise _wrong("m1_hand uses the damped frequencies omega_d: the closed form "
                             "needs the natural ones, omega_n^2 = omega_d^2 + sigma^2")
            if got < 0:
                raise _wrong("m1_hand is negative: are runs a (no mass) and b swapped?")
            if _rclose(got, 1e3 * want.n, 1e-3):
                raise _wrong("m1_hand is 1000 times too large: SI units, kg not grams")
            if _rclose(got, want.n, 1e-2):
                raise _wrong("m1_hand is close but not exact: compute it from the measured "
                             "numbers, not from rounded ones")
            raise _wrong("m1_hand does not follow from your two runs by m1 = m0 r0^2 "
                         "omega_b^2 / (l1^2 (omega_a^2 - omega_b^2)) with omega = "
                         "sqrt(omega_d^2 + sigma^2)")
    if "error" in parts:
        e = _nominal(m1_err, "m1_hand_err")
        if not abs(e - want.s) <= 0.02 * want.s:
            _m1_error_slip(e, want, wa, wb, c)
    shown = {"value": "m1_hand", "error": "its first-order error"}
    return _ok(name, " and ".join(shown[x] for x in parts) + " follow from your measurements")


def _m1_error_slip(e: float, want, wa, wb, c: float) -> None:
    """Raise the message that names what an ``m1_hand_err`` that is not ``want.s`` did."""
    d = wa.n**2 - wb.n**2
    da = 2 * c * wa.n * wb.n**2 / d**2 * wa.s  # |dm1/domega_a| * error
    db = 2 * c * wb.n * wa.n**2 / d**2 * wb.s
    slips = (
        (da + db, "adds the contributions linearly: independent errors add in quadrature, "
                  "sqrt(sum of squares)"),
        (da, "leaves out the error of omega_b (run b is measured too)"),
        (db, "leaves out the error of omega_a (run a is measured too)"),
        (0.5 * want.s, "is half the first-order error: d(omega^2) = 2 omega d(omega)"),
        (want.s / want.n, "is a relative error: m1_hand_err is in kg"),
    )
    for value, message in slips:
        if value > 0 and _rclose(e, value, 0.02):
            raise _wrong(f"m1_hand_err {message}")
    if not math.isfinite(e) or e <= 0:
        raise _wrong(f"m1_hand_err is {e:g}: a standard error is a number > 0 kg")
    raise _wrong(
        f"m1_hand_err = {e:.3g} kg is not the first-order propagation of your four measured "
        "errors: sum the squares of (dm1/dx) * error over omega_d and sigma of both runs, "
        "with omega = sqrt(omega_d^2 + sigma^2), and take the root")

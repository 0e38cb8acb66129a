"""Checks of notebook 01 (system identification): numbers from the student's own data.

One job: notebook 01's exercises, answered with numbers (floats or ufloats) computed from the
recordings: the two-mass closed form of handout eq. (19), (22), the choice of the least
sensitive estimate of ``m1`` (handout section 2.1) and the friction-model judgement of the
pendulum joint. The data the notebook passes in are validated as well as the answers.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from .. import derivation, validate
from ._core import AnswerError, CheckResult, _nominal, _rclose, _unanswered, checked

__all__ = ["closed_form_identification", "least_sensitive_m1", "friction_model"]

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
        return CheckResult(name, "unanswered", "not answered yet: fill in m1_cf, Km_cf, b1_cf")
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
    return CheckResult(name, "correct", "m1_cf, Km_cf and b1_cf follow from the closed form")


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
        return CheckResult(name, "unanswered", "not answered yet: set m1_best")
    cands = {"frequencies": _estimate(from_frequencies, "from_frequencies"),
             "decay rates": _estimate(from_decay_rates, "from_decay_rates")}
    got = _nominal(m1_best, "m1_best", "set it to one of the two estimates")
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
        return CheckResult(name, "unanswered", "not answered yet: set friction_choice")
    best, delta = _selection(selection)
    options = tuple(dict.fromkeys([*_FRICTION_MODELS, *delta]))
    answer = validate.choice(answer, "friction_choice", options)
    if answer not in delta:
        raise AnswerError(f"this analysis did not compare the {answer!r} model (it compared "
                          f"{', '.join(map(repr, delta))}): choose among those")
    if answer == best:
        return CheckResult(name, "correct", f"the data support the {answer} model")
    d = float(delta[answer])
    raise AnswerError(
        f"the data do not support {answer!r} as the best model: its AIC is {d:.0f} above the "
        "best model's (above 10 means essentially no support); read the delta AIC and the F-test "
        "p-values")



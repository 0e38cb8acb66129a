"""Closed-loop evaluation: a design simulated on the nonlinear model with the rig's limits.

One job: take a gain (or a controller of :func:`labkit.design.state_feedback`) and a system's
parameters and say how the design does on the nonlinear model under the sampled, saturated
controller: :func:`evaluate` (poles, damping, and settling, overshoot, voltage and saturation
from a set of initial tilts, with warnings at the rig's voltage and bandwidth limits,
handout section 2.3), :func:`region_of_attraction` (a map over any initial states of the
system, by default the tilt, its rate and the arm angle, and the largest recovered tilt,
:func:`max_tilt`) and :func:`robustness` (Monte Carlo over the identified parameters'
uncertainty); :func:`run` is one such run from a state of your choice and :func:`recovered`
the one test of "balanced again" they all use. They call the engine
(:func:`labkit.simulate.simulate_batch`); they compute, never plot (:mod:`labkit.plots` draws
their results). The linear part is handout eq. (28)-(29).

Every function takes a :class:`labkit.systems.System` (default the single pendulum,
:data:`labkit.systems.single.SINGLE`) and an equilibrium ``about`` (default the system's
``balance``: the single pendulum's upright). The system says which state is tilted
(``system.tilt``: theta2), which angles must stay within pi/2 of the equilibrium (its wrapped
ones) and which is the arm (``system.arm``: theta1). The rig's limits (:data:`RIG_U_MAX`,
:data:`RIG_RATE`, :data:`RIG_BANDWIDTH`) are :mod:`labkit.design`'s.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment

from . import validate
from .design import (
    RIG_BANDWIDTH,
    RIG_RATE,
    RIG_U_MAX,
    closed_loop_poles,
    damping_ratios,
    gain_vector,
    natural_frequencies,
    sampled_closed_loop_poles,
    state_feedback,
)
from .simulate import (
    DEFAULT_SUBSTEPS,
    BatchResult,
    LinearCompensator,
    LinearFeedback,
    _check_timing,
    simulate,
    simulate_batch,
)
from .systems import System
from .systems.single import SINGLE

__all__ = [
    "RIG_U_MAX",
    "RIG_RATE",
    "RIG_BANDWIDTH",
    "RECOVERY_TOL",
    "LIGHT_DAMPING",
    "ARM_SWING",
    "Evaluation",
    "RegionOfAttraction",
    "Robustness",
    "closed_loop_metrics",
    "saturation_cause",
    "run",
    "recovered",
    "evaluate",
    "region_of_attraction",
    "max_tilt",
    "robustness",
    "MAX_T_FINAL",
    "MAX_RUNS",
    "MIN_TILT_RESOLUTION",
]

#: Longest run of :func:`evaluate`, :func:`region_of_attraction` and :func:`robustness`, s:
#: a balancing run settles in seconds; ten minutes is beyond any use (and bounds memory).
MAX_T_FINAL = 600.0
#: Most nonlinear runs one call of :func:`evaluate` or :func:`region_of_attraction` makes
#: (grid points; the tilt scan of a map is bounded by :data:`MIN_TILT_RESOLUTION`).
MAX_RUNS = 100_000
#: Finest step of the tilt scan of :func:`region_of_attraction`, rad (about 0.006 deg:
#: 15708 runs up to the horizontal).
MIN_TILT_RESOLUTION = 1e-4

#: A run counts as recovered (balanced again) when no wrapped angle (the pendulum) ever passed
#: the horizontal (its deviation ``|phi| < pi/2`` at every stored sample) and at the end every
#: wrapped angle is within ``|phi| <= 0.02`` rad and every rate below 0.2 rad/s in magnitude.
RECOVERY_TOL = {"phi": 0.02, "rates": 0.2, "fall": math.pi / 2}


def _system_about(system: System, about: str | None) -> tuple[System, str]:
    if not isinstance(system, System):
        raise TypeError(f"system must be a labkit.systems.System, got {type(system).__name__}")
    about = system.balance if about is None else about
    system.equilibrium(about)  # a clear error for an unknown equilibrium
    return system, about


def _feedback(p, K, input, system: System, about: str) -> LinearFeedback | LinearCompensator:
    """The voltage-output controller for gain ``K`` given in ``input`` units (see evaluate);
    a :class:`~labkit.simulate.LinearCompensator` (output feedback) passes as it is."""
    system.check_params(p)
    if isinstance(K, LinearCompensator):
        if input is not None:
            raise ValueError("K is a LinearCompensator (its output is in volts): do not give "
                             "input=... with it")
        if (K.n_states != system.n_states
                or not np.allclose(K.x_ref, system.equilibrium(about))
                or not set(system.wrap_indices) <= set(K.wrap)):
            raise ValueError(
                f"the compensator must be about {about!r} of the {system.name} with the angles "
                f"{[system.state_names[i] for i in system.wrap_indices]} wrapped, got x_ref = "
                f"{K.x_ref}, wrap = {K.wrap}")
        return K
    if isinstance(K, LinearFeedback):
        if input is not None:
            raise ValueError(
                "K is a LinearFeedback (already in volts): do not give input=... with it"
            )
        x_eq = system.equilibrium(about)
        if (K.K.size != system.n_states or not np.allclose(K.x_ref, x_eq)
                or not set(system.wrap_indices) <= set(K.wrap)):
            raise ValueError(
                f"the controller must be state feedback about {about!r} of the {system.name} "
                f"(LinearFeedback with about={about!r} and the angles "
                f"{[system.state_names[i] for i in system.wrap_indices]} wrapped), got "
                f"K = {K.K}, x_ref = {K.x_ref}, wrap = {K.wrap}"
            )
        return K
    if isinstance(K, Mapping):
        if input is not None:
            raise ValueError(
                f"K is a dict of rig gains ({', '.join(system.gain_names)} in V per state "
                "unit): do not give input=... with it"
            )
        return LinearFeedback(gain_vector(K, 1.0, system=system)[0], about=about,
                              wrap=system.wrap_indices, system=system)
    if input is None:
        raise ValueError(
            "say which input the gain K was designed for: input='torque' (K in N m/rad, "
            "designed with the handout's B) or input='voltage' (K in V/rad)"
        )
    Km = system.voltage_gain(p) if input == "torque" else None
    return state_feedback(K, input=input, Km=Km, about=about, system=system)


def _poles(A, B, fb, rate: float) -> np.ndarray:
    """Closed-loop poles of the linear model: eq. (28)-(29) for state feedback, the sampled
    loop's (s-plane equivalents) for a compensator, whose poles only exist sampled."""
    if isinstance(fb, LinearCompensator):
        return sampled_closed_loop_poles(A, B, fb, rate=rate)
    return closed_loop_poles(A, B, fb.K)


def _gain(fb, n: int) -> np.ndarray:
    """The state-feedback gain of a controller (NaN for a compensator that names none)."""
    K = fb.K
    return np.full(n, np.nan) if K is None else np.array(K, dtype=float)


def _positive(name: str, value, unit: str, high: float | None = None) -> float:
    return validate.positive(value, name, unit=unit, high=high)


def _tilts(tilts) -> np.ndarray:
    arr = np.atleast_1d(validate.real_array(tilts, "tilts", unit="rad"))
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(
            f"tilts must be a non-empty 1-D sequence of finite angles (rad), got {tilts!r}"
        )
    if arr.size > MAX_RUNS:
        raise ValueError(f"tilts has {arr.size} values, more than the {MAX_RUNS} runs one "
                         "evaluation may make: give fewer tilts")
    if np.any(arr == 0) or np.any(np.abs(arr) >= math.pi / 2):
        raise ValueError(
            "each initial tilt phi0 from the equilibrium (theta2 - pi for the single pendulum) "
            f"must be nonzero and below pi/2 rad (the horizontal) in magnitude, got {arr}"
        )
    return arr


def _batch(p, x0s, t_final, fb, rate, u_max, system, every=1) -> BatchResult:
    """simulate_batch of the system's model."""
    return simulate_batch(p, x0s, t_final, fb, rate=rate, u_max=u_max, every=every,
                          system=system)


def _initial_states(system: System, about: str, offsets: Mapping[int, np.ndarray]) -> np.ndarray:
    """Initial states ``x_eq + offsets`` (component index -> values, broadcast), shape (k, n)."""
    x_eq = system.equilibrium(about)
    k = max(np.size(v) for v in offsets.values())
    x0s = np.tile(x_eq, (k, 1))
    for i, v in offsets.items():
        x0s[:, i] = x_eq[i] + v
    return x0s


def _peak_deviation(system: System, about: str, x) -> np.ndarray:
    """Largest ``|deviation|`` of the wrapped angles over the last two axes of ``x``
    (states ``(..., m, n)``), rad; inf for a run that is not finite throughout."""
    w = list(system.wrap_indices)
    with np.errstate(invalid="ignore"):
        dev = np.abs(system.deviation(x, about)[..., w])
        finite = np.isfinite(dev).all(axis=(-2, -1))
        peak = np.max(dev, axis=(-2, -1)) if w else np.zeros(finite.shape)
    return np.where(finite, peak, np.inf)


def _recovered(x: np.ndarray, max_abs_phi: np.ndarray, system: System = SINGLE,
               about: str | None = None) -> np.ndarray:
    """Recovered runs (see :data:`RECOVERY_TOL`) from final states ``x`` (..., n) and each
    run's largest wrapped-angle deviation ``|phi|`` (rad, inf for a run that diverged): the one
    test of "balanced again" behind :func:`recovered`, :func:`closed_loop_metrics`,
    :func:`region_of_attraction` and :func:`robustness`."""
    w = list(system.wrap_indices)
    with np.errstate(invalid="ignore"):
        x = np.where(np.isfinite(x), x, np.nan)
        phi = system.deviation(x, about)[..., w]
        rates = x[..., system.n_coordinates:]
        ok = (
            np.isfinite(x).all(axis=-1)
            & (max_abs_phi < RECOVERY_TOL["fall"])
            & (np.abs(phi) <= RECOVERY_TOL["phi"]).all(axis=-1)
            & (np.abs(rates) <= RECOVERY_TOL["rates"]).all(axis=-1)
        )
    return ok


def recovered(x, *, system: System = SINGLE, about: str | None = None):
    """Whether runs balanced again (:data:`RECOVERY_TOL`): no wrapped angle ever reached the
    horizontal and at the end every wrapped angle and every rate is within its tolerance.

    Parameters
    ----------
    x : array_like, shape (m, n) or (k, m, n); or pandas.DataFrame
        States over time of one run or of ``k`` runs, in the system's order and SI units
        (NaN/inf where a run diverged); or a run as :func:`run` returns it (the system's state
        columns are used).
    system : labkit.systems.System, optional
        The system (default the single pendulum).
    about : str, optional
        The equilibrium balanced about (default ``system.balance``: upright).

    Returns
    -------
    bool, or ndarray of bool, shape (k,)

    Raises
    ------
    ValueError
        A DataFrame without the system's state columns, or states of the wrong shape.
    """
    system, about = _system_about(system, about)
    names = list(system.state_names)
    if isinstance(x, pd.DataFrame):
        missing = [c for c in names if c not in x.columns]
        if missing:
            raise ValueError(f"the run has no column(s) {missing}: the {system.name}'s states "
                             f"are {', '.join(names)}")
        x = x[names].to_numpy(dtype=float)
    x = validate.real_array(x, "x", unit="rad, rad/s", finite=False)
    if x.ndim not in (2, 3) or x.shape[-1] != system.n_states or x.shape[-2] == 0:
        raise ValueError(
            f"x must be the states of one run, shape (m, {system.n_states}), or of several, "
            f"shape (k, m, {system.n_states}) ({', '.join(names)}), got shape {x.shape}"
        )
    ok = _recovered(x[..., -1, :], _peak_deviation(system, about, x), system, about)
    return bool(ok) if x.ndim == 2 else ok


def run(p, K, x0, t_final: float = 5.0, *, input: Literal["torque", "voltage"] | None = None,
        rate: float = RIG_RATE, u_max: float | None = RIG_U_MAX, system: System = SINGLE,
        about: str | None = None) -> pd.DataFrame:
    """One closed-loop run of a design on the system's nonlinear model, sampled at the rig's
    rate (zero-order hold) and clamped at its saturation: what every evaluation here runs,
    for one initial state of your choice (:func:`labkit.simulate.simulate` with the design's
    controller).

    Parameters
    ----------
    p : PendulumParams (or the system's ``params_type``)
    K : array_like, dict or LinearFeedback
        The gain, as for :func:`evaluate`.
    x0 : array_like, shape (n,)
        Initial state in the system's order, raw angles (the single pendulum upright is
        ``[0, pi, 0, 0]``), SI units.
    t_final : float, optional
        s (default 5; a whole number of samples).
    input : {"torque", "voltage"}, optional
        Units of an array ``K``, as for :func:`evaluate`.
    rate : float, optional
        Controller rate, Hz (default :data:`RIG_RATE`).
    u_max : float or None, optional
        Saturation, V (default :data:`RIG_U_MAX`); None for none.
    system : labkit.systems.System, optional
        The system (default the single pendulum).
    about : str, optional
        The equilibrium the law acts about (default ``system.balance``: upright).

    Returns
    -------
    pandas.DataFrame
        ``t`` (s), the system's states, ``u`` (the applied voltage, V), one row per sample;
        :func:`recovered` says whether it balanced.

    Raises
    ------
    ValueError
        Bad gains or settings, an initial state of the wrong shape, a ``t_final`` that is no
        whole number of samples, or a run that diverges (the engine names the time).
    """
    system, about = _system_about(system, about)
    fb = _feedback(p, K, input, system, about)
    t_final = _positive("t_final", t_final, "s", high=MAX_T_FINAL)
    rate = _positive("rate", rate, "Hz")
    u_max = None if u_max is None else _positive("u_max", u_max, "V")
    return simulate(p, x0, t_final, fb, rate=rate, u_max=u_max, system=system)


def _settling_time(t: np.ndarray, y: np.ndarray, fraction: float) -> float:
    """Time after which ``|y| <= fraction * max|y|`` for good, s (0 if it never leaves)."""
    peak = float(np.max(np.abs(y)))
    if peak == 0.0:
        return 0.0
    out = np.flatnonzero(np.abs(y) > fraction * peak)
    if out.size == 0:
        return 0.0
    k = int(out[-1]) + 1
    return float(t[k]) if k < t.size else math.inf


def closed_loop_metrics(
    t, x, u_demand, *, u_max: float, phi0: float, settle: float = 0.02,
    system: System = SINGLE, about: str | None = None,
) -> dict[str, float | bool]:
    """Settling, overshoot and voltage figures of one balancing run (see :func:`evaluate`).

    ``phi`` is the deviation of the tilted angle (``system.tilt``: theta2) from the equilibrium,
    wrapped; "the arm" is ``system.arm`` (theta1; its figures are NaN for a system without
    one); the fall is any wrapped angle reaching ``pi/2`` from the equilibrium.

    Parameters
    ----------
    t : array_like, shape (m,)
        Sample times, s, uniformly spaced.
    x : array_like, shape (m, n)
        States in the system's order (single pendulum: theta2 from hanging, ``pi`` upright),
        rad and rad/s.
    u_demand : array_like, shape (m,)
        The controller's output before saturation, V.
    u_max : float
        Amplifier saturation, V.
    phi0 : float
        Initial tilt ``theta2 - pi``, rad (its sign decides what counts as overshoot).
    settle : float, optional
        Settling band as a fraction of each signal's largest excursion (default 0.02: the usual
        2 % settling time).

    Returns
    -------
    dict
        ``stabilized`` (bool, see :data:`RECOVERY_TOL`), ``settling_time`` (s: the later of the
        arm's and the pendulum's 2 % settling times; NaN if not stabilized), ``arm_peak`` (rad,
        largest ``|theta1|``), ``arm_overshoot`` (rad, how far the arm swings past 0 on the
        other side of its largest excursion, after it), ``pendulum_overshoot`` (rad, how far
        ``phi`` swings past upright to the side opposite ``phi0``), ``peak_voltage`` (V, the
        largest ``|u|`` the controller asks for, saturation ignored; for a run that falls, up
        to the fall: afterwards the demand of a linear law on a fallen pendulum means nothing),
        ``saturation_time`` (s, time with ``|u_demand| > u_max``, up to the fall),
        ``initial_voltage`` (V, ``|u_demand|`` at release: ``|Kp2 phi0|`` from rest),
        ``saturation_start`` (s, the first time ``|u_demand| > u_max``; NaN if never),
        ``arm_at_saturation`` (rad, ``|theta1|`` then; NaN if never) and ``fall_time`` (s, the
        first time ``|phi|`` reaches ``pi/2`` or the state stops being finite; NaN if never).
        For a run that falls, ``arm_peak`` too is taken up to the fall.
    system : labkit.systems.System, optional
        The system (default the single pendulum).
    about : str, optional
        The equilibrium balanced about (default ``system.balance``: upright).
    """
    system, about = _system_about(system, about)
    t = validate.real_array(t, "t", shape=(None,), unit="s", min_size=1)
    x = validate.real_array(x, "x", shape=(t.size, system.n_states), unit="rad, rad/s",
                            finite=False)
    u_demand = validate.real_array(u_demand, "u_demand", shape=(t.size,), unit="V",
                                   finite=False)
    u_max = _positive("u_max", u_max, "V")
    phi0 = validate.real(phi0, "phi0", unit="rad")
    settle = validate.real(settle, "settle", low=0.0, high=1.0, low_open=True, high_open=True,
                           hint=" (a fraction of each signal's largest excursion)")
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    finite = bool(np.isfinite(x).all())
    w = list(system.wrap_indices)
    with np.errstate(invalid="ignore"):
        dev = system.deviation(x, about)
    phi = dev[:, system.tilt]
    has_arm = system.arm is not None
    th1 = dev[:, system.arm] if has_arm else np.full(t.shape, math.nan)
    with np.errstate(invalid="ignore"):
        # the fall: the first sample past the horizontal (or a diverged, non-finite state)
        gone = ~np.isfinite(x).all(axis=1) | ~(np.abs(dev[:, w]) < RECOVERY_TOL["fall"]).all(
            axis=1)
        k_fall = int(np.argmax(gone)) if gone.any() else t.size
        max_phi = float(np.nanmax(np.abs(dev[:, w]))) if finite and w else (
            0.0 if finite else math.inf)
        stabilized = bool(_recovered(x[-1:], np.array([max_phi]), system, about)[0])
    if stabilized:
        settling = max(_settling_time(t, th1, settle) if has_arm else 0.0,
                       _settling_time(t, phi, settle))
        k = int(np.argmax(np.abs(th1)))
        side = math.copysign(1.0, th1[k]) if th1[k] != 0 else 1.0
        arm_over = float(max(0.0, np.max(-side * th1[k:])))
        pend_over = float(max(0.0, np.max(-math.copysign(1.0, phi0) * phi)))
        arm_peak = float(np.max(np.abs(th1)))
    else:
        settling = arm_over = pend_over = math.nan
        before = th1[:max(k_fall, 1)]
        arm_peak = float(np.max(np.abs(before))) if np.isfinite(before).all() else math.inf
    if not has_arm:
        arm_peak = arm_over = math.nan
    # voltages up to the fall only (the demand on a fallen pendulum is meaningless)
    u_live = u_demand[:max(k_fall, 1)]
    finite_u = u_live[np.isfinite(u_live)]
    with np.errstate(invalid="ignore"):
        over = np.flatnonzero(np.abs(u_live) > u_max)
    k_sat = int(over[0]) if over.size else None
    return {
        "stabilized": stabilized,
        "settling_time": settling,
        "arm_peak": arm_peak,
        "arm_overshoot": arm_over,
        "pendulum_overshoot": pend_over,
        "peak_voltage": float(np.max(np.abs(finite_u))) if finite_u.size else math.nan,
        "saturation_time": float(np.count_nonzero(np.abs(finite_u) > u_max)) * dt,
        "initial_voltage": float(abs(u_demand[0])) if u_demand.size else math.nan,
        "saturation_start": float(t[k_sat]) if k_sat is not None else math.nan,
        "arm_at_saturation": float(abs(th1[k_sat])) if k_sat is not None else math.nan,
        "fall_time": float(t[k_fall]) if k_fall < t.size else math.nan,
    }


#: Below this damping ratio a pole pair counts as lightly damped in :func:`saturation_cause`.
LIGHT_DAMPING = 0.3
#: An arm swing (rad) beyond which :func:`saturation_cause` calls a design too slow.
ARM_SWING = 1.0


def saturation_cause(run, poles, *, u_max: float) -> tuple[str, str]:
    """Why a balancing run hit the voltage limit (or fell), as a kind and a sentence.

    The voltage a linear law asks for is not monotone in the pole speed: from rest at a tilt
    ``phi0`` it starts at ``|Kp2 phi0|``, which grows quickly with the poles' speed, but slow
    poles let the pendulum and the arm drift far before the law catches them, and the demand
    then grows again. The kinds, tested in this order:

    - ``"fast"``: the demand at release ``initial_voltage`` already exceeds ``u_max``;
    - ``"damping"``: a complex pair has a damping ratio below :data:`LIGHT_DAMPING` (its
      oscillation grows into saturation);
    - ``"slow"``: the arm has swung :data:`ARM_SWING` rad or more when the demand first exceeds
      ``u_max`` (or, without saturation, before the fall);
    - ``"tilt"``: none of these: the design is reasonable and the tilt too large for it.

    Parameters
    ----------
    run : mapping
        One row of :attr:`Evaluation.runs` (the fields of :func:`closed_loop_metrics`).
    poles : array_like of complex
        The closed-loop poles of the linear model, 1/s.
    u_max : float
        Saturation, V.

    Returns
    -------
    kind : str
        ``"fast"``, ``"damping"``, ``"slow"`` or ``"tilt"``.
    sentence : str
        What happened and what to change, for a message (no leading capital, no full stop).
    """
    poles = validate.array(poles, "poles", shape=(None,), unit="1/s", complex_ok=True,
                           min_size=1)
    u_max = _positive("u_max", u_max, "V")
    fields = {}
    for key in ("initial_voltage", "saturation_start", "arm_peak", "arm_at_saturation"):
        try:
            value = run[key]
        except (KeyError, IndexError, TypeError):
            raise validate.InputError(
                f"run must be one row of Evaluation.runs (the fields of closed_loop_metrics), "
                f"with {key!r}; got {validate.describe(run)}") from None
        fields[key] = float(validate.array(value, f"run[{key!r}]", shape=(), finite=False))
    u0 = fields["initial_voltage"]
    t_sat = fields["saturation_start"]
    if math.isnan(t_sat):
        when, arm = "", fields["arm_peak"]
    else:
        when, arm = f" at t = {t_sat:.2f} s", fields["arm_at_saturation"]
    if u0 > u_max:
        return "fast", (f"the controller asks for {u0:.3g} V at release (|Kp2 phi0|), more "
                        f"than the {u_max:g} V the amplifier gives, so the poles are too fast "
                        "for this tilt: choose slower poles or expect a smaller recoverable "
                        "tilt")
    with np.errstate(over="ignore"):
        pairs = poles[poles.imag > 1e-9 * max(1.0, float(np.max(np.abs(poles))))]
    zeta = damping_ratios(pairs) if pairs.size else np.zeros(0)
    if zeta.size and float(zeta.min()) < LIGHT_DAMPING:
        i = int(np.argmin(zeta))
        return "damping", (f"the least-damped pair (zeta = {zeta[i]:.2f}, Re s = "
                           f"{pairs[i].real:.2f} 1/s) swings up until the controller asks for "
                           f"more than {u_max:g} V{when}, so that pair is too lightly damped: "
                           "raise its damping ratio")
    if arm >= ARM_SWING:
        return "slow", (f"the arm swings {arm:.2f} rad before the controller catches the "
                        f"pendulum and then asks for more than {u_max:g} V{when}, so the poles "
                        "are too slow: move the slowest poles left")
    return "tilt", (f"the controller asks for more than {u_max:g} V{when} (from "
                    f"{u0:.3g} V at release), so the tilt is too large for these poles")


@dataclass(frozen=True, eq=False)
class Evaluation:
    """Result of :func:`evaluate`.

    Attributes
    ----------
    K : ndarray, shape (n,)
        Voltage gains ``K_u`` for ``u = -K_u [theta1, phi, theta1_dot, phi_dot]``, V/rad, V s/rad
        (for a compensator the gain it stands in for, NaN if it names none).
    gains : dict
        The same as rig gains ``Kp1, Kp2`` (V/rad), ``Kd1, Kd2`` (V s/rad), handout eq. (17)
        (the system's ``gain_names``).
    poles : ndarray of complex, shape (n,)
        Closed-loop poles of the linearized model, ``eig(A - B_u K_u)`` (eq. (28)-(29)), 1/s;
        for a compensator the sampled loop's, ``n`` plus its order.
    damping : ndarray, shape (n,)
        Damping ratio of each pole (dimensionless).
    omega_n : ndarray, shape (n,)
        Natural frequency of each pole, rad/s.
    runs : pandas.DataFrame
        One row per initial tilt (index ``tilt``, rad): the columns of
        :func:`closed_loop_metrics`.
    response : BatchResult
        The nonlinear runs (one per tilt, every sample): states and applied voltage.
    u_demand : ndarray, shape (n_tilts, m)
        The controller's output before saturation, V.
    warnings : tuple of str
        Why the design may fail on the rig (saturation, bandwidth, instability); empty if none.
    u_max, rate, bandwidth : float
        The limits used: V, Hz, rad/s.
    system : labkit.systems.System
        The system evaluated (the single pendulum unless said).
    about : str
        The equilibrium balanced about.
    """

    K: np.ndarray
    gains: dict
    poles: np.ndarray
    damping: np.ndarray
    omega_n: np.ndarray
    runs: pd.DataFrame
    response: BatchResult = field(repr=False)
    u_demand: np.ndarray = field(repr=False)
    warnings: tuple[str, ...]
    u_max: float
    rate: float
    bandwidth: float
    system: System = field(default=SINGLE, repr=False)
    about: str = "up"

    def deviation(self) -> np.ndarray:
        """The runs' states as deviations from the equilibrium, wrapped angles wrapped to
        (-pi, pi] (SI units), shape ``(n_tilts, m, n)``: for the single pendulum upright
        ``[theta1, phi, theta1_dot, phi_dot]``."""
        with np.errstate(invalid="ignore"):
            return self.system.deviation(self.response.x, self.about)

    @property
    def stable(self) -> bool:
        """Whether every closed-loop pole of the linear model is in the open left half plane."""
        return bool(np.all(self.poles.real < 0))

    @property
    def stabilizes(self) -> bool:
        """Whether the nonlinear model recovers from every initial tilt evaluated."""
        return bool(self.runs["stabilized"].all())


def evaluate(
    p,
    K,
    *,
    input: Literal["torque", "voltage"] | None = None,
    tilts=(0.05, 0.1, 0.2),
    t_final: float = 5.0,
    rate: float = RIG_RATE,
    u_max: float = RIG_U_MAX,
    bandwidth: float = RIG_BANDWIDTH,
    settle: float = 0.02,
    system: System = SINGLE,
    about: str | None = None,
) -> Evaluation:
    """Evaluate an upright design: linear poles, and nonlinear runs with the rig's limits.

    The linear part is handout eq. (28)-(29): the poles of ``A - B K`` with A, B from
    :func:`labkit.model.linearize` (voltage input, so the gain is the one typed into the rig).
    The nonlinear part releases the point-mass model (eq. (8)-(11)) at rest from each tilt
    ``phi0`` (``x0 = [0, pi + phi0, 0, 0]``) under the sampled controller (``rate``, zero-order
    hold) with the amplifier's saturation ``u_max`` (:func:`labkit.simulate.simulate_batch`),
    and measures each run with :func:`closed_loop_metrics`.

    Warnings (the handout's limits, section 2.3: "if the roots of the characteristic
    polynomial are too far in the left half plane, the motor will not be able to apply the input
    torque"): a closed-loop pole in the right half plane; a run whose controller asks for more
    than ``u_max`` (saturation: the linear design no longer holds), with its cause from
    :func:`saturation_cause` (poles too fast, too slow, too lightly damped, or the tilt too
    large); a pole faster than ``bandwidth`` (the rig's velocity estimate cannot follow it); a
    run that does not recover, with the time it falls.

    Parameters
    ----------
    p : PendulumParams (or the system's ``params_type``)
        The model to evaluate on (identified parameters).
    K : array_like, shape (1, n) or (n,); or dict; or LinearFeedback
        The gain for ``u = -K x``: an array in the units ``input`` names; a dict of rig gains
        ``{Kp1, Kp2, Kd1, Kd2}`` (V/rad, V s/rad; as from :func:`rig_gains`); or a controller
        from :func:`state_feedback`; or an output-feedback
        :class:`~labkit.simulate.LinearCompensator` (then the poles are the sampled loop's,
        :func:`labkit.design.sampled_closed_loop_poles`, and there is no bandwidth warning:
        the compensator's own filter or observer is what limits it).
    input : {"torque", "voltage"}, optional
        Required for an array ``K``: ``"torque"`` for ``K_tau`` (N m/rad, designed with the
        handout's B; divided by ``p.Km``), ``"voltage"`` for ``K_u`` (V/rad).
    tilts : sequence of float, optional
        Initial tilts ``phi0 = theta2 - pi``, rad, nonzero, ``|phi0| < pi/2`` (default 0.05,
        0.1 and 0.2 rad: about 3, 6 and 11 degrees).
    t_final : float, optional
        Length of each run, s (default 5).
    rate : float, optional
        Controller sample rate, Hz (default :data:`RIG_RATE`).
    u_max : float, optional
        Saturation, V (default :data:`RIG_U_MAX`).
    bandwidth : float, optional
        Fastest pole magnitude the rig can follow, rad/s (default :data:`RIG_BANDWIDTH`).
    settle : float, optional
        Settling band, a fraction of each signal's largest excursion (default 0.02).
    system : labkit.systems.System, optional
        The system (default the single pendulum); the tilt is applied to ``system.tilt``.
    about : str, optional
        The equilibrium balanced about (default ``system.balance``: upright).

    Returns
    -------
    Evaluation

    Raises
    ------
    ValueError
        Ambiguous or wrong gain units or shapes, bad tilts or limits.

    Examples
    --------
    >>> from labkit import example_params
    >>> from labkit.design import place
    >>> from labkit.model import linearize
    >>> p = example_params()
    >>> A, B = linearize(p, "up")
    >>> ev = evaluate(p, place(A, B, [-5, -5, -5, -5]), input="torque", tilts=[0.1])
    >>> bool(ev.runs.loc[0.1, "stabilized"]), ev.warnings
    (True, ())
    """
    system, about = _system_about(system, about)
    fb = _feedback(p, K, input, system, about)
    tilts = _tilts(tilts)
    u_max = _positive("u_max", u_max, "V")
    bandwidth = _positive("bandwidth", bandwidth, "rad/s")
    rate = _positive("rate", rate, "Hz")
    settle = validate.real(settle, "settle", low=0.0, high=1.0, low_open=True, high_open=True,
                           hint=" (a fraction of each signal's largest excursion)")
    t_final = _positive("t_final", t_final, "s", high=MAX_T_FINAL)
    A, B = system.linearize(p, about, input="voltage")
    poles = _poles(A, B, fb, rate)
    x0s = _initial_states(system, about, {system.tilt: tilts})
    res = _batch(p, x0s, t_final, fb, rate, u_max, system)
    with np.errstate(invalid="ignore", over="ignore"):
        u_dem = (fb.demand(res.x, res.u) if isinstance(fb, LinearCompensator)
                 else -(fb.deviation(res.x) @ fb.K))
    rows = [
        closed_loop_metrics(res.t, res.x[i], u_dem[i], u_max=u_max, phi0=tilts[i], settle=settle,
                            system=system, about=about)
        for i in range(tilts.size)
    ]
    runs = pd.DataFrame(rows, index=pd.Index(tilts, name="tilt"))
    notes = []
    if np.any(poles.real >= 0):
        notes.append(
            "unstable design: closed-loop pole(s) "
            + ", ".join(f"{s:.3g}" for s in poles[poles.real >= 0])
            + " 1/s are not in the left half plane (eq. (29)); no tilt is recovered for long"
        )
    fastest = float(np.max(np.abs(poles)))
    if fastest > bandwidth and not isinstance(fb, LinearCompensator):
        notes.append(
            f"bandwidth: the fastest closed-loop pole has |s| = {fastest:.3g} rad/s, beyond the "
            f"{bandwidth:.3g} rad/s the rig's loop can follow (its velocity filter); choose "
            "slower poles (handout section 2.3)"
        )
    sat = runs[runs["peak_voltage"] > u_max]
    if not sat.empty:
        tilt = float(sat.index[0])
        run = sat.iloc[0]
        _, why = saturation_cause(run, poles, u_max=u_max)
        notes.append(
            f"saturation: from a tilt of {tilt:.3g} rad {why} (saturated for "
            f"{run['saturation_time']:.3g} s, where the linear design does not hold)"
        )
    fell = runs[~runs["stabilized"].to_numpy(bool)]
    if not fell.empty and not np.any(poles.real >= 0):
        notes.append(
            "not recovered on the nonlinear model from tilt(s) "
            + ", ".join(
                f"{float(v):.3g} rad" + ("" if math.isnan(r["fall_time"])
                                         else f" (falls after {r['fall_time']:.2f} s)")
                for v, r in fell.iterrows()
            )
        )
    return Evaluation(
        K=_gain(fb, system.n_states),
        gains=dict(zip(system.gain_names, (float(k) for k in _gain(fb, system.n_states)),
                       strict=True)),
        poles=poles,
        damping=damping_ratios(poles),
        omega_n=natural_frequencies(poles),
        runs=runs,
        response=res,
        u_demand=u_dem,
        warnings=tuple(notes),
        u_max=u_max,
        rate=rate,
        bandwidth=bandwidth,
        system=system,
        about=about,
    )


@dataclass(frozen=True, eq=False)
class RegionOfAttraction:
    """Result of :func:`region_of_attraction`.

    Attributes
    ----------
    axes : tuple of str
        The state components the grid varies (the system's state names), in order: the first
        is a map's horizontal axis, the second its vertical one. The single pendulum's default
        map: ``("theta2", "theta2_dot", "theta1")``.
    grids : tuple of ndarray
        Their initial values as deviations from the equilibrium, in the state's unit (rad,
        rad/s), one array per axis: for the default map the tilt ``phi = theta2 - pi``, its
        rate and the arm angle. :meth:`values` and :meth:`label` give one by name.
    recovered : ndarray of bool, shape ``(len(grids[-1]), ..., len(grids[0]))``
        The axes in reverse order (an image: rows the second axis, columns the first):
        ``recovered[j, i]`` of a two-axis map is the run from ``x_eq + grids[0][i] e_a +
        grids[1][j] e_b`` (``a, b`` the two axes; every other state at the equilibrium)
        balanced again (see :data:`RECOVERY_TOL`). The default map: ``recovered[k, j, i]``
        from ``[theta1[k], pi + phi[i], 0, phi_dot[j]]``.
    peak_voltage : ndarray, same shape
        Largest applied ``|u|`` of each run, V (the clamp ``u_max`` where it saturated).
    max_tilt : float
        Largest ``s`` (rad) up to which every tilt from rest ``x_eq + s d`` along
        :attr:`direction` is recovered, from a finer scan (resolution ``tilt_resolution``;
        :func:`max_tilt`). The models are odd (``x -> -x`` maps runs onto runs), so the same
        holds for ``-s``. ``pi/2`` means "every tilt below the horizontal".
    direction : dict
        The scan's direction, state name -> component, the largest ``|component|`` 1
        (default ``{"theta2": 1.0}``: the system's tilt alone).
    tilt_resolution : float
        Step of that scan, rad.
    t_final, rate, u_max : float
        Run length (s), sample rate (Hz) and saturation (V) used.
    system : labkit.systems.System
    about : str
        The equilibrium balanced about.
    """

    axes: tuple[str, ...]
    grids: tuple[np.ndarray, ...]
    recovered: np.ndarray
    peak_voltage: np.ndarray = field(repr=False)
    max_tilt: float
    direction: dict
    tilt_resolution: float
    t_final: float
    rate: float
    u_max: float
    system: System = field(default=SINGLE, repr=False)
    about: str = "up"

    @property
    def fraction(self) -> float:
        """Fraction of the grid's initial states that are recovered."""
        return float(np.mean(self.recovered))

    def values(self, name: str) -> np.ndarray:
        """The grid of state ``name`` (a deviation from the equilibrium, the state's unit).

        Raises
        ------
        ValueError
            ``name`` is not one of :attr:`axes`.
        """
        if name not in self.axes:
            raise ValueError(f"the map's axes are {', '.join(self.axes)}; {name!r} is not one "
                             "of them")
        return self.grids[self.axes.index(name)]

    def label(self, name: str) -> str:
        """What the grid of state ``name`` is, with its unit, for an axis label: the state's
        name minus its equilibrium value, e.g. ``"theta2 - pi (rad)"``, ``"theta3 (rad)"``."""
        self.values(name)  # a clear error for a name that is not an axis
        return _deviation_label(self.system, self.about, self.system.state_names.index(name))

    # the default map's three axes by their single-pendulum names
    def _named(self, i: int | None, what: str) -> np.ndarray:
        name = None if i is None else self.system.state_names[i]
        if name not in self.axes:
            raise AttributeError(f"this map does not vary {what} (its axes are "
                                 f"{', '.join(self.axes)}): use values(name)")
        return self.values(name)

    @property
    def phi(self) -> np.ndarray:
        """The grid of the tilted angle (``system.tilt``), rad: ``values("theta2")``."""
        return self._named(self.system.tilt, "the tilt")

    @property
    def phi_dot(self) -> np.ndarray:
        """The grid of the tilted angle's rate, rad/s: ``values("theta2_dot")``."""
        return self._named(self.system.rate_index(self.system.tilt), "the tilt's rate")

    @property
    def theta1(self) -> np.ndarray:
        """The grid of the arm angle (``system.arm``), rad: ``values("theta1")``."""
        return self._named(self.system.arm, "the arm angle")


def _deviation_label(system: System, about: str, i: int) -> str:
    """``"<state name> - <equilibrium value> (<unit>)"`` for component ``i``."""
    name, unit = system.state_names[i], system.state_units[i]
    v = float(system.equilibrium(about)[i])
    if v == 0.0:
        return f"{name} ({unit})"
    for k, text in ((1, "pi"), (2, "2pi")):
        if math.isclose(abs(v), k * math.pi):
            value = text
            break
    else:
        value = f"{abs(v):.4g}"
    return f"{name} {'-' if v > 0 else '+'} {value} ({unit})"


def _grid(name: str, values, unit: str) -> np.ndarray:
    arr = np.atleast_1d(validate.real_array(values, name, unit=unit))
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(
            f"{name} must be a non-empty 1-D sequence of finite values ({unit}), got {values!r}"
        )
    if arr.size > 1 and np.any(np.diff(arr) <= 0):
        raise ValueError(f"{name} must be strictly increasing ({unit}), got {arr}")
    return arr


def _state_index(system: System, name, what: str, *, coordinate: bool = False) -> int:
    names = system.state_names[:system.n_coordinates] if coordinate else system.state_names
    if not isinstance(name, str) or name not in names:
        raise ValueError(f"{what} must name {'a coordinate' if coordinate else 'a state'} of "
                         f"the {system.name} ({', '.join(names)}), got {name!r}")
    return system.state_names.index(name)


def _map_grid(p, system: System, about: str, grid, phi, phi_dot, theta1
              ) -> dict[str, np.ndarray]:
    """The validated grid, state name -> values (deviations), from ``grid`` or the default
    map's ``phi``, ``phi_dot`` and ``theta1``."""
    if grid is not None:
        if phi is not None or phi_dot is not None or theta1 is not None:
            raise ValueError("give either grid={state name: values} or phi, phi_dot and "
                             "theta1 (the default map's axes), not both")
        if not isinstance(grid, Mapping) or not grid:
            raise ValueError(f"grid must be a non-empty dict state name -> initial values "
                             f"(deviations from the equilibrium), got {grid!r}")
        out = {}
        for name, values in grid.items():
            i = _state_index(system, name, "each key of grid")
            out[name] = _grid(f"grid[{name!r}]", values, system.state_units[i])
        return out
    tilt = system.tilt
    if phi is None:
        phi = np.linspace(-math.pi / 2, math.pi / 2, 41)
    if phi_dot is None:
        A, _ = system.linearize(p, about, input="torque")
        lam = float(np.max(np.linalg.eigvals(A).real))
        phi_dot = np.linspace(-lam, lam, 31)
    theta1 = _grid("theta1", (0.0,) if theta1 is None else theta1, "rad")
    out = {system.state_names[tilt]: _grid("phi", phi, "rad"),
           system.state_names[system.rate_index(tilt)]: _grid("phi_dot", phi_dot, "rad/s")}
    if system.arm is not None:
        out[system.state_names[system.arm]] = theta1
    elif np.any(theta1 != 0.0):
        raise ValueError(f"the {system.name} has no arm (system.arm is None): theta1 must be "
                         f"(0,), got {theta1}")
    return out


def _direction(system: System, direction) -> dict[str, float]:
    """The scan direction, state name -> component, scaled to a largest |component| of 1."""
    if direction is None:
        return {system.state_names[system.tilt]: 1.0}
    if not isinstance(direction, Mapping) or not direction:
        raise ValueError(f"direction must be a non-empty dict coordinate name -> component "
                         f"(e.g. {{{system.state_names[system.tilt]!r}: 1.0}}), got "
                         f"{direction!r}")
    out = {}
    for name, value in direction.items():
        _state_index(system, name, "each key of direction", coordinate=True)
        out[name] = validate.real(value, f"direction[{name!r}]")
    scale = max(abs(v) for v in out.values())
    if scale == 0.0:
        raise ValueError(f"direction must have a nonzero component, got {direction!r}")
    return {k: v / scale for k, v in out.items()}


def _roa_settings(p, K, input, system, about, t_final, rate, u_max, tilt_resolution):
    system, about = _system_about(system, about)
    fb = _feedback(p, K, input, system, about)
    u_max = _positive("u_max", u_max, "V")
    rate = _positive("rate", rate, "Hz")
    res_tilt = validate.real(tilt_resolution, "tilt_resolution", unit="rad",
                             low=MIN_TILT_RESOLUTION, high=math.pi / 4,
                             hint=" (the step of the tilt scan for max_tilt)")
    t_final = _positive("t_final", t_final, "s", high=MAX_T_FINAL)
    return system, about, fb, t_final, rate, u_max, res_tilt


def _scan(p, fb, d: dict[str, float], resolution, t_final, rate, u_max, system,
          about) -> float:
    """Largest tilt ``s`` from rest along ``d`` before the first one that is not recovered,
    rad (steps of ``resolution`` up to the horizontal; batches of growing size, stopping at
    the first batch with a failure: the same answer as running every step)."""
    tilts = np.arange(resolution, math.pi / 2, resolution)
    offsets = {system.state_names.index(k): v for k, v in d.items()}
    every = max(1, round(rate / 100.0))  # 100 stored samples per second: the fall check
    start, size = 0, 32
    while start < tilts.size:
        chunk = tilts[start:start + size]
        x0s = _initial_states(system, about, {i: c * chunk for i, c in offsets.items()})
        ok = _roa_runs(p, x0s, t_final, fb, rate, u_max, every, system, about)
        if not ok.all():
            k = start + int(np.argmin(ok))
            return float(tilts[k - 1]) if k > 0 else 0.0
        start += size
        size *= 2
    return math.pi / 2


def region_of_attraction(
    p,
    K,
    *,
    input: Literal["torque", "voltage"] | None = None,
    grid: Mapping[str, Sequence[float]] | None = None,
    phi=None,
    phi_dot=None,
    theta1=None,
    direction: Mapping[str, float] | None = None,
    t_final: float = 5.0,
    rate: float = RIG_RATE,
    u_max: float = RIG_U_MAX,
    tilt_resolution: float = 0.005,
    system: System = SINGLE,
    about: str | None = None,
) -> RegionOfAttraction:
    """Which initial states the design balances on the nonlinear model with saturation.

    Every initial state of the grid is run for ``t_final`` on the system's nonlinear model
    (the single pendulum's point-mass model, handout eq. (8)-(11), unless ``system`` says
    otherwise) under the sampled, saturated controller
    (:func:`labkit.simulate.simulate_batch`) and marked recovered or not
    (:data:`RECOVERY_TOL`). A finer scan of tilts from rest along ``direction`` gives
    :attr:`RegionOfAttraction.max_tilt` (:func:`max_tilt`).
    Linear analysis (eq. (28)) promises stability only near upright; this map shows how far
    "near" reaches once the motor saturates and the model is nonlinear.

    The grid is either ``grid``, any state components of the system by name, or the default
    map over the tilt ``phi`` (on ``system.tilt``), its rate ``phi_dot`` and the arm angle
    ``theta1`` (on ``system.arm``): the initial states ``[theta1, pi + phi, 0, phi_dot]`` of
    the single pendulum.

    Parameters
    ----------
    p : PendulumParams (or the system's ``params_type``)
    K : array_like, dict or LinearFeedback
        The gain, as for :func:`evaluate`.
    input : {"torque", "voltage"}, optional
        Units of an array ``K``, as for :func:`evaluate`.
    grid : dict, optional
        State name -> initial values, as deviations from the equilibrium in the state's unit,
        each strictly increasing, e.g. ``{"theta2": phi2, "theta3": phi3}`` for the double
        pendulum's two tilts (:data:`labkit.systems.double.DOUBLE`); every state not named
        starts at the equilibrium. Not with ``phi``, ``phi_dot`` or ``theta1``.
    phi : array_like, optional
        Initial tilts, rad, increasing (default 41 values over ``[-pi/2, pi/2]``).
    phi_dot : array_like, optional
        Initial pendulum rates, rad/s, increasing (default 31 values over
        ``[-lambda, lambda]`` with ``lambda`` the unstable open-loop pole, eq. (25)).
    theta1 : array_like, optional
        Initial arm angles, rad (default ``(0,)``; only ``(0,)`` for a system without an arm).
    direction : dict, optional
        Coordinate name -> component of the max-tilt scan (default the tilt alone, e.g.
        ``{"theta2": 1.0, "theta3": 1.0}``: the double's second link tilted twice as far).
    t_final, rate, u_max : float, optional
        Run length (s, default 5), sample rate (Hz), saturation (V).
    tilt_resolution : float, optional
        Step of the tilt scan for ``max_tilt``, rad (default 0.005).
    system : labkit.systems.System, optional
        The system (default the single pendulum).
    about : str, optional
        The equilibrium balanced about (default ``system.balance``: upright).

    Returns
    -------
    RegionOfAttraction

    Raises
    ------
    ValueError
        A grid or direction naming no state of the system, a grid that is not increasing or
        larger than :data:`MAX_RUNS`, both ``grid`` and the default map's arguments, bad gains
        or settings.
    """
    system, about, fb, t_final, rate, u_max, res_tilt = _roa_settings(
        p, K, input, system, about, t_final, rate, u_max, tilt_resolution)
    axes = _map_grid(p, system, about, grid, phi, phi_dot, theta1)
    d = _direction(system, direction)
    sizes = [v.size for v in reversed(axes.values())]  # the shape of the result
    runs = math.prod(sizes)
    if runs > MAX_RUNS:
        raise ValueError(
            f"the grid {' x '.join(reversed(axes))} has {' x '.join(map(str, sizes))} = {runs} "
            f"initial states, more than the {MAX_RUNS} runs one map may make: use coarser grids"
        )
    names = list(axes)
    mesh = np.meshgrid(*[axes[n] for n in reversed(names)], indexing="ij")
    shape = mesh[0].shape
    offsets = {system.state_names.index(n): m.ravel()
               for n, m in zip(reversed(names), mesh, strict=True)}
    x0s = _initial_states(system, about, offsets)
    every = max(1, round(rate / 100.0))  # 100 stored samples per second: the fall check
    res = _batch(p, x0s, t_final, fb, rate, u_max, system, every=every)
    rec = _recovered(res.final, _peak_deviation(system, about, res.x), system, about)
    with np.errstate(invalid="ignore"):
        peak = np.abs(res.u).max(axis=1)
    return RegionOfAttraction(
        axes=tuple(names), grids=tuple(axes[n] for n in names), recovered=rec.reshape(shape),
        peak_voltage=peak.reshape(shape),
        max_tilt=_scan(p, fb, d, res_tilt, t_final, rate, u_max, system, about),
        direction=d, tilt_resolution=res_tilt, t_final=float(t_final), rate=rate, u_max=u_max,
        system=system, about=about,
    )


def max_tilt(
    p,
    K,
    *,
    input: Literal["torque", "voltage"] | None = None,
    direction: Mapping[str, float] | None = None,
    t_final: float = 5.0,
    rate: float = RIG_RATE,
    u_max: float = RIG_U_MAX,
    tilt_resolution: float = 0.005,
    system: System = SINGLE,
    about: str | None = None,
) -> float:
    """The largest tilt from rest the design balances: :attr:`RegionOfAttraction.max_tilt`
    without the map.

    Tilts ``s = tilt_resolution, 2 tilt_resolution, ...`` up to the horizontal are released
    from rest at ``x_eq + s d`` (``d`` the ``direction``, its largest component 1) and run as
    for :func:`region_of_attraction`; the answer is the last ``s`` before the first one that
    is not recovered (0 if the first is not, ``pi/2`` if none fails). The runs stop at the
    first batch with a failure.

    Parameters
    ----------
    p, K, input
        As for :func:`region_of_attraction`.
    direction : dict, optional
        Coordinate name -> component (default the system's tilt alone: ``{"theta2": 1.0}``;
        the double pendulum's ``{"theta2": 1.0, "theta3": 1.0}`` tilts the second link
        twice as far from vertical as the first).
    t_final, rate, u_max, tilt_resolution, system, about
        As for :func:`region_of_attraction`.

    Returns
    -------
    float
        rad.
    """
    system, about, fb, t_final, rate, u_max, res_tilt = _roa_settings(
        p, K, input, system, about, t_final, rate, u_max, tilt_resolution)
    return _scan(p, fb, _direction(system, direction), res_tilt, t_final, rate, u_max, system,
                 about)


def _roa_runs(p, x0s, t_final, fb, rate, u_max, every, system, about) -> np.ndarray:
    res = _batch(p, x0s, t_final, fb, rate, u_max, system, every=every)
    return _recovered(res.final, _peak_deviation(system, about, res.x), system, about)


@dataclass(frozen=True, eq=False)
class Robustness:
    """Result of :func:`robustness`.

    Attributes
    ----------
    names : tuple of str
        The uncertain parameters (fields of :class:`~labkit.params.PendulumParams`, or of the
        system's ``params_type``).
    draws : pandas.DataFrame
        One row per draw, one column per uncertain parameter (SI units).
    nominal_poles : ndarray of complex, shape (s,)
        Closed-loop poles with the nominal parameters, 1/s (``s`` states).
    poles : ndarray of complex, shape (n, s)
        Closed-loop poles of each draw, 1/s, column ``j`` matched to ``nominal_poles[j]``.
    stable : ndarray of bool, shape (n,)
        Every pole of the draw in the open left half plane.
    recovered : ndarray of bool, shape (n,) or None
        The nonlinear model of the draw recovered from ``tilt`` (None without a tilt).
    spread : pandas.DataFrame
        Per nominal pole: ``nominal_real``, ``nominal_imag``, ``real_mean``, ``real_std``,
        ``real_p05``, ``real_p95``, ``imag_std`` (1/s).
    tilt : float or None
        Initial tilt of the nonlinear runs, rad.
    clipped : int
        Draws whose damping came out negative and was set to 0.
    seed : int
    """

    names: tuple[str, ...]
    draws: pd.DataFrame
    nominal_poles: np.ndarray
    poles: np.ndarray = field(repr=False)
    stable: np.ndarray = field(repr=False)
    recovered: np.ndarray | None = field(repr=False)
    spread: pd.DataFrame
    tilt: float | None
    clipped: int
    seed: int

    @property
    def fraction_stable(self) -> float:
        """Fraction of draws whose linear closed loop is stable."""
        return float(np.mean(self.stable))

    @property
    def fraction_recovered(self) -> float | None:
        """Fraction of draws whose nonlinear model recovers from ``tilt`` (None without)."""
        return None if self.recovered is None else float(np.mean(self.recovered))

    @property
    def worst_real(self) -> float:
        """Largest real part of any pole over all draws, 1/s (the least stable draw)."""
        return float(np.max(self.poles.real))


def _uncertainty(p, uncertainty) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """(names, mean, covariance) from a dict of ufloats / standard deviations or (names, cov)."""
    from uncertainties import UFloat, covariance_matrix

    if isinstance(uncertainty, Mapping):
        names = tuple(uncertainty)
        values = list(uncertainty.values())
        if names and any(isinstance(v, UFloat) for v in values):
            # with ufloats, a plain number is a value without uncertainty (uncertainties
            # returns one for ufloat(x, 0), e.g. g)
            k = len(values)
            try:
                mean = np.array([getattr(v, "nominal_value", v) for v in values], dtype=float)
            except (TypeError, ValueError):
                raise ValueError(
                    f"uncertainty values must be ufloats or numbers, got {uncertainty!r}"
                ) from None
            idx = [i for i, v in enumerate(values) if isinstance(v, UFloat)]
            cov = np.zeros((k, k))
            cov[np.ix_(idx, idx)] = np.array(
                covariance_matrix([values[i] for i in idx]), dtype=float
            )
        elif all(
            isinstance(v, int | float | np.floating) and not isinstance(v, bool) for v in values
        ):
            mean = np.array([getattr(p, n, math.nan) for n in names], dtype=float)
            cov = np.diag(np.asarray(values, dtype=float) ** 2)
        else:
            raise ValueError(
                "uncertainty must map parameter names to ufloats (e.g. identify_arm(...).m1, "
                "their correlations are used) or all to standard deviations in SI units, got "
                f"{uncertainty!r}"
            )
    elif isinstance(uncertainty, Sequence) and len(uncertainty) == 2:
        names = tuple(uncertainty[0]) if not isinstance(uncertainty[0], str) else ()
        cov = np.asarray(uncertainty[1], dtype=float)
        mean = np.array([getattr(p, n, math.nan) for n in names], dtype=float)
    else:
        raise ValueError(
            "uncertainty must be a dict {name: ufloat}, a dict {name: standard deviation} or a "
            f"pair (names, covariance matrix), got {uncertainty!r}"
        )
    fields = tuple(f.name for f in dataclasses.fields(p))
    unknown = [n for n in names if n not in fields]
    if not names or unknown:
        raise ValueError(
            f"uncertain parameter names must be fields of {type(p).__name__} "
            f"({', '.join(fields)}); "
            f"got {list(names)}" + (f", unknown {unknown}" if unknown else "")
        )
    if len(set(names)) != len(names):
        raise ValueError(f"uncertain parameter names must be distinct, got {list(names)}")
    k = len(names)
    if cov.shape != (k, k) or not np.all(np.isfinite(cov)):
        raise ValueError(
            f"the covariance must be a finite ({k}, {k}) matrix for {list(names)}, got shape "
            f"{cov.shape}"
        )
    scale = max(float(np.max(np.abs(cov))), np.finfo(float).tiny)
    if np.max(np.abs(cov - cov.T)) > 1e-9 * scale:
        raise ValueError(f"the covariance must be symmetric, got\n{cov}")
    if np.min(np.linalg.eigvalsh(0.5 * (cov + cov.T))) < -1e-9 * scale:
        raise ValueError(f"the covariance must be positive semidefinite, got\n{cov}")
    return names, mean, 0.5 * (cov + cov.T)


def robustness(
    p,
    K,
    uncertainty,
    *,
    input: Literal["torque", "voltage"] | None = None,
    n: int = 1000,
    seed: int = 0,
    tilt: float | None = 0.1,
    t_final: float = 5.0,
    rate: float = RIG_RATE,
    u_max: float = RIG_U_MAX,
    system: System = SINGLE,
    about: str | None = None,
) -> Robustness:
    """Monte Carlo of a fixed design over the uncertainty of the identified parameters.

    The rig gains stay what was typed in (``K_u`` in V/rad: a torque gain is converted with the
    nominal ``p.Km`` once), while the plant's parameters are drawn from a normal distribution
    with the identification's covariance. For each draw: the closed-loop poles of the linear
    model (handout eq. (28)-(29), voltage input so the drawn ``Km`` counts), and, if ``tilt`` is
    given, whether the nonlinear model with saturation recovers from that tilt.

    Parameters
    ----------
    p : PendulumParams
        Nominal parameters; the fields not named in ``uncertainty`` stay at these values.
    K : array_like, dict or LinearFeedback
        The gain, as for :func:`evaluate`.
    uncertainty : dict or tuple
        - ``{name: ufloat}``, e.g. ``{"m1": arm.m1, "b1": arm.b1, "Km": arm.Km}`` from
          :func:`labkit.fitting.identify_arm` (or ``labkit.datasets.load_identified().ufloats()``):
          the draws are centred on the ufloats' nominal values with their covariance
          (correlations included, from ``uncertainties.covariance_matrix``); a plain number
          among ufloats is a value without uncertainty;
        - ``{name: standard deviation}`` (SI units): independent, centred on ``p``;
        - ``(names, covariance)``: centred on ``p``, covariance in SI units squared.
    input : {"torque", "voltage"}, optional
        Units of an array ``K``, as for :func:`evaluate`.
    n : int, optional
        Number of draws (default 1000).
    seed : int, optional
        Seed of ``numpy.random.default_rng`` (default 0): the same seed gives the same draws.
    tilt : float or None, optional
        Initial tilt for the nonlinear runs, rad (default 0.1); None for the linear part only.
    t_final, rate, u_max : float, optional
        As for :func:`evaluate`.
    system : labkit.systems.System, optional
        The system (default the single pendulum); its ``nonnegative`` fields (the dampings)
        are clipped at 0, every other drawn field must stay > 0.
    about : str, optional
        The equilibrium balanced about (default ``system.balance``: upright).

    Returns
    -------
    Robustness

    Raises
    ------
    ValueError
        Unknown parameter names, a covariance of the wrong shape or not positive semidefinite,
        a distribution that keeps drawing non-positive masses, lengths or ``Km``.
    """
    system, about = _system_about(system, about)
    fb = _feedback(p, K, input, system, about)
    n = validate.count(n, "n (number of draws)", low=1, high=MAX_RUNS)
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise ValueError(f"seed must be an int, got {validate.describe(seed)}")
    seed = validate.count(seed, "seed", low=0)
    if tilt is not None:
        tilt = float(_tilts([tilt])[0])
        # checked here: a bad run length must not pass for "not recovered" below
        t_final = _positive("t_final", t_final, "s", high=MAX_T_FINAL)
        rate = _positive("rate", rate, "Hz")
        u_max = _positive("u_max", u_max, "V")
        _check_timing(t_final, rate, DEFAULT_SUBSTEPS)  # a whole number of samples
    names, mean, cov = _uncertainty(p, uncertainty)
    rng = np.random.default_rng(seed)
    draws = rng.multivariate_normal(mean, cov, size=int(n), method="eigh")
    damp = [i for i, name in enumerate(names) if name in system.nonnegative]
    positive = [i for i, name in enumerate(names) if name not in system.nonnegative]
    for _ in range(20):  # redraw the few non-physical draws (a normal has unbounded tails)
        bad = np.any(draws[:, positive] <= 0, axis=1) if positive else np.zeros(n, bool)
        if not bad.any():
            break
        draws[bad] = rng.multivariate_normal(mean, cov, size=int(bad.sum()), method="eigh")
    else:
        raise ValueError(
            f"the distribution of {list(names)} keeps drawing non-positive masses, lengths or Km "
            f"(mean {mean}, standard deviations {np.sqrt(np.diag(cov))}): the uncertainty is "
            "too large for a normal model"
        )
    clipped = int(np.count_nonzero(np.any(draws[:, damp] < 0, axis=1))) if damp else 0
    if damp:
        draws[:, damp] = np.maximum(draws[:, damp], 0.0)
    A0, B0 = system.linearize(p, about, input="voltage")
    rate = _positive("rate", rate, "Hz")
    nominal = _poles(A0, B0, fb, rate)
    s = nominal.size
    poles = np.empty((n, s), dtype=complex)
    recovered = np.empty(n, dtype=bool) if tilt is not None else None
    x0 = _initial_states(system, about, {system.tilt: np.array([tilt or 0.0])})[0]
    columns = list(system.state_names)
    for i in range(n):
        pi = dataclasses.replace(p, **dict(zip(names, (float(v) for v in draws[i]),
                                                strict=True)))
        A, B = system.linearize(pi, about, input="voltage")
        got = (_poles(A, B, fb, rate) if isinstance(fb, LinearCompensator)
               else np.linalg.eigvals(A - B @ fb.K[None, :]))
        rows, cols = linear_sum_assignment(np.abs(nominal[:, None] - got[None, :]))
        poles[i] = got[cols[np.argsort(rows)]]
        if recovered is not None:
            try:
                df = simulate(pi, x0, t_final, fb, rate=rate, u_max=u_max, system=system)
            except ValueError:  # diverged: not recovered
                recovered[i] = False
                continue
            x = df[columns].to_numpy()
            peak = _peak_deviation(system, about, x)
            recovered[i] = bool(_recovered(x[-1:], np.array([peak]), system, about)[0])
    stable = np.all(poles.real < 0, axis=1)
    spread = pd.DataFrame(
        {
            "nominal_real": nominal.real,
            "nominal_imag": nominal.imag,
            "real_mean": poles.real.mean(axis=0),
            "real_std": poles.real.std(axis=0, ddof=1) if n > 1 else np.zeros(s),
            "real_p05": np.percentile(poles.real, 5, axis=0),
            "real_p95": np.percentile(poles.real, 95, axis=0),
            "imag_std": poles.imag.std(axis=0, ddof=1) if n > 1 else np.zeros(s),
        },
        index=pd.RangeIndex(s, name="pole"),
    )
    return Robustness(
        names=names,
        draws=pd.DataFrame(draws, columns=list(names)),
        nominal_poles=nominal,
        poles=poles,
        stable=stable,
        recovered=recovered,
        spread=spread,
        tilt=tilt,
        clipped=clipped,
        seed=int(seed),
    )

"""Identification of the arm: ``m1``, ``b1``, ``Km`` from its damped oscillations (handout 2.1).

One job: from the arm's ``(omega_n, sigma)`` under ``Kp1`` with known added masses, fit
``m1, b1, Km`` (:func:`identify_arm_from_values`, :func:`identify_arm` on recordings) and solve
the two-mass closed form (:func:`two_mass_closed_form`). The relations themselves, handout
eq. (19) and (22), are :func:`labkit.model.arm_oscillator` and :func:`labkit.model.arm_inertia`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from dataclasses import replace as dataclasses_replace
from typing import Any

import numpy as np
import pandas as pd
from scipy import optimize
from uncertainties import UFloat, correlated_values, covariance_matrix, ufloat

from ..model import arm_inertia, arm_oscillator
from ._common import FitError, _hysteresis_band, _length, _mass, _number, _show
from .oscillation import fit_damped_oscillation

# ============================================================================ arm identification


@dataclass(frozen=True)
class LineFit:
    """Weighted straight line ``y = slope * x + intercept`` (ufloats, correlated).

    Attributes
    ----------
    x, y : str
        Names of the columns of :attr:`ArmIdentification.points` that were fitted.
    slope, intercept : UFloat
        Fitted coefficients.
    x_intercept : UFloat
        Where the line crosses ``y = 0``: ``-m1`` for both straight-line forms of the arm.
    """

    x: str
    y: str
    slope: UFloat
    intercept: UFloat
    x_intercept: UFloat


@dataclass(frozen=True)
class ArmIdentification:
    """Result of :func:`identify_arm_from_values` / :func:`identify_arm`.

    Attributes
    ----------
    m1 : UFloat
        Effective point mass at the arm tip, kg (handout eq. (19)).
    b1 : UFloat
        Viscous damping of the arm joint, N m s/rad.
    Km : UFloat
        Gain from computer output to motor torque, N m/V.
    covariance : ndarray, shape (3, 3)
        Covariance of ``(m1, b1, Km)``.
    l1 : float
        Arm length used, m.
    chi2 : float
        Weighted sum of squared residuals at the solution.
    dof : int
        ``2 * n_recordings - 3``.
    points : pandas.DataFrame
        One row per recording: ``Kp1`` (V/rad), ``m0`` (kg), ``r0`` (m), ``m0_eq`` (the added
        mass moved to the arm tip, ``m0 r0^2 / l1^2``, kg), ``omega_n`` (rad/s), ``sigma``
        (1/s) with their ``_err`` (standard errors including the systematic floors), the
        straight-line ordinates ``Kp_over_omega2`` (V s^2/rad^2... i.e. V/rad per (rad/s)^2) and
        ``inv_2sigma`` (s) with errors, and the model values ``omega_n_fit``, ``sigma_fit``.
    frequency_line : LineFit
        ``Kp1 / omega_n^2 = (l1^2 / Km) (m1 + m0_eq)``: slope ``l1^2/Km``, x-intercept ``-m1``.
    damping_line : LineFit
        ``1 / (2 sigma) = (l1^2 / b1) (m1 + m0_eq)``: slope ``l1^2/b1``, x-intercept ``-m1``.
    fits : tuple
        The :class:`OscillationFit` of every recording (empty for the value-level function).
    """

    m1: UFloat
    b1: UFloat
    Km: UFloat
    covariance: np.ndarray = field(repr=False)
    l1: float
    chi2: float
    dof: int
    points: pd.DataFrame = field(repr=False)
    frequency_line: LineFit = field(repr=False)
    damping_line: LineFit = field(repr=False)
    fits: tuple = field(repr=False, default=())


def _sequence(values: Any, name: str) -> list:
    """``values`` as a list (one per recording), or a FitError naming ``name``."""
    if values is None or isinstance(values, str | bytes | dict) or np.ndim(values) == 0 and not (
            isinstance(values, Iterable)):
        raise FitError(f"{name} must be a sequence with one value per recording, got "
                       f"{_show(values) if values is None else type(values).__name__}")
    try:
        return list(np.ravel(np.asarray(values, dtype=object)))
    except (TypeError, ValueError) as exc:
        raise FitError(f"{name} must be a flat sequence of numbers: {exc}") from None


def _floats(values: Any, name: str) -> np.ndarray:
    """A sequence of plain numbers as float64, or a FitError naming ``name`` and the entry."""
    out = []
    for i, v in enumerate(_sequence(values, name)):
        if isinstance(v, bool | str | bytes) or v is None:
            raise FitError(f"{name}[{i}] must be a number, got {_show(v)}")
        try:
            out.append(float(v))
        except (TypeError, ValueError, OverflowError):
            raise FitError(f"{name}[{i}] must be a number, got {_show(v)}") from None
    return np.array(out, dtype=float)


def _nominal_and_cov(values: Sequence[Any], name: str) -> tuple[np.ndarray, list]:
    out, items = [], []
    for i, v in enumerate(_sequence(values, name)):
        if isinstance(v, UFloat):
            out.append(float(v.nominal_value))
            items.append(v)
        else:
            try:
                if isinstance(v, bool | str | bytes) or v is None:
                    raise TypeError
                out.append(float(v))
            except (TypeError, ValueError, OverflowError):
                raise FitError(f"{name}[{i}] must be a number or a ufloat, got {v!r}") from None
            items.append(None)
    return np.array(out), items


def _weighted_line(x: np.ndarray, y: np.ndarray, err: np.ndarray, xname: str, yname: str):
    X = np.column_stack([x, np.ones_like(x)])
    w = 1.0 / err
    coef, *_ = np.linalg.lstsq(X * w[:, None], y * w, rcond=None)
    dof = x.size - 2
    chi2 = float(np.sum(((X @ coef - y) * w) ** 2))
    cov = np.linalg.inv((X * w[:, None]).T @ (X * w[:, None]))
    if dof > 0:
        cov = cov * max(1.0, chi2 / dof)
    slope, intercept = correlated_values(coef, cov)
    return LineFit(xname, yname, slope, intercept, -intercept / slope)


def identify_arm_from_values(
    omega_n: Sequence[Any],
    sigma: Sequence[Any],
    Kp1: Sequence[float],
    m0: Sequence[float],
    r0: Sequence[float],
    l1: float,
    *,
    Kd1: Sequence[float] | None = None,
    frequency_rel_error: float = 2e-3,
    damping_rel_error: float = 0.2,
) -> ArmIdentification:
    """Identify ``m1, b1, Km`` from measured ``(omega_n, sigma)`` of the arm oscillation.

    Physics (handout eq. (19) and (22), ERRATA item 10): with the pendulum removed and the
    proportional law ``tau = -Km Kp1 theta1``, the arm with a known mass ``m0`` at radius
    ``r0`` obeys ``J theta1'' + b1 theta1' + Km Kp1 theta1 = 0`` with
    ``J = m1 l1^2 + m0 r0^2``, so ``omega_n^2 = Km Kp1 / J`` and ``sigma = b1 / (2 J)``.
    A derivative gain ``Kd1`` (the PD law of handout eq. (17) on the arm) adds ``Km Kd1`` to
    the damping: ``sigma = (b1 + Km Kd1) / (2 J)``; it is part of the model, so ``b1`` stays
    unbiased (with ``Kd1 = 0``, the usual case, the two forms are the same).
    All pairs are fitted at once by weighted nonlinear least squares (analytic Jacobian).

    Weighting: each residual is divided by its total standard error, the statistical one (if
    ``omega_n``/``sigma`` are ufloats, with their correlation) combined in quadrature with a
    systematic floor: ``frequency_rel_error * omega_n`` and ``damping_rel_error * sigma``.
    The frequency is therefore weighted far above the damping, deliberately: the frequency of a
    decay is its most repeatable number (it depends on the stiffness and the inertia only, and
    Coulomb friction or loop delay barely move it), while the decay rate is small and carries
    whatever friction is not viscous, amplitude dependence and delay (docs/sources.md,
    ERRATA 10: "The frequency is the far more repeatable measurement"); its fit error
    understates that. So ``m1`` and ``Km`` come from the frequencies and ``b1`` from the
    dampings given ``m1``. When the residuals exceed their errors (chi2/dof > 1) the covariance
    is scaled up by chi2/dof.

    Identifiability: the data must contain at least two different added inertias
    ``m0 r0^2`` (e.g. no mass and one mass). With a single inertia ``J`` every recording gives
    only ``Km Kp1 / J`` and ``b1 / J``; since ``Kp1`` is known, varying it just rescales
    ``omega_n^2`` and brings nothing new, so only ``Km/m1`` and ``b1/m1`` can be found. Two
    inertias, even at a single ``Kp1``, fix ``m1`` from the frequency ratio
    (``omega_a^2 / omega_b^2 = J_b / J_a``) and then ``Km`` and ``b1``.

    Parameters
    ----------
    omega_n : sequence of float or UFloat
        Natural frequencies, rad/s (> 0), e.g. ``OscillationFit.omega_n``.
    sigma : sequence of float or UFloat
        Decay rates, 1/s, e.g. ``OscillationFit.sigma``.
    Kp1 : sequence of float
        Proportional gain of each run, V/rad (> 0).
    m0 : sequence of float
        Added mass of each run, kg (>= 0).
    r0 : sequence of float or None
        Radius of the added mass, m (>= 0); None (for a run or all of them) means the arm tip,
        ``r0 = l1`` (handout eq. (22)), as in :func:`identify_arm`.
    l1 : float
        Arm length, m (> 0); ``m1`` is referred to this radius.
    Kd1 : sequence of float, optional
        Derivative gain of each run, V s/rad (>= 0; default: 0 for all).
    frequency_rel_error, damping_rel_error : float, optional
        Systematic relative errors of ``omega_n`` (default 0.2 %) and ``sigma`` (default 20 %).

    Returns
    -------
    ArmIdentification
        ``m1`` (kg), ``b1`` (N m s/rad), ``Km`` (N m/V) as correlated ufloats, and the
        straight-line forms for the student's plot.

    Raises
    ------
    FitError
        Fewer than two recordings, mismatched lengths, invalid values, fewer than two distinct
        added inertias (the message explains why), or data that give a non-positive mass or
        gain.
    """
    w_nom, w_items = _nominal_and_cov(omega_n, "omega_n")
    s_nom, s_items = _nominal_and_cov(sigma, "sigma")
    l1 = _length("l1 (arm length)", l1)
    Kp = _floats(Kp1, "Kp1")
    m0a = _floats(m0, "m0")
    # r0 missing (None) means the arm tip, as in identify_arm and handout eq. (22)
    r0a = _floats([l1 if v is None else v for v in _sequence(r0, "r0")], "r0")
    n = w_nom.size
    Kd = np.zeros(n) if Kd1 is None else _floats(Kd1, "Kd1")
    for i, v in enumerate(m0a):
        if math.isfinite(v) and v >= 0:
            _mass(f"m0[{i}]", v, allow_zero=True)
    for i, v in enumerate(r0a):
        if math.isfinite(v) and v >= 0:
            _length(f"r0[{i}]", v, allow_zero=True)
    lengths = {"omega_n": n, "sigma": s_nom.size, "Kp1": Kp.size, "m0": m0a.size, "r0": r0a.size,
               "Kd1": Kd.size}
    if len(set(lengths.values())) != 1:
        raise FitError(f"mismatched lengths: {lengths}; give one value of each per recording")
    for name, arr, ok, rule in (
        ("omega_n", w_nom, lambda a: a > 0, "> 0 rad/s"),
        ("sigma", s_nom, lambda a: np.isfinite(a), "finite (1/s)"),
        ("Kp1", Kp, lambda a: a > 0, "> 0 V/rad"),
        ("Kd1", Kd, lambda a: a >= 0, ">= 0 V s/rad"),
        ("m0", m0a, lambda a: a >= 0, ">= 0 kg"),
        ("r0", r0a, lambda a: a >= 0, ">= 0 m (or None: the arm tip)"),
    ):
        bad = np.flatnonzero(~(np.isfinite(arr) & ok(arr)))
        if bad.size:
            raise FitError(f"{name}[{bad[0]}] = {float(arr[bad[0]])!r}: must be {rule}")
    if n < 2:
        raise FitError(f"need at least 2 recordings to identify m1, b1 and Km, got {n}")
    I0 = m0a * r0a**2  # the added inertia, kg m^2 (handout eq. (22))
    if np.ptp(I0) <= 1e-6 * max(float(I0.max()), 1e-30):
        raise FitError(
            f"cannot identify m1, b1 and Km: all {n} recordings have the same added inertia "
            f"m0 r0^2 = {I0[0]:.4g} kg m^2 (Kp1 values {sorted(set(Kp.tolist()))} V/rad). With "
            f"one inertia J = m1 l1^2 + m0 r0^2 each run gives only omega_n^2 = Km Kp1 / J and "
            f"sigma = b1 / (2 J); Kp1 is known, so changing it merely rescales omega_n^2 and "
            f"only Km/m1 and b1/m1 can be found (handout section 2.1, ERRATA 10). Add runs "
            f"with a known mass m0 at radius r0 (handout eq. (22)) - one extra mass at a "
            f"single Kp1 is enough"
        )
    for name, v in (("frequency_rel_error", frequency_rel_error),
                    ("damping_rel_error", damping_rel_error)):
        if _number(name, v, "a relative error >= 0 (e.g. 0.2 for 20 %)") < 0:
            raise FitError(f"{name} must be >= 0 (a relative error), got {_show(v)}")

    # statistical covariance of all observations, then the systematic floors
    obs_items = [w_items[i] for i in range(n)] + [s_items[i] for i in range(n)]
    cov = np.zeros((2 * n, 2 * n))
    present = [i for i, it in enumerate(obs_items) if it is not None]
    if present:
        cov[np.ix_(present, present)] = np.array(covariance_matrix([obs_items[i] for i in present]))
    floor = np.concatenate([(frequency_rel_error * w_nom) ** 2, (damping_rel_error * s_nom) ** 2])
    cov = cov + np.diag(floor)
    if np.any(np.diag(cov) <= 0):
        raise FitError(
            "every omega_n and sigma needs an uncertainty: pass ufloats (e.g. from "
            "fit_damped_oscillation) or keep frequency_rel_error and damping_rel_error > 0"
        )
    try:
        chol = np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        raise FitError("the covariance of omega_n and sigma is not positive definite") from None
    obs = np.concatenate([w_nom, s_nom])

    def model(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m1, b1, Km = p
        # handout eq. (19)/(22): their one numeric home, on arrays of runs
        J = arm_inertia(m1, l1, m0a, r0a)
        w2, s = arm_oscillator(m1, b1, Km, l1, Kp, m0=m0a, r0=r0a, Kd1=Kd)
        w = np.sqrt(np.maximum(w2, 0.0))
        c = b1 + Km * Kd  # total viscous damping: the joint's and the derivative gain's
        jac = np.zeros((2 * n, 3))
        jac[:n, 0] = -w * l1**2 / (2.0 * J)
        jac[:n, 2] = w / (2.0 * Km)
        jac[n:, 0] = -c * l1**2 / (2.0 * J**2)
        jac[n:, 1] = 1.0 / (2.0 * J)
        jac[n:, 2] = Kd / (2.0 * J)
        return np.concatenate([w, s]), jac

    # start: the straight-line forms, unweighted
    m0_eq = I0 / l1**2
    yk = Kp / w_nom**2
    slope, icpt = np.polyfit(m0_eq, yk, 1)
    if slope <= 0 or icpt <= 0:
        raise FitError(
            f"inconsistent data: Kp1/omega_n^2 should grow linearly with the added mass and be "
            f"positive at m0 = 0 (slope l1^2/Km, intercept m1 l1^2/Km), got slope {slope:.3g}, "
            f"intercept {icpt:.3g}; check the Kp1, m0 and r0 of each recording"
        )
    Km0, m10 = l1**2 / slope, icpt / slope
    b10 = float(np.mean(2.0 * s_nom * (m10 * l1**2 + I0) - Km0 * Kd))
    p0 = np.array([m10, b10, Km0])
    typical = np.array([m10, max(abs(b10), 1e-9), Km0])

    def resid(p):
        return np.linalg.solve(chol, model(p)[0] - obs)

    def jac(p):
        return np.linalg.solve(chol, model(p)[1])

    res = optimize.least_squares(resid, p0, jac=jac, method="lm", x_scale=typical)
    p = res.x
    if p[0] <= 0 or p[2] <= 0:
        raise FitError(
            f"inconsistent data: the best fit has m1 = {p[0]:.3g} kg, Km = {p[2]:.3g} N m/V "
            f"(both must be > 0); check the metadata of the recordings"
        )
    chi2 = float(np.sum(res.fun**2))
    dof = 2 * n - 3
    Jw = jac(p)
    cov_p = np.linalg.inv(Jw.T @ Jw)
    if dof > 0:
        cov_p = cov_p * max(1.0, chi2 / dof)
    m1_u, b1_u, Km_u = correlated_values(p, cov_p)

    # straight-line forms for the student's plot
    tot_err = np.sqrt(np.diag(cov))
    w_err, s_err = tot_err[:n], tot_err[n:]
    pred = model(p)[0]
    points = pd.DataFrame(
        {
            "Kp1": Kp,
            "m0": m0a,
            "r0": r0a,
            "m0_eq": m0_eq,
            "omega_n": w_nom,
            "omega_n_err": w_err,
            "sigma": s_nom,
            "sigma_err": s_err,
            "Kp_over_omega2": yk,
            "Kp_over_omega2_err": 2.0 * Kp / w_nom**3 * w_err,
        }
    )
    with np.errstate(divide="ignore"):
        points["inv_2sigma"] = 1.0 / (2.0 * s_nom)
        points["inv_2sigma_err"] = s_err / (2.0 * s_nom**2)
    points["omega_n_fit"] = pred[:n]
    points["sigma_fit"] = pred[n:]
    freq_line = _weighted_line(
        m0_eq, yk, points["Kp_over_omega2_err"].to_numpy(), "m0_eq", "Kp_over_omega2"
    )
    if np.all(s_nom > 0):
        damp_line = _weighted_line(
            m0_eq,
            points["inv_2sigma"].to_numpy(),
            points["inv_2sigma_err"].to_numpy(),
            "m0_eq",
            "inv_2sigma",
        )
    else:
        nan = ufloat(math.nan, math.nan)
        damp_line = LineFit("m0_eq", "inv_2sigma", nan, nan, nan)
    return ArmIdentification(
        m1=m1_u,
        b1=b1_u,
        Km=Km_u,
        covariance=np.array(covariance_matrix([m1_u, b1_u, Km_u])),
        l1=l1,
        chi2=chi2,
        dof=dof,
        points=points,
        frequency_line=freq_line,
        damping_line=damp_line,
    )


def _motion_start(y: np.ndarray) -> int:
    """Index at which a record that starts held at rest begins to move (0 if it moves at once).

    The first sample 5 % of the range away from the starting value marks the motion; the
    release is the last sample before it that was still within the noise band of the rest
    value (the median of the samples before).
    """
    band = _hysteresis_band(y)
    far = np.flatnonzero(np.abs(y - y[0]) > 0.05 * float(np.ptp(y)))
    if far.size == 0 or far[0] < 3:
        return 0
    rest = float(np.median(y[: far[0]]))
    near = np.flatnonzero(np.abs(y[: far[0]] - rest) <= band)
    return int(near[-1]) if near.size else 0


def identify_arm(
    recordings: Sequence[Any],
    l1: float,
    *,
    frequency_rel_error: float = 2e-3,
    damping_rel_error: float = 0.2,
) -> ArmIdentification:
    """Identify ``m1, b1, Km`` from arm-oscillation recordings (handout section 2.1).

    Each recording (``labkit.data.Recording`` with ``meta["experiment"] == "arm_oscillation"``,
    pendulum removed, controller on with the proportional gain ``Kp1`` in the metadata (a
    derivative gain ``Kd1`` is modelled; ``Kp2`` and ``Kd2`` must be 0), optional added mass
    ``m0`` at radius ``r0``) is fitted with :func:`fit_damped_oscillation` on ``theta1`` from the
    moment it starts to move (a leading stretch held at rest is cut off), then
    :func:`identify_arm_from_values` fits all ``(omega_n, sigma)`` pairs together; see there for
    the physics (handout eq. (19), (22)), the weighting and the identifiability condition.

    Parameters
    ----------
    recordings : sequence of Recording
        At least two runs with at least two different added inertias ``m0 r0^2``.
        ``m0`` missing means no added mass; ``r0`` missing means the mass sits at the tip
        (``r0 = l1``, as in handout eq. (22)).
    l1 : float
        Arm length, m.
    frequency_rel_error, damping_rel_error : float, optional
        Systematic relative errors, see :func:`identify_arm_from_values`.

    Returns
    -------
    ArmIdentification
        With :attr:`ArmIdentification.fits` holding each recording's oscillation fit.

    Raises
    ------
    FitError
        A recording of the wrong kind, with the pendulum attached, the controller off, no
        ``Kp1`` or a nonzero ``Kp2``/``Kd2``; a fit that fails (the message names the
        recording), or a set that cannot identify all three parameters. ``recordings`` that is
        not a sequence of Recordings (one Recording, None, a string; a generator is read once)
        and lengths or masses that cannot be in m or kg (``l1=83``: the message says "83 mm,
        pass l1=0.083").
    """
    if recordings is None or isinstance(recordings, str | bytes | dict) or (
            hasattr(recordings, "meta") and hasattr(recordings, "frame")):
        got = "a single Recording" if hasattr(recordings, "frame") else _show(recordings) if (
            recordings is None) else type(recordings).__name__
        raise FitError(
            f"recordings must be a sequence of Recordings (at least two runs with two added "
            f"inertias), got {got}; pass a list, e.g. [rec_a, rec_b] or "
            f"labkit.datasets.load_group('identification')"
        )
    if not isinstance(recordings, Iterable):
        raise FitError(f"recordings must be a sequence of Recordings, got "
                       f"{type(recordings).__name__}")
    recordings = list(recordings)  # a generator is read once
    l1 = _length("l1 (arm length)", l1)
    omegas, sigmas, Kps, Kd1s, m0s, r0s, fits = [], [], [], [], [], [], []
    for i, rec in enumerate(recordings):
        meta = getattr(rec, "meta", None)
        frame = getattr(rec, "frame", None)
        if meta is None or frame is None:
            raise FitError(f"recordings[{i}] is not a Recording (got {type(rec).__name__})")
        label = f"recordings[{i}] (trial {meta.get('trial', '?')}, source {meta.get('source')!r})"
        if meta.get("experiment") != "arm_oscillation":
            raise FitError(
                f"{label} has experiment {meta.get('experiment')!r}; identify_arm needs "
                f"'arm_oscillation' runs (pendulum removed, proportional law on the arm)"
            )
        if meta.get("Kp1") is None:
            raise FitError(f"{label} has no Kp1 in its metadata; the gain is needed (V/rad)")
        if meta.get("pendulum"):
            raise FitError(
                f"{label} was recorded with the pendulum attached (pendulum: true); the arm "
                f"oscillation of handout section 2.1 is recorded with the pendulum removed"
            )
        if meta.get("controller") is False:
            raise FitError(
                f"{label} was recorded with the controller off (controller: off): there is no "
                f"proportional law, so the frequency says nothing about Km"
            )
        pendulum_gains = {k: meta.get(k) for k in ("Kp2", "Kd2") if meta.get(k)}
        if pendulum_gains:
            raise FitError(
                f"{label} has pendulum gains {pendulum_gains} in its law; identify_arm models "
                f"the arm under Kp1 (and Kd1) only: record with Kp2 = Kd2 = 0"
            )
        m0 = _mass(f"{label}: m0", meta.get("m0", 0.0) or 0.0, allow_zero=True)
        r0 = _length(f"{label}: r0", meta["r0"], allow_zero=True) if meta.get(
            "r0") is not None else l1
        _number(f"{label}: Kp1", meta["Kp1"], "a gain in V/rad")
        _number(f"{label}: Kd1", meta.get("Kd1", 0.0) or 0.0, "a gain in V s/rad")
        if "t" not in frame.columns or "theta1" not in frame.columns:
            raise FitError(f"{label} has no t or theta1 column")
        t = frame["t"].to_numpy()
        y = frame["theta1"].to_numpy()
        start = _motion_start(y) if y.size > 10 else 0
        try:
            fit = fit_damped_oscillation(t[start:], y[start:])
        except FitError as exc:
            raise FitError(f"{label}: {exc}") from None
        omegas.append(fit.omega_n)
        sigmas.append(fit.sigma)
        Kps.append(float(meta["Kp1"]))
        Kd1s.append(float(meta.get("Kd1", 0.0) or 0.0))
        m0s.append(m0)
        r0s.append(r0)
        fits.append(fit)
    result = identify_arm_from_values(
        omegas,
        sigmas,
        Kps,
        m0s,
        r0s,
        l1,
        Kd1=Kd1s,
        frequency_rel_error=frequency_rel_error,
        damping_rel_error=damping_rel_error,
    )
    trials = [getattr(r, "meta", {}).get("trial") for r in recordings]
    result.points.insert(0, "trial", trials)
    return dataclasses_replace(result, fits=tuple(fits))


# ================================================================= two-mass closed form


@dataclass(frozen=True)
class TwoMassClosedForm:
    """``m1, Km, b1`` from two runs at one gain, with and without an added mass.

    Attributes
    ----------
    m1 : UFloat
        From the two natural frequencies, kg.
    Km : UFloat
        From ``omega_a`` and that ``m1``, N m/V.
    b1 : UFloat
        From ``sigma_a`` and that ``m1``, N m s/rad.
    m1_from_decay_rates : UFloat
        The same ratio taken from the decay rates instead, kg (the less repeatable way).
    """

    m1: UFloat
    Km: UFloat
    b1: UFloat
    m1_from_decay_rates: UFloat


def two_mass_closed_form(
    *, omega_a: Any, omega_b: Any, sigma_a: Any, sigma_b: Any, Kp: float, m0: float, r0: float,
    l1: float,
) -> TwoMassClosedForm:
    """Solve handout eq. (19) and (22) for ``m1, Km, b1`` from runs "a" (no mass) and "b".

    With ``J_a = m1 l1^2`` and ``J_b = m1 l1^2 + m0 r0^2`` at the same gain ``Kp``:
    ``omega_a^2 / omega_b^2 = J_b / J_a = sigma_a / sigma_b`` fixes ``m1`` (from either ratio),
    ``omega_a^2 = Km Kp / J_a`` then ``Km`` and ``sigma_a = b1 / (2 J_a)`` ``b1`` (prelab
    exercise 2; the expressions are :func:`labkit.derivation.identification_solution`'s).
    Uncertainties propagate (linearly, with correlations) when the inputs are ufloats.

    Parameters
    ----------
    omega_a, omega_b : float or UFloat
        Natural frequencies without / with the added mass, rad/s (not the damped ones).
    sigma_a, sigma_b : float or UFloat
        Their decay rates, 1/s.
    Kp : float
        The gain of both runs, V/rad.
    m0, r0 : float
        Added mass (kg) and its radius (m).
    l1 : float
        Arm length, m.

    Returns
    -------
    TwoMassClosedForm

    Raises
    ------
    FitError
        If run "b" is not the slower one (``omega_b >= omega_a``: the runs are swapped or the
        mass made no difference) or an input is not positive.
    """
    values = {"omega_a": omega_a, "omega_b": omega_b, "sigma_a": sigma_a, "sigma_b": sigma_b,
              "Kp": Kp, "m0": m0, "r0": r0, "l1": l1}
    for name, v in values.items():
        n = _number(f"two_mass_closed_form: {name}", v, "a positive finite number")
        if n > 0 and name == "m0":
            _mass("m0", n)
        elif n > 0 and name in ("r0", "l1"):
            _length(name, n)
        if not np.isfinite(n) or n <= 0:
            raise FitError(f"two_mass_closed_form: {name} must be positive and finite, got {n}")
    if float(getattr(omega_b, "nominal_value", omega_b)) >= float(
            getattr(omega_a, "nominal_value", omega_a)):
        raise FitError("two_mass_closed_form: omega_b must be below omega_a (run b carries the "
                       "added mass); are the runs swapped?")
    order = (omega_a, omega_b, sigma_a, sigma_b, Kp, m0, r0, l1)
    return TwoMassClosedForm(*(f(*order) for f in _closed_form_functions()))


def _closed_form_functions():
    """labkit.derivation's closed-form solution as plain functions (they work on ufloats)."""
    import sympy as sp

    from .. import derivation

    sol = derivation.identification_solution()
    w = sol["symbols"]
    s = derivation.symbols()
    args = (w.omega_a, w.omega_b, w.sigma_a, w.sigma_b, s.Kp, s.m0, s.r0, s.l1)
    # the decay rates obey the same ratio as the squared frequencies: sigma_a/sigma_b = J_b/J_a
    m1_sigma = sol["m1"].subs({w.omega_a: sp.sqrt(w.sigma_a), w.omega_b: sp.sqrt(w.sigma_b)})
    return tuple(sp.lambdify(args, e, modules="math")
                 for e in (sol["m1"], sol["Km"], sol["b1"], m1_sigma))



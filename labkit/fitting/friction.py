"""Friction models of a free decay, compared by AIC and F-tests (handout section 1.2).

One job: say which friction law a linear oscillator's decay supports. Viscous (exponential
envelope), Coulomb (linear envelope) and combined models are fitted to the whole record
(:func:`fit_friction_models`, exact response :func:`coulomb_viscous_response`) and compared.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import optimize, stats
from uncertainties import UFloat

from ._common import FitError, _as_series, _correlated, _covariance, _number, _times
from .oscillation import OscillationFit, fit_damped_oscillation

# ============================================================================ friction models


def coulomb_viscous_response(
    t: Any,
    omega_d: float,
    sigma: float,
    band: float,
    a_ref: float,
    t_ref: float,
    offset: float = 0.0,
) -> np.ndarray:
    """Exact free response of ``x'' + 2 sigma x' + omega_n^2 x + f sign(x') = 0``.

    A linear oscillator with viscous (``sigma``, 1/s) and Coulomb friction (``f``, expressed as
    the dead band ``band = f / omega_n**2`` in units of ``x``), started at rest at ``a_ref``
    (relative to ``offset``) at time ``t_ref``. Between two turning points the velocity keeps
    its sign, so the motion is a damped oscillation about ``+-band``; turning points are
    ``pi / omega_d`` apart and the turning amplitudes obey the exact recursion
    ``a_{k+1} = r a_k - (1 + r) band`` with ``r = exp(-sigma pi / omega_d)``: geometric decay
    (exponential envelope) for pure viscous friction, a fall of ``2 band`` per half cycle
    (linear envelope) for pure Coulomb friction. Motion stops at the first turning point with
    ``|a_k| <= band`` (the spring force cannot overcome the friction; static = kinetic
    friction). Times before ``t_ref`` follow the same recursion backwards.

    Parameters
    ----------
    t : array_like
        Times, s.
    omega_d : float
        Damped angular frequency ``sqrt(omega_n**2 - sigma**2)``, rad/s (> 0).
    sigma : float
        Viscous decay rate, 1/s.
    band : float
        Coulomb dead band ``f / omega_n**2``, units of ``x`` (>= 0).
    a_ref : float
        Signed turning-point displacement from ``offset`` at ``t_ref``, units of ``x``.
    t_ref : float
        Time of that turning point, s.
    offset : float, optional
        Centre of the spring (the controller's zero), units of ``x``.

    Returns
    -------
    ndarray
        ``x(t)``, same shape as ``t``.
    """
    t = _times(t)
    omega_d = _number("omega_d", omega_d, "a damped frequency > 0 rad/s")
    sigma = _number("sigma", sigma, "a finite decay rate in 1/s")
    band = _number("band", band, "a dead band >= 0 in units of x")
    a_ref = _number("a_ref", a_ref, "a finite turning-point displacement")
    t_ref = _number("t_ref", t_ref, "a finite time in s")
    offset = _number("offset", offset, "a finite centre in units of x")
    if omega_d <= 0 or band < 0 or abs(sigma) * math.pi / omega_d > 700:
        raise FitError(f"need omega_d > 0 rad/s, band >= 0 and a decay per half cycle below "
                       f"700, got omega_d={omega_d!r}, band={band!r}, sigma={sigma!r}")
    if t.size and float(np.max(np.abs(t - t_ref))) * omega_d / math.pi > 1e7:
        raise FitError("t spans more than 1e7 half cycles from t_ref: not a lab record")
    return _coulomb_viscous_response(t, omega_d, sigma, band, a_ref, t_ref, offset)


def _coulomb_viscous_response(t, omega_d, sigma, band, a_ref, t_ref, offset=0.0) -> np.ndarray:
    """:func:`coulomb_viscous_response` on checked arguments (the fits' inner loop)."""
    t = np.asarray(t, dtype=float)
    half = math.pi / omega_d
    rel = t - t_ref
    k = np.floor(rel / half).astype(np.int64)
    tau = rel - k * half
    lam = sigma * half
    r = math.exp(-lam)
    s0 = 1.0 if a_ref >= 0 else -1.0
    a0 = abs(a_ref)

    def amp(kk: np.ndarray) -> np.ndarray:
        kk = kk.astype(float)
        if abs(lam) < 1e-12:
            geo = kk
        else:
            geo = np.expm1(-lam * kk) / math.expm1(-lam)  # (1 - r^k) / (1 - r)
        return a0 * np.exp(-lam * kk) - (1.0 + r) * band * geo

    kmax = int(k.max()) if k.size else 0
    ak_all = amp(np.arange(0, max(kmax, 0) + 1))
    stuck = np.flatnonzero(ak_all <= band)
    k_stop = int(stuck[0]) if stuck.size else kmax + 1
    kk = np.minimum(k, k_stop)
    a_k = amp(kk)
    s_k = s0 * np.where(kk % 2 == 0, 1.0, -1.0)
    h = np.exp(-sigma * tau) * (np.cos(omega_d * tau) + sigma / omega_d * np.sin(omega_d * tau))
    x = s_k * (band + (a_k - band) * h)
    if stuck.size:
        x = np.where(k >= k_stop, s_k * a_k, x)
    return offset + x


@dataclass(frozen=True)
class FrictionFit:
    """One friction model fitted to a decay (see :func:`fit_friction_models`).

    Attributes
    ----------
    model : str
        ``"viscous"``, ``"coulomb"`` or ``"combined"``.
    omega : UFloat
        Damped angular frequency, rad/s (for a nonlinear pendulum: the small-amplitude
        natural frequency).
    sigma : UFloat
        Viscous decay rate, 1/s (exactly 0 for ``"coulomb"``); viscous damping is
        ``b = 2 J sigma``.
    coulomb_accel : UFloat
        Coulomb friction torque over the inertia, rad/s^2 (0 for ``"viscous"``); the torque is
        ``J * coulomb_accel``.
    coulomb_band : UFloat
        The same as a dead band ``coulomb_accel / omega_n**2`` in units of the signal: the
        oscillation loses ``2 * coulomb_band`` of amplitude per half cycle and stops within
        ``+- coulomb_band`` of its centre.
    offset : UFloat
        Centre of the oscillation, units of the signal.
    rss : float
        Residual sum of squares.
    n : int
        Number of residuals (samples, or turning points for the pendulum).
    n_params : int
        Number of fitted parameters.
    aic : float
        Akaike information criterion (small-sample corrected) ``n ln(rss/n) + 2k + ...``.
    params : tuple
        Raw fitted parameter vector (model specific), for :meth:`evaluate`.
    """

    model: str
    omega: UFloat
    sigma: UFloat
    coulomb_accel: UFloat
    coulomb_band: UFloat
    offset: UFloat
    rss: float
    n: int
    n_params: int
    aic: float
    params: tuple = field(repr=False, default=())

    @property
    def rms(self) -> float:
        """Root-mean-square residual, units of the signal."""
        return math.sqrt(self.rss / self.n)

    def evaluate(self, t: Any) -> np.ndarray:
        """Fitted time response at ``t`` (s); only for fits of a linear oscillator."""
        if len(self.params) != 6:
            raise FitError(f"the {self.model} fit of turning points has no time response")
        return _coulomb_viscous_response(t, *self.params)


@dataclass(frozen=True)
class FrictionSelection:
    """Viscous, Coulomb and combined friction models compared on one record.

    Attributes
    ----------
    fits : dict of str to FrictionFit
        ``"viscous"``, ``"coulomb"``, ``"combined"``.
    best : str
        The friction type the data supports: of ``viscous`` and ``coulomb`` the one with the
        smaller AIC, unless the ``combined`` model is better by AIC *and* its F-test against
        that one is significant at 1 % (AIC alone accepts a useless extra parameter by
        chance 16 % of the time).
    delta_aic : dict of str to float
        AIC of each model minus the smallest AIC (> 10 means essentially no support for that
        model).
    p_values : dict of str to float
        F-test p-values of the combined model against each single one: ``p_values["viscous"]``
        small means adding Coulomb friction to the viscous model is justified, and so on.
    basis : str
        What was fitted (the whole time record, or the turning points of a nonlinear swing).
    """

    fits: dict
    best: str
    delta_aic: dict
    p_values: dict
    basis: str

    @property
    def best_fit(self) -> FrictionFit:
        """The :class:`FrictionFit` of :attr:`best`."""
        return self.fits[self.best]


def _aicc(rss: float, n: int, k: int) -> float:
    rss = max(rss, 1e-300)
    corr = 2.0 * k * (k + 1) / (n - k - 1) if n - k - 1 > 0 else math.inf
    return n * math.log(rss / n) + 2.0 * k + corr


def _select(fits: dict, basis: str, alpha: float = 0.01) -> FrictionSelection:
    aic = {name: f.aic for name, f in fits.items()}
    comb = fits["combined"]
    dof = comb.n - comb.n_params
    p_values = {}
    for name in ("viscous", "coulomb"):
        simple = fits[name]
        extra = comb.n_params - simple.n_params
        if dof <= 0 or comb.rss <= 0:
            p_values[name] = math.nan
            continue
        F = max(simple.rss - comb.rss, 0.0) / extra / (comb.rss / dof)
        p_values[name] = float(stats.f.sf(F, extra, dof))
    # the better single model (same number of parameters: the smaller rss), unless adding the
    # other friction is significant; AIC alone would take an extra parameter by chance 16 % of
    # the time (chi2_1 > 2)
    single = min(("viscous", "coulomb"), key=lambda k: aic[k])
    best = "combined" if p_values[single] < alpha and aic["combined"] < aic[single] else single
    return FrictionSelection(
        fits=fits,
        best=best,
        delta_aic={k: v - min(aic.values()) for k, v in aic.items()},
        p_values=p_values,
        basis=basis,
    )


def _first_turning_point(fit: OscillationFit, t0: float) -> tuple[float, float]:
    """Time and signed displacement of the viscous model's first turning point at/after t0."""
    w, s, ph = fit.omega_d.n, fit.sigma.n, fit.phase.n
    base = -math.atan2(s, w) - ph  # w t + ph = -atan(s/w) + j pi
    j = math.ceil((w * t0 - base) / math.pi)
    t_ext = (base + j * math.pi) / w
    return t_ext, float(fit.evaluate(t_ext) - fit.offset.n)


def fit_friction_models(
    t: Any, y: Any, *, viscous: OscillationFit | None = None
) -> FrictionSelection:
    """Fit viscous, Coulomb and combined friction to a free decay and say which the data supports.

    The handout assumes viscous damping (eq. (7)) but notes that "the only way to determine
    what type of friction is present is through experimentation" (section 1.2). Three models
    of a linear oscillator are fitted by least squares to the whole record, all with a free
    frequency, turning-point amplitude, timing and offset:

    * ``viscous``: exponential envelope (eq. (21); 5 parameters, the same as
      :func:`fit_damped_oscillation`);
    * ``coulomb``: dry friction only, a linear envelope that loses a fixed amplitude per half
      cycle and stops inside a dead band (5 parameters);
    * ``combined``: both (6 parameters), via :func:`coulomb_viscous_response` (exact).

    The models are compared by the small-sample AIC and by F-tests of the combined model
    against each single one (see :attr:`FrictionSelection.best` for the rule). Both assume
    independent residuals: quantization, loop delay or an unmodelled nonlinearity make them
    overconfident, so read a small ``delta_aic`` (< ~10) as "not distinguishable".

    Parameters
    ----------
    t, y : array_like, shape (n,)
        Times (s, strictly increasing) and the decaying signal (e.g. an angle in rad).
    viscous : OscillationFit, optional
        An existing :func:`fit_damped_oscillation` of the same data (saves one fit).

    Returns
    -------
    FrictionSelection
        The three fits (with ``sigma`` in 1/s and the Coulomb friction as an acceleration in
        rad/s^2 and a dead band in units of ``y``), the best model, AIC differences and
        F-test p-values.

    Raises
    ------
    FitError
        As :func:`fit_damped_oscillation`.
    """
    t, y = _as_series(t, y)
    v = viscous if viscous is not None else fit_damped_oscillation(t, y)
    n = t.size
    w0, s0, c0 = v.omega_d.n, max(v.sigma.n, 0.0), v.offset.n
    t_ref, a_ref = _first_turning_point(v, float(t[0]))
    # Coulomb start: the same total amplitude loss spread linearly over the half cycles
    half = math.pi / w0
    n_half = max((t[-1] - t_ref) / half, 1.0)
    a_end = abs(a_ref) * math.exp(-s0 * (t[-1] - t_ref))
    band0 = max((abs(a_ref) - a_end) / (2.0 * n_half), 1e-6 * abs(a_ref))
    scale = abs(a_ref)

    def run(free: list[int], p_full: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        p_full = p_full.astype(float).copy()
        lo = np.array([0.5 * w0, 0.0, 0.0, -np.inf, -np.inf, -np.inf])[free]
        hi = np.array([2.0 * w0, np.inf, np.inf, np.inf, np.inf, np.inf])[free]

        def resid(q: np.ndarray) -> np.ndarray:
            p = p_full.copy()
            p[free] = q
            return _coulomb_viscous_response(t, *p) - y

        x0 = np.clip(p_full[free], lo, hi)
        nudge = 1e-9 * np.maximum(np.abs(np.where(np.isfinite(lo), lo, 0.0)), scale)
        x0 = np.where(x0 <= lo, lo + nudge, x0)
        typical = np.array([w0, max(s0, 0.01 * w0), scale, scale, half, scale])[free]
        res = optimize.least_squares(
            resid, x0, bounds=(lo, hi), x_scale=typical, jac="2-point", method="trf"
        )
        p_full[free] = res.x
        rss = float(np.sum(res.fun**2))
        var = rss / max(n - len(free), 1)
        cov = np.zeros((6, 6))
        cov[np.ix_(free, free)] = _covariance(res.jac, var)
        return p_full, cov, rss

    def package(name: str, p: np.ndarray, cov: np.ndarray, rss: float, k: int) -> FrictionFit:
        w, s, b, _, _, c = _correlated(p, cov)
        wn2 = w**2 + s**2
        return FrictionFit(
            model=name,
            omega=w,
            sigma=s,
            coulomb_accel=b * wn2,
            coulomb_band=b,
            offset=c,
            rss=rss,
            n=n,
            n_params=k,
            aic=_aicc(rss, n, k),
            params=tuple(float(x) for x in p),
        )

    fits = {}
    pv = np.array([w0, s0, 0.0, a_ref, t_ref, c0])
    p, cov, rss = run([0, 1, 3, 4, 5], pv)
    fits["viscous"] = package("viscous", p, cov, rss, 5)
    pc = np.array([w0, 0.0, band0, a_ref, t_ref, c0])
    p, cov, rss = run([0, 2, 3, 4, 5], pc)
    fits["coulomb"] = package("coulomb", p, cov, rss, 5)
    best = None
    for start in (fits["viscous"].params, fits["coulomb"].params):
        st = np.array(start)
        st[1] = max(st[1], 0.05 * s0 + 1e-9)
        st[2] = max(st[2], 0.05 * band0)
        cand = run([0, 1, 2, 3, 4, 5], st)
        if best is None or cand[2] < best[2]:
            best = cand
    fits["combined"] = package("combined", *best, 6)
    return _select(fits, "whole time record, linear oscillator")


# ================================================== b2 with the friction law's systematic error

#: The laws of a :class:`FrictionSelection` that fit a viscous term (``coulomb`` fixes it at 0
#: and so gives no value of ``b2``): their spread is the systematic error of ``b2``.
VISCOUS_LAWS = ("viscous", "combined")


@dataclass(frozen=True)
class B2Estimate:
    """``b2`` of the best-supported friction law, quoted as value +- stat +- syst.

    Attributes
    ----------
    value, stat : float
        Viscous damping of the best-supported law and its statistical standard error,
        N m s/rad.
    syst : float
        Half the spread of ``b2`` between the laws with a viscous term
        (:data:`VISCOUS_LAWS`), N m s/rad: which law holds moves ``b2`` by this much.
    by_law : dict of str to UFloat
        ``2 J sigma`` of every law compared (``coulomb``: exactly 0, its viscous term fixed).
    best : str
        The best-supported law (:attr:`FrictionSelection.best`).
    """

    value: float
    stat: float
    syst: float
    by_law: dict
    best: str

    @property
    def total(self) -> UFloat:
        """``value`` with ``stat`` and ``syst`` added in quadrature, N m s/rad."""
        from uncertainties import ufloat

        return ufloat(self.value, math.hypot(self.stat, self.syst))

    def __format__(self, spec: str) -> str:
        """``(1.128 +- 0.006 stat +- 0.318 syst)e-05``: a shared power of ten; ``spec`` is
        the number of decimals (default 3)."""
        digits = int(spec) if spec else 3
        exp = math.floor(math.log10(abs(self.value))) if self.value else 0
        k = 10.0**-exp
        return (f"({self.value * k:.{digits}f} +- {self.stat * k:.{digits}f} stat +- "
                f"{self.syst * k:.{digits}f} syst)e{exp:+03d}")


def b2_systematic(selection: FrictionSelection, inertia: float) -> B2Estimate:
    """``b2 = 2 J sigma`` of the best friction law with its statistical and systematic error.

    The handout's model has viscous damping only (eq. (7), (11)); a joint with dry friction
    gives a different viscous ``b2`` under each law (issue 14: the viscous-only fit of the
    simulated rig's swing gives 56 % more than the combined one, far beyond the statistical
    error). The systematic error is half the spread of ``b2`` between the laws that fit a
    viscous term (:data:`VISCOUS_LAWS`), the definition of ``PendulumDamping.b2_systematic``.

    Parameters
    ----------
    selection : FrictionSelection
        The friction laws compared on one record (e.g. ``PendulumDamping.friction``).
    inertia : float
        The pendulum's inertia about its pivot, ``m2 l2^2``, kg m^2 (> 0).

    Returns
    -------
    B2Estimate

    Raises
    ------
    FitError
        ``selection`` is no FrictionSelection with the viscous laws, or ``inertia`` is not a
        number > 0.
    """
    fits = getattr(selection, "fits", None)
    best = getattr(selection, "best", None)
    if not isinstance(fits, dict) or best not in fits or any(k not in fits for k in VISCOUS_LAWS):
        raise FitError(f"selection must be a FrictionSelection with the laws "
                       f"{', '.join(VISCOUS_LAWS)} (fit_friction_models, or the .friction of "
                       f"pendulum_damping), got {type(selection).__name__}")
    inertia = _number("inertia", inertia, "an inertia m2 l2^2 > 0 in kg m^2")
    if inertia <= 0:
        raise FitError(f"inertia must be > 0 kg m^2 (m2 l2^2), got {inertia!r}")
    by_law = {k: 2.0 * inertia * f.sigma for k, f in fits.items()}
    spread = [by_law[k].n for k in VISCOUS_LAWS]
    b = by_law[best]
    return B2Estimate(value=float(b.n), stat=float(b.s),
                      syst=0.5 * (max(spread) - min(spread)), by_law=by_law, best=best)

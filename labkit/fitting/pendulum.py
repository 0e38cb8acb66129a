"""Pendulum damping ``b2`` and its friction law from free swings (handout eq. (7)-(11)).

One job: from a swing of the pendulum with the arm held still, the joint's friction. The
nonlinear pendulum is handled by its turning points (:func:`pendulum_damping`, one public
dispatch over the private solvers ``_nonlinear`` and ``_small_amplitude``;
:func:`identify_pendulum_damping` on a recording).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from dataclasses import replace as dataclasses_replace
from typing import Any

import numba
import numpy as np
import pandas as pd
from scipy import optimize, special, stats
from uncertainties import UFloat, ufloat, umath

from ._common import (
    G_STANDARD,
    FitError,
    _as_series,
    _check_clipping,
    _correlated,
    _covariance,
    _hysteresis_band,
    _length,
    _mass,
    _noise_scale,
    _number,
    _quantum,
    _show,
)
from .friction import (
    FrictionFit,
    FrictionSelection,
    _aicc,
    _select,
    b2_systematic,
    fit_friction_models,
)
from .oscillation import _extrema, _fft_peak, _uniform, fit_damped_oscillation

# ======================================================================= pendulum free swing


@numba.njit(cache=True)
def _ellip_agm(m: float) -> tuple[float, float]:
    """``K(m)`` and ``E(m) - (1 - m) K(m)`` (complete elliptic integrals, ``m = k^2`` in [0, 1]).

    The arithmetic-geometric mean (Abramowitz & Stegun 17.6.1-17.6.4; DLMF 19.8.1, 19.8.6):
    ``K = pi / (2 AGM(1, sqrt(1 - m)))`` and ``E = K (1 - sum_n 2^(n-1) c_n^2)`` with
    ``c_0^2 = m``, so ``E - (1 - m) K = K (m / 2 - sum_(n>=1) 2^(n-1) c_n^2)``: no cancellation
    at small ``m`` (where ``E`` and ``(1 - m) K`` agree to ``m``), unlike the difference of
    ``scipy.special.ellipe`` and ``ellipk``. ``c_(n+1) = c_n^2 / (4 a_(n+1))`` avoids the
    cancellation in ``a_n - b_n``. Converges quadratically. ``m >= 1`` gives ``(inf, 1)``
    and a NaN gives NaNs, as SciPy does.
    """
    if m != m:
        return math.nan, math.nan
    if m >= 1.0:
        return math.inf, 1.0
    b = math.sqrt(1.0 - m)
    c = 0.5 * m / (1.0 + b)  # c_1 = (a_0 - b_0) / 2 without the cancellation
    a = 0.5 * (1.0 + b)  # a_1
    b = math.sqrt(b)  # b_1 = sqrt(a_0 b_0)
    power = 1.0  # 2^(n-1) at n = 1
    tail = c * c
    for _ in range(60):
        if c <= 1e-17 * a:
            break
        c = c * c / (4.0 * (0.5 * (a + b)))  # c_(n+1) = c_n^2 / (4 a_(n+1))
        a, b = 0.5 * (a + b), math.sqrt(a * b)
        power *= 2.0
        tail += power * c * c
    K = math.pi / (a + b)
    return K, K * (0.5 * m - tail)


@numba.njit(cache=True)
def _swing_integral(a: float) -> tuple[float, float]:
    """``I(a) = int |phi'| dphi / omega0`` over a half swing of amplitude ``a``, and ``I'(a)``.

    For the undamped pendulum ``phi'' + omega0^2 sin(phi) = 0`` swinging between ``-a`` and
    ``a``: ``I(a) = 8 [E(m) - (1 - m) K(m)]`` with ``m = sin^2(a/2)`` (complete elliptic
    integrals), ``I'(a) = 2 sin(a) K(m)``; for small ``a``, ``I = pi a^2 / 2``. Computed by
    the AGM (:func:`_ellip_agm`), accurate to a few units in the last place at every
    amplitude, small ones included. Compiled, one amplitude a call (the iteration of
    :func:`_sequence_kernel` is its one user).
    """
    a = abs(a)
    m = math.sin(0.5 * a) ** 2
    K, excess = _ellip_agm(m)
    return 8.0 * excess, 2.0 * math.sin(a) * K


@numba.njit(cache=True)
def _sequence_kernel(a0, w0, sigma, f, drag, count, with_drag):
    """The Newton iteration of :func:`_swing_sequence`, compiled, one parameter set a row."""
    n = a0.size
    out = np.empty((n, count))
    w2 = w0 * w0
    iterations = 3 if with_drag else 2
    for i in range(n):
        a = a0[i]
        s = sigma[i]
        fi = f[i]
        d = drag[i]
        out[i, 0] = a
        for k in range(1, count):
            Ia, dIa = _swing_integral(a)
            g_a = -2.0 * s * w0 * Ia - 2.0 * fi * a
            dg_a = -w2 * math.sin(a) - s * w0 * dIa - fi
            Wa = 0.0
            if with_drag:
                Wa = math.sin(a) - a * math.cos(a)
                g_a -= 4.0 * d * w2 * Wa
                dg_a -= 2.0 * d * w2 * a * math.sin(a)
            x = a - g_a / (dg_a if dg_a < 0 else -1e-300)
            low = 0.0 if with_drag else -a
            for _ in range(iterations):  # quadratic convergence from a first-order start
                Ix, dIx = _swing_integral(x)
                g = w2 * (math.cos(x) - math.cos(a)) - s * w0 * (Ia + Ix) - fi * (a + x)
                dg = -w2 * math.sin(x) - s * w0 * dIx - fi
                if with_drag:
                    g -= 2.0 * d * w2 * (Wa + math.sin(x) - x * math.cos(x))
                    dg -= 2.0 * d * w2 * x * math.sin(x)
                if not abs(dg) > 1e-300:
                    dg = -1e-300
                x = x - g / dg
                if x < low:  # np.clip(x, low, a); a NaN stays NaN
                    x = low
                if x > a:
                    x = a
            if w2 * math.sin(a) > fi:  # stuck once gravity cannot beat the friction
                a = x
            out[i, k] = a
    return out


def _swing_sequence(a0, w0: float, sigma, f, count: int, drag=None) -> np.ndarray:
    """Turning-point amplitudes of ``phi'' + 2 sigma phi' + w0^2 sin(phi) + f sign(phi') = 0``.

    Energy balance over each half swing from amplitude ``a_k`` to ``a_{k+1}`` (per unit
    inertia): ``w0^2 (cos a_{k+1} - cos a_k) = 2 sigma int phi'^2 dt + f (a_k + a_{k+1})``. The
    Coulomb work and the potential energy are exact; the viscous work uses the undamped
    velocity profile, averaged over the two amplitudes, ``w0 (I(a_k) + I(a_{k+1})) / 2``
    (relative error in sigma about ``(sigma pi / w0)^2 / 3``, 0.3 % at a decrement of 0.1 per
    half swing). Solved for ``a_{k+1}`` by Newton's method (two steps; three with drag, whose
    iterate is kept in ``[0, a_k]``), vectorized over a batch of parameter sets (shape
    ``(b,)``; scalars broadcast); returns shape ``(b, count)``. The iteration runs compiled
    (:func:`_sequence_kernel`): the fits call it hundreds of times.

    ``drag`` (1/rad, optional) adds aerodynamic (quadratic) drag ``drag phi' |phi'|`` to the
    left-hand side; its work over a half swing, from the same undamped profile
    ``phi'^2 = 2 w0^2 (cos phi - cos a)`` averaged over the two amplitudes, is
    ``2 drag w0^2 (W(a_k) + W(a_{k+1}))`` with ``W(a) = sin a - a cos a``.
    """
    with_drag = drag is not None
    a0, sigma, f, d = np.broadcast_arrays(
        *(np.atleast_1d(np.asarray(v, dtype=float)) for v in (a0, sigma, f,
                                                              drag if with_drag else 0.0)))
    return _sequence_kernel(np.ascontiguousarray(a0), float(w0), np.ascontiguousarray(sigma),
                            np.ascontiguousarray(f), np.ascontiguousarray(d), int(count),
                            with_drag)


def _turning_points(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Times and values of the turning points, each refined by a local quadratic fit.

    Half swings are separated by hysteresis crossings of the median; in each, the sample
    extreme is refined by a least-squares parabola through the samples within 12 % of a half
    period of it (quantized plateaus at the peaks are handled this way).
    """
    level = float(np.median(y))
    idx, sgn = _extrema(t, y, level, _hysteresis_band(y))
    if idx.size < 2:
        return t[idx], y[idx]
    half = float(np.median(np.diff(t[idx])))
    tk, pk = [], []
    for j, s in zip(idx, sgn, strict=True):
        win = np.abs(t - t[j]) <= 0.12 * half
        tt, yy = t[win] - t[j], y[win]
        if tt.size >= 5:
            c2, c1, c0 = np.polyfit(tt, yy, 2)
            if s * c2 < 0 and abs(c1 / (2 * c2)) <= 0.12 * half:
                tk.append(t[j] - c1 / (2 * c2))
                pk.append(c0 - c1 * c1 / (4 * c2))
                continue
        tk.append(t[j])
        pk.append(y[j])
    return np.array(tk), np.array(pk)


@dataclass(frozen=True)
class PendulumDamping:
    """Result of :func:`pendulum_damping` / :func:`identify_pendulum_damping`.

    Model (arm held still): ``m2 l2^2 th'' + b2 th' + Tc sign(th') + m2 g l2 sin th = 0``, so
    ``sigma = b2 / (2 m2 l2^2)`` and ``omega0^2 = g / l2`` for the point-mass pendulum.

    Attributes
    ----------
    b2 : UFloat
        Viscous damping of the pendulum joint from the viscous-only model (handout eq. (7)),
        N m s/rad: the value for ``PendulumParams.b2``. If Coulomb friction is present it is
        the equivalent viscous damping over the amplitudes fitted.
    sigma : UFloat
        Viscous decay rate of that model, 1/s.
    omega0 : UFloat
        Small-amplitude natural frequency, rad/s (the period grows with amplitude; this is
        its limit for small swings).
    l2_from_frequency : UFloat
        ``g / omega0**2``, m: the point-mass length the swing frequency implies (compare with
        ``l2``; for a real rod it is the equivalent length ``J_pivot / (m l_cm)``).
    offset : UFloat
        Hanging angle in the recording's own zero (rad): an encoder's zero is arbitrary.
    friction : FrictionSelection
        Viscous, Coulomb and combined models and the one the data supports.
    inertia : float
        ``m2 l2^2``, kg m^2, used to turn rates into torques.
    method : str
        ``"nonlinear"`` (turning points of the whole swing, nonlinear pendulum) or
        ``"small_amplitude"`` (linear fit of the small-amplitude tail only).
    amplitude_range : tuple of float
        Largest and smallest turning-point amplitude used, rad.
    turning_points : pandas.DataFrame
        ``t`` (s), ``angle`` (rad, raw), ``amplitude`` (rad, about ``offset``) of the turning
        points used by the nonlinear method (all found, for the small-amplitude method, which
        fits only the tail below its threshold).
    dropped : int
        Leading turning points dropped as a release transient (see ``drop_release``).
    b2_systematic : float
        Systematic part of ``b2``, N m s/rad: half the spread of the viscous damping between
        the friction laws with a viscous term (viscous alone and combined): which law holds
        moves ``b2`` by this much, far more than its statistical error when the joint has dry
        friction (issue 14). :attr:`b2_with_systematic` adds it to the best law's error.
    """

    b2: UFloat
    sigma: UFloat
    omega0: UFloat
    l2_from_frequency: UFloat
    offset: UFloat
    friction: FrictionSelection
    inertia: float
    method: str
    amplitude_range: tuple
    turning_points: pd.DataFrame = field(repr=False)
    dropped: int = 0
    b2_systematic: float = math.nan

    @property
    def b2_with_systematic(self) -> UFloat:
        """:attr:`best_b2` with :attr:`b2_systematic` added in quadrature, N m s/rad."""
        b = self.best_b2
        return ufloat(b.n, math.hypot(b.s, self.b2_systematic))

    @property
    def best_b2(self) -> UFloat:
        """Viscous damping of the best-supported friction model, N m s/rad."""
        return 2.0 * self.inertia * self.friction.best_fit.sigma

    @property
    def best_coulomb_torque(self) -> UFloat:
        """Coulomb (dry) friction torque of the best-supported model, N m."""
        return self.inertia * self.friction.best_fit.coulomb_accel


def _fit_turning_points(tk: np.ndarray, pk: np.ndarray) -> tuple[dict, UFloat, float]:
    """Friction fits of the turning points of a nonlinear swing (see :func:`pendulum_damping`)."""
    count = pk.size
    alt = np.where(np.arange(count) % 2 == 0, 1.0, -1.0)
    s0 = 1.0 if pk[0] > np.median(pk) else -1.0
    mids = 0.5 * (pk[1:] + pk[:-1])
    c0 = float(np.mean(mids))

    def timing(amp: np.ndarray, sigma: float) -> tuple[UFloat, float]:
        m = np.sin(0.5 * np.abs(amp)) ** 2
        Kq = special.ellipk(m)
        g = Kq[:-1] + Kq[1:]  # quarter swing out + quarter swing back, times omega
        T = np.diff(tk)
        inv_w = float(g @ T / (g @ g))
        res = T - g * inv_w
        dof = max(T.size - 1, 1)
        se = math.sqrt(float(res @ res) / dof / float(g @ g)) if T.size > 1 else 0.0
        wd = ufloat(1.0 / inv_w, se / inv_w**2)
        return umath.sqrt(wd**2 + sigma**2), float(res @ res)

    amp0 = np.abs(pk - c0)
    omega0, _ = timing(amp0, 0.0)
    w0 = omega0.n
    # starting values: log-linear decay (viscous) and linear decay (Coulomb) of the amplitudes
    slope_log = np.polyfit(tk - tk[0], np.log(np.maximum(amp0, 1e-9)), 1)[0]
    sig0 = max(-slope_log, 1e-6)
    da = -np.polyfit(np.arange(count), amp0, 1)[0]  # amplitude lost per half swing
    abar = float(np.mean(amp0))
    f0 = max(da * w0**2 * math.sin(abar) / (2.0 * abar), 1e-9)
    scale = float(amp0.max())

    fits: dict = {}
    models = (("viscous", [0, 1, 2]), ("coulomb", [0, 1, 3]), ("combined", [0, 1, 2, 3]))
    for round_ in range(2):  # refine omega0 with the fitted amplitudes, then refit
        previous, fits = fits, {}
        w0 = omega0.n
        for name, free in models:
            if round_ == 1:
                starts = [previous[name][0]]
            elif name == "combined":
                starts = [
                    np.array([*fits["viscous"][0][:3], 0.05 * f0]),
                    np.array([*fits["coulomb"][0][:2], 0.05 * sig0, fits["coulomb"][0][3]]),
                ]
            else:
                starts = [np.array([amp0[0], c0, sig0 * (2 in free), f0 * (3 in free)])]
            best = None
            for start in starts:
                full = start.copy()
                lo = np.array([0.0, -np.inf, 0.0, 0.0])[free]
                x0 = np.maximum(full[free], lo + 1e-12)
                typical = np.array([scale, scale, sig0, f0])[free]

                def predict(q: np.ndarray, free=free, full=full, w0=w0) -> np.ndarray:
                    q = np.atleast_2d(q)
                    P = np.tile(full, (q.shape[0], 1))
                    P[:, free] = q
                    seq = _swing_sequence(P[:, 0], w0, P[:, 2], P[:, 3], count)
                    return P[:, 1:2] + s0 * alt * seq

                def resid(q, predict=predict):
                    return predict(q)[0] - pk

                def jac(q, predict=predict, typical=typical):
                    h = 1e-7 * np.maximum(np.abs(q), typical)
                    Q = np.vstack([q, q + np.diag(h)])
                    pred = predict(Q)
                    return ((pred[1:] - pred[0]) / h[:, None]).T

                res = optimize.least_squares(
                    resid,
                    x0,
                    jac=jac,
                    bounds=(lo, np.full(len(free), np.inf)),
                    x_scale=typical,
                    method="trf",
                )
                if best is None or res.cost < best[1].cost:
                    best = (full, res)
            full, res = best
            full[free] = res.x
            rss = float(np.sum(res.fun**2))
            var = rss / max(count - len(free), 1)
            cov = np.zeros((4, 4))
            cov[np.ix_(free, free)] = _covariance(res.jac, max(var, 1e-300))
            fits[name] = (full, cov, rss, len(free))
        comb = fits["combined"][0]
        amp_fit = _swing_sequence(comb[0], w0, comb[2], comb[3], count)[0]
        omega0, _ = timing(amp_fit, float(comb[2]))
    return fits, omega0, w0


#: largest relative rms scatter of the half-swing durations about the nonlinear pendulum's
SWING_TIMING_MAX = 0.1


def _check_swing_timing(tk: np.ndarray, pk: np.ndarray) -> None:
    """Refuse turning points whose half swings do not keep the pendulum's time.

    A pendulum's half swings last ``(K(m_k) + K(m_{k+1})) / omega0`` (nonlinear period, see
    :func:`pendulum_damping`); on a real swing they follow it to about 1 %. Turning points of
    noise or of a drift scatter by tens of percent.
    """
    c = float(np.mean(0.5 * (pk[1:] + pk[:-1])))
    Kq = special.ellipk(np.minimum(np.sin(0.5 * np.abs(pk - c)) ** 2, 1.0 - 1e-12))
    g = Kq[:-1] + Kq[1:]
    T = np.diff(tk)
    inv_w = float(g @ T / (g @ g))
    scatter = float(np.sqrt(np.mean((T - g * inv_w) ** 2)) / np.mean(T))
    if not scatter <= SWING_TIMING_MAX:
        raise FitError(
            f"not a pendulum swing: its {T.size} half swings scatter by {100 * scatter:.0f} % "
            f"rms about the pendulum's period (a real swing keeps it to about 1 %, at most "
            f"{100 * SWING_TIMING_MAX:.0f} % accepted); noise or a moving arm looks like this"
        )


def _release_transient(tk: np.ndarray, pk: np.ndarray) -> int:
    """Number of leading turning points to drop because their half swing was disturbed.

    A swing released by hand is often still pushed during its first half swing, which then
    lasts far longer or shorter than the nonlinear pendulum allows. Each half swing's duration
    is compared with ``(K(m_k) + K(m_{k+1})) / omega`` for the median ``omega``; leading half
    swings off by more than 5 robust standard deviations and more than 2 % are dropped (at
    most a quarter of them), never later ones.
    """
    if tk.size < 6:
        return 0
    c = float(np.mean(0.5 * (pk[1:] + pk[:-1])))
    Kq = special.ellipk(np.sin(0.5 * np.abs(pk - c)) ** 2)
    g = Kq[:-1] + Kq[1:]
    T = np.diff(tk)
    w = g / T
    rel = w / np.median(w) - 1.0
    spread = 1.4826 * float(np.median(np.abs(rel - np.median(rel))))
    limit = max(5.0 * spread, 0.02)
    drop = 0
    while drop < T.size // 4 and abs(rel[drop]) > limit:
        drop += 1
    return drop


def pendulum_damping(
    t: Any,
    theta: Any,
    m2: float,
    l2: float | None,
    *,
    method: str = "nonlinear",
    max_amplitude: float = 0.2,
    g: float = G_STANDARD,
    drop_release: bool = True,
) -> PendulumDamping:
    """Pendulum damping ``b2`` and friction model from a free swing with the arm held still.

    Model: ``m2 l2^2 th'' + b2 th' + Tc sign(th') + m2 g l2 sin(th) = 0`` (handout eq. (8)-(11)
    with ``theta1`` fixed, plus optional Coulomb friction ``Tc``), so ``sigma = b2 / (2 m2
    l2^2)``. The angle may be about any zero and in either sense (a real encoder): the hanging
    angle is fitted and amplitudes are taken about it.

    Large amplitudes are handled (``method="nonlinear"``, the default): the period of a
    pendulum grows with amplitude (by 2 % at 30 deg, 18 % at 90 deg), so a fixed-frequency
    damped cosine does not fit a large swing. Instead the turning points (time and angle,
    refined by local parabolas) are extracted and

    * ``omega0`` (small-amplitude frequency) is fitted to the half-swing durations with the
      exact nonlinear period ``T_half = (K(m_k) + K(m_{k+1})) / omega_d``, ``m = sin^2(a/2)``;
    * the turning-point angles are fitted by the energy balance of each half swing (exact
      potential energy and Coulomb work, viscous work from the undamped velocity profile;
      see ``_swing_sequence``) for viscous, Coulomb and combined friction, with the hanging
      angle and first amplitude free, and compared by AIC and F-tests on these residuals.

    ``method="small_amplitude"`` instead fits only the tail whose turning-point amplitudes are
    below ``max_amplitude`` (rad) with :func:`fit_damped_oscillation` and
    :func:`fit_friction_models`, where the linear model holds (period error below
    ``max_amplitude**2 / 16``).

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, s, strictly increasing.
    theta : array_like, shape (n,)
        Pendulum angle, rad, any zero and sense.
    m2 : float
        Pendulum point mass, kg (> 0).
    l2 : float or None
        Pendulum length to the point mass, m (> 0). It is checked against the equivalent
        length ``g / omega0**2`` the swing's frequency gives (they must agree within a factor
        2, or the record is not a swing of this pendulum). None when it is not known: the
        frequency's equivalent length is used for the inertia ``m2 l2^2``.
    method : {"nonlinear", "small_amplitude"}, optional
        See above.
    max_amplitude : float, optional
        Threshold of the small-amplitude method, rad (default 0.2 rad, about 11 deg).
    g : float, optional
        Gravitational acceleration, m/s^2, for ``l2_from_frequency``.
    drop_release : bool, optional
        Drop leading turning points whose half swing lasts far longer or shorter than the
        nonlinear period allows (a hand still touching the pendulum at release); the number
        dropped is reported in ``PendulumDamping.dropped``. Default True (nonlinear method).

    Returns
    -------
    PendulumDamping

    Raises
    ------
    FitError
        Invalid input (as :func:`fit_damped_oscillation`), fewer than 4 turning points ("too
        few cycles"), a swing over the top (amplitude > 170 deg), a growing swing, half swings
        that do not keep the pendulum's time (noise), an ``l2`` that the frequency contradicts,
        a length or mass not in m or kg (the message names the likely unit), or (small
        amplitude method) too little of the record below ``max_amplitude``.
    """
    t, y = _as_series(t, theta, "theta")
    m2 = _mass("m2", m2)
    l2_given = None if l2 is None else _length("l2", l2)
    g = _number("g", g, "a gravitational acceleration in m/s^2 (9.81)")
    if not 1.0 <= g <= 30.0:
        raise FitError(f"g = {g!r} m/s^2 is no gravitational acceleration (9.81 on Earth)")
    solver = _METHODS.get(method) if isinstance(method, str) else None
    if solver is None:
        raise FitError(
            f"method must be one of {', '.join(repr(k) for k in _METHODS)}, got {_show(method)}"
        )
    if isinstance(max_amplitude, bool) or _number(
            "max_amplitude", max_amplitude, "an angle in rad") <= 0:
        raise FitError(f"max_amplitude must be an angle > 0 rad, got {_show(max_amplitude)}")
    if not isinstance(drop_release, bool | np.bool_):
        raise FitError(f"drop_release must be True or False, got {_show(drop_release)}")
    inertia = m2 * (1.0 if l2_given is None else l2_given) ** 2
    x, dt = _uniform(t, y)
    _check_clipping(t, y, _fft_peak(x, dt), "theta")
    tk, pk = _turning_points(t, y)
    if tk.size < 4:
        raise FitError(
            f"too few cycles: found {tk.size} turning point(s) of the swing above the noise; "
            f"need at least 4 (two full swings)"
        )
    result = solver(t, y, tk, pk, inertia=inertia, max_amplitude=float(max_amplitude), g=g,
                    drop_release=bool(drop_release))
    l2_eq = float(result.l2_from_frequency.n)
    if l2_given is None:  # the length the frequency implies stands in for the unknown one
        scale = l2_eq**2
        result = dataclasses_replace(result, inertia=inertia * scale, b2=result.b2 * scale)
    elif not 1.0 / L2_RATIO_MAX <= l2_eq / l2_given <= L2_RATIO_MAX:
        raise FitError(
            f"the swing's frequency omega0 = {result.omega0.n:.4g} rad/s gives an equivalent "
            f"length g / omega0^2 = {l2_eq:.4g} m, but l2 = {l2_given:g} m was given (a factor "
            f"{max(l2_eq / l2_given, l2_given / l2_eq):.3g}; a real pendulum's equivalent length "
            f"lies within a factor {L2_RATIO_MAX:g} of its point-mass length): the record is "
            f"not a swing of this pendulum, or l2 is wrong (in m?); pass l2=None when it is "
            f"unknown (b2 then uses g / omega0^2)"
        )
    return dataclasses_replace(
        result, b2_systematic=b2_systematic(result.friction, result.inertia).syst)


#: largest factor between the frequency's equivalent length and the given point-mass length
L2_RATIO_MAX = 2.0


def _small_amplitude(
    t: np.ndarray, y: np.ndarray, tk: np.ndarray, pk: np.ndarray, *, inertia: float,
    max_amplitude: float, g: float, drop_release: bool,
) -> PendulumDamping:
    """``method="small_amplitude"`` of :func:`pendulum_damping`: the linear tail only."""
    c = float(np.mean(0.5 * (pk[1:] + pk[:-1])))
    small = np.flatnonzero(np.abs(pk - c) <= max_amplitude)
    if small.size == 0:
        raise FitError(
            f"too few cycles below max_amplitude = {max_amplitude:g} rad: the smallest "
            f"turning point is {np.abs(pk - c).min():.3g} rad; use method='nonlinear'"
        )
    t_start = tk[small[0]]
    keep = t >= t_start
    try:
        v = fit_damped_oscillation(t[keep], y[keep])
    except FitError as exc:
        raise FitError(
            f"small-amplitude tail (amplitude <= {max_amplitude:g} rad from t = "
            f"{t_start:.3g} s): {exc}; use method='nonlinear'"
        ) from None
    sel = fit_friction_models(t[keep], y[keep], viscous=v)
    sel = dataclasses_replace(sel, basis=f"small-amplitude tail t >= {t_start:.4g} s (linear)")
    amps = np.abs(pk - v.offset.n)
    used = amps[tk >= t_start]
    return PendulumDamping(
        b2=2.0 * inertia * v.sigma,
        sigma=v.sigma,
        omega0=v.omega_n,
        l2_from_frequency=g / v.omega_n**2,
        offset=v.offset,
        friction=sel,
        inertia=inertia,
        method="small_amplitude",
        amplitude_range=(float(used.max()), float(used.min())),
        turning_points=pd.DataFrame({"t": tk, "angle": pk, "amplitude": amps}),
    )


def _nonlinear(
    t: np.ndarray, y: np.ndarray, tk: np.ndarray, pk: np.ndarray, *, inertia: float,
    max_amplitude: float, g: float, drop_release: bool,
) -> PendulumDamping:
    """``method="nonlinear"`` of :func:`pendulum_damping`: turning points of the whole swing."""
    raw_amp = np.abs(pk - np.mean(0.5 * (pk[1:] + pk[:-1])))
    if raw_amp.max() > math.radians(170.0):
        raise FitError(
            f"the swing reaches {math.degrees(raw_amp.max()):.0f} deg from hanging: over or "
            f"near the top the free-swing model does not apply; start below about 150 deg"
        )
    dropped = 0
    if drop_release:
        dropped = _release_transient(tk, pk)
        tk, pk = tk[dropped:], pk[dropped:]
    _check_swing_timing(tk, pk)
    fits_raw, omega0, w0 = _fit_turning_points(tk, pk)
    fits = {}
    for name, (p, cov, rss, k) in fits_raw.items():
        a0u, cu, su, fu = _correlated(p, cov)
        fits[name] = FrictionFit(
            model=name,
            omega=omega0,
            sigma=su,
            coulomb_accel=fu,
            coulomb_band=fu / w0**2,
            offset=cu,
            rss=rss,
            n=pk.size,
            n_params=k,
            aic=_aicc(rss, pk.size, k),
            params=tuple(float(x) for x in p),
        )
    sel = _select(fits, "turning points of the whole swing, nonlinear pendulum")
    visc = fits["viscous"]
    if visc.sigma.n <= 0 and fits["coulomb"].coulomb_accel.n <= 0:
        amps = np.abs(pk - visc.offset.n)
        if amps[-1] > amps[0]:
            raise FitError(
                f"not oscillating stably: the swing grows from {amps[0]:.3g} to {amps[-1]:.3g} "
                f"rad; a free pendulum cannot gain energy (is the arm moving?)"
            )
    amps = np.abs(pk - visc.offset.n)
    return PendulumDamping(
        b2=2.0 * inertia * visc.sigma,
        sigma=visc.sigma,
        omega0=omega0,
        l2_from_frequency=g / omega0**2,
        offset=visc.offset,
        friction=sel,
        inertia=inertia,
        method="nonlinear",
        amplitude_range=(float(amps.max()), float(amps.min())),
        turning_points=pd.DataFrame({"t": tk, "angle": pk, "amplitude": amps}),
        dropped=dropped,
    )


#: the algorithms behind ``pendulum_damping(method=...)``, as ``scipy.optimize.minimize``'s
_METHODS = {"nonlinear": _nonlinear, "small_amplitude": _small_amplitude}


def identify_pendulum_damping(
    recording: Any,
    m2: float,
    l2: float | None,
    *,
    method: str = "nonlinear",
    max_amplitude: float = 0.2,
    g: float = G_STANDARD,
    drop_release: bool = True,
) -> PendulumDamping:
    """``b2`` and the friction model from a free-swing recording (arm held still).

    Uses ``theta2`` of a ``labkit.data.Recording`` with ``meta["pendulum"]`` true and
    ``meta["experiment"]`` ``"free_swing"`` (or ``"free_response"``); see
    :func:`pendulum_damping` for the model (``sigma = b2 / (2 m2 l2^2)``), the handling of
    large amplitudes and the parameters.

    Raises
    ------
    FitError
        A recording of the wrong kind or without a pendulum angle, or any failure of
        :func:`pendulum_damping` (the message names the recording).
    """
    meta = getattr(recording, "meta", None)
    frame = getattr(recording, "frame", None)
    if meta is None or frame is None:
        raise FitError(f"recording must be a Recording, got {type(recording).__name__}")
    label = f"recording (trial {meta.get('trial', '?')}, source {meta.get('source')!r})"
    if meta.get("experiment") not in ("free_swing", "free_response"):
        raise FitError(
            f"{label} has experiment {meta.get('experiment')!r}; identify_pendulum_damping "
            f"needs a 'free_swing' run (arm held still, pendulum released)"
        )
    if not meta.get("pendulum") or "theta2" not in frame.columns:
        raise FitError(f"{label} has no pendulum angle theta2 (pendulum: false)")
    try:
        return pendulum_damping(
            frame["t"].to_numpy(),
            frame["theta2"].to_numpy(),
            m2,
            l2,
            method=method,
            max_amplitude=max_amplitude,
            g=g,
            drop_release=drop_release,
        )
    except FitError as exc:
        raise FitError(f"{label}: {exc}") from None


# ============================================================ several swings of one pendulum

#: friction laws compared by :func:`pendulum_damping_runs`: name -> which of (viscous sigma,
#: Coulomb f, quadratic drag d) are free
FRICTION_LAWS = {
    "viscous": (True, False, False),
    "coulomb": (False, True, False),
    "quadratic": (False, False, True),
    "combined": (True, True, False),
    "viscous+quadratic": (True, False, True),
    "coulomb+quadratic": (False, True, True),
}
#: a record is explained when the best law's rms turning-point residual is within this factor
#: of the record's noise floor
FLOOR_FACTOR = 3.0


@dataclass(frozen=True)
class SwingLaw:
    """One friction law fitted to several swings at once (see :func:`pendulum_damping_runs`).

    Attributes
    ----------
    law : str
        A key of :data:`FRICTION_LAWS`.
    sigma : UFloat
        Viscous decay rate, 1/s (``b2 = 2 J sigma``); 0 if the law has no viscous term.
    coulomb_accel : UFloat
        Coulomb friction torque over the inertia, rad/s^2 (``Tc = J coulomb_accel``).
    drag : UFloat
        Quadratic (aerodynamic) drag coefficient, 1/rad: the torque is
        ``J drag theta' |theta'|`` (N m with ``J`` in kg m^2 and rates in rad/s).
    rss : float
        Residual sum of squares of all turning points, rad^2.
    rms : dict of int to float
        Root-mean-square turning-point residual of each run, rad.
    n : int
        Number of turning points fitted.
    n_params : int
        Free parameters (two per run: first amplitude and hanging angle, plus the law's).
    aic : float
        Small-sample AIC.
    """

    law: str
    sigma: UFloat
    coulomb_accel: UFloat
    drag: UFloat
    rss: float
    rms: dict
    n: int
    n_params: int
    aic: float


@dataclass(frozen=True)
class SwingRunsDamping:
    """Result of :func:`pendulum_damping_runs`: shared friction of several swings.

    Attributes
    ----------
    laws : dict of str to SwingLaw
        Every law of :data:`FRICTION_LAWS`, fitted to all runs at once.
    best : str
        The law the data support: the smallest AIC among the laws that every simpler law it
        contains cannot match (F-test at 1 %).
    delta_aic : dict of str to float
        AIC of each law minus the smallest.
    omega0 : UFloat
        Small-amplitude natural frequency, shared, rad/s.
    l2_from_frequency : UFloat
        ``g / omega0**2``, m.
    inertia : float
        ``m2 l2^2``, kg m^2 (``l2 = l2_from_frequency`` when ``l2`` was not given).
    b2 : UFloat
        Viscous damping of the best law, N m s/rad (0 if it has none).
    b2_systematic : float
        Half the spread of ``b2`` between the laws with a viscous term, N m s/rad.
    coulomb_torque : UFloat
        Coulomb torque of the best law, N m.
    drag_coefficient : UFloat
        Quadratic drag of the best law, ``J drag`` in N m s^2/rad^2.
    runs : pandas.DataFrame
        One row per run: ``amplitude_max`` and ``amplitude_min`` (rad), ``turning_points``,
        ``dropped`` (release transient), ``offset`` (hanging angle, rad), ``noise_floor`` (rad,
        see :func:`pendulum_damping_runs`), ``rms_best`` (rad), ``explained`` (bool: the best
        law's rms is within :data:`FLOOR_FACTOR` of the floor) and ``best_for_run`` (the law
        with the smallest rms on that run alone).
    verdict : str
        In words: which law, and for each run whether it explains it within its noise floor;
        "no friction law explains ..." when one does not.
    """

    laws: dict
    best: str
    delta_aic: dict
    omega0: UFloat
    l2_from_frequency: UFloat
    inertia: float
    b2: UFloat
    b2_systematic: float
    coulomb_torque: UFloat
    drag_coefficient: UFloat
    runs: pd.DataFrame = field(repr=False)
    verdict: str = ""


def _as_swing(item: Any, i: int) -> tuple[np.ndarray, np.ndarray, str]:
    frame = getattr(item, "frame", None)
    meta = getattr(item, "meta", None)
    if frame is not None and meta is not None:
        if "theta2" not in frame.columns:
            raise FitError(f"swings[{i}] has no pendulum angle theta2")
        label = f"swings[{i}] (trial {meta.get('trial', '?')})"
        return frame["t"].to_numpy(), frame["theta2"].to_numpy(), label
    if isinstance(item, tuple | list) and len(item) == 2:
        return item[0], item[1], f"swings[{i}]"
    raise FitError(f"swings[{i}] must be a Recording or a (t, theta) pair, got "
                   f"{type(item).__name__}")


def pendulum_damping_runs(
    swings: Sequence[Any],
    m2: float,
    l2: float | None = None,
    *,
    g: float = G_STANDARD,
    drop_release: bool = True,
    alpha: float = 0.01,
) -> SwingRunsDamping:
    """Friction of one pendulum from several free swings at once, quadratic drag included.

    Every run keeps its own first amplitude and hanging angle (and its own release: leading
    half swings disturbed by the hand are dropped per run, as in :func:`pendulum_damping`);
    the friction and the small-amplitude frequency ``omega0`` are shared. Model (arm held
    still, handout eq. (8)-(11) with ``theta1`` fixed, plus dry friction and drag):
    ``th'' + 2 sigma th' + f sign(th') + d th' |th'| + omega0^2 sin(th) = 0`` per unit inertia,
    fitted by the energy balance of each half swing (``_swing_sequence``) to the turning
    points of all runs. The laws of :data:`FRICTION_LAWS` are compared by AIC and F-tests.

    Each run's noise floor (rad) combines the quantization step ``q / sqrt(12)``, the white
    noise of the samples (second differences) and the turning-point method's own accuracy,
    ``3e-4`` of the largest amplitude (the local parabola through a peak of a cosine); a run
    is *explained* when the best law's rms residual on it is within :data:`FLOOR_FACTOR` of its
    floor. When a run is not explained the verdict says so: its numbers are then a description
    of the run by the nearest law, not a measurement of that law.

    Parameters
    ----------
    swings : sequence of Recording or (t, theta) pairs
        The free swings (``t`` in s, ``theta`` in rad, any zero and sense per run).
    m2 : float
        Pendulum point mass, kg.
    l2 : float, optional
        Point-mass length, m; checked against ``g / omega0**2`` (factor 2). None: use that.
    g : float, optional
        m/s^2.
    drop_release : bool, optional
        Drop disturbed leading half swings of each run.
    alpha : float, optional
        Significance of the F-tests (default 1 %).

    Returns
    -------
    SwingRunsDamping

    Raises
    ------
    FitError
        No swings, a run that :func:`pendulum_damping` would refuse (the message names the
        run), or an ``l2`` the frequency contradicts.
    """
    if swings is None or isinstance(swings, str | bytes | dict) or hasattr(swings, "frame"):
        raise FitError("swings must be a sequence of Recordings or (t, theta) pairs, got "
                       f"{'a single Recording' if hasattr(swings, 'frame') else _show(swings)}")
    if not isinstance(swings, Iterable):
        raise FitError(f"swings must be a sequence of Recordings or (t, theta) pairs, got "
                       f"{type(swings).__name__}")
    swings = list(swings)
    if not swings:
        raise FitError("swings is empty: give at least one free swing")
    m2 = _mass("m2", m2)
    l2_given = None if l2 is None else _length("l2", l2)
    g = _number("g", g, "a gravitational acceleration in m/s^2 (9.81)")
    alpha = _number("alpha", alpha, "a significance level in (0, 1)")
    runs = []
    for i, item in enumerate(swings):
        t, y, label = _as_swing(item, i)
        try:
            t, y = _as_series(t, y, "theta")
            x, dt = _uniform(t, y)
            _check_clipping(t, y, _fft_peak(x, dt), "theta")
            tk, pk = _turning_points(t, y)
            if tk.size < 4:
                raise FitError(f"too few cycles: {tk.size} turning point(s), need at least 4")
            amp = np.abs(pk - np.mean(0.5 * (pk[1:] + pk[:-1])))
            if amp.max() > math.radians(170.0):
                raise FitError(f"the swing reaches {math.degrees(amp.max()):.0f} deg from "
                               f"hanging: over the top the free-swing model does not apply")
            dropped = _release_transient(tk, pk) if drop_release else 0
            tk, pk = tk[dropped:], pk[dropped:]
            _check_swing_timing(tk, pk)
        except FitError as exc:
            raise FitError(f"{label}: {exc}") from None
        floor = math.sqrt(_quantum(y) ** 2 / 12.0 + _noise_scale(y) ** 2
                          + (3e-4 * float(amp.max())) ** 2)
        runs.append({"label": label, "tk": tk, "pk": pk, "dropped": dropped, "floor": floor})

    # shared omega0 from all half-swing durations (nonlinear period), as in pendulum_damping
    def timing(amps: list[np.ndarray]) -> UFloat:
        gs, Ts = [], []
        for r, a in zip(runs, amps, strict=True):
            Kq = special.ellipk(np.minimum(np.sin(0.5 * np.abs(a)) ** 2, 1.0 - 1e-12))
            gs.append(Kq[:-1] + Kq[1:])
            Ts.append(np.diff(r["tk"]))
        gv, Tv = np.concatenate(gs), np.concatenate(Ts)
        inv_w = float(gv @ Tv / (gv @ gv))
        res = Tv - gv * inv_w
        se = math.sqrt(float(res @ res) / max(Tv.size - 1, 1) / float(gv @ gv))
        return ufloat(1.0 / inv_w, se / inv_w**2)

    c0 = [float(np.mean(0.5 * (r["pk"][1:] + r["pk"][:-1]))) for r in runs]
    omega0 = timing([r["pk"] - c for r, c in zip(runs, c0, strict=True)])
    w0 = omega0.n
    pk_all = np.concatenate([r["pk"] for r in runs])
    counts = [r["pk"].size for r in runs]
    signs = [1.0 if r["pk"][0] > np.median(r["pk"]) else -1.0 for r in runs]
    alts = [np.where(np.arange(k) % 2 == 0, 1.0, -1.0) for k in counts]
    a0s = [abs(r["pk"][0] - c) for r, c in zip(runs, c0, strict=True)]
    # starting friction: the mean amplitude loss per half swing, as each single law
    loss = np.mean([(a0 - abs(r["pk"][-1] - c)) / max(r["pk"].size - 1, 1)
                    for r, a0, c in zip(runs, a0s, c0, strict=True)])
    abar = float(np.mean(np.abs(pk_all - np.repeat(c0, counts))))
    f0 = max(loss * w0**2 * math.sin(abar) / (2.0 * abar), 1e-6)
    sig0 = max(loss * w0 / (math.pi * abar), 1e-6)
    d0 = max(loss / (abar * abar) * 0.75, 1e-6)
    n_runs = len(runs)
    R = 2 * n_runs

    def predict(q: np.ndarray, free: tuple) -> np.ndarray:
        """Turning points of all runs for parameter rows ``q`` (batch, R + k)."""
        q = np.atleast_2d(q)
        fr = np.zeros((q.shape[0], 3))
        fr[:, list(np.flatnonzero(free))] = q[:, R:]
        out = []
        for j in range(n_runs):
            seq = _swing_sequence(q[:, 2 * j], w0, fr[:, 0], fr[:, 1], counts[j], drag=fr[:, 2])
            out.append(q[:, 2 * j + 1 : 2 * j + 2] + signs[j] * alts[j] * seq)
        return np.concatenate(out, axis=1)

    laws, fitted = {}, {}
    for name, free in FRICTION_LAWS.items():
        k = int(sum(free))
        starts = [np.array([v for a0, c in zip(a0s, c0, strict=True) for v in (a0, c)]
                           + [v for v, on in zip((sig0, f0, d0), free, strict=True) if on],
                           dtype=float)]
        for other, sub in FRICTION_LAWS.items():  # and from every fitted law nested in it
            if other in fitted and other != name and all(
                    b or not s for b, s in zip(free, sub, strict=True)):
                full = np.zeros(3)
                full[list(np.flatnonzero(sub))] = fitted[other][R:]
                seed = np.maximum(full, 0.05 * np.array([sig0, f0, d0]))
                starts.append(np.concatenate([fitted[other][:R], seed[list(np.flatnonzero(
                    free))]]))
        lo = np.array([0.0, -np.inf] * n_runs + [0.0] * k)
        typical = np.array([max(a0s), max(a0s)] * n_runs
                           + [v for v, on in zip((sig0, f0, d0), free, strict=True) if on])

        def resid(q, free=free):
            return predict(q, free)[0] - pk_all

        def jac(q, free=free, typical=typical):
            h = 1e-7 * np.maximum(np.abs(q), typical)
            pred = predict(np.vstack([q, q + np.diag(h)]), free)
            return ((pred[1:] - pred[0]) / h[:, None]).T

        res = None
        for x0 in starts:
            cand = optimize.least_squares(resid, np.maximum(x0, lo + 1e-12), jac=jac,
                                          bounds=(lo, np.full(x0.size, np.inf)),
                                          x_scale=typical, method="trf", max_nfev=200)
            if res is None or cand.cost < res.cost:
                res = cand
        rss = float(np.sum(res.fun**2))
        npar = R + k
        var = rss / max(pk_all.size - npar, 1)
        cov = _covariance(res.jac, max(var, 1e-300))
        p_full = np.zeros(R + 3)
        c_full = np.zeros((R + 3, R + 3))
        idx = list(range(R)) + [R + int(j) for j in np.flatnonzero(free)]
        p_full[idx] = res.x
        c_full[np.ix_(idx, idx)] = cov
        fric = _correlated(p_full, c_full)[R:]  # a law's absent terms: exactly 0
        edges = np.cumsum([0, *counts])
        rms = {j: float(np.sqrt(np.mean(res.fun[edges[j]:edges[j + 1]] ** 2)))
               for j in range(n_runs)}
        laws[name] = SwingLaw(law=name, sigma=fric[0], coulomb_accel=fric[1], drag=fric[2],
                              rss=rss, rms=rms, n=pk_all.size, n_params=npar,
                              aic=_aicc(rss, pk_all.size, npar))
        fitted[name] = res.x  # first amplitude and hanging angle of each run, then the law's

    best = _select_law(laws, alpha)
    aic = {k: v.aic for k, v in laws.items()}
    l2_eq = g / omega0**2
    if l2_given is not None and not 1.0 / L2_RATIO_MAX <= l2_eq.n / l2_given <= L2_RATIO_MAX:
        raise FitError(
            f"the swings' frequency omega0 = {w0:.4g} rad/s gives an equivalent length "
            f"{l2_eq.n:.4g} m, but l2 = {l2_given:g} m was given; pass l2=None when unknown"
        )
    inertia = m2 * (l2_eq.n if l2_given is None else l2_given) ** 2
    bl = laws[best]
    b2s = [2.0 * inertia * v.sigma.n for k, v in laws.items() if FRICTION_LAWS[k][0]]
    table = []
    words = []
    for j, r in enumerate(runs):
        amps = np.abs(r["pk"] - fitted[best][2 * j + 1])
        own = min(laws, key=lambda k, j=j: laws[k].rms[j])
        ok = bl.rms[j] <= FLOOR_FACTOR * r["floor"]
        table.append({"run": r["label"], "amplitude_max": float(amps.max()),
                      "amplitude_min": float(amps.min()), "turning_points": r["pk"].size,
                      "dropped": r["dropped"], "offset": float(fitted[best][2 * j + 1]),
                      "noise_floor": r["floor"], "rms_best": bl.rms[j], "explained": ok,
                      "best_for_run": own})
        words.append(
            f"{r['label']} (from {math.degrees(amps.max()):.0f} deg): "
            + (f"explained within its noise floor ({math.degrees(bl.rms[j]):.2f} deg rms, "
               f"floor {math.degrees(r['floor']):.2f} deg)" if ok else
               f"NOT explained: {math.degrees(bl.rms[j]):.2f} deg rms against a floor of "
               f"{math.degrees(r['floor']):.2f} deg (alone it is closest to '{own}', "
               f"{math.degrees(laws[own].rms[j]):.2f} deg)")
        )
    bad = [row["run"] for row in table if not row["explained"]]
    head = f"best supported law of the {n_runs} run(s): {best}. " + (
        "It explains every run within its noise floor. " if not bad else
        f"No friction law of {', '.join(FRICTION_LAWS)} explains {', '.join(bad)} within "
        f"its noise floor: those numbers describe, they do not measure. ")
    return SwingRunsDamping(
        laws=laws, best=best, delta_aic={k: v - min(aic.values()) for k, v in aic.items()},
        omega0=omega0, l2_from_frequency=l2_eq, inertia=inertia,
        b2=2.0 * inertia * bl.sigma, b2_systematic=0.5 * (max(b2s) - min(b2s)),
        coulomb_torque=inertia * bl.coulomb_accel, drag_coefficient=inertia * bl.drag,
        runs=pd.DataFrame(table).set_index("run"), verdict=head + "; ".join(words),
    )


def _select_law(laws: dict, alpha: float) -> str:
    """The smallest-AIC law among those no nested simpler law matches (F-test at ``alpha``)."""
    def contains(big: str, small: str) -> bool:
        fb, fs = FRICTION_LAWS[big], FRICTION_LAWS[small]
        return big != small and all(b or not s for b, s in zip(fb, fs, strict=True))

    ok = []
    for name, law in laws.items():
        dof = law.n - law.n_params
        justified = True
        for other, simple in laws.items():
            if contains(name, other) and dof > 0 and law.rss > 0:
                extra = law.n_params - simple.n_params
                F = max(simple.rss - law.rss, 0.0) / extra / (law.rss / dof)
                if float(stats.f.sf(F, extra, dof)) >= alpha:
                    justified = False
        if justified:
            ok.append(name)
    return min(ok or list(laws), key=lambda k: laws[k].aic)

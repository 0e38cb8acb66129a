"""Damped-oscillation fits and parameter identification with uncertainties (handout section 2.1).

The lab identifies the arm's effective mass ``m1``, its damping ``b1`` and the motor gain ``Km``
from damped oscillations of the arm under a proportional law (handout eq. (19)-(22)), and the
pendulum's damping ``b2`` from a free swing. This module holds the numerics, on plain arrays,
with thin recording-level wrappers on top:

* :func:`fit_damped_oscillation` -- nonlinear least squares of
  ``A exp(-sigma t) cos(omega_d t + phase) + offset`` (the handout's eq. (21) with the offset
  included), started from a matrix-pencil guess, analytic Jacobian; every parameter an
  ``uncertainties`` ufloat carrying its correlations.
* :func:`log_decrement` -- the by-hand method (peak-to-peak ratios), for comparison. It is
  biased low in damping on noisy samples (docs/sources.md); the fit is not.
* :func:`fit_friction_models` -- viscous (exponential envelope), Coulomb (linear envelope) and
  combined decay models of a linear oscillator, fitted to the whole record and compared by AIC
  and F-tests ("the only way to determine what type of friction is present is through
  experimentation", handout section 1.2).
* :func:`identify_arm_from_values` / :func:`identify_arm` -- ``m1, b1, Km`` from any number of
  ``(omega_n, sigma)`` pairs with known ``Kp1, m0, r0`` (handout eq. (19), (22), errata 10).
* :func:`pendulum_damping` / :func:`identify_pendulum_damping` -- ``b2`` and the friction model
  from a free swing, large amplitudes included (nonlinear pendulum, see the function).

Conventions (ERRATA item 5): the handout's "zeta" of eq. (20)-(21) is a decay rate in 1/s; here
it is ``sigma``. ``zeta`` is the dimensionless damping ratio ``sigma / omega_n`` and
``omega_n**2 = omega_d**2 + sigma**2``.

Every failure on bad input raises :class:`FitError` (a ``ValueError``) whose message names the
reason: too few cycles, not oscillating (overdamped or diverging), clipped or saturated signal,
NaN, constant signal, mismatched lengths, non-increasing time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from dataclasses import replace as dataclasses_replace
from numbers import Real
from typing import Any

import numpy as np
import pandas as pd
from numpy.lib.stride_tricks import sliding_window_view
from scipy import optimize, special, stats
from uncertainties import UFloat, correlated_values, covariance_matrix, ufloat, umath

__all__ = [
    "FitError",
    "OscillationFit",
    "LogDecrement",
    "FrictionFit",
    "FrictionSelection",
    "ArmIdentification",
    "LineFit",
    "PendulumDamping",
    "fit_damped_oscillation",
    "damped_oscillation_jacobian",
    "log_decrement",
    "fit_friction_models",
    "coulomb_viscous_response",
    "identify_arm_from_values",
    "identify_arm",
    "pendulum_damping",
    "identify_pendulum_damping",
]

G_STANDARD = 9.81  # m/s^2, the default of PendulumParams.g


class FitError(ValueError):
    """A fit or an identification cannot be done on the given data; the message says why."""


# =============================================================================== input checks


def _as_series(t: Any, y: Any, what: str = "y") -> tuple[np.ndarray, np.ndarray]:
    """Validated float64 copies of ``t`` and ``y`` (1-D, same length, finite, t increasing)."""
    try:
        t = np.asarray(t, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise FitError(f"t and {what} must be numeric arrays: {exc}") from None
    if t.ndim != 1 or y.ndim != 1:
        raise FitError(f"t and {what} must be 1-D arrays, got shapes {t.shape} and {y.shape}")
    if t.size != y.size:
        raise FitError(f"mismatched lengths: t has {t.size} samples but {what} has {y.size}")
    for name, arr in (("t", t), (what, y)):
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise FitError(
                f"{name} contains NaN or infinite values ({bad.size} of {arr.size}, first at "
                f"index {bad[0]}: {float(arr[bad[0]])!r}); drop or repair those samples first"
            )
    if t.size < 10:
        raise FitError(f"too few samples: {t.size} (need at least 10 to fit a damped oscillation)")
    dt = np.diff(t)
    if np.any(dt <= 0):
        i = int(np.flatnonzero(dt <= 0)[0])
        raise FitError(
            f"t must strictly increase: t[{i}] = {float(t[i])!r} s, "
            f"t[{i + 1}] = {float(t[i + 1])!r} s"
        )
    ptp = float(np.ptp(y))
    if ptp <= 1e-12 * max(1.0, float(np.max(np.abs(y)))):
        raise FitError(
            f"constant signal: every {what} sample equals {float(y[0])!r}; nothing oscillates"
        )
    if np.unique(y).size < 4:
        raise FitError(
            f"constant signal (within quantization): {what} takes only {np.unique(y).size} "
            f"distinct values; the motion is below the sensor resolution"
        )
    return t, y


def _quantum(y: np.ndarray) -> float:
    """Smallest nonzero step between successive samples (the sensor resolution, if quantized)."""
    d = np.abs(np.diff(y))
    d = d[d > 0]
    return float(d.min()) if d.size else 0.0


def _noise_scale(y: np.ndarray) -> float:
    """Robust white-noise standard deviation from second differences (MAD / 0.6745 / sqrt 6)."""
    d2 = np.diff(y, 2)
    return float(np.median(np.abs(d2 - np.median(d2))) / 0.6745 / math.sqrt(6.0))


def _hysteresis_band(y: np.ndarray) -> float:
    return max(3.0 * _noise_scale(y), 1.5 * _quantum(y), 1e-3 * float(np.ptp(y)))


def _crossings(y: np.ndarray, level: float, band: float) -> tuple[np.ndarray, np.ndarray]:
    """Indices where ``y`` passes from one side of ``level +- band`` to the other.

    Returns the index of the first sample on the new side and the new side (+1 or -1).
    Vectorized: samples inside the band are ignored, so noise cannot create crossings.
    """
    state = np.where(y > level + band, 1, np.where(y < level - band, -1, 0))
    idx = np.flatnonzero(state)
    s = state[idx]
    flips = np.flatnonzero(s[1:] != s[:-1]) + 1
    return idx[flips], s[flips]


def _longest_run(mask: np.ndarray) -> int:
    if not mask.any():
        return 0
    d = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return int((ends - starts).max())


def _check_clipping(t: np.ndarray, y: np.ndarray, omega: float, what: str) -> None:
    """Raise FitError if ``y`` sits at its global max or min longer than a peak can.

    A sinusoid of amplitude A read with resolution q stays within one step of its peak for a
    fraction ``arccos(1 - q/A)/pi`` of a period; a clipped or saturated signal stays at its rail
    much longer. We allow twice the quantized dwell (two steps) plus three samples.
    """
    dt = float(np.median(np.diff(t)))
    q = _quantum(y)
    mid = float(np.median(y))
    period = 2.0 * math.pi / omega if omega > 0 else float(t[-1] - t[0])
    for side, extreme in (("maximum", float(y.max())), ("minimum", float(y.min()))):
        amp = abs(extreme - mid)
        if amp <= 0:
            continue
        tol = 1e-9 * max(1.0, abs(extreme))
        run = _longest_run(np.abs(y - extreme) <= tol)
        frac = math.acos(max(-1.0, 1.0 - 2.0 * q / amp)) / math.pi
        allowed = 2.0 * frac * period / dt + 3.0
        if run > max(allowed, 4.0):
            raise FitError(
                f"clipped or saturated signal: {what} stays at its {side} {extreme:.6g} for "
                f"{run} consecutive samples ({run * dt:.3g} s), longer than any unclipped peak "
                f"could (about {allowed:.0f} samples); reduce the amplitude or the gain, or cut "
                f"the clipped part before fitting"
            )


# ============================================================================ initial guesses


def _uniform(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, float]:
    """``y`` on a uniform grid (interpolated if the sampling jitters by more than 1 %)."""
    dt = np.diff(t)
    step = float(np.median(dt))
    if np.ptp(dt) <= 0.01 * step:
        return y, step
    grid = np.arange(t[0], t[-1], step)
    return np.interp(grid, t, y), step


def _fft_peak(x: np.ndarray, dt: float) -> float:
    """Angular frequency of the largest spectral peak (Hann window, zero-padded, parabolic)."""
    n = x.size
    nfft = 1 << int(math.ceil(math.log2(4 * n)))
    spec = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(n), nfft))
    freqs = np.fft.rfftfreq(nfft, dt)
    lo = max(1, int(math.ceil(1.0 / (n * dt) / freqs[1])))  # below one cycle per record
    if lo >= spec.size - 1:
        return 0.0
    k = lo + int(np.argmax(spec[lo:-1]))
    a, b, c = np.log(spec[k - 1 : k + 2] + 1e-300)
    den = a - 2 * b + c
    shift = 0.5 * (a - c) / den if den < 0 else 0.0
    return 2.0 * math.pi * (freqs[k] + shift * freqs[1])


def _pencil_guess(x: np.ndarray, dt: float, omega_fft: float) -> tuple[float, float] | None:
    """(omega_d, sigma) from a matrix pencil of order 3 (a complex pole pair plus DC).

    The samples are first block-averaged: a moving average is a linear filter, so it keeps the
    poles of a sum of damped exponentials exactly while cutting the noise and the matrix size.
    Returns None when no oscillatory pole pair is found.
    """
    n = x.size
    period = 2 * math.pi / omega_fft / dt if omega_fft > 0 else n
    # small on purpose: the guess only has to be near, and LAPACK on a big matrix is slow
    stride = max(1, min(math.ceil(n / 120), int(period / 6)))
    nb = min(n // stride, 120)
    if nb < 12:
        return None
    xb = x[: nb * stride].reshape(nb, stride).mean(axis=1)
    L = nb // 3
    H = np.ascontiguousarray(sliding_window_view(xb, L + 1))
    try:
        _, _, vh = np.linalg.svd(H, full_matrices=False)
        V = vh[:3].T
        z = np.linalg.eigvals(np.linalg.lstsq(V[:-1], V[1:], rcond=None)[0])
    except np.linalg.LinAlgError:
        return None
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.log(z.astype(complex)) / (stride * dt)
    s = s[np.isfinite(s) & (s.imag > 0)]
    if s.size == 0:
        return None
    ref = omega_fft if omega_fft > 0 else float(s.imag.max())
    best = s[np.argmin(np.abs(s.imag - ref))]
    if omega_fft > 0 and not (0.5 * omega_fft < best.imag < 2.0 * omega_fft):
        return None
    return float(best.imag), float(-best.real)


def _linear_part(tau: np.ndarray, y: np.ndarray, omega: float, sigma: float) -> np.ndarray:
    """Least-squares (a, b, c) of ``exp(-sigma tau)(a cos + b sin)(omega tau) + c``."""
    e = np.exp(np.clip(-sigma * tau, -700, 700))
    X = np.column_stack([e * np.cos(omega * tau), e * np.sin(omega * tau), np.ones_like(tau)])
    return np.linalg.lstsq(X, y, rcond=None)[0]


# ==================================================================== damped-oscillation fit


def _model(p: np.ndarray, tau: np.ndarray) -> np.ndarray:
    omega, sigma, a, b, c = p
    e = np.exp(np.clip(-sigma * tau, -700, 700))
    return e * (a * np.cos(omega * tau) + b * np.sin(omega * tau)) + c


def damped_oscillation_jacobian(p: Sequence[float], tau: np.ndarray) -> np.ndarray:
    """Analytic Jacobian of ``exp(-sigma tau)(a cos(omega tau) + b sin(omega tau)) + c``.

    Parameters
    ----------
    p : sequence of 5 floats
        ``(omega, sigma, a, b, c)``: damped angular frequency (rad/s), decay rate (1/s), cosine
        and sine amplitudes and offset (units of the signal).
    tau : ndarray, shape (n,)
        Time relative to the reference instant, s.

    Returns
    -------
    ndarray, shape (n, 5)
        Partial derivatives of the model at every sample with respect to ``p``. Also used to
        compute the Fisher information (Cramer-Rao bound) in the benchmark.
    """
    omega, sigma, a, b, _ = (float(v) for v in p)
    e = np.exp(np.clip(-sigma * tau, -700, 700))
    co, si = np.cos(omega * tau), np.sin(omega * tau)
    osc = a * co + b * si
    return np.column_stack(
        [e * tau * (b * co - a * si), -tau * e * osc, e * co, e * si, np.ones_like(tau)]
    )


@dataclass(frozen=True)
class OscillationFit:
    """Result of :func:`fit_damped_oscillation`.

    The model is ``y(t) = amplitude * exp(-sigma t) * cos(omega_d t + phase) + offset``
    (handout eq. (21) with ``zeta -> sigma``, ERRATA item 5), with ``t`` on the caller's time
    axis. All parameters are ``uncertainties`` ufloats (value and standard error) that carry
    their mutual correlations, so ``omega_n``, ``zeta`` and any expression of them propagate
    errors correctly.

    Attributes
    ----------
    omega_d : UFloat
        Damped angular frequency, rad/s.
    sigma : UFloat
        Decay rate of the envelope, 1/s (positive for a decaying oscillation).
    omega_n : UFloat
        Undamped natural frequency ``sqrt(omega_d**2 + sigma**2)``, rad/s.
    zeta : UFloat
        Dimensionless damping ratio ``sigma / omega_n``.
    amplitude : UFloat
        Amplitude at ``t = 0`` of the given time axis, units of ``y``.
    phase : UFloat
        Phase at ``t = 0``, rad, in (-pi, pi].
    offset : UFloat
        Rest value the oscillation decays to, units of ``y``.
    rms : float
        Root-mean-square residual, units of ``y``.
    covariance : ndarray, shape (5, 5)
        Covariance of ``(omega_d, sigma, amplitude, phase, offset)``.
    n : int
        Number of samples fitted.
    cycles : float
        Number of damped periods spanned by the record.
    noise : float
        Noise standard deviation used for the covariance (estimated from the residuals unless
        given), units of ``y``.
    """

    omega_d: UFloat
    sigma: UFloat
    omega_n: UFloat
    zeta: UFloat
    amplitude: UFloat
    phase: UFloat
    offset: UFloat
    rms: float
    covariance: np.ndarray = field(repr=False)
    n: int
    cycles: float
    noise: float

    def evaluate(self, t: Any) -> np.ndarray:
        """Fitted curve at times ``t`` (s), nominal parameter values."""
        t = np.asarray(t, dtype=float)
        A, s, w = self.amplitude.n, self.sigma.n, self.omega_d.n
        return A * np.exp(-s * t) * np.cos(w * t + self.phase.n) + self.offset.n


def _fit_core(
    t: np.ndarray, y: np.ndarray, guess: tuple[float, float] | None = None
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Unchecked NLS on validated arrays. Returns (p, jac, rss, t_ref) in centred time."""
    t_ref = 0.5 * (t[0] + t[-1])
    tau = t - t_ref
    if guess is None:
        x, dt = _uniform(t, y)
        w_fft = _fft_peak(x, dt)
        guess = _pencil_guess(x, dt, w_fft) or (w_fft, 0.0)
    omega0, sigma0 = guess
    p0 = np.concatenate([[omega0, sigma0], _linear_part(tau, y, omega0, sigma0)])
    res = optimize.least_squares(
        lambda p: _model(p, tau) - y,
        p0,
        jac=lambda p: damped_oscillation_jacobian(p, tau),
        method="lm",
        x_scale="jac",
    )
    p = res.x.copy()
    if p[0] < 0:  # cos(-w t) = cos(w t), sin(-w t) = -sin(w t)
        p[0], p[3] = -p[0], -p[3]
    jac = damped_oscillation_jacobian(p, tau)
    rss = float(np.sum((_model(p, tau) - y) ** 2))
    return p, jac, rss, t_ref


def _covariance(jac: np.ndarray, var: float) -> np.ndarray:
    """``var * (J^T J)^-1`` via the SVD (stable when columns have very different scales).

    A parameter the data cannot determine (it has a share in a direction whose singular value
    is below ``1e-12`` of the largest: the Jacobian is rank deficient there) gets an infinite
    variance and NaN covariances, rather than the pseudo-inverse's zero, which would claim it
    exactly known.
    """
    _, s, vt = np.linalg.svd(jac, full_matrices=False)
    ok = s > s[0] * 1e-12
    cov = var * (vt[ok].T / s[ok] ** 2) @ vt[ok]
    if not ok.all() or vt.shape[0] < jac.shape[1]:
        # rows of vt span the determined directions; a parameter with a share outside them
        # (including the directions missing when there are fewer samples than parameters)
        # is undetermined
        share = 1.0 - np.sum(vt[ok] ** 2, axis=0)
        free = share > 1e-9
        cov[free, :] = np.nan
        cov[:, free] = np.nan
        cov[free, free] = np.inf
    return cov


def _correlated(p: np.ndarray, cov: np.ndarray) -> list:
    """``correlated_values(p, cov)``, with undetermined parameters (infinite variance, see
    :func:`_covariance`) as independent ufloats of infinite standard deviation."""
    bad = ~np.isfinite(np.diag(cov))
    if not bad.any():
        return list(correlated_values(p, cov))
    out = [ufloat(float(v), math.inf) for v in p]
    good = np.flatnonzero(~bad)
    if good.size:
        for i, v in zip(good, correlated_values(p[good], cov[np.ix_(good, good)]), strict=True):
            out[i] = v
    return out


def _check_min_cycles(min_cycles: Any) -> None:
    if isinstance(min_cycles, bool) or not isinstance(min_cycles, Real) or not (
        math.isfinite(min_cycles) and min_cycles >= 0
    ):
        raise FitError(
            f"min_cycles (the fewest damped periods the record must span) must be a finite "
            f"number >= 0, got {_show(min_cycles)}"
        )


def _show(value: Any) -> str:
    """``repr`` of a value for a message, NumPy scalars shown as plain Python numbers."""
    if isinstance(value, np.generic):
        value = value.item()
    return repr(value)


def fit_damped_oscillation(
    t: Any,
    y: Any,
    *,
    min_cycles: float = 1.5,
    noise_std: float | None = None,
    allow_growth: bool = False,
) -> OscillationFit:
    """Fit ``A exp(-sigma t) cos(omega_d t + phase) + offset`` by nonlinear least squares.

    Handout eq. (21) (with its "zeta" read as the decay rate sigma, ERRATA item 5) plus an
    offset: the rest value is never exactly zero on a real rig, and leaving it out biases the
    damping. The start comes from a matrix pencil (order 3: one complex pole pair and DC) on a
    block-averaged copy of the signal, seeded by the FFT peak; the linear parameters are then
    solved exactly and ``scipy.optimize.least_squares`` (Levenberg-Marquardt, analytic Jacobian)
    refines all five. Time is centred internally for conditioning; the reported amplitude and
    phase refer to ``t = 0`` of the caller's axis. With white noise the estimates reach the
    Cramer-Rao bound (see ``benchmarks/bench_fitting.py``); quantized angles (2048 or 4096
    counts/rev) are fine, the quantization error is absorbed into the residual noise.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, s, strictly increasing (need not be uniform).
    y : array_like, shape (n,)
        Signal, any unit (usually an angle in rad).
    min_cycles : float, optional
        Fewest damped periods the record must span (default 1.5).
    noise_std : float, optional
        Known noise standard deviation of ``y`` (> 0, unit of ``y``). By default it is
        estimated from the residuals (``rss / (n - 5)``), which also absorbs quantization and
        small model errors.
    allow_growth : bool, optional
        Accept a growing envelope (sigma significantly < 0). Default False: a diverging record
        is refused.

    Returns
    -------
    OscillationFit
        Parameters as correlated ufloats, residual RMS and covariance.

    Raises
    ------
    FitError
        A ``noise_std`` that is not a number > 0 or a negative ``min_cycles`` (both checked
        before fitting), mismatched lengths, NaN/inf, non-increasing ``t``, fewer than 10
        samples, a constant signal, a clipped/saturated signal, a signal that does not
        oscillate (overdamped or diverging), or fewer than ``min_cycles`` visible cycles.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 5, 1001)
    >>> y = 0.5 * np.exp(-0.4 * t) * np.cos(6.0 * t + 0.2) + 0.01
    >>> fit = fit_damped_oscillation(t, y)
    >>> round(fit.omega_d.n, 6), round(fit.sigma.n, 6)
    (6.0, 0.4)
    """
    _check_min_cycles(min_cycles)
    if noise_std is not None:
        if isinstance(noise_std, bool) or not isinstance(noise_std, Real):
            raise FitError(
                f"noise_std must be None (estimate it from the residuals) or the known noise "
                f"standard deviation of y, a number > 0 in the unit of y; got {_show(noise_std)} "
                f"of type {type(noise_std).__name__}"
            )
        if not (math.isfinite(noise_std) and noise_std > 0):
            raise FitError(
                f"noise_std must be None (estimate it from the residuals) or a finite number "
                f"> 0 in the unit of y (a standard deviation; 0 would claim exact samples), "
                f"got {float(noise_std)!r}"
            )
    t, y = _as_series(t, y)
    x, dt = _uniform(t, y)
    w_fft = _fft_peak(x, dt)
    _check_clipping(t, y, w_fft, "y")
    guess = _pencil_guess(x, dt, w_fft)
    if guess is None:
        guess = (w_fft, 0.0)
    p, jac, rss, t_ref = _fit_core(t, y, guess)
    n = t.size
    dof = n - 5
    var = float(noise_std) ** 2 if noise_std is not None else rss / dof
    cov = _covariance(jac, max(var, 1e-300))
    omega, sigma = float(p[0]), float(p[1])
    span = float(t[-1] - t[0])
    cycles = omega * span / (2.0 * math.pi)
    se_sigma = math.sqrt(max(cov[1, 1], 0.0))

    # --- is it an oscillation at all? ------------------------------------------------------
    zeta = sigma / math.hypot(omega, sigma) if omega > 0 else math.inf
    n_cross = _crossings(y, float(p[4]), _hysteresis_band(y))[0].size
    if not math.isfinite(zeta) or zeta > 0.5 and n_cross < 2:
        raise FitError(
            f"not oscillating: the signal crosses its rest value {n_cross} time(s) and the "
            f"best damped-cosine fit has damping ratio zeta = {zeta:.3g}; an overdamped or "
            f"aperiodic response (a step, a drift) has no frequency to fit"
        )
    if sigma < 0 and not allow_growth and -sigma > 3.0 * se_sigma and -sigma * span > 0.01:
        raise FitError(
            f"not oscillating stably: the envelope grows (sigma = {sigma:.4g} +- {se_sigma:.2g}"
            f" 1/s, a factor {math.exp(-sigma * span):.3g} over the record): the loop is "
            f"diverging; pass allow_growth=True to fit it anyway"
        )
    visible = 0.5 * (n_cross + 1)
    if cycles < min_cycles or visible < min_cycles:
        raise FitError(
            f"too few cycles: the record spans {cycles:.2f} damped period(s) with "
            f"{n_cross} crossing(s) of the rest value above the noise ({visible:.1f} visible "
            f"cycles); need at least {min_cycles:g}: record longer or damp less"
        )

    # --- parameters on the caller's time axis, with correlations ---------------------------
    w_u, s_u, a_u, b_u, c_u = _correlated(p, cov)
    amp_ref = umath.sqrt(a_u**2 + b_u**2)
    phase_ref = umath.atan2(-b_u, a_u)
    amplitude = amp_ref * umath.exp(s_u * t_ref)
    phase = phase_ref - w_u * t_ref
    phase = phase - 2.0 * math.pi * math.floor((phase.n + math.pi) / (2.0 * math.pi))
    if phase.n <= -math.pi:
        phase = phase + 2.0 * math.pi
    omega_n = umath.sqrt(w_u**2 + s_u**2)
    params = [w_u, s_u, amplitude, phase, c_u]
    return OscillationFit(
        omega_d=w_u,
        sigma=s_u,
        omega_n=omega_n,
        zeta=s_u / omega_n,
        amplitude=amplitude,
        phase=phase,
        offset=c_u,
        rms=math.sqrt(rss / n),
        covariance=np.array(covariance_matrix(params)),
        n=n,
        cycles=cycles,
        noise=math.sqrt(var),
    )


# ======================================================================= logarithmic decrement


@dataclass(frozen=True)
class LogDecrement:
    """Result of :func:`log_decrement` (plain floats: the by-hand method has no error model).

    Attributes
    ----------
    delta : float
        Logarithmic decrement per period, ``ln(h_0 / h_N) / N`` (dimensionless).
    sigma : float
        Decay rate ``delta / T_d``, 1/s.
    omega_d : float
        Damped angular frequency ``2 pi / T_d``, rad/s, from the first and last peak times.
    omega_n : float
        ``sqrt(omega_d**2 + sigma**2)``, rad/s.
    zeta : float
        ``delta / sqrt(4 pi^2 + delta^2)``.
    cycles : int
        Number of periods ``N`` between the first and last peak used.
    peak_times : ndarray
        Times of the maxima used, s.
    heights : ndarray
        Peak-to-peak heights (maximum minus the following minimum), units of ``y``.
    """

    delta: float
    sigma: float
    omega_d: float
    omega_n: float
    zeta: float
    cycles: int
    peak_times: np.ndarray = field(repr=False)
    heights: np.ndarray = field(repr=False)


def _extrema(t: np.ndarray, y: np.ndarray, level: float, band: float):
    """Sample extremum of every complete half cycle: (index, side) arrays."""
    cross, side = _crossings(y, level, band)
    edges = np.concatenate([[0], cross, [y.size]])
    sides = np.concatenate([[-side[0]] if side.size else [1], side])
    idx, sgn = [], []
    for k in range(edges.size - 1):
        lo, hi = edges[k], edges[k + 1]
        if hi - lo < 3:
            continue
        j = lo + int(np.argmax(sides[k] * y[lo:hi]))
        if 0 < j < y.size - 1:  # an extreme at the record's edge is not a peak
            idx.append(j)
            sgn.append(int(sides[k]))
    return np.array(idx, dtype=int), np.array(sgn, dtype=int)


def log_decrement(t: Any, y: Any) -> LogDecrement:
    """Logarithmic decrement of a decaying oscillation: the by-hand method.

    What a student does on a printout: read the successive maxima and the minima that follow,
    take the peak-to-peak heights ``h_k`` (so the offset cancels) and compute
    ``delta = ln(h_0 / h_N) / N`` over the ``N`` periods between the first and last maximum;
    ``sigma = delta / T_d`` and ``omega_d = 2 pi / T_d`` with ``T_d`` the mean period (handout
    eq. (20)-(21), ERRATA item 5). Peaks are the raw sample extremes, so noise inflates the small
    late peaks more than the early ones and on a noisy viscous decay the damping comes out
    biased low; with dry friction the late peaks decay faster and it can read high instead
    (docs/sources.md). :func:`fit_damped_oscillation` does not have the noise bias. Half cycles
    are found by crossings of the median with a noise-sized hysteresis band; peaks at the
    record's edges are not used.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, s, strictly increasing.
    y : array_like, shape (n,)
        Signal (e.g. an angle in rad).

    Returns
    -------
    LogDecrement

    Raises
    ------
    FitError
        On invalid input (as :func:`fit_damped_oscillation`), or fewer than two complete
        cycles of peaks above the noise ("too few cycles").
    """
    t, y = _as_series(t, y)
    level = float(np.median(y))
    idx, sgn = _extrema(t, y, level, _hysteresis_band(y))
    # pair each maximum with the minimum that follows it
    pairs = [(idx[k], idx[k + 1]) for k in range(idx.size - 1) if sgn[k] > 0 and sgn[k + 1] < 0]
    if len(pairs) < 3:
        raise FitError(
            f"too few cycles for a logarithmic decrement: {len(pairs)} complete maximum-minimum "
            f"pair(s) above the noise (need at least 3, i.e. 2 periods)"
        )
    imax = np.array([p[0] for p in pairs])
    heights = y[imax] - y[np.array([p[1] for p in pairs])]
    n_cyc = len(pairs) - 1
    periods = np.diff(t[imax])
    # successive maxima one period apart only (a missed peak would double a period)
    Td = float((t[imax[-1]] - t[imax[0]]) / n_cyc)
    if np.any(periods > 1.5 * np.median(periods)):
        raise FitError(
            "log decrement: the maxima are not evenly spaced (a peak was lost in the noise); "
            "use fit_damped_oscillation instead"
        )
    if heights[-1] <= 0 or heights[0] <= 0:
        raise FitError("log decrement: non-positive peak-to-peak height; the signal is too noisy")
    delta = math.log(heights[0] / heights[-1]) / n_cyc
    sigma = delta / Td
    omega_d = 2.0 * math.pi / Td
    return LogDecrement(
        delta=delta,
        sigma=sigma,
        omega_d=omega_d,
        omega_n=math.hypot(omega_d, sigma),
        zeta=delta / math.sqrt(4.0 * math.pi**2 + delta**2),
        cycles=n_cyc,
        peak_times=t[imax],
        heights=heights,
    )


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
        return coulomb_viscous_response(t, *self.params)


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
            return coulomb_viscous_response(t, *p) - y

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


def _nominal_and_cov(values: Sequence[Any], name: str) -> tuple[np.ndarray, list]:
    out, items = [], []
    for i, v in enumerate(values):
        if isinstance(v, UFloat):
            out.append(float(v.nominal_value))
            items.append(v)
        else:
            try:
                out.append(float(v))
            except (TypeError, ValueError):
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
    try:
        l1_value = math.nan if isinstance(l1, bool | str | bytes) else float(l1)
    except (TypeError, ValueError):
        l1_value = math.nan
    if not (math.isfinite(l1_value) and l1_value > 0):
        raise FitError(f"l1 (arm length) must be a finite number > 0 m, got {_show(l1)}")
    l1 = l1_value
    Kp = np.asarray(Kp1, dtype=float).ravel()
    m0a = np.asarray(m0, dtype=float).ravel()
    # r0 missing (None) means the arm tip, as in identify_arm and handout eq. (22)
    r0_in = np.asarray(r0, dtype=object).ravel()
    r0a = np.array([l1 if v is None else v for v in r0_in], dtype=float)
    n = w_nom.size
    Kd = np.zeros(n) if Kd1 is None else np.asarray(Kd1, dtype=float).ravel()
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
    I0 = m0a * r0a**2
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
    if frequency_rel_error < 0 or damping_rel_error < 0:
        raise FitError("frequency_rel_error and damping_rel_error must be >= 0")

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
        J = m1 * l1**2 + I0
        w = np.sqrt(np.maximum(Km * Kp / J, 0.0))
        c = b1 + Km * Kd  # total viscous damping: the joint's and the derivative gain's
        s = c / (2.0 * J)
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
        recording), or a set that cannot identify all three parameters.
    """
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
        m0 = float(meta.get("m0", 0.0) or 0.0)
        r0 = float(meta.get("r0", l1)) if meta.get("r0") is not None else float(l1)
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


# ======================================================================= pendulum free swing


def _swing_integral(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``I(a) = int |phi'| dphi / omega0`` over a half swing of amplitude ``a``, and ``I'(a)``.

    For the undamped pendulum ``phi'' + omega0^2 sin(phi) = 0`` swinging between ``-a`` and
    ``a``: ``I(a) = 8 [E(m) - (1 - m) K(m)]`` with ``m = sin^2(a/2)`` (complete elliptic
    integrals), ``I'(a) = 2 sin(a) K(m)``; for small ``a``, ``I = pi a^2 / 2``.
    """
    a = np.abs(a)
    m = np.sin(0.5 * a) ** 2
    K = special.ellipk(m)
    small = m < 1e-4
    big = 8.0 * (special.ellipe(m) - (1.0 - m) * K)
    series = 2.0 * math.pi * m * (1.0 + m / 8.0)
    return np.where(small, series, big), 2.0 * np.sin(a) * K


def _swing_sequence(a0, w0: float, sigma, f, count: int) -> np.ndarray:
    """Turning-point amplitudes of ``phi'' + 2 sigma phi' + w0^2 sin(phi) + f sign(phi') = 0``.

    Energy balance over each half swing from amplitude ``a_k`` to ``a_{k+1}`` (per unit
    inertia): ``w0^2 (cos a_{k+1} - cos a_k) = 2 sigma int phi'^2 dt + f (a_k + a_{k+1})``. The
    Coulomb work and the potential energy are exact; the viscous work uses the undamped
    velocity profile, averaged over the two amplitudes, ``w0 (I(a_k) + I(a_{k+1})) / 2``
    (relative error in sigma about ``(sigma pi / w0)^2 / 3``, 0.3 % at a decrement of 0.1 per
    half swing). Solved for ``a_{k+1}`` by Newton's method, vectorized over a batch of
    parameter sets (shape ``(b,)``); returns shape ``(b, count)``.
    """
    a0, sigma, f = (np.atleast_1d(np.asarray(v, dtype=float)) for v in (a0, sigma, f))
    out = np.empty((a0.size, count))
    a = a0.copy()
    out[:, 0] = a
    w2 = w0 * w0
    for k in range(1, count):
        Ia, dIa = _swing_integral(a)
        g_a = -2.0 * sigma * w0 * Ia - 2.0 * f * a
        dg_a = -w2 * np.sin(a) - sigma * w0 * dIa - f
        x = a - g_a / np.where(dg_a < 0, dg_a, -1e-300)
        for _ in range(2):  # quadratic convergence from a first-order start
            Ix, dIx = _swing_integral(x)
            g = w2 * (np.cos(x) - np.cos(a)) - sigma * w0 * (Ia + Ix) - f * (a + x)
            dg = -w2 * np.sin(x) - sigma * w0 * dIx - f
            dg = np.where(np.abs(dg) > 1e-300, dg, -1e-300)
            x = np.clip(x - g / dg, -a, a)
        a = np.where(w2 * np.sin(a) > f, x, a)  # stuck once gravity cannot beat the friction
        out[:, k] = a
    return out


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
    l2: float,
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
    l2 : float
        Pendulum length to the point mass, m (> 0).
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
        few cycles"), a swing over the top (amplitude > 170 deg), a growing swing, or (small
        amplitude method) too little of the record below ``max_amplitude``.
    """
    t, y = _as_series(t, theta, "theta")
    for name, v in (("m2", m2), ("l2", l2), ("g", g)):
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise FitError(f"{name} must be a finite number > 0, got {v!r}")
    if method not in ("nonlinear", "small_amplitude"):
        raise FitError(f"method must be 'nonlinear' or 'small_amplitude', got {method!r}")
    inertia = float(m2) * float(l2) ** 2
    x, dt = _uniform(t, y)
    _check_clipping(t, y, _fft_peak(x, dt), "theta")
    tk, pk = _turning_points(t, y)
    if tk.size < 4:
        raise FitError(
            f"too few cycles: found {tk.size} turning point(s) of the swing above the noise; "
            f"need at least 4 (two full swings)"
        )
    if method == "small_amplitude":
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
            method=method,
            amplitude_range=(float(used.max()), float(used.min())),
            turning_points=pd.DataFrame({"t": tk, "angle": pk, "amplitude": amps}),
        )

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
        method=method,
        amplitude_range=(float(amps.max()), float(amps.min())),
        turning_points=pd.DataFrame({"t": tk, "angle": pk, "amplitude": amps}),
        dropped=dropped,
    )


def identify_pendulum_damping(
    recording: Any,
    m2: float,
    l2: float,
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


# ================================================== prediction metrics (model verification)

__all__ += ["fit_percent", "peak_error", "prediction_metrics", "compare_modes"]

#: Channels a prediction is compared on, with their units.
_CHANNEL_UNITS = {"theta1": "rad", "theta2": "rad", "theta1_dot": "rad/s",
                  "theta2_dot": "rad/s", "u": "V"}


def _pair(y: Any, y_hat: Any) -> tuple[np.ndarray, np.ndarray]:
    y = np.asarray(y, dtype=np.float64)
    y_hat = np.asarray(y_hat, dtype=np.float64)
    if y.ndim != 1 or y.shape != y_hat.shape:
        raise FitError(f"measured and predicted signals must be 1-D of the same length, got "
                       f"shapes {y.shape} and {y_hat.shape}")
    if y.size < 2:
        raise FitError(f"need at least 2 samples to compare, got {y.size}")
    if not (np.isfinite(y).all() and np.isfinite(y_hat).all()):
        raise FitError("measured or predicted signal contains NaN or infinite values")
    return y, y_hat


def fit_percent(y: Any, y_hat: Any) -> float:
    """Normalized-RMSE fit of a prediction, in percent (the ``compare`` measure of MATLAB).

    ``fit = 100 (1 - ||y - y_hat|| / ||y - mean(y)||)`` with the Euclidean norm over the
    samples: 100 % is a perfect prediction, 0 % is no better than the measured mean, and it is
    negative (without bound) for a prediction worse than the mean (e.g. out of phase).

    Parameters
    ----------
    y, y_hat : array_like, shape (n,)
        Measured and predicted signal, same unit, same time stamps.

    Returns
    -------
    float
        Percent.

    Raises
    ------
    FitError
        Different shapes, non-finite values, or a constant measured signal (the fit is then
        undefined: nothing varies to be predicted).
    """
    y, y_hat = _pair(y, y_hat)
    spread = float(np.linalg.norm(y - y.mean()))
    if spread == 0.0:
        raise FitError("constant measured signal: the NRMSE fit is undefined (nothing varies)")
    return 100.0 * (1.0 - float(np.linalg.norm(y - y_hat)) / spread)


def peak_error(y: Any, y_hat: Any) -> float:
    """Largest absolute prediction error ``max |y - y_hat|``, in the unit of ``y``."""
    y, y_hat = _pair(y, y_hat)
    return float(np.max(np.abs(y - y_hat)))


def prediction_metrics(recording: Any, prediction: Any, channels: Sequence[str] | None = None
                       ) -> pd.DataFrame:
    """Fit metrics of a prediction per channel, as a table of plain numbers.

    Parameters
    ----------
    recording : labkit.data.Recording
        The measurement.
    prediction : pandas.DataFrame
        The prediction at the recording's time stamps (e.g.
        :func:`labkit.simulate.predict_recording`), with the same column names.
    channels : sequence of str, optional
        Channels to compare (default: the angles and rates present in both; channels whose
        measurement is constant, such as the arm angle with the arm held, are left out).

    Returns
    -------
    pandas.DataFrame
        One row per channel (index ``channel``): ``fit_percent`` (:func:`fit_percent`, %),
        ``peak_error`` and ``rms_error`` (unit of the channel), ``range`` (peak-to-peak of the
        measurement: a fit % on a signal of a few encoder counts means little) and ``unit``.

    Raises
    ------
    FitError
        Time stamps that differ, a missing or unknown channel, or a constant channel asked
        for explicitly.
    """
    frame = getattr(recording, "frame", None)
    if frame is None:
        raise FitError(f"recording must be a labkit.data.Recording, got {type(recording).__name__}")
    if not isinstance(prediction, pd.DataFrame) or "t" not in prediction.columns:
        raise FitError("prediction must be a DataFrame with a 't' column (predict_recording)")
    t, tp = frame["t"].to_numpy(), prediction["t"].to_numpy()
    if t.shape != tp.shape or not np.allclose(t, tp, rtol=0.0, atol=1e-9 * max(1.0, abs(t[-1]))):
        raise FitError("the prediction is not at the recording's time stamps (use "
                       "predict_recording, which aligns them)")
    if channels is None:
        channels = [c for c in ("theta1", "theta2", "theta1_dot", "theta2_dot")
                    if c in frame.columns and c in prediction.columns and np.ptp(frame[c]) > 0]
    rows = []
    for c in channels:
        if c not in _CHANNEL_UNITS:
            raise FitError(f"unknown channel {c!r}; channels are {', '.join(_CHANNEL_UNITS)}")
        if c not in frame.columns or c not in prediction.columns:
            raise FitError(f"channel {c!r} is missing from the recording or the prediction")
        y, yh = frame[c].to_numpy(), prediction[c].to_numpy()
        rows.append({"channel": c, "fit_percent": fit_percent(y, yh),
                     "peak_error": peak_error(y, yh),
                     "rms_error": float(np.sqrt(np.mean((y - yh) ** 2))),
                     "range": float(np.ptp(y)), "unit": _CHANNEL_UNITS[c]})
    return pd.DataFrame(rows).set_index("channel")


def compare_modes(t: Any, signals: dict, *, t_start: float = 0.0, min_cycles: float = 1.5
                  ) -> pd.DataFrame:
    """Frequency and decay rate of the dominant mode of several signals (measured, predicted).

    Each signal is fitted by :func:`fit_damped_oscillation` (handout eq. (21) plus an offset)
    from ``t_start`` on: the pendulum angle of a free response shows the pendulum mode, the arm
    angle with ``Kp1`` on the arm mode. A signal that does not oscillate (the fit raises
    :class:`FitError`) gets NaN and the reason in ``note``.

    Parameters
    ----------
    t : array_like, shape (n,)
        Time stamps, s.
    signals : dict of str to array_like
        Label (e.g. ``"measured"``, ``"linear"``, ``"nonlinear"``) to signal, shape (n,).
    t_start : float, optional
        Fit only ``t >= t_start``, s (e.g. after a release transient).
    min_cycles : float, optional
        Passed to :func:`fit_damped_oscillation`.

    Returns
    -------
    pandas.DataFrame
        One row per label: ``omega_d`` (rad/s), ``omega_d_std``, ``sigma`` (1/s, decay rate,
        ERRATA item 5), ``sigma_std``, ``omega_n`` (rad/s), ``note``.
    """
    t = np.asarray(t, dtype=np.float64)
    keep = t >= t_start
    rows = []
    for label, y in signals.items():
        y = np.asarray(y, dtype=np.float64)
        if y.shape != t.shape:
            raise FitError(f"signal {label!r} has shape {y.shape}, t has {t.shape}")
        row = {"label": label, "omega_d": math.nan, "omega_d_std": math.nan, "sigma": math.nan,
               "sigma_std": math.nan, "omega_n": math.nan, "note": ""}
        try:
            fit = fit_damped_oscillation(t[keep], y[keep], min_cycles=min_cycles,
                                         allow_growth=True)
        except FitError as exc:
            row["note"] = str(exc).split(":")[0]
        else:
            row.update(omega_d=fit.omega_d.n, omega_d_std=fit.omega_d.s, sigma=fit.sigma.n,
                       sigma_std=fit.sigma.s, omega_n=fit.omega_n.n)
        rows.append(row)
    return pd.DataFrame(rows).set_index("label")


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
        n = float(getattr(v, "nominal_value", v))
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

    from . import derivation

    sol = derivation.identification_solution()
    w = sol["symbols"]
    s = derivation.symbols()
    args = (w.omega_a, w.omega_b, w.sigma_a, w.sigma_b, s.Kp, s.m0, s.r0, s.l1)
    # the decay rates obey the same ratio as the squared frequencies: sigma_a/sigma_b = J_b/J_a
    m1_sigma = sol["m1"].subs({w.omega_a: sp.sqrt(w.sigma_a), w.omega_b: sp.sqrt(w.sigma_b)})
    return tuple(sp.lambdify(args, e, modules="math")
                 for e in (sol["m1"], sol["Km"], sol["b1"], m1_sigma))


__all__ += ["TwoMassClosedForm", "two_mass_closed_form"]

"""The damped-oscillation fit and the logarithmic decrement (handout eq. (20)-(21)).

One job: frequency and decay rate of one recorded decay. :func:`fit_damped_oscillation` fits
``A exp(-sigma t) cos(omega_d t + phase) + offset`` by nonlinear least squares (matrix-pencil
start, analytic Jacobian; every parameter a correlated ufloat) and refuses, with a
:class:`~labkit.fitting.FitError` naming the reason, data the model does not explain.
:func:`log_decrement` is the by-hand method, for comparison; it refuses what the fit refuses.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from numbers import Real
from typing import Any

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy import optimize
from uncertainties import UFloat, covariance_matrix, umath

from ._common import (
    FitError,
    _as_series,
    _check_clipping,
    _check_min_cycles,
    _correlated,
    _covariance,
    _crossings,
    _hysteresis_band,
    _noise_scale,
    _number,
    _quantum,
    _show,
    _times,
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
    if isinstance(p, str | bytes) or np.size(p) != 5 or np.ndim(p) != 1:
        raise FitError(f"p must be the 5 numbers (omega, sigma, a, b, c), got {_show(p)}")
    p = [_number(f"p[{i}]", v, "a finite number") for i, v in enumerate(p)]
    return _jacobian(p, _times(tau, "tau"))


def _jacobian(p: Sequence[float], tau: np.ndarray) -> np.ndarray:
    """:func:`damped_oscillation_jacobian` on checked arguments (the fit's inner loop)."""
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
    explained : float
        Fraction of the signal's variance the model explains, ``1 - rss / sum((y - mean)^2)``
        (1 is perfect). A large-amplitude pendulum or a two-mode record explains less.
    band_snr : float
        How far the fitted oscillation stands above the noise of the same spectrum: its energy
        over the residual's energy (at least the quantization noise's) in the band
        ``|omega - omega_d| <= max(2 sigma, 4 * 2 pi / T)`` around its own frequency.
        The fit is refused below :func:`required_band_snr` (see :func:`fit_damped_oscillation`).
    noise_floor : float
        The data's own noise level, units of ``y``: the white-noise part estimated from second
        differences, combined with the quantization step ``q / sqrt(12)``.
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
    explained: float = math.nan
    band_snr: float = math.nan
    noise_floor: float = math.nan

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
        jac=lambda p: _jacobian(p, tau),
        method="lm",
        x_scale="jac",
    )
    p = res.x.copy()
    if p[0] < 0:  # cos(-w t) = cos(w t), sin(-w t) = -sin(w t)
        p[0], p[3] = -p[0], -p[3]
    jac = _jacobian(p, tau)
    rss = float(np.sum((_model(p, tau) - y) ** 2))
    return p, jac, rss, t_ref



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
        Also data the model does not explain beyond noise of their own spectrum: the fitted
        oscillation must carry at least :func:`required_band_snr` times the residual's energy
        (and the quantization noise's) in its own frequency band (:attr:`OscillationFit.
        band_snr`); white noise, random walks and filtered noise stay far below it, every decay
        of this lab far above (tests/test_fitting_noise.py). A record of a large-amplitude
        pendulum or of two modes is refused by the same rule: use :func:`pendulum_damping`.
        Times as datetime64/timedelta64 or beyond 1e7 s, ``|y| > 1e12`` (a unit slip) and a
        ``t`` so far from 0 that the amplitude at ``t = 0`` is meaningless are refused too.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 5, 1001)
    >>> y = 0.5 * np.exp(-0.4 * t) * np.cos(6.0 * t + 0.2) + 0.01
    >>> fit = fit_damped_oscillation(t, y)
    >>> round(fit.omega_d.n, 6), round(fit.sigma.n, 6)
    (6.0, 0.4)
    """
    with np.errstate(over="ignore", invalid="ignore", divide="ignore", under="ignore"):
        # noise can drive the trial parameters to overflow; the checks below judge the result
        return _fit_damped_oscillation(t, y, min_cycles=min_cycles, noise_std=noise_std,
                                       allow_growth=allow_growth)


def _fit_damped_oscillation(t: Any, y: Any, *, min_cycles: float, noise_std: float | None,
                            allow_growth: bool) -> OscillationFit:
    """:func:`fit_damped_oscillation` without the floating-point error state."""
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

    # --- does the model explain the signal beyond noise of the same spectrum? -------------
    nyquist = math.pi / float(np.median(np.diff(t)))
    if not omega < nyquist:
        raise FitError(
            f"not an oscillation the samples can show: the fit found omega_d = {omega:.4g} "
            f"rad/s, above the Nyquist frequency {nyquist:.4g} rad/s of the sampling; noise "
            f"looks like this"
        )
    explained, band_snr, floor = _adequacy(t, y, p, t_ref)
    need = required_band_snr(cycles)
    if not band_snr >= need:
        raise FitError(
            f"not a damped oscillation the data support: the fitted one (omega_d = {omega:.4g} "
            f"rad/s over {cycles:.1f} periods) carries {band_snr:.3g} times the residual's energy "
            f"near its own frequency, below the {need:.3g} that noise of the record's own "
            f"spectrum cannot reach (the model explains {100 * explained:.1f} % of the signal; "
            f"noise floor {floor:.3g}); noise, a drift, a record of several modes or a "
            f"large-amplitude pendulum (use pendulum_damping) looks like this"
        )
    if abs(sigma * t_ref) > 100.0:
        raise FitError(
            f"t runs from {float(t[0]):.6g} s to {float(t[-1]):.6g} s, far from t = 0 for a decay "
            f"rate of {sigma:.3g} 1/s: the amplitude at t = 0 would be exp({sigma * t_ref:.3g}) "
            f"times the one in the record (the fit reports amplitude and phase at t = 0); pass "
            f"times from the record's start, t - t[0]"
        )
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
        explained=explained,
        band_snr=band_snr,
        noise_floor=floor,
    )


#: In-band signal-to-residual energy ratio a fit needs (see :func:`required_band_snr`)
BAND_SNR_MIN = 10.0
#: below this many periods the requirement grows as (BAND_SNR_CYCLES / cycles)**4
BAND_SNR_CYCLES = 4.0


def required_band_snr(cycles: float) -> float:
    """The in-band SNR (:attr:`OscillationFit.band_snr`) a fit over ``cycles`` periods needs.

    ``BAND_SNR_MIN = 10`` for records of at least 4 periods, ``10 (4 / cycles)**4`` for shorter
    ones. Why it grows: coloured noise (a random walk, filtered noise) has its power at the
    lowest frequencies, where a record holds only a few periods and a damped cosine can take
    most of the energy of the few spectral bins there; the noise of such a spectrum then
    reaches an in-band SNR of 5-25, while any real decay of this lab reaches 160 or more. The
    constants are set by the Monte-Carlo tests in ``tests/test_fitting_noise.py`` (no fit of
    white noise, random walks or filtered noise accepted in 1000 tries each, every bundled decay
    accepted), with a margin of about 2 to 4 on either side.

    Parameters
    ----------
    cycles : float
        Damped periods spanned by the record.

    Returns
    -------
    float
        The ratio needed (dimensionless).
    """
    c = max(float(cycles), 1e-9)
    return BAND_SNR_MIN * max(1.0, (BAND_SNR_CYCLES / c) ** 4)


def _adequacy(t: np.ndarray, y: np.ndarray, p: np.ndarray, t_ref: float
              ) -> tuple[float, float, float]:
    """(explained fraction, in-band SNR, noise floor) of the fit ``p`` (centred time).

    The in-band SNR compares the fitted oscillation (without its offset) with the residual in
    the band ``|omega - omega_d| <= max(2 sigma, 4 * 2 pi / T)`` of their periodograms; the
    residual's part is at least what the quantization step ``q`` alone would put there
    (white, ``q^2 / 12`` per sample). The samples are taken as uniform (the fits' records are).
    """
    tau = t - t_ref
    fitted = _model(p, tau)
    resid = y - fitted
    osc = fitted - p[4]
    n = y.size
    tss = float(np.sum((y - y.mean()) ** 2))
    explained = 1.0 - float(resid @ resid) / tss if tss > 0 else 0.0
    span = float(t[-1] - t[0])
    w = 2.0 * math.pi * np.fft.rfftfreq(n, span / (n - 1))
    half = max(2.0 * abs(float(p[1])), 4.0 * 2.0 * math.pi / span)
    band = np.abs(w - float(p[0])) <= half
    p_osc = float(np.sum(np.abs(np.fft.rfft(osc)[band]) ** 2))
    p_res = float(np.sum(np.abs(np.fft.rfft(resid - resid.mean())[band]) ** 2))
    q = _quantum(y)
    p_quant = n * q * q / 12.0 * band.sum()  # white noise of variance q^2/12: n var per bin
    floor = math.hypot(_noise_scale(y), q / math.sqrt(12.0))
    denom = max(p_res, p_quant)
    if not band.any() or not math.isfinite(p_osc):
        return explained, 0.0, floor  # a frequency outside the record's band holds nothing
    snr = p_osc / denom if denom > 0 else math.inf
    return explained, snr, floor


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
        On invalid input, or whenever :func:`fit_damped_oscillation` refuses the record (white
        or coloured noise, a growing or clipped oscillation, fewer than 2 periods: the message
        says which), or fewer than two complete cycles of peaks above the noise.
    """
    t, y = _as_series(t, y)
    try:  # refuse what the fit refuses: noise, growth, clipping, too few cycles
        fit_damped_oscillation(t, y, min_cycles=2.0)
    except FitError as exc:
        raise FitError(f"log decrement refused, as the fit of the same record: {exc}") from None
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

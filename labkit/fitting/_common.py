"""Shared parts of the fitting package: its error, its input checks and its statistics helpers.

One job: validate what the public fitting functions are given (arrays, times, units) and hold
the small numerical helpers every fit uses (noise floor, crossings, covariance from a Jacobian).
"""

from __future__ import annotations

import datetime
import math
import warnings
from numbers import Real
from typing import Any

import numpy as np
from uncertainties import correlated_values, ufloat

G_STANDARD = 9.81  # m/s^2, the default of PendulumParams.g

#: Plausible magnitudes of a benchtop rig, for the unit-slip guards: any arm or pendulum length
#: in m, any mass in kg (the QUBE-Servo 2 arm is 0.085 m, its pendulum 0.024 kg: docs/sources.md)
LENGTH_MAX = 2.0  # m
MASS_MAX = 5.0  # kg
Y_MAX = 1e12  # largest |signal| accepted (rad, V or counts); 1e200 overflows the squares
T_MAX = 1e7  # s (about 4 months): a larger "time" is a time stamp or in ns


class FitError(ValueError):
    """A fit or an identification cannot be done on the given data; the message says why."""


FitError.__module__ = "labkit.fitting"  # where users import it from


# =============================================================================== input checks


def _as_series(t: Any, y: Any, what: str = "y") -> tuple[np.ndarray, np.ndarray]:
    """Validated float64 copies of ``t`` and ``y`` (1-D, same length, finite, t increasing,
    t in seconds as numbers, y of a physical magnitude)."""
    _check_time_type(t)
    for name, v in (("t", t), (what, y)):
        if v is None or isinstance(v, str | bytes | dict):
            raise FitError(f"{name} must be a 1-D numeric array, got {type(v).__name__}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", np.exceptions.ComplexWarning)
            t = np.asarray(t, dtype=np.float64)
            y = np.asarray(y, dtype=np.float64)
    except (TypeError, ValueError, OverflowError, np.exceptions.ComplexWarning) as exc:
        raise FitError(f"t and {what} must be real numeric arrays: {exc}") from None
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
    big = float(np.max(np.abs(y)))
    if big > Y_MAX:
        raise FitError(
            f"{what} reaches {big:.3g}: beyond any physical signal in SI units (an angle in rad, "
            f"a voltage in V, even encoder counts stay below {Y_MAX:.0e}); it looks scaled or in "
            f"the wrong unit: convert it to rad (or V) first"
        )
    if float(np.max(np.abs(t))) > T_MAX:
        raise FitError(
            f"t reaches {float(np.max(np.abs(t))):.3g}: not a time in seconds (a lab record "
            f"lasts minutes); is it in ns or a time stamp? Pass seconds from the record's start"
        )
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



# ============================================================== covariance and ufloats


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


def _check_time_type(t: Any) -> None:
    """Refuse times given as datetime64/timedelta64 (or Python datetimes): their numbers are
    nanoseconds or dates, not the seconds every fit assumes."""
    kind = getattr(getattr(t, "dtype", None), "kind", None)
    first = None
    if kind is None and isinstance(t, list | tuple) and t:
        first = t[0]
        kind = getattr(getattr(first, "dtype", None), "kind", None)
    if kind in ("m", "M") or isinstance(first, datetime.timedelta | datetime.datetime):
        what = "time stamps (datetime64)" if kind == "M" or isinstance(
            first, datetime.datetime) else "durations (timedelta64)"
        raise FitError(
            f"t is given as {what}: fits need seconds as plain numbers (read as numbers a "
            f"timedelta64 counts nanoseconds); convert first, e.g. "
            f"(t - t[0]) / np.timedelta64(1, 's')"
        )


def _times(t: Any, name: str = "t") -> np.ndarray:
    """Times in s as a finite float64 array (any shape), or a FitError naming ``name``."""
    _check_time_type(t)
    if t is None or isinstance(t, str | bytes | dict):
        raise FitError(f"{name} must be numeric times in s, got {type(t).__name__}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", np.exceptions.ComplexWarning)
            out = np.asarray(t, dtype=np.float64)
    except (TypeError, ValueError, OverflowError, np.exceptions.ComplexWarning) as exc:
        raise FitError(f"{name} must be real numeric times in s: {exc}") from None
    if not np.isfinite(out).all():
        raise FitError(f"{name} contains NaN or infinite values")
    return out


def _number(name: str, value: Any, rule: str) -> float:
    """``value`` as a float, or a FitError naming ``name`` and what it must be."""
    if isinstance(value, bool) or value is None or isinstance(value, str | bytes):
        raise FitError(f"{name} must be {rule}, got {_show(value)}")
    try:
        out = float(getattr(value, "nominal_value", value))
    except (TypeError, ValueError, OverflowError):
        raise FitError(f"{name} must be {rule}, got {_show(value)}") from None
    if not math.isfinite(out):
        raise FitError(f"{name} must be {rule}, got {out!r}")
    return out


def _keyword(name: str) -> str:
    """The argument's own name in a labelled name: "rec[0]: m0" -> "m0", "l1 (arm)" -> "l1"."""
    return name.rsplit(": ", 1)[-1].split(" (")[0]


def _length(name: str, value: Any, *, allow_zero: bool = False) -> float:
    """A length in m (> 0, or >= 0), refused with the likely unit when it cannot be metres."""
    v = _number(name, value, f"a finite length {'>=' if allow_zero else '>'} 0 in m")
    if v < 0 or (v == 0 and not allow_zero):
        raise FitError(f"{name} must be a length {'>=' if allow_zero else '>'} 0 m, got {v!r}")
    if v > LENGTH_MAX:
        unit = "mm" if v >= 20 else "cm"
        scale = 1e-3 if unit == "mm" else 1e-2
        raise FitError(
            f"{name} = {v:g} m is not a plausible length on a benchtop rig (at most "
            f"{LENGTH_MAX:g} m); lengths are in metres: if it is {v:g} {unit}, pass "
            f"{_keyword(name)}={v * scale:g}"
        )
    return v


def _mass(name: str, value: Any, *, allow_zero: bool = False) -> float:
    """A mass in kg (> 0, or >= 0), refused with the likely unit when it cannot be kilograms."""
    v = _number(name, value, f"a finite mass {'>=' if allow_zero else '>'} 0 in kg")
    if v < 0 or (v == 0 and not allow_zero):
        raise FitError(f"{name} must be a mass {'>=' if allow_zero else '>'} 0 kg, got {v!r}")
    if v > MASS_MAX:
        raise FitError(
            f"{name} = {v:g} kg is not a plausible mass on a benchtop rig (at most "
            f"{MASS_MAX:g} kg); masses are in kilograms: if it is {v:g} g, pass "
            f"{_keyword(name)}={v * 1e-3:g}"
        )
    return v


def _show(value: Any) -> str:
    """``repr`` of a value for a message, NumPy scalars shown as plain Python numbers."""
    if isinstance(value, np.generic):
        value = value.item()
    return repr(value)

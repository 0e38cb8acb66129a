"""Model verification (handout section 2.2): how well a prediction matches a recording.

The metrics part of this module: :func:`fit_percent` (normalized-RMSE fit, %), :func:`peak_error`,
:func:`prediction_metrics` (a table per channel) and :func:`compare_modes` (frequency and decay
rate of the dominant mode of measured and predicted signals, by
:func:`labkit.fitting.fit_damped_oscillation`). ``labkit.fitting`` re-exports them.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from .fitting import FitError, fit_damped_oscillation

__all__ = ["fit_percent", "peak_error", "prediction_metrics", "compare_modes"]

#: Channels a prediction is compared on, with their units.
_CHANNEL_UNITS = {"theta1": "rad", "theta2": "rad", "theta1_dot": "rad/s",
                  "theta2_dot": "rad/s", "u": "V"}


def _array(v: Any, name: str) -> np.ndarray:
    if v is None or isinstance(v, str | bytes | dict):
        raise FitError(f"{name} must be a numeric array, got {type(v).__name__}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", np.exceptions.ComplexWarning)
            return np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError, OverflowError, np.exceptions.ComplexWarning) as exc:
        raise FitError(f"{name} must be a real numeric array: {exc}") from None


def _pair(y: Any, y_hat: Any) -> tuple[np.ndarray, np.ndarray]:
    y = _array(y, "the measured signal")
    y_hat = _array(y_hat, "the predicted signal")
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
    t = _array(t, "t")
    if not isinstance(signals, dict):
        raise FitError(f"signals must be a dict of label to signal, got {type(signals).__name__}")
    if isinstance(t_start, bool) or not isinstance(t_start, int | float | np.floating | np.integer
                                                     ) or not math.isfinite(t_start):
        raise FitError(f"t_start must be a finite time in s, got {t_start!r}")
    keep = t >= t_start
    rows = []
    for label, y in signals.items():
        y = _array(y, f"signal {label!r}")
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

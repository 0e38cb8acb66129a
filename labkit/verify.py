"""Model verification, handout section 2.2: what the identified model predicts for a recording.

One job: run the identified model from a recording's initial state, in the recording's set-up
(:func:`recording_setup`) and under its input (the PD law of handout eq. (17) with the
recording's gains, or its recorded voltage), and return the prediction at the recording's time
stamps (:func:`predict_recording`); find the initial state (:func:`initial_state`, and the
shooting fit :func:`fit_initial_state`), and the documented run closest to a start a student
chose (:func:`closest_run`). The plants come from :mod:`labkit.plants` and run on
the engine (:mod:`labkit.simulate`); and measure how well a prediction matches the recording
(:func:`fit_percent`, the normalized-RMSE fit in %, :func:`peak_error`,
:func:`prediction_metrics`, a table per channel, and :func:`compare_modes`, frequency and decay
rate of the dominant mode by :func:`labkit.fitting.fit_damped_oscillation`; ``labkit.fitting``
re-exports them).

The modelled computer of :func:`predict_recording` is the rig computer's one implementation,
:func:`labkit.rig.computer.digital_loop` (labkit/rig/PROTOCOL.md section 8), the same loop
the simulated rig and the firmware emulator run.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import pandas as pd

from .fitting import FitError, fit_damped_oscillation
from .model import STATE_NAMES
from .params import PendulumParams
from .plants import configured_linear_model, configured_plant
from .rig import computer
from .rig.computer import (  # re-exported: their names before the rig computer had a home
    encoder_counts,
    rig_pd_law,
    saturate,
    velocity_filter_coefficients,
    velocity_filter_step,
)
from .simulate import DEFAULT_SUBSTEPS, _check_u_max, _check_x0, simulate_plant

__all__ = [
    "PredictionSetup",
    "recording_setup",
    "initial_state",
    "predict_recording",
    "fit_initial_state",
    "closest_run",
    "encoder_counts",
    "velocity_filter_coefficients",
    "velocity_filter_step",
    "rig_pd_law",
    "saturate",
    "fit_percent",
    "peak_error",
    "prediction_metrics",
    "compare_modes",
]


@dataclass(frozen=True)
class PredictionSetup:
    """What :func:`predict_recording` reads from a recording's metadata.

    Attributes
    ----------
    rate : float
        Sample (and controller) rate, Hz (``meta["rate"]``).
    pendulum : bool
        Pendulum attached (``meta["pendulum"]``).
    arm_held : bool
        The arm held still by hand: ``meta["experiment"] == "free_swing"``.
    m0, r0 : float
        Added mass (kg) and its radius (m); ``r0`` defaults to ``meta["l1"]`` or, without it,
        the model's ``l1`` (the arm tip) when the file does not say.
    controller : bool
        The PD law (handout eq. (17)) was running (``meta["controller"]``).
    gains : dict
        ``Kp1, Kp2`` (V/rad), ``Kd1, Kd2`` (V s/rad) from the metadata (0 when absent).
    theta2_reference : str
        ``"down"`` or ``"up"``: the zero of theta2 in the PD law.
    input : str
        ``"pd"`` (recompute the PD law from the model's state), ``"recorded"`` (replay the
        recorded ``u`` column, zero-order hold) or ``"zero"`` (controller off and ``u = 0``).
    """

    rate: float
    pendulum: bool
    arm_held: bool
    m0: float
    r0: float | None
    controller: bool
    gains: dict
    theta2_reference: str
    input: str


def _as_recording(recording):
    from .data import Recording

    if not isinstance(recording, Recording):
        raise TypeError(
            f"recording must be a labkit.data.Recording (load one with "
            f"labkit.data.load_recording), got {type(recording).__name__}"
        )
    return recording


def recording_setup(recording) -> PredictionSetup:
    """The set-up and input of a recording, as :func:`predict_recording` uses them.

    Parameters
    ----------
    recording : labkit.data.Recording

    Returns
    -------
    PredictionSetup
        The input is ``"pd"`` when the controller was on, ``"recorded"`` when it was off and
        the recorded ``u`` is not all zero (an open-loop voltage), ``"zero"`` otherwise.
    """
    rec = _as_recording(recording)
    meta = rec.meta
    controller = bool(meta.get("controller", False))
    gains = {k: float(meta.get(k, 0.0)) for k in ("Kp1", "Kp2", "Kd1", "Kd2")}
    if controller:
        kind = "pd"
    else:
        kind = "recorded" if np.any(rec.u != 0.0) else "zero"
    r0 = meta.get("r0", meta.get("l1"))
    return PredictionSetup(
        rate=float(rec.rate), pendulum=bool(rec.pendulum),
        arm_held=rec.kind == "free_swing", m0=float(meta.get("m0", 0.0)),
        r0=None if r0 is None else float(r0), controller=controller, gains=gains,
        theta2_reference=str(meta.get("theta2_reference", "down")), input=kind,
    )


def initial_state(recording, method: str = "local_fit", *, window: float = 0.05,
                  degree: int = 2) -> np.ndarray:
    """An initial state ``x0 = [theta1, theta2, theta1_dot, theta2_dot]`` for a recording.

    The recorded angles are quantized by the encoders and the recorded rates are filtered
    estimates that lag the motion (on the rig they start from the filter's rest value, 0, even
    when the arm is pushed at t = 0), so neither the first sample's angles nor its rates are
    the state at ``t0``.

    Parameters
    ----------
    recording : labkit.data.Recording
    method : {"local_fit", "first_sample"}, optional
        ``"local_fit"`` (default): each angle is fitted by a least-squares polynomial of
        ``degree`` over the first ``window`` seconds, and its value and slope at the first time
        stamp are the angle and the rate (this averages the quantization out and needs no
        velocity estimate). ``"first_sample"``: the first row as recorded (angles and filtered
        rates).
    window : float, optional
        Length of the local fit, s (default 0.05 s: 25 samples at 500 Hz). Shorter is less
        biased by the curvature of the motion, longer averages more quantization.
    degree : int, optional
        Degree of the local polynomial (default 2: constant acceleration over the window).

    Returns
    -------
    ndarray, shape (4,)
        rad and rad/s; for a recording without the pendulum ``theta2 = theta2_dot = 0``.

    Raises
    ------
    ValueError
        An unknown method, or a window holding fewer than ``degree + 2`` samples.
    """
    rec = _as_recording(recording)
    f = rec.frame
    x0 = np.zeros(4)
    if method == "first_sample":
        x0[0], x0[2] = f["theta1"].iloc[0], f["theta1_dot"].iloc[0]
        if rec.pendulum:
            x0[1], x0[3] = f["theta2"].iloc[0], f["theta2_dot"].iloc[0]
        return x0
    if method != "local_fit":
        raise ValueError(f"method must be 'local_fit' or 'first_sample', got {method!r}")
    if isinstance(degree, bool) or not isinstance(degree, int | np.integer) or degree < 1:
        raise ValueError(f"degree must be an int >= 1, got {degree!r}")
    t = f["t"].to_numpy()
    n = int(np.searchsorted(t, t[0] + window, side="right"))
    if n < degree + 2:
        raise ValueError(
            f"window = {window!r} s holds {n} sample(s) of the recording (rate {rec.rate:g} "
            f"Hz); a degree-{degree} local fit needs at least {degree + 2}: lengthen the window"
        )
    tau = t[:n] - t[0]
    for i, name in ((0, "theta1"), (1, "theta2")):
        if name not in f.columns:
            continue
        coef = np.polynomial.polynomial.polyfit(tau, f[name].to_numpy()[:n], degree)
        x0[i], x0[i + 2] = coef[0], coef[1]
    return x0


# ------------------------------------------------------------- the rig computer's loop
#
# The modelled computer of predict_recording is the rig computer's one implementation,
# labkit.rig.computer (also run by the simulated rig and the firmware emulator); its
# arithmetic is re-exported here under the names it had.


def _held_input(t_rec: np.ndarray, u_rec: np.ndarray, rate: float, steps: int) -> np.ndarray:
    """The recorded input at the loop's samples ``t_rec[0] + k / rate``, k = 0..steps,
    zero-order hold on the recording's own time stamps (V).

    Each recorded sample belongs to the loop tick nearest its time stamp (so time-stamp jitter
    below half a period changes nothing); tick ``k`` takes the last recorded value of a tick
    ``<= k``. A gap in the recording (lost frames) thus holds the input across it instead of
    shifting the rest of the record; past the end the last value holds. On a gap-free
    recording this is ``u_rec[min(k, len - 1)]``.
    """
    t_grid = t_rec[0] + np.arange(steps + 1) / rate
    idx = np.searchsorted(t_rec, t_grid + 0.5 / rate, side="left") - 1
    return u_rec[np.clip(idx, 0, u_rec.size - 1)]


def _run_linear_model(A, B, x0, steps, rate, loop):
    """Exact zero-order-hold discretization of ``x_dot = A x + B u`` run under ``loop``."""
    from scipy.linalg import expm

    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = A
    M[:n, n] = B[:, 0]
    E = expm(M / rate)
    Ad, Bd = E[:n, :n], E[:n, n]
    X = np.empty((steps + 1, n))
    U = np.empty(steps + 1)
    X[0] = x0
    for k in range(steps + 1):
        U[k] = loop(k / rate, X[k].copy())
        if k < steps:
            X[k + 1] = Ad @ X[k] + Bd * U[k]
    return X, U


def predict_recording(
    p: PendulumParams,
    recording,
    model: Literal["nonlinear", "linear"] = "nonlinear",
    *,
    x0=None,
    initial: str = "local_fit",
    input: str | None = None,
    delay: int = 0,
    velocity_filter: float | None = None,
    u_max: float | None = None,
    coulomb: tuple[float, float] = (0.0, 0.0),
    theta2_zero: float = 0.0,
    arm_held: bool | None = None,
    substeps: int = DEFAULT_SUBSTEPS,
) -> pd.DataFrame:
    """What the model predicts for a recording (handout section 2.2, model verification).

    The model starts from the recording's initial state (:func:`initial_state`) in the
    recording's set-up (pendulum attached or removed, added mass ``m0`` at ``r0``, arm held for
    a ``free_swing``; :func:`recording_setup`) and runs under the recording's input: with the
    controller on, the PD law of handout eq. (17) with the recording's gains and theta2
    reference, evaluated on the model's own state at the recording's rate and held between
    samples (zero-order hold); with it off, the recorded ``u`` column (zero-order hold).

    - ``model="nonlinear"``: the point-mass model of eq. (8)-(11) integrated by
      :func:`simulate_plant` (RK4, ``substeps`` per sample), :func:`configured_plant`;
    - ``model="linear"``: the pendulum-down linearization (the prelab's ``A, B``,
      :func:`configured_linear_model`) discretized exactly for the held input.

    Parameters
    ----------
    p : PendulumParams
        The model's parameters: the identified ones (``labkit.datasets.load_identified()``).
    recording : labkit.data.Recording
    model : {"nonlinear", "linear"}
    x0 : array_like, shape (4,), optional
        Initial state (rad, rad/s, theta2 in the recording's own zero); default from
        :func:`initial_state` with ``initial``.
    initial : {"local_fit", "first_sample", "shooting"}, optional
        How to get the initial state when ``x0`` is not given: a method of
        :func:`initial_state`, or ``"shooting"``: :func:`fit_initial_state` with this model and
        these options (the model's own motion fitted to the first 0.1 s of the angles).
    input : {"pd", "recorded", "zero"}, optional
        Override the input :func:`recording_setup` infers. ``"recorded"`` with the controller
        on replays the rig's applied voltage instead of closing the loop through the model.
    delay : int, optional
        Loop delay of the modelled computer, samples (default 0: the ideal sampled law).
    velocity_filter : float, optional
        Cut-off ``wc`` (rad/s) of a velocity estimate ``wc s / (s + wc)`` (Tustin, as on the
        rig) of the model's angles. When given, the PD law's ``Kd`` terms use it and the
        returned rate columns are that estimate (what the rig's computer would record);
        default None: the model's true rates.
    u_max : float, optional
        Saturation of the modelled output, V (the rig's amplifier: 10 V); default none.
    coulomb : (float, float), optional
        Coulomb friction torques (arm, pendulum), N m, added to the nonlinear model (see
        :func:`configured_plant`); the linear model has none (an error if nonzero).
    theta2_zero : float, optional
        Reading of the recording's theta2 when the pendulum hangs at rest, rad (default 0,
        the recording format's convention; a real encoder's zero may differ, e.g. the
        ``offset`` of :func:`labkit.fitting.pendulum_damping`). The model runs on
        ``theta2 - theta2_zero`` and the prediction is returned in the recording's zero.
    arm_held : bool, optional
        Override the set-up's ``arm_held``.
    substeps : int, optional
        RK4 sub-steps per sample for the nonlinear model.

    Returns
    -------
    pandas.DataFrame
        The recording's columns (``t, theta1, [theta2], theta1_dot, [theta2_dot], u``) at the
        recording's time stamps ``t`` (interpolated linearly if they are not uniform at
        ``rate``); ``u`` is the modelled computer output.

    Raises
    ------
    ValueError
        An unknown model or input, a bad ``x0``, ``delay`` or ``coulomb``, Coulomb friction
        with the linear model, the PD law on a recording that lacks theta2 while ``Kp2`` or
        ``Kd2`` is nonzero, or a diverging prediction.
    TypeError
        ``p`` not a PendulumParams or ``recording`` not a Recording.

    Examples
    --------
    >>> from labkit import datasets                                # doctest: +SKIP
    >>> p = datasets.load_identified().params                      # doctest: +SKIP
    >>> rec = datasets.load("free_response_small-swing_trial01.csv")  # doctest: +SKIP
    >>> pred = predict_recording(p, rec, "linear")                  # doctest: +SKIP
    """
    if not isinstance(p, PendulumParams):
        raise TypeError(f"p must be a PendulumParams, got {type(p).__name__}")
    rec = _as_recording(recording)
    if model not in ("nonlinear", "linear"):
        raise ValueError(f"model must be 'nonlinear' or 'linear' (pendulum down), got {model!r}")
    setup = recording_setup(rec)
    kind = setup.input if input is None else input
    if kind not in ("pd", "recorded", "zero"):
        raise ValueError(f"input must be 'pd', 'recorded', 'zero' or None (infer), got {input!r}")
    if isinstance(delay, bool) or not isinstance(delay, int | np.integer) or delay < 0:
        raise ValueError(f"delay must be an int >= 0 (samples), got {delay!r}")
    if velocity_filter is not None and not (
        isinstance(velocity_filter, int | float) and math.isfinite(velocity_filter)
        and velocity_filter > 0
    ):
        raise ValueError(f"velocity_filter must be None or a cut-off > 0 rad/s, got "
                         f"{velocity_filter!r}")
    u_max = None if u_max is None else _check_u_max(u_max)
    held = setup.arm_held if arm_held is None else bool(arm_held)
    if not isinstance(theta2_zero, int | float) or not math.isfinite(theta2_zero):
        raise ValueError(f"theta2_zero must be a finite angle in rad, got {theta2_zero!r}")
    if not setup.pendulum and kind == "pd" and (setup.gains["Kp2"] or setup.gains["Kd2"]):
        raise ValueError(
            "the recording has no pendulum (pendulum: false) but its PD law has Kp2 or Kd2 "
            f"nonzero ({setup.gains}); check the recording's metadata"
        )
    r0 = setup.r0 if setup.r0 is not None else p.l1
    if model == "linear":
        if any(float(c) != 0.0 for c in coulomb):
            raise ValueError("the linear model has no Coulomb friction (it cannot be "
                             "linearized): use model='nonlinear' or coulomb=(0, 0)")
    else:
        plant = configured_plant(p, pendulum=setup.pendulum, m0=setup.m0, r0=r0,
                                 arm_held=held, coulomb=coulomb)

    if x0 is None and initial == "shooting":
        x0 = fit_initial_state(p, rec, model, input=input, delay=delay,
                               velocity_filter=velocity_filter, u_max=u_max, coulomb=coulomb,
                               theta2_zero=theta2_zero, arm_held=arm_held, substeps=substeps)
    elif x0 is None:
        x0 = initial_state(rec, initial)
    x0 = _check_x0(x0, 4, batch=False).copy()
    x0[1] -= theta2_zero
    if not setup.pendulum:
        x0[1] = x0[3] = 0.0
    if held:
        x0[2] = 0.0

    rate = setup.rate
    t_rec = rec.t
    span = float(t_rec[-1] - t_rec[0])
    steps = max(1, math.ceil(span * rate - 1e-6))
    loop, rates = computer.digital_loop(
        steps=steps, rate=rate, kind=kind, gains=setup.gains,
        reference=setup.theta2_reference, u_rec=_held_input(t_rec, rec.u, rate, steps),
        delay=delay, wc=velocity_filter, u_max=u_max, x0=x0)
    if model == "linear":
        A, B = configured_linear_model(p, pendulum=setup.pendulum, m0=setup.m0, r0=r0,
                                       arm_held=held)
        X, U = _run_linear_model(A, B, x0, steps, rate, loop)
    else:
        df = simulate_plant(plant, x0, steps / rate, loop, rate=rate, substeps=substeps)
        X = df[list(STATE_NAMES)].to_numpy(copy=True)
        U = df["u"].to_numpy(copy=True)
    if velocity_filter is not None:
        X[:, 2:] = rates
    X[:, 1] += theta2_zero
    t_grid = t_rec[0] + np.arange(steps + 1) / rate
    uniform = t_grid.size >= t_rec.size and np.allclose(
        t_grid[: t_rec.size], t_rec, rtol=0.0, atol=1e-9 * max(1.0, abs(t_rec[-1])))
    data = {"t": t_rec}
    cols = (("theta1", 0), ("theta2", 1), ("theta1_dot", 2), ("theta2_dot", 3))
    for name, i in cols:
        if name in rec.frame.columns:
            data[name] = X[: t_rec.size, i] if uniform else np.interp(t_rec, t_grid, X[:, i])
    data["u"] = U[: t_rec.size] if uniform else np.interp(t_rec, t_grid, U)
    return pd.DataFrame({k: data[k] for k in rec.frame.columns})


def fit_initial_state(p: PendulumParams, recording, model: str = "nonlinear", *,
                      window: float = 0.1, **options: Any) -> np.ndarray:
    """The initial state whose prediction best fits the start of a recording (shooting).

    Starting from the local fit of :func:`initial_state`, the four components of ``x0`` are
    adjusted by least squares (``scipy.optimize.least_squares``) so that
    :func:`predict_recording` with ``model`` and ``options`` matches the recorded angles over
    the first ``window`` seconds. The model's own motion bridges the quantization that biases a
    local polynomial when an angle moves by only a few encoder counts in the window (the arm
    at the release of a small swing); MATLAB's ``compare`` estimates its initial conditions
    the same way.

    Parameters
    ----------
    p : PendulumParams
    recording : labkit.data.Recording
    model : {"nonlinear", "linear"}
    window : float, optional
        Length of the start fitted, s (default 0.1 s).
    **options
        Passed to :func:`predict_recording` (``coulomb``, ``delay``, ...), except ``x0`` and
        ``initial``.

    Returns
    -------
    ndarray, shape (4,)
        rad and rad/s, theta2 in the recording's own zero (as ``x0`` of
        :func:`predict_recording`).

    Raises
    ------
    ValueError
        A window of fewer than 5 samples, or ``x0``/``initial`` among the options.
    """
    from scipy.optimize import least_squares

    from .data import Recording

    rec = _as_recording(recording)
    if "x0" in options or "initial" in options:
        raise ValueError("fit_initial_state finds x0 itself: do not pass x0 or initial")
    t = rec.t
    n = int(np.searchsorted(t, t[0] + window, side="right"))
    if n < 5:
        raise ValueError(f"window = {window!r} s holds {n} sample(s) of the recording; the "
                         "shooting fit needs at least 5: lengthen the window")
    start = Recording(rec.frame.iloc[:n], rec.meta)
    angles = ["theta1", "theta2"] if rec.pendulum else ["theta1"]
    held = recording_setup(rec).arm_held if options.get("arm_held") is None else bool(
        options["arm_held"])
    if held:
        angles = ["theta2"]
    free = [i for i in range(4) if ("theta1" in angles or i % 2 == 1)
            and ("theta2" in angles or i % 2 == 0)]
    x_start = initial_state(rec)
    y = start.frame[angles].to_numpy()
    step = 2.0 * math.pi / 2048

    def resid(q):
        x0 = x_start.copy()
        x0[free] = q
        pred = predict_recording(p, start, model, x0=x0, **options)
        return ((pred[angles].to_numpy() - y) / step).ravel()

    scale = np.where(np.arange(4) < 2, step, 0.1)[free]
    sol = least_squares(resid, x_start[free], x_scale=scale, method="lm")
    x0 = x_start.copy()
    x0[free] = sol.x
    return x0


def closest_run(runs: Sequence[Any], x0, Kp1: float = 0.0) -> Any:
    """The documented run whose gain and start are closest to a start a student chose.

    For comparing a simulation from ``x0`` with a recording when no run from exactly that
    start can be captured (no rig of one's own): the runs with the gain nearest ``Kp1`` (the
    controller off or on, eq. (17)), and among them the one whose documented start is nearest
    ``x0`` (Euclidean distance of the states, rad and rad/s; a start of one or two angles is
    padded with zeros: released at rest). Ties go to the first run.

    Parameters
    ----------
    runs : sequence
        Objects with ``start`` (``theta1``, ``(theta1, theta2)`` or a full state) and ``Kp1``
        (V/rad), e.g. :func:`labkit.datasets.captures` of the verification group.
    x0 : array_like, shape (4,)
        The chosen start ``[theta1, theta2, theta1_dot, theta2_dot]``, rad and rad/s.
    Kp1 : float, optional
        The chosen arm gain, V/rad (default 0: controller off).

    Returns
    -------
    object
        One element of ``runs``.

    Raises
    ------
    ValueError
        No runs, a run without ``start``/``Kp1`` or with more than four start values, or a
        bad ``x0`` or ``Kp1``.
    """
    from . import validate

    x0 = validate.real_array(x0, "x0", shape=(4,), unit="rad and rad/s")
    kp1 = validate.real(Kp1, "Kp1", unit="V/rad")
    runs = list(runs)
    if not runs:
        raise ValueError("closest_run needs at least one run to choose from, got none")
    starts, gains = [], []
    for i, run in enumerate(runs):
        if not hasattr(run, "start") or not hasattr(run, "Kp1"):
            raise ValueError(f"run {i} has no start and Kp1 (a labkit.datasets.Capture has "
                             f"both), got {type(run).__name__}")
        s = validate.real_array(np.atleast_1d(run.start), f"run {i}'s start",
                                unit="rad and rad/s")
        if s.ndim != 1 or s.size > 4:
            raise ValueError(f"run {i}'s start must be at most 4 values (theta1, theta2, "
                             f"theta1_dot, theta2_dot), got {run.start!r}")
        starts.append(np.pad(s, (0, 4 - s.size)))
        gains.append(validate.real(run.Kp1, f"run {i}'s Kp1", unit="V/rad"))
    gap = np.abs(np.array(gains) - kp1)
    near = np.flatnonzero(gap == gap.min())
    dist = np.linalg.norm(np.array(starts)[near] - x0, axis=1)
    return runs[int(near[np.argmin(dist)])]


# ------------------------------------------------------------------ fit metrics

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

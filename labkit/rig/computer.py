"""The rig computer's loop, written once (one job: what the rig's computer does each tick).

Each tick of the loop (labkit/rig/PROTOCOL.md section 8):

1. read the encoders: ``counts = floor((angle + jitter) / step + 0.5)``, the measured angle is
   ``step * counts`` (:func:`encoder_counts`);
2. filter the velocities: the estimate ``wc s / (s + wc)`` of each measured angle, Tustin
   (:func:`velocity_filter_coefficients`, :func:`filter_rates`);
3. compute the output: the PD law of handout eq. (17) on the wrapped deviation with the
   controller on (:func:`pd_law`), or the open-loop voltage ``u_ff`` with it off - never their
   sum;
4. clamp it (:func:`saturate`) and put it into the delay line: what leaves the line (``delay``
   ticks later) is applied (:func:`output`).

:func:`step` is steps 2-4 in one call; the simulated rig (:mod:`labkit.rig.sim`) and the
firmware emulator (:class:`labkit.rig.emulator.Firmware`, which puts its trips between steps 2
and 3) both run it, and :func:`digital_loop` is the modelled computer of model verification
(``labkit.simulate.predict_recording``). The state of the loop is a plain immutable value,
:class:`LoopState`; each function returns the next one.

Any number of angles: the state is ``[angles..., rates...]`` (the handout's pendulum has
``theta1, theta2``; the double pendulum of handout section 4 has three angles), the gains are
``[Kp..., Kd...]`` in the same order (eq. (17): ``Kp1, Kp2, Kd1, Kd2``), and each angle is
either used as measured (``reference`` None: the arm) or as its deviation from a reference
wrapped to (-pi, pi] (the pendulum, from hanging ``0`` or upright ``pi``).

Scalar pure-Python code on purpose: it runs once per sample inside a Python controller, where
a compiled call would cost more than it saves. Units: rad, rad/s, s, V.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

__all__ = [
    "LoopState",
    "Tick",
    "encoder_counts",
    "velocity_filter_coefficients",
    "velocity_filter_step",
    "filter_rates",
    "wrapped_deviation",
    "pd_law",
    "rig_pd_law",
    "references",
    "saturate",
    "settled",
    "output",
    "step",
    "digital_loop",
]

_TWO_PI = 2.0 * math.pi


class LoopState(NamedTuple):
    """What the rig's computer remembers between ticks.

    Attributes
    ----------
    angles : tuple of float
        The previous measured angles, rad (the velocity filter's last input).
    rates : tuple of float
        The velocity estimates, rad/s.
    pending : tuple of float
        Outputs computed but not yet applied, oldest first, V (length: the loop delay).
    """

    angles: tuple[float, ...]
    rates: tuple[float, ...]
    pending: tuple[float, ...]


class Tick(NamedTuple):
    """The result of one :func:`step`.

    Attributes
    ----------
    state : LoopState
        The loop's state after this tick.
    requested : float
        The output asked for (PD law or open-loop voltage) before the clamp, V.
    command : float
        After the clamp: what entered the delay line, V.
    applied : float
        What leaves the delay line and is applied from now to the next tick, V.
    """

    state: LoopState
    requested: float
    command: float
    applied: float


def encoder_counts(angle: float, step: float, jitter: float = 0.0) -> int:
    """What an incremental encoder reads: ``floor((angle + jitter) / step + 0.5)`` counts.

    Parameters
    ----------
    angle : float
        True angle, rad (from the encoder's zero).
    step : float
        One count, rad (``2 pi / counts_per_rev``).
    jitter : float, optional
        Sensor jitter added before quantization, rad.

    Returns
    -------
    int
        Counts; ``step * counts`` is the measured angle in rad.
    """
    return math.floor((angle + jitter) / step + 0.5)


def velocity_filter_coefficients(wc: float, rate: float) -> tuple[float, float]:
    """Tustin discretization of the velocity estimate ``wc s / (s + wc)`` at ``rate``.

    Parameters
    ----------
    wc : float
        Cut-off, rad/s (the rig's: :data:`labkit.rig.spec.VELOCITY_CUTOFF`).
    rate : float
        Sample rate, Hz.

    Returns
    -------
    (a, b) : (float, float)
        ``v[k] = a v[k-1] + b (y[k] - y[k-1])`` (:func:`velocity_filter_step`), ``a``
        dimensionless, ``b`` in 1/s.
    """
    return (2.0 - wc / rate) / (2.0 + wc / rate), 2.0 * wc / (2.0 + wc / rate)


def velocity_filter_step(coefficients: tuple[float, float], v, y, y_prev):
    """One step of the filtered derivative: ``a v + b (y - y_prev)`` (rad/s).

    Works on floats or arrays alike (elementwise).

    Parameters
    ----------
    coefficients : (float, float)
        ``(a, b)`` of :func:`velocity_filter_coefficients`.
    v : float or ndarray
        Previous estimate, rad/s.
    y, y_prev : float or ndarray
        Present and previous measured angle, rad.
    """
    a, b = coefficients
    return a * v + b * (y - y_prev)


def filter_rates(coefficients: tuple[float, float], state: LoopState,
                 angles: Sequence[float]) -> LoopState:
    """Step 2 of the loop: the velocity estimates updated with new measured angles.

    Parameters
    ----------
    coefficients : (float, float)
        ``(a, b)`` of :func:`velocity_filter_coefficients`.
    state : LoopState
        The loop's state before this tick.
    angles : sequence of float
        The angles measured now, rad (one per angle of ``state``).

    Returns
    -------
    LoopState
        ``angles`` and the new rates (rad/s); ``pending`` unchanged.
    """
    a, b = coefficients
    rates = tuple(a * v + b * (y - yp)
                  for v, y, yp in zip(state.rates, angles, state.angles, strict=True))
    return LoopState(tuple(angles), rates, state.pending)


def wrapped_deviation(angle: float, reference: float) -> float:
    """``angle - reference`` wrapped to (-pi, pi], rad (the formula of
    :func:`labkit.model.wrap_angle`)."""
    return math.pi - (math.pi - (angle - reference)) % _TWO_PI


def references(theta2_reference: str) -> tuple[float | None, float]:
    """The per-angle references of the handout's pendulum for :func:`pd_law`.

    Parameters
    ----------
    theta2_reference : {"down", "up"}
        Zero of theta2 in the PD law: hanging (0) or upright (pi).

    Returns
    -------
    (None, float)
        theta1 as measured; theta2 from 0 or pi, wrapped.
    """
    if theta2_reference not in ("down", "up"):
        raise ValueError(f"theta2_reference must be 'down' or 'up', got {theta2_reference!r}")
    return (None, math.pi if theta2_reference == "up" else 0.0)


def pd_law(gains: Sequence[float], angles: Sequence[float], rates: Sequence[float],
           refs: Sequence[float | None]) -> float:
    """The rig computer's PD law, handout eq. (17), over any number of angles, in V.

    ``u = -(sum_i Kp_i e_i + sum_i Kd_i rate_i)`` with ``e_i`` the angle as measured
    (reference None) or its deviation from the reference wrapped to (-pi, pi].

    Parameters
    ----------
    gains : sequence of float
        ``(Kp_1..Kp_n, Kd_1..Kd_n)``, V/rad and V s/rad (eq. (17): ``Kp1, Kp2, Kd1, Kd2``).
    angles : sequence of float
        Measured angles, rad (theta2 = 0 hanging, handout eq. (3)).
    rates : sequence of float
        Velocity estimates, rad/s.
    refs : sequence of float or None
        Per angle: None (used as measured) or the reference angle, rad.

    Returns
    -------
    float
        The requested output, V (before the clamp).
    """
    n = len(angles)
    total = 0.0
    for i in range(n):
        ref = refs[i]
        e = angles[i] if ref is None else math.pi - (math.pi - (angles[i] - ref)) % _TWO_PI
        total = total + gains[i] * e if i else gains[i] * e
    for i in range(n):
        total = total + gains[n + i] * rates[i]
    return -total


def rig_pd_law(gains, theta1: float, theta2: float, theta1_dot: float, theta2_dot: float,
               reference: str = "down") -> float:
    """The handout pendulum's PD law, handout eq. (17), in V.

    ``u = -(Kp1 theta1 + Kp2 phi + Kd1 theta1_dot + Kd2 theta2_dot)`` with ``phi`` the
    pendulum angle from the reference, wrapped to (-pi, pi]: ``phi = wrap(theta2)`` for
    ``"down"`` (hanging) and ``wrap(theta2 - pi)`` for ``"up"`` (upright), as in
    labkit/rig/PROTOCOL.md section 8 (:func:`pd_law` with two angles).

    Parameters
    ----------
    gains : sequence of 4 float
        ``(Kp1, Kp2, Kd1, Kd2)`` in V/rad, V/rad, V s/rad, V s/rad.
    theta1, theta2 : float
        Measured angles, rad (theta2 = 0 hanging, handout eq. (3)).
    theta1_dot, theta2_dot : float
        Velocity estimates, rad/s.
    reference : {"down", "up"}
        Zero of theta2 in the law.

    Returns
    -------
    float
        The requested output, V (before the clamp).
    """
    return pd_law(gains, (theta1, theta2), (theta1_dot, theta2_dot), references(reference))


def saturate(u: float, limit: float) -> float:
    """``u`` clipped to ``[-limit, limit]`` (V)."""
    return min(max(u, -limit), limit)


def settled(angles: Sequence[float], command: float, delay: int) -> LoopState:
    """The loop held still at ``angles`` before a release: rates 0, the delay line full of
    the output computed there (V).

    Parameters
    ----------
    angles : sequence of float
        The measured angles, rad.
    command : float
        The clamped output computed from them at rest, V.
    delay : int
        Loop delay, ticks (>= 0).
    """
    return LoopState(tuple(angles), (0.0,) * len(angles), (command,) * int(delay))


def output(state: LoopState, requested: float, clamp: float) -> Tick:
    """Steps 3-4 of the loop: clamp ``requested`` (V) and pass it through the delay line.

    Parameters
    ----------
    state : LoopState
        The state after :func:`filter_rates`.
    requested : float
        The PD law's output or the open-loop voltage, V.
    clamp : float
        Output clamp ``|u| <= clamp``, V (``math.inf``: none).

    Returns
    -------
    Tick
    """
    command = min(max(requested, -clamp), clamp)
    pending = state.pending
    if pending:
        applied = pending[0]
        pending = pending[1:] + (command,)
    else:
        applied = command
    return Tick(LoopState(state.angles, state.rates, pending), requested, command, applied)


def step(coefficients: tuple[float, float] | None, state: LoopState, angles: Sequence[float], *,
         gains: Sequence[float] | None, refs: Sequence[float | None], u_open: float = 0.0,
         clamp: float = math.inf, rates: Sequence[float] | None = None) -> Tick:
    """One tick of the rig's computer after the encoders are read (steps 2-4).

    Parameters
    ----------
    coefficients : (float, float) or None
        The velocity filter's (:func:`velocity_filter_coefficients`); None: no filter, the
        ``rates`` given are used (a modelled computer that knows the true rates).
    state : LoopState
        The state before this tick.
    angles : sequence of float
        The measured angles, rad.
    gains : sequence of float or None
        The PD law's gains ``(Kp..., Kd...)`` with the controller on; None: controller off.
    refs : sequence of float or None
        Per angle, the PD law's reference (:func:`pd_law`).
    u_open : float, optional
        The open-loop output with the controller off, V.
    clamp : float, optional
        Output clamp, V.
    rates : sequence of float, optional
        With ``coefficients`` None: the rates the law uses, rad/s.

    Returns
    -------
    Tick
    """
    if coefficients is not None:
        state = filter_rates(coefficients, state, angles)
    else:
        state = LoopState(tuple(angles), tuple(rates), state.pending)
    if gains is not None:
        requested = pd_law(gains, state.angles, state.rates, refs)
    else:
        requested = u_open
    return output(state, requested, clamp)


def digital_loop(*, steps: int, rate: float, kind: str, gains: dict[str, float],
                 reference: str, u_rec: np.ndarray | None, delay: int, wc: float | None,
                 u_max: float | None, x0) -> tuple[Callable[[float, np.ndarray], float],
                                                   np.ndarray]:
    """The rig computer's loop on a model's state, as a controller for ``simulate_plant``.

    The modelled computer of model verification (handout section 2.2): no quantization, the
    velocity filter ``wc s / (s + wc)`` of the model's angles (or its true rates when ``wc``
    is None), the PD law of handout eq. (17) or a replayed input, the clamp and the delay
    line; held at ``x0`` at rest before the release (the line holds that output). It gives
    the same numbers as ``labkit.simulate._DigitalLoop``, which it is meant to replace.

    Parameters
    ----------
    steps : int
        Samples after the first (the controller is called ``steps + 1`` times).
    rate : float
        Loop rate, Hz.
    kind : {"pd", "recorded", "zero"}
        The PD law, the recorded input ``u_rec[k]`` (V, held past its end) or 0 V.
    gains : dict
        ``Kp1, Kp2, Kd1, Kd2``, V/rad and V s/rad.
    reference : {"down", "up"}
        Zero of theta2 in the PD law.
    u_rec : ndarray or None
        The input replayed with ``kind="recorded"``, V per sample.
    delay : int
        Loop delay, samples.
    wc : float or None
        Velocity filter cut-off, rad/s; None: the model's true rates.
    u_max : float or None
        Output clamp, V; None: none.
    x0 : array_like, shape (4,)
        The state held before the release (rad, rad/s).

    Returns
    -------
    controller : callable
        ``controller(t, x) -> u`` (V), called once per sample.
    rates : ndarray, shape (steps + 1, 2)
        Filled with the rates the law used at each sample, rad/s.
    """
    kp = tuple(float(gains[k]) for k in ("Kp1", "Kp2", "Kd1", "Kd2"))
    refs = references(reference)
    clamp = math.inf if u_max is None else float(u_max)
    coef = velocity_filter_coefficients(wc, rate) if wc is not None else None
    rates_out = np.empty((steps + 1, 2))
    x0 = np.asarray(x0, dtype=float)
    k = 0

    def command(angles, rates) -> float:
        if kind == "pd":
            return pd_law(kp, angles, rates, refs)
        if kind == "recorded":
            return float(u_rec[min(k, u_rec.size - 1)])
        return 0.0

    held = (float(x0[0]), float(x0[1]))
    state = settled(held, saturate(command(held, (0.0, 0.0)), clamp), delay)

    def controller(t: float, x: np.ndarray) -> float:
        nonlocal state, k
        angles = (float(x[0]), float(x[1]))
        if coef is not None:
            state = filter_rates(coef, state, angles)
        else:
            state = LoopState(angles, (float(x[2]), float(x[3])), state.pending)
        rates_out[k] = state.rates
        tick = output(state, command(state.angles, state.rates), clamp)
        state = tick.state
        k += 1
        return tick.applied

    return controller, rates_out

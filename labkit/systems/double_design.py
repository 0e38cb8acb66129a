"""The double rotary pendulum's design: gains for six states and why they are hard to get.

One job: what designing for the double pendulum (:mod:`labkit.systems.double`) adds to the
generic design - pole placement and LQR for the six states with the double's gentle default
weights (through :func:`labkit.design.place` and :func:`labkit.design.lqr`, on the
voltage-input linearization, so a gain is what the rig computer takes), why pole placement is
hard here (:func:`conditioning`), the initial states of a tilt of the two links
(:func:`tilted_state`) and the voltage a gain asks for at release (:func:`initial_voltage`).
It computes, never simulates.

Evaluating a design is the generic closed loop's job, with ``system=DOUBLE``
(:data:`labkit.systems.double.DOUBLE`): :func:`labkit.closedloop.run` (one sampled, saturated
run), :func:`labkit.closedloop.recovered` (balanced again?),
:func:`labkit.closedloop.evaluate`, :func:`labkit.closedloop.region_of_attraction` (e.g.
``grid={"theta2": phi2, "theta3": phi3}``), :func:`labkit.closedloop.max_tilt` and
:func:`labkit.closedloop.robustness`.

Gains are voltage gains ``K`` (V/rad, V s/rad) in the order of
:data:`labkit.systems.double.GAIN_NAMES` for ``u = -K deviation(x)`` (handout eq. (26)-(27)
extended: ``K_tau = Km K``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import design
from ..params import DoublePendulumParams, PendulumParams
from . import double

__all__ = [
    "DEFAULT_Q",
    "DEFAULT_R",
    "lqr",
    "place",
    "Conditioning",
    "conditioning",
    "initial_voltage",
    "tilted_state",
]

#: Default LQR state weight (1/rad^2 on the angles, none on the rates) and input weight (1/V^2):
#: a gentle design that keeps the peak voltage from a 3 degree tilt of both links within the
#: serial rig's 5 V default (notebook 04 shows the trade-off).
DEFAULT_Q = np.diag([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
DEFAULT_R = 10.0


def _params(p: Any) -> DoublePendulumParams:
    if not isinstance(p, DoublePendulumParams):
        raise TypeError(f"p must be a DoublePendulumParams, got {type(p).__name__}")
    return p


def lqr(p: DoublePendulumParams, Q=None, R=None, *, about: str = "up-up") -> design.LqrResult:
    """LQR gain for the double pendulum about an equilibrium, voltage input.

    Minimizes ``integral(x^T Q x + R u^2) dt`` on ``linearize(p, about, input="voltage")``
    (:func:`labkit.design.lqr`, python-control).

    Parameters
    ----------
    p : DoublePendulumParams
    Q : array_like, shape (6, 6), optional
        State weight, 1/(state unit)^2 (default :data:`DEFAULT_Q`).
    R : float, optional
        Input weight, 1/V^2 (default :data:`DEFAULT_R`).
    about : str, optional
        Equilibrium (default "up-up").

    Returns
    -------
    labkit.design.LqrResult
        ``K`` (1, 6) in V/rad and V s/rad, the closed-loop poles (1/s), the Riccati solution.
    """
    A, B = double.linearize(_params(p), about, input="voltage")
    return design.lqr(A, B, DEFAULT_Q if Q is None else Q, DEFAULT_R if R is None else R)


def place(p: DoublePendulumParams, poles, *, about: str = "up-up") -> np.ndarray:
    """Pole-placement gain (V/rad, V s/rad), shape (1, 6): :func:`labkit.design.place` on
    ``linearize(p, about, input="voltage")`` (handout eq. (28)-(29)).

    Raises
    ------
    labkit.design.PlacementError
        Wrong number of poles, poles not in conjugate pairs, or a result that misses the request
        (the message gives the controllability matrix's condition number).
    """
    A, B = double.linearize(_params(p), about, input="voltage")
    return design.place(A, B, poles)


@dataclass(frozen=True)
class Conditioning:
    """Result of :func:`conditioning`: why pole placement is harder for two links than for one.

    Attributes
    ----------
    cond_double, cond_single : float
        2-norm condition numbers of the controllability matrices ``[B, AB, ...]`` (voltage
        input, SI state units) of the double and of the single pendulum about upright.
    unstable_double, unstable_single : ndarray
        Their unstable open-loop poles, 1/s.
    gain_double, gain_single : ndarray
        Pole-placement gains, V/rad and V s/rad, for the same kind of request: every pole at
        ``-speed`` times the fastest unstable pole (a real, distinct set; see ``poles_*``).
    poles_double, poles_single : ndarray
        The requests used, 1/s.
    volts_per_degree_double, volts_per_degree_single : float
        ``|u|`` at release from a 1 degree tilt of the link(s) (the whole pendulum tilted
        rigidly), V: the gain size against the voltage limit.
    """

    cond_double: float
    cond_single: float
    unstable_double: np.ndarray
    unstable_single: np.ndarray
    gain_double: np.ndarray
    gain_single: np.ndarray
    poles_double: np.ndarray
    poles_single: np.ndarray
    volts_per_degree_double: float
    volts_per_degree_single: float


def _spread_poles(n: int, fastest: float, speed: float) -> np.ndarray:
    # n distinct real poles from -speed*fastest/3 to -speed*fastest (distinct: SciPy-safe)
    return -speed * fastest * np.linspace(1.0 / 3.0, 1.0, n)


def conditioning(p: DoublePendulumParams, single: PendulumParams | None = None, *,
                 speed: float = 1.5) -> Conditioning:
    """Compare the double pendulum's pole-placement problem with the single pendulum's.

    Parameters
    ----------
    p : DoublePendulumParams
    single : PendulumParams, optional
        The single pendulum to compare with (default ``p.single()``: the arm and first link).
    speed : float, optional
        The requested poles lie between ``-speed/3`` and ``-speed`` times the fastest unstable
        open-loop pole (default 1.5), distinct and real.

    Returns
    -------
    Conditioning
    """
    from ..model import linearize as linearize_single

    p = _params(p)
    single = p.single() if single is None else single
    A2, B2 = double.linearize(p, "up-up", input="voltage")
    A1, B1 = linearize_single(single, "up", input="voltage")
    out = {}
    for tag, A, B, x1 in (("double", A2, B2, [0, 1.0, 0, 0, 0, 0]),
                          ("single", A1, B1, [0, 1.0, 0, 0])):
        ol = np.linalg.eigvals(A)
        unstable = np.sort(ol.real[ol.real > 1e-9])
        poles = _spread_poles(A.shape[0], float(unstable.max()), speed)
        K = design.place(A, B, poles)[0]
        out[f"cond_{tag}"] = design.controllability(A, B).cond
        out[f"unstable_{tag}"] = unstable
        out[f"gain_{tag}"] = K
        out[f"poles_{tag}"] = poles
        out[f"volts_per_degree_{tag}"] = abs(float(K @ np.asarray(x1))) * math.pi / 180
    return Conditioning(**out)


def tilted_state(phi2: float, phi3: float = 0.0, about: str = "up-up") -> np.ndarray:
    """The state at rest with the first link tilted by ``phi2`` and the second by ``phi3``
    relative to it (rad), arm at 0: ``equilibrium(about) + [0, phi2, phi3, 0, 0, 0]``. Both
    links tilted by the same angle from vertical is ``phi3 = 0``."""
    x = double.equilibrium(about)
    x[1] += phi2
    x[2] += phi3
    return x


def initial_voltage(K, phi2: float, phi3: float = 0.0) -> float:
    """``|u|`` at release from rest at the tilts ``phi2, phi3`` (rad), V: ``|Kp2 phi2 + Kp3
    phi3|``."""
    K = double.feedback(K).K
    return abs(float(K[1] * phi2 + K[2] * phi3))


#: Where the evaluation functions this module had before issue 13 live now (the generic closed
#: loop with ``system=DOUBLE``); their old names raise an AttributeError that says so.
_MOVED = {
    "RECOVERY_TOL": "labkit.closedloop.RECOVERY_TOL",
    "run": "labkit.closedloop.run(p, K, x0, input='voltage', system=DOUBLE)",
    "recovered": "labkit.closedloop.recovered(x, system=DOUBLE)",
    "RegionOfAttraction": "labkit.closedloop.RegionOfAttraction",
    "region_of_attraction": ("labkit.closedloop.region_of_attraction(p, K, input='voltage', "
                             "grid={'theta2': phi2, 'theta3': phi3}, system=DOUBLE)"),
    "Robustness": "labkit.closedloop.Robustness",
    "robustness": ("labkit.closedloop.robustness(p, K, uncertainty, input='voltage', "
                   "tilt=..., system=DOUBLE)"),
}


def __getattr__(name: str):
    if name in _MOVED:
        raise AttributeError(f"labkit.systems.double_design.{name} moved to the generic closed "
                             f"loop: use {_MOVED[name]} (DOUBLE from labkit.systems.double)")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

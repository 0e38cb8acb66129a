"""Balancing the double rotary pendulum: design, conditioning and closed-loop evaluation.

One job: turn the double pendulum's model (:mod:`labkit.systems.double`) into gains and say how
well they work - pole placement and LQR for the six states (through :func:`labkit.design.place`
and :func:`labkit.design.lqr`, on the voltage-input linearization, so a gain is what the rig
computer takes), why pole placement is hard here (:func:`conditioning`), sampled and saturated
nonlinear closed-loop runs on the engine (:func:`run`), a region-of-attraction map over the two
initial tilts (:func:`region_of_attraction`) and a Monte Carlo robustness check
(:func:`robustness`). It computes, never plots.

Until the generic closed-loop evaluation (``labkit.closedloop``) takes a system, the two
evaluation functions here are the double pendulum's; they call only the engine
(:func:`labkit.simulate.simulate_plant`, :func:`labkit.simulate.simulate_batch`).

Gains are voltage gains ``K`` (V/rad, V s/rad) in the order of
:data:`labkit.systems.double.GAIN_NAMES` for ``u = -K deviation(x)`` (handout eq. (26)-(27)
extended: ``K_tau = Km K``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from .. import design
from ..params import DoublePendulumParams, PendulumParams
from ..simulate import LinearFeedback, Plant, simulate_batch, simulate_plant
from . import double

__all__ = [
    "DEFAULT_Q",
    "DEFAULT_R",
    "RECOVERY_TOL",
    "lqr",
    "place",
    "Conditioning",
    "conditioning",
    "initial_voltage",
    "tilted_state",
    "run",
    "recovered",
    "RegionOfAttraction",
    "region_of_attraction",
    "Robustness",
    "robustness",
]

#: Default LQR state weight (1/rad^2 on the angles, none on the rates) and input weight (1/V^2):
#: a gentle design that keeps the peak voltage from a 3 degree tilt of both links within the
#: serial rig's 5 V default (notebook 04 shows the trade-off).
DEFAULT_Q = np.diag([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
DEFAULT_R = 10.0

#: When a run counts as balanced: both links never beyond ``fall`` (rad) from upright, and at
#: the end both within ``phi`` (rad) and every rate within ``rates`` (rad/s). The single
#: pendulum's tolerances (:data:`labkit.design.RECOVERY_TOL`).
RECOVERY_TOL = dict(design.RECOVERY_TOL)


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


def _plant(p_or_plant: Any) -> Plant:
    if isinstance(p_or_plant, Plant):
        if p_or_plant.state_names != double.STATE_NAMES:
            raise ValueError(f"the plant's states {p_or_plant.state_names} are not the double "
                             f"pendulum's {double.STATE_NAMES}")
        return p_or_plant
    return double.plant(_params(p_or_plant))


def _fb(K, about: str) -> LinearFeedback:
    return K if isinstance(K, LinearFeedback) else double.feedback(K, about)


def run(p_or_plant, K, x0, t_final: float = 5.0, *, about: str = "up-up",
        rate: float = design.RIG_RATE, u_max: float | None = design.RIG_U_MAX) -> pd.DataFrame:
    """One sampled (zero-order hold), saturated closed-loop run on the engine.

    Parameters
    ----------
    p_or_plant : DoublePendulumParams or Plant
        The point-mass model, or any double-pendulum plant (e.g. the simulated rig's
        :func:`labkit.systems.double_rig.true_plant`).
    K : array_like (6,), dict or LinearFeedback
        Voltage gains (V/rad, V s/rad).
    x0 : array_like, shape (6,)
        Initial state (raw angles; see :func:`tilted_state`).
    t_final : float, optional
        s (default 5).
    about : str, optional
        Equilibrium the law acts about (default "up-up").
    rate : float, optional
        Controller rate, Hz (default the rig's 500).
    u_max : float or None, optional
        Clamp, V (default the sim rig's 10 V).

    Returns
    -------
    pandas.DataFrame
        ``t`` and the six states and ``u`` (V), one row per sample.
    """
    return simulate_plant(_plant(p_or_plant), x0, t_final, _fb(K, about), rate=rate,
                          u_max=u_max)


def recovered(x, about: str = "up-up") -> np.ndarray:
    """Whether runs balanced (:data:`RECOVERY_TOL`).

    Parameters
    ----------
    x : ndarray, shape (m, 6) or (n, m, 6)
        States of one run or of a batch over time (NaN/inf for a diverged run).

    Returns
    -------
    bool or ndarray of bool, shape () or (n,)
    """
    x = np.asarray(x, dtype=float)
    with np.errstate(invalid="ignore"):
        dev = double.deviation(np.nan_to_num(x, nan=np.inf, posinf=np.inf, neginf=-np.inf),
                               about)
        finite = np.isfinite(x).all(axis=(-1, -2))
        upright = np.abs(dev[..., 1:3]).max(axis=(-1, -2)) < RECOVERY_TOL["fall"]
        end = dev[..., -1, :]
        settled = (np.abs(end[..., 1:3]).max(axis=-1) < RECOVERY_TOL["phi"]) & (
            np.abs(end[..., 3:]).max(axis=-1) < RECOVERY_TOL["rates"])
    return finite & upright & settled


@dataclass(frozen=True)
class RegionOfAttraction:
    """Result of :func:`region_of_attraction`.

    Attributes
    ----------
    phi2, phi3 : ndarray
        Initial tilts of the first link and of the second relative to it, rad (from rest, arm
        at 0).
    recovered : ndarray of bool, shape (len(phi3), len(phi2))
        ``recovered[j, i]``: the run from ``tilted_state(phi2[i], phi3[j])`` balanced.
    peak_voltage : ndarray, shape (len(phi3), len(phi2))
        Largest ``|u|`` of each run, V.
    t_final, rate, u_max : float
    """

    phi2: np.ndarray
    phi3: np.ndarray
    recovered: np.ndarray
    peak_voltage: np.ndarray
    t_final: float
    rate: float
    u_max: float

    @property
    def fraction(self) -> float:
        """Fraction of the grid recovered."""
        return float(np.mean(self.recovered))

    def max_tilt(self, direction: tuple[float, float] = (1.0, 0.0)) -> float:
        """Largest ``s`` (rad) such that every grid node on the line ``s' * direction`` with
        ``|s'| <= s`` recovers (both signs), ``direction`` scaled to a largest component of 1;
        ``(1, 0)``: both links tilted alike from vertical, ``(1, 1)``: the second link tilted
        twice as far. 0 when the line's first nodes beside upright fail.
        """
        d = np.asarray(direction, dtype=float)
        if d.shape != (2,) or not np.isfinite(d).all() or not np.abs(d).max() > 0:
            raise ValueError(f"direction must be two finite numbers, not both 0; got {direction!r}")
        d = d / np.abs(d).max()
        P3, P2 = np.meshgrid(self.phi3, self.phi2, indexing="ij")
        scale = max(np.abs(self.phi2).max(), np.abs(self.phi3).max(), 1e-12)
        off_line = np.abs(P2 * d[1] - P3 * d[0]) > 1e-9 * scale
        s = (P2 * d[0] + P3 * d[1]) / float(d @ d)
        on = ~off_line & (np.abs(s) > 1e-12 * scale)
        reach, ok = np.abs(s[on]), self.recovered[on]
        first_fail = reach[~ok].min() if (~ok).any() else np.inf
        inside = reach[reach < first_fail * (1 - 1e-9)]
        return float(inside.max()) if inside.size else 0.0


def region_of_attraction(p_or_plant, K, *, phi2=None, phi3=None, t_final: float = 5.0,
                         about: str = "up-up", rate: float = design.RIG_RATE,
                         u_max: float = design.RIG_U_MAX) -> RegionOfAttraction:
    """Map which initial tilts of the two links the design balances (nonlinear, sampled,
    saturated; one compiled batch on the engine, :func:`labkit.simulate.simulate_batch`).

    Parameters
    ----------
    p_or_plant : DoublePendulumParams or Plant
    K : array_like (6,), dict or LinearFeedback
        Voltage gains.
    phi2, phi3 : array_like, optional
        Initial tilts, rad, increasing (default 41 values over +-10 degrees each).
    t_final : float, optional
        Run length, s (default 5: the gentle default design settles in about 4 s).
    about, rate, u_max
        As for :func:`run`.

    Returns
    -------
    RegionOfAttraction
    """
    span = math.radians(10.0)
    phi2 = np.linspace(-span, span, 41) if phi2 is None else np.asarray(phi2, dtype=float)
    phi3 = np.linspace(-span, span, 41) if phi3 is None else np.asarray(phi3, dtype=float)
    for name, a in (("phi2", phi2), ("phi3", phi3)):
        if a.ndim != 1 or a.size == 0 or not np.isfinite(a).all() or np.any(np.diff(a) <= 0):
            raise ValueError(f"{name} must be a non-empty increasing 1-D sequence of finite "
                             f"tilts in rad, got {a!r}")
    if isinstance(u_max, bool) or not (isinstance(u_max, int | float) and u_max > 0):
        raise ValueError(f"u_max must be a number > 0 V, got {u_max!r}")
    P3, P2 = np.meshgrid(phi3, phi2, indexing="ij")
    x0s = np.zeros((P2.size, 6))
    x0s[:] = double.equilibrium(about)
    x0s[:, 1] += P2.ravel()
    x0s[:, 2] += P3.ravel()
    every = max(1, round(rate / 100.0))
    res = simulate_batch(_plant(p_or_plant), x0s, t_final, _fb(K, about), rate=rate,
                         u_max=u_max, every=every)
    ok = recovered(res.x, about).reshape(P2.shape)
    peak = np.abs(res.u).max(axis=1).reshape(P2.shape)
    return RegionOfAttraction(phi2, phi3, ok, peak, float(t_final), float(rate), float(u_max))


@dataclass(frozen=True)
class Robustness:
    """Result of :func:`robustness`.

    Attributes
    ----------
    names : tuple of str
        The varied parameters.
    samples : ndarray, shape (n, len(names))
        Their values, SI units.
    stable : ndarray of bool, shape (n,)
        Linear closed loop ``A - B K`` of the sample stable.
    balanced : ndarray of bool, shape (n,)
        The nonlinear, sampled, saturated run from the tilt balanced.
    worst_pole : ndarray, shape (n,)
        Largest real part of the sample's closed-loop poles, 1/s.
    """

    names: tuple[str, ...]
    samples: np.ndarray
    stable: np.ndarray
    balanced: np.ndarray
    worst_pole: np.ndarray

    @property
    def fraction_balanced(self) -> float:
        """Fraction of samples that balanced."""
        return float(np.mean(self.balanced))


def robustness(p: DoublePendulumParams, K, uncertainty: dict[str, float], *, n: int = 100,
               seed: int = 0, tilt: float = math.radians(2.5), t_final: float = 5.0,
               rate: float = design.RIG_RATE, u_max: float = design.RIG_U_MAX) -> Robustness:
    """Monte Carlo over the model's uncertainty: does the fixed gain still balance?

    Each sample draws every parameter of ``uncertainty`` from a normal distribution (mean the
    value in ``p``, the given standard deviation; a sample with a non-physical value is drawn
    again), checks the linear closed loop and runs the nonlinear model from both links tilted
    by ``tilt`` (``tilted_state(tilt, 0)``).

    Parameters
    ----------
    p : DoublePendulumParams
        The nominal (identified) model.
    K : array_like (6,) or dict
        Voltage gains designed on ``p``.
    uncertainty : dict
        Field name -> standard deviation in the field's SI unit, e.g. ``{"m1": 0.002}``.
    n : int, optional
        Number of samples (default 100).
    seed : int, optional
        Seed of the generator (default 0: the same samples every run).
    tilt, t_final, rate, u_max
        Initial tilt (rad), run length (s), rate (Hz), clamp (V).

    Returns
    -------
    Robustness
    """
    p = _params(p)
    unknown = sorted(set(uncertainty) - set(p.to_dict()))
    if unknown:
        raise ValueError(f"unknown parameter(s) {unknown} in uncertainty; the fields are "
                         f"{', '.join(p.to_dict())}")
    for k, v in uncertainty.items():
        if isinstance(v, bool) or not isinstance(v, int | float) or not v >= 0:
            raise ValueError(f"uncertainty[{k!r}] must be a standard deviation >= 0 (SI), "
                             f"got {v!r}")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"n must be an int >= 1, got {n!r}")
    fb = double.feedback(K)
    names = tuple(uncertainty)
    rng = np.random.default_rng(seed)
    samples, stable, balanced, worst = [], [], [], []
    x0 = tilted_state(tilt, 0.0)
    while len(samples) < n:
        draw = {k: p.to_dict()[k] + uncertainty[k] * rng.standard_normal() for k in names}
        try:
            q = p.with_(**draw)
        except ValueError:
            continue  # a non-physical draw (negative mass or damping): draw again
        A, B = double.linearize(q, "up-up", input="voltage")
        w = float(np.max(np.linalg.eigvals(A - B @ fb.K[None, :]).real))
        try:
            df = simulate_plant(double.plant(q), x0, t_final, fb, rate=rate, u_max=u_max)
            ok = bool(recovered(df[list(double.STATE_NAMES)].to_numpy()))
        except ValueError:  # diverged
            ok = False
        samples.append([draw[k] for k in names])
        stable.append(w < 0)
        balanced.append(ok)
        worst.append(w)
    return Robustness(names, np.array(samples), np.array(stable), np.array(balanced),
                      np.array(worst))

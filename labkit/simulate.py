"""Fixed-step simulation of a plant under a sampled (digital) controller.

One engine, :func:`simulate_plant`, integrates any plant given as a dynamics function with a
controller that is evaluated at a fixed ``rate`` and held constant between samples
(zero-order hold), as on the rig's computer. Between two samples the plant is integrated with
``substeps`` classical Runge-Kutta (RK4) steps. :func:`simulate` (the handout's point-mass
model) and the simulated rig (:mod:`labkit.rig.sim`, its own "true" plant) both run on it,
and so can later plants such as the double pendulum.

Conventions
-----------
- State ``x = [theta1, theta2, theta1_dot, theta2_dot]`` in rad and rad/s, ``theta2 = 0``
  hanging and ``pi`` upright (handout eq. (3)); other plants name their own states.
- The controller's output is the computer output ``u`` in volts; the point-mass plant turns
  it into the motor torque ``tau = Km * u`` (handout section 2, eq. (17)).
- A *callable* controller ``controller(t, x) -> u`` receives the raw state ``x`` (a copy;
  ``theta2`` as integrated, not wrapped). A controller for the upright has to form the
  deviation ``phi = theta2 - pi`` itself, wrapped to (-pi, pi] with
  :func:`labkit.model.wrap_angle` - or use :class:`LinearFeedback`, which does exactly that.
- ``u_max`` saturates the output: ``u`` is clipped to ``[-u_max, u_max]`` before it is
  applied, and the output columns hold the applied (clipped) value.

Speed
-----
A :class:`Plant` carries a compiled right-hand side (decorate it with :data:`plant_rhs`, a
numba ``cfunc``); the whole sample loop then runs compiled and takes the right-hand side as a
function pointer, so the loops are compiled once for all plants and cached on disk
(``cache=True``): only the first call in a fresh checkout pays for compilation (a few
seconds). A Python controller is called from the compiled loop once per sample (about 2 us of
overhead a call: 10 s at 500 Hz in about 15 ms); a :class:`LinearFeedback` runs fully
compiled (about 3 ms), and batches of it are spread over the CPU cores
(:func:`simulate_batch`). A plain Python function ``f(x, u) -> x_dot`` is accepted as a plant
too (NumPy RK4; slower, handy for experiments).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numba
import numpy as np
import pandas as pd

from .model import wrap_angle
from .params import PendulumParams

__all__ = [
    "DEFAULT_SUBSTEPS",
    "STATE_NAMES",
    "COLUMNS",
    "Plant",
    "RHS_SIGNATURE",
    "plant_rhs",
    "LinearFeedback",
    "BatchResult",
    "point_mass_plant",
    "simulate_plant",
    "simulate",
    "simulate_batch",
    "wrap_angle_nb",
]

#: Default number of RK4 sub-steps per controller sample. At 500 Hz (h = 0.67 ms) the large
#: undamped swing from theta2 = 2.5 rad of ``example_params()`` stays within 1e-7 rad of a
#: tight ``solve_ivp`` reference over 5 s (RK4's error falls as h^4: 2 sub-steps give 7e-7 rad,
#: too close to the 1e-6 rad target; 4 give 2e-8 rad at a third more cost).
DEFAULT_SUBSTEPS = 3

#: State names of the rotary pendulum, in the order of ``x``.
STATE_NAMES: tuple[str, ...] = ("theta1", "theta2", "theta1_dot", "theta2_dot")

#: Columns of the DataFrame returned by :func:`simulate` (SI units, ``u`` in V).
COLUMNS: tuple[str, ...] = ("t", *STATE_NAMES, "u")

Controller = Callable[[float, np.ndarray], Any]


# ------------------------------------------------------------------------------ plants


#: numba signature of a plant's right-hand side ``rhs(x, u, params, out)``: state ``x``,
#: held input ``u``, parameter vector ``params``; ``x_dot`` is written into ``out``.
RHS_SIGNATURE = numba.types.void(
    numba.types.float64[::1], numba.types.float64, numba.types.float64[::1],
    numba.types.float64[::1],
)

#: Decorator that compiles a plant right-hand side for :class:`Plant` (a numba ``cfunc``
#: with :data:`RHS_SIGNATURE`, cached on disk). The engine's compiled loops take it as a
#: function pointer, so they are compiled (and cached) once for all plants.
plant_rhs = numba.cfunc(RHS_SIGNATURE, cache=True)


def _is_compiled(fn: Any) -> bool:
    return isinstance(fn, numba.core.ccallback.CFunc) and fn._sig == RHS_SIGNATURE


@dataclass(frozen=True, eq=False)
class Plant:
    """A plant for :func:`simulate_plant`: a compiled right-hand side and its parameters.

    Parameters
    ----------
    rhs : compiled function
        ``rhs(x, u, params, out)`` writes ``x_dot`` into ``out`` (float64 arrays of the state
        size) for the state ``x``, the held input ``u`` (float, the controller's output, V for
        the rotary pendulum) and the parameter vector ``params``. Compile it with the
        :data:`plant_rhs` decorator.
    params : array_like, shape (k,)
        Parameter vector passed to ``rhs`` (its meaning is the plant's business).
    state_names : tuple of str
        Names of the state components, used as DataFrame columns.
    name : str, optional
        What to call the plant in messages.

    Raises
    ------
    TypeError
        If ``rhs`` is not compiled with :data:`plant_rhs`.
    ValueError
        If ``params`` is not a finite 1-D vector, or ``state_names`` is empty or has duplicates.
    """

    rhs: Callable
    params: np.ndarray
    state_names: tuple[str, ...] = STATE_NAMES
    name: str = "plant"

    def __post_init__(self) -> None:
        if not _is_compiled(self.rhs):
            raise TypeError(
                f"Plant {self.name!r}: rhs must be compiled with labkit.simulate.plant_rhs "
                f"(a numba cfunc rhs(x, u, params, out)); got {self.rhs!r}. For a plain "
                "Python dynamics function f(x, u) -> x_dot pass it to simulate_plant directly."
            )
        params = np.array(self.params, dtype=np.float64)
        if params.ndim != 1 or not np.isfinite(params).all():
            raise ValueError(
                f"Plant {self.name!r}: params must be a finite 1-D vector, got {self.params!r}"
            )
        names = tuple(self.state_names)
        if not names or len(set(names)) != len(names) or "t" in names or "u" in names:
            raise ValueError(
                f"Plant {self.name!r}: state_names must be distinct, non-empty and not 't' "
                f"or 'u', got {names!r}"
            )
        object.__setattr__(self, "params", params)
        object.__setattr__(self, "state_names", names)

    @property
    def n_states(self) -> int:
        """Number of state components."""
        return len(self.state_names)

    def derivative(self, x, u: float = 0.0) -> np.ndarray:
        """``x_dot`` at one state ``x`` (shape (s,)) and input ``u``: the right-hand side called
        from Python (slow, about 10 us; for checks and plots, not for loops)."""
        x = np.ascontiguousarray(x, dtype=np.float64)
        if x.shape != (self.n_states,):
            raise ValueError(f"x must have shape ({self.n_states},), got {x.shape}")
        out = np.empty_like(x)
        _eval_rhs(self.rhs, x, float(u), self.params, out)
        return out


@plant_rhs
def _point_mass_rhs(x, u, c, out):  # pragma: no cover - compiled
    # Handout eq. (8)-(11) solved for the accelerations, exactly as model.dynamics (which is
    # the reference; tests compare the two). c = [l1^2 (m1+m2), m2 l2^2, m2 l1 l2,
    # m2 g l2, b1, b2, Km]; u in V, tau = Km u.
    a0, jp, c12, gk, b1, b2, km = c[0], c[1], c[2], c[3], c[4], c[5], c[6]
    s = math.sin(x[1])
    co = math.cos(x[1])  # LLVM merges the two calls into one sincos
    th1d = x[2]
    th2d = x[3]
    a = a0 + jp * s * s
    b = c12 * co
    k = jp * co * s
    r1 = km * u - (k * th2d * th1d + (k * th1d - c12 * th2d * s) * th2d) - b1 * th1d
    r2 = k * th1d * th1d - b2 * th2d - gk * s
    det = a * jp - b * b
    out[0] = th1d
    out[1] = th2d
    out[2] = (jp * r1 - b * r2) / det
    out[3] = (a * r2 - b * r1) / det


def point_mass_plant(p: PendulumParams) -> Plant:
    """The handout's point-mass model (eq. (8)-(11), :func:`labkit.model.dynamics`) as a
    :class:`Plant` whose input is the computer output ``u`` in V (``tau = Km * u``).

    Parameters
    ----------
    p : PendulumParams

    Returns
    -------
    Plant
    """
    if not isinstance(p, PendulumParams):
        raise TypeError(f"p must be a PendulumParams, got {type(p).__name__}")
    c = [
        p.l1**2 * (p.m1 + p.m2),
        p.m2 * p.l2**2,
        p.m2 * p.l1 * p.l2,
        p.m2 * p.g * p.l2,
        p.b1,
        p.b2,
        p.Km,
    ]
    return Plant(_point_mass_rhs, np.array(c), STATE_NAMES, "point-mass model")


# -------------------------------------------------------------------------- controllers


@dataclass(frozen=True, eq=False)
class LinearFeedback:
    """Linear state feedback ``u = -K (x - x_ref)`` with wrapped angle deviations, in volts.

    This is handout eq. (26)-(27) with the computer output as the input: for the rig's PD
    law (eq. (17)) ``K = [Kp1, Kp2, Kd1, Kd2]`` in V/rad and V s/rad. A torque gain
    ``K_tau`` designed on ``linearize(p, input="torque")`` becomes ``K_tau / Km``; a gain
    designed on ``linearize(p, input="voltage")`` is used as it is.

    Calling it (``fb(t, x)``) gives the same ``u`` as the compiled fast path that
    :func:`simulate`, :func:`simulate_plant` and :func:`simulate_batch` use for it.

    Parameters
    ----------
    K : array_like, shape (n,) or (1, n)
        Gains, V per state unit.
    about : {"up", "down"} or array_like, shape (n,)
        Reference state: ``"up"`` is ``[0, pi, 0, 0]`` (deviation ``phi = theta2 - pi``, as in
        ``linearize(p, about="up")``), ``"down"`` is all zeros; or an explicit ``x_ref``.
    wrap : sequence of int, optional
        Indices of the components whose deviation is wrapped to (-pi, pi] (default ``(1,)``:
        theta2, so a pendulum that turned over once counts as upright again). theta1 is not
        wrapped: the arm's angle is continuous on the rig.

    Attributes
    ----------
    K, x_ref : ndarray
    wrap : tuple of int
    """

    K: np.ndarray
    about: str | Sequence[float] = "up"
    wrap: tuple[int, ...] = (1,)
    x_ref: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        K = np.array(self.K, dtype=np.float64)
        if K.ndim == 2 and K.shape[0] == 1:
            K = K[0]
        if K.ndim != 1 or K.size == 0 or not np.isfinite(K).all():
            raise ValueError(
                "LinearFeedback: K must be a finite gain vector of shape (n,) or (1, n) "
                f"(V per state unit), got {self.K!r}"
            )
        n = K.size
        if isinstance(self.about, str):
            if self.about == "up" and n == 4:
                x_ref = np.array([0.0, np.pi, 0.0, 0.0])
            elif self.about == "down":
                x_ref = np.zeros(n)
            else:
                raise ValueError(
                    "LinearFeedback: about must be 'up' (theta2 = pi, 4 states), 'down' or a "
                    f"reference state of shape ({n},), got {self.about!r}"
                )
        else:
            x_ref = np.array(self.about, dtype=np.float64)
            if x_ref.shape != (n,) or not np.isfinite(x_ref).all():
                raise ValueError(
                    f"LinearFeedback: the reference state must be finite with shape ({n},) "
                    f"like K, got {self.about!r}"
                )
        wrap = tuple(int(i) for i in self.wrap)
        if any(not 0 <= i < n for i in wrap):
            raise ValueError(f"LinearFeedback: wrap indices must be in 0..{n - 1}, got {wrap}")
        K.setflags(write=False)
        x_ref.setflags(write=False)
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "x_ref", x_ref)
        object.__setattr__(self, "wrap", wrap)

    @classmethod
    def from_pd_gains(
        cls,
        Kp1: float = 0.0,
        Kp2: float = 0.0,
        Kd1: float = 0.0,
        Kd2: float = 0.0,
        *,
        reference: Literal["up", "down"] = "up",
    ) -> LinearFeedback:
        """The rig's PD law, handout eq. (17): ``u = -(Kp1 th1 + Kp2 th2 + Kd1 th1d + Kd2 th2d)``
        with ``th2`` measured from ``reference`` (wrapped). Gains in V/rad and V s/rad."""
        return cls([Kp1, Kp2, Kd1, Kd2], about=reference)

    def deviation(self, x) -> np.ndarray:
        """``x - x_ref`` with the ``wrap`` components wrapped to (-pi, pi]; shape of ``x``."""
        d = np.asarray(x, dtype=np.float64) - self.x_ref
        for i in self.wrap:
            d[..., i] = wrap_angle(d[..., i])
        return d

    def __call__(self, t: float, x) -> float | np.ndarray:
        """``u = -K deviation(x)`` in V: a float for one state, shape (n,) for a batch."""
        u = -(self.deviation(x) @ self.K)
        return float(u) if np.ndim(u) == 0 else u

    @property
    def _wrap_mask(self) -> np.ndarray:
        mask = np.zeros(self.K.size, dtype=np.bool_)
        mask[list(self.wrap)] = True
        return mask


# ----------------------------------------------------------------------- compiled kernels


@numba.njit(cache=True)
def wrap_angle_nb(a):  # pragma: no cover - compiled
    """Wrap an angle in rad to (-pi, pi]: the compiled (numba) twin of
    :func:`labkit.model.wrap_angle` for one float, the same formula bit for bit, for use inside
    other compiled functions (the simulated rig's loop, :class:`LinearFeedback`'s fast path)."""
    return math.pi - (math.pi - a) % (2.0 * math.pi)


_wrap = wrap_angle_nb


# The loops below take the plant's rhs as a function pointer (first argument ``f``), so each
# is compiled once for every plant and cached on disk. A Python controller is called from the
# compiled loop through numba's object mode and the trampoline below (about 1-2 us a call).
class _ControllerStack(threading.local):
    """The running Python controllers, one stack per thread (so a controller may itself
    simulate, and two threads simulating at once each call their own controller)."""

    def __init__(self) -> None:
        self.stack: list[Callable] = []


_ACTIVE_CONTROLLERS = _ControllerStack()


def _controller_trampoline(t, x):
    u = _ACTIVE_CONTROLLERS.stack[-1](t, x)
    if type(u) is float or type(u) is np.float64:  # the fast path; finiteness is checked later
        return u
    return _scalar_u(u, t, x)


def _batch_trampoline(t, X):
    return _ACTIVE_CONTROLLERS.stack[-1](t, X)


@numba.njit(cache=True)
def _eval_rhs(f, x, u, params, out):  # pragma: no cover - compiled
    f(x, u, params, out)


@numba.njit(cache=True)
def _rk4(f, params, x, u, h, n, w):  # pragma: no cover - compiled
    # n classical RK4 steps of size h from x, in place; w: (5, s) scratch
    s = x.shape[0]
    k1, k2, k3, k4, xt = w[0], w[1], w[2], w[3], w[4]
    for _ in range(n):
        f(x, u, params, k1)
        for i in range(s):
            xt[i] = x[i] + 0.5 * h * k1[i]
        f(xt, u, params, k2)
        for i in range(s):
            xt[i] = x[i] + 0.5 * h * k2[i]
        f(xt, u, params, k3)
        for i in range(s):
            xt[i] = x[i] + h * k3[i]
        f(xt, u, params, k4)
        for i in range(s):
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@numba.njit(cache=True)
def _linear_u(x, K, x_ref, wrap, u_max):  # pragma: no cover - compiled
    u = 0.0
    for i in range(x.shape[0]):
        d = x[i] - x_ref[i]
        if wrap[i]:
            d = _wrap(d)
        u -= K[i] * d
    return min(max(u, -u_max), u_max)


@numba.njit(cache=True)
def _run_linear(f, params, X, U, K, x_ref, wrap, u_max, h, n):  # pragma: no cover - compiled
    # the whole run under u = -K (x - x_ref): X (N+1, s) with X[0] set, U (N+1,)
    w = np.empty((5, X.shape[1]))
    last = X.shape[0] - 1
    for k in range(last + 1):
        u = _linear_u(X[k], K, x_ref, wrap, u_max)
        U[k] = u
        if k < last:
            X[k + 1, :] = X[k, :]
            _rk4(f, params, X[k + 1], u, h, n, w)


@numba.njit(cache=True)
def _run_callable(f, params, X, U, u_max, h, n, rate):  # pragma: no cover - compiled
    # the whole run under the Python controller on top of _ACTIVE_CONTROLLERS; returns the
    # first sample whose u is not finite (the run stops there), or -1
    w = np.empty((5, X.shape[1]))
    last = X.shape[0] - 1
    for k in range(last + 1):
        xk = X[k].copy()
        t = k / rate
        with numba.objmode(u="float64"):
            u = _controller_trampoline(t, xk)
        if not math.isfinite(u):
            return k
        u = min(max(u, -u_max), u_max)
        U[k] = u
        if k < last:
            X[k + 1, :] = X[k, :]
            _rk4(f, params, X[k + 1], u, h, n, w)
    return -1


@numba.njit(cache=True, parallel=True)
def _run_linear_batch(f, params, X0, K, x_ref, wrap, u_max, h, n, steps, Xout, Uout, every):
    # pragma: no cover - compiled
    # each initial state X0[i] run for `steps` samples, the runs spread over the CPU cores;
    # sample k is stored in Xout[i, j] (j counting stored samples) when k % every == 0 or
    # k == steps
    m, s = X0.shape
    for i in numba.prange(m):
        w = np.empty((5, s))
        x = X0[i].copy()
        j = 0
        for k in range(steps + 1):
            u = _linear_u(x, K, x_ref, wrap, u_max)
            if k % every == 0 or k == steps:
                Xout[i, j, :] = x
                Uout[i, j] = u
                j += 1
            if k < steps:
                _rk4(f, params, x, u, h, n, w)


@numba.njit(cache=True)
def _run_callable_batch(f, params, X0, u_max, h, n, steps, Xout, Uout, every):
    # pragma: no cover - compiled
    # all runs together under the Python batch controller on top of _ACTIVE_CONTROLLERS
    m, s = X0.shape
    X = X0.copy()
    w = np.empty((5, s))
    j = 0
    for k in range(steps + 1):
        Xk = X.copy()
        with numba.objmode(U="float64[::1]"):
            U = _batch_trampoline(k, Xk)
        for i in range(m):
            U[i] = min(max(U[i], -u_max), u_max)
        if k % every == 0 or k == steps:
            Xout[:, j, :] = X
            Uout[:, j] = U
            j += 1
        if k < steps:
            for i in range(m):
                _rk4(f, params, X[i], U[i], h, n, w)


# ----------------------------------------------------------------------- input checking


def _check_timing(t_final: float, rate: float, substeps: int) -> int:
    for name, value, unit in (("t_final", t_final, "s"), ("rate", rate, "Hz")):
        if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
            raise TypeError(f"{name} must be a number in {unit}, got {value!r}")
        if not math.isfinite(value) or value <= 0:
            raise ValueError(f"{name} must be finite and > 0 {unit}, got {float(value)!r}")
    if isinstance(substeps, bool) or not isinstance(substeps, int | np.integer) or substeps < 1:
        raise ValueError(f"substeps must be an int >= 1 (RK4 steps per sample), got {substeps!r}")
    steps = round(t_final * rate)
    if steps < 1 or abs(steps - t_final * rate) > 1e-6 * max(1.0, steps):
        raise ValueError(
            f"t_final = {float(t_final)!r} s is not a whole number of controller samples at "
            f"rate = {float(rate)!r} Hz (t_final * rate = {float(t_final * rate)!r}); use a "
            f"multiple of 1/rate = {float(1 / rate)!r} s"
        )
    return steps


def _check_u_max(u_max: float | None) -> float:
    if u_max is None:
        return math.inf
    if isinstance(u_max, bool) or not isinstance(u_max, int | float | np.floating | np.integer):
        raise TypeError(f"u_max must be None or a number in V, got {u_max!r}")
    if not u_max > 0:  # also catches NaN
        raise ValueError(f"u_max must be > 0 V (or None for no saturation), got {u_max!r}")
    return float(u_max)


def _check_x0(x0, n_states: int, batch: bool) -> np.ndarray:
    x = np.array(x0, dtype=np.float64)
    want = f"(n, {n_states})" if batch else f"({n_states},)"
    if (batch and (x.ndim != 2 or x.shape[1] != n_states or x.shape[0] == 0)) or (
        not batch and x.shape != (n_states,)
    ):
        raise ValueError(f"initial state must have shape {want}, got shape {x.shape}")
    if not np.isfinite(x).all():
        raise ValueError(f"initial state must be finite, got {x0!r}")
    return np.ascontiguousarray(x)


def _scalar_u(u: Any, t: float, x: np.ndarray) -> float:
    if not np.isfinite(x).all():
        raise ValueError(
            f"the state became non-finite at t = {t:.6g} s, x = {x!r}: the simulation "
            "diverged (an unstable closed loop or a huge input; try u_max, or check gains "
            "and units)"
        )
    if u is None:
        raise ValueError(
            f"the controller returned None at t = {t:.6g} s instead of the input u (V): "
            "does it end with `return u`?"
        )
    if type(u) is not float:
        a = np.asarray(u, dtype=np.float64)
        if a.size != 1:
            raise ValueError(
                f"the controller must return one input u (V) at t = {t:.6g} s, got an array "
                f"of shape {a.shape}"
            )
        u = float(a.reshape(()))
    if not math.isfinite(u):
        raise ValueError(f"the controller returned u = {u!r} V at t = {t:.6g} s (not finite)")
    return u


# -------------------------------------------------------------------------------- engine


def _run(plant, x0, steps, controller, rate, u_max, substeps):
    """(t, X, U) arrays of one run; X (steps+1, s), U (steps+1,)."""
    h = 1.0 / (rate * substeps)
    X = np.empty((steps + 1, x0.size))
    U = np.empty(steps + 1)
    X[0] = x0
    t = np.arange(steps + 1) / rate
    compiled = isinstance(plant, Plant)
    if controller is None:  # u = 0
        controller = (LinearFeedback(np.zeros(x0.size), about="down", wrap=()) if compiled
                      else _zero_input)
    if isinstance(controller, LinearFeedback):
        if controller.K.size != x0.size:
            raise ValueError(
                f"LinearFeedback has {controller.K.size} gains but the plant has "
                f"{x0.size} states"
            )
        if compiled:
            _run_linear(plant.rhs, plant.params, X, U, controller.K, controller.x_ref,
                        controller._wrap_mask, u_max, h, substeps)
            _check_finite(t, X)
            return t, X, U
    if not callable(controller):
        raise TypeError(
            "controller must be None, a LinearFeedback or a callable (t, x) -> u (V), "
            f"got {controller!r}"
        )
    if compiled:
        _ACTIVE_CONTROLLERS.stack.append(controller)
        try:
            bad = _run_callable(plant.rhs, plant.params, X, U, u_max, h, substeps, rate)
        finally:
            _ACTIVE_CONTROLLERS.stack.pop()
        if bad >= 0:
            _scalar_u(math.nan, bad / rate, X[bad])  # raises: diverged, or a bad controller
    else:
        for k in range(steps + 1):
            tk = k / rate
            xk = X[k].copy()
            u = min(max(_scalar_u(controller(tk, xk), tk, xk), -u_max), u_max)
            U[k] = u
            if k < steps:
                X[k + 1] = _rk4_python(plant, X[k], u, h, substeps)
    _check_finite(t, X)
    return t, X, U


def _zero_input(t: float, x: np.ndarray) -> float:
    return 0.0


def _check_finite(t, X):
    bad = ~np.isfinite(X).all(axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise ValueError(
            f"the state became non-finite at t = {t[k]:.6g} s (last finite state "
            f"{X[k - 1]!r} at t = {t[k - 1]:.6g} s): the simulation diverged (an unstable "
            "closed loop or a huge input; try u_max, or check gains and units)"
        )


def _rk4_python(f, x, u, h, n):
    x = np.array(x, dtype=np.float64)
    with np.errstate(over="ignore", invalid="ignore"):  # divergence is reported after the run
        return _rk4_python_steps(f, x, u, h, n)


def _rk4_python_steps(f, x, u, h, n):
    for _ in range(n):
        k1 = np.asarray(f(x, u), dtype=np.float64)
        if k1.shape != x.shape:
            raise ValueError(
                f"the plant function returned x_dot of shape {k1.shape} for a state of shape "
                f"{x.shape}"
            )
        k2 = f(x + 0.5 * h * k1, u)
        k3 = f(x + 0.5 * h * k2, u)
        k4 = f(x + h * k3, u)
        x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def _plant_and_names(plant, state_names, n_guess=None):
    if isinstance(plant, Plant):
        if state_names is not None and tuple(state_names) != plant.state_names:
            raise ValueError(
                f"state_names {state_names!r} differ from the plant's {plant.state_names!r}"
            )
        return plant, plant.state_names
    if isinstance(plant, PendulumParams):
        return point_mass_plant(plant), STATE_NAMES
    if not callable(plant):
        raise TypeError(
            "plant must be a Plant, a PendulumParams or a callable f(x, u) -> x_dot, "
            f"got {plant!r}"
        )
    if state_names is None:
        state_names = STATE_NAMES if n_guess == 4 else tuple(f"x{i}" for i in range(n_guess))
    return plant, tuple(state_names)


def simulate_plant(
    plant: Plant | Callable,
    x0,
    t_final: float,
    controller: Controller | LinearFeedback | None = None,
    *,
    rate: float = 500.0,
    u_max: float | None = None,
    substeps: int = DEFAULT_SUBSTEPS,
    state_names: Sequence[str] | None = None,
) -> pd.DataFrame:
    """Simulate one plant under a sampled controller with zero-order hold (the engine).

    At each sample time ``t_k = k / rate`` (``k = 0 .. N``, ``N = t_final * rate``) the
    controller gives ``u_k``, clipped to ``[-u_max, u_max]``; ``u_k`` is held while the plant
    is integrated from ``t_k`` to ``t_{k+1}`` with ``substeps`` RK4 steps. The last row's
    ``u`` is the controller's output at ``t_final`` (not applied inside the run).

    Parameters
    ----------
    plant : Plant or callable
        A :class:`Plant` (compiled, fast), or a Python function ``f(x, u) -> x_dot`` taking a
        state of shape (s,) and the input in the plant's unit.
    x0 : array_like, shape (s,)
        Initial state (SI units).
    t_final : float
        Duration, s; a whole number of samples (``t_final * rate`` an integer).
    controller : callable or LinearFeedback or None, optional
        ``controller(t, x) -> u`` with ``t`` in s and the raw state ``x`` (a copy), returning
        the input (V for the rotary pendulum); a :class:`LinearFeedback` (runs compiled);
        ``None`` for ``u = 0``. A callable may keep state (the simulated rig's digital loop
        does): it is called exactly once per sample, in time order.
    rate : float, optional
        Controller sample rate, Hz (default 500, the rig's loop rate).
    u_max : float or None, optional
        Saturation of the input, V; None (default) for none. The rig's amplifier: 10 V.
    substeps : int, optional
        RK4 steps per sample (default :data:`DEFAULT_SUBSTEPS`).
    state_names : sequence of str, optional
        Column names for a callable plant (default the rotary pendulum's for 4 states).

    Returns
    -------
    pandas.DataFrame
        Columns ``t`` (s), the state names, ``u`` (the applied input); ``N + 1`` rows.

    Raises
    ------
    ValueError
        Bad shapes, non-finite values, ``t_final`` not a multiple of ``1/rate``, a controller
        returning a non-finite or non-scalar ``u``, a diverging run (the message names the
        time).
    TypeError
        A plant or controller of the wrong kind.
    """
    x0a = np.asarray(x0, dtype=np.float64)
    plant, names = _plant_and_names(plant, state_names, x0a.size)
    x0a = _check_x0(x0, len(names), batch=False)
    steps = _check_timing(t_final, rate, substeps)
    t, X, U = _run(plant, x0a, steps, controller, float(rate), _check_u_max(u_max), int(substeps))
    data = {"t": t}
    for i, name in enumerate(names):
        data[name] = X[:, i]
    data["u"] = U
    return pd.DataFrame(data)


def simulate(
    p: PendulumParams,
    x0,
    t_final: float,
    controller: Controller | LinearFeedback | None = None,
    *,
    rate: float = 500.0,
    u_max: float | None = None,
    substeps: int = DEFAULT_SUBSTEPS,
) -> pd.DataFrame:
    """Simulate the handout's point-mass model (eq. (8)-(11)) under a sampled controller.

    The controller is evaluated at ``rate`` with zero-order hold, like the rig's digital
    controller; the plant is integrated with fixed-step RK4 sub-steps in between (see
    :func:`simulate_plant`). The input is the computer output ``u`` in V and the motor
    torque is ``tau = Km * u``.

    Parameters
    ----------
    p : PendulumParams
    x0 : array_like, shape (4,)
        ``[theta1, theta2, theta1_dot, theta2_dot]`` in rad, rad/s (``theta2 = pi`` upright).
    t_final : float
        Duration, s (a multiple of ``1/rate``).
    controller : callable or LinearFeedback or None, optional
        ``controller(t, x) -> u`` (V). It gets the **raw** state ``x``: for the upright form
        ``phi = wrap_angle(x[1] - pi)`` yourself (:func:`labkit.model.wrap_angle`), or pass
        ``LinearFeedback(K, about="up")``, which does so (and runs compiled). None: ``u = 0``.
    rate : float, optional
        Controller sample rate, Hz (default 500).
    u_max : float or None, optional
        Saturation, V (the rig: 10 V). Default None: no saturation.
    substeps : int, optional
        RK4 sub-steps per sample (default :data:`DEFAULT_SUBSTEPS` = 3: within 1e-7 rad of a
        tight reference on a 5 s large swing).

    Returns
    -------
    pandas.DataFrame
        Columns ``t, theta1, theta2, theta1_dot, theta2_dot, u`` (s, rad, rad/s, V), one row
        per sample, ``t_final * rate + 1`` rows.

    Examples
    --------
    >>> from labkit.params import example_params
    >>> df = simulate(example_params(), [0.0, 0.2, 0.0, 0.0], 1.0)
    >>> list(df.columns), len(df)
    (['t', 'theta1', 'theta2', 'theta1_dot', 'theta2_dot', 'u'], 501)
    """
    if not isinstance(p, PendulumParams):
        raise TypeError(f"p must be a PendulumParams, got {type(p).__name__}")
    return simulate_plant(
        point_mass_plant(p), x0, t_final, controller, rate=rate, u_max=u_max, substeps=substeps
    )


# --------------------------------------------------------------------------------- batch


@dataclass(frozen=True, eq=False)
class BatchResult:
    """Trajectories of :func:`simulate_batch`.

    Attributes
    ----------
    t : ndarray, shape (m,)
        Stored sample times, s.
    x : ndarray, shape (n, m, s)
        States of the ``n`` runs at those times (NaN/inf where a run diverged).
    u : ndarray, shape (n, m)
        Applied inputs (V) at those times.
    state_names : tuple of str
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    state_names: tuple[str, ...] = STATE_NAMES

    @property
    def final(self) -> np.ndarray:
        """Final states, shape (n, s)."""
        return self.x[:, -1, :]

    def frame(self, i: int) -> pd.DataFrame:
        """Run ``i`` as a DataFrame like :func:`simulate` returns."""
        data = {"t": self.t}
        for j, name in enumerate(self.state_names):
            data[name] = self.x[i, :, j]
        data["u"] = self.u[i]
        return pd.DataFrame(data)


def simulate_batch(
    p: PendulumParams | Plant,
    x0s,
    t_final: float,
    controller: Controller | LinearFeedback | None = None,
    *,
    rate: float = 500.0,
    u_max: float | None = None,
    substeps: int = DEFAULT_SUBSTEPS,
    every: int | None = 1,
) -> BatchResult:
    """Simulate many initial conditions at once (region-of-attraction maps, Monte Carlo).

    Each run is what :func:`simulate` gives for its initial state (same sampling, hold,
    saturation and RK4 sub-steps). With a :class:`LinearFeedback` the runs are compiled and
    spread over the CPU cores. A run that diverges is not an error here: its states become
    inf/NaN (check ``np.isfinite(result.final)``).

    Parameters
    ----------
    p : PendulumParams or Plant
        The point-mass model (eq. (8)-(11)), or any compiled :class:`Plant`.
    x0s : array_like, shape (n, s)
        Initial states, one per row.
    t_final : float
        Duration, s (a multiple of ``1/rate``).
    controller : LinearFeedback, callable or None
        - :class:`LinearFeedback`: ``u = -K (x - x_ref)``, run fully compiled (fast path).
          A plain gain array is refused, as by :func:`simulate`: it does not say its
          reference or its input (a torque gain ``K_tau`` is ``LinearFeedback(K_tau / Km)``).
        - a callable ``controller(t, X) -> U`` taking the raw states ``X`` of shape (n, s)
          (a copy) and returning the inputs of shape (n,) in V.
        - None: ``u = 0``.
    rate, u_max, substeps
        As for :func:`simulate`.
    every : int or None, optional
        Store every ``every``-th sample (default 1: all, plus always the last); None stores
        only the initial and the final sample, for large maps (memory is ``n * m * s * 8``
        bytes).

    Returns
    -------
    BatchResult
        ``t`` (m,), ``x`` (n, m, s), ``u`` (n, m).
    """
    if isinstance(p, PendulumParams):
        plant = point_mass_plant(p)
    elif isinstance(p, Plant):
        plant = p
    else:
        raise TypeError(f"p must be a PendulumParams or a Plant, got {type(p).__name__}")
    s = plant.n_states
    X0 = _check_x0(x0s, s, batch=True)
    steps = _check_timing(t_final, rate, substeps)
    umax = _check_u_max(u_max)
    rate = float(rate)
    if every is None:
        every = steps
    if isinstance(every, bool) or not isinstance(every, int | np.integer) or every < 1:
        raise ValueError(f"every must be an int >= 1 or None, got {every!r}")
    every = int(every)
    stored = list(range(0, steps + 1, every))
    if stored[-1] != steps:
        stored.append(steps)
    t = np.array(stored, dtype=np.float64) / rate
    h = 1.0 / (rate * substeps)
    n = X0.shape[0]
    Xout = np.empty((n, len(stored), s))
    Uout = np.empty((n, len(stored)))

    if controller is None:
        controller = LinearFeedback(np.zeros(s), about="down", wrap=())
    elif not isinstance(controller, LinearFeedback) and not callable(controller):
        raise TypeError(
            "controller must be None, a LinearFeedback or a callable (t, X) -> U (V), got "
            f"{type(controller).__name__}: a plain gain array does not say its reference or "
            "its input; wrap a voltage gain as LinearFeedback(K, about='up') (a torque gain "
            "designed on linearize(p, input='torque') as LinearFeedback(K_tau / p.Km))"
        )
    if isinstance(controller, LinearFeedback):
        if controller.K.size != s:
            raise ValueError(
                f"LinearFeedback has {controller.K.size} gains but the plant has {s} states"
            )
        _run_linear_batch(plant.rhs, plant.params, X0, controller.K, controller.x_ref,
                          controller._wrap_mask, umax, h, int(substeps), steps, Xout, Uout,
                          every)
        return BatchResult(t, Xout, Uout, plant.state_names)

    def step(k: int, X: np.ndarray) -> np.ndarray:
        tk = k / rate
        U = np.array(controller(tk, X), dtype=np.float64)  # a new C-contiguous array
        if U.shape != (n,):
            raise ValueError(
                f"a batch controller must return U of shape ({n},) in V for X of shape "
                f"({n}, {s}); got shape {U.shape} at t = {tk:.6g} s"
            )
        bad_u = ~np.isfinite(U) & np.isfinite(X).all(axis=1)  # diverged runs may be NaN
        if bad_u.any():
            bad = int(np.flatnonzero(bad_u)[0])
            raise ValueError(
                f"the controller returned u = {float(U[bad])!r} V for run {bad} at "
                f"t = {tk:.6g} s"
            )
        return U

    _ACTIVE_CONTROLLERS.stack.append(step)
    try:
        _run_callable_batch(plant.rhs, plant.params, X0, umax, h, int(substeps), steps, Xout,
                            Uout, every)
    finally:
        _ACTIVE_CONTROLLERS.stack.pop()
    return BatchResult(t, Xout, Uout, plant.state_names)


# ===================================================== predicting a recording (handout 2.2)
#
# Model verification: run the identified model from a recording's initial state, under the
# recording's input (its PD law, or its recorded voltage) and set-up, and return what the model
# predicts at the recording's time stamps. Metrics comparing the two are in labkit.fitting.

__all__ += [
    "VELOCITY_EPS",
    "PredictionSetup",
    "configured_plant",
    "configured_linear_model",
    "recording_setup",
    "initial_state",
    "fit_initial_state",
    "predict_recording",
]

#: Velocity scale of the smoothed Coulomb friction ``Tc tanh(v / VELOCITY_EPS)`` that
#: :func:`configured_plant` can add, rad/s (the same smoothing as the simulated rig's).
VELOCITY_EPS = 1e-3

_MODE_FULL, _MODE_NO_PENDULUM, _MODE_ARM_HELD = 0.0, 1.0, 2.0


@plant_rhs
def _configured_rhs(x, u, c, out):  # pragma: no cover - compiled
    # The point-mass model of handout eq. (8)-(11) in one of three set-ups, with optional
    # smoothed Coulomb friction. c = [a0, jp, c12, gk, b1, b2, km, tc1, tc2, veps, mode]:
    # a0 = l1^2 (m1 + m2) + m0 r0^2 (pendulum attached) or m1 l1^2 + m0 r0^2 (removed),
    # jp = m2 l2^2, c12 = m2 l1 l2, gk = m2 g l2; u in V, tau = Km u.
    a0, jp, c12, gk, b1, b2, km, tc1, tc2, veps, mode = (
        c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8], c[9], c[10])
    th1d = x[2]
    th2d = x[3]
    f1 = b1 * th1d
    f2 = b2 * th2d
    if tc1 != 0.0:
        f1 += tc1 * math.tanh(th1d / veps)
    if tc2 != 0.0:
        f2 += tc2 * math.tanh(th2d / veps)
    if mode == 1.0:  # pendulum removed: handout eq. (18) (plus the added mass, eq. (22))
        out[0] = th1d
        out[1] = 0.0
        out[2] = (km * u - f1) / a0
        out[3] = 0.0
        return
    s = math.sin(x[1])
    if mode == 2.0:  # arm held still: the pendulum alone, m2 l2^2 th2'' = -b2 th2' - m2 g l2 sin
        out[0] = 0.0
        out[1] = th2d
        out[2] = 0.0
        out[3] = (-f2 - gk * s) / jp
        return
    co = math.cos(x[1])
    a = a0 + jp * s * s
    b = c12 * co
    k = jp * co * s
    r1 = km * u - (k * th2d * th1d + (k * th1d - c12 * th2d * s) * th2d) - f1
    r2 = k * th1d * th1d - f2 - gk * s
    det = a * jp - b * b
    out[0] = th1d
    out[1] = th2d
    out[2] = (jp * r1 - b * r2) / det
    out[3] = (a * r2 - b * r1) / det


__all__ += ["lumped_plant"]


def lumped_plant(a0: float, jp: float, c12: float, gk: float, b1: float, b2: float,
                 Km: float, *, coulomb: tuple[float, float] = (0.0, 0.0),
                 pendulum: bool = True, arm_held: bool = False,
                 name: str = "rotary pendulum") -> Plant:
    """The rotary pendulum's equations of motion in lumped coefficients, as a :class:`Plant`.

    Handout eq. (8)-(11) written with the arm inertia ``a0``, the pendulum inertia about its
    joint ``jp``, the coupling ``c12`` and the gravity torque ``gk``, plus the damping, the
    smoothed Coulomb friction ``Tc tanh(v / VELOCITY_EPS)`` of :func:`configured_plant` and
    the motor ``tau = Km u`` (input ``u`` in V). The point-mass model is ``a0 = l1^2 (m1 +
    m2)``, ``jp = m2 l2^2``, ``c12 = m2 l1 l2``, ``gk = m2 g l2`` (:func:`configured_plant`);
    a rigid-rod pendulum (the simulated rig, :func:`labkit.rig.sim.true_plant`) has ``jp =
    J_p``, ``c12 = m l_cm l1``, ``gk = m g l_cm``. One compiled right-hand side serves both.

    Parameters
    ----------
    a0 : float
        Arm inertia about the motor axis with the pendulum's mass at the arm tip (and any
        added mass), kg m^2; without the pendulum, the arm's alone.
    jp, c12, gk : float
        kg m^2, kg m^2, N m (see above).
    b1, b2 : float
        Viscous damping of the arm and pendulum joints, N m s/rad.
    Km : float
        Torque per volt, N m/V.
    coulomb : (float, float), optional
        Coulomb friction torques of the two joints, N m.
    pendulum, arm_held : bool, optional
        The set-up, as for :func:`configured_plant`.
    name : str, optional
        The plant's name in messages.

    Returns
    -------
    Plant
    """
    mode = _MODE_ARM_HELD if arm_held else (_MODE_FULL if pendulum else _MODE_NO_PENDULUM)
    c = [a0, jp, c12, gk, b1, b2, Km, float(coulomb[0]), float(coulomb[1]), VELOCITY_EPS, mode]
    return Plant(_configured_rhs, np.array(c), STATE_NAMES, name)


def _check_setup_args(p, pendulum, m0, r0, arm_held, coulomb):
    if not isinstance(p, PendulumParams):
        raise TypeError(f"p must be a PendulumParams, got {type(p).__name__}")
    for name, v in (("m0 (added mass, kg)", m0), ("r0 (radius of the added mass, m)", r0)):
        if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating) or (
            not math.isfinite(v) or v < 0
        ):
            raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
    if arm_held and not pendulum:
        raise ValueError("arm_held=True needs the pendulum attached (pendulum=True): with the "
                         "arm held and no pendulum nothing moves")
    try:
        tc = tuple(float(c) for c in coulomb)
    except TypeError:
        raise ValueError(f"coulomb must be a pair (Tc1, Tc2) in N m, got {coulomb!r}") from None
    if len(tc) != 2 or not all(math.isfinite(c) and c >= 0 for c in tc):
        raise ValueError(
            f"coulomb must be a pair (Tc1, Tc2) of Coulomb friction torques >= 0 N m of the arm "
            f"and pendulum joints, got {coulomb!r}"
        )
    return tc


def configured_plant(
    p: PendulumParams,
    *,
    pendulum: bool = True,
    m0: float = 0.0,
    r0: float | None = None,
    arm_held: bool = False,
    coulomb: tuple[float, float] = (0.0, 0.0),
) -> Plant:
    """The point-mass model (handout eq. (8)-(11)) in a lab set-up, as a :class:`Plant`.

    The input is the computer output ``u`` in V (``tau = Km u``). With the defaults it is
    :func:`point_mass_plant` (same equations, same numbers).

    Parameters
    ----------
    p : PendulumParams
    pendulum : bool, optional
        Pendulum attached (default). False: the arm alone, ``(m1 l1^2 + m0 r0^2) th1'' + b1
        th1' = Km u`` (handout eq. (18), (22)); ``theta2`` and its rate stay constant.
    m0, r0 : float, optional
        Added point mass (kg) at radius ``r0`` (m) on the arm; it adds ``m0 r0^2`` to the arm
        inertia. ``r0=None`` puts it at the arm tip (``r0 = l1``, as the handout does).
    arm_held : bool, optional
        The arm held still by hand: the pendulum alone, ``m2 l2^2 th2'' + b2 th2' + m2 g l2
        sin th2 = 0`` (``theta1`` and its rate stay constant).
    coulomb : (float, float), optional
        Coulomb (dry) friction torques of the arm and pendulum joints, N m, added to the
        viscous damping as ``Tc tanh(v / VELOCITY_EPS)`` (the handout's model has none,
        section 1.2; default zero).

    Returns
    -------
    Plant
    """
    r0 = p.l1 if r0 is None else r0
    tc = _check_setup_args(p, pendulum, m0, r0, arm_held, coulomb)
    a0 = (p.l1**2 * (p.m1 + p.m2) if pendulum else p.m1 * p.l1**2) + m0 * r0**2
    mode = _MODE_ARM_HELD if arm_held else (_MODE_FULL if pendulum else _MODE_NO_PENDULUM)
    c = [a0, p.m2 * p.l2**2, p.m2 * p.l1 * p.l2, p.m2 * p.g * p.l2, p.b1, p.b2, p.Km,
         tc[0], tc[1], VELOCITY_EPS, mode]
    what = "arm held" if arm_held else ("pendulum attached" if pendulum else "pendulum removed")
    return Plant(_configured_rhs, np.array(c), STATE_NAMES, f"point-mass model ({what})")


def configured_linear_model(
    p: PendulumParams,
    *,
    pendulum: bool = True,
    m0: float = 0.0,
    r0: float | None = None,
    arm_held: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """The pendulum-down linearization ``x_dot = A x + B u`` (u in V) in a lab set-up.

    With the pendulum attached and the arm free this is ``linearize(p, "down",
    input="voltage")`` (the prelab's linearization) with ``m1`` increased by
    ``m0 r0^2 / l1^2``. The pendulum removed: only the arm rows remain (handout eq. (18),
    (22)). The arm held: only the pendulum rows, ``th2'' = -(g / l2) th2 - b2 / (m2 l2^2)
    th2'``. State ``[theta1, theta2, theta1_dot, theta2_dot]`` about hanging at rest in every
    case (rows of the held coordinate are zero).

    Parameters
    ----------
    p : PendulumParams
    pendulum, m0, r0, arm_held
        As for :func:`configured_plant`.

    Returns
    -------
    A : ndarray, shape (4, 4)
    B : ndarray, shape (4, 1)
        For the computer output ``u`` in V (``B = Km B_tau``, errata item 4).
    """
    from .model import linearize

    r0 = p.l1 if r0 is None else r0
    _check_setup_args(p, pendulum, m0, r0, arm_held, (0.0, 0.0))
    A = np.zeros((4, 4))
    B = np.zeros((4, 1))
    if arm_held:
        A[1, 3] = 1.0
        A[3, 1] = -p.g / p.l2
        A[3, 3] = -p.b2 / (p.m2 * p.l2**2)
    elif not pendulum:
        J = p.m1 * p.l1**2 + m0 * r0**2
        A[0, 2] = 1.0
        A[2, 2] = -p.b1 / J
        B[2, 0] = p.Km / J
    else:
        A, B = linearize(p.with_(m1=p.m1 + m0 * r0**2 / p.l1**2), "down", input="voltage")
    return A, B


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
# The rig computer's arithmetic, written once: the simulated rig (labkit.rig.sim), the
# firmware emulator (labkit.rig.emulator) and the modelled computer of predict_recording
# (_DigitalLoop below) all call these, and labkit/rig/PROTOCOL.md section 8 specifies the
# same. Scalar pure-Python code on purpose: it runs once per sample inside a Python
# controller, where a compiled call would cost more than it saves.

__all__ += [
    "encoder_counts",
    "velocity_filter_coefficients",
    "velocity_filter_step",
    "rig_pd_law",
    "saturate",
]

_TWO_PI = 2.0 * math.pi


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
        Cut-off, rad/s.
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


def rig_pd_law(gains, theta1: float, theta2: float, theta1_dot: float, theta2_dot: float,
               reference: str = "down") -> float:
    """The rig computer's PD law, handout eq. (17), in V.

    ``u = -(Kp1 theta1 + Kp2 phi + Kd1 theta1_dot + Kd2 theta2_dot)`` with ``phi`` the
    pendulum angle from the reference, wrapped to (-pi, pi]: ``phi = wrap(theta2)`` for
    ``"down"`` (hanging) and ``wrap(theta2 - pi)`` for ``"up"`` (upright), as in
    labkit/rig/PROTOCOL.md section 8. (The formula is :func:`labkit.model.wrap_angle`'s.)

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
    kp1, kp2, kd1, kd2 = gains
    ref = math.pi if reference == "up" else 0.0
    phi = math.pi - (math.pi - (theta2 - ref)) % _TWO_PI
    return -(kp1 * theta1 + kp2 * phi + kd1 * theta1_dot + kd2 * theta2_dot)


def saturate(u: float, limit: float) -> float:
    """``u`` clipped to ``[-limit, limit]`` (V)."""
    return min(max(u, -limit), limit)


class _DigitalLoop:
    """The rig computer's loop on the model's state: PD law (eq. (17)) or a replayed input.

    Called once per sample (``simulate_plant``'s controller protocol). It keeps the velocity
    filter and the delay line and records the rates it used in ``rates``.
    """

    def __init__(self, *, steps, rate, kind, gains, reference, u_rec, delay, wc, u_max, x0):
        self.k = 0
        self.kind = kind
        self.kp = np.array([gains["Kp1"], gains["Kp2"], gains["Kd1"], gains["Kd2"]])
        self.reference = reference
        self.u_rec = u_rec
        self.u_max = math.inf if u_max is None else float(u_max)
        self.wc = wc
        if wc is not None:  # Tustin discretization of wc s / (s + wc), as on the rig
            self.coef = velocity_filter_coefficients(wc, rate)
        self.prev = np.array(x0[:2], dtype=float)
        self.vel = np.zeros(2) if wc is not None else None
        self.rates = np.empty((steps + 1, 2))
        # held at x0 before release (at rest, as on the rig): the line holds that output
        first = self._command(np.asarray(x0, dtype=float), np.zeros(2))
        self.line = [first] * int(delay)

    def _command(self, x, rates):
        if self.kind == "pd":
            cmd = rig_pd_law(self.kp, x[0], x[1], rates[0], rates[1], self.reference)
        elif self.kind == "recorded":
            cmd = float(self.u_rec[min(self.k, self.u_rec.size - 1)])
        else:
            cmd = 0.0
        return saturate(cmd, self.u_max)

    def __call__(self, t, x):
        if self.wc is not None:
            self.vel = velocity_filter_step(self.coef, self.vel, x[:2], self.prev)
            self.prev = x[:2].copy()
            rates = self.vel
        else:
            rates = x[2:]
        self.rates[self.k] = rates
        cmd = self._command(x, rates)
        self.k += 1
        if self.line:
            self.line.append(cmd)
            return self.line.pop(0)
        return cmd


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
    loop = _DigitalLoop(steps=steps, rate=rate, kind=kind, gains=setup.gains,
                        reference=setup.theta2_reference,
                        u_rec=_held_input(t_rec, rec.u, rate, steps), delay=delay,
                        wc=velocity_filter, u_max=u_max, x0=x0)
    if model == "linear":
        A, B = configured_linear_model(p, pendulum=setup.pendulum, m0=setup.m0, r0=r0,
                                       arm_held=held)
        X, U = _run_linear_model(A, B, x0, steps, rate, loop)
    else:
        df = simulate_plant(plant, x0, steps / rate, loop, rate=rate, substeps=substeps)
        X = df[list(STATE_NAMES)].to_numpy(copy=True)
        U = df["u"].to_numpy(copy=True)
    if velocity_filter is not None:
        X[:, 2:] = loop.rates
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

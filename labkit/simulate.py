"""The engine: fixed-step simulation of a plant under a sampled (digital) controller.

One job: integrate any system's plant with a controller that is evaluated at a fixed ``rate``
and held constant between samples (zero-order hold), as on the rig's computer. Between two
samples the plant is integrated with ``substeps`` classical Runge-Kutta (RK4) steps.
:func:`simulate_plant` is the engine; :func:`simulate` and :func:`simulate_batch` run a
system's model (a :class:`labkit.systems.System`; default the handout's single pendulum,
:data:`labkit.systems.single.SINGLE`), and the simulated rig (:mod:`labkit.rig.sim`, its own
"true" plant) runs on it too. Nothing here knows a particular pendulum: the plants are in
:mod:`labkit.plants` (the lab's set-ups) and the system modules; predicting a recording
(handout 2.2) is in :mod:`labkit.verify`. Their names (``point_mass_plant``,
``predict_recording``, ...) still import from here, for code written before the split.

Conventions
-----------
- State ``x`` in SI units in the system's order (the single pendulum's is ``[theta1, theta2,
  theta1_dot, theta2_dot]`` in rad and rad/s, ``theta2 = 0`` hanging and ``pi`` upright,
  handout eq. (3)).
- The controller's output is the computer output ``u`` in volts; a system's plant turns it
  into its input (the single pendulum's motor torque ``tau = Km * u``, handout eq. (17)).
- A *callable* controller ``controller(t, x) -> u`` receives the raw state ``x`` (a copy;
  angles as integrated, not wrapped). A controller for an equilibrium has to form the
  deviation from it itself, wrapped to (-pi, pi] with :func:`labkit.model.wrap_angle` - or use
  :class:`LinearFeedback`, which does exactly that.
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
(:func:`simulate_batch`); so does a :class:`LinearCompensator` (output feedback with an
internal state: an observer, a filtered derivative). A plain Python function
``f(x, u) -> x_dot`` is accepted as a plant too (NumPy RK4; slower, handy for experiments).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numba
import numpy as np
import pandas as pd

from . import validate
from .model import STATE_NAMES, wrap_angle

if TYPE_CHECKING:
    from .systems import System

__all__ = [
    "DEFAULT_SUBSTEPS",
    "STATE_NAMES",
    "COLUMNS",
    "Plant",
    "RHS_SIGNATURE",
    "plant_rhs",
    "LinearFeedback",
    "LinearCompensator",
    "BatchResult",
    "simulate_plant",
    "simulate",
    "simulate_batch",
    "wrap_angle_nb",
    "MAX_SUBSTEPS",
    "MAX_STORED_VALUES",
    "MAX_RK4_STEPS",
]

#: Default number of RK4 sub-steps per controller sample. At 500 Hz (h = 0.67 ms) the large
#: undamped swing from theta2 = 2.5 rad of ``example_params()`` stays within 1e-7 rad of a
#: tight ``solve_ivp`` reference over 5 s (RK4's error falls as h^4: 2 sub-steps give 7e-7 rad,
#: too close to the 1e-6 rad target; 4 give 2e-8 rad at a third more cost).
DEFAULT_SUBSTEPS = 3

#: Columns of the DataFrame :func:`simulate` returns for the single pendulum (SI units, ``u``
#: in V); ``STATE_NAMES`` is :data:`labkit.model.STATE_NAMES`.
COLUMNS: tuple[str, ...] = ("t", *STATE_NAMES, "u")

#: Most RK4 sub-steps per controller sample (``substeps``).
MAX_SUBSTEPS = 1000
#: Most numbers one call of :func:`simulate_plant`, :func:`simulate` or :func:`simulate_batch`
#: stores: runs x stored samples x (states + input), 50 million (400 MB of float64; a 5 s run
#: at 500 Hz stores 15 thousand). ``t_final = 1e7`` s at 500 Hz would need 240 GB.
MAX_STORED_VALUES = 50_000_000
#: Most RK4 steps (runs x samples x ``substeps``) one call may take: 2e9, several minutes of
#: compiled integration on one core (a default region-of-attraction map takes 1.2e7).
MAX_RK4_STEPS = 2_000_000_000

Controller = Callable[[float, np.ndarray], Any]


def _default_system(system: System | None = None) -> System:
    """``system``, or the handout's single pendulum when None (imported on first use: the
    system modules build on this engine)."""
    if system is None:
        from .systems.single import SINGLE

        return SINGLE
    from .systems import System

    if not isinstance(system, System):
        raise TypeError(f"system must be a labkit.systems.System, got {type(system).__name__}")
    return system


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
    about : str or array_like, shape (n,)
        Reference state: the name of an equilibrium of ``system`` (for the single pendulum
        ``"up"`` is ``[0, pi, 0, 0]``, the deviation ``phi = theta2 - pi`` of
        ``linearize(p, about="up")``, and ``"down"`` all zeros), or an explicit ``x_ref``.
    wrap : sequence of int, optional
        Indices of the components whose deviation is wrapped to (-pi, pi]. Default: the
        system's wrapped angles when ``K`` has its number of states (the single pendulum's
        theta2, so a pendulum that turned over once counts as upright again; theta1 is not
        wrapped: the arm's angle is continuous on the rig), else none.
    system : labkit.systems.System, optional
        The system a named ``about`` belongs to (default the single pendulum).

    Attributes
    ----------
    K, x_ref : ndarray
    wrap : tuple of int
    """

    K: np.ndarray
    about: str | Sequence[float] = "up"
    wrap: tuple[int, ...] | None = None
    system: System | None = field(default=None, repr=False)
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
        system = _default_system(self.system)
        if isinstance(self.about, str):
            x_ref = np.array(system.equilibrium(self.about), dtype=np.float64)
            if x_ref.size != n:
                raise ValueError(
                    f"LinearFeedback: about={self.about!r} is an equilibrium of the "
                    f"{system.name} ({system.n_states} states), but K has {n} gains; pass "
                    f"the system the gain is for (system=...) or an explicit reference state"
                )
        else:
            x_ref = np.array(self.about, dtype=np.float64)
            if x_ref.shape != (n,) or not np.isfinite(x_ref).all():
                raise ValueError(
                    f"LinearFeedback: the reference state must be finite with shape ({n},) "
                    f"like K, got {self.about!r}"
                )
        if self.wrap is None:
            wrap = system.wrap_indices if system.n_states == n else ()
        else:
            wrap = self.wrap
        wrap = tuple(int(i) for i in wrap)
        if any(not 0 <= i < n for i in wrap):
            raise ValueError(f"LinearFeedback: wrap indices must be in 0..{n - 1}, got {wrap}")
        K.setflags(write=False)
        x_ref.setflags(write=False)
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "x_ref", x_ref)
        object.__setattr__(self, "wrap", wrap)
        object.__setattr__(self, "system", system)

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
        """The single pendulum's rig PD law, handout eq. (17): ``u = -(Kp1 th1 + Kp2 th2 +
        Kd1 th1d + Kd2 th2d)`` with ``th2`` measured from ``reference`` (wrapped). Gains in
        V/rad and V s/rad."""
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


def _comp_matrix(name: str, value, shape: tuple[int, int], what: str) -> np.ndarray:
    """A finite float64 matrix of ``shape`` for :class:`LinearCompensator` (a row or a column
    may be given as a 1-D vector), or an error naming the matrix and the shape it needs."""
    arr = validate.real_array(value, f"LinearCompensator: {name} ({what})")
    if arr.ndim == 1 and 1 in shape and arr.size == shape[0] * shape[1]:
        arr = arr.reshape(shape)
    if arr.shape != shape:
        raise ValueError(f"LinearCompensator: {name} ({what}) must have shape {shape}, got "
                         f"shape {arr.shape}")
    return arr


@dataclass(frozen=True, eq=False)
class LinearCompensator:
    """A linear discrete-time compensator with internal state, run at the controller's rate.

    Output feedback from measured components of the state (the single pendulum's angles
    ``y = [theta1, phi]``, ``phi = theta2 - pi`` wrapped): at each sample ``k``

    .. code-block:: text

        y[k]   = (x[k] - x_ref)[outputs]            (wrapped components wrapped)
        u[k]   = clip(Cd z[k] + Dd y[k], -u_max, u_max)      V, the applied input
        z[k+1] = Ad z[k] + Bd y[k] + Ed u[k]
        z[0]   = init y[0]

    ``Ed`` feeds the *applied* (clipped) input back into the compensator's state: an observer
    that knows the input it is given (``Ed`` = the plant's zero-order-hold input matrix) stays
    right while the amplifier saturates. With ``Ed = 0`` this is the textbook ``(Ad, Bd, Cd,
    Dd)`` compensator. ``init`` says how the state starts from the first measurement (e.g.
    the estimate at the measured angles and zero rates; the rig's velocity filter at rest).
    :func:`labkit.design.observer_compensator` and :func:`labkit.design.filtered_derivative`
    build the two the course uses. :func:`simulate`, :func:`simulate_plant` and
    :func:`simulate_batch` run it compiled, like :class:`LinearFeedback`.

    Parameters
    ----------
    Ad : array_like, shape (q, q)
        State matrix of the compensator (dimensionless, per sample); ``q = 0`` for none.
    Bd : array_like, shape (q, r)
        Measurement input matrix (units of z per unit of y).
    Cd : array_like, shape (q,) or (1, q)
        Output row, V per unit of z.
    Dd : array_like, shape (r,) or (1, r)
        Direct feed-through from the measurement, V per unit of y (rad).
    Ed : array_like, shape (q,) or (q, 1), optional
        Column of the applied input, units of z per V (default zeros).
    init : array_like, shape (q, r), optional
        ``z[0] = init @ y[0]`` (default zeros).
    outputs : sequence of int, optional
        Measured state components, ``r`` of them (default the system's coordinates: the
        single pendulum's two angles).
    about : str or array_like, shape (n,)
        Reference state, as for :class:`LinearFeedback` (default ``"up"``).
    wrap : sequence of int, optional
        Components whose deviation is wrapped (default the system's wrapped angles).
    system : labkit.systems.System, optional
        The system (default the single pendulum).
    K : array_like, shape (n,), optional
        The state-feedback gain (V per state unit) this compensator stands in for, if any:
        a label for tables (:func:`labkit.closedloop.evaluate` reports it), never used to
        compute ``u``.

    Raises
    ------
    ValueError
        A matrix that is not finite or whose shape does not fit the others (the message names
        the matrix and the shape it needs), outputs out of range or repeated.
    """

    Ad: np.ndarray
    Bd: np.ndarray
    Cd: np.ndarray
    Dd: np.ndarray
    Ed: np.ndarray | None = None
    init: np.ndarray | None = None
    outputs: tuple[int, ...] | None = None
    about: str | Sequence[float] = "up"
    wrap: tuple[int, ...] | None = None
    system: System | None = field(default=None, repr=False)
    K: np.ndarray | None = field(default=None, repr=False)
    x_ref: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        system = _default_system(self.system)
        Ad = validate.real_array(self.Ad, "LinearCompensator: Ad (compensator state matrix)")
        if Ad.size == 0:
            Ad = Ad.reshape(0, 0)
        if Ad.ndim != 2 or Ad.shape[0] != Ad.shape[1]:
            raise ValueError("LinearCompensator: Ad (compensator state matrix) must be square "
                             f"(q, q), got shape {Ad.shape}")
        q = Ad.shape[0]
        if isinstance(self.about, str):
            x_ref = np.array(system.equilibrium(self.about), dtype=np.float64)
        else:
            x_ref = validate.real_array(self.about, "LinearCompensator: reference state",
                                        shape=(system.n_states,), unit="rad, rad/s")
        n = x_ref.size
        if self.outputs is None:
            outputs = tuple(range(system.n_coordinates))
        else:
            outputs = tuple(int(i) for i in self.outputs)
        if (not outputs or len(set(outputs)) != len(outputs)
                or any(not 0 <= i < n for i in outputs)):
            raise ValueError(f"LinearCompensator: outputs must be distinct state indices in "
                             f"0..{n - 1} (the measured components), got {self.outputs!r}")
        r = len(outputs)
        Dd = _comp_matrix("Dd", self.Dd, (1, r), f"feed-through, V per measured unit, for "
                          f"{r} outputs")
        if q:
            Bd = _comp_matrix("Bd", self.Bd, (q, r), "measurement input matrix")
            Cd = _comp_matrix("Cd", self.Cd, (1, q), "output row, V per compensator state")
            Ed = (np.zeros((q, 1)) if self.Ed is None
                  else _comp_matrix("Ed", self.Ed, (q, 1), "applied-input column"))
            init = (np.zeros((q, r)) if self.init is None
                    else _comp_matrix("init", self.init, (q, r), "z[0] = init @ y[0]"))
        else:
            for name in ("Bd", "Cd", "Ed", "init"):
                v = getattr(self, name)
                if v is not None and np.size(v) != 0:
                    raise ValueError(f"LinearCompensator: Ad is empty (no compensator state), "
                                     f"so {name} must be empty too, got {v!r}")
            Bd, Cd, Ed, init = (np.zeros((0, r)), np.zeros((1, 0)), np.zeros((0, 1)),
                                np.zeros((0, r)))
        if self.wrap is None:
            wrap = system.wrap_indices if system.n_states == n else ()
        else:
            wrap = tuple(int(i) for i in self.wrap)
        if any(not 0 <= i < n for i in wrap):
            raise ValueError(f"LinearCompensator: wrap indices must be in 0..{n - 1}, got "
                             f"{wrap}")
        K = None
        if self.K is not None:
            K = validate.real_array(self.K, "LinearCompensator: K (the gain it stands in for)")
            K = K.reshape(-1) if K.ndim == 2 and K.shape[0] == 1 else K
            if K.shape != (n,):
                raise ValueError(f"LinearCompensator: K must have shape ({n},), got {K.shape}")
            K.setflags(write=False)
        values = {"Ad": Ad, "Bd": Bd, "Cd": Cd[0], "Dd": Dd[0], "Ed": Ed[:, 0],
                  "init": init, "x_ref": x_ref}
        for name, v in values.items():
            v = np.ascontiguousarray(v, dtype=np.float64)
            v.setflags(write=False)
            object.__setattr__(self, name, v)
        object.__setattr__(self, "outputs", outputs)
        object.__setattr__(self, "wrap", wrap)
        object.__setattr__(self, "system", system)
        object.__setattr__(self, "K", K)

    @property
    def n_states(self) -> int:
        """Number of plant states it is for."""
        return self.x_ref.size

    @property
    def order(self) -> int:
        """Number of compensator states ``q``."""
        return self.Ad.shape[0]

    @property
    def _wrap_mask(self) -> np.ndarray:
        mask = np.zeros(self.n_states, dtype=np.bool_)
        mask[list(self.wrap)] = True
        return mask

    def measure(self, x) -> np.ndarray:
        """The measurement ``y`` of states ``x`` (shape (..., n) -> (..., r)), wrapped."""
        d = np.asarray(x, dtype=np.float64) - self.x_ref
        for i in self.wrap:
            d[..., i] = wrap_angle(d[..., i])
        return d[..., list(self.outputs)]

    def demand(self, x, u) -> np.ndarray:
        """What the compensator asked for (before the clip), V, along stored runs.

        Replays the difference equations on every sample of runs ``x`` (shape (..., m, n),
        as :class:`BatchResult` stores them with ``every=1``) with the applied inputs ``u``
        (shape (..., m)); the result has the shape of ``u``.
        """
        y = self.measure(x)
        u = np.asarray(u, dtype=np.float64)
        if u.shape != y.shape[:-1]:
            raise ValueError(f"u must have shape {y.shape[:-1]} for states of shape "
                             f"{np.shape(x)}, got {u.shape}")
        out = np.empty_like(u)
        with np.errstate(invalid="ignore", over="ignore"):
            z = y[..., 0, :] @ self.init.T
            for k in range(u.shape[-1]):
                yk = y[..., k, :]
                out[..., k] = z @ self.Cd + yk @ self.Dd
                z = z @ self.Ad.T + yk @ self.Bd.T + u[..., k, None] * self.Ed
        return out

    def _python_controller(self, u_max: float) -> Callable[[float, np.ndarray], float]:
        """A stateful ``(t, x) -> u`` doing the same, for a Python plant (slow path)."""
        state: dict[str, np.ndarray] = {}

        def controller(t: float, x: np.ndarray) -> float:
            y = self.measure(x)
            z = state.get("z")
            if z is None:
                z = self.init @ y
            u = float(z @ self.Cd + y @ self.Dd)
            applied = min(max(u, -u_max), u_max)
            state["z"] = self.Ad @ z + self.Bd @ y + applied * self.Ed
            return u

        return controller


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


@numba.njit(cache=True)
def _comp_measure(x, x_ref, wrap, outs, y):  # pragma: no cover - compiled
    # y = (x - x_ref)[outs], wrapped where wrap is set
    for j in range(outs.shape[0]):
        i = outs[j]
        d = x[i] - x_ref[i]
        if wrap[i]:
            d = _wrap(d)
        y[j] = d


@numba.njit(cache=True)
def _comp_demand(z, y, Cd, Dd):  # pragma: no cover - compiled
    u = 0.0
    for i in range(z.shape[0]):
        u += Cd[i] * z[i]
    for j in range(y.shape[0]):
        u += Dd[j] * y[j]
    return u


@numba.njit(cache=True)
def _comp_update(z, y, u, Ad, Bd, Ed, zn):  # pragma: no cover - compiled
    # z <- Ad z + Bd y + Ed u (u the applied input); zn: scratch of z's size
    q = z.shape[0]
    for i in range(q):
        acc = Ed[i] * u
        for j in range(q):
            acc += Ad[i, j] * z[j]
        for j in range(y.shape[0]):
            acc += Bd[i, j] * y[j]
        zn[i] = acc
    for i in range(q):
        z[i] = zn[i]


@numba.njit(cache=True)
def _comp_start(y, init, z):  # pragma: no cover - compiled
    for i in range(z.shape[0]):
        acc = 0.0
        for j in range(y.shape[0]):
            acc += init[i, j] * y[j]
        z[i] = acc


@numba.njit(cache=True)
def _run_compensator(f, params, X, U, Ad, Bd, Cd, Dd, Ed, init, x_ref, wrap, outs, u_max, h,
                     n):  # pragma: no cover - compiled
    # the whole run under a LinearCompensator: X (N+1, s) with X[0] set, U (N+1,)
    w = np.empty((5, X.shape[1]))
    q = Ad.shape[0]
    y = np.empty(outs.shape[0])
    z = np.empty(q)
    zn = np.empty(q)
    last = X.shape[0] - 1
    for k in range(last + 1):
        _comp_measure(X[k], x_ref, wrap, outs, y)
        if k == 0:
            _comp_start(y, init, z)
        u = min(max(_comp_demand(z, y, Cd, Dd), -u_max), u_max)
        U[k] = u
        if k < last:
            _comp_update(z, y, u, Ad, Bd, Ed, zn)
            X[k + 1, :] = X[k, :]
            _rk4(f, params, X[k + 1], u, h, n, w)


@numba.njit(cache=True, parallel=True)
def _run_compensator_batch(f, params, X0, Ad, Bd, Cd, Dd, Ed, init, x_ref, wrap, outs, u_max,
                           h, n, steps, Xout, Uout, every):  # pragma: no cover - compiled
    # as _run_linear_batch, under a LinearCompensator (each run its own compensator state)
    m, s = X0.shape
    q = Ad.shape[0]
    for i in numba.prange(m):
        w = np.empty((5, s))
        y = np.empty(outs.shape[0])
        z = np.empty(q)
        zn = np.empty(q)
        x = X0[i].copy()
        j = 0
        for k in range(steps + 1):
            _comp_measure(x, x_ref, wrap, outs, y)
            if k == 0:
                _comp_start(y, init, z)
            u = min(max(_comp_demand(z, y, Cd, Dd), -u_max), u_max)
            if k % every == 0 or k == steps:
                Xout[i, j, :] = x
                Uout[i, j] = u
                j += 1
            if k < steps:
                _comp_update(z, y, u, Ad, Bd, Ed, zn)
                _rk4(f, params, x, u, h, n, w)


# ----------------------------------------------------------------------- input checking


def _check_timing(t_final: float, rate: float, substeps: int) -> int:
    t_final = validate.positive(t_final, "t_final", unit="s")
    rate = validate.positive(rate, "rate", unit="Hz")
    validate.count(substeps, "substeps", low=1, high=MAX_SUBSTEPS, what="RK4 steps per sample")
    samples = t_final * rate
    if samples > MAX_RK4_STEPS:
        raise validate.InputError(
            f"t_final = {t_final!r} s at rate = {rate!r} Hz is {samples:.3g} controller "
            f"samples, more than the {MAX_RK4_STEPS:.3g} RK4 steps one simulation may take "
            "(simulate.MAX_RK4_STEPS): shorten t_final (a balancing run settles in seconds)"
        )
    steps = round(samples)
    if steps < 1 or abs(steps - samples) > 1e-6 * max(1.0, steps):
        raise ValueError(
            f"t_final = {t_final!r} s is not a whole number of controller samples at "
            f"rate = {rate!r} Hz (t_final * rate = {samples!r}); use a "
            f"multiple of 1/rate = {1 / rate!r} s"
        )
    return steps


def _check_size(runs: int, stored: int, states: int, steps: int, substeps: int,
                t_final: float, rate: float) -> None:
    """Refuse a simulation beyond :data:`MAX_STORED_VALUES` or :data:`MAX_RK4_STEPS`."""
    values = runs * stored * (states + 1)
    work = runs * steps * int(substeps)
    what = f"{runs} run{'s' if runs != 1 else ''} of t_final = {t_final!r} s at {rate!r} Hz"
    if values > MAX_STORED_VALUES:
        raise validate.InputError(
            f"{what} would store {stored} samples x {states + 1} values each, {values:.3g} "
            f"numbers ({values * 8 / 1e9:.3g} GB), more than the {MAX_STORED_VALUES:.3g} "
            "allowed (simulate.MAX_STORED_VALUES): shorten t_final, simulate fewer runs, or "
            "(simulate_batch) store fewer samples with every=... or every=None"
        )
    if work > MAX_RK4_STEPS:
        raise validate.InputError(
            f"{what} with substeps = {int(substeps)} take {work:.3g} RK4 steps, more than the "
            f"{MAX_RK4_STEPS:.3g} one call may take (simulate.MAX_RK4_STEPS, several minutes): "
            "shorten t_final or simulate fewer runs"
        )


def _check_u_max(u_max: float | None) -> float:
    if u_max is None:
        return math.inf
    return validate.positive(u_max, "u_max", unit="V", hint=" (or None for no saturation)")


def _check_x0(x0, n_states: int, batch: bool) -> np.ndarray:
    shape = (None, n_states) if batch else (n_states,)
    x = validate.real_array(x0, "initial state", shape=shape, unit="rad, rad/s")
    if batch and x.shape[0] == 0:
        raise ValueError(f"initial state must have shape (n, {n_states}) with n >= 1 runs, "
                         f"got shape {x.shape}")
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
        zero = np.zeros(x0.size)
        controller = LinearFeedback(zero, about=zero, wrap=()) if compiled else _zero_input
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
    if isinstance(controller, LinearCompensator):
        _check_compensator(controller, x0.size)
        if compiled:
            _run_compensator(plant.rhs, plant.params, X, U, *_compensator_args(controller),
                             u_max, h, substeps)
            _check_finite(t, X)
            return t, X, U
        controller = controller._python_controller(u_max)
    if not callable(controller):
        raise TypeError(
            "controller must be None, a LinearFeedback, a LinearCompensator or a callable "
            f"(t, x) -> u (V), got {controller!r}"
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


def _check_compensator(controller: LinearCompensator, n_states: int) -> None:
    if controller.n_states != n_states:
        raise ValueError(
            f"the LinearCompensator is for {controller.n_states} states (its reference "
            f"{controller.x_ref}) but the plant has {n_states}"
        )


def _compensator_args(c: LinearCompensator) -> tuple:
    """The compiled kernels' arguments for ``c``, up to the reference and the outputs."""
    return (c.Ad, c.Bd, c.Cd, c.Dd, c.Ed, c.init, c.x_ref, c._wrap_mask,
            np.array(c.outputs, dtype=np.int64))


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
    single = _default_system()
    if isinstance(plant, single.params_type):  # the single pendulum's parameters
        return single.plant(plant), single.state_names
    if not callable(plant):
        raise TypeError(
            "plant must be a Plant, a PendulumParams or a callable f(x, u) -> x_dot, "
            f"got {plant!r}"
        )
    if state_names is None:
        state_names = (single.state_names if n_guess == single.n_states
                       else tuple(f"x{i}" for i in range(n_guess)))
    return plant, tuple(state_names)


def simulate_plant(
    plant: Plant | Callable,
    x0,
    t_final: float,
    controller: Controller | LinearFeedback | LinearCompensator | None = None,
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
        the input (V for the rotary pendulum); a :class:`LinearFeedback` or a
        :class:`LinearCompensator` (run compiled on a :class:`Plant`); ``None`` for
        ``u = 0``. A callable may keep state (the simulated rig's digital loop does): it is
        called exactly once per sample, in time order.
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
    x0a = validate.real_array(x0, "initial state", unit="rad, rad/s", finite=False)
    plant, names = _plant_and_names(plant, state_names, x0a.size)
    x0a = _check_x0(x0, len(names), batch=False)
    steps = _check_timing(t_final, rate, substeps)
    _check_size(1, steps + 1, len(names), steps, substeps, float(t_final), float(rate))
    t, X, U = _run(plant, x0a, steps, controller, float(rate), _check_u_max(u_max), int(substeps))
    data = {"t": t}
    for i, name in enumerate(names):
        data[name] = X[:, i]
    data["u"] = U
    return pd.DataFrame(data)


def simulate(
    p,
    x0,
    t_final: float,
    controller: Controller | LinearFeedback | LinearCompensator | None = None,
    *,
    rate: float = 500.0,
    u_max: float | None = None,
    substeps: int = DEFAULT_SUBSTEPS,
    system: System | None = None,
) -> pd.DataFrame:
    """Simulate a system's model under a sampled controller (default: the handout's point-mass
    model of the single pendulum, eq. (8)-(11)).

    The controller is evaluated at ``rate`` with zero-order hold, like the rig's digital
    controller; the plant (``system.plant(p)``) is integrated with fixed-step RK4 sub-steps in
    between (see :func:`simulate_plant`). The input is the computer output ``u`` in V (the
    single pendulum's motor torque is ``tau = Km * u``).

    Parameters
    ----------
    p : PendulumParams, or the system's ``params_type``
    x0 : array_like, shape (n,)
        Initial state in the system's order; the single pendulum's ``[theta1, theta2,
        theta1_dot, theta2_dot]`` in rad, rad/s (``theta2 = pi`` upright).
    t_final : float
        Duration, s (a multiple of ``1/rate``).
    controller : callable or LinearFeedback or None, optional
        ``controller(t, x) -> u`` (V). It gets the **raw** state ``x``: for the upright form
        ``phi = wrap_angle(x[1] - pi)`` yourself (:func:`labkit.model.wrap_angle`), or pass
        ``LinearFeedback(K, about="up")``, which does so (and runs compiled), or a
        :class:`LinearCompensator` (output feedback, compiled too). None: ``u = 0``.
    rate : float, optional
        Controller sample rate, Hz (default 500).
    u_max : float or None, optional
        Saturation, V (the rig: 10 V). Default None: no saturation.
    substeps : int, optional
        RK4 sub-steps per sample (default :data:`DEFAULT_SUBSTEPS` = 3: within 1e-7 rad of a
        tight reference on a 5 s large swing).
    system : labkit.systems.System, optional
        The system (default the single pendulum, :data:`labkit.systems.single.SINGLE`).

    Returns
    -------
    pandas.DataFrame
        Columns ``t``, the system's state names, ``u`` (s, SI units, V); for the single
        pendulum ``t, theta1, theta2, theta1_dot, theta2_dot, u``. One row per sample,
        ``t_final * rate + 1`` rows.

    Examples
    --------
    >>> from labkit.params import example_params
    >>> df = simulate(example_params(), [0.0, 0.2, 0.0, 0.0], 1.0)
    >>> list(df.columns), len(df)
    (['t', 'theta1', 'theta2', 'theta1_dot', 'theta2_dot', 'u'], 501)
    """
    system = _default_system(system)
    system.check_params(p)
    return simulate_plant(
        system.plant(p), x0, t_final, controller, rate=rate, u_max=u_max, substeps=substeps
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
    p,
    x0s,
    t_final: float,
    controller: Controller | LinearFeedback | LinearCompensator | None = None,
    *,
    rate: float = 500.0,
    u_max: float | None = None,
    substeps: int = DEFAULT_SUBSTEPS,
    every: int | None = 1,
    system: System | None = None,
) -> BatchResult:
    """Simulate many initial conditions at once (region-of-attraction maps, Monte Carlo).

    Each run is what :func:`simulate` gives for its initial state (same sampling, hold,
    saturation and RK4 sub-steps). With a :class:`LinearFeedback` the runs are compiled and
    spread over the CPU cores. A run that diverges is not an error here: its states become
    inf/NaN (check ``np.isfinite(result.final)``).

    Parameters
    ----------
    p : PendulumParams (or the system's ``params_type``) or Plant
        The system's parameters (default system: the single pendulum's point-mass model,
        eq. (8)-(11)), or any compiled :class:`Plant`.
    x0s : array_like, shape (n, s)
        Initial states, one per row.
    t_final : float
        Duration, s (a multiple of ``1/rate``).
    controller : LinearFeedback, callable or None
        - :class:`LinearFeedback`: ``u = -K (x - x_ref)``, run fully compiled (fast path).
        - :class:`LinearCompensator`: output feedback with its own state (each run its own),
          run fully compiled too.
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
    system : labkit.systems.System, optional
        The system whose parameters ``p`` are (default the single pendulum); ignored for a
        :class:`Plant`.

    Returns
    -------
    BatchResult
        ``t`` (m,), ``x`` (n, m, s), ``u`` (n, m).
    """
    if isinstance(p, Plant):
        plant = p
    else:
        system = _default_system(system)
        if not isinstance(p, system.params_type):
            raise TypeError(f"p must be a {system.params_type.__name__} (the parameters of the "
                            f"{system.name}) or a Plant, got {type(p).__name__}")
        plant = system.plant(p)
    s = plant.n_states
    X0 = _check_x0(x0s, s, batch=True)
    steps = _check_timing(t_final, rate, substeps)
    umax = _check_u_max(u_max)
    rate = float(rate)
    every = steps if every is None else validate.count(every, "every", low=1,
                                                         what="samples per stored sample")
    _check_size(X0.shape[0], steps // every + 2, s, steps, substeps, float(t_final), rate)
    stored = list(range(0, steps + 1, every))
    if stored[-1] != steps:
        stored.append(steps)
    t = np.array(stored, dtype=np.float64) / rate
    h = 1.0 / (rate * substeps)
    n = X0.shape[0]
    Xout = np.empty((n, len(stored), s))
    Uout = np.empty((n, len(stored)))

    if controller is None:
        controller = LinearFeedback(np.zeros(s), about=np.zeros(s), wrap=())
    elif not isinstance(controller, LinearFeedback | LinearCompensator) and not callable(
            controller):
        raise TypeError(
            "controller must be None, a LinearFeedback, a LinearCompensator or a callable "
            "(t, X) -> U (V), got "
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
    if isinstance(controller, LinearCompensator):
        _check_compensator(controller, s)
        _run_compensator_batch(plant.rhs, plant.params, X0, *_compensator_args(controller),
                               umax, h, int(substeps), steps, Xout, Uout, every)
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



# --------------------------------------------------- names that moved out of the engine

#: Where each name that this module held before the one-job split lives now; they still
#: import from here (``from labkit.simulate import predict_recording`` keeps working).
_MOVED = {
    **dict.fromkeys(("VELOCITY_EPS", "point_mass_plant", "lumped_plant", "configured_plant",
                     "configured_linear_model", "_configured_rhs", "_check_setup_args"),
                    "plants"),
    **dict.fromkeys(("PredictionSetup", "recording_setup", "initial_state",
                     "predict_recording", "fit_initial_state", "encoder_counts",
                     "velocity_filter_coefficients", "velocity_filter_step", "rig_pd_law",
                     "saturate", "_held_input", "_run_linear_model",
                     "_as_recording"), "verify"),
}


__all__ += [name for name in _MOVED if not name.startswith("_")]  # `import *` gives them too


def __getattr__(name: str):
    # imported on first use: the plants and the verification build on this engine
    if name in _MOVED:
        import importlib

        return getattr(importlib.import_module(f"labkit.{_MOVED[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_MOVED))

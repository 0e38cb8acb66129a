"""The system seam: what every generic part of labkit needs to know about a controlled system.

One job: describe a controlled mechanical system so that the engine (:mod:`labkit.simulate`),
the design functions (:mod:`labkit.design`), the closed-loop evaluation
(:mod:`labkit.closedloop`), the plants of the simulated rig, the explorer and the plots work on
it without assuming the handout's single pendulum. A system is a frozen description plus plain
functions of ``(params, ...)``; it holds no state. ``labkit.systems.single.SINGLE`` is the
handout's pendulum; ``labkit.systems.double`` (handout section 4) is the double pendulum.

The state of a system is ``[q, q_dot]``: its ``n/2`` coordinates (angles, in rad) and then
their rates in the same order, so the rate of coordinate ``i`` is component ``i + n/2``. The
input is one scalar.

Interface (the contract each system module fills in)
----------------------------------------------------
name : str
    What to call it in messages, e.g. ``"rotary pendulum"``.
state_names, state_units : tuple of str
    Names (DataFrame columns) and SI units of the state, e.g. ``("theta1", ...)``, ``("rad", ...)``.
wrapped : tuple of bool
    Which state components are angles whose deviation from an equilibrium is wrapped to
    (-pi, pi] by a controller.
equilibria : mapping str -> state
    Named equilibria, e.g. ``{"down": [0, 0, 0, 0], "up": [0, pi, 0, 0]}``.
input_name, input_unit : str
    The model's input (``"tau"``, ``"N m"``); ``voltage_gain(params)`` maps the computer output
    in V to it (``tau = Km u``).
dynamics(params, x, tau) -> x_dot
    Nonlinear dynamics, NumPy, vectorised over leading batch axes of ``x``.
linearize(params, about, input) -> (A, B)
    Analytic linearization about a named equilibrium, in the deviation from it; ``input`` is
    ``"torque"`` or ``"voltage"``.
energy(params, x) -> E
    Total mechanical energy in J (for conservation tests), or None.
plant(params) -> labkit.simulate.Plant
    The compiled plant for the engine, with the computer output ``u`` in V as input.
gain_names : tuple of str
    Rig gain names in state order (``("Kp1", "Kp2", "Kd1", "Kd2")`` for the single pendulum).
params_type : type
    The parameter dataclass the functions take.

Optional fields (what the closed-loop evaluation needs; the defaults fit most pendulums)
------------------------------------------------------------------------------------------
arm : int or None
    Index of the actuated arm's angle, whose swing the evaluation reports (``arm_peak``,
    ``arm_overshoot``) and whose initial value :func:`labkit.closedloop.region_of_attraction`
    can vary; None for a system without one (a pendulum on the motor shaft). Default 0.
tilt : int or None
    Index of the angle an evaluation tilts from the equilibrium (the pendulum's; the grid
    axis ``phi`` of a region-of-attraction map). Default None: the first wrapped component.
balance : str or None
    The equilibrium a design balances about by default. Default None: the equilibrium whose
    wrapped angles are all at pi (every pendulum upright), else the first one.
nonnegative : tuple of str
    Parameter fields that may be zero (damping coefficients); every other parameter a
    Monte Carlo draw (:func:`labkit.closedloop.robustness`) changes must stay > 0. Default ().

Use :meth:`System.equilibrium`, :meth:`System.deviation` and :attr:`System.wrap_indices`
rather than indexing the fields by hand.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["System"]


class _Equilibria(Mapping):
    """A read-only mapping name -> state (tuple of float); unlike ``types.MappingProxyType`` it
    pickles and deep-copies, so a system (and a controller that refers to it) does too."""

    def __init__(self, items: dict[str, tuple[float, ...]]):
        self._items = dict(items)

    def __getitem__(self, key):
        return self._items[key]

    def __iter__(self):
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __repr__(self) -> str:
        return f"{{{', '.join(f'{k!r}: {v!r}' for k, v in self._items.items())}}}"


def _names(system: str, what: str, value) -> tuple[str, ...]:
    names = tuple(value)
    if not names or not all(isinstance(n, str) and n for n in names):
        raise ValueError(f"System {system!r}: {what} must be non-empty strings, got {value!r}")
    return names


@dataclass(frozen=True, eq=False)
class System:
    """A controlled mechanical system with one input (the contract in the module docstring).

    Raises
    ------
    ValueError
        Fields that disagree: lengths of the names, units, ``wrapped`` and ``gain_names``; an
        odd number of states; an equilibrium of the wrong length or not finite; ``arm``,
        ``tilt`` or ``balance`` that name no state or equilibrium; ``nonnegative`` naming no
        field of ``params_type``.
    TypeError
        A function field that is not callable.
    """

    name: str
    state_names: tuple[str, ...]
    state_units: tuple[str, ...]
    wrapped: tuple[bool, ...]
    equilibria: Mapping[str, Any]
    input_name: str
    input_unit: str
    voltage_gain: Callable[[Any], float] = field(repr=False)
    dynamics: Callable = field(repr=False)
    linearize: Callable = field(repr=False)
    energy: Callable | None = field(repr=False)
    plant: Callable = field(repr=False)
    gain_names: tuple[str, ...]
    params_type: type
    arm: int | None = 0
    tilt: int | None = None
    balance: str | None = None
    nonnegative: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        name = self.name
        names = _names(name, "state_names", self.state_names)
        n = len(names)
        if len(set(names)) != n or "t" in names or "u" in names:
            raise ValueError(f"System {name!r}: state_names must be distinct and not 't' or "
                             f"'u', got {names!r}")
        if n % 2:
            raise ValueError(f"System {name!r}: the state is [q, q_dot], so it needs an even "
                             f"number of components; got {n}: {names!r}")
        units = _names(name, "state_units", self.state_units)
        gains = _names(name, "gain_names", self.gain_names)
        wrapped = tuple(bool(w) for w in self.wrapped)
        for what, value in (("state_units", units), ("wrapped", wrapped), ("gain_names", gains)):
            if len(value) != n:
                raise ValueError(f"System {name!r}: {what} must have one entry per state "
                                 f"({n}: {', '.join(names)}), got {len(value)}: {value!r}")
        eqs = {}
        for key, x in dict(self.equilibria).items():
            arr = np.asarray(x, dtype=float)
            if arr.shape != (n,) or not np.isfinite(arr).all():
                raise ValueError(f"System {name!r}: equilibrium {key!r} must be a finite state "
                                 f"of shape ({n},), got {x!r}")
            eqs[str(key)] = tuple(float(v) for v in arr)
        if not eqs:
            raise ValueError(f"System {name!r}: give at least one equilibrium")
        for fname in ("voltage_gain", "dynamics", "linearize", "plant"):
            if not callable(getattr(self, fname)):
                raise TypeError(f"System {name!r}: {fname} must be callable, got "
                                f"{getattr(self, fname)!r}")
        if self.energy is not None and not callable(self.energy):
            raise TypeError(f"System {name!r}: energy must be callable or None")
        half = n // 2
        for what in ("arm", "tilt"):
            i = getattr(self, what)
            if i is not None and (isinstance(i, bool) or not isinstance(i, int)
                                  or not 0 <= i < half):
                raise ValueError(f"System {name!r}: {what} must be the index of a coordinate "
                                 f"(0..{half - 1}: {', '.join(names[:half])}) or None, got {i!r}")
        tilt = self.tilt
        if tilt is None:
            tilt = next((i for i in range(half) if wrapped[i]), 0)
        balance = self.balance
        if balance is None:
            up = [k for k, x in eqs.items()
                  if all(math.isclose(abs(x[i]), math.pi) for i in range(half) if wrapped[i])
                  and any(wrapped[:half])]
            balance = up[0] if up else next(iter(eqs))
        if balance not in eqs:
            raise ValueError(f"System {name!r}: balance must be one of the equilibria "
                             f"{sorted(eqs)}, got {balance!r}")
        if not (isinstance(self.params_type, type) and dataclasses.is_dataclass(self.params_type)):
            raise TypeError(f"System {name!r}: params_type must be a dataclass type, got "
                            f"{self.params_type!r}")
        fields = {f.name for f in dataclasses.fields(self.params_type)}
        nonneg = tuple(self.nonnegative)
        if not set(nonneg) <= fields:
            raise ValueError(f"System {name!r}: nonnegative names {sorted(set(nonneg) - fields)}"
                             f", not fields of {self.params_type.__name__}")
        for key, value in (("state_names", names), ("state_units", units),
                           ("wrapped", wrapped), ("gain_names", gains),
                           ("equilibria", _Equilibria(eqs)), ("tilt", tilt),
                           ("balance", balance), ("nonnegative", nonneg)):
            object.__setattr__(self, key, value)

    # ------------------------------------------------------------------ derived facts
    @property
    def n_states(self) -> int:
        """Number of state components ``n``."""
        return len(self.state_names)

    @property
    def n_coordinates(self) -> int:
        """Number of coordinates ``n/2`` (the rest of the state are their rates)."""
        return len(self.state_names) // 2

    @property
    def wrap_indices(self) -> tuple[int, ...]:
        """Indices of the wrapped components (:attr:`wrapped`)."""
        return tuple(i for i, w in enumerate(self.wrapped) if w)

    def rate_index(self, i: int) -> int:
        """Index of the rate of coordinate ``i`` (``i + n/2``)."""
        return i + self.n_coordinates

    def equilibrium(self, about: str | None = None) -> np.ndarray:
        """The state of the equilibrium named ``about`` (default :attr:`balance`), shape (n,).

        Raises
        ------
        ValueError
            A name that is not one of :attr:`equilibria`.
        """
        about = self.balance if about is None else about
        try:
            return np.array(self.equilibria[about])
        except (KeyError, TypeError):
            raise ValueError(f"about must name an equilibrium of the {self.name} "
                             f"({', '.join(repr(k) for k in self.equilibria)}), got "
                             f"{about!r}") from None

    def deviation(self, x, about: str | None = None) -> np.ndarray:
        """``x - x_eq`` with the wrapped components wrapped to (-pi, pi], shape of ``x``.

        Parameters
        ----------
        x : array_like, shape (..., n)
            States, SI units.
        about : str, optional
            The equilibrium (default :attr:`balance`).
        """
        from ..model import wrap_angle

        d = np.asarray(x, dtype=float) - self.equilibrium(about)
        for i in self.wrap_indices:
            d[..., i] = wrap_angle(d[..., i])
        return d

    def check_params(self, p) -> None:
        """Raise TypeError unless ``p`` is a :attr:`params_type`."""
        if not isinstance(p, self.params_type):
            raise TypeError(f"p must be a {self.params_type.__name__} (the parameters of the "
                            f"{self.name}), got {type(p).__name__}")

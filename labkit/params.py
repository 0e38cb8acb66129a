"""Physical parameters of the rotary inverted pendulum (handout section 1.2, Figure 1).

One frozen dataclass per system, SI units, validated on construction from one table of its
fields (unit, meaning, check) through one shared helper. Everything downstream (model,
simulation, design) takes a :class:`PendulumParams` (the double pendulum a
:class:`DoublePendulumParams`), so a bad number is caught here, once, with a message that
names the field.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from typing import Any

from . import validate

__all__ = ["PendulumParams", "FIELDS", "UNITS", "MAX_JSON_CHARS", "example_params"]

@dataclass(frozen=True)
class _Field:
    """One row of a parameter table: the field's SI unit, what it means (for messages) and its
    check: ``> 0``, or ``>= 0`` for a damping (``damping=True``); ``hint`` is added to the
    message of a refused value."""

    unit: str
    meaning: str
    damping: bool = False
    hint: str = ""


def _check_field(cls: str, name: str, spec: _Field, value: Any) -> float:
    """One field as a float, through the shared validators (:mod:`labkit.validate`)."""
    what = f"{cls}.{name} ({spec.meaning})"
    if spec.damping:
        return validate.real(value, what, unit=spec.unit, low=0.0,
                             hint=" (a damping cannot be negative)")
    return validate.positive(value, what, unit=spec.unit, hint=spec.hint)


def _unknown_message(cls: type, unknown: set[str]) -> str:
    return (f"unknown parameter(s) {', '.join(sorted(unknown))}; {cls.__name__} has "
            f"{', '.join(cls._TABLE)}")


class _TableParams:
    """What the parameter dataclasses share, driven by their table ``_TABLE`` (field name ->
    :class:`_Field`, in the order of the constructor): validation on construction, ``with_``
    and ``to_dict``. A subclass is a frozen dataclass whose fields are the table's keys."""

    _TABLE: dict[str, _Field] = {}

    def __post_init__(self) -> None:
        for name, spec in self._TABLE.items():
            object.__setattr__(self, name, _check_field(type(self).__name__, name, spec,
                                                        getattr(self, name)))

    def with_(self, **changes: float):
        """Return a copy with some fields changed (validated like the constructor)."""
        unknown = set(changes) - set(self._TABLE)
        if unknown:
            raise ValueError(_unknown_message(type(self), unknown))
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, float]:
        """The fields as a plain ``dict`` (SI units, see the class's units table)."""
        return {name: getattr(self, name) for name in self._TABLE}


_ARM_MASS = _Field("kg", "effective point mass at the arm tip (arm, hub and rotor inertia "
                   "over l1^2)")
_ARM_DAMPING = _Field("N m s/rad", "viscous damping of the arm joint", damping=True)
_KM = _Field("N m/V", "gain from computer output (V) to motor torque")
_G = _Field("m/s^2", "gravitational acceleration")

#: The single pendulum's fields (PendulumParams), in the order of the constructor.
_SINGLE_TABLE: dict[str, _Field] = {
    "m1": _ARM_MASS,
    "m2": _Field("kg", "pendulum point mass"),
    "l1": _Field("m", "arm length, motor axis to pendulum joint"),
    "l2": _Field("m", "pendulum length, joint to point mass"),
    "b1": _ARM_DAMPING,
    "b2": _Field("N m s/rad", "viscous damping of the pendulum joint", damping=True),
    "Km": _KM,
    "g": _G,
}
#: Unit of every field, in the order of the constructor.
UNITS: dict[str, str] = {name: spec.unit for name, spec in _SINGLE_TABLE.items()}
FIELDS: tuple[str, ...] = tuple(UNITS)
#: Longest JSON text :meth:`PendulumParams.from_json` reads, characters (a parameter set
#: written by :meth:`PendulumParams.to_json` is about 300).
MAX_JSON_CHARS = 100_000


@dataclass(frozen=True, kw_only=True)
class PendulumParams(_TableParams):
    """Parameters of the handout's point-mass rotary pendulum (Figure 1, eq. (3)-(11)).

    Parameters
    ----------
    m1 : float
        Effective point mass at the arm tip, kg. Not a weighed part: it lumps the arm, the hub
        and the motor rotor inertia divided by ``l1**2`` (identified in handout section 2.1).
    m2 : float
        Pendulum point mass, kg.
    l1 : float
        Arm length from the motor axis to the pendulum joint, m.
    l2 : float
        Pendulum length from its joint to the point mass, m.
    b1, b2 : float
        Viscous damping of the arm and pendulum joints, N m s/rad (handout eq. (7)); >= 0.
    Km : float
        Gain from the computer output to the motor torque, N m/V (``tau = Km * u``).
    g : float, optional
        Gravitational acceleration, m/s^2 (default 9.81).

    Raises
    ------
    ValueError
        (:class:`labkit.validate.InputError`) If a mass, length, ``Km`` or ``g`` is not > 0, a
        damping is negative, or any value is NaN, infinite, too large for a float or not a
        real number (text, bool, complex, a number with an uncertainty, an array). The message
        names the field, its unit and the value.

    Examples
    --------
    >>> p = PendulumParams(m1=0.03, m2=0.018, l1=0.085, l2=0.086, b1=5e-4, b2=2e-6, Km=0.005)
    >>> p.with_(m2=0.02).m2
    0.02
    """

    m1: float
    m2: float
    l1: float
    l2: float
    b1: float
    b2: float
    Km: float
    g: float = 9.81

    _TABLE = _SINGLE_TABLE

    def to_json(self) -> str:
        """JSON text of the fields, with a ``units`` entry for the reader.

        ``PendulumParams.from_json(p.to_json()) == p`` holds exactly (floats are written with
        full precision).
        """
        return json.dumps({**self.to_dict(), "units": UNITS}, indent=2)

    @classmethod
    def from_json(cls, text: str, *, source: str = "JSON text") -> PendulumParams:
        """Build parameters from JSON text written by :meth:`to_json` (or by hand).

        Parameters
        ----------
        text : str or bytes
            At most :data:`MAX_JSON_CHARS` characters: a JSON object with the keys of
            :data:`FIELDS` (``g`` optional); a ``units`` entry, if present, must match
            :data:`UNITS`.
        source : str, optional
            What to call the text in error messages (for example a file name).

        Raises
        ------
        ValueError
            Not text (e.g. a dict), too long, malformed or too deeply nested JSON, a missing or
            unknown key, a unit other than SI, or a value the constructor refuses (text, an
            integer too large for a float, ...); the message names the source and the key.
        """
        if isinstance(text, dict):
            raise ValueError(f"{source}: from_json takes JSON text (a str), got a dict; for a "
                             "dict of parameters use PendulumParams(**d)")
        if isinstance(text, bytes | bytearray):
            try:
                text = bytes(text).decode("utf-8")
            except UnicodeDecodeError as exc:
                raise ValueError(f"{source}: not UTF-8 text ({exc.reason} at byte "
                                 f"{exc.start})") from None
        if not isinstance(text, str):
            raise ValueError(f"{source}: from_json takes JSON text (a str), got "
                             f"{validate.describe(text)}")
        if len(text) > MAX_JSON_CHARS:
            raise ValueError(f"{source}: {len(text)} characters is far too long for a parameter "
                             f"set (at most {MAX_JSON_CHARS}; to_json writes about 300)")
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{source}: not valid JSON ({exc})") from None
        except RecursionError:
            raise ValueError(f"{source}: not a parameter set: the JSON is nested too deeply "
                             "(expected one object of numbers)") from None
        except ValueError:  # an integer of more digits than Python converts (4300)
            raise ValueError(f"{source}: not a parameter set: a number in it has thousands of "
                             "digits") from None
        if not isinstance(data, dict):
            raise ValueError(f"{source}: expected a JSON object of parameters, got "
                             f"{validate.describe(data)}")
        units = data.pop("units", None)
        if units is not None:
            if not isinstance(units, dict):
                raise ValueError(f"{source}: 'units' must be an object like {UNITS}")
            for key, unit in units.items():
                if key in UNITS and unit != UNITS[key]:
                    raise ValueError(
                        f"{source}: {key} is given in {unit!r}, but labkit expects SI "
                        f"{UNITS[key]!r}; convert the value and the unit"
                    )
        unknown = set(data) - set(FIELDS)
        if unknown:
            raise ValueError(f"{source}: {_unknown_message(cls, unknown)}")
        missing = [name for name in FIELDS if name != "g" and name not in data]
        if missing:
            raise ValueError(
                f"{source}: missing {', '.join(missing)} "
                f"({'; '.join(f'{m} in {UNITS[m]}' for m in missing)})"
            )
        try:
            return cls(**data)
        except ValueError as exc:
            raise ValueError(f"{source}: {exc}") from None


def example_params() -> PendulumParams:
    """A plausible benchtop parameter set, for examples and tests.

    Mapped from the Quanser QUBE-Servo 2 catalogue (arm 0.085 m; pendulum rod 0.129 m,
    0.024 kg, which as an equivalent point mass is 3/4 of its mass at 2/3 of its length:
    m2 = 0.018 kg, l2 = 0.086 m; Km = kt/Rm = 0.042/8.4 = 0.005 N m/V), see docs/sources.md
    section 5. m1 and the dampings are mid-range values of the kind identification gives.
    """
    return PendulumParams(
        m1=0.025, m2=0.018, l1=0.085, l2=0.086, b1=4.0e-4, b2=3.0e-6, Km=0.005, g=9.81
    )


# ============================================================================================
# The double rotary pendulum (handout section 4): the arm with a two-link pendulum on it.
# Its own fields and units, checked by the same table-driven helper as PendulumParams's;
# used by labkit.systems.double.

__all__ += ["DoublePendulumParams", "DOUBLE_UNITS", "DOUBLE_FIELDS", "example_double_params"]

#: The double pendulum's fields (DoublePendulumParams), in the order of the constructor: the
#: single pendulum's table with the second link's rows.
_DOUBLE_TABLE: dict[str, _Field] = {
    "m1": _ARM_MASS,
    "m2": _Field("kg", "point mass on the first pendulum link"),
    "m3": _Field("kg", "point mass on the second pendulum link",
                 hint=" (with m3 = 0 the point-mass model's mass matrix is singular: the "
                      "second link has no inertia)"),
    "l1": _Field("m", "arm length, motor axis to the first pendulum joint"),
    "l2": _Field("m", "first joint to the point mass m2"),
    "L2": _Field("m", "first joint to the second joint (length of the first link)"),
    "l3": _Field("m", "second joint to the point mass m3"),
    "b1": _ARM_DAMPING,
    "b2": _Field("N m s/rad", "viscous damping of the first pendulum joint", damping=True),
    "b3": _Field("N m s/rad", "viscous damping of the second pendulum joint", damping=True),
    "Km": _KM,
    "g": _G,
}
#: Unit of every field of :class:`DoublePendulumParams`, in the order of the constructor.
DOUBLE_UNITS: dict[str, str] = {name: spec.unit for name, spec in _DOUBLE_TABLE.items()}
DOUBLE_FIELDS: tuple[str, ...] = tuple(DOUBLE_UNITS)


@dataclass(frozen=True, kw_only=True)
class DoublePendulumParams(_TableParams):
    """Parameters of the point-mass double rotary pendulum (handout section 4).

    The handout's Figure 1 extended by a second link: the arm (effective point mass ``m1`` at
    ``l1``) carries the first link on the joint ``theta2``; the first link carries a point mass
    ``m2`` at ``l2`` and, at ``L2``, the second joint ``theta3`` with the second link, a point
    mass ``m3`` at ``l3``. Conventions and equations: :mod:`labkit.systems.double`.

    Parameters
    ----------
    m1 : float
        Effective point mass at the arm tip, kg (arm, hub and rotor inertia over ``l1**2``).
    m2, m3 : float
        Point masses of the first and second link, kg (> 0: with ``m3 = 0`` the mass matrix
        is singular).
    l1 : float
        Arm length, motor axis to the first pendulum joint, m.
    l2 : float
        First joint to ``m2``, m.
    L2 : float
        First joint to the second joint, m (the first link's length).
    l3 : float
        Second joint to ``m3``, m.
    b1, b2, b3 : float
        Viscous damping of the arm, first and second pendulum joints, N m s/rad; >= 0. ``b3``
        acts on the relative rate ``theta3_dot`` (a joint torque, as eq. (7)).
    Km : float
        Gain from the computer output to the motor torque, N m/V (``tau = Km * u``).
    g : float, optional
        Gravitational acceleration, m/s^2 (default 9.81).

    Raises
    ------
    ValueError
        A mass, length, ``Km`` or ``g`` not > 0, a negative damping, or a value that is NaN,
        infinite or not a real number; the message names the field, its meaning and unit.

    Examples
    --------
    >>> p = example_double_params()
    >>> p.with_(m3=0.02).m3
    0.02
    """

    m1: float
    m2: float
    m3: float
    l1: float
    l2: float
    L2: float
    l3: float
    b1: float
    b2: float
    b3: float
    Km: float
    g: float = 9.81

    _TABLE = _DOUBLE_TABLE

    def single(self) -> PendulumParams:
        """The single pendulum that the arm and the first link form when ``m3 -> 0``.

        Returns
        -------
        PendulumParams
            ``m1, m2, l1, l2, b1, b2, Km, g`` of this set (the second link dropped).
        """
        return PendulumParams(m1=self.m1, m2=self.m2, l1=self.l1, l2=self.l2, b1=self.b1,
                              b2=self.b2, Km=self.Km, g=self.g)


def example_double_params() -> DoublePendulumParams:
    """A plausible benchtop double pendulum, for examples and tests.

    The point-mass equivalent (:func:`labkit.systems.double_rig.equivalent_params`) of the
    nominal simulated double rig ``labkit.systems.double_rig.NOMINAL``, rounded: the QUBE-Servo
    2 arm and motor (``Km = 0.042 / 8.4 = 0.005 N m/V``, back-EMF in ``b1``) with the QUBE's
    0.129 m, 0.024 kg rod as the first link, a 10 g bearing and encoder hub at its tip, and a
    0.20 m, 0.020 kg rod as the second link (docs/sources.md section 5 for the QUBE numbers; the
    second link and the hub are a plausible build, not a catalogue part).
    """
    return DoublePendulumParams(
        m1=0.0396, m2=0.0317, m3=0.015, l1=0.085, l2=0.1099, L2=0.129, l3=0.1333,
        b1=3.6e-4, b2=1.0e-5, b3=1.0e-5, Km=0.005, g=9.81,
    )

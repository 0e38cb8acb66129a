"""Option converters shared by the rig back ends (text from a URL query, or Python values).

Each converter is ``convert(value, name) -> value`` and raises ValueError naming the option
and what would be right. :data:`SETUP_OPTIONS` are the set-up options every back end takes
(they mean the same on the simulated and the real rig).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["DOUBLE_REFERENCES", "DOUBLE_SETUP", "SETUP_OPTIONS", "check_double_setup",
           "to_bool", "to_double_reference", "to_number", "to_optional_length", "to_reference"]


def to_bool(value: Any, name: str) -> bool:
    """Option ``name`` as a bool: True/False, or text 1/0, true/false, yes/no, on/off."""
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, str) and value.strip().lower() in ("1", "true", "yes", "on"):
        return True
    if isinstance(value, str) and value.strip().lower() in ("0", "false", "no", "off"):
        return False
    raise ValueError(f"option {name} must be true or false, got {value!r}")


def to_number(kind: type, low: float | None, strict: bool, unit: str, *, high: float | None = None):
    """A converter to ``kind`` (int or float), finite, above ``low`` (``> low`` if
    ``strict``, else ``>=``; None: no bound) and at most ``high`` (None: no bound); ``unit``
    is named in the messages."""
    def convert(value: Any, name: str):
        text = value
        if isinstance(value, str):
            try:
                value = kind(value.strip())
            except ValueError:
                raise ValueError(
                    f"option {name} must be {'an integer' if kind is int else 'a number'}"
                    f"{' in ' + unit if unit else ''}, got {text!r}"
                ) from None
        if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
            raise ValueError(f"option {name} must be a number{' in ' + unit if unit else ''}, "
                             f"got {text!r}")
        if kind is int and float(value) != int(value):
            raise ValueError(f"option {name} must be an integer, got {text!r}")
        value = kind(value)
        too_low = low is not None and (value <= low if strict else value < low)
        if not math.isfinite(value) or too_low or (high is not None and value > high):
            bound = f"{'>' if strict else '>='} {low:g}" if low is not None else "finite"
            bound += f" and <= {high:g}" if high is not None else ""
            raise ValueError(f"option {name} must be {bound}{' ' + unit if unit else ''}, "
                             f"got {text!r}")
        return value
    return convert


def to_reference(value: Any, name: str) -> str:
    """Option ``name`` as a theta2 reference of the PD law: ``"down"`` or ``"up"``."""
    if value not in ("down", "up"):
        raise ValueError(
            f"option {name} must be 'down' (theta2 measured from hanging) or 'up' (from "
            f"upright) for the PD law, got {value!r}"
        )
    return value


#: The double rig's equilibria, the references its six-state law is measured from (the keys
#: of :data:`labkit.systems.double.EQUILIBRIA` and of the protocol's reference byte; a test
#: keeps the three the same).
DOUBLE_REFERENCES = ("down-down", "up-up", "down-up", "up-down")


def to_double_reference(value: Any, name: str) -> str:
    """Option ``name`` as the double rig's reference: one of :data:`DOUBLE_REFERENCES`."""
    if isinstance(value, str) and value.strip() in DOUBLE_REFERENCES:
        return value.strip()
    raise ValueError(
        f"option {name} must be one of {', '.join(DOUBLE_REFERENCES)} (the equilibrium the "
        f"double rig's six-state law is measured from; links=2 only), got {value!r}")


#: The single rig's set-up options and the one value each has on the double rig: both links
#: attached, no added mass, the arm free (the law's equilibrium is ``reference``).
DOUBLE_SETUP = {"pendulum": True, "m0": 0.0, "r0": 0.0, "theta2_reference": "down",
                "arm_held": False}


def check_double_setup(changes: dict[str, Any]) -> None:
    """Refuse a ``configure(**changes)`` of the double rig that asks for another set-up.

    Raises
    ------
    TypeError
        A setting that no rig has.
    ValueError
        A single-rig setting with another value than the double rig has.
    """
    unknown = sorted(set(changes) - set(DOUBLE_SETUP))
    if unknown:
        raise TypeError(f"configure() got unknown setting(s) {', '.join(unknown)}; the "
                        "double rig takes reference")
    bad = sorted(k for k, v in changes.items() if v is not None and v != DOUBLE_SETUP[k])
    if bad:
        raise ValueError(
            f"{', '.join(bad)} cannot change on the double rig (links=2): both links are "
            "attached, there is no added mass and no held arm; its law's equilibrium is "
            "configure(reference=...)")


def to_optional_length(value: Any, name: str) -> float | None:
    """Option ``name`` as a length >= 0 in m, or None (None, empty or "none": unknown)."""
    if value is None or (isinstance(value, str) and value.strip().lower() in ("", "none")):
        return None
    return to_number(float, 0.0, False, "m")(value, name)


#: Set-up options of every back end: name -> (converter, default, description).
SETUP_OPTIONS: dict[str, tuple[Callable[[Any, str], Any], Any, str]] = {
    "pendulum": (to_bool, True, "pendulum attached"),
    "m0": (to_number(float, 0, False, "kg"), 0.0, "added mass on the arm, kg"),
    "theta2_reference": (to_reference, "down", "'down' or 'up': zero of theta2 in the PD law"),
    "arm_held": (to_bool, False, "the arm is held still by hand (pendulum free swing)"),
}

"""The handout's single rotary pendulum as a :class:`labkit.systems.System`.

One job: say what the generic parts of labkit need to know about the single pendulum; the
numbers come from :mod:`labkit.model` (the numeric home of handout eq. (9)-(16)) and the
compiled plant from :mod:`labkit.plants` (the point-mass model of eq. (8)-(11), input the
computer output in V). Nothing is computed here.

State ``x = [theta1, theta2, theta1_dot, theta2_dot]`` in rad and rad/s, ``theta2 = 0``
hanging and ``pi`` upright (handout eq. (3)); the input is the motor torque ``tau = Km u``
(N m, eq. (17)); the rig gains are ``Kp1, Kp2, Kd1, Kd2`` (eq. (17), (27)).
"""

from __future__ import annotations

import math

from .. import model
from ..data import GAIN_NAMES
from ..params import PendulumParams
from ..plants import point_mass_plant
from . import System

__all__ = ["SINGLE"]


def _voltage_gain(p: PendulumParams) -> float:
    """Torque per volt of computer output, ``Km`` in N m/V (``tau = Km u``, eq. (17))."""
    return p.Km


#: The handout's rotary pendulum (sections 1-3).
SINGLE = System(
    name="rotary pendulum",
    state_names=model.STATE_NAMES,
    state_units=model.STATE_UNITS,
    wrapped=(False, True, False, False),
    equilibria={"down": (0.0, 0.0, 0.0, 0.0), "up": (0.0, math.pi, 0.0, 0.0)},
    input_name="tau",
    input_unit="N m",
    voltage_gain=_voltage_gain,
    dynamics=model.dynamics,
    linearize=model.linearize,
    energy=model.energy,
    plant=point_mass_plant,
    gain_names=GAIN_NAMES,
    params_type=PendulumParams,
    arm=0,
    tilt=1,
    balance="up",
    nonnegative=("b1", "b2"),
)

"""The lab's set-ups as plants for the engine (:class:`labkit.simulate.Plant`).

One job: turn parameters and a set-up (pendulum attached or removed, an added mass on the arm,
the arm held by hand, Coulomb friction) into a compiled plant for :mod:`labkit.simulate`, and
the set-up's pendulum-down linearization. The equations are the handout's point-mass model,
eq. (8)-(11), with the arm alone of eq. (18) and the added mass of eq. (22); there is one
compiled right-hand side (:func:`lumped_plant`'s) for all of them, the point-mass model of
:func:`point_mass_plant` included, and the simulated rig's rod pendulum
(:func:`labkit.rig.sim.true_plant`) runs on it too. Its reference is
:func:`labkit.model.dynamics` (a test compares the two), and the arm inertia
``m1 l1^2 + m0 r0^2`` is :func:`labkit.model.arm_inertia` (the one numeric home of eq. (22)).
The input of every plant here is the computer output ``u`` in V (``tau = Km u``).

State ``x = [theta1, theta2, theta1_dot, theta2_dot]`` in rad and rad/s, ``theta2 = 0`` hanging
(handout eq. (3)).
"""

from __future__ import annotations

import math

import numpy as np

from .model import STATE_NAMES, arm_inertia
from .params import PendulumParams
from .simulate import Plant, plant_rhs

__all__ = [
    "VELOCITY_EPS",
    "point_mass_plant",
    "lumped_plant",
    "configured_plant",
    "configured_linear_model",
]

#: Velocity scale of the smoothed Coulomb friction ``Tc tanh(v / VELOCITY_EPS)`` that
#: :func:`configured_plant` can add, rad/s (the same smoothing as the simulated rig's).
VELOCITY_EPS = 1e-3

_MODE_FULL, _MODE_NO_PENDULUM, _MODE_ARM_HELD = 0.0, 1.0, 2.0


@plant_rhs
def _configured_rhs(x, u, c, out):  # pragma: no cover - compiled
    # The rotary pendulum's one compiled right-hand side: handout eq. (8)-(11) solved for the
    # accelerations exactly as model.dynamics (the reference; tests compare the two), in one of
    # three set-ups, with optional smoothed Coulomb friction.
    # c = [a0, jp, c12, gk, b1, b2, km, tc1, tc2, veps, mode]:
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


def point_mass_plant(p: PendulumParams) -> Plant:
    """The handout's point-mass model (eq. (8)-(11), :func:`labkit.model.dynamics`) as a
    :class:`Plant` whose input is the computer output ``u`` in V (``tau = Km * u``).

    It is :func:`configured_plant` with the pendulum attached, no added mass and no Coulomb
    friction: one compiled right-hand side for every set-up.

    Parameters
    ----------
    p : PendulumParams

    Returns
    -------
    Plant

    Raises
    ------
    TypeError
        ``p`` not a PendulumParams.
    """
    if not isinstance(p, PendulumParams):
        raise TypeError(f"p must be a PendulumParams, got {type(p).__name__}")
    plant = configured_plant(p)
    return Plant(plant.rhs, plant.params, plant.state_names, "point-mass model")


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
    :func:`point_mass_plant` (the same right-hand side and numbers).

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
    # the arm's inertia about the motor axis, handout eq. (22): with the pendulum attached
    # its mass m2 sits at the arm tip
    a0 = arm_inertia(p.m1 + p.m2 if pendulum else p.m1, p.l1, m0, r0)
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
        J = arm_inertia(p.m1, p.l1, m0, r0)  # handout eq. (22)
        A[0, 2] = 1.0
        A[2, 2] = -p.b1 / J
        B[2, 0] = p.Km / J
    else:
        A, B = linearize(p.with_(m1=p.m1 + m0 * r0**2 / p.l1**2), "down", input="voltage")
    return A, B



"""The double rotary pendulum (handout section 4) as a system of the seam.

One job: the point-mass model of the arm with a two-link pendulum on it - its state, equilibria,
input map, nonlinear dynamics, analytic linearization, energy and compiled plant - as plain
module-level functions and constants that fill in the contract of :mod:`labkit.systems`
(:func:`system` returns them as one mapping).

Model (the symbolic derivation is :mod:`labkit.derivation_double`)
-----------------------------------------------------------------
The handout's Figure 1 and eq. (3)-(11) extended by a second link: the arm (effective point mass
``m1`` at ``l1``) carries the first link on the joint ``theta2``; the first link has a point
mass ``m2`` at ``l2`` and the second joint at ``L2``; the second link has a point mass ``m3`` at
``l3``. ``theta3`` is the second link's angle *relative to the first* (what an encoder on the
second joint reads), same sense as ``theta2``: the second link hangs at ``theta2 + theta3`` from
the downward vertical. State, SI units (rad, rad/s)::

    x = [theta1, theta2, theta3, theta1_dot, theta2_dot, theta3_dot]

``theta2 = 0`` is the first link hanging and ``pi`` upright (eq. (3)); ``theta3 = 0`` is the
links in line. Equations of motion ``M(q) qdd + C(q, qd) qd + N(q, qd) = [tau, 0, 0]`` with the
joint torques of eq. (7) extended, ``Q = [tau - b1 theta1', -b2 theta2', -b3 theta3']``.

Every function works in *lumped coefficients* of the links (their mass moments), which is what
the point masses and the simulated rig's rigid rods (:mod:`labkit.systems.double_rig`) have in
common, so one compiled right-hand side serves both:

==========  ============================================  ==================================
name        point masses                                  meaning
==========  ============================================  ==================================
``a0``      ``l1^2 (m1 + m2 + m3)``                       arm inertia, all link masses at
                                                          the arm tip, kg m^2
``I2``      ``m2 l2^2 + m3 L2^2``                         first link about its joint, kg m^2
``h2``      ``m2 l2 + m3 L2``                             its first mass moment, kg m
``I3``      ``m3 l3^2``                                   second link about its joint, kg m^2
``h3``      ``m3 l3``                                     its first mass moment, kg m
``k23``     ``m3 L2 l3``                                  coupling of the links, kg m^2
==========  ============================================  ==================================

Input: the model's input is the motor torque ``tau`` in N m; the compiled plant's input is the
computer output ``u`` in V with ``tau = Km u`` (:func:`voltage_gain`, docs/errata.md item 4).
Equilibria (:data:`EQUILIBRIA`): ``"down-down"``, ``"up-up"``, ``"up-down"``, ``"down-up"``
(first word the first link, second word the second link). :func:`linearize` gives ``A, B`` in
the deviation from the equilibrium, ``phi2 = theta2 - theta2_eq`` and ``phi3 = theta3 -
theta3_eq`` measured in the same sense as the angles (as the handout's eq. (12)-(16) and
docs/errata.md item 3); controllers act on that deviation with ``phi2, phi3`` wrapped to
(-pi, pi] (:func:`feedback`).

All NumPy functions take one state (shape ``(6,)``) or any batch (shape ``(..., 6)``).
"""

from __future__ import annotations

import math
from typing import Any, Literal, NamedTuple

import numpy as np

from ..params import DoublePendulumParams
from ..simulate import VELOCITY_EPS, LinearFeedback, Plant, plant_rhs
from . import System

__all__ = [
    "NAME",
    "STATE_NAMES",
    "STATE_UNITS",
    "WRAPPED",
    "EQUILIBRIA",
    "INPUT_NAME",
    "INPUT_UNIT",
    "GAIN_NAMES",
    "GAIN_UNITS",
    "PARAMS_TYPE",
    "Coefficients",
    "coefficients",
    "voltage_gain",
    "equilibrium",
    "mass_matrix",
    "mass_matrix_derivatives",
    "coriolis_matrix",
    "n_vector",
    "dynamics",
    "energy",
    "vertical_angular_momentum",
    "linearize",
    "open_loop_poles",
    "deviation",
    "lumped_plant",
    "plant",
    "feedback",
    "system",
]

NAME = "double rotary pendulum"
#: State names (DataFrame columns), in the order of ``x``.
STATE_NAMES: tuple[str, ...] = (
    "theta1", "theta2", "theta3", "theta1_dot", "theta2_dot", "theta3_dot")
STATE_UNITS: tuple[str, ...] = ("rad", "rad", "rad", "rad/s", "rad/s", "rad/s")
#: Which state components are angles whose deviation from an equilibrium a controller wraps.
#: theta1 is not wrapped: the arm's angle is continuous on the rig.
WRAPPED: tuple[bool, ...] = (False, True, True, False, False, False)
_WRAP_INDICES = tuple(i for i, w in enumerate(WRAPPED) if w)

#: The four equilibria (both links at rest, arm at 0), name -> state ``(6,)``.
EQUILIBRIA: dict[str, np.ndarray] = {
    "down-down": np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
    "up-up": np.array([0.0, math.pi, 0.0, 0.0, 0.0, 0.0]),
    "up-down": np.array([0.0, math.pi, math.pi, 0.0, 0.0, 0.0]),
    "down-up": np.array([0.0, 0.0, math.pi, 0.0, 0.0, 0.0]),
}
for _x in EQUILIBRIA.values():
    _x.setflags(write=False)
_ALIASES = {"up": "up-up", "down": "down-down"}

INPUT_NAME = "tau"
INPUT_UNIT = "N m"
#: Rig gains in state order: ``u = -(Kp1 theta1 + Kp2 phi2 + Kp3 phi3 + Kd1 theta1_dot + Kd2
#: phi2_dot + Kd3 phi3_dot)`` in V (handout eq. (17) extended to six states).
GAIN_NAMES: tuple[str, ...] = ("Kp1", "Kp2", "Kp3", "Kd1", "Kd2", "Kd3")
GAIN_UNITS: dict[str, str] = {n: ("V/rad" if n.startswith("Kp") else "V s/rad")
                              for n in GAIN_NAMES}
PARAMS_TYPE = DoublePendulumParams

About = Literal["down-down", "up-up", "up-down", "down-up", "up", "down"]
Input = Literal["torque", "voltage"]


class Coefficients(NamedTuple):
    """Lumped coefficients of the double pendulum (module docstring table), SI units."""

    a0: float
    """Arm inertia with all link masses at the arm tip, kg m^2."""
    I2: float
    """First link's inertia about its joint (with the second link's mass at its end), kg m^2."""
    h2: float
    """First link's first mass moment about its joint, kg m."""
    I3: float
    """Second link's inertia about its joint, kg m^2."""
    h3: float
    """Second link's first mass moment about its joint, kg m."""
    k23: float
    """Coupling ``h3 L2`` of the two links, kg m^2."""
    l1: float
    """Arm length, m."""
    g: float
    """Gravitational acceleration, m/s^2."""
    b1: float
    """Arm damping, N m s/rad."""
    b2: float
    """First joint damping, N m s/rad."""
    b3: float
    """Second joint damping (on the relative rate), N m s/rad."""
    Km: float
    """Torque per volt, N m/V."""


def _params(p: Any) -> DoublePendulumParams:
    if not isinstance(p, DoublePendulumParams):
        raise TypeError(
            f"p must be a labkit.params.DoublePendulumParams (the double pendulum's point "
            f"masses, lengths and dampings), got {type(p).__name__}"
        )
    return p


def coefficients(p: DoublePendulumParams) -> Coefficients:
    """The lumped coefficients of the point-mass model (module docstring table).

    Parameters
    ----------
    p : DoublePendulumParams

    Returns
    -------
    Coefficients
    """
    p = _params(p)
    return Coefficients(
        a0=p.l1**2 * (p.m1 + p.m2 + p.m3),
        I2=p.m2 * p.l2**2 + p.m3 * p.L2**2,
        h2=p.m2 * p.l2 + p.m3 * p.L2,
        I3=p.m3 * p.l3**2,
        h3=p.m3 * p.l3,
        k23=p.m3 * p.L2 * p.l3,
        l1=p.l1, g=p.g, b1=p.b1, b2=p.b2, b3=p.b3, Km=p.Km,
    )


def voltage_gain(p: DoublePendulumParams) -> float:
    """``Km``: the motor torque per volt of computer output, N m/V (``tau = Km u``)."""
    return _params(p).Km


def _about(about: Any) -> str:
    name = _ALIASES.get(about, about) if isinstance(about, str) else about
    if not isinstance(name, str) or name not in EQUILIBRIA:
        raise ValueError(
            f"about must be one of {', '.join(repr(k) for k in EQUILIBRIA)} (first word the "
            f"first link, second word the second link; 'up' and 'down' mean 'up-up' and "
            f"'down-down'), got {about!r}"
        )
    return name


def equilibrium(about: About = "up-up") -> np.ndarray:
    """The state of a named equilibrium, shape (6,), rad (a copy of :data:`EQUILIBRIA`'s)."""
    return EQUILIBRIA[_about(about)].copy()


def _state(x) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim < 1 or x.shape[-1] != 6:
        raise ValueError(
            "x must have shape (6,) or (..., 6): [theta1, theta2, theta3, theta1_dot, "
            f"theta2_dot, theta3_dot] in rad and rad/s, got shape {x.shape}"
        )
    return x


def _q(q, what: str = "q") -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.ndim < 1 or q.shape[-1] != 3:
        raise ValueError(
            f"{what} must have shape (3,) or (..., 3) (theta1, theta2, theta3 in rad or their "
            f"rates in rad/s), got shape {q.shape}"
        )
    return q


def _trig(q):
    th2, th3 = q[..., 1], q[..., 2]
    psi = th2 + th3
    return np.sin(th2), np.cos(th2), np.sin(th3), np.cos(th3), np.sin(psi), np.cos(psi)


def _sym3(m11, m12, m13, m22, m23, m33) -> np.ndarray:
    m11, m12, m13, m22, m23, m33 = np.broadcast_arrays(m11, m12, m13, m22, m23, m33)
    return np.stack([np.stack([m11, m12, m13], -1), np.stack([m12, m22, m23], -1),
                     np.stack([m13, m23, m33], -1)], -2)


def _mass(c: Coefficients, q) -> np.ndarray:
    s2, c2, _, c3, sp, cp = _trig(q)
    return _sym3(
        c.a0 + c.I2 * s2**2 + c.I3 * sp**2 + 2 * c.k23 * s2 * sp,
        c.l1 * (c.h2 * c2 + c.h3 * cp),
        c.l1 * c.h3 * cp,
        c.I2 + c.I3 + 2 * c.k23 * c3,
        c.I3 + c.k23 * c3,
        np.full_like(s2, c.I3),
    )


def mass_matrix(p: DoublePendulumParams, q) -> np.ndarray:
    """Inertia matrix ``M(q)`` (handout eq. (9) extended to the second link), kg m^2.

    ``M11 = a0 + I2 sin^2 th2 + I3 sin^2 psi + 2 k23 sin th2 sin psi``,
    ``M12 = l1 (h2 cos th2 + h3 cos psi)``, ``M13 = l1 h3 cos psi``,
    ``M22 = I2 + I3 + 2 k23 cos th3``, ``M23 = I3 + k23 cos th3``, ``M33 = I3`` with
    ``psi = th2 + th3`` and the coefficients of :func:`coefficients`. For ``m3 -> 0`` the upper
    left 2 x 2 block is eq. (9).

    Parameters
    ----------
    p : DoublePendulumParams
    q : array_like, shape (3,) or (..., 3)
        Joint angles ``(theta1, theta2, theta3)``, rad.

    Returns
    -------
    ndarray, shape (3, 3) or (..., 3, 3)
    """
    return _mass(coefficients(p), _q(q))


def _mass_derivatives(c: Coefficients, q) -> np.ndarray:
    s2, c2, s3, _, sp, cp = _trig(q)
    d2 = 2 * c.I2 * s2 * c2 + 2 * c.I3 * sp * cp + 2 * c.k23 * (c2 * sp + s2 * cp)
    d3 = 2 * c.I3 * sp * cp + 2 * c.k23 * s2 * cp
    e2 = c.l1 * (c.h2 * s2 + c.h3 * sp)
    e3 = c.l1 * c.h3 * sp
    zero = np.zeros_like(s2)
    dth2 = _sym3(d2, -e2, -e3, zero, zero, zero)
    dth3 = _sym3(d3, -e3, -e3, -2 * c.k23 * s3, -c.k23 * s3, zero)
    return np.stack([_sym3(zero, zero, zero, zero, zero, zero), dth2, dth3], axis=-3)


def mass_matrix_derivatives(p: DoublePendulumParams, q) -> np.ndarray:
    """``dM/dq_i`` for i = 1..3 (theta1 is cyclic: the first is zero), kg m^2/rad.

    Returns
    -------
    ndarray, shape (3, 3, 3) or (..., 3, 3, 3)
        ``out[..., i, k, j] = dM_kj / dq_i``.
    """
    return _mass_derivatives(coefficients(p), _q(q))


def _coriolis(c: Coefficients, q, dq) -> np.ndarray:
    D = _mass_derivatives(c, q)
    return 0.5 * (np.einsum("...ikj,...i->...kj", D, dq) + np.einsum("...jki,...i->...kj", D, dq)
                  - np.einsum("...kij,...i->...kj", D, dq))


def coriolis_matrix(p: DoublePendulumParams, q, dq) -> np.ndarray:
    """Coriolis and centrifugal matrix ``C(q, qd)`` (handout eq. (10) extended), kg m^2/s.

    The Christoffel form ``C_kj = sum_i 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k) qd_i``, so
    ``dM/dt - 2 C`` is skew-symmetric (docs/errata.md item 2 for the single pendulum).

    Parameters
    ----------
    q, dq : array_like, shape (3,) or (..., 3)
        Joint angles (rad) and rates (rad/s).

    Returns
    -------
    ndarray, shape (3, 3) or (..., 3, 3)
    """
    q, dq = _q(q), _q(dq, "dq")
    return _coriolis(coefficients(p), q, dq)


def _gravity(c: Coefficients, q) -> np.ndarray:
    s2, _, _, _, sp, _ = _trig(q)
    return np.stack(np.broadcast_arrays(np.zeros_like(s2), c.g * (c.h2 * s2 + c.h3 * sp),
                                        c.g * c.h3 * sp), axis=-1)


def n_vector(p: DoublePendulumParams, q, dq) -> np.ndarray:
    """Damping and gravity vector ``N(q, qd)`` (handout eq. (11) extended), N m:
    ``[b1 th1', b2 th2' + g (h2 sin th2 + h3 sin psi), b3 th3' + g h3 sin psi]``."""
    c = coefficients(p)
    q, dq = _q(q), _q(dq, "dq")
    return _gravity(c, q) + dq * np.array([c.b1, c.b2, c.b3])


def _accelerations(c: Coefficients, x, tau) -> np.ndarray:
    q, dq = x[..., :3], x[..., 3:]
    M = _mass(c, q)
    rhs = -np.einsum("...kj,...j->...k", _coriolis(c, q, dq), dq) - _gravity(c, q)
    rhs = rhs - dq * np.array([c.b1, c.b2, c.b3])
    rhs[..., 0] += tau
    return np.linalg.solve(M, rhs[..., None])[..., 0]


def dynamics(p: DoublePendulumParams, x, tau=0.0) -> np.ndarray:
    """State derivative of the nonlinear model: ``M qdd = [tau, 0, 0] - C qd - N``.

    Parameters
    ----------
    p : DoublePendulumParams
    x : array_like, shape (6,) or (..., 6)
        ``[theta1, theta2, theta3, theta1_dot, theta2_dot, theta3_dot]``, rad and rad/s.
    tau : float or array_like broadcastable to ``x.shape[:-1]``
        Motor torque on the arm, N m (not volts: ``tau = Km u``).

    Returns
    -------
    ndarray, same shape as ``x``
        ``[theta1_dot, theta2_dot, theta3_dot, theta1_ddot, theta2_ddot, theta3_ddot]``.

    Raises
    ------
    ValueError
        A state not of shape (..., 6), or a torque that does not broadcast to the batch.
    """
    c = coefficients(p)
    x = _state(x)
    tau = np.asarray(tau, dtype=float)
    try:
        tau = np.broadcast_to(tau, x.shape[:-1])
    except ValueError:
        raise ValueError(
            f"tau (N m) must be a scalar or broadcast to the batch shape {x.shape[:-1]}, got "
            f"shape {tau.shape}"
        ) from None
    acc = _accelerations(c, x, tau)
    return np.concatenate([x[..., 3:], acc], axis=-1)


def energy(p: DoublePendulumParams, x) -> np.ndarray:
    """Total mechanical energy ``1/2 qd^T M qd + V`` in J, zero hanging at rest (handout
    eq. (5)-(6) extended): ``V = g (h2 (1 - cos th2) + h3 (1 - cos(th2 + th3)))``.

    Returns
    -------
    float or ndarray, shape ``x.shape[:-1]``
    """
    c = coefficients(p)
    x = _state(x)
    q, dq = x[..., :3], x[..., 3:]
    _, c2, _, _, _, cp = _trig(q)
    T = 0.5 * np.einsum("...k,...kj,...j->...", dq, _mass(c, q), dq)
    return T + c.g * (c.h2 * (1 - c2) + c.h3 * (1 - cp))


def vertical_angular_momentum(p: DoublePendulumParams, x) -> np.ndarray:
    """Angular momentum about the motor axis, ``(M qd)_1``, kg m^2/s; conserved for
    ``tau = 0`` and ``b1 = b2 = b3 = 0`` (theta1 is cyclic)."""
    c = coefficients(p)
    x = _state(x)
    return np.einsum("...j,...j->...", _mass(c, x[..., :3])[..., 0, :], x[..., 3:])


def _linearize_coefficients(c: Coefficients, name: str) -> tuple[np.ndarray, np.ndarray]:
    th2, th3 = EQUILIBRIA[name][1], EQUILIBRIA[name][2]
    s2 = round(math.cos(th2))  # +1 hanging, -1 upright
    sp = round(math.cos(th2 + th3))
    s3 = s2 * sp  # cos(theta3)
    # M at the equilibrium (all sines zero) and the stiffness dN/dq of the gravity terms
    M0 = np.array([
        [c.a0, c.l1 * (c.h2 * s2 + c.h3 * sp), c.l1 * c.h3 * sp],
        [c.l1 * (c.h2 * s2 + c.h3 * sp), c.I2 + c.I3 + 2 * c.k23 * s3, c.I3 + c.k23 * s3],
        [c.l1 * c.h3 * sp, c.I3 + c.k23 * s3, c.I3],
    ])
    K = c.g * np.array([[0.0, 0.0, 0.0],
                        [0.0, c.h2 * s2 + c.h3 * sp, c.h3 * sp],
                        [0.0, c.h3 * sp, c.h3 * sp]])
    D = np.diag([c.b1, c.b2, c.b3])
    Minv = np.linalg.inv(M0)
    A = np.zeros((6, 6))
    A[:3, 3:] = np.eye(3)
    A[3:, :3] = -Minv @ K
    A[3:, 3:] = -Minv @ D
    B = np.zeros((6, 1))
    B[3:, 0] = Minv[:, 0]
    return A, B


def linearize(p: DoublePendulumParams, about: About = "up-up", input: Input = "torque"
              ) -> tuple[np.ndarray, np.ndarray]:
    """Analytic linearization ``x_dot = A x + B u`` about a named equilibrium.

    At an equilibrium the rates are zero and the sines of the link angles vanish, so the
    Coriolis terms (quadratic in the rates) drop out and ``A = [[0, I], [-M0^-1 Kg, -M0^-1
    D]]``, ``B = [0; M0^-1 e1]`` with the mass matrix ``M0`` there (``cos th2, cos(th2 + th3)
    = +-1``), the gravity stiffness ``Kg = dN/dq`` and the dampings ``D = diag(b1, b2, b3)``:
    handout eq. (12)-(16) for the two-link pendulum. The state is the deviation ``[theta1,
    phi2, phi3, theta1_dot, phi2_dot, phi3_dot]`` from the equilibrium (same sense as the
    angles, docs/errata.md item 3). For ``m3 -> 0`` the rows and columns of theta1, theta2 are
    eq. (16) (about "up-up") and the prelab's pendulum-down matrices (about "down-down").

    Parameters
    ----------
    p : DoublePendulumParams
    about : {"up-up", "down-down", "up-down", "down-up"} (or "up", "down")
    input : {"torque", "voltage"}
        ``"torque"``: u is tau in N m. ``"voltage"``: u is the computer output in V and
        ``B_u = Km B_tau`` (docs/errata.md item 4).

    Returns
    -------
    A : ndarray, shape (6, 6)
    B : ndarray, shape (6, 1)
    """
    name = _about(about)
    if input not in ("torque", "voltage"):
        raise ValueError(f"input must be 'torque' (N m) or 'voltage' (V), got {input!r}")
    c = coefficients(p)
    A, B = _linearize_coefficients(c, name)
    return (A, c.Km * B) if input == "voltage" else (A, B)


def open_loop_poles(p: DoublePendulumParams, about: About = "up-up") -> np.ndarray:
    """Eigenvalues of ``A`` about an equilibrium (handout eq. (24)), sorted by real part, 1/s.

    Up-up has two unstable real poles (both links fall), up-down and down-up one each, and
    down-down none (two lightly damped swing modes); theta1 gives a pole at 0 in every case.
    """
    A, _ = linearize(p, about)
    poles = np.linalg.eigvals(A)
    return poles[np.lexsort((poles.imag, poles.real))]


def deviation(x, about: About = "up-up") -> np.ndarray:
    """``x - x_eq`` with ``phi2, phi3`` wrapped to (-pi, pi] (what a controller acts on)."""
    x = _state(x)
    d = x - EQUILIBRIA[_about(about)]
    for i in _WRAP_INDICES:
        d[..., i] = np.pi - np.mod(np.pi - d[..., i], 2 * np.pi)
    return d


# ----------------------------------------------------------------------- the compiled plant


@plant_rhs
def _double_rhs(x, u, c, out):  # pragma: no cover - compiled
    # M qdd = [Km u, 0, 0] - C qd - N - Coulomb, written out in the lumped coefficients
    # c = [a0, I2, h2, I3, h3, k23, l1, g, b1, b2, b3, Km, fc1, fc2, fc3, veps]; the bias
    # C qd = dM/dt qd - 1/2 d(qd^T M qd)/dq. model: labkit.systems.double.dynamics (tests
    # compare the two).
    a0, I2, h2, I3, h3, k, l1, g = c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]
    b1, b2, b3, km, fc1, fc2, fc3, veps = c[8], c[9], c[10], c[11], c[12], c[13], c[14], c[15]
    s2 = math.sin(x[1])
    c2 = math.cos(x[1])
    s3 = math.sin(x[2])
    c3 = math.cos(x[2])
    sp = s2 * c3 + c2 * s3
    cp = c2 * c3 - s2 * s3
    w1 = x[3]
    w2 = x[4]
    w3 = x[5]
    m11 = a0 + I2 * s2 * s2 + I3 * sp * sp + 2.0 * k * s2 * sp
    m12 = l1 * (h2 * c2 + h3 * cp)
    m13 = l1 * h3 * cp
    m22 = I2 + I3 + 2.0 * k * c3
    m23 = I3 + k * c3
    m33 = I3
    d2 = 2.0 * I2 * s2 * c2 + 2.0 * I3 * sp * cp + 2.0 * k * (c2 * sp + s2 * cp)
    d3 = 2.0 * I3 * sp * cp + 2.0 * k * s2 * cp
    e2 = l1 * (h2 * s2 + h3 * sp)
    e3 = l1 * h3 * sp
    md11 = d2 * w2 + d3 * w3
    md12 = -e2 * w2 - e3 * w3
    md13 = -e3 * (w2 + w3)
    md22 = -2.0 * k * s3 * w3
    md23 = -k * s3 * w3
    q1 = md11 * w1 + md12 * w2 + md13 * w3
    q2 = (md12 * w1 + md22 * w2 + md23 * w3
          - (0.5 * d2 * w1 * w1 - e2 * w1 * w2 - e3 * w1 * w3))
    q3 = (md13 * w1 + md23 * w2
          - (0.5 * d3 * w1 * w1 - e3 * w1 * w2 - e3 * w1 * w3 - k * s3 * w2 * w2
             - k * s3 * w2 * w3))
    f1 = b1 * w1
    f2 = b2 * w2
    f3 = b3 * w3
    if fc1 != 0.0:
        f1 += fc1 * math.tanh(w1 / veps)
    if fc2 != 0.0:
        f2 += fc2 * math.tanh(w2 / veps)
    if fc3 != 0.0:
        f3 += fc3 * math.tanh(w3 / veps)
    r1 = km * u - f1 - q1
    r2 = -f2 - q2 - g * (h2 * s2 + h3 * sp)
    r3 = -f3 - q3 - g * h3 * sp
    # symmetric 3 x 3 solve by cofactors
    c11 = m22 * m33 - m23 * m23
    c12 = m13 * m23 - m12 * m33
    c13 = m12 * m23 - m13 * m22
    c22 = m11 * m33 - m13 * m13
    c23 = m12 * m13 - m11 * m23
    c33 = m11 * m22 - m12 * m12
    det = m11 * c11 + m12 * c12 + m13 * c13
    out[0] = w1
    out[1] = w2
    out[2] = w3
    out[3] = (c11 * r1 + c12 * r2 + c13 * r3) / det
    out[4] = (c12 * r1 + c22 * r2 + c23 * r3) / det
    out[5] = (c13 * r1 + c23 * r2 + c33 * r3) / det


def lumped_plant(c: Coefficients, *, coulomb: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 name: str = "double pendulum") -> Plant:
    """The double pendulum in lumped coefficients as a :class:`labkit.simulate.Plant`.

    One compiled right-hand side for the point-mass model (:func:`plant`) and the simulated
    rig's rigid rods (:func:`labkit.systems.double_rig.true_plant`). Input: the computer output
    ``u`` in V (``tau = Km u``).

    Parameters
    ----------
    c : Coefficients
    coulomb : (float, float, float), optional
        Coulomb friction torques of the three joints, N m, added as ``fc tanh(v /
        VELOCITY_EPS)`` (:data:`labkit.simulate.VELOCITY_EPS`, as the single pendulum's).
    name : str, optional

    Returns
    -------
    Plant
        State names :data:`STATE_NAMES`.
    """
    if not isinstance(c, Coefficients):
        raise TypeError(f"c must be labkit.systems.double.Coefficients, got {type(c).__name__}")
    try:
        fc = tuple(float(v) for v in coulomb)
    except (TypeError, ValueError):
        raise ValueError(f"coulomb must be three torques (N m), got {coulomb!r}") from None
    if len(fc) != 3 or not all(math.isfinite(v) and v >= 0 for v in fc):
        raise ValueError(
            f"coulomb must be three Coulomb friction torques >= 0 N m (arm, first and second "
            f"joint), got {coulomb!r}"
        )
    for field, value in c._asdict().items():
        if not math.isfinite(value) or (value < 0 if field.startswith("b") else value <= 0):
            raise ValueError(f"coefficient {field} must be finite and "
                             f"{'>= 0' if field.startswith('b') else '> 0'}, got {value!r}")
    vec = np.array([*c, *fc, VELOCITY_EPS])
    return Plant(_double_rhs, vec, STATE_NAMES, name)


def plant(p: DoublePendulumParams) -> Plant:
    """The point-mass double pendulum as a compiled :class:`labkit.simulate.Plant` for the
    engine (:func:`labkit.simulate.simulate_plant`, :func:`labkit.simulate.simulate_batch`);
    input: the computer output ``u`` in V (``tau = Km u``). Same equations as
    :func:`dynamics`."""
    return lumped_plant(coefficients(p), name="double pendulum (point-mass model)")


def feedback(K, about: About = "up-up") -> LinearFeedback:
    """State feedback ``u = -K deviation(x)`` in V for the engine, about an equilibrium.

    Parameters
    ----------
    K : array_like, shape (6,) or (1, 6) or mapping
        Voltage gains (V/rad, V s/rad) in the order of :data:`GAIN_NAMES`, as designed on
        ``linearize(p, about, input="voltage")``; or a mapping ``{"Kp1": ..., ...}``. A torque
        gain ``K_tau`` is ``K_tau / Km``.
    about : str, optional
        The equilibrium (default "up-up"); ``phi2, phi3`` are wrapped to (-pi, pi].

    Returns
    -------
    labkit.simulate.LinearFeedback
    """
    if isinstance(K, dict):
        missing = [n for n in GAIN_NAMES if n not in K]
        unknown = sorted(set(K) - set(GAIN_NAMES))
        if missing or unknown:
            raise ValueError(
                f"gains must have exactly the keys {', '.join(GAIN_NAMES)} (V/rad, V s/rad); "
                f"missing {missing}, unknown {unknown}"
            )
        K = [K[n] for n in GAIN_NAMES]
    K = np.asarray(K, dtype=float)
    if K.size != 6:
        raise ValueError(
            f"the double pendulum takes 6 gains ({', '.join(GAIN_NAMES)}), got shape {K.shape}"
        )
    return LinearFeedback(K.reshape(6), about=EQUILIBRIA[_about(about)], wrap=_WRAP_INDICES)


def system() -> dict[str, Any]:
    """The pieces of the seam's contract (:mod:`labkit.systems`) as one mapping, for
    ``System(**system())``."""
    return {
        "name": NAME,
        "state_names": STATE_NAMES,
        "state_units": STATE_UNITS,
        "wrapped": WRAPPED,
        "equilibria": dict(EQUILIBRIA),
        "input_name": INPUT_NAME,
        "input_unit": INPUT_UNIT,
        "voltage_gain": voltage_gain,
        "dynamics": dynamics,
        "linearize": linearize,
        "energy": energy,
        "plant": plant,
        "gain_names": GAIN_NAMES,
        "params_type": PARAMS_TYPE,
    }


#: The double pendulum as a system of the seam: the engine, design, the closed-loop
#: evaluation, the explorer and the plots take it as ``system=DOUBLE``. The arm is coordinate
#: 0; an evaluation tilts the first link (1); it balances about "up-up" (theta3 is relative, so
#: up-up has theta3 = 0: the default rule "every wrapped angle at pi" would pick up-down).
DOUBLE = System(**system(), arm=0, tilt=1, balance="up-up", nonnegative=("b1", "b2", "b3"))
__all__ += ["DOUBLE"]

"""Nonlinear equations of motion of the rotary pendulum and their linearizations.

One job: the numeric home of the single pendulum's handout equations, each written once:
M, C, N and the dynamics (eq. (8)-(11)), the energy (eq. (5)-(6)), the linearizations
(eq. (12)-(16)), the open-loop poles (eq. (24)-(25)) and the arm's identification relations
(eq. (19), (22): :func:`arm_oscillator`, :func:`arm_inertia`). The compiled plants
(:mod:`labkit.plants`) are the twins of :func:`dynamics`, and
:data:`labkit.systems.single.SINGLE` hands these functions to the generic parts.

This is the handout's point-mass model, the one students identify and design with:

    [tau, 0]^T = M(theta) theta_ddot + C(theta, theta_dot) theta_dot + N(theta, theta_dot)

(handout eq. (8)-(11)). State ``x = [theta1, theta2, theta1_dot, theta2_dot]`` in rad and
rad/s; ``theta2 = 0`` is hanging down and ``theta2 = pi`` upright (handout eq. (3)). The input
is the motor torque ``tau`` in N m unless a function says otherwise (``tau = Km * u`` with the
computer output ``u`` in volts).

Every function here works on one state (shape ``(4,)``) or on a batch (shape ``(n, 4)``),
vectorized with NumPy broadcasting: there is no Python loop over states.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from .params import PendulumParams

__all__ = [
    "STATE_NAMES",
    "STATE_UNITS",
    "mass_matrix",
    "coriolis_matrix",
    "n_vector",
    "dynamics",
    "energy",
    "vertical_angular_momentum",
    "linearize",
    "open_loop_poles",
    "wrap_angle",
    "arm_inertia",
    "arm_oscillator",
]

#: Names of the state components, in the order of ``x`` (the recording format's columns).
STATE_NAMES: tuple[str, ...] = ("theta1", "theta2", "theta1_dot", "theta2_dot")
#: Their SI units.
STATE_UNITS: tuple[str, ...] = ("rad", "rad", "rad/s", "rad/s")

About = Literal["up", "down"]
Input = Literal["torque", "voltage"]


def _angles(q) -> tuple[np.ndarray, np.ndarray]:
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (2,):
        raise ValueError(f"q must have shape (2,) or (n, 2) (theta1, theta2 in rad), got {q.shape}")
    return q[..., 0], q[..., 1]


def _state(x) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim not in (1, 2) or x.shape[-1] != 4:
        raise ValueError(
            "x must have shape (4,) or (n, 4): [theta1, theta2, theta1_dot, theta2_dot] "
            f"in rad and rad/s, got shape {x.shape}"
        )
    return x


def _stack2x2(a11, a12, a21, a22) -> np.ndarray:
    row1 = np.stack(np.broadcast_arrays(a11, a12), axis=-1)
    row2 = np.stack(np.broadcast_arrays(a21, a22), axis=-1)
    return np.stack([row1, row2], axis=-2)


def mass_matrix(p: PendulumParams, q) -> np.ndarray:
    """Inertia matrix M(theta), handout eq. (9).

    Parameters
    ----------
    p : PendulumParams
    q : array_like, shape (2,) or (n, 2)
        Joint angles ``(theta1, theta2)`` in rad.

    Returns
    -------
    ndarray, shape (2, 2) or (n, 2, 2)
        In kg m^2.
    """
    _, th2 = _angles(q)
    s, c = np.sin(th2), np.cos(th2)
    m12 = p.l1 * p.l2 * p.m2 * c
    return _stack2x2(
        p.l1**2 * (p.m1 + p.m2) + p.l2**2 * p.m2 * s**2,
        m12,
        m12,
        np.full_like(th2, p.l2**2 * p.m2),
    )


def coriolis_matrix(p: PendulumParams, q, dq) -> np.ndarray:
    """Coriolis and centrifugal matrix C(theta, theta_dot), handout eq. (10).

    It is the Christoffel-symbol form, so ``dM/dt - 2 C`` is skew-symmetric (errata item 2).

    Parameters
    ----------
    q, dq : array_like, shape (2,) or (n, 2)
        Joint angles in rad and joint rates in rad/s.

    Returns
    -------
    ndarray, shape (2, 2) or (n, 2, 2)
        In kg m^2/s.
    """
    _, th2 = _angles(q)
    th1d, th2d = _angles(dq)
    s, c = np.sin(th2), np.cos(th2)
    k = p.l2**2 * p.m2 * c * s
    return _stack2x2(
        k * th2d,
        k * th1d - p.l1 * p.l2 * p.m2 * th2d * s,
        -k * th1d,
        np.zeros_like(k * th1d),
    )


def n_vector(p: PendulumParams, q, dq) -> np.ndarray:
    """Damping and gravity vector N(theta, theta_dot), handout eq. (11).

    Returns
    -------
    ndarray, shape (2,) or (n, 2)
        In N m.
    """
    _, th2 = _angles(q)
    th1d, th2d = _angles(dq)
    return np.stack(
        np.broadcast_arrays(p.b1 * th1d, p.b2 * th2d + p.g * p.l2 * p.m2 * np.sin(th2)), axis=-1
    )


def dynamics(p: PendulumParams, x, tau=0.0) -> np.ndarray:
    """State derivative of the nonlinear model, handout eq. (8) solved for the accelerations.

    Parameters
    ----------
    p : PendulumParams
    x : array_like, shape (4,) or (n, 4)
        ``[theta1, theta2, theta1_dot, theta2_dot]`` in rad, rad/s; ``theta2 = 0`` hanging.
    tau : float or array_like, shape () or (n,)
        Motor torque on the arm in N m (not volts: ``tau = Km * u``).

    Returns
    -------
    ndarray, same shape as ``x``
        ``[theta1_dot, theta2_dot, theta1_ddot, theta2_ddot]``.
    """
    x = _state(x)
    tau = np.asarray(tau, dtype=float)
    if x.ndim == 1 and tau.ndim != 0:
        raise ValueError(f"one state takes a scalar torque (N m), got tau of shape {tau.shape}")
    if x.ndim == 2 and tau.ndim not in (0, 1) or (tau.ndim == 1 and tau.shape[0] != x.shape[0]):
        raise ValueError(
            f"a batch of {x.shape[0]} states takes a scalar torque or one of shape "
            f"({x.shape[0]},), got tau of shape {tau.shape}"
        )
    th2, th1d, th2d = x[..., 1], x[..., 2], x[..., 3]
    s, c = np.sin(th2), np.cos(th2)
    m1, m2, l1, l2 = p.m1, p.m2, p.l1, p.l2
    # M, C theta_dot and N written out (eq. (9)-(11)); the 2x2 solve by Cramer's rule keeps
    # the batch vectorized without building (n, 2, 2) arrays.
    a = l1**2 * (m1 + m2) + l2**2 * m2 * s**2
    b = l1 * l2 * m2 * c
    d = l2**2 * m2
    k = l2**2 * m2 * c * s
    r1 = tau - (k * th2d * th1d + (k * th1d - l1 * l2 * m2 * th2d * s) * th2d) - p.b1 * th1d
    r2 = k * th1d * th1d - p.b2 * th2d - p.g * l2 * m2 * s
    det = a * d - b * b
    th1dd = (d * r1 - b * r2) / det
    th2dd = (a * r2 - b * r1) / det
    return np.stack([th1d, th2d, th1dd, th2dd], axis=-1)


def energy(p: PendulumParams, x) -> np.ndarray:
    """Total mechanical energy T + V, handout eq. (5)-(6), in J (zero hanging at rest).

    Parameters
    ----------
    x : array_like, shape (4,) or (n, 4)

    Returns
    -------
    float or ndarray, shape () or (n,)
    """
    x = _state(x)
    th2, th1d, th2d = x[..., 1], x[..., 2], x[..., 3]
    t1 = 0.5 * p.m1 * p.l1**2 * th1d**2
    t2 = (
        0.5
        * p.m2
        * (
            (p.l1**2 + p.l2**2 * np.sin(th2) ** 2) * th1d**2
            + p.l2**2 * th2d**2
            + 2 * p.l1 * p.l2 * th1d * th2d * np.cos(th2)
        )
    )
    v = p.m2 * p.g * p.l2 * (1 - np.cos(th2))
    return t1 + t2 + v


def vertical_angular_momentum(p: PendulumParams, x) -> np.ndarray:
    """Angular momentum about the motor axis, ``M11 theta1_dot + M12 theta2_dot``, kg m^2/s.

    ``theta1`` is cyclic in the Lagrangian (eq. (5)-(6)), so this is conserved when
    ``tau = 0`` and ``b1 = b2 = 0``.
    """
    x = _state(x)
    th2, th1d, th2d = x[..., 1], x[..., 2], x[..., 3]
    m11 = p.l1**2 * (p.m1 + p.m2) + p.l2**2 * p.m2 * np.sin(th2) ** 2
    m12 = p.l1 * p.l2 * p.m2 * np.cos(th2)
    return m11 * th1d + m12 * th2d


def linearize(
    p: PendulumParams, about: About = "up", input: Input = "torque"
) -> tuple[np.ndarray, np.ndarray]:
    """Analytic linearization ``x_dot = A x + B u`` about the upright or hanging equilibrium.

    ``about="up"`` is handout eq. (15)-(16) exactly, damping terms included, in the deviation
    ``phi = theta2 - pi`` measured in the same sense as theta2 (errata item 3): the state is
    ``[theta1, phi, theta1_dot, phi_dot]``. ``about="down"`` is the prelab's pendulum-down
    linearization in ``[theta1, theta2, theta1_dot, theta2_dot]`` about ``theta2 = 0``.

    Parameters
    ----------
    p : PendulumParams
    about : {"up", "down"}
    input : {"torque", "voltage"}
        ``"torque"``: u is tau in N m (the handout's B). ``"voltage"``: u is the computer output
        in V and ``B_u = Km * B_tau`` (errata item 4).

    Returns
    -------
    A : ndarray, shape (4, 4)
    B : ndarray, shape (4, 1)
    """
    if about not in ("up", "down"):
        raise ValueError(f"about must be 'up' (theta2 = pi) or 'down' (theta2 = 0), got {about!r}")
    if input not in ("torque", "voltage"):
        raise ValueError(f"input must be 'torque' (N m) or 'voltage' (V), got {input!r}")
    m1, m2, l1, l2, b1, b2, g = p.m1, p.m2, p.l1, p.l2, p.b1, p.b2, p.g
    # s = cos(theta2) at the equilibrium: +1 hanging, -1 upright. Solving eq. (12) (and its
    # hanging twin) by the inverse of the 2x2 mass matrix gives these closed forms.
    s = -1.0 if about == "up" else 1.0
    A = np.array(
        [
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [0.0, g * m2 / (l1 * m1), -b1 / (l1**2 * m1), s * b2 / (l1 * l2 * m1)],
            [
                0.0,
                -s * g * (m1 + m2) / (l2 * m1),
                s * b1 / (l1 * l2 * m1),
                -b2 * (m1 + m2) / (l2**2 * m1 * m2),
            ],
        ]
    )
    B = np.array([[0.0], [0.0], [1.0 / (l1**2 * m1)], [-s / (l1 * l2 * m1)]])
    if input == "voltage":
        B = p.Km * B
    return A, B


def open_loop_poles(p: PendulumParams, about: About = "up") -> np.ndarray:
    """Eigenvalues of A (handout eq. (24)); for b1 = b2 = 0 and ``about="up"`` they are
    ``0, 0, +-sqrt(g (m1 + m2) / (l2 m1))`` (eq. (25)). Sorted by real part, in 1/s."""
    A, _ = linearize(p, about)
    poles = np.linalg.eigvals(A)
    return poles[np.lexsort((poles.imag, poles.real))]


def wrap_angle(angle):
    """Wrap an angle in rad to (-pi, pi]."""
    a = np.asarray(angle, dtype=float)
    w = np.pi - np.mod(np.pi - a, 2 * np.pi)
    return w if w.ndim else float(w)


def arm_inertia(m1, l1, m0=0.0, r0=None):
    """Moment of inertia of the arm with an added mass, ``J = m1 l1^2 + m0 r0^2`` in kg m^2
    (handout eq. (22), docs/errata.md item 10); ``r0=None`` means the arm tip (``r0 = l1``).

    Plain arithmetic: floats, NumPy arrays (broadcast) and ufloats all work."""
    r = l1 if r0 is None else r0
    return m1 * l1**2 + m0 * r**2


def arm_oscillator(m1, b1, Km, l1, Kp1, *, m0=0.0, r0=None, Kd1=0.0):
    """The arm as a damped oscillator: handout eq. (19) and (22), docs/errata.md items 5, 6, 10.

    With the pendulum removed and the PD law ``tau = -Km (Kp1 theta1 + Kd1 theta1_dot)`` the arm
    obeys ``J theta1'' + (b1 + Km Kd1) theta1' + Km Kp1 theta1 = 0`` with
    ``J = m1 l1^2 + m0 r0^2`` (:func:`arm_inertia`). This is the one numeric home of that
    relation; the symbolic twin is :func:`labkit.derivation.arm_oscillator`.

    Parameters
    ----------
    m1 : float or array
        Effective arm mass, kg.  ``b1`` N m s/rad, ``Km`` N m/V, ``l1`` m, ``Kp1`` V/rad,
        ``m0`` kg, ``r0`` m (None: the arm tip), ``Kd1`` V s/rad.

    Returns
    -------
    omega_n_sq : float or array
        ``Km Kp1 / J``, the squared natural frequency in rad^2/s^2.
    sigma : float or array
        ``(b1 + Km Kd1) / (2 J)``, the decay rate in 1/s (the handout's "zeta", erratum 5).
    """
    J = arm_inertia(m1, l1, m0, r0)
    return Km * Kp1 / J, (b1 + Km * Kd1) / (2 * J)

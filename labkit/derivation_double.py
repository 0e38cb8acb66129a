"""Symbolic derivation of the double rotary pendulum (handout section 4) with SymPy.

One job: derive the equations of motion of the arm with a two-link pendulum on it, step by step
as the handout does for the single pendulum (section 1.2), so that notebook 04 can show each step
and the tests can check :mod:`labkit.systems.double` against it:

positions (eq. (3) extended) -> kinetic and potential energy (eq. (4)-(6)) -> generalized forces
(eq. (7)) -> Lagrange's equations (eq. (1)-(2)) -> M, C, N (eq. (8)-(11)) -> linearizations about
the four equilibria (as eq. (12)-(16)).

Geometry (the handout's Figure 1 with a second link): the arm turns by ``theta1`` about the
vertical; the first link hangs from the arm tip and turns by ``theta2`` about the arm's axis
(``theta2 = 0`` hanging, ``pi`` upright, eq. (3)); the second link hangs from the first link's
end (``L2`` from the first joint) and turns by ``theta3`` *relative to the first link* about a
parallel axis, in the same sense (``theta3 = 0``: the links in line). The second link's angle
from hanging is therefore ``theta2 + theta3``. ``theta3`` is what an encoder on the second joint
reads, and each generalized force is a joint torque (handout text before eq. (7)):
``Q = [tau - b1 theta1', -b2 theta2', -b3 theta3']``.

All symbols are ``positive=True`` (masses, lengths, ``g``, ``Km``) or ``nonnegative=True``
(dampings); the joint angles are ``dynamicsymbols`` of time. Results are cached; the first full
derivation takes a few seconds.
"""

from __future__ import annotations

from functools import cache
from types import SimpleNamespace

import sympy as sp
from sympy.physics.mechanics import dynamicsymbols

__all__ = [
    "symbols",
    "positions",
    "kinetic_energy",
    "potential_energy",
    "generalized_forces",
    "lagrange_equations",
    "christoffel_coriolis",
    "equations_of_motion",
    "EQUILIBRIA",
    "linearize",
    "to_numeric",
]

#: The four equilibria as ``(theta2, theta3)``: first word the first link, second word the
#: second link (``theta3`` is relative, so "up-down" is ``theta3 = pi``).
EQUILIBRIA: dict[str, tuple] = {
    "down-down": (0, 0),
    "up-up": (sp.pi, 0),
    "up-down": (sp.pi, sp.pi),
    "down-up": (0, sp.pi),
}


@cache
def symbols() -> SimpleNamespace:
    """The symbols of the derivation.

    Returns
    -------
    SimpleNamespace
        ``t``; parameters ``m1, m2, m3, l1, l2, L2, l3, b1, b2, b3, g, Km``; input ``tau``;
        joint angles ``theta1, theta2, theta3`` (functions of ``t``) and their lists ``q, qd,
        qdd``; state symbols ``x1..x6`` for the linearization (``[theta1, phi2, phi3,
        theta1_dot, phi2_dot, phi3_dot]``, deviations from the equilibrium).
    """
    t = dynamicsymbols._t
    m1, m2, m3, l1, l2, L2, l3, g, Km = sp.symbols("m1 m2 m3 l1 l2 L2 l3 g K_m", positive=True)
    b1, b2, b3 = sp.symbols("b1 b2 b3", nonnegative=True)
    tau = sp.Symbol("tau", real=True)
    theta1, theta2, theta3 = dynamicsymbols("theta1 theta2 theta3")
    q = [theta1, theta2, theta3]
    qd = [qi.diff(t) for qi in q]
    qdd = [qi.diff(t, 2) for qi in q]
    x = sp.symbols("x1:7", real=True)
    return SimpleNamespace(
        t=t, m1=m1, m2=m2, m3=m3, l1=l1, l2=l2, L2=L2, l3=l3, b1=b1, b2=b2, b3=b3, g=g,
        Km=Km, tau=tau, theta1=theta1, theta2=theta2, theta3=theta3, q=q, qd=qd, qdd=qdd, x=x,
    )  # fmt: skip


def _link_direction(theta1, angle) -> sp.Matrix:
    """Unit vector along a link hanging at ``angle`` from the downward vertical, in the plane
    normal to the arm (the direction of ``m2`` from its joint in handout eq. (3))."""
    return sp.Matrix([-sp.sin(theta1) * sp.sin(angle), sp.cos(theta1) * sp.sin(angle),
                      -sp.cos(angle)])


@cache
def positions() -> tuple[sp.Matrix, sp.Matrix, sp.Matrix]:
    """Positions ``(x, y, z)`` of ``m1``, ``m2`` and ``m3`` in m: handout eq. (3) for the first
    two, and ``m3 = (arm tip) + L2 e(theta2) + l3 e(theta2 + theta3)`` for the third, with
    ``e`` the link direction of eq. (3)."""
    s = symbols()
    th1, th2, th3 = s.q
    r1 = sp.Matrix([s.l1 * sp.cos(th1), s.l1 * sp.sin(th1), 0])
    r2 = r1 + s.l2 * _link_direction(th1, th2)
    r3 = r1 + s.L2 * _link_direction(th1, th2) + s.l3 * _link_direction(th1, th2 + th3)
    return r1, r2, r3


@cache
def kinetic_energy() -> sp.Expr:
    """Total kinetic energy, eq. (4) summed over the three masses of :func:`positions`, in J.

    Each ``|v|^2`` is expanded, ``sin^2 theta1`` replaced by ``1 - cos^2 theta1`` (the arm angle
    drops out: theta1 is cyclic), and the coefficient of each product of rates simplified. For
    ``m3 = 0`` the result is handout eq. (5).
    """
    s = symbols()
    th1 = s.q[0]
    T = 0
    for m, r in zip((s.m1, s.m2, s.m3), positions(), strict=True):
        v = r.diff(s.t)
        vv = sp.expand(v.dot(v))
        T += sp.Rational(1, 2) * m * sp.expand(vv.subs(sp.sin(th1) ** 2, 1 - sp.cos(th1) ** 2))
    terms = sp.Poly(sp.expand(T), *s.qd).terms()
    return sum(sp.trigsimp(sp.factor_terms(c)) * sp.prod([q**e for q, e in zip(s.qd, mono,
                                                                                strict=True)])
               for mono, c in terms)


@cache
def potential_energy() -> sp.Expr:
    """Potential energy, zero with both links hanging at rest (eq. (6) extended), in J:
    ``m2 g l2 (1 - cos theta2) + m3 g (L2 (1 - cos theta2) + l3 (1 - cos(theta2 + theta3)))``."""
    s = symbols()
    _, r2, r3 = positions()
    return sp.expand(s.m2 * s.g * (r2[2] + s.l2) + s.m3 * s.g * (r3[2] + s.L2 + s.l3))


@cache
def generalized_forces() -> sp.Matrix:
    """Generalized forces (eq. (7) extended): the joint torques
    ``[tau - b1 theta1', -b2 theta2', -b3 theta3']`` in N m. The second joint's damping acts on
    the relative rate; its reaction on the first link cancels in ``Q2``."""
    s = symbols()
    return sp.Matrix([s.tau - s.b1 * s.qd[0], -s.b2 * s.qd[1], -s.b3 * s.qd[2]])


@cache
def lagrange_equations() -> sp.Matrix:
    """``d/dt dL/dqd_i - dL/dq_i - Q_i`` for i = 1..3 (handout eq. (1)-(2)), in N m; each
    entry vanishes along a motion."""
    s = symbols()
    L = kinetic_energy() - potential_energy()
    Q = generalized_forces()
    rows = [sp.diff(L, s.qd[i]).diff(s.t) - sp.diff(L, s.q[i]) - Q[i] for i in range(3)]
    return sp.Matrix([sp.expand(r) for r in rows])


def christoffel_coriolis(M: sp.Matrix) -> sp.Matrix:
    """Coriolis matrix of ``M(q)`` from the Christoffel symbols (as
    :func:`labkit.derivation.christoffel_coriolis`, for three joints):
    ``C_kj = sum_i 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k) qd_i``; then ``dM/dt - 2 C`` is
    skew-symmetric."""
    s = symbols()
    n = M.shape[0]
    C = sp.zeros(n, n)
    for k in range(n):
        for j in range(n):
            C[k, j] = sp.expand(sum(
                sp.Rational(1, 2)
                * (M[k, j].diff(s.q[i]) + M[k, i].diff(s.q[j]) - M[i, j].diff(s.q[k]))
                * s.qd[i]
                for i in range(n)
            ))
    return C


@cache
def equations_of_motion() -> tuple[sp.Matrix, sp.Matrix, sp.Matrix]:
    """``M, C, N`` with ``M qdd + C qd + N = [tau, 0, 0]`` (handout eq. (8) extended).

    ``M`` is the Jacobian of Lagrange's equations with respect to the accelerations (the
    Hessian of T in the rates); ``C`` the Christoffel form; ``N = dV/dq + D qd`` (gravity and
    the joint dampings). Checked to reproduce :func:`lagrange_equations` exactly.

    Returns
    -------
    M, C, N : sympy.Matrix
        Shapes (3, 3), (3, 3), (3, 1); kg m^2, kg m^2/s, N m.
    """
    s = symbols()
    T, V = kinetic_energy(), potential_energy()
    M = sp.hessian(T, s.qd)
    C = christoffel_coriolis(M)
    qd, qdd = sp.Matrix(s.qd), sp.Matrix(s.qdd)
    N = sp.Matrix([sp.trigsimp(V.diff(qi)) for qi in s.q]) + sp.diag(s.b1, s.b2, s.b3) * qd
    tau_vec = sp.Matrix([s.tau, 0, 0])
    residual = (M * qdd + C * qd + N - tau_vec - lagrange_equations()).applyfunc(
        lambda e: sp.expand(sp.expand_trig(e)))
    if residual != sp.zeros(3, 1):  # pragma: no cover - a guard on the algebra above
        raise AssertionError(f"M, C, N do not reproduce Lagrange's equations: {residual}")
    return M, C, N


@cache
def linearize(about: str = "up-up") -> tuple[sp.Matrix, sp.Matrix]:
    """Symbolic linearization ``x_dot = A x + B tau`` about one of :data:`EQUILIBRIA`.

    The state is the deviation ``[theta1, phi2, phi3, theta1_dot, phi2_dot, phi3_dot]`` with
    ``phi2 = theta2 - theta2_eq`` and ``phi3 = theta3 - theta3_eq`` measured in the same sense
    as the angles (as the handout's eq. (12)-(16) about upright, docs/errata.md item 3). At an
    equilibrium the velocity terms ``C qd`` are quadratic and drop out, so
    ``A = [[0, I], [-M0^-1 dN/dq, -M0^-1 D]]`` and ``B = [0; M0^-1 e1]`` with ``M0`` the mass
    matrix there.

    Parameters
    ----------
    about : {"down-down", "up-up", "up-down", "down-up"}

    Returns
    -------
    A : sympy.Matrix, shape (6, 6)
    B : sympy.Matrix, shape (6, 1)
        For torque input ``tau`` in N m.
    """
    if about not in EQUILIBRIA:
        raise ValueError(f"about must be one of {', '.join(EQUILIBRIA)}, got {about!r}")
    s = symbols()
    M, C, N = equations_of_motion()
    th2e, th3e = EQUILIBRIA[about]
    a = sp.symbols("a1:4", real=True)
    sub = {s.qdd[i]: a[i] for i in range(3)}
    sub |= {s.qd[i]: s.x[3 + i] for i in range(3)}
    sub |= {s.q[0]: s.x[0], s.q[1]: s.x[1] + th2e, s.q[2]: s.x[2] + th3e}
    f_rest = (sp.Matrix([s.tau, 0, 0]) - C * sp.Matrix(s.qd) - N).subs(sub)
    at_eq = {xi: 0 for xi in s.x} | {s.tau: 0}
    M0 = M.subs(sub).subs(at_eq)
    # first-order part of the right-hand side: its Jacobian at the equilibrium (the C qd
    # terms are quadratic in the rates and give zero rows here)
    J = f_rest.jacobian(list(s.x) + [s.tau]).subs(at_eq)
    acc = (M0.adjugate() * J / M0.det()).applyfunc(sp.factor)  # 3 x 7: d(qdd)/d(x, tau)
    A = sp.zeros(6, 6)
    A[0:3, 3:6] = sp.eye(3)
    A[3:6, :] = acc[:, :6]
    B = sp.zeros(6, 1)
    B[3:6, 0] = acc[:, 6]
    return A, B


def to_numeric(expr, params) -> object:
    """Evaluate a symbolic expression or matrix at numeric parameter values.

    Parameters
    ----------
    expr : sympy expression or Matrix
        In the symbols of :func:`symbols` (matched by name).
    params : DoublePendulumParams or dict
        Values in SI units keyed by name (``Km`` may be given as ``"Km"``), plus any state
        values the expression needs (e.g. ``{"x1": 0.1}``).

    Returns
    -------
    float or numpy.ndarray

    Raises
    ------
    ValueError
        A symbol of the expression has no value; the message lists the missing names.
    """
    from .derivation import to_numeric as _single_to_numeric

    return _single_to_numeric(expr, params)

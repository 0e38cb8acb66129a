"""Symbolic derivation of the rotary pendulum model with SymPy, step by step as the handout does it.

positions (eq. 3) -> kinetic and potential energy (eq. 4-6) -> generalized forces (eq. 7)
-> Lagrange's equations (eq. 2) -> M, C, N (eq. 8-11) -> linearizations (eq. 12-16 and the
prelab's pendulum-down case) -> the identification relations of section 2.1 (eq. 18-22).

The prelab notebook shows each step; the tests check every result against :mod:`labkit.model`
and against an independent derivation with ``sympy.physics.mechanics.LagrangesMethod``.
Results are cached: the whole derivation takes a second or two the first time.

All symbols are created with ``positive=True`` (masses, lengths, ``g``, ``Km``) or
``nonnegative=True`` (dampings); the joint angles are ``dynamicsymbols`` of time ``t``.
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
    "equations_of_motion",
    "christoffel_coriolis",
    "handout_matrices",
    "handout_linearization_up",
    "linearize",
    "lagranges_method_check",
    "arm_oscillator",
    "identification_solution",
    "free_swing_relations",
    "to_numeric",
    "RATE_NAMES",
    "plain_rates",
    "rate_terms",
]


@cache
def symbols() -> SimpleNamespace:
    """The symbols of the derivation.

    Returns
    -------
    SimpleNamespace
        ``t``; parameters ``m1, m2, l1, l2, b1, b2, g, Km``; input ``tau``; joint angles
        ``theta1, theta2`` (functions of ``t``) and their lists ``q, qd, qdd``; the state
        symbols ``x1..x4`` used for linearization (``x = [theta1, theta2, theta1_dot,
        theta2_dot]``, or with ``phi = theta2 - pi`` in place of ``theta2`` about upright);
        identification symbols ``m0, r0, Kp, sigma, omega_n`` (see :func:`arm_oscillator`).
    """
    t = dynamicsymbols._t  # the time symbol dynamicsymbols depend on
    m1, m2, l1, l2, g, Km = sp.symbols("m1 m2 l1 l2 g K_m", positive=True)
    b1, b2 = sp.symbols("b1 b2", nonnegative=True)
    tau = sp.Symbol("tau", real=True)
    theta1, theta2 = dynamicsymbols("theta1 theta2")
    q = [theta1, theta2]
    qd = [qi.diff(t) for qi in q]
    qdd = [qi.diff(t, 2) for qi in q]
    x = sp.symbols("x1:5", real=True)
    m0, r0, Kp = sp.symbols("m0 r0 K_p", positive=True)
    sigma, omega_n = sp.symbols("sigma omega_n", positive=True)
    return SimpleNamespace(
        t=t, m1=m1, m2=m2, l1=l1, l2=l2, b1=b1, b2=b2, g=g, Km=Km, tau=tau,
        theta1=theta1, theta2=theta2, q=q, qd=qd, qdd=qdd, x=x,
        m0=m0, r0=r0, Kp=Kp, sigma=sigma, omega_n=omega_n,
    )  # fmt: skip


@cache
def positions() -> tuple[sp.Matrix, sp.Matrix]:
    """Positions ``(x, y, z)`` of the masses m1 and m2, handout eq. (3), in m."""
    s = symbols()
    th1, th2 = s.q
    r1 = sp.Matrix([s.l1 * sp.cos(th1), s.l1 * sp.sin(th1), 0])
    r2 = sp.Matrix(
        [
            s.l1 * sp.cos(th1) - s.l2 * sp.sin(th1) * sp.sin(th2),
            s.l1 * sp.sin(th1) + s.l2 * sp.cos(th1) * sp.sin(th2),
            -s.l2 * sp.cos(th2),
        ]
    )
    return r1, r2


@cache
def kinetic_energy() -> sp.Expr:
    """Total kinetic energy from eq. (4) applied to the velocities of eq. (3); it simplifies to
    handout eq. (5). In J."""
    s = symbols()
    r1, r2 = positions()
    v1, v2 = r1.diff(s.t), r2.diff(s.t)
    T = sp.Rational(1, 2) * s.m1 * v1.dot(v1) + sp.Rational(1, 2) * s.m2 * v2.dot(v2)
    return sp.simplify(sp.trigsimp(sp.expand(T)))


@cache
def potential_energy() -> sp.Expr:
    """Potential energy, handout eq. (6): ``m2 g l2 (1 - cos theta2)``, zero hanging. In J."""
    s = symbols()
    _, r2 = positions()
    # gravity along -z; the constant makes V = 0 at the hanging rest position
    return sp.expand(s.m2 * s.g * (r2[2] + s.l2))


@cache
def generalized_forces() -> sp.Matrix:
    """Generalized forces, handout eq. (7).

    ``Q1 = tau - b1 theta1_dot`` and ``Q2 = -b2 theta2_dot``, in N m.
    """
    s = symbols()
    return sp.Matrix([s.tau - s.b1 * s.qd[0], -s.b2 * s.qd[1]])


@cache
def lagrange_equations() -> sp.Matrix:
    """Left side minus right side of Lagrange's equations, handout eq. (2):
    ``d/dt dL/dqd_i - dL/dq_i - Q_i`` (each entry is zero along a motion). In N m."""
    s = symbols()
    L = kinetic_energy() - potential_energy()  # eq. (1)
    Q = generalized_forces()
    rows = [sp.diff(L, s.qd[i]).diff(s.t) - sp.diff(L, s.q[i]) - Q[i] for i in range(2)]
    return sp.Matrix([sp.expand(r) for r in rows])


def christoffel_coriolis(M: sp.Matrix) -> sp.Matrix:
    """Coriolis matrix from the Christoffel symbols of the inertia matrix ``M(q)``:
    ``C_kj = sum_i 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k) qd_i``. With this choice
    ``dM/dt - 2 C`` is skew-symmetric (errata item 2)."""
    s = symbols()
    n = M.shape[0]
    C = sp.zeros(n, n)
    for k in range(n):
        for j in range(n):
            C[k, j] = sum(
                sp.Rational(1, 2)
                * (M[k, j].diff(s.q[i]) + M[k, i].diff(s.q[j]) - M[i, j].diff(s.q[k]))
                * s.qd[i]
                for i in range(n)
            )
    return C.applyfunc(sp.simplify)


@cache
def equations_of_motion() -> tuple[sp.Matrix, sp.Matrix, sp.Matrix]:
    """``M, C, N`` of handout eq. (8) read off Lagrange's equations.

    ``M`` is the Jacobian of the equations with respect to the accelerations; ``C`` is the
    Christoffel form (:func:`christoffel_coriolis`); ``N`` collects the rest (gravity and
    damping). Asserts that ``M qdd + C qd + N - [tau, 0]`` reproduces the equations.
    """
    s = symbols()
    eqs = lagrange_equations()
    M = eqs.jacobian(s.qdd).applyfunc(sp.simplify)
    C = christoffel_coriolis(M)
    qd = sp.Matrix(s.qd)
    qdd = sp.Matrix(s.qdd)
    tau_vec = sp.Matrix([s.tau, 0])
    N = (eqs + tau_vec - M * qdd - C * qd).applyfunc(lambda e: sp.simplify(sp.expand(e)))
    residual = (M * qdd + C * qd + N - tau_vec - eqs).applyfunc(sp.simplify)
    if residual != sp.zeros(2, 1):  # pragma: no cover - a guard on the algebra above
        raise AssertionError(f"M, C, N do not reproduce Lagrange's equations: {residual}")
    return M, C, N


@cache
def handout_matrices() -> tuple[sp.Matrix, sp.Matrix, sp.Matrix]:
    """``M, C, N`` exactly as printed in handout eq. (9)-(11) (``sin theta2^2`` read as
    ``sin^2 theta2``, errata item 1), for comparison with :func:`equations_of_motion`."""
    s = symbols()
    m1, m2, l1, l2, b1, b2, g = s.m1, s.m2, s.l1, s.l2, s.b1, s.b2, s.g
    th2 = s.theta2
    th1d, th2d = s.qd
    S, Co = sp.sin(th2), sp.cos(th2)
    M = sp.Matrix(
        [
            [l1**2 * (m1 + m2) + l2**2 * m2 * S**2, l1 * l2 * m2 * Co],
            [l1 * l2 * m2 * Co, l2**2 * m2],
        ]
    )
    C = sp.Matrix(
        [
            [l2**2 * m2 * th2d * Co * S, l2**2 * m2 * th1d * Co * S - l1 * l2 * m2 * th2d * S],
            [-(l2**2) * m2 * th1d * Co * S, 0],
        ]
    )
    N = sp.Matrix([b1 * th1d, b2 * th2d + g * l2 * m2 * S])
    return M, C, N


@cache
def handout_linearization_up() -> tuple[sp.Matrix, sp.Matrix]:
    """``A`` and ``B`` exactly as printed in handout eq. (16) (torque input, errata item 4)."""
    s = symbols()
    m1, m2, l1, l2, b1, b2, g = s.m1, s.m2, s.l1, s.l2, s.b1, s.b2, s.g
    A = sp.Matrix(
        [
            [0, 0, 1, 0],
            [0, 0, 0, 1],
            [0, g * m2 / (l1 * m1), -b1 / (l1**2 * m1), -b2 / (l1 * l2 * m1)],
            [
                0,
                g * (m1 + m2) / (l2 * m1),
                -b1 / (l1 * l2 * m1),
                -b2 * (m1 + m2) / (l2**2 * m1 * m2),
            ],
        ]
    )
    B = sp.Matrix([0, 0, 1 / (l1**2 * m1), 1 / (l1 * l2 * m1)])
    return A, B


def _state_substitution(about: str) -> dict:
    """Map theta, theta_dot, theta_ddot to plain symbols (x1..x4, accelerations a1, a2).
    About upright, theta2 = pi + phi with phi = x2 (errata item 3)."""
    s = symbols()
    a1, a2 = sp.symbols("a1 a2", real=True)
    offset = sp.pi if about == "up" else 0
    # substitute highest derivatives first so theta'' is not caught as (theta')'
    return {
        s.qdd[0]: a1,
        s.qdd[1]: a2,
        s.qd[0]: s.x[2],
        s.qd[1]: s.x[3],
        s.q[0]: s.x[0],
        s.q[1]: s.x[1] + offset,
    }


@cache
def linearize(about: str = "up") -> tuple[sp.Matrix, sp.Matrix]:
    """Symbolic linearization ``x_dot = A x + B tau`` of the equations of motion.

    Parameters
    ----------
    about : {"up", "down"}
        ``"up"``: about ``theta2 = pi`` in the deviation ``phi = theta2 - pi`` (handout
        eq. (12)-(16), errata item 3). ``"down"``: about ``theta2 = 0`` (the prelab's
        pendulum-down case, errata item 8).

    Returns
    -------
    A : sympy.Matrix, shape (4, 4)
    B : sympy.Matrix, shape (4, 1)
        For torque input ``tau`` in N m.
    """
    if about not in ("up", "down"):
        raise ValueError(f"about must be 'up' or 'down', got {about!r}")
    s = symbols()
    M, C, N = equations_of_motion()
    sub = _state_substitution(about)
    qd = sp.Matrix(s.qd)
    rhs = (sp.Matrix([s.tau, 0]) - C * qd - N).subs(sub)
    Mx = M.subs(sub)
    # accelerations as functions of the state: qdd = M^-1 (tau - C qd - N)
    acc = Mx.LUsolve(rhs)
    f = sp.Matrix([s.x[2], s.x[3], acc[0], acc[1]])
    at_eq = {xi: 0 for xi in s.x} | {s.tau: 0}
    A = f.jacobian(s.x).subs(at_eq).applyfunc(sp.simplify)
    B = f.jacobian([s.tau]).subs(at_eq).applyfunc(sp.simplify)
    return A, B


@cache
def lagranges_method_check() -> tuple[sp.Matrix, sp.Matrix]:
    """An independent derivation with ``sympy.physics.mechanics``: frames, particles and
    joint torques instead of hand-written positions and generalized forces.

    The arm frame A turns by theta1 about the vertical; the pendulum frame B turns by theta2
    about the arm's axis ``A.x``, so m2 sits at ``l1 A.x - l2 B.z`` (the geometry of eq. (3)).
    The motor torque and the arm damping act on A; the pendulum damping acts on B with its
    reaction on A.

    Returns
    -------
    mass_matrix, forcing : sympy.Matrix
        As ``LagrangesMethod`` defines them: ``mass_matrix * qdd = forcing``.
    """
    from sympy.physics.mechanics import (
        LagrangesMethod,
        Lagrangian,
        Particle,
        Point,
        ReferenceFrame,
    )

    s = symbols()
    th1, th2 = s.q
    th1d, th2d = s.qd
    Nf = ReferenceFrame("N")
    Af = Nf.orientnew("A", "Axis", [th1, Nf.z])
    Bf = Af.orientnew("B", "Axis", [th2, Af.x])
    O = Point("O")
    O.set_vel(Nf, 0)
    P1 = O.locatenew("P1", s.l1 * Af.x)
    P2 = P1.locatenew("P2", -s.l2 * Bf.z)
    P1.v2pt_theory(O, Nf, Af)
    P2.v2pt_theory(P1, Nf, Bf)
    arm = Particle("arm", P1, s.m1)
    bob = Particle("bob", P2, s.m2)
    bob.potential_energy = s.m2 * s.g * P2.pos_from(O).dot(Nf.z)
    L = Lagrangian(Nf, arm, bob)
    forces = [
        (Af, (s.tau - s.b1 * th1d) * Nf.z),
        (Bf, -s.b2 * th2d * Af.x),
        (Af, s.b2 * th2d * Af.x),
    ]
    lm = LagrangesMethod(L, s.q, forcelist=forces, frame=Nf)
    lm.form_lagranges_equations()
    return lm.mass_matrix.applyfunc(sp.simplify), lm.forcing.applyfunc(sp.simplify)


@cache
def arm_oscillator() -> dict[str, sp.Expr]:
    """The arm as a damped oscillator, handout eq. (18)-(22) with errata items 5, 6 and 10.

    With the pendulum removed, a mass ``m0`` added at radius ``r0`` on the arm (the handout
    puts it at the end, ``r0 = l1``) and the computer applying ``u = -Kp theta1``:

        J theta1'' + b1 theta1' + Km Kp theta1 = 0,   J = m1 l1^2 + m0 r0^2

    so the decay rate (the handout's "zeta") and the undamped natural frequency are
    ``sigma = b1 / (2 J)`` in 1/s and ``omega_n^2 = Km Kp / J`` in rad^2/s^2; the measured
    (damped) frequency is ``omega_d = sqrt(omega_n^2 - sigma^2)`` (eq. (21)).

    Returns
    -------
    dict
        ``J``, ``sigma``, ``omega_n_squared``, ``omega_d_squared`` as expressions.
    """
    s = symbols()
    J = s.m1 * s.l1**2 + s.m0 * s.r0**2
    sigma = s.b1 / (2 * J)
    wn2 = s.Km * s.Kp / J
    return {"J": J, "sigma": sigma, "omega_n_squared": wn2, "omega_d_squared": wn2 - sigma**2}


@cache
def identification_solution() -> dict[str, sp.Expr]:
    """Solve the two-experiment relations for ``m1, b1, Km`` (handout section 2.1).

    Experiment "a": no added mass, natural frequency ``omega_a`` and decay rate ``sigma_a``;
    experiment "b": mass ``m0`` at ``r0``, frequency ``omega_b`` (same ``Kp``). The frequencies
    (the more repeatable measurement, errata item 10) fix ``m1`` and ``Km``; ``b1`` then
    follows from the decay rate of either run.

    Returns
    -------
    dict
        ``m1``, ``Km``, ``b1`` (from ``sigma_a``) and ``b1_from_b`` (from ``sigma_b``) in the
        symbols ``omega_a, omega_b, sigma_a, sigma_b, Kp, m0, r0, l1`` (all returned too, under
        ``"symbols"``).
    """
    s = symbols()
    wa, wb, sa, sb = sp.symbols("omega_a omega_b sigma_a sigma_b", positive=True)
    osc = arm_oscillator()
    ja = osc["J"].subs(s.m0, 0)
    jb = osc["J"]
    eqs = [
        sp.Eq(wa**2, osc["omega_n_squared"].subs(s.m0, 0)),
        sp.Eq(wb**2, osc["omega_n_squared"]),
        sp.Eq(sa, osc["sigma"].subs(s.m0, 0)),
    ]
    (sol,) = sp.solve(eqs, [s.m1, s.Km, s.b1], dict=True)
    m1 = sp.simplify(sol[s.m1])
    return {
        "m1": m1,
        "Km": sp.simplify(sol[s.Km]),
        "b1": sp.simplify(sol[s.b1]),
        "b1_from_b": sp.simplify((2 * sb * jb).subs(s.m1, m1)),
        "J_a": ja,
        "symbols": SimpleNamespace(omega_a=wa, omega_b=wb, sigma_a=sa, sigma_b=sb),
    }


@cache
def free_swing_relations() -> dict[str, sp.Expr]:
    """The pendulum's free swing with the arm held still, for ``b2``.

    With theta1 fixed, the second row of eq. (8) reads
    ``m2 l2^2 theta2'' + b2 theta2' + m2 g l2 sin theta2 = 0``; for small swings
    ``omega_n^2 = g / l2`` and ``sigma = b2 / (2 m2 l2^2)``, so ``b2 = 2 sigma m2 l2^2``.

    Returns
    -------
    dict
        ``equation`` (the nonlinear ODE, = 0), ``omega_n_squared``, ``sigma``, ``b2`` (in the
        measured ``sigma``).
    """
    s = symbols()
    th2 = s.theta2
    eq = s.m2 * s.l2**2 * th2.diff(s.t, 2) + s.b2 * th2.diff(s.t) + s.m2 * s.g * s.l2 * sp.sin(th2)
    sigma_expr = s.b2 / (2 * s.m2 * s.l2**2)
    (b2,) = sp.solve(sp.Eq(s.sigma, sigma_expr), s.b2)
    return {"equation": eq, "omega_n_squared": s.g / s.l2, "sigma": sigma_expr, "b2": b2}


def to_numeric(expr, params) -> object:
    """Evaluate a symbolic expression or matrix at numeric parameter values.

    Parameters
    ----------
    expr : sympy expression or Matrix
        In the symbols of :func:`symbols` (matched by name, so a student's own
        ``sp.symbols("m1")`` works too).
    params : PendulumParams or dict
        Values in SI units, keyed by symbol name (``Km`` may be given as ``"Km"``).

    Returns
    -------
    float or numpy.ndarray
    """
    import numpy as np

    values = params.to_dict() if hasattr(params, "to_dict") else dict(params)
    if "Km" in values:
        values.setdefault("K_m", values["Km"])
    expr = sp.sympify(expr)
    free = expr.free_symbols
    missing = sorted(str(f) for f in free if str(f) not in values)
    if missing:
        raise ValueError(
            f"no value for symbol(s) {', '.join(missing)}; give them in params "
            f"(have {', '.join(sorted(values))})"
        )
    sub = {f: values[str(f)] for f in free}
    value = expr.subs(sub).evalf()
    if isinstance(value, sp.MatrixBase):
        return np.array(value.tolist(), dtype=float)
    return float(value)


#: The plain symbols :func:`plain_rates` puts in place of the joint angles and their time
#: derivatives, in the order of :func:`rate_terms`' generators after ``tau``.
RATE_NAMES = ("theta1_ddot", "theta2_ddot", "theta1_dot", "theta2_dot")


def plain_rates(expr):
    """``expr`` with ``theta_i(t)`` and its time derivatives replaced by plain symbols.

    ``theta1(t), theta2(t)`` become the real symbols ``theta1, theta2``, their first and
    second derivatives ``theta1_dot, theta2_dot`` and ``theta1_ddot, theta2_ddot``. Functions
    are matched by name, so a student's own ``sp.Function("theta1")(t)`` works too. An
    expression, a matrix or an equation (then ``lhs - rhs``) is accepted.

    Returns
    -------
    sympy.Expr or sympy.Matrix
    """
    from sympy.core.function import AppliedUndef

    expr = sp.sympify(expr)
    if isinstance(expr, sp.Equality):
        expr = expr.lhs - expr.rhs
    plain = {}
    for d in sorted(expr.atoms(sp.Derivative), key=lambda d: -d.derivative_count):
        base = d.expr
        if isinstance(base, AppliedUndef) and len(d.variables) == d.derivative_count <= 2:
            suffix = "_dot" if d.derivative_count == 1 else "_ddot"
            plain[d] = sp.Symbol(f"{base.func.__name__}{suffix}", real=True)
    expr = expr.xreplace(plain)  # exact nodes: xreplace, much faster than subs
    funcs = {f: sp.Symbol(f.func.__name__, real=True) for f in expr.atoms(AppliedUndef)
             if len(f.args) == 1}
    return expr.xreplace(funcs)


def rate_terms(expr) -> dict:
    """An equation of motion term by term: ``{monomial: coefficient}``.

    The monomials are products of the generalized accelerations, velocities and the input
    ``tau`` (``theta2_ddot``, ``theta1_dot**2``, ``theta2_dot``, ``tau``, or ``1`` for the
    rest: gravity); each coefficient is a function of the parameters and the angles. For
    comparing a derived Lagrange equation (handout eq. (2)) with labkit's term by term.

    Parameters
    ----------
    expr : sympy expression or equation
        In ``theta_i(t)`` and their derivatives (see :func:`plain_rates`) or plain symbols.

    Raises
    ------
    sympy.PolynomialError
        ``expr`` is not a polynomial in the rates and ``tau``.
    """
    expr = sp.expand(plain_rates(expr))
    gens = [sp.Symbol(n, real=True) for n in RATE_NAMES] + [symbols().tau]
    terms: dict = {}
    for monomial, coeff in sp.Poly(expr, *gens).terms():
        key = sp.Mul(*[g**k for g, k in zip(gens, monomial, strict=True)])
        terms[key] = terms.get(key, 0) + coeff
    return {k: v for k, v in terms.items() if v != 0}

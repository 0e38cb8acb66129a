"""Controller design: pole placement, LQR, rig gains, feedback laws (no simulation).

Conventions (docs/conventions.md, binding): the state is ``x = [theta1, theta2, theta1_dot,
theta2_dot]`` in rad and rad/s; about the upright, :func:`labkit.model.linearize` gives A, B in
the deviation ``phi = theta2 - pi`` (measured in the same sense as theta2), and every gain here
acts on that deviation. The control law is ``u = -K x`` (handout eq. (26)). A gain designed with
the handout's B (torque input, ``tau`` in N m) is called ``K_tau`` and has units N m/rad and
N m s/rad; the rig's computer output is ``u`` in V with ``tau = Km u``, so ``K_u = K_tau / Km``
(V/rad, V s/rad) and ``K_tau = Km [Kp1, Kp2, Kd1, Kd2]`` (handout eq. (17), (27)).

Layout of this module (one responsibility: turning a linear model and specifications into
gains and controllers; no simulation, no plotting, no I/O):

1. polynomials and poles: :func:`characteristic_polynomial`, :func:`poles_from_polynomial`,
   :func:`poles_from_specs`, :func:`damping_ratios`, :func:`natural_frequencies`;
2. controllability and pole placement: :func:`controllability`, :func:`place`,
   :func:`verify_placement`, :func:`coefficient_matching`, :func:`closed_loop_poles`;
3. LQR: :func:`lqr` (python-control);
4. rig gains: :func:`rig_gains`, :func:`gain_vector`;
5. controllers for ``labkit.simulate`` and the rig: :func:`state_feedback` (it builds the
   simulation engine's :class:`~labkit.simulate.LinearFeedback`, one controller type for the
   whole package, run compiled by ``simulate``);
6. the rig's limits a design must respect: :data:`RIG_U_MAX`, :data:`RIG_RATE`,
   :data:`RIG_BANDWIDTH` (read in one place);
7. output feedback from the measured angles alone (the handout's "controller based on
   position information alone"): :func:`discretize`, :func:`observer_gain`,
   :func:`observer_compensator`, :func:`filtered_derivative`,
   :func:`sampled_closed_loop_poles` (they build the engine's
   :class:`~labkit.simulate.LinearCompensator`).

Sections 1-3 work on any ``(A, B)``; sections 4-5 take a :class:`labkit.systems.System`
(default the single pendulum, :data:`labkit.systems.single.SINGLE`) for its gain names, state
count and equilibria. The closed-loop evaluation on the nonlinear model (``evaluate``,
``region_of_attraction``, ``robustness``, ...) simulates the design, so it is in
:mod:`labkit.closedloop`; its names still import from here.

Numerics of :func:`place` (single input)
----------------------------------------
python-control's ``place`` (SciPy's ``place_poles``) refuses a pole repeated more than
``rank(B)`` times (so any repeated pole for one input) and can return wrong, huge gains for
nearly repeated poles; ``acker`` inverts the controllability matrix, whose condition number grows
quickly with n, and returns a 1-D array (docs/sources.md). Here the pair (A, b) is first
brought to controller-Hessenberg form by orthogonal transformations only,
``Q^T A Q = H`` (upper Hessenberg) and ``Q^T b = beta e1`` (a Householder reflection, then
:func:`scipy.linalg.hessenberg`). In those coordinates the controllability matrix is upper
triangular with last diagonal entry ``beta h21 h32 ... h_{n,n-1}``, so Ackermann's formula
needs no matrix inverse:

    K_H = e_n^T p(H) / (beta h21 ... h_{n,n-1}),    K = K_H Q^T,

with the row vector ``e_n^T p(H)`` built factor by factor, a real linear factor ``(H - s I)``
per real pole and a real quadratic ``(H^2 - 2 Re(s) H + |s|^2 I)`` per conjugate pair (the
recursive single-input method of Datta, IEEE TAC 32 (1987) 414, in its simplest form). Repeated
and complex poles need no special case, and nothing is raised to a power in the original
coordinates. The pair is declared uncontrollable when the controllability matrix is rank
deficient or a Hessenberg subdiagonal entry vanishes (relative to the norm of A).

Verification (:func:`verify_placement`): eigenvalues of a matrix with a k-fold eigenvalue are
perturbed like ``eps**(1/k)``, so comparing the computed poles with the request at a fixed
tolerance would reject correct designs with repeated poles. Two checks are made, both with one
relative tolerance ``rtol`` (default ``1e-6``):

* characteristic polynomial coefficients (well conditioned even for repeated roots): with
  ``rho`` the largest pole magnitude (requested or obtained), the coefficient of ``s^(n-j)`` may
  differ by at most ``rtol * binom(n, j) * rho**j`` (``binom(n, j) rho^j`` bounds that
  coefficient for any polynomial with roots in ``|s| <= rho``);
* pole sets, multiplicity-aware: a requested pole counts as m-fold when at least m requested
  poles (itself included) lie within ``tol_m = rho * rtol**(1/m)`` of it, and the obtained pole
  matched to it (optimal assignment) must lie within ``tol_m``.
"""

from __future__ import annotations

import math
import warnings
from typing import Literal, NamedTuple

import numpy as np
import scipy.linalg
from scipy.optimize import linear_sum_assignment

from . import validate
from .rig import spec as _spec
from .simulate import LinearCompensator, LinearFeedback
from .systems import System
from .systems.single import SINGLE

__all__ = [
    "PlacementError",
    "Controllability",
    "PlacementCheck",
    "LqrResult",
    "GAIN_NAMES",
    "characteristic_polynomial",
    "poles_from_polynomial",
    "poles_from_specs",
    "damping_ratios",
    "natural_frequencies",
    "controllability",
    "place",
    "verify_placement",
    "coefficient_matching",
    "closed_loop_poles",
    "lqr",
    "rig_gains",
    "gain_vector",
    "state_feedback",
    "RIG_U_MAX",
    "RIG_RATE",
    "RIG_BANDWIDTH",
    "RIG_GAIN_MIN_TILT",
    "discretize",
    "observer_gain",
    "observer_compensator",
    "filtered_derivative",
    "sampled_closed_loop_poles",
]

#: Default relative tolerance of :func:`verify_placement` (see the module docstring).
DEFAULT_RTOL = 1e-6
#: The single pendulum's rig gain names in the order of the state (handout eq. (17), (27)):
#: the recording format's (labkit.data), ``SINGLE.gain_names``.
GAIN_NAMES: tuple[str, ...] = SINGLE.gain_names
# A pole whose imaginary part is below this fraction of the largest pole magnitude is real, and
# two poles closer than this (relative) are each other's conjugates.
_CONJ_RTOL = 1e-9
_EPS = np.finfo(float).eps


class PlacementError(ValueError):
    """Pole placement is impossible or its result misses the request; the message says why."""


class Controllability(NamedTuple):
    """Result of :func:`controllability`."""

    matrix: np.ndarray
    """``[B, AB, ..., A^(n-1) B]``, shape (n, n m)."""
    rank: int
    """Numerical rank (SVD, NumPy's default tolerance)."""
    cond: float
    """2-norm condition number (``inf`` when rank deficient); depends on the state units."""


class PlacementCheck(NamedTuple):
    """Result of :func:`verify_placement` (returned only when both checks pass)."""

    poles: np.ndarray
    """Obtained closed-loop poles, matched one to one to the requested ones, 1/s."""
    requested: np.ndarray
    """Requested poles, sorted, 1/s."""
    coefficient_error: float
    """Largest normalized coefficient difference (compare with ``rtol``)."""
    pole_errors: np.ndarray
    """``|obtained - requested|`` per pole, 1/s."""
    pole_tolerances: np.ndarray
    """Multiplicity-aware tolerance per pole, 1/s."""


class LqrResult(NamedTuple):
    """Result of :func:`lqr`."""

    K: np.ndarray
    """Gain, shape (m, n), for ``u = -K x`` (same input as B)."""
    poles: np.ndarray
    """Closed-loop poles ``eig(A - B K)``, sorted, 1/s."""
    S: np.ndarray
    """Stabilizing solution of the continuous algebraic Riccati equation, shape (n, n)."""


# --------------------------------------------------------------------------------------------
# input checking


def _matrix(name: str, value, *, what: str) -> np.ndarray:
    if isinstance(value, np.ndarray) and np.iscomplexobj(value):
        raise PlacementError(f"{name} ({what}) must be a real numeric array, got "
                             f"{validate.describe(value)}")
    with validate.raising(PlacementError):
        arr = validate.real_array(value, f"{name} ({what})", finite=False)
    if not np.all(np.isfinite(arr)):
        raise PlacementError(f"{name} ({what}) contains NaN or infinite entries:\n{arr}")
    return arr


def _system(A, B) -> tuple[np.ndarray, np.ndarray]:
    """Check ``A`` (n, n) and ``B`` (n, m); a 1-D ``B`` of length n is one input column."""
    A = _matrix("A", A, what="state matrix")
    B = _matrix("B", B, what="input matrix")
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] == 0:
        raise PlacementError(f"A must be a square (n, n) state matrix, got shape {A.shape}")
    n = A.shape[0]
    if B.ndim == 1:
        B = B[:, None]
    if B.ndim != 2 or B.shape[0] != n or B.shape[1] == 0:
        raise PlacementError(
            f"B must have shape ({n}, m) to match A of shape {A.shape} "
            f"(or ({n},) for one input), got {B.shape}"
        )
    return A, B


def _single_input(A, B) -> tuple[np.ndarray, np.ndarray]:
    A, B = _system(A, B)
    if B.shape[1] != 1:
        raise PlacementError(
            f"this pole placement is for one input (B of shape ({A.shape[0]}, 1)), got B of "
            f"shape {B.shape}; for several inputs use control.place (distinct poles only) or lqr"
        )
    return A, B


def _gain(K, n: int, *, m: int = 1) -> np.ndarray:
    K = _matrix("K", K, what="state-feedback gain for u = -K x")
    if K.ndim == 1 and m == 1:
        K = K[None, :]
    if K.shape != (m, n):
        raise PlacementError(
            f"K must have shape ({m}, {n}) (or ({n},) for one input) for u = -K x, got {K.shape}"
        )
    return K


def _sort(poles: np.ndarray) -> np.ndarray:
    poles = np.asarray(poles, dtype=complex)
    return poles[np.lexsort((poles.imag, poles.real))]


def _poles_in(poles, error: type[Exception] = PlacementError) -> np.ndarray:
    """``poles`` as a complex array of any shape (NaN and inf kept), or ``error``."""
    with validate.raising(error):
        return validate.array(poles, "poles", unit="1/s", complex_ok=True, finite=False)


def _pole_array(poles, n: int | None = None) -> np.ndarray:
    arr = _poles_in(poles)
    if arr.ndim != 1 or arr.size == 0:
        raise PlacementError(f"poles must be a non-empty 1-D sequence, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise PlacementError(f"poles must be finite, got {arr}")
    if n is not None and arr.size != n:
        raise PlacementError(
            f"a system with {n} states needs exactly {n} closed-loop poles, got {arr.size}: {arr}"
        )
    return arr


def _conjugate_split(poles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split poles closed under conjugation into real poles and one representative (Im > 0)
    per conjugate pair; raise :class:`PlacementError` otherwise."""
    rho = max(float(np.max(np.abs(poles))), 1.0)
    tol = _CONJ_RTOL * rho
    is_real = np.abs(poles.imag) <= tol
    real = poles[is_real].real
    cplx = poles[~is_real]
    upper, lower = cplx[cplx.imag > 0], cplx[cplx.imag < 0]
    if upper.size == lower.size and upper.size:
        cost = np.abs(upper[:, None] - np.conj(lower)[None, :])
        rows, cols = linear_sum_assignment(cost)
        if np.max(cost[rows, cols]) <= tol:
            # symmetrize each pair, so the polynomial is exactly real
            return real, 0.5 * (upper[rows] + np.conj(lower[cols]))
    elif upper.size == lower.size:
        return real, upper
    lonely = [p for p in cplx if np.min(np.abs(cplx - np.conj(p))) > tol] or list(cplx)
    raise PlacementError(
        "complex poles must come in conjugate pairs (a real system has a real characteristic "
        f"polynomial); {', '.join(f'{p:.6g}' for p in lonely)} "
        f"{'has' if len(lonely) == 1 else 'have'} no conjugate partner in {poles}"
    )


# --------------------------------------------------------------------------------------------
# 1. polynomials and poles


def characteristic_polynomial(poles) -> np.ndarray:
    """Monic real polynomial with the given roots, ``prod_i (s - s_i)``.

    This is the desired closed-loop characteristic polynomial ``D_cl(s)`` of handout eq. (29).

    Parameters
    ----------
    poles : array_like, shape (n,)
        Roots in 1/s (real, or complex in conjugate pairs; repeats allowed).

    Returns
    -------
    ndarray, shape (n + 1,)
        Real coefficients, highest power first (NumPy's ``np.poly`` order), leading 1.

    Raises
    ------
    PlacementError
        If the poles are not finite numbers or not closed under conjugation.

    Examples
    --------
    >>> characteristic_polynomial([-1, -2])
    array([1., 3., 2.])
    """
    real, pairs = _conjugate_split(_pole_array(poles))
    coeffs = np.ones(1)
    for s in real:
        coeffs = np.convolve(coeffs, [1.0, -s])
    for s in pairs:
        coeffs = np.convolve(coeffs, [1.0, -2.0 * s.real, abs(s) ** 2])
    return coeffs


def poles_from_polynomial(coeffs) -> np.ndarray:
    """Roots of a real polynomial (the inverse of :func:`characteristic_polynomial`).

    Parameters
    ----------
    coeffs : array_like, shape (n + 1,)
        Real coefficients, highest power first; the leading one must be nonzero (it need not
        be 1).

    Returns
    -------
    ndarray of complex, shape (n,)
        Roots in 1/s, sorted by real part, then imaginary part. Repeated roots come back only
        to about ``eps**(1/k)`` relative accuracy (k the multiplicity): that is the conditioning
        of polynomial roots, not an error.
    """
    c = validate.array(coeffs, "coeffs", complex_ok=True, finite=False)
    if c.ndim != 1 or c.size < 2:
        raise ValueError(
            f"coeffs must be a 1-D array of at least 2 coefficients (highest power first), "
            f"got shape {c.shape}"
        )
    if np.any(c.imag != 0) or not np.all(np.isfinite(c)):
        raise ValueError(f"coeffs must be finite real numbers, got {c}")
    c = c.real.copy()
    if c[0] == 0.0:
        raise ValueError(f"the leading coefficient (of s^{c.size - 1}) must be nonzero, got {c}")
    return _sort(np.roots(c))


def poles_from_specs(zeta, omega_n) -> np.ndarray:
    """Closed-loop poles from damping ratios and natural frequencies, one pair per entry.

    Each ``(zeta, omega_n)`` gives the roots of ``s^2 + 2 zeta omega_n s + omega_n^2``:
    ``-zeta omega_n +- j omega_n sqrt(1 - zeta^2)`` for ``zeta < 1``, a double pole at
    ``-omega_n`` for ``zeta = 1`` and two real poles for ``zeta > 1``. For the pendulum (four
    states) give two pairs, e.g. ``poles_from_specs([0.7, 0.9], [6.0, 12.0])``.

    ``zeta`` is the dimensionless damping ratio, not the handout's decay rate of eq. (20)-(21)
    (errata item 5): the decay rate is ``sigma = zeta * omega_n`` in 1/s.

    Parameters
    ----------
    zeta : float or array_like, shape (k,)
        Damping ratios, >= 0 (dimensionless).
    omega_n : float or array_like, shape (k,)
        Natural frequencies in rad/s, > 0; broadcast against ``zeta``.

    Returns
    -------
    ndarray of complex, shape (2 k,)
        Poles in 1/s, sorted by real part, then imaginary part.
    """
    zeta = np.atleast_1d(validate.real_array(zeta, "zeta (damping ratios)", finite=False))
    omega_n = np.atleast_1d(validate.real_array(omega_n, "omega_n (natural frequencies)",
                                                unit="rad/s", finite=False))
    try:
        zeta, omega_n = np.broadcast_arrays(zeta, omega_n)
    except ValueError as exc:
        raise ValueError(
            f"zeta and omega_n must be numbers or equal-length arrays ({exc})"
        ) from None
    if zeta.ndim != 1:
        raise ValueError(f"zeta and omega_n must be scalars or 1-D, got shape {zeta.shape}")
    if not (np.all(np.isfinite(zeta)) and np.all(zeta >= 0)):
        raise ValueError(f"damping ratios zeta must be finite and >= 0, got {zeta}")
    if not (np.all(np.isfinite(omega_n)) and np.all(omega_n > 0)):
        raise ValueError(f"natural frequencies omega_n must be finite and > 0 rad/s, got {omega_n}")
    poles = []
    for z, w in zip(zeta.tolist(), omega_n.tolist(), strict=True):  # Python floats: inf, no
        if z < 1.0:                                                  # warning, on overflow
            wd = w * math.sqrt(1.0 - z * z)
            poles += [complex(-z * w, wd), complex(-z * w, -wd)]
        else:
            r = w * math.sqrt(z * z - 1.0)
            poles += [complex(-z * w - r), complex(-w * w / (z * w + r))]  # no cancellation
    poles = np.array(poles)
    if not np.all(np.isfinite(poles)):
        raise ValueError(f"the poles of zeta = {zeta} and omega_n = {omega_n} rad/s overflow "
                         "a float (zeta * omega_n beyond 1e308): give physical values")
    return _sort(poles)


def natural_frequencies(poles) -> np.ndarray:
    """Natural frequency ``omega_n = |s|`` of each pole, rad/s.

    Parameters
    ----------
    poles : array_like
        Poles in 1/s.

    Returns
    -------
    ndarray of float, same shape as ``poles``
    """
    with np.errstate(over="ignore"):
        return np.abs(_poles_in(poles, validate.InputError))


def damping_ratios(poles) -> np.ndarray:
    """Damping ratio ``zeta = -Re(s) / |s|`` of each pole (dimensionless).

    1 for a stable real pole, between 0 and 1 for a stable complex pair, negative for an
    unstable pole, NaN for a pole at 0. The decay rate (the handout's "zeta" of eq. (20)) is
    ``-Re(s)`` in 1/s.

    Parameters
    ----------
    poles : array_like
        Poles in 1/s.

    Returns
    -------
    ndarray of float, same shape as ``poles``
    """
    s = _poles_in(poles, validate.InputError)
    out = np.full(s.shape, np.nan)
    with np.errstate(over="ignore", invalid="ignore"):
        w = np.abs(s)
        np.divide(-s.real, w, out=out, where=w > 0)
    return out


# --------------------------------------------------------------------------------------------
# 2. controllability and pole placement


def controllability(A, B) -> Controllability:
    """Controllability matrix, its numerical rank and its condition number.

    The pair (A, B) is controllable when ``[B, AB, ..., A^(n-1) B]`` has rank n; then the
    closed-loop characteristic polynomial can be chosen freely (handout section 2.3, the text
    after eq. (29)).

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m) or (n,)

    Returns
    -------
    Controllability
        ``(matrix, rank, cond)``. The condition number depends on the units of the state
        (rad vs. rad/s) and of the input (N m vs. V); it measures how sensitive Ackermann-type
        formulas are, not how hard the plant is to control physically.
    """
    A, B = _system(A, B)
    n = A.shape[0]
    blocks = [B]
    with np.errstate(over="ignore", invalid="ignore"):
        for _ in range(n - 1):
            blocks.append(A @ blocks[-1])
    C = np.hstack(blocks)
    if not np.all(np.isfinite(C)):
        raise PlacementError(
            f"the controllability matrix [B, AB, ..., A^{n - 1} B] overflows a float: the "
            f"entries of A (up to {np.max(np.abs(A)):.3g}) and B (up to {np.max(np.abs(B)):.3g})"
            " are far too large (a unit slip?)")
    sv = np.linalg.svd(C, compute_uv=False)
    rank = int(np.linalg.matrix_rank(C))
    cond = float(sv[0] / sv[n - 1]) if rank == n and sv[n - 1] > 0 else math.inf
    return Controllability(C, rank, cond)


def _controller_hessenberg(A: np.ndarray, b: np.ndarray):
    """Orthogonal Q with ``Q^T A Q = H`` upper Hessenberg and ``Q^T b = beta e1``."""
    n = A.shape[0]
    Q0, r = np.linalg.qr(b[:, None], mode="complete")  # Q0^T b = r[0, 0] e1 (Householder)
    H, Q1 = scipy.linalg.hessenberg(Q0.T @ A @ Q0, calc_q=True)  # Q1 e1 = e1
    Q = Q0 @ Q1
    return H, Q, float(r[0, 0]), (np.diag(H, -1) if n > 1 else np.zeros(0))


def _uncontrollable_reason(A, B, info: Controllability, H, sub, beta) -> str | None:
    n = A.shape[0]
    scale = max(np.linalg.norm(A), 1.0)
    small = np.flatnonzero(np.abs(sub) <= 10 * n * _EPS * scale)
    if info.rank == n and beta != 0.0 and small.size == 0:
        return None
    if beta == 0.0:
        stuck = np.linalg.eigvals(A)
    else:
        k = int(small[0]) + 1 if small.size else n
        stuck = np.linalg.eigvals(H[k:, k:]) if k < n else np.array([])
    modes = (
        f"; the uncontrollable mode(s) {', '.join(f'{s:.6g}' for s in _sort(stuck))} 1/s stay "
        "whatever K is"
        if stuck.size
        else ""
    )
    return (
        f"the pair (A, B) is not controllable: the controllability matrix [B, AB, ..., "
        f"A^{n - 1} B] has rank {info.rank} < {n} (condition number {info.cond:.3g}){modes}. "
        "Check the model (a missing coupling term or a zero entry of B)."
    )


def place(A, B, poles, *, rtol: float = DEFAULT_RTOL) -> np.ndarray:
    """Single-input pole placement: K with ``eig(A - B K)`` equal to ``poles``.

    Solves handout eq. (28)-(29) for ``u = -K x`` (eq. (26)): repeated poles and complex
    conjugate pairs are accepted. The method (orthogonal reduction to controller-Hessenberg
    form, then Ackermann's formula in those coordinates) and the verification are described in
    the module docstring; the result is always checked with :func:`verify_placement`.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix, 1/s (e.g. from :func:`labkit.model.linearize`).
    B : array_like, shape (n, 1) or (n,)
        Input matrix. Its input decides the gain's units: torque input (the handout's B) gives
        ``K_tau`` in N m/rad, N m s/rad; voltage input gives ``K_u`` in V/rad, V s/rad.
    poles : array_like, shape (n,)
        Desired closed-loop poles in 1/s; complex ones in conjugate pairs.
    rtol : float, optional
        Relative tolerance of the verification (default ``1e-6``).

    Returns
    -------
    ndarray, shape (1, n)
        The gain K (unique for one input).

    Raises
    ------
    PlacementError
        (a ``ValueError``) for wrong shapes or non-finite entries, a number of poles other than
        n, poles not closed under conjugation, an uncontrollable pair (A, B), or a result that
        misses the request (ill-conditioning); the message gives the reason and the condition
        number of the controllability matrix.

    Examples
    --------
    >>> from labkit import example_params
    >>> from labkit.model import linearize
    >>> A, B = linearize(example_params(), "up")
    >>> K = place(A, B, [-5, -5, -5, -5])
    >>> K.shape
    (1, 4)
    """
    A, B = _single_input(A, B)
    n = A.shape[0]
    requested = _pole_array(poles, n)
    real, pairs = _conjugate_split(requested)
    info = controllability(A, B)
    H, Q, beta, sub = _controller_hessenberg(A, B[:, 0])
    reason = _uncontrollable_reason(A, B, info, H, sub, beta)
    if reason:
        raise PlacementError(reason)
    # e_n^T p(H), one real factor at a time (module docstring)
    row = np.zeros(n)
    row[-1] = 1.0
    for s in real:
        row = row @ H - s * row
    for s in pairs:
        rH = row @ H
        row = rH @ H - 2.0 * s.real * rH + abs(s) ** 2 * row
    K = (row / (beta * np.prod(sub))) @ Q.T
    verify_placement(A, B, K[None, :], requested, rtol=rtol, _cond=info.cond)
    return K[None, :]


def _multiplicity_tolerances(requested: np.ndarray, rho: float, rtol: float) -> np.ndarray:
    n = requested.size
    dist = np.abs(requested[:, None] - requested[None, :])
    tol = np.empty(n)
    for i in range(n):
        m = 1
        for k in range(2, n + 1):
            if np.count_nonzero(dist[i] <= rho * rtol ** (1.0 / k)) >= k:
                m = k
        tol[i] = rho * rtol ** (1.0 / m)
    return tol


def verify_placement(A, B, K, poles, *, rtol: float = DEFAULT_RTOL, _cond=None) -> PlacementCheck:
    """Check that ``eig(A - B K)`` is the requested pole set, allowing for repeated poles.

    Two checks with one relative tolerance (details in the module docstring): the
    characteristic polynomial coefficients of ``A - B K`` (handout eq. (29)) against
    :func:`characteristic_polynomial` of the request, and the pole sets with a tolerance
    ``rho * rtol**(1/m)`` for an m-fold pole, ``rho`` the largest pole magnitude. Use it on a
    gain from anywhere (``place``, ``control.acker``, a hand calculation).

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, 1) or (n,)
    K : array_like, shape (1, n) or (n,)
        Gain for ``u = -K x``, in the units of B's input.
    poles : array_like, shape (n,)
        Requested poles in 1/s.
    rtol : float, optional
        Relative tolerance (default ``1e-6``).

    Returns
    -------
    PlacementCheck

    Raises
    ------
    PlacementError
        If either check fails; the message lists requested and obtained poles, the errors and
        the condition number of the controllability matrix.
    """
    A, B = _single_input(A, B)
    n = A.shape[0]
    K = _gain(K, n)
    requested = _sort(_pole_array(poles, n))
    want = characteristic_polynomial(requested)
    if not (isinstance(rtol, float | int) and 0 < rtol < 1):
        raise ValueError(f"rtol must be a number in (0, 1), got {rtol!r}")
    got = _sort(np.linalg.eigvals(A - B @ K))
    have = np.poly(got).real
    rho = max(float(np.max(np.abs(requested))), float(np.max(np.abs(got))), _EPS)
    scale = np.array([math.comb(n, j) * rho**j for j in range(n + 1)])
    coef_err = float(np.max(np.abs(have - want) / scale))
    rows, cols = linear_sum_assignment(np.abs(requested[:, None] - got[None, :]))
    matched = got[cols[np.argsort(rows)]]
    errors = np.abs(matched - requested)
    tols = _multiplicity_tolerances(requested, rho, rtol)
    if coef_err <= rtol and np.all(errors <= tols):
        return PlacementCheck(matched, requested, coef_err, errors, tols)
    cond = controllability(A, B).cond if _cond is None else _cond
    sensitivity = float(np.linalg.norm(A - B @ K, 2)) / rho
    worst = int(np.argmax(errors / tols))
    raise PlacementError(
        "the closed-loop poles eig(A - B K) miss the request.\n  requested: "
        f"{requested}\n  obtained:  {matched}\n  largest normalized coefficient error "
        f"{coef_err:.3g} (allowed rtol = {rtol:g}); worst pole {requested[worst]:.6g} off by "
        f"{errors[worst]:.3g} (allowed {tols[worst]:.3g}).\n  Either K is wrong or the "
        "placement is ill-conditioned: condition number of the controllability matrix "
        f"{cond:.3g}, ||A - B K|| / max|pole| = {sensitivity:.3g} (the larger, the more the "
        "poles move when K is rounded). Slower or less clustered poles help."
    )


def coefficient_matching(A, B, coeffs) -> np.ndarray:
    """Gain by matching the coefficients of ``det(sI - (A - B K))`` to a desired polynomial.

    This is what the handout asks students to do by hand (section 2.3: choose the
    characteristic polynomial of eq. (29) and solve for the entries of K), done numerically.
    For one input the closed-loop coefficients are affine in K:
    ``D_cl = a + K C T`` with ``a`` the open-loop coefficients (eq. (24)), ``C`` the
    controllability matrix and ``T`` the upper-triangular Toeplitz matrix of ``a``
    (the Bass-Gura formula), so K solves one linear system. It inherits the conditioning of
    ``C``: use :func:`place` for design, this to cross-check it or a hand calculation.

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, 1) or (n,)
    coeffs : array_like, shape (n + 1,)
        Desired monic characteristic polynomial, highest power first (e.g. from
        :func:`characteristic_polynomial`).

    Returns
    -------
    ndarray, shape (1, n)
        Gain for ``u = -K x`` in the units of B's input.

    Raises
    ------
    PlacementError
        For wrong shapes, a polynomial that is not monic of degree n, or an uncontrollable pair.
    """
    A, B = _single_input(A, B)
    n = A.shape[0]
    d = _matrix("coeffs", coeffs, what="desired characteristic polynomial")
    if d.shape != (n + 1,) or d[0] != 1.0:
        raise PlacementError(
            f"coeffs must be a monic polynomial of degree {n} (shape ({n + 1},), leading 1, "
            f"highest power first), got {d}"
        )
    info = controllability(A, B)
    if info.rank < n:
        raise PlacementError(
            f"the pair (A, B) is not controllable: the controllability matrix has rank "
            f"{info.rank} < {n} (condition number {info.cond:.3g}); no K matches the coefficients"
        )
    a = np.poly(A).real
    T = np.zeros((n, n))
    for i in range(n):
        T[: i + 1, i] = a[i::-1]
    K = np.linalg.solve((info.matrix @ T).T, d[1:] - a[1:])
    return K[None, :]


def closed_loop_poles(A, B, K) -> np.ndarray:
    """Eigenvalues of ``A - B K`` (handout eq. (28)-(29)), sorted, in 1/s.

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m) or (n,)
    K : array_like, shape (m, n) (or (n,) for one input)
        Gain for ``u = -K x`` in the units of B's input (N m/rad... with the handout's B).

    Returns
    -------
    ndarray of complex, shape (n,)
    """
    A, B = _system(A, B)
    K = _gain(K, A.shape[0], m=B.shape[1])
    return _sort(np.linalg.eigvals(A - B @ K))


# --------------------------------------------------------------------------------------------
# 3. LQR


def _weight(name: str, W, size: int, *, definite: bool) -> np.ndarray:
    W = _matrix(name, W, what="LQR weight")
    if W.ndim == 0:
        W = W.reshape(1, 1)
    if W.shape != (size, size):
        raise ValueError(f"{name} must have shape ({size}, {size}), got {W.shape}")
    scale = max(float(np.max(np.abs(W))), np.finfo(float).tiny)
    if np.max(np.abs(W - W.T)) > 1e-10 * scale:
        raise ValueError(f"{name} must be symmetric (LQR weights are quadratic forms), got\n{W}")
    W = 0.5 * (W + W.T)
    lam = np.linalg.eigvalsh(W)
    if definite and lam[0] <= 1e-12 * scale:
        raise ValueError(
            f"{name} must be positive definite (every input must cost something); its smallest "
            f"eigenvalue is {lam[0]:.3g}:\n{W}"
        )
    if not definite and lam[0] < -1e-10 * scale:
        raise ValueError(
            f"{name} must be positive semidefinite (no state may be rewarded); its smallest "
            f"eigenvalue is {lam[0]:.3g}:\n{W}"
        )
    return W


def lqr(A, B, Q, R) -> LqrResult:
    """Linear-quadratic regulator via :func:`control.lqr`, the method students compare with.

    Minimizes ``integral(x^T Q x + u^T R u) dt`` for ``x_dot = A x + B u`` with ``u = -K x``;
    ``K = R^-1 B^T S`` where S solves ``A^T S + S A - S B R^-1 B^T S + Q = 0``.

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m) or (n,)
        Its input sets the units of R and K (torque: R in 1/(N m)^2; voltage: 1/V^2).
    Q : array_like, shape (n, n)
        State weight, symmetric positive semidefinite (units 1/(state unit)^2).
    R : float or array_like, shape (m, m)
        Input weight, symmetric positive definite.

    Returns
    -------
    LqrResult
        ``(K, poles, S)``: K of shape (m, n) (``(1, n)`` for one input), the sorted closed-loop
        poles ``eig(A - B K)`` in 1/s, and the Riccati solution S.

    Raises
    ------
    ValueError
        (``PlacementError`` for A and B) wrong shapes, non-symmetric or indefinite weights, or
        no stabilizing solution (an unstable or marginal mode that Q does not see, or that B
        cannot move).
    """
    import control  # here, not at the top: importing python-control costs over a second

    A, B = _system(A, B)
    n, m = B.shape
    Q = _weight("Q", Q, n, definite=False)
    R = _weight("R", R, m, definite=True)
    try:
        with warnings.catch_warnings():  # overflow or NaN inside the solver: no solution
            warnings.simplefilter("error", RuntimeWarning)
            K, S, _ = control.lqr(A, B, Q, R)
    except RuntimeWarning as exc:
        raise ValueError(
            "the Riccati equation cannot be solved in floating point for these A, B, Q, R "
            f"(the solver says: {exc}); check their units and scale (entries of A from "
            f"{np.min(np.abs(A[A != 0])) if np.any(A) else 0:.3g} to {np.max(np.abs(A)):.3g})"
        ) from None
    except (ValueError, np.linalg.LinAlgError, control.ControlArgument) as exc:
        raise ValueError(
            "the Riccati equation has no stabilizing solution: every unstable or marginally "
            "stable mode of A must be controllable through B and seen by Q (e.g. give theta1 a "
            f"positive weight, the arm angle is a pure integrator); python-control says: {exc}"
        ) from None
    K = np.asarray(K, dtype=float).reshape(m, n)
    poles = _sort(np.linalg.eigvals(A - B @ K))
    # SciPy's solver can return a non-stabilizing solution when a mode on the imaginary axis is
    # invisible to Q (for the pendulum: theta1 unweighted leaves the integrator pole at 0).
    margin = 1e-9 * max(float(np.max(np.abs(poles))), 1.0)
    if np.any(poles.real >= -margin):
        raise ValueError(
            "LQR found no stabilizing gain: closed-loop pole(s) "
            f"{', '.join(f'{s:.3g}' for s in poles[poles.real >= -margin])} 1/s are not in the "
            "open left half plane. Every unstable or marginally stable mode of A must be seen by "
            "Q (detectability; e.g. give theta1 a positive weight, the arm angle is a pure "
            "integrator) and be controllable through B."
        )
    return LqrResult(K, poles, np.asarray(S, dtype=float))


# --------------------------------------------------------------------------------------------
# 4. rig gains


def _km(Km) -> float:
    return validate.positive(Km, "Km (computer output to torque, N m/V)", unit="N m/V")


def _gain_units(system: System) -> dict[str, str]:
    """Unit of each rig gain: V per unit of its state component (V/rad, V s/rad)."""
    def unit(u: str) -> str:
        return {"rad": "V/rad", "rad/s": "V s/rad"}.get(u, f"V/({u})")

    return {name: unit(u) for name, u in zip(system.gain_names, system.state_units,
                                                strict=True)}


#: The smallest tilt (rad) at which an angle gain of :func:`rig_gains` may reach the amplifier's
#: limit :data:`RIG_U_MAX`: 0.5 degree. A rig gain that saturates the motor within half a degree
#: (``|Kp| > RIG_U_MAX / 0.5 deg``, about 1150 V/rad at 10 V) balances nothing; it is the
#: signature of a unit slip (a gain already in V/rad divided by ``Km`` a second time).
RIG_GAIN_MIN_TILT = math.radians(0.5)


def _check_gain_units(gains: dict[str, float], K: np.ndarray, Km: float,
                      system: System) -> None:
    """Refuse angle gains that saturate the amplifier within :data:`RIG_GAIN_MIN_TILT`."""
    limit = RIG_U_MAX / RIG_GAIN_MIN_TILT
    angles = [i for i, u in enumerate(system.state_units) if u == "rad"]
    worst = max(angles, key=lambda i: abs(K[i]), default=None)
    if worst is None:
        return
    name = system.gain_names[worst]
    value = gains[name]
    if abs(value) <= limit:
        return
    as_volts = all(abs(K[i]) <= limit for i in angles)
    cause = (
        f"K looks designed for voltage input already (in V/rad: {name} = {K[worst]:.4g} V/rad "
        f"is a plausible rig gain), and rig_gains divides it by Km = {Km:g} N m/V a second "
        "time; type a voltage-input K (from linearize(p, input='voltage')) into the rig as it "
        "is, or design with the torque-input B"
        if as_volts else
        "either K is not a torque-input gain (N m/rad, designed with the handout's B) or its "
        "poles are far too fast for the rig"
    )
    raise ValueError(
        f"rig gain {name} = {value:.4g} V/rad would drive the amplifier to its "
        f"{RIG_U_MAX:g} V limit at a tilt of {RIG_U_MAX / abs(value):.2g} rad "
        f"({math.degrees(RIG_U_MAX / abs(value)):.2g} deg), below the "
        f"{math.degrees(RIG_GAIN_MIN_TILT):g} deg any balancing gain allows "
        f"(|{name}| <= {limit:.4g} V/rad): {cause}. If the gain is meant, pass "
        "check_units=False"
    )


def rig_gains(K, Km, *, system: System = SINGLE, check_units: bool = True) -> dict[str, float]:
    """Rig gains ``{Kp1, Kp2, Kd1, Kd2}`` from a torque-input gain, handout eq. (27) inverted.

    The rig applies ``tau = -Km (Kp1 theta1 + Kp2 theta2 + Kd1 theta1_dot + Kd2 theta2_dot)``
    (eq. (17)) with theta2 the upright deviation ``phi = theta2 - pi`` when balancing, so
    ``K_tau = Km [Kp1, Kp2, Kd1, Kd2]`` (eq. (27)). For another system the names are its
    ``gain_names`` and ``Km`` its ``voltage_gain``.

    Signs of a stabilizing upright design with labkit's model (angles in the same sense as
    theta2, docs/conventions.md): ``Kp2 > 0`` and ``Kd2 > 0`` (when the pendulum leans to
    ``phi > 0`` the arm is driven with negative torque, which swings the pendulum back: B[3] > 0),
    and ``Kp1 < 0`` always: the constant coefficient of eq. (29) is ``det(B K - A)``, which is
    ``Kp1 Km det([B, -A[:, 1:]])`` because theta1 does not appear in A, and stability needs it
    positive. The "wrong" sign of Kp1 is the non-minimum-phase arm: to bring the arm back the
    controller first tips the pendulum towards the target. Typically ``Kd1 < 0`` too.

    Parameters
    ----------
    K : array_like, shape (1, n) or (n,)
        ``K_tau`` for ``tau = -K x``, designed with torque input (the handout's B): N m/rad for
        the angles, N m s/rad for the rates.
    Km : float
        Gain from computer output to torque, N m/V (``PendulumParams.Km``).
    system : labkit.systems.System, optional
        Whose gains (default the single pendulum: ``n = 4``).
    check_units : bool, optional
        Refuse (default) an angle gain that would reach :data:`RIG_U_MAX` within
        :data:`RIG_GAIN_MIN_TILT` (0.5 degree) of tilt: a unit slip, typically a K designed
        for voltage input (already V/rad) divided by ``Km`` again.

    Returns
    -------
    dict
        ``{"Kp1", "Kp2"}`` in V/rad and ``{"Kd1", "Kd2"}`` in V s/rad, as floats (the
        system's ``gain_names``).

    Raises
    ------
    ValueError
        A bad ``K`` (shape, non-finite) or ``Km``; with ``check_units``, an angle gain beyond
        ``RIG_U_MAX / RIG_GAIN_MIN_TILT`` V/rad, with the likely cause.
    """
    Km = _km(Km)
    K = _gain(K, system.n_states)[0]
    if not isinstance(check_units, bool):
        raise validate.InputError(f"check_units must be True or False, got "
                                  f"{validate.describe(check_units)}")
    with np.errstate(over="ignore"):
        gains = {name: float(k / Km) for name, k in zip(system.gain_names, K, strict=True)}
    bad = [name for name, v in gains.items() if not math.isfinite(v)]
    if bad:
        raise ValueError(f"rig gain {bad[0]} = K / Km overflows (K = {K}, Km = {Km:g} N m/V): "
                         "the gain is far beyond anything a rig can use")
    if check_units:
        _check_gain_units(gains, K, Km, system)
    return gains


def gain_vector(gains, Km, *, system: System = SINGLE) -> np.ndarray:
    """Torque-input gain ``K_tau = Km [Kp1, Kp2, Kd1, Kd2]``, handout eq. (27).

    Parameters
    ----------
    gains : mapping
        Exactly the keys ``Kp1, Kp2`` (V/rad) and ``Kd1, Kd2`` (V s/rad), as returned by
        :func:`rig_gains` (the system's ``gain_names``).
    Km : float
        Gain from computer output to torque, N m/V.
    system : labkit.systems.System, optional
        Whose gains (default the single pendulum).

    Returns
    -------
    ndarray, shape (1, n)
        ``K_tau`` in N m/rad and N m s/rad for ``tau = -K x``.
    """
    Km = _km(Km)
    names = system.gain_names
    units = _gain_units(system)
    try:
        keys = set(gains)
    except TypeError:
        raise ValueError(f"gains must be a mapping with keys {names}, got {gains!r}") from None
    if keys != set(names):
        missing, extra = set(names) - keys, keys - set(names)
        raise ValueError(
            f"gains must have exactly the keys {', '.join(names)} "
            f"({', '.join(f'{k} in {u}' for k, u in units.items())})"
            + (f"; missing {sorted(missing)}" if missing else "")
            + (f"; unknown {sorted(extra)}" if extra else "")
        )
    values = []
    for name in names:
        values.append(validate.real(gains[name], f"gain {name}", unit=units[name]))
    with np.errstate(over="ignore"):
        out = Km * np.array([values])
    if not np.all(np.isfinite(out)):
        raise ValueError(f"K_tau = Km * gains overflows for gains {values}, Km = {Km:g} N m/V")
    return out


# --------------------------------------------------------------------------------------------
# 5. controllers


def state_feedback(
    K,
    *,
    input: Literal["torque", "voltage"],
    Km: float | None = None,
    about: str | None = None,
    system: System = SINGLE,
) -> LinearFeedback:
    """Controller ``(t, x) -> u`` in volts for ``labkit.simulate`` and the rig (eq. (17), (26)).

    ``u = -K_u (x - x_eq)`` with the wrapped angles' deviations wrapped to (-pi, pi]; for the
    single pendulum ``u = -K_u [theta1, wrap(theta2 - theta2_eq), theta1_dot, theta2_dot]``
    with ``theta2_eq = pi`` upright, 0 hanging; the raw state has theta2 = pi upright and the
    deviation is wrapped (the formula of :func:`labkit.model.wrap_angle`), so
    theta2 = pi + 2 pi gives the same u as theta2 = pi. theta1 is not wrapped (the arm's
    revolutions count).

    The controller always returns volts (the computer output; the plant sees ``tau = Km u``).
    To make the units impossible to confuse, ``input`` has no default: say which input K was
    designed for. The result is a :class:`labkit.simulate.LinearFeedback`, so ``simulate``
    and ``simulate_batch`` run it compiled; called directly, ``x`` of shape (n,) gives a float
    and a batch of shape (m, n) gives shape (m,).

    Parameters
    ----------
    K : array_like, shape (1, n) or (n,)
        Gain for ``u = -K x``.
    input : {"torque", "voltage"}
        ``"torque"``: K is ``K_tau`` (N m/rad, N m s/rad; designed with the handout's B) and
        ``Km`` is required; the controller uses ``K_u = K_tau / Km``. ``"voltage"``: K is
        already ``K_u`` (V/rad, V s/rad; designed with ``linearize(..., input="voltage")``),
        and ``Km`` must not be given.
    Km : float, optional
        Gain from computer output to torque, N m/V; only with ``input="torque"``.
    about : str, optional
        Equilibrium the gain was designed about: one of ``system.equilibria`` (default
        ``system.balance``: ``"up"`` for the single pendulum, or ``"down"``).
    system : labkit.systems.System, optional
        The system (default the single pendulum).

    Returns
    -------
    LinearFeedback
        Immutable callable; its ``K`` holds the voltage gains ``K_u`` (V/rad, V s/rad) and
        ``x_ref`` the equilibrium (``[0, pi, 0, 0]`` or ``[0, 0, 0, 0]`` for the single
        pendulum).

    Examples
    --------
    >>> ctrl = state_feedback([-0.005, 0.1, -0.004, 0.01], input="torque", Km=0.005)
    >>> round(ctrl(0.0, [0.0, 3.0, 0.0, 0.0]), 4)  # leaning to phi = 3 - pi < 0: push u > 0
    2.8319
    """
    if not isinstance(system, System):
        raise TypeError(f"system must be a labkit.systems.System, got {type(system).__name__}")
    about = system.balance if about is None else about
    system.equilibrium(about)  # a clear error for an unknown equilibrium
    if input == "torque":
        if Km is None:
            raise ValueError(
                "input='torque': K is in N m/rad and N m s/rad, so Km (N m/V) is needed to turn "
                "it into volts; pass Km=p.Km"
            )
        scale = 1.0 / _km(Km)
    elif input == "voltage":
        if Km is not None:
            raise ValueError(
                "input='voltage': K is already in V/rad and V s/rad, so Km must not be given "
                "(did you mean input='torque'?)"
            )
        scale = 1.0
    else:
        raise ValueError(
            f"input must be 'torque' (K in N m/rad) or 'voltage' (K in V/rad), got {input!r}"
        )
    return LinearFeedback(scale * _gain(K, system.n_states)[0], about=about,
                          wrap=system.wrap_indices, system=system)


# --------------------------------------------------------------------------------------------
# 6. the rig's limits

#: The rig's amplifier saturation, V (``labkit.rig.spec.AMPLIFIER_LIMIT``: the QUBE-Servo 2's
#: +-10 V recommended input, docs/sources.md; the handout's "saturation" limit). A serial rig
#: clamps lower by default (``labkit.rig.active_clamp()``, the lab's configuration).
RIG_U_MAX = float(_spec.AMPLIFIER_LIMIT)
#: The rig's control loop and sample rate, Hz (``labkit.rig.spec.LOOP_RATE``).
RIG_RATE = float(_spec.LOOP_RATE)
#: Bandwidth the rig's loop can follow, rad/s: the cut-off of its filtered-derivative velocity
#: estimate ``wc s / (s + wc)`` (``labkit.rig.spec.VELOCITY_CUTOFF``, Quanser's 50 rad/s).
#: Closed-loop poles beyond it ask for rates the controller cannot measure (the handout's
#: "bandwidth limitation", section 2.3); the 500 Hz sampling (3142 rad/s) is far above.
RIG_BANDWIDTH = float(_spec.VELOCITY_CUTOFF)


# --------------------------------------------------------------------------------------------
# 7. output feedback: a controller from the measured angles alone (handout section 2, "a
#    controller based on position information alone")


def discretize(A, B, rate: float = RIG_RATE) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretization ``x[k+1] = Phi x[k] + Gamma u[k]`` at ``rate``.

    The plant as the rig's computer sees it: the input is held for one sample ``T = 1/rate``
    (``scipy.signal.cont2discrete``, method ``"zoh"``: ``Phi = e^{A T}``,
    ``Gamma = int_0^T e^{A s} ds B``).

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix, 1/s (e.g. ``linearize(p, "up", input="voltage")``).
    B : array_like, shape (n, 1) or (n,)
        Input matrix (its input's unit: V for the voltage model).
    rate : float, optional
        Sample rate, Hz (default :data:`RIG_RATE`).

    Returns
    -------
    Phi : ndarray, shape (n, n)
    Gamma : ndarray, shape (n, 1)
    """
    from scipy.signal import cont2discrete

    A, B = _single_input(A, B)
    rate = validate.positive(rate, "rate", unit="Hz")
    n = A.shape[0]
    Phi, Gamma, *_ = cont2discrete((A, B, np.eye(n), np.zeros((n, 1))), 1.0 / rate,
                                   method="zoh")
    return np.asarray(Phi, dtype=float), np.asarray(Gamma, dtype=float)


def _voltage_gain(p, K, input, system: System, about: str) -> np.ndarray:
    """``K`` given in ``input`` units as the voltage gain ``K_u`` (shape (n,))."""
    Km = system.voltage_gain(p) if input == "torque" else None
    return state_feedback(K, input=input, Km=Km, about=about, system=system).K


def observer_gain(Phi, C, poles, *, rate: float = RIG_RATE, rtol: float = 1e-6) -> np.ndarray:
    """Luenberger observer gain L with ``eig(Phi - L C)`` at ``exp(poles / rate)``.

    Pole placement on the dual pair ``(Phi^T, C^T)`` (``scipy.signal.place_poles``, the method
    behind ``control.place``; Luenberger, IEEE Trans. Mil. Electron. 8 (1964) 74). The poles
    are asked for in the s-plane (1/s), like a controller's, and mapped to the z-plane of the
    sampled loop. The result is checked: the observer's eigenvalues must match the request.

    Parameters
    ----------
    Phi : array_like, shape (n, n)
        The sampled plant's state matrix (:func:`discretize`).
    C : array_like, shape (r, n)
        Which combinations of the state are measured (rows of the identity for angles).
    poles : array_like, shape (n,)
        Observer poles, 1/s, complex ones in conjugate pairs; no pole more than ``r`` times
        (SciPy's limit for ``r`` measurements).
    rate : float, optional
        Sample rate, Hz (default :data:`RIG_RATE`).
    rtol : float, optional
        Relative tolerance of the check of the placed eigenvalues.

    Returns
    -------
    ndarray, shape (n, r)

    Raises
    ------
    PlacementError
        The pair is not observable, the poles are not n, not in conjugate pairs, repeated more
        than ``r`` times, or the placement misses them.
    """
    from scipy.signal import place_poles

    Phi = _matrix("Phi", Phi, what="sampled state matrix")
    C = _matrix("C", C, what="measurement matrix")
    if Phi.ndim != 2 or Phi.shape[0] != Phi.shape[1] or Phi.size == 0:
        raise PlacementError(f"Phi must be a square (n, n) matrix, got shape {Phi.shape}")
    n = Phi.shape[0]
    if C.ndim == 1:
        C = C[None, :]
    if C.ndim != 2 or C.shape[1] != n or C.shape[0] == 0:
        raise PlacementError(f"C must have shape (r, {n}) for Phi of shape {Phi.shape}, got "
                             f"{C.shape}")
    r = C.shape[0]
    rate = validate.positive(rate, "rate", unit="Hz")
    requested = _pole_array(poles, n)
    _conjugate_split(requested)  # conjugate pairs, or a clear error
    if np.any(requested.real >= 0):
        raise PlacementError(f"observer poles must have negative real parts (1/s), got "
                             f"{requested}")
    scale = float(np.max(np.abs(requested)))
    for s in requested:
        times = int(np.count_nonzero(np.abs(requested - s) <= 1e-9 * scale))
        if times > r:
            raise PlacementError(
                f"the observer pole {s:.4g} 1/s is repeated {times} times, more than the {r} "
                f"measurements allow (scipy.signal.place_poles); spread the poles a little "
                f"(e.g. {s.real:.3g}, {1.1 * s.real:.3g}, ...)")
    obs = controllability(Phi.T, C.T)
    if obs.rank < n:
        raise PlacementError(
            f"the measurements C do not observe the state: the observability matrix has rank "
            f"{obs.rank} < {n}; measure another component")
    z = np.exp(requested / rate)
    try:
        L = place_poles(Phi.T, C.T, z).gain_matrix.T
    except ValueError as exc:
        raise PlacementError(f"observer placement failed (scipy.signal.place_poles): {exc}"
                             ) from None
    got = np.linalg.eigvals(Phi - L @ C)
    rows, cols = linear_sum_assignment(np.abs(z[:, None] - got[None, :]))
    miss = float(np.max(np.abs(z[rows] - got[cols])))
    if not np.all(np.isfinite(L)) or miss > rtol * max(1.0, float(np.max(np.abs(z)))) * 10:
        raise PlacementError(f"the observer's eigenvalues miss the request by {miss:.3g} (z "
                             "plane): ill-conditioned placement, choose less extreme poles")
    return L


def observer_compensator(
    p,
    K,
    poles,
    *,
    input: Literal["torque", "voltage"],
    rate: float = RIG_RATE,
    about: str | None = None,
    system: System = SINGLE,
):
    """A controller from the measured angles alone: a Luenberger observer and ``u = -K x_hat``.

    The observer runs on the rig's computer at ``rate`` on the zero-order-hold model of the
    plant (:func:`discretize` of ``system.linearize(p, about, input="voltage")``):

    .. code-block:: text

        x_hat[k+1] = Phi x_hat[k] + Gamma u[k] + L (y[k] - C x_hat[k])
        u[k]       = -K x_hat[k]        (V; u the applied, clipped value in the first line)

    with ``y`` the measured angles (the single pendulum's ``[theta1, phi]``), ``C`` the rows of
    the identity that pick them, ``L`` from :func:`observer_gain` and ``x_hat[0]`` the first
    measured angles with zero rates. Without saturation the closed loop's poles are the
    controller's (of ``Phi - Gamma K``) and the observer's, the separation principle
    (:func:`sampled_closed_loop_poles` shows it). The estimate is a prediction (it uses
    ``y[k]`` for ``x_hat[k+1]``), which costs one sample of delay: at 500 Hz, 2 ms.

    Parameters
    ----------
    p : PendulumParams (or the system's ``params_type``)
        The model the observer runs.
    K : array_like, shape (n,) or (1, n)
        The state-feedback gain, in ``input`` units (as for :func:`state_feedback`).
    poles : array_like, shape (n,)
        Observer poles, 1/s (usually 2-5 times further left than the controller's).
    input : {"torque", "voltage"}
        Units of ``K``.
    rate : float, optional
        The rig computer's rate, Hz (default :data:`RIG_RATE`).
    about : str, optional
        Equilibrium (default ``system.balance``: upright).
    system : labkit.systems.System, optional

    Returns
    -------
    labkit.simulate.LinearCompensator
        ``Ad = Phi - L C``, ``Bd = L``, ``Ed = Gamma``, ``Cd = -K_u``, ``Dd = 0``; its ``K``
        is ``K_u``.
    """
    if not isinstance(system, System):
        raise TypeError(f"system must be a labkit.systems.System, got {type(system).__name__}")
    about = system.balance if about is None else about
    system.check_params(p)
    K_u = _voltage_gain(p, K, input, system, about)
    A, B = system.linearize(p, about, input="voltage")
    Phi, Gamma = discretize(A, B, rate)
    nc = system.n_coordinates
    C = np.eye(system.n_states)[:nc]
    L = observer_gain(Phi, C, poles, rate=rate)
    return LinearCompensator(Phi - L @ C, L, -K_u, np.zeros(nc), Ed=Gamma, init=C.T,
                             outputs=tuple(range(nc)), about=about,
                             wrap=system.wrap_indices, system=system, K=K_u)


def filtered_derivative(
    K,
    *,
    input: Literal["torque", "voltage"],
    Km: float | None = None,
    wc: float = RIG_BANDWIDTH,
    rate: float = RIG_RATE,
    about: str | None = None,
    system: System = SINGLE,
):
    """The rig's PD law (handout eq. (17)) with velocities from a filtered difference.

    What the rig's computer does (:mod:`labkit.rig.computer`): each rate is the estimate
    ``wc s / (s + wc)`` of its measured angle, discretized by Tustin's rule
    (:func:`labkit.rig.computer.velocity_filter_coefficients`: ``v[k] = a v[k-1] + b (y[k] -
    y[k-1])``), starting at rest (``v = 0``), and ``u = -(Kp y + Kd v)``. As a compensator
    with one state per angle, ``w[k] = a v[k-1] - b y[k-1]``:

    .. code-block:: text

        v[k]   = w[k] + b y[k]
        u[k]   = -Kd w[k] - (Kp + b Kd) y[k]
        w[k+1] = a w[k] + b (a - 1) y[k],       w[0] = -b y[0]

    The lower ``wc``, the later and smaller the rate estimate: the cost of measuring positions
    only (the rig's loop is not modelled here: no encoder steps, no loop delay).

    Parameters
    ----------
    K : array_like, shape (n,) or (1, n)
        The state-feedback gain ``[Kp..., Kd...]`` in ``input`` units.
    input : {"torque", "voltage"}
        Units of ``K`` (``"torque"`` needs ``Km``).
    Km : float, optional
        N m/V, with ``input="torque"`` only.
    wc : float, optional
        Filter cut-off, rad/s (default the rig's 50 rad/s, :data:`RIG_BANDWIDTH`).
    rate : float, optional
        Sample rate, Hz (default :data:`RIG_RATE`).
    about : str, optional
        Equilibrium (default ``system.balance``).
    system : labkit.systems.System, optional

    Returns
    -------
    labkit.simulate.LinearCompensator
        Its ``K`` is the voltage gain.
    """
    from .rig.computer import velocity_filter_coefficients
    if not isinstance(system, System):
        raise TypeError(f"system must be a labkit.systems.System, got {type(system).__name__}")
    about = system.balance if about is None else about
    K_u = state_feedback(K, input=input, Km=Km, about=about, system=system).K
    wc = validate.positive(wc, "wc (the velocity filter's cut-off)", unit="rad/s")
    rate = validate.positive(rate, "rate", unit="Hz")
    a, b = velocity_filter_coefficients(wc, rate)
    nc = system.n_coordinates
    Kp, Kd = K_u[:nc], K_u[nc:]
    eye = np.eye(nc)
    return LinearCompensator(a * eye, b * (a - 1.0) * eye, -Kd, -(Kp + b * Kd), init=-b * eye,
                             outputs=tuple(range(nc)), about=about, wrap=system.wrap_indices,
                             system=system, K=K_u)


def sampled_closed_loop_poles(A, B, controller, *, rate: float = RIG_RATE) -> np.ndarray:
    """Poles of the sampled linear closed loop (plant held between samples, no saturation).

    The plant is :func:`discretize`\\ d at ``rate``; a :class:`~labkit.simulate.LinearFeedback`
    closes ``Phi - Gamma K``, a :class:`~labkit.simulate.LinearCompensator` the block matrix
    of plant and compensator states. Each eigenvalue ``z`` is reported as its s-plane
    equivalent ``rate * log(z)`` (1/s; ``-inf`` for ``z = 0``), comparable with
    :func:`closed_loop_poles` of the continuous design (the two agree as ``rate`` grows).

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, 1) or (n,)
        The **voltage** model (the controllers output volts), in the deviation from the
        controller's reference.
    controller : LinearFeedback or LinearCompensator
    rate : float, optional
        Sample rate, Hz.

    Returns
    -------
    ndarray of complex, shape (n + q,)
        Sorted; ``q`` compensator states.
    """
    Phi, Gamma = discretize(A, B, rate)
    n = Phi.shape[0]
    if isinstance(controller, LinearFeedback):
        if controller.K.size != n:
            raise ValueError(f"the controller has {controller.K.size} gains, the model {n} "
                             "states")
        M = Phi - Gamma @ controller.K[None, :]
    elif isinstance(controller, LinearCompensator):
        if controller.n_states != n:
            raise ValueError(f"the compensator is for {controller.n_states} states, the model "
                             f"has {n}")
        C = np.eye(n)[list(controller.outputs)]
        Dc = controller.Dd[None, :] @ C  # u = Cd z + Dc x
        Cd = controller.Cd[None, :]
        Ed = controller.Ed[:, None]
        M = np.block([[Phi + Gamma @ Dc, Gamma @ Cd],
                      [controller.Bd @ C + Ed @ Dc, controller.Ad + Ed @ Cd]])
    else:
        raise TypeError("controller must be a LinearFeedback or a LinearCompensator, got "
                        f"{type(controller).__name__}")
    z = np.linalg.eigvals(M).astype(complex)
    with np.errstate(divide="ignore"):
        s = np.where(z == 0, -np.inf, float(rate) * np.log(np.where(z == 0, 1.0, z)))
    return _sort(s)


# ------------------------------------------------------- names that moved to labkit.closedloop

_MOVED = (
    "RECOVERY_TOL", "LIGHT_DAMPING", "ARM_SWING", "Evaluation", "RegionOfAttraction",
    "Robustness", "closed_loop_metrics", "saturation_cause", "evaluate",
    "region_of_attraction", "robustness", "MAX_T_FINAL", "MAX_RUNS", "MIN_TILT_RESOLUTION",
)


__all__ += [name for name in _MOVED if not name.startswith("_")]  # `import *` gives them too


def __getattr__(name: str):
    # the closed-loop evaluation simulates a design, so it lives in labkit.closedloop (which
    # builds on this module); its names still import from here
    if name in _MOVED:
        from . import closedloop

        return getattr(closedloop, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_MOVED))

"""Controller design for the rotary pendulum: pole placement, LQR, rig gains, feedback laws.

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
   whole package, run compiled by ``simulate``).

6. closed-loop evaluation on the nonlinear model: :func:`evaluate` (poles, damping, and
   settling, overshoot, voltage and saturation from a set of initial tilts, with warnings at the
   rig's voltage and bandwidth limits), :func:`region_of_attraction` (a map over initial
   ``(phi, phi_dot)`` and arm angle, and the largest recovered tilt) and :func:`robustness`
   (Monte Carlo over the identified parameters' uncertainty). They take a gain (or a
   controller from section 5) and a :class:`~labkit.params.PendulumParams` and call the
   simulation engine (:func:`labkit.simulate.simulate_batch`); they compute, never plot
   (:mod:`labkit.plots` draws their results).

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
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np
import pandas as pd
import scipy.linalg
from scipy.optimize import linear_sum_assignment

from .data import GAIN_NAMES as _RECORDED_GAINS
from .data import META_UNITS
from .model import linearize, wrap_angle
from .params import FIELDS, PendulumParams
from .simulate import BatchResult, LinearFeedback, simulate_batch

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
    "Evaluation",
    "RegionOfAttraction",
    "Robustness",
    "closed_loop_metrics",
    "saturation_cause",
    "evaluate",
    "region_of_attraction",
    "robustness",
]

#: Default relative tolerance of :func:`verify_placement` (see the module docstring).
DEFAULT_RTOL = 1e-6
#: Rig gain names in the order of the state (handout eq. (17), (27)).
GAIN_NAMES: tuple[str, ...] = _RECORDED_GAINS  # the recording format's (labkit.data)
_GAIN_UNITS = {name: META_UNITS[name] for name in GAIN_NAMES}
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
    try:
        if np.iscomplexobj(value):
            raise TypeError
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise PlacementError(
            f"{name} ({what}) must be a real numeric array, got {value!r}"
        ) from None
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


def _pole_array(poles, n: int | None = None) -> np.ndarray:
    try:
        arr = np.asarray(poles, dtype=complex)
    except (TypeError, ValueError):
        raise PlacementError(f"poles must be numbers (1/s), got {poles!r}") from None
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
    c = np.asarray(coeffs)
    if c.ndim != 1 or c.size < 2:
        raise ValueError(
            f"coeffs must be a 1-D array of at least 2 coefficients (highest power first), "
            f"got shape {c.shape}"
        )
    if np.iscomplexobj(c) or not np.all(np.isfinite(c.astype(float))):
        raise ValueError(f"coeffs must be finite real numbers, got {c}")
    c = c.astype(float)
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
    try:
        zeta, omega_n = np.broadcast_arrays(
            np.atleast_1d(np.asarray(zeta, dtype=float)),
            np.atleast_1d(np.asarray(omega_n, dtype=float)),
        )
    except (TypeError, ValueError) as exc:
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
    for z, w in zip(zeta, omega_n, strict=True):
        if z < 1.0:
            wd = w * math.sqrt(1.0 - z * z)
            poles += [complex(-z * w, wd), complex(-z * w, -wd)]
        else:
            r = w * math.sqrt(z * z - 1.0)
            poles += [complex(-z * w - r), complex(-w * w / (z * w + r))]  # no cancellation
    return _sort(np.array(poles))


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
    return np.abs(np.asarray(poles, dtype=complex))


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
    s = np.asarray(poles, dtype=complex)
    w = np.abs(s)
    out = np.full(s.shape, np.nan)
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
    for _ in range(n - 1):
        blocks.append(A @ blocks[-1])
    C = np.hstack(blocks)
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
        K, S, _ = control.lqr(A, B, Q, R)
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
    if isinstance(Km, bool) or not isinstance(Km, int | float | np.floating | np.integer):
        raise ValueError(f"Km (computer output to torque, N m/V) must be a number, got {Km!r}")
    Km = float(Km)
    if not (math.isfinite(Km) and Km > 0):
        raise ValueError(f"Km (computer output to torque) must be finite and > 0 N m/V, got {Km}")
    return Km


def rig_gains(K, Km) -> dict[str, float]:
    """Rig gains ``{Kp1, Kp2, Kd1, Kd2}`` from a torque-input gain, handout eq. (27) inverted.

    The rig applies ``tau = -Km (Kp1 theta1 + Kp2 theta2 + Kd1 theta1_dot + Kd2 theta2_dot)``
    (eq. (17)) with theta2 the upright deviation ``phi = theta2 - pi`` when balancing, so
    ``K_tau = Km [Kp1, Kp2, Kd1, Kd2]`` (eq. (27)).

    Signs of a stabilizing upright design with labkit's model (angles in the same sense as
    theta2, docs/conventions.md): ``Kp2 > 0`` and ``Kd2 > 0`` (when the pendulum leans to
    ``phi > 0`` the arm is driven with negative torque, which swings the pendulum back: B[3] > 0),
    and ``Kp1 < 0`` always: the constant coefficient of eq. (29) is ``det(B K - A)``, which is
    ``Kp1 Km det([B, -A[:, 1:]])`` because theta1 does not appear in A, and stability needs it
    positive. The "wrong" sign of Kp1 is the non-minimum-phase arm: to bring the arm back the
    controller first tips the pendulum towards the target. Typically ``Kd1 < 0`` too.

    Parameters
    ----------
    K : array_like, shape (1, 4) or (4,)
        ``K_tau`` for ``tau = -K x``, designed with torque input (the handout's B): N m/rad for
        the angles, N m s/rad for the rates.
    Km : float
        Gain from computer output to torque, N m/V (``PendulumParams.Km``).

    Returns
    -------
    dict
        ``{"Kp1", "Kp2"}`` in V/rad and ``{"Kd1", "Kd2"}`` in V s/rad, as floats.
    """
    Km = _km(Km)
    K = _gain(K, 4)[0]
    return {name: float(k / Km) for name, k in zip(GAIN_NAMES, K, strict=True)}


def gain_vector(gains, Km) -> np.ndarray:
    """Torque-input gain ``K_tau = Km [Kp1, Kp2, Kd1, Kd2]``, handout eq. (27).

    Parameters
    ----------
    gains : mapping
        Exactly the keys ``Kp1, Kp2`` (V/rad) and ``Kd1, Kd2`` (V s/rad), as returned by
        :func:`rig_gains`.
    Km : float
        Gain from computer output to torque, N m/V.

    Returns
    -------
    ndarray, shape (1, 4)
        ``K_tau`` in N m/rad and N m s/rad for ``tau = -K x``.
    """
    Km = _km(Km)
    try:
        keys = set(gains)
    except TypeError:
        raise ValueError(f"gains must be a mapping with keys {GAIN_NAMES}, got {gains!r}") from None
    if keys != set(GAIN_NAMES):
        missing, extra = set(GAIN_NAMES) - keys, keys - set(GAIN_NAMES)
        raise ValueError(
            f"gains must have exactly the keys {', '.join(GAIN_NAMES)} "
            f"({', '.join(f'{k} in {u}' for k, u in _GAIN_UNITS.items())})"
            + (f"; missing {sorted(missing)}" if missing else "")
            + (f"; unknown {sorted(extra)}" if extra else "")
        )
    values = []
    for name in GAIN_NAMES:
        v = gains[name]
        if isinstance(v, bool) or not isinstance(v, int | float | np.floating | np.integer):
            raise ValueError(f"gain {name} must be a number in {_GAIN_UNITS[name]}, got {v!r}")
        if not math.isfinite(v):
            raise ValueError(f"gain {name} must be finite, got {v!r} {_GAIN_UNITS[name]}")
        values.append(float(v))
    return Km * np.array([values])


# --------------------------------------------------------------------------------------------
# 5. controllers


def state_feedback(
    K,
    *,
    input: Literal["torque", "voltage"],
    Km: float | None = None,
    about: Literal["up", "down"] = "up",
) -> LinearFeedback:
    """Controller ``(t, x) -> u`` in volts for ``labkit.simulate`` and the rig (eq. (17), (26)).

    ``u = -K_u [theta1, wrap(theta2 - theta2_eq), theta1_dot, theta2_dot]`` with
    ``theta2_eq = pi`` upright, 0 hanging; the raw state has theta2 = pi upright and the
    deviation is wrapped to (-pi, pi] (the formula of :func:`labkit.model.wrap_angle`), so
    theta2 = pi + 2 pi gives the same u as theta2 = pi. theta1 is not wrapped (the arm's
    revolutions count).

    The controller always returns volts (the computer output; the plant sees ``tau = Km u``).
    To make the units impossible to confuse, ``input`` has no default: say which input K was
    designed for. The result is a :class:`labkit.simulate.LinearFeedback`, so ``simulate``
    and ``simulate_batch`` run it compiled; called directly, ``x`` of shape (4,) gives a float
    and a batch of shape (n, 4) gives shape (n,).

    Parameters
    ----------
    K : array_like, shape (1, 4) or (4,)
        Gain for ``u = -K x``.
    input : {"torque", "voltage"}
        ``"torque"``: K is ``K_tau`` (N m/rad, N m s/rad; designed with the handout's B) and
        ``Km`` is required; the controller uses ``K_u = K_tau / Km``. ``"voltage"``: K is
        already ``K_u`` (V/rad, V s/rad; designed with ``linearize(..., input="voltage")``),
        and ``Km`` must not be given.
    Km : float, optional
        Gain from computer output to torque, N m/V; only with ``input="torque"``.
    about : {"up", "down"}, optional
        Equilibrium the gain was designed about (default ``"up"``).

    Returns
    -------
    LinearFeedback
        Immutable callable; its ``K`` holds the voltage gains ``K_u`` (V/rad, V s/rad) and
        ``x_ref`` the equilibrium ``[0, pi, 0, 0]`` or ``[0, 0, 0, 0]``.

    Examples
    --------
    >>> ctrl = state_feedback([-0.005, 0.1, -0.004, 0.01], input="torque", Km=0.005)
    >>> round(ctrl(0.0, [0.0, 3.0, 0.0, 0.0]), 4)  # leaning to phi = 3 - pi < 0: push u > 0
    2.8319
    """
    if about not in ("up", "down"):
        raise ValueError(f"about must be 'up' (theta2 = pi) or 'down' (theta2 = 0), got {about!r}")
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
    return LinearFeedback(scale * _gain(K, 4)[0], about=about, wrap=(1,))


# --------------------------------------------------------------------------------------------
# 6. closed-loop evaluation on the nonlinear model

def _rig_default(option: str) -> float:
    # the simulated rig's option defaults are the one place these numbers are written
    from .rig.sim import SIM_OPTIONS

    return SIM_OPTIONS[option][1]


#: The rig's amplifier saturation, V (the simulated rig's ``u_max`` default, from the QUBE-Servo
#: 2's +-10 V recommended input, docs/sources.md; the handout's "saturation" limit).
RIG_U_MAX = float(_rig_default("u_max"))
#: The rig's control loop and sample rate, Hz (the simulated rig's ``rate`` default).
RIG_RATE = float(_rig_default("rate"))
#: Bandwidth the rig's loop can follow, rad/s: the cut-off of its filtered-derivative velocity
#: estimate ``wc s / (s + wc)`` (the simulated rig's ``velocity_filter`` default, Quanser's
#: 50 rad/s). Closed-loop poles beyond it ask for rates the controller cannot measure (the
#: handout's "bandwidth limitation", section 2.3); the 500 Hz sampling (3142 rad/s) is far above.
RIG_BANDWIDTH = float(_rig_default("velocity_filter"))

#: A run counts as recovered (balanced again) when the pendulum never passed the horizontal
#: (``|phi| < pi/2`` at every stored sample) and at the end ``|phi| <= 0.02`` rad and both rates
#: are below 0.2 rad/s in magnitude.
RECOVERY_TOL = {"phi": 0.02, "rates": 0.2, "fall": math.pi / 2}


def _feedback(p: PendulumParams, K, input) -> LinearFeedback:
    """The voltage-output controller for gain ``K`` given in ``input`` units (see evaluate)."""
    if not isinstance(p, PendulumParams):
        raise TypeError(f"p must be a PendulumParams, got {type(p).__name__}")
    if isinstance(K, LinearFeedback):
        if input is not None:
            raise ValueError(
                "K is a LinearFeedback (already in volts): do not give input=... with it"
            )
        if K.K.size != 4 or not np.allclose(K.x_ref, [0.0, math.pi, 0.0, 0.0]) or 1 not in K.wrap:
            raise ValueError(
                "the controller must be upright state feedback (LinearFeedback with about='up' "
                f"and theta2 wrapped), got K = {K.K}, x_ref = {K.x_ref}, wrap = {K.wrap}"
            )
        return K
    if isinstance(K, Mapping):
        if input is not None:
            raise ValueError(
                "K is a dict of rig gains (Kp1, Kp2 in V/rad, Kd1, Kd2 in V s/rad): do not give "
                "input=... with it"
            )
        return LinearFeedback(gain_vector(K, 1.0)[0], about="up", wrap=(1,))
    if input is None:
        raise ValueError(
            "say which input the gain K was designed for: input='torque' (K in N m/rad, "
            "designed with the handout's B) or input='voltage' (K in V/rad)"
        )
    return state_feedback(K, input=input, Km=p.Km if input == "torque" else None, about="up")


def _positive(name: str, value, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ValueError(f"{name} must be a number in {unit}, got {value!r}")
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be finite and > 0 {unit}, got {value!r}")
    return value


def _tilts(tilts) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(tilts, dtype=float))
    if arr.ndim != 1 or arr.size == 0 or not np.all(np.isfinite(arr)):
        raise ValueError(
            f"tilts must be a non-empty 1-D sequence of finite angles (rad), got {tilts!r}"
        )
    if np.any(arr == 0) or np.any(np.abs(arr) >= math.pi / 2):
        raise ValueError(
            "each initial tilt phi0 = theta2 - pi must be nonzero and below pi/2 rad (the "
            f"horizontal) in magnitude, got {arr}"
        )
    return arr


def _run(p, x0s, t_final, fb, rate, u_max, every=1) -> BatchResult:
    """simulate_batch, guarding the message of a bad timing with the caller's names."""
    return simulate_batch(p, x0s, t_final, fb, rate=rate, u_max=u_max, every=every)


def _recovered(x: np.ndarray, max_abs_phi: np.ndarray) -> np.ndarray:
    """Recovered runs (see :data:`RECOVERY_TOL`) from final states ``x`` (n, 4) and each run's
    largest ``|phi|`` (rad, inf for a run that diverged): the one test of "balanced again"
    behind :func:`closed_loop_metrics`, :func:`region_of_attraction` and :func:`robustness`."""
    with np.errstate(invalid="ignore"):
        x = np.where(np.isfinite(x), x, np.nan)
        phi = wrap_angle(x[:, 1] - np.pi)
        ok = (
            np.isfinite(x).all(axis=1)
            & (max_abs_phi < RECOVERY_TOL["fall"])
            & (np.abs(phi) <= RECOVERY_TOL["phi"])
            & (np.abs(x[:, 2]) <= RECOVERY_TOL["rates"])
            & (np.abs(x[:, 3]) <= RECOVERY_TOL["rates"])
        )
    return ok


def _settling_time(t: np.ndarray, y: np.ndarray, fraction: float) -> float:
    """Time after which ``|y| <= fraction * max|y|`` for good, s (0 if it never leaves)."""
    peak = float(np.max(np.abs(y)))
    if peak == 0.0:
        return 0.0
    out = np.flatnonzero(np.abs(y) > fraction * peak)
    if out.size == 0:
        return 0.0
    k = int(out[-1]) + 1
    return float(t[k]) if k < t.size else math.inf


def closed_loop_metrics(
    t, x, u_demand, *, u_max: float, phi0: float, settle: float = 0.02
) -> dict[str, float | bool]:
    """Settling, overshoot and voltage figures of one balancing run (see :func:`evaluate`).

    Parameters
    ----------
    t : array_like, shape (m,)
        Sample times, s, uniformly spaced.
    x : array_like, shape (m, 4)
        States with theta2 from hanging (``pi`` upright), rad and rad/s.
    u_demand : array_like, shape (m,)
        The controller's output before saturation, V.
    u_max : float
        Amplifier saturation, V.
    phi0 : float
        Initial tilt ``theta2 - pi``, rad (its sign decides what counts as overshoot).
    settle : float, optional
        Settling band as a fraction of each signal's largest excursion (default 0.02: the usual
        2 % settling time).

    Returns
    -------
    dict
        ``stabilized`` (bool, see :data:`RECOVERY_TOL`), ``settling_time`` (s: the later of the
        arm's and the pendulum's 2 % settling times; NaN if not stabilized), ``arm_peak`` (rad,
        largest ``|theta1|``), ``arm_overshoot`` (rad, how far the arm swings past 0 on the
        other side of its largest excursion, after it), ``pendulum_overshoot`` (rad, how far
        ``phi`` swings past upright to the side opposite ``phi0``), ``peak_voltage`` (V, the
        largest ``|u|`` the controller asks for, saturation ignored; for a run that falls, up
        to the fall: afterwards the demand of a linear law on a fallen pendulum means nothing),
        ``saturation_time`` (s, time with ``|u_demand| > u_max``, up to the fall),
        ``initial_voltage`` (V, ``|u_demand|`` at release: ``|Kp2 phi0|`` from rest),
        ``saturation_start`` (s, the first time ``|u_demand| > u_max``; NaN if never),
        ``arm_at_saturation`` (rad, ``|theta1|`` then; NaN if never) and ``fall_time`` (s, the
        first time ``|phi|`` reaches ``pi/2`` or the state stops being finite; NaN if never).
        For a run that falls, ``arm_peak`` too is taken up to the fall.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    u_demand = np.asarray(u_demand, dtype=float)
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    finite = bool(np.isfinite(x).all())
    phi = wrap_angle(x[:, 1] - np.pi)
    th1 = x[:, 0]
    with np.errstate(invalid="ignore"):
        # the fall: the first sample past the horizontal (or a diverged, non-finite state)
        gone = ~np.isfinite(x).all(axis=1) | ~(np.abs(phi) < RECOVERY_TOL["fall"])
        k_fall = int(np.argmax(gone)) if gone.any() else t.size
        max_phi = float(np.nanmax(np.abs(phi))) if finite else math.inf
        stabilized = bool(_recovered(x[-1:], np.array([max_phi]))[0])
    if stabilized:
        settling = max(_settling_time(t, th1, settle), _settling_time(t, phi, settle))
        k = int(np.argmax(np.abs(th1)))
        side = math.copysign(1.0, th1[k]) if th1[k] != 0 else 1.0
        arm_over = float(max(0.0, np.max(-side * th1[k:])))
        pend_over = float(max(0.0, np.max(-math.copysign(1.0, phi0) * phi)))
        arm_peak = float(np.max(np.abs(th1)))
    else:
        settling = arm_over = pend_over = math.nan
        before = th1[:max(k_fall, 1)]
        arm_peak = float(np.max(np.abs(before))) if np.isfinite(before).all() else math.inf
    # voltages up to the fall only (the demand on a fallen pendulum is meaningless)
    u_live = u_demand[:max(k_fall, 1)]
    finite_u = u_live[np.isfinite(u_live)]
    with np.errstate(invalid="ignore"):
        over = np.flatnonzero(np.abs(u_live) > u_max)
    k_sat = int(over[0]) if over.size else None
    return {
        "stabilized": stabilized,
        "settling_time": settling,
        "arm_peak": arm_peak,
        "arm_overshoot": arm_over,
        "pendulum_overshoot": pend_over,
        "peak_voltage": float(np.max(np.abs(finite_u))) if finite_u.size else math.nan,
        "saturation_time": float(np.count_nonzero(np.abs(finite_u) > u_max)) * dt,
        "initial_voltage": float(abs(u_demand[0])) if u_demand.size else math.nan,
        "saturation_start": float(t[k_sat]) if k_sat is not None else math.nan,
        "arm_at_saturation": float(abs(th1[k_sat])) if k_sat is not None else math.nan,
        "fall_time": float(t[k_fall]) if k_fall < t.size else math.nan,
    }


#: Below this damping ratio a pole pair counts as lightly damped in :func:`saturation_cause`.
LIGHT_DAMPING = 0.3
#: An arm swing (rad) beyond which :func:`saturation_cause` calls a design too slow.
ARM_SWING = 1.0


def saturation_cause(run, poles, *, u_max: float) -> tuple[str, str]:
    """Why a balancing run hit the voltage limit (or fell), as a kind and a sentence.

    The voltage a linear law asks for is not monotone in the pole speed: from rest at a tilt
    ``phi0`` it starts at ``|Kp2 phi0|``, which grows quickly with the poles' speed, but slow
    poles let the pendulum and the arm drift far before the law catches them, and the demand
    then grows again. The kinds, tested in this order:

    - ``"fast"``: the demand at release ``initial_voltage`` already exceeds ``u_max``;
    - ``"damping"``: a complex pair has a damping ratio below :data:`LIGHT_DAMPING` (its
      oscillation grows into saturation);
    - ``"slow"``: the arm has swung :data:`ARM_SWING` rad or more when the demand first exceeds
      ``u_max`` (or, without saturation, before the fall);
    - ``"tilt"``: none of these: the design is reasonable and the tilt too large for it.

    Parameters
    ----------
    run : mapping
        One row of :attr:`Evaluation.runs` (the fields of :func:`closed_loop_metrics`).
    poles : array_like of complex
        The closed-loop poles of the linear model, 1/s.
    u_max : float
        Saturation, V.

    Returns
    -------
    kind : str
        ``"fast"``, ``"damping"``, ``"slow"`` or ``"tilt"``.
    sentence : str
        What happened and what to change, for a message (no leading capital, no full stop).
    """
    poles = np.asarray(poles, dtype=complex)
    u0 = float(run["initial_voltage"])
    t_sat = float(run["saturation_start"])
    if math.isnan(t_sat):
        when, arm = "", float(run["arm_peak"])
    else:
        when, arm = f" at t = {t_sat:.2f} s", float(run["arm_at_saturation"])
    if u0 > u_max:
        return "fast", (f"the controller asks for {u0:.3g} V at release (|Kp2 phi0|), more "
                        f"than the {u_max:g} V the amplifier gives, so the poles are too fast "
                        "for this tilt: choose slower poles or expect a smaller recoverable "
                        "tilt")
    pairs = poles[poles.imag > 1e-9 * max(1.0, float(np.max(np.abs(poles))))]
    zeta = damping_ratios(pairs) if pairs.size else np.zeros(0)
    if zeta.size and float(zeta.min()) < LIGHT_DAMPING:
        i = int(np.argmin(zeta))
        return "damping", (f"the least-damped pair (zeta = {zeta[i]:.2f}, Re s = "
                           f"{pairs[i].real:.2f} 1/s) swings up until the controller asks for "
                           f"more than {u_max:g} V{when}, so that pair is too lightly damped: "
                           "raise its damping ratio")
    if arm >= ARM_SWING:
        return "slow", (f"the arm swings {arm:.2f} rad before the controller catches the "
                        f"pendulum and then asks for more than {u_max:g} V{when}, so the poles "
                        "are too slow: move the slowest poles left")
    return "tilt", (f"the controller asks for more than {u_max:g} V{when} (from "
                    f"{u0:.3g} V at release), so the tilt is too large for these poles")


@dataclass(frozen=True, eq=False)
class Evaluation:
    """Result of :func:`evaluate`.

    Attributes
    ----------
    K : ndarray, shape (4,)
        Voltage gains ``K_u`` for ``u = -K_u [theta1, phi, theta1_dot, phi_dot]``, V/rad, V s/rad.
    gains : dict
        The same as rig gains ``Kp1, Kp2`` (V/rad), ``Kd1, Kd2`` (V s/rad), handout eq. (17).
    poles : ndarray of complex, shape (4,)
        Closed-loop poles of the linearized model, ``eig(A - B_u K_u)`` (eq. (28)-(29)), 1/s.
    damping : ndarray, shape (4,)
        Damping ratio of each pole (dimensionless).
    omega_n : ndarray, shape (4,)
        Natural frequency of each pole, rad/s.
    runs : pandas.DataFrame
        One row per initial tilt (index ``tilt``, rad): the columns of
        :func:`closed_loop_metrics`.
    response : BatchResult
        The nonlinear runs (one per tilt, every sample): states and applied voltage.
    u_demand : ndarray, shape (n_tilts, m)
        The controller's output before saturation, V.
    warnings : tuple of str
        Why the design may fail on the rig (saturation, bandwidth, instability); empty if none.
    u_max, rate, bandwidth : float
        The limits used: V, Hz, rad/s.
    """

    K: np.ndarray
    gains: dict
    poles: np.ndarray
    damping: np.ndarray
    omega_n: np.ndarray
    runs: pd.DataFrame
    response: BatchResult = field(repr=False)
    u_demand: np.ndarray = field(repr=False)
    warnings: tuple[str, ...]
    u_max: float
    rate: float
    bandwidth: float

    @property
    def stable(self) -> bool:
        """Whether every closed-loop pole of the linear model is in the open left half plane."""
        return bool(np.all(self.poles.real < 0))

    @property
    def stabilizes(self) -> bool:
        """Whether the nonlinear model recovers from every initial tilt evaluated."""
        return bool(self.runs["stabilized"].all())


def evaluate(
    p: PendulumParams,
    K,
    *,
    input: Literal["torque", "voltage"] | None = None,
    tilts=(0.05, 0.1, 0.2),
    t_final: float = 5.0,
    rate: float = RIG_RATE,
    u_max: float = RIG_U_MAX,
    bandwidth: float = RIG_BANDWIDTH,
    settle: float = 0.02,
) -> Evaluation:
    """Evaluate an upright design: linear poles, and nonlinear runs with the rig's limits.

    The linear part is handout eq. (28)-(29): the poles of ``A - B K`` with A, B from
    :func:`labkit.model.linearize` (voltage input, so the gain is the one typed into the rig).
    The nonlinear part releases the point-mass model (eq. (8)-(11)) at rest from each tilt
    ``phi0`` (``x0 = [0, pi + phi0, 0, 0]``) under the sampled controller (``rate``, zero-order
    hold) with the amplifier's saturation ``u_max`` (:func:`labkit.simulate.simulate_batch`),
    and measures each run with :func:`closed_loop_metrics`.

    Warnings (the handout's limits, section 2.3: "if the roots of the characteristic
    polynomial are too far in the left half plane, the motor will not be able to apply the input
    torque"): a closed-loop pole in the right half plane; a run whose controller asks for more
    than ``u_max`` (saturation: the linear design no longer holds), with its cause from
    :func:`saturation_cause` (poles too fast, too slow, too lightly damped, or the tilt too
    large); a pole faster than ``bandwidth`` (the rig's velocity estimate cannot follow it); a
    run that does not recover, with the time it falls.

    Parameters
    ----------
    p : PendulumParams
        The model to evaluate on (identified parameters).
    K : array_like, shape (1, 4) or (4,); or dict; or LinearFeedback
        The gain for ``u = -K x``: an array in the units ``input`` names; a dict of rig gains
        ``{Kp1, Kp2, Kd1, Kd2}`` (V/rad, V s/rad; as from :func:`rig_gains`); or a controller
        from :func:`state_feedback`.
    input : {"torque", "voltage"}, optional
        Required for an array ``K``: ``"torque"`` for ``K_tau`` (N m/rad, designed with the
        handout's B; divided by ``p.Km``), ``"voltage"`` for ``K_u`` (V/rad).
    tilts : sequence of float, optional
        Initial tilts ``phi0 = theta2 - pi``, rad, nonzero, ``|phi0| < pi/2`` (default 0.05,
        0.1 and 0.2 rad: about 3, 6 and 11 degrees).
    t_final : float, optional
        Length of each run, s (default 5).
    rate : float, optional
        Controller sample rate, Hz (default :data:`RIG_RATE`).
    u_max : float, optional
        Saturation, V (default :data:`RIG_U_MAX`).
    bandwidth : float, optional
        Fastest pole magnitude the rig can follow, rad/s (default :data:`RIG_BANDWIDTH`).
    settle : float, optional
        Settling band, a fraction of each signal's largest excursion (default 0.02).

    Returns
    -------
    Evaluation

    Raises
    ------
    ValueError
        Ambiguous or wrong gain units or shapes, bad tilts or limits.

    Examples
    --------
    >>> from labkit import example_params
    >>> from labkit.model import linearize
    >>> p = example_params()
    >>> A, B = linearize(p, "up")
    >>> ev = evaluate(p, place(A, B, [-5, -5, -5, -5]), input="torque", tilts=[0.1])
    >>> bool(ev.runs.loc[0.1, "stabilized"]), ev.warnings
    (True, ())
    """
    fb = _feedback(p, K, input)
    tilts = _tilts(tilts)
    u_max = _positive("u_max", u_max, "V")
    bandwidth = _positive("bandwidth", bandwidth, "rad/s")
    rate = _positive("rate", rate, "Hz")
    if not (isinstance(settle, float | int) and 0 < settle < 1):
        raise ValueError(f"settle must be a fraction in (0, 1), got {settle!r}")
    A, B = linearize(p, "up", input="voltage")
    poles = closed_loop_poles(A, B, fb.K)
    x0s = np.zeros((tilts.size, 4))
    x0s[:, 1] = np.pi + tilts
    res = _run(p, x0s, t_final, fb, rate, u_max)
    with np.errstate(invalid="ignore", over="ignore"):
        u_dem = -(fb.deviation(res.x) @ fb.K)
    rows = [
        closed_loop_metrics(res.t, res.x[i], u_dem[i], u_max=u_max, phi0=tilts[i], settle=settle)
        for i in range(tilts.size)
    ]
    runs = pd.DataFrame(rows, index=pd.Index(tilts, name="tilt"))
    notes = []
    if np.any(poles.real >= 0):
        notes.append(
            "unstable design: closed-loop pole(s) "
            + ", ".join(f"{s:.3g}" for s in poles[poles.real >= 0])
            + " 1/s are not in the left half plane (eq. (29)); no tilt is recovered for long"
        )
    fastest = float(np.max(np.abs(poles)))
    if fastest > bandwidth:
        notes.append(
            f"bandwidth: the fastest closed-loop pole has |s| = {fastest:.3g} rad/s, beyond the "
            f"{bandwidth:.3g} rad/s the rig's loop can follow (its velocity filter); choose "
            "slower poles (handout section 2.3)"
        )
    sat = runs[runs["peak_voltage"] > u_max]
    if not sat.empty:
        tilt = float(sat.index[0])
        run = sat.iloc[0]
        _, why = saturation_cause(run, poles, u_max=u_max)
        notes.append(
            f"saturation: from a tilt of {tilt:.3g} rad {why} (saturated for "
            f"{run['saturation_time']:.3g} s, where the linear design does not hold)"
        )
    fell = runs[~runs["stabilized"].to_numpy(bool)]
    if not fell.empty and not np.any(poles.real >= 0):
        notes.append(
            "not recovered on the nonlinear model from tilt(s) "
            + ", ".join(
                f"{float(v):.3g} rad" + ("" if math.isnan(r["fall_time"])
                                         else f" (falls after {r['fall_time']:.2f} s)")
                for v, r in fell.iterrows()
            )
        )
    return Evaluation(
        K=fb.K.copy(),
        gains=dict(zip(GAIN_NAMES, (float(k) for k in fb.K), strict=True)),
        poles=poles,
        damping=damping_ratios(poles),
        omega_n=natural_frequencies(poles),
        runs=runs,
        response=res,
        u_demand=u_dem,
        warnings=tuple(notes),
        u_max=u_max,
        rate=rate,
        bandwidth=bandwidth,
    )


@dataclass(frozen=True, eq=False)
class RegionOfAttraction:
    """Result of :func:`region_of_attraction`.

    Attributes
    ----------
    phi : ndarray, shape (a,)
        Initial pendulum tilts ``theta2 - pi``, rad.
    phi_dot : ndarray, shape (b,)
        Initial pendulum rates, rad/s.
    theta1 : ndarray, shape (c,)
        Initial arm angles, rad.
    recovered : ndarray of bool, shape (c, b, a)
        ``recovered[k, j, i]``: the run from ``[theta1[k], pi + phi[i], 0, phi_dot[j]]``
        balanced again (see :data:`RECOVERY_TOL`).
    max_tilt : float
        Largest tilt from rest (arm at 0) up to which every tilt is recovered, rad, from a
        finer scan (resolution ``tilt_resolution``); the model is symmetric (``x -> -x``), so
        the same holds for negative tilts. ``pi/2`` means "every tilt below the horizontal".
    tilt_resolution : float
        Step of that scan, rad.
    t_final, rate, u_max : float
        Run length (s), sample rate (Hz) and saturation (V) used.
    """

    phi: np.ndarray
    phi_dot: np.ndarray
    theta1: np.ndarray
    recovered: np.ndarray
    max_tilt: float
    tilt_resolution: float
    t_final: float
    rate: float
    u_max: float

    @property
    def fraction(self) -> float:
        """Fraction of the grid's initial states that are recovered."""
        return float(np.mean(self.recovered))


def _grid(name: str, values, unit: str) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(values, dtype=float))
    if arr.ndim != 1 or arr.size == 0 or not np.all(np.isfinite(arr)):
        raise ValueError(
            f"{name} must be a non-empty 1-D sequence of finite values ({unit}), got {values!r}"
        )
    if arr.size > 1 and np.any(np.diff(arr) <= 0):
        raise ValueError(f"{name} must be strictly increasing ({unit}), got {arr}")
    return arr


def region_of_attraction(
    p: PendulumParams,
    K,
    *,
    input: Literal["torque", "voltage"] | None = None,
    phi=None,
    phi_dot=None,
    theta1=(0.0,),
    t_final: float = 5.0,
    rate: float = RIG_RATE,
    u_max: float = RIG_U_MAX,
    tilt_resolution: float = 0.005,
) -> RegionOfAttraction:
    """Which initial states the design balances on the nonlinear model with saturation.

    Every initial state ``[theta1, pi + phi, 0, phi_dot]`` of the grid is run for ``t_final``
    on the point-mass model (handout eq. (8)-(11)) under the sampled, saturated controller
    (:func:`labkit.simulate.simulate_batch`) and marked recovered or not
    (:data:`RECOVERY_TOL`). A finer scan of tilts from rest gives
    :attr:`RegionOfAttraction.max_tilt`.
    Linear analysis (eq. (28)) promises stability only near upright; this map shows how far
    "near" reaches once the motor saturates and the model is nonlinear.

    Parameters
    ----------
    p : PendulumParams
    K : array_like, dict or LinearFeedback
        The gain, as for :func:`evaluate`.
    input : {"torque", "voltage"}, optional
        Units of an array ``K``, as for :func:`evaluate`.
    phi : array_like, optional
        Initial tilts, rad, increasing (default 41 values over ``[-pi/2, pi/2]``).
    phi_dot : array_like, optional
        Initial pendulum rates, rad/s, increasing (default 31 values over
        ``[-lambda, lambda]`` with ``lambda`` the unstable open-loop pole, eq. (25)).
    theta1 : array_like, optional
        Initial arm angles, rad (default ``(0,)``).
    t_final, rate, u_max : float, optional
        Run length (s, default 5), sample rate (Hz), saturation (V).
    tilt_resolution : float, optional
        Step of the tilt scan for ``max_tilt``, rad (default 0.005).

    Returns
    -------
    RegionOfAttraction
    """
    fb = _feedback(p, K, input)
    u_max = _positive("u_max", u_max, "V")
    rate = _positive("rate", rate, "Hz")
    res_tilt = _positive("tilt_resolution", tilt_resolution, "rad")
    if phi is None:
        phi = np.linspace(-math.pi / 2, math.pi / 2, 41)
    if phi_dot is None:
        A, _ = linearize(p, "up")
        lam = float(np.max(np.linalg.eigvals(A).real))
        phi_dot = np.linspace(-lam, lam, 31)
    phi = _grid("phi", phi, "rad")
    phi_dot = _grid("phi_dot", phi_dot, "rad/s")
    theta1 = _grid("theta1", theta1, "rad")
    T1, PD, PH = np.meshgrid(theta1, phi_dot, phi, indexing="ij")
    x0s = np.column_stack([T1.ravel(), np.pi + PH.ravel(), np.zeros(T1.size), PD.ravel()])
    every = max(1, round(rate / 100.0))  # 100 stored samples per second: the fall check
    rec = _roa_runs(p, x0s, t_final, fb, rate, u_max, every)
    tilts = np.arange(res_tilt, math.pi / 2, res_tilt)
    scan = np.zeros((tilts.size, 4))
    scan[:, 1] = np.pi + tilts
    ok = _roa_runs(p, scan, t_final, fb, rate, u_max, every)
    first_fail = np.flatnonzero(~ok)
    max_tilt = float(tilts[first_fail[0] - 1]) if first_fail.size and first_fail[0] > 0 else (
        0.0 if first_fail.size else math.pi / 2
    )
    return RegionOfAttraction(
        phi=phi, phi_dot=phi_dot, theta1=theta1, recovered=rec.reshape(T1.shape),
        max_tilt=max_tilt, tilt_resolution=res_tilt, t_final=float(t_final), rate=rate,
        u_max=u_max,
    )


def _roa_runs(p, x0s, t_final, fb, rate, u_max, every) -> np.ndarray:
    res = _run(p, x0s, t_final, fb, rate, u_max, every=every)
    with np.errstate(invalid="ignore"):
        phi = np.abs(wrap_angle(res.x[:, :, 1] - np.pi))
        max_phi = np.where(np.isfinite(phi).all(axis=1), np.max(phi, axis=1), np.inf)
    return _recovered(res.final, max_phi)


@dataclass(frozen=True, eq=False)
class Robustness:
    """Result of :func:`robustness`.

    Attributes
    ----------
    names : tuple of str
        The uncertain parameters (fields of :class:`~labkit.params.PendulumParams`).
    draws : pandas.DataFrame
        One row per draw, one column per uncertain parameter (SI units).
    nominal_poles : ndarray of complex, shape (4,)
        Closed-loop poles with the nominal parameters, 1/s.
    poles : ndarray of complex, shape (n, 4)
        Closed-loop poles of each draw, 1/s, column ``j`` matched to ``nominal_poles[j]``.
    stable : ndarray of bool, shape (n,)
        Every pole of the draw in the open left half plane.
    recovered : ndarray of bool, shape (n,) or None
        The nonlinear model of the draw recovered from ``tilt`` (None without a tilt).
    spread : pandas.DataFrame
        Per nominal pole: ``nominal_real``, ``nominal_imag``, ``real_mean``, ``real_std``,
        ``real_p05``, ``real_p95``, ``imag_std`` (1/s).
    tilt : float or None
        Initial tilt of the nonlinear runs, rad.
    clipped : int
        Draws whose damping came out negative and was set to 0.
    seed : int
    """

    names: tuple[str, ...]
    draws: pd.DataFrame
    nominal_poles: np.ndarray
    poles: np.ndarray = field(repr=False)
    stable: np.ndarray = field(repr=False)
    recovered: np.ndarray | None = field(repr=False)
    spread: pd.DataFrame
    tilt: float | None
    clipped: int
    seed: int

    @property
    def fraction_stable(self) -> float:
        """Fraction of draws whose linear closed loop is stable."""
        return float(np.mean(self.stable))

    @property
    def fraction_recovered(self) -> float | None:
        """Fraction of draws whose nonlinear model recovers from ``tilt`` (None without)."""
        return None if self.recovered is None else float(np.mean(self.recovered))

    @property
    def worst_real(self) -> float:
        """Largest real part of any pole over all draws, 1/s (the least stable draw)."""
        return float(np.max(self.poles.real))


def _uncertainty(p: PendulumParams, uncertainty) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """(names, mean, covariance) from a dict of ufloats / standard deviations or (names, cov)."""
    from uncertainties import UFloat, covariance_matrix

    if isinstance(uncertainty, Mapping):
        names = tuple(uncertainty)
        values = list(uncertainty.values())
        if names and any(isinstance(v, UFloat) for v in values):
            # with ufloats, a plain number is a value without uncertainty (uncertainties
            # returns one for ufloat(x, 0), e.g. g)
            k = len(values)
            try:
                mean = np.array([getattr(v, "nominal_value", v) for v in values], dtype=float)
            except (TypeError, ValueError):
                raise ValueError(
                    f"uncertainty values must be ufloats or numbers, got {uncertainty!r}"
                ) from None
            idx = [i for i, v in enumerate(values) if isinstance(v, UFloat)]
            cov = np.zeros((k, k))
            cov[np.ix_(idx, idx)] = np.array(
                covariance_matrix([values[i] for i in idx]), dtype=float
            )
        elif all(
            isinstance(v, int | float | np.floating) and not isinstance(v, bool) for v in values
        ):
            mean = np.array([getattr(p, n, math.nan) for n in names], dtype=float)
            cov = np.diag(np.asarray(values, dtype=float) ** 2)
        else:
            raise ValueError(
                "uncertainty must map parameter names to ufloats (e.g. identify_arm(...).m1, "
                "their correlations are used) or all to standard deviations in SI units, got "
                f"{uncertainty!r}"
            )
    elif isinstance(uncertainty, Sequence) and len(uncertainty) == 2:
        names = tuple(uncertainty[0]) if not isinstance(uncertainty[0], str) else ()
        cov = np.asarray(uncertainty[1], dtype=float)
        mean = np.array([getattr(p, n, math.nan) for n in names], dtype=float)
    else:
        raise ValueError(
            "uncertainty must be a dict {name: ufloat}, a dict {name: standard deviation} or a "
            f"pair (names, covariance matrix), got {uncertainty!r}"
        )
    unknown = [n for n in names if n not in FIELDS]
    if not names or unknown:
        raise ValueError(
            f"uncertain parameter names must be fields of PendulumParams ({', '.join(FIELDS)}); "
            f"got {list(names)}" + (f", unknown {unknown}" if unknown else "")
        )
    if len(set(names)) != len(names):
        raise ValueError(f"uncertain parameter names must be distinct, got {list(names)}")
    k = len(names)
    if cov.shape != (k, k) or not np.all(np.isfinite(cov)):
        raise ValueError(
            f"the covariance must be a finite ({k}, {k}) matrix for {list(names)}, got shape "
            f"{cov.shape}"
        )
    scale = max(float(np.max(np.abs(cov))), np.finfo(float).tiny)
    if np.max(np.abs(cov - cov.T)) > 1e-9 * scale:
        raise ValueError(f"the covariance must be symmetric, got\n{cov}")
    if np.min(np.linalg.eigvalsh(0.5 * (cov + cov.T))) < -1e-9 * scale:
        raise ValueError(f"the covariance must be positive semidefinite, got\n{cov}")
    return names, mean, 0.5 * (cov + cov.T)


def robustness(
    p: PendulumParams,
    K,
    uncertainty,
    *,
    input: Literal["torque", "voltage"] | None = None,
    n: int = 1000,
    seed: int = 0,
    tilt: float | None = 0.1,
    t_final: float = 5.0,
    rate: float = RIG_RATE,
    u_max: float = RIG_U_MAX,
) -> Robustness:
    """Monte Carlo of a fixed design over the uncertainty of the identified parameters.

    The rig gains stay what was typed in (``K_u`` in V/rad: a torque gain is converted with the
    nominal ``p.Km`` once), while the plant's parameters are drawn from a normal distribution
    with the identification's covariance. For each draw: the closed-loop poles of the linear
    model (handout eq. (28)-(29), voltage input so the drawn ``Km`` counts), and, if ``tilt`` is
    given, whether the nonlinear model with saturation recovers from that tilt.

    Parameters
    ----------
    p : PendulumParams
        Nominal parameters; the fields not named in ``uncertainty`` stay at these values.
    K : array_like, dict or LinearFeedback
        The gain, as for :func:`evaluate`.
    uncertainty : dict or tuple
        - ``{name: ufloat}``, e.g. ``{"m1": arm.m1, "b1": arm.b1, "Km": arm.Km}`` from
          :func:`labkit.fitting.identify_arm` (or ``labkit.datasets.load_identified().ufloats()``):
          the draws are centred on the ufloats' nominal values with their covariance
          (correlations included, from ``uncertainties.covariance_matrix``); a plain number
          among ufloats is a value without uncertainty;
        - ``{name: standard deviation}`` (SI units): independent, centred on ``p``;
        - ``(names, covariance)``: centred on ``p``, covariance in SI units squared.
    input : {"torque", "voltage"}, optional
        Units of an array ``K``, as for :func:`evaluate`.
    n : int, optional
        Number of draws (default 1000).
    seed : int, optional
        Seed of ``numpy.random.default_rng`` (default 0): the same seed gives the same draws.
    tilt : float or None, optional
        Initial tilt for the nonlinear runs, rad (default 0.1); None for the linear part only.
    t_final, rate, u_max : float, optional
        As for :func:`evaluate`.

    Returns
    -------
    Robustness

    Raises
    ------
    ValueError
        Unknown parameter names, a covariance of the wrong shape or not positive semidefinite,
        a distribution that keeps drawing non-positive masses, lengths or ``Km``.
    """
    from .simulate import simulate

    fb = _feedback(p, K, input)
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(f"n (number of draws) must be an int >= 1, got {n!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise ValueError(f"seed must be an int, got {seed!r}")
    if tilt is not None:
        tilt = float(_tilts([tilt])[0])
    names, mean, cov = _uncertainty(p, uncertainty)
    rng = np.random.default_rng(seed)
    draws = rng.multivariate_normal(mean, cov, size=int(n), method="eigh")
    damp = [i for i, name in enumerate(names) if name in ("b1", "b2")]
    positive = [i for i, name in enumerate(names) if name not in ("b1", "b2")]
    for _ in range(20):  # redraw the few non-physical draws (a normal has unbounded tails)
        bad = np.any(draws[:, positive] <= 0, axis=1) if positive else np.zeros(n, bool)
        if not bad.any():
            break
        draws[bad] = rng.multivariate_normal(mean, cov, size=int(bad.sum()), method="eigh")
    else:
        raise ValueError(
            f"the distribution of {list(names)} keeps drawing non-positive masses, lengths or Km "
            f"(mean {mean}, standard deviations {np.sqrt(np.diag(cov))}): the uncertainty is "
            "too large for a normal model"
        )
    clipped = int(np.count_nonzero(np.any(draws[:, damp] < 0, axis=1))) if damp else 0
    if damp:
        draws[:, damp] = np.maximum(draws[:, damp], 0.0)
    A0, B0 = linearize(p, "up", input="voltage")
    nominal = closed_loop_poles(A0, B0, fb.K)
    poles = np.empty((n, 4), dtype=complex)
    recovered = np.empty(n, dtype=bool) if tilt is not None else None
    x0 = np.array([0.0, np.pi + (tilt or 0.0), 0.0, 0.0])
    base = p.to_dict()
    for i in range(n):
        pi = PendulumParams(**(base | dict(zip(names, (float(v) for v in draws[i]), strict=True))))
        A, B = linearize(pi, "up", input="voltage")
        got = np.linalg.eigvals(A - B @ fb.K[None, :])
        rows, cols = linear_sum_assignment(np.abs(nominal[:, None] - got[None, :]))
        poles[i] = got[cols[np.argsort(rows)]]
        if recovered is not None:
            try:
                df = simulate(pi, x0, t_final, fb, rate=rate, u_max=u_max)
            except ValueError:  # diverged: not recovered
                recovered[i] = False
                continue
            x = df[["theta1", "theta2", "theta1_dot", "theta2_dot"]].to_numpy()
            phi = np.abs(fb.deviation(x)[:, 1])
            recovered[i] = bool(_recovered(x[-1:], np.array([phi.max()]))[0])
    stable = np.all(poles.real < 0, axis=1)
    spread = pd.DataFrame(
        {
            "nominal_real": nominal.real,
            "nominal_imag": nominal.imag,
            "real_mean": poles.real.mean(axis=0),
            "real_std": poles.real.std(axis=0, ddof=1) if n > 1 else np.zeros(4),
            "real_p05": np.percentile(poles.real, 5, axis=0),
            "real_p95": np.percentile(poles.real, 95, axis=0),
            "imag_std": poles.imag.std(axis=0, ddof=1) if n > 1 else np.zeros(4),
        },
        index=pd.RangeIndex(4, name="pole"),
    )
    return Robustness(
        names=names,
        draws=pd.DataFrame(draws, columns=list(names)),
        nominal_poles=nominal,
        poles=poles,
        stable=stable,
        recovered=recovered,
        spread=spread,
        tilt=tilt,
        clipped=clipped,
        seed=int(seed),
    )

"""Checks of notebook 02 (model verification, handout section 2.2).

One job: notebook 02's exercises: the numeric pendulum-down model used for prediction (the
hanging counterpart of handout eq. (15)-(16), voltage input), the student's own equations of
motion ``f(x, u)`` (eq. (8)-(11)) and their integration next to the down linearization, the
fit each modelled effect is worth, the largest initial angle up to which the linear model
keeps a given fit, and which effect, once modelled, improves the prediction most. The
notebook's own tables passed in are validated as well as the answers.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .. import validate
from ._core import (
    AnswerError,
    CheckResult,
    _nominal,
    _one_line,
    _unanswered,
    checked,
    params_arg,
    real_matrix,
)

__all__ = ["prediction_linearization", "equations_of_motion", "simulated_response",
           "discrepancy_gains", "linear_validity_limit", "largest_discrepancy"]


@checked
def prediction_linearization(A, B, p) -> CheckResult:
    """Check the numeric pendulum-down model ``x_dot = A x + B u`` used for prediction.

    Parameters
    ----------
    A : array_like, shape (4, 4)
    B : array_like, shape (4, 1)
        For the computer output ``u`` in V (``B = Km B_tau``, errata item 4), state
        ``[theta1, theta2, theta1_dot, theta2_dot]`` about hanging (``theta2 = 0``).
    p : labkit.params.PendulumParams
        The identified parameters the matrices are evaluated at.

    Returns
    -------
    CheckResult
        Correct, or unanswered for the placeholders.

    Raises
    ------
    AnswerError
        Wrong entries (named; the upright model, the torque input and dropped damping are
        recognized), or matrices that are not real, finite and of the right shape.
    """
    from ..model import linearize

    name = "down model for prediction"
    if _unanswered(A) or _unanswered(B):
        return CheckResult(name, "unanswered", "not answered yet: fill in A_pred, B_pred")
    p = params_arg(p, "p")
    A = real_matrix(A, (4, 4), "A_pred")
    B = real_matrix(B, (4, 1), "B_pred")
    A0, B0 = linearize(p, "down", input="voltage")
    A_up, B_up = linearize(p, "up", input="voltage")

    def same(x, y):
        return np.allclose(x, y, rtol=1e-6, atol=1e-12 * max(1.0, float(np.abs(y).max())))

    a_ok, b_ok = same(A, A0), same(B, B0)
    if a_ok and b_ok:
        return CheckResult(name, "correct", "A_pred and B_pred are right")
    if same(A, A_up) and (same(B, B_up) or same(B, B_up / p.Km)):
        raise AnswerError("this is the UPRIGHT linearization (eq. (16)); about hanging "
                          "cos(theta2) = +1 and sin(theta2) = theta2")
    if a_ok and same(B, B0 / p.Km):
        raise AnswerError("B_pred is for the torque input tau; the rig's input is the computer "
                          "output u in V, tau = Km u (errata item 4): multiply by Km")
    undamped = p.with_(b1=0.0, b2=0.0)
    if same(A, linearize(undamped, "down")[0]) and not a_ok:
        raise AnswerError("A_pred has no damping terms: keep b1 and b2 (eq. (11))")
    wrong = []
    for (mat, truth, what) in ((A, A0, "A_pred"), (B, B0, "B_pred")):
        for idx in np.ndindex(*truth.shape):
            got, want = mat[idx], truth[idx]
            if np.isclose(got, want, rtol=1e-6, atol=1e-12 * max(1.0, abs(want))):
                continue
            if want != 0 and np.isclose(got, -want, rtol=1e-6):
                wrong.append(f"{what}[{idx[0]}, {idx[1]}] has the wrong sign")
            elif want != 0 and np.isclose(got, want, rtol=1e-2):
                wrong.append(f"{what}[{idx[0]}, {idx[1]}] is close but not equal (rounded?)")
            else:
                wrong.append(f"{what}[{idx[0]}, {idx[1]}] is wrong")
    shown = "; ".join(wrong[:4]) + (f"; and {len(wrong) - 4} more" if len(wrong) > 4 else "")
    order = (" Many entries wrong: is the state order x = [theta1, theta2, theta1_dot, "
             "theta2_dot] (angles first, then rates)?" if len(wrong) > 4 else "")
    raise AnswerError(f"{len(wrong)} wrong entr{'y' if len(wrong) == 1 else 'ies'}: {shown} "
                      f"(indices count from 0; use the identified p, SI units).{order}")


# ------------------------------------------------ the student's own equations of motion

#: Seed of the test states of :func:`equations_of_motion` (reproducible messages).
_EOM_SEED = 20261222


def _eom_states(n: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """Test states (rad, rad/s) away from every symmetry, and computer outputs u (V)."""
    rng = np.random.default_rng(_EOM_SEED)
    x = np.column_stack([rng.uniform(-1.0, 1.0, n), rng.uniform(-2.5, 2.5, n),
                         rng.uniform(-3.0, 3.0, n), rng.uniform(-6.0, 6.0, n)])
    u = rng.uniform(1.0, 5.0, n) * rng.choice([-1.0, 1.0], n)
    return x, u


def _eom_variant(p, x, u, *, gain=None, row=0, gravity=1.0, damping=1.0,
                 coriolis="C @ dq", solve=True, rhs_sign=1.0) -> np.ndarray:
    """x_dot of eq. (8) at a batch of states, assembled from labkit's M, C, N (eq. (9)-(11)),
    with one of the slips a student makes switched on (the defaults give eq. (8) itself)."""
    from ..model import coriolis_matrix, mass_matrix, n_vector

    q, dq = x[:, :2], x[:, 2:]
    M = mass_matrix(p, q)
    C = coriolis_matrix(p, q, dq)
    grav = n_vector(p.with_(b1=0.0, b2=0.0), q, dq)  # [0, g l2 m2 sin(theta2)]
    damp = n_vector(p, q, dq) - grav  # [b1 theta1_dot, b2 theta2_dot]
    Cdq = {"C @ dq": np.einsum("nij,nj->ni", C, dq), "none": np.zeros_like(dq),
           "transposed": np.einsum("nji,nj->ni", C, dq), "alone": C.sum(axis=2)}[coriolis]
    tau = np.zeros_like(dq)
    tau[:, row] = (p.Km if gain is None else gain) * u
    rhs = rhs_sign * (tau - Cdq - damping * damp - gravity * grav)
    ddq = np.linalg.solve(M, rhs[..., None])[..., 0] if solve else rhs
    return np.column_stack([dq, ddq])


def _eom_slips(p) -> list[tuple[dict, str]]:
    return [
        ({"gain": 1.0}, "f treats u as a torque: u is the computer output in V and the "
         "motor torque is tau = Km u (eq. (17)); use p.Km"),
        ({"gain": -p.Km}, "the motor torque has the wrong sign: eq. (8) is [tau, 0] = M "
         "theta'' + C theta' + N with tau = +Km u"),
        ({"row": 1}, "the torque acts on the arm, the first equation: [tau, 0], not [0, tau]"),
        ({"gravity": -1.0}, "the gravity term has the wrong sign: with theta2 = 0 hanging, "
         "N holds + g l2 m2 sin(theta2) in its second row (eq. (11)), and it must pull the "
         "pendulum back towards 0"),
        ({"damping": 0.0}, "the damping is missing: N holds b1 theta1_dot and b2 theta2_dot "
         "(eq. (11); model.n_vector has them)"),
        ({"damping": -1.0}, "the damping has the wrong sign: N holds + b1 theta1_dot and "
         "+ b2 theta2_dot on the right of eq. (8), so they slow the motion"),
        ({"coriolis": "alone"}, "C enters as a matrix times the rates, C(theta, theta_dot) "
         "@ theta_dot (eq. (8)), not C alone (its rows summed)"),
        ({"coriolis": "none"}, "the Coriolis and centrifugal term C(theta, theta_dot) "
         "theta_dot is missing (eq. (8), model.coriolis_matrix)"),
        ({"coriolis": "transposed"}, "C is applied transposed (theta_dot @ C): eq. (8) has "
         "C @ theta_dot"),
        ({"solve": False}, "the accelerations leave M out: solve M theta'' = [tau, 0] - C "
         "theta' - N for theta'' (np.linalg.solve(M, rhs))"),
        ({"rhs_sign": -1.0}, "the accelerations have the wrong sign: M theta'' = [tau, 0] - "
         "C theta' - N (eq. (8) moved to one side)"),
    ]


def _called(func, what: str, args: tuple, shown: str):
    """``func(*args)``, or an AnswerError naming the exception it raised."""
    try:
        return func(*args)
    except AnswerError:
        raise
    except Exception as exc:  # the student's code may raise anything
        raise AnswerError(f"{what} raised {type(exc).__name__} at {shown}: "
                          f"{_one_line(exc)}") from None


def _vector(value, what: str, size: int, hint: str) -> np.ndarray:
    if isinstance(value, str | bytes | dict):
        raise AnswerError(f"{what} must return {size} numbers, got {validate.describe(value)}")
    try:
        arr = validate.real_array(value, what, finite=False)
    except validate.InputError as exc:
        raise AnswerError(str(exc)) from None
    if arr.size == size and arr.ndim <= 2:
        return arr.reshape(size)
    raise AnswerError(f"{what} must return {size} numbers, got shape {arr.shape}{hint}")


def _same(a: np.ndarray, b: np.ndarray, rtol: float = 1e-6) -> bool:
    scale = np.maximum(np.abs(b).max(axis=0), 1e-9)
    return bool(np.all(np.abs(a - b) <= rtol * scale))


@checked
def equations_of_motion(f, p) -> CheckResult:
    """Check the student's nonlinear model ``f(x, u)``, handout eq. (8)-(11), voltage input.

    ``f`` is run on a few seeded states (large angles, nonzero rates) and computer outputs and
    compared with :func:`labkit.model.dynamics` at ``tau = Km u``.

    Parameters
    ----------
    f : callable
        ``f(x, u) -> x_dot``: ``x = [theta1, theta2, theta1_dot, theta2_dot]`` (rad, rad/s,
        ``theta2 = 0`` hanging, a float array of shape (4,)), ``u`` the computer output in V
        (a float); returns ``[theta1_dot, theta2_dot, theta1_ddot, theta2_ddot]``.
    p : labkit.params.PendulumParams
        The parameters ``f`` uses (the notebook's ``p``).

    Returns
    -------
    CheckResult
        Correct, or unanswered when ``f`` is a placeholder or returns one (``...``, None).

    Raises
    ------
    AnswerError
        What is wrong: u taken as a torque, the torque's sign or row, the gravity's sign,
        missing or reversed damping, C alone, C missing or transposed, M left out, the rates
        not first, the wrong number of outputs, or an exception raised by ``f`` (named).
    """
    name = "your f(x, u)"
    if _unanswered(f):
        return CheckResult(name, "unanswered", "not answered yet: write f(x, u)")
    p = params_arg(p, "p")
    if not callable(f):
        raise AnswerError(f"f must be a function f(x, u) returning x_dot, got "
                          f"{validate.describe(f)}")
    xs, us = _eom_states()
    got = []
    for x, u in zip(xs, us, strict=True):
        shown = f"x = [{', '.join(f'{v:.3g}' for v in x)}], u = {u:.3g} V"
        out = _called(f, "f(x, u)", (x.copy(), float(u)), shown)
        if _unanswered(out):
            return CheckResult(name, "unanswered", "not answered yet: complete f")
        got.append(_vector(out, "f(x, u)", 4, hint=(
            ": only the accelerations? x_dot is [theta1_dot, theta2_dot, theta1_ddot, "
            "theta2_ddot]" if np.size(out) == 2 else
            ": C is a 2x2 matrix; multiply it by the rates (C @ dq)" if np.size(out) in
            (8, 16) else "")))
    got = np.array(got)
    if not np.all(np.isfinite(got)):
        raise AnswerError("f(x, u) returns NaN or infinite values (a division by zero?)")
    want = _eom_variant(p, xs, us)
    if _same(got, want):
        return CheckResult(name, "correct", f"eq. (8) at tau = Km u on {len(xs)} test states")
    if not _same(got[:, :2], xs[:, 2:]):
        if _same(got[:, :2], want[:, 2:]) and _same(got[:, 2:], xs[:, 2:]):
            raise AnswerError("x_dot is in the wrong order: the rates first, then the "
                              "accelerations, [theta1_dot, theta2_dot, theta1_ddot, "
                              "theta2_ddot]")
        raise AnswerError("the first two entries of x_dot must be the rates theta1_dot, "
                          "theta2_dot (x[2], x[3])")
    slips = [msg for kw, msg in _eom_slips(p) if _same(got, _eom_variant(p, xs, us, **kw))]
    if slips:
        raise AnswerError(slips[0])
    for i, (x, u) in enumerate(zip(xs, us, strict=True)):
        bad = [n for j, n in ((2, "theta1_ddot"), (3, "theta2_ddot"))
               if not _same(got[i:i + 1, j], want[i:i + 1, j])]
        if bad:
            shown = ", ".join(f"{v:.3g}" for v in x)
            raise AnswerError(
                f"{' and '.join(bad)} wrong at x = [{shown}], u = {u:.3g} V: should be "
                f"{', '.join(f'{want[i, j]:.6g}' for j in (2, 3))}, yours "
                f"{', '.join(f'{got[i, j]:.6g}' for j in (2, 3))} (eq. (8): M theta'' = "
                "[Km u, 0] - C theta' - N, with model.mass_matrix, coriolis_matrix, n_vector)")
    raise AnswerError("f(x, u) differs from eq. (8)")  # pragma: no cover - covered above


# ------------------------------------------- the student's integration against the linear

#: Length (s) and sample rate (Hz) of the responses :func:`simulated_response` compares.
SIM_DURATION, SIM_RATE = 3.0, 100.0
#: A response is right when every channel is within this fraction of its range (and within
#: 10 times it, "close": a loose solver tolerance).
SIM_TOL = 0.02


def _reference(p, x0, kp1, t, model, *, gain=1.0, law=-1.0, voltage=True):
    """The response of the nonlinear or down-linear model under u = law * Kp1 theta1 (V),
    with a torque ``gain`` Km (or 1 for a voltage taken as a torque)."""
    from scipy.integrate import solve_ivp
    from scipy.linalg import expm

    from ..model import dynamics, linearize

    km = p.Km if voltage else 1.0
    if model == "nonlinear":
        sol = solve_ivp(lambda _t, x: dynamics(p, x, gain * km * law * kp1 * x[0]),
                        (t[0], t[-1]), x0, method="DOP853", t_eval=t, rtol=1e-8, atol=1e-10)
        if not sol.success or sol.y.shape[1] != t.size:  # pragma: no cover - a diverging start
            raise AnswerError(f"the model's own response from x0 = {x0} cannot be integrated "
                              f"({sol.message}): choose a smaller start or gain")
        return sol.y.T
    A, B = linearize(p, "down", input="torque")
    Acl = A + gain * km * law * kp1 * B @ np.array([[1.0, 0.0, 0.0, 0.0]])
    step = expm(Acl * (t[1] - t[0]))
    out = np.empty((t.size, 4))
    out[0] = x0
    for k in range(1, t.size):
        out[k] = step @ out[k - 1]
    return out


def _response_error(got: np.ndarray, want: np.ndarray) -> float:
    """Largest error of any channel as a fraction of that channel's range (floor 0.01 rad,
    0.1 rad/s, so that a channel at rest is not judged on its noise)."""
    floor = np.array([0.01, 0.01, 0.1, 0.1])
    span = np.maximum(np.ptp(want, axis=0), floor)
    return float(np.max(np.abs(got - want).max(axis=0) / span))


def _trajectory(value, what: str, n: int) -> np.ndarray:
    if _unanswered(value):
        return None
    try:
        arr = validate.real_array(value, what, finite=False)
    except validate.InputError as exc:
        raise AnswerError(str(exc)) from None
    if arr.shape == (4, n):
        raise AnswerError(f"{what} has shape (4, {n}): one row per state. solve_ivp's sol.y "
                          "has one row per state variable; return its transpose, sol.y.T, "
                          "one row per time")
    if arr.shape != (n, 4):
        early = (": did the integration stop early (sol.success, sol.message)?"
                 if arr.ndim == 2 and 4 in arr.shape and max(arr.shape) < n else "")
        raise AnswerError(f"{what} must have shape ({n}, 4) (one row per time of t, columns "
                          f"theta1, theta2, theta1_dot, theta2_dot), got {arr.shape}{early}")
    if not np.all(np.isfinite(arr)):
        raise AnswerError(f"{what} contains NaN or infinite values: did the integration fail "
                          "(sol.success, sol.message)?")
    return arr


@checked
def simulated_response(simulate, p, *, x0, Kp1, part: str = "both") -> CheckResult:
    """Check the student's simulation: the nonlinear model integrated next to the down linear.

    ``simulate(x0, Kp1, t)`` is called from the student's start ``x0`` and gain ``Kp1`` and
    from a second start with the controller switched the other way (off if ``Kp1`` is on,
    ``Kp1 = 3 V/rad`` if it is off), over :data:`SIM_DURATION` s at :data:`SIM_RATE` Hz, and
    compared with the model integrated by SciPy: ``u = -Kp1 theta1`` (the PD law of handout
    eq. (17) with the other gains 0), the nonlinear model of eq. (8) at ``tau = Km u``, and
    the pendulum-down linearization ``x_dot = A x + B u`` (voltage input).

    Parameters
    ----------
    simulate : callable
        ``simulate(x0, Kp1, t) -> (nonlinear, linear)``, each an array of shape
        ``(len(t), 4)`` (columns theta1, theta2, theta1_dot, theta2_dot, rad and rad/s).
    p : labkit.params.PendulumParams
    x0 : array_like, shape (4,)
        The student's initial state, rad and rad/s (angles within [-pi, pi]).
    Kp1 : float
        The student's arm gain, V/rad, >= 0 (0: controller off).
    part : {"both", "nonlinear", "linear"}, optional
        Which response to judge (the graded cells give a point for each).

    Returns
    -------
    CheckResult
        Correct, or unanswered for the placeholders.

    Raises
    ------
    AnswerError
        A wrong response, named: the wrong shape (``sol.y`` not transposed), not starting at
        ``x0``, the PD law missing or of the wrong sign, Km applied twice, the nonlinear and
        linear models swapped, the linear model without the feedback or with the torque
        input, a loose solver tolerance; or a bad ``x0``, ``Kp1`` or ``part``.
    """
    part = validate.choice(part, "part", ("both", "nonlinear", "linear"))
    name = {"both": "your simulation", "nonlinear": "your nonlinear simulation",
            "linear": "your linear simulation"}[part]
    if _unanswered(simulate) or _unanswered(x0) or _unanswered(Kp1):
        return CheckResult(name, "unanswered", "not answered yet (x0_mine, simulate_mine)")
    p = params_arg(p, "p")
    x0 = validate.real_array(x0, "x0_mine", shape=(4,), unit="rad and rad/s")
    if np.any(np.abs(x0[:2]) > np.pi):
        raise AnswerError(f"x0_mine's angles must be within [-pi, pi] rad, got {x0[:2]}: "
                          "degrees? (np.radians converts)")
    if np.any(np.abs(x0[2:]) > 20.0):
        raise AnswerError(f"x0_mine's rates must be within 20 rad/s (a push by hand), got "
                          f"{x0[2:]}")
    kp1 = validate.real(Kp1, "Kp1_mine", unit="V/rad", low=0.0, high=50.0,
                        hint=" (a restoring gain on the arm, eq. (17))")
    if not callable(simulate):
        raise AnswerError(f"simulate_mine must be a function simulate_mine(x0, Kp1, t), got "
                          f"{validate.describe(simulate)}")
    t = np.arange(int(round(SIM_DURATION * SIM_RATE)) + 1) / SIM_RATE
    other = (np.array([0.4, 0.3, 0.0, 0.0]), 0.0 if kp1 else 3.0)
    parts = ("nonlinear", "linear") if part == "both" else (part,)
    for start, gain in ((x0, kp1), other):
        shown = f"x0 = [{', '.join(f'{v:.3g}' for v in start)}], Kp1 = {gain:g} V/rad"
        out = _called(simulate, "simulate_mine(x0, Kp1, t)", (start.copy(), gain, t.copy()),
                      shown)
        if _unanswered(out):
            return CheckResult(name, "unanswered", "not answered yet (simulate_mine)")
        if not isinstance(out, tuple | list) or len(out) != 2:
            raise AnswerError("simulate_mine must return two arrays, (nonlinear, linear), got "
                              f"{validate.describe(out)}")
        for which in parts:
            got = _trajectory(out[0 if which == "nonlinear" else 1],
                              f"simulate_mine's {which} response", t.size)
            if got is None:
                return CheckResult(name, "unanswered", f"not answered yet ({which})")
            _judge_response(got, p, start, gain, t, which, shown)
    return CheckResult(name, "correct", "right from your start and from a second one")


def _judge_response(got, p, x0, kp1, t, which, shown) -> None:
    """An AnswerError naming what is wrong with one response, or nothing when it is right."""
    want = _reference(p, x0, kp1, t, which)
    err = _response_error(got, want)
    if err <= SIM_TOL:
        return
    label = f"your {which} response ({shown})"
    if not np.allclose(got[0], x0, rtol=1e-6, atol=1e-9):
        raise AnswerError(f"{label} does not start at x0: its first row is "
                          f"[{', '.join(f'{v:.3g}' for v in got[0])}]; give solve_ivp x0 and "
                          "t_eval=t, or start the linear steps from x0")
    other = "linear" if which == "nonlinear" else "nonlinear"
    slips = []
    if kp1:
        # (a law of the wrong sign, u = +Kp1 theta1, is not tried: its arm diverges
        # within the record and the reference would take long to integrate)
        slips.append(({"law": 0.0}, "the PD law is missing: with the controller on, u = "
                      "-Kp1 theta1 (eq. (17), the other gains 0)"))
        slips.append(({"gain": p.Km}, "Km is applied twice: u = -Kp1 theta1 is the computer "
                      "output in V, and the torque is Km u (f does that already)"))
        if which == "linear":
            slips.append(({"voltage": False}, "the linear input matrix is for the torque: "
                          "B_pred is per volt (u), not per N m"))
    for kw, msg in slips:
        if _response_error(got, _reference(p, x0, kp1, t, which, **kw)) <= SIM_TOL:
            raise AnswerError(f"{label}: {msg}")
    if _response_error(got, _reference(p, x0, kp1, t, other)) <= SIM_TOL:
        raise AnswerError(f"{label} is the {other} model's: the nonlinear response integrates "
                          "f with solve_ivp, the linear one x_dot = A_pred x + B_pred u")
    if err <= 10 * SIM_TOL:
        raise AnswerError(
            f"{label} is close to the model's but off by {100 * err:.0f} % of a channel's "
            f"range (within {100 * SIM_TOL:g} % is right): a loose solver tolerance? Pass "
            "rtol=1e-8, atol=1e-10 to solve_ivp")
    hint = (" Is f right (its check above)?" if which == "nonlinear" else
            " Are A_pred and B_pred of Exercise 1 right (its check above)?")
    raise AnswerError(f"{label} differs from the model's by up to {100 * err:.0f} % of a "
                      f"channel's range (u = -Kp1 theta1, eq. (17)).{hint}")


# ---------------------------------------------------- what each modelled effect is worth


@checked
def discrepancy_gains(gains, full_fit, without_fit) -> CheckResult:
    """Check the student's table of what each effect is worth: the mean drop in fit when it
    is removed from the full model.

    Parameters
    ----------
    gains : dict of str to float
        The student's answer: effect -> mean over the runs of ``full_fit - without_fit[effect]``,
        percentage points.
    full_fit : pandas.Series
        Fit (%) of the full model, one entry per run.
    without_fit : pandas.DataFrame
        Fit (%) of the full model without one effect: one row per run (as ``full_fit``), one
        column per effect.

    Returns
    -------
    CheckResult
        Correct, or unanswered for the placeholder.

    Raises
    ------
    AnswerError
        Missing or extra effects, the difference the wrong way round, a sum instead of a
        mean, a wrong entry (named); or tables that do not fit together.
    """
    name = "the fit each effect is worth"
    if _unanswered(gains) or (isinstance(gains, Mapping) and any(
            _unanswered(v) for v in gains.values())):
        return CheckResult(name, "unanswered", "not answered yet: compute gains")
    full = _fit_column(full_fit, "full_fit")
    if not hasattr(without_fit, "columns") or not hasattr(without_fit, "index"):
        raise AnswerError("without_fit must be the notebook's table (a DataFrame: one row per "
                          f"run, one column per effect), got {validate.describe(without_fit)}")
    if list(without_fit.index) != list(full.index):
        raise AnswerError("without_fit and full_fit must have the same runs in the same order; "
                          "run the cell that computes them again")
    want = {}
    for col in without_fit.columns:
        drop = full.to_numpy() - _fit_column(without_fit[col], f"without_fit[{col!r}]"
                                             ).to_numpy()
        want[str(col)] = float(np.mean(drop))
    got = _gains(gains)
    missing = [k for k in want if k not in got]
    extra = [k for k in got if k not in want]
    if missing or extra:
        raise AnswerError(f"gains must have one entry per effect, the columns of without_fit "
                          f"({', '.join(map(repr, want))})"
                          + (f"; missing {', '.join(map(repr, missing))}" if missing else "")
                          + (f"; not an effect: {', '.join(map(repr, extra))}" if extra else ""))
    n = len(full)

    def close(a, b):
        return abs(a - b) <= 1e-6 * max(1.0, abs(b))

    if all(close(got[k], want[k]) for k in want):
        return CheckResult(name, "correct", f"the mean drop in fit over the {n} runs")
    if all(close(got[k], -want[k]) for k in want):
        raise AnswerError("gains have the wrong sign: what an effect is worth is the fit "
                          "WITH it (full_fit) minus the fit without it")
    if n > 1 and all(close(got[k], n * want[k]) for k in want):
        raise AnswerError(f"gains are sums over the {n} runs: take the mean")
    wrong = [k for k in want if not close(got[k], want[k])]
    raise AnswerError(f"gains[{wrong[0]!r}] is wrong"
                      + (f" (and {len(wrong) - 1} more)" if len(wrong) > 1 else "")
                      + ": the mean over the runs of full_fit - without_fit[effect]")


def _fit_column(value, what: str):
    import pandas as pd

    if not isinstance(value, pd.Series):
        raise AnswerError(f"{what} must be the notebook's Series of fits (%), one per run, got "
                          f"{validate.describe(value)}; run the cell that computes it again")
    validate.real_array(value.to_numpy(), what, shape=(None,), unit="%", min_size=1)
    return value



@checked
def linear_validity_limit(answer, angles, fits, *, threshold: float) -> CheckResult:
    """Check the largest initial angle up to which the linear model keeps a given fit.

    Parameters
    ----------
    answer : float
        The student's angle, rad: one of ``angles``.
    angles : array_like
        The initial angles of the sweep, rad, strictly increasing, within [-pi, pi], at
        least one.
    fits : array_like
        The linear model's fit (%) at each angle: as many as ``angles``, finite.
    threshold : float
        The fit (%) the exercise asks for.

    Returns
    -------
    CheckResult
        Correct, or unanswered for the placeholder.

    Raises
    ------
    AnswerError
        A wrong angle (degrees, an angle the sweep did not test, too far or not far enough),
        or a sweep that does not bracket the limit, has NaN, or angles and fits of different
        lengths.
    """
    threshold = validate.real(threshold, "threshold", unit="%")
    name = f"linear model within {threshold:g} % fit"
    if _unanswered(answer):
        return CheckResult(name, "unanswered", "not answered yet: set angle_limit")
    angles = validate.real_array(angles, "angles", shape=(None,), unit="rad", min_size=1)
    fits = validate.real_array(fits, "fits", shape=(None,), unit="%", min_size=1)
    if fits.size != angles.size:
        raise AnswerError(f"angles and fits must have one fit per angle, got {angles.size} "
                          f"angles and {fits.size} fits: pass the sweep's index and one of its "
                          "columns")
    if np.any(np.abs(angles) > np.pi):
        raise AnswerError(f"angles must be initial angles in rad, within [-pi, pi], got up to "
                          f"{np.max(np.abs(angles)):g}: degrees? Pass the sweep's index (rad)")
    if np.any(np.diff(angles) <= 0):
        raise AnswerError("angles must increase (the sweep's initial angles, in order), got "
                          f"{validate.describe(angles)}")
    got = _nominal(answer, "angle_limit")
    ok = fits >= threshold
    if not ok[0]:
        raise AnswerError(f"even the smallest angle of the sweep misses {threshold:g} %: the "
                          "sweep does not bracket the limit")
    last = int(np.argmin(ok)) - 1 if not ok.all() else ok.size - 1
    want = float(angles[last])
    if np.isclose(got, want, rtol=1e-6, atol=1e-12):
        return CheckResult(name, "correct", f"up to {want:g} rad ({np.degrees(want):.0f} deg)")
    if np.isclose(got, np.degrees(want), rtol=1e-6) or got > angles.max():
        raise AnswerError(f"angle_limit = {got:g} is above the sweep's largest angle "
                          f"({angles.max():g} rad): that looks like degrees; give the angle in "
                          "rad, one of the sweep's initial angles")
    near = np.isclose(angles, got, rtol=1e-6, atol=1e-12)
    if not near.any():
        below, above = angles[angles < got], angles[angles > got]
        between = (f" (it lies between {below.max():g} and {above.min():g})"
                   if below.size and above.size else "")
        raise AnswerError(
            f"angle_limit = {got:g} rad is not one of the sweep's initial angles{between}: the "
            "sweep only tested its own angles, so pick the last of them (an entry of "
            "sweep.index) whose fit still reaches the threshold")
    i = int(np.flatnonzero(near)[0])
    if fits[i] < threshold:
        raise AnswerError(f"at {got:g} rad the linear model reaches only {fits[i]:.1f} %: "
                          "below the threshold")
    raise AnswerError(f"the linear model still reaches {threshold:g} % above {got:g} rad: look "
                      "for the last angle before the fit first drops below it")


@checked
def largest_discrepancy(answer, gains) -> CheckResult:
    """Check which effect, once modelled, improves a prediction most.

    Parameters
    ----------
    answer : str
        The student's choice: a key of ``gains`` (case and spacing are ignored).
    gains : dict of str to float
        Effect to the fit it is worth, percentage points: the drop in fit when the effect is
        removed from the full model, computed in the notebook. At least one entry; keys are
        text, values finite numbers.

    Returns
    -------
    CheckResult
        Correct, or unanswered for the placeholder.

    Raises
    ------
    AnswerError
        Another effect, a word that is not a key of ``gains``, or ``gains`` that is not a
        non-empty mapping of names to finite numbers.
    """
    name = "the largest discrepancy"
    if _unanswered(answer):
        return CheckResult(name, "unanswered", "not answered yet: set main_discrepancy")
    gains = _gains(gains)
    options = ", ".join(map(repr, gains))
    keys = {" ".join(k.lower().split()): k for k in gains}  # case and spacing ignored
    key = keys.get(" ".join(answer.lower().split())) if isinstance(answer, str) else None
    if key is None:
        shown = repr(answer) if isinstance(answer, str) else validate.describe(answer)
        raise AnswerError(f"main_discrepancy must be one of {options}, got {shown}")
    best = max(gains, key=gains.get)
    if key == best:
        return CheckResult(name, "correct", f"{key} ({gains[key]:.1f} points)")
    raise AnswerError(f"leaving out {key!r} costs {gains[key]:.1f} points; another effect costs "
                      "more: read the table of the fit lost when each effect is removed from the "
                      "full model (the printed `gains`)")


def _gains(gains) -> dict[str, float]:
    """The notebook's table of effects -> fit points as a dict of finite floats."""
    if hasattr(gains, "to_dict") and not isinstance(gains, Mapping):  # a pandas Series
        gains = gains.to_dict()
    if not isinstance(gains, Mapping) or not gains:
        raise AnswerError("gains must be the notebook's dict of effect -> points of fit lost "
                          f"when it is left out (at least one entry), got "
                          f"{validate.describe(gains)}; run the cell that computes it again")
    out = {}
    for key, value in gains.items():
        if not isinstance(key, str):
            raise AnswerError(f"gains must have the effects' names (text) as keys, got "
                              f"{validate.describe(key)}")
        out[key] = validate.real(getattr(value, "nominal_value", value), f"gains[{key!r}]",
                                 unit="points of fit")
    if len({" ".join(k.lower().split()) for k in out}) < len(out):
        raise AnswerError(f"gains has two keys that differ only in case or spacing: {list(out)}")
    return out

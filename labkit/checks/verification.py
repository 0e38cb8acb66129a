"""Checks of notebook 02 (model verification, handout section 2.2).

One job: notebook 02's exercises: the numeric pendulum-down model used for prediction (the
hanging counterpart of handout eq. (15)-(16), voltage input), the largest initial angle up to
which the linear model keeps a given fit, and which effect, once modelled, improves the
prediction most. The notebook's own tables passed in are validated as well as the answers.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .. import validate
from ._core import AnswerError, CheckResult, _nominal, _unanswered, checked, params_arg, real_matrix

__all__ = ["prediction_linearization", "linear_validity_limit", "largest_discrepancy"]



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

    name = "pendulum-down model for prediction"
    if _unanswered(A) or _unanswered(B):
        return CheckResult(name, "unanswered", "not answered yet: fill in A_pred and B_pred")
    p = params_arg(p, "p")
    A = real_matrix(A, (4, 4), "A_pred")
    B = real_matrix(B, (4, 1), "B_pred")
    A0, B0 = linearize(p, "down", input="voltage")
    A_up, B_up = linearize(p, "up", input="voltage")

    def same(x, y):
        return np.allclose(x, y, rtol=1e-6, atol=1e-12 * max(1.0, float(np.abs(y).max())))

    a_ok, b_ok = same(A, A0), same(B, B0)
    if a_ok and b_ok:
        return CheckResult(name, "correct", "A_pred and B_pred are the down model at p")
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
    name = f"where the linear model stops reaching {threshold:g} % fit"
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
    name = "the largest discrepancy between theory and experiment"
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
        return CheckResult(name, "correct",
                           f"{key}: {gains[key]:.1f} points of fit lost when it is left out")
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

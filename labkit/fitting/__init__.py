"""Damped-oscillation fits and parameter identification with uncertainties (handout section 2.1).

One job: turn recorded decays into the model's parameters with honest uncertainties. The lab
identifies the arm's effective mass ``m1``, its damping ``b1`` and the motor gain ``Km`` from
damped oscillations of the arm under a proportional law (handout eq. (19)-(22)), and the
pendulum's damping ``b2`` from a free swing. The package holds the numerics, on plain arrays,
with thin recording-level wrappers on top; every name is importable from ``labkit.fitting``:

* :mod:`~labkit.fitting.oscillation` -- :func:`fit_damped_oscillation`, nonlinear least squares
  of ``A exp(-sigma t) cos(omega_d t + phase) + offset`` (handout eq. (21) with the offset
  included), and :func:`log_decrement`, the by-hand method (biased low in damping on noisy
  samples, docs/sources.md; the fit is not);
* :mod:`~labkit.fitting.friction` -- :func:`fit_friction_models`: viscous, Coulomb and combined
  decay models compared by AIC and F-tests ("the only way to determine what type of friction is
  present is through experimentation", handout section 1.2);
* :mod:`~labkit.fitting.arm` -- :func:`identify_arm_from_values` / :func:`identify_arm`:
  ``m1, b1, Km`` from ``(omega_n, sigma)`` pairs with known ``Kp1, m0, r0`` (handout eq. (19),
  (22), docs/errata.md item 10; the relations themselves are :func:`labkit.model.arm_oscillator`),
  and :func:`two_mass_closed_form`;
* :mod:`~labkit.fitting.pendulum` -- :func:`pendulum_damping` / :func:`identify_pendulum_damping`:
  ``b2`` and the friction model from a free swing, large amplitudes included, and
  :func:`pendulum_damping_runs`: several swings of one pendulum at once, quadratic drag among
  the laws compared, with a verdict per run against its noise floor;
* the fit metrics of verification (:func:`fit_percent`, :func:`peak_error`,
  :func:`prediction_metrics`, :func:`compare_modes`) live in :mod:`labkit.verify` (handout 2.2)
  and are re-exported here.

Conventions (docs/errata.md item 5): the handout's "zeta" of eq. (20)-(21) is a decay rate in
1/s; here it is ``sigma``. ``zeta`` is the dimensionless damping ratio ``sigma / omega_n`` and
``omega_n**2 = omega_d**2 + sigma**2``.

Every failure on bad input raises :class:`FitError` (a ``ValueError``) whose message names the
reason: too few cycles, not oscillating (overdamped or diverging), clipped or saturated signal,
NaN, constant signal, mismatched lengths, non-increasing time.
"""

from __future__ import annotations

from typing import Any

from ._common import G_STANDARD, FitError, _correlated, _covariance
from .arm import (
    ArmIdentification,
    LineFit,
    TwoMassClosedForm,
    identify_arm,
    identify_arm_from_values,
    two_mass_closed_form,
)
from .friction import (
    B2Estimate,
    FrictionFit,
    FrictionSelection,
    b2_systematic,
    coulomb_viscous_response,
    fit_friction_models,
)
from .oscillation import (
    LogDecrement,
    OscillationFit,
    damped_oscillation_jacobian,
    fit_damped_oscillation,
    log_decrement,
)
from .pendulum import (
    FRICTION_LAWS,
    PendulumDamping,
    SwingLaw,
    SwingRunsDamping,
    identify_pendulum_damping,
    pendulum_damping,
    pendulum_damping_runs,
)

__all__ = [
    "FitError",
    "OscillationFit",
    "LogDecrement",
    "FrictionFit",
    "FrictionSelection",
    "ArmIdentification",
    "LineFit",
    "PendulumDamping",
    "fit_damped_oscillation",
    "damped_oscillation_jacobian",
    "log_decrement",
    "fit_friction_models",
    "coulomb_viscous_response",
    "b2_systematic",
    "B2Estimate",
    "identify_arm_from_values",
    "identify_arm",
    "pendulum_damping",
    "identify_pendulum_damping",
    "pendulum_damping_runs",
    "SwingRunsDamping",
    "SwingLaw",
    "FRICTION_LAWS",
    "fit_percent",
    "peak_error",
    "prediction_metrics",
    "compare_modes",
    "TwoMassClosedForm",
    "two_mass_closed_form",
]

# kept importable from here for code written before the split
_COMPAT = (G_STANDARD, _correlated, _covariance)

#: names that moved to labkit.verify (handout 2.2); imported on first use, because verify sits
#: above fitting in the house (it compares simulations with recordings)
_VERIFY_NAMES = ("fit_percent", "peak_error", "prediction_metrics", "compare_modes", "_pair",
                 "_CHANNEL_UNITS")


def __getattr__(name: str) -> Any:
    if name in _VERIFY_NAMES:
        from .. import verify

        return getattr(verify, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_VERIFY_NAMES))

"""Self-checks that the student notebooks call after each exercise.

Each check takes the student's answer and returns a :class:`CheckResult`:

- an unanswered exercise (``...`` or ``None``, the placeholders the notebooks use) gives a
  result that says so and is falsy, without raising, so that "Run All" on a fresh notebook
  runs every cell;
- a correct answer gives a truthy result that says so;
- a wrong answer raises :class:`AnswerError` (an ``AssertionError``) whose message says what
  is wrong without giving the answer away: which entry, the value it should have at random
  test values of the parameters, a sign slip, dropped damping, a rounded coefficient, the
  wrong equilibrium. In a notebook only the message is shown, not a traceback;
- :func:`verdict` gives the same outcome as one line of text that never raises (``[ok]``,
  ``[todo]`` or ``[wrong] <message>``, wrapped to 72 characters), for a graded check cell whose
  hidden tests give partial credit and so must run after a wrong answer;
- an input of the wrong kind (text, a dict, NaN, complex numbers, the wrong shape or length,
  for the answer or for the notebook's data passed in) is also an :class:`AnswerError` whose
  message names the argument and says what would be right: never a raw exception. A text
  answer is never run as code.

Symbolic answers are compared by evaluating both sides at several random parameter sets
(seeded, so the messages are reproducible), with symbols matched by name: a student's own
``sp.symbols("m1")`` works as well as the ones from :func:`labkit.derivation.symbols`.

One module per notebook: :mod:`.prelab` (00), :mod:`.identification` (01),
:mod:`.verification` (02), :mod:`.design` (03), :mod:`.double` (04, the double pendulum,
loaded on first use), on a shared core (:mod:`._core`) and the
shared validators of :mod:`labkit.validate`. Every check is importable from here
(``from labkit import checks; checks.matched_gain(...)``).
"""

from ._core import AnswerError, CheckResult, answered, verdict
from .design import (
    controllability_matrix,
    matched_gain,
    observer_poles,
    own_designs,
    rig_gain_conversion,
    rod_redesign,
    voltage_limited_poles,
)
from .identification import (
    closed_form_identification,
    decay_by_hand,
    friction_model,
    identification_plan,
    least_sensitive_m1,
    propagated_m1,
)
from .prelab import (
    arm_identification,
    arm_oscillator_relations,
    down_linearization,
    kinetic_energy,
    lagrange_equation,
    pendulum_damping,
)
from .verification import (
    discrepancy_gains,
    equations_of_motion,
    largest_discrepancy,
    linear_validity_limit,
    prediction_linearization,
    simulated_response,
)

__all__ = [
    "AnswerError",
    "CheckResult",
    "answered",
    "verdict",
    # notebook 00 (prelab)
    "kinetic_energy",
    "lagrange_equation",
    "arm_oscillator_relations",
    "down_linearization",
    "arm_identification",
    "pendulum_damping",
    # notebook 01 (system identification)
    "identification_plan",
    "decay_by_hand",
    "propagated_m1",
    "closed_form_identification",
    "least_sensitive_m1",
    "friction_model",
    # notebook 02 (model verification)
    "prediction_linearization",
    "equations_of_motion",
    "simulated_response",
    "discrepancy_gains",
    "linear_validity_limit",
    "largest_discrepancy",
    # notebook 03 (controller design)
    "controllability_matrix",
    "matched_gain",
    "rig_gain_conversion",
    "voltage_limited_poles",
    "observer_poles",
    "own_designs",
    "rod_redesign",
    # notebook 04 (double pendulum)
    "second_mass_position",
    "unstable_poles",
    "balancing_gain",
]

_DOUBLE = ("second_mass_position", "unstable_poles", "balancing_gain")


def __getattr__(name: str):
    # notebook 04's checks load the double pendulum's model: only when a check is asked for
    if name in _DOUBLE:
        from . import double

        return getattr(double, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

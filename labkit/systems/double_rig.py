"""The simulated double rig: the arm with a two-link rod pendulum and hidden "true" parameters.

One job: the physics and sensors of a simulated double rotary pendulum (handout section 4), with
the realism of the single simulated rig (:mod:`labkit.rig.sim`): rigid rods with distributed
inertia, Coulomb friction on every joint on top of the viscous damping, a voltage-driven motor
with back-EMF, an amplifier that saturates, encoders on all three joints that quantize (2048
counts per revolution) with seeded jitter, velocities as filtered derivatives ``50 s / (s + 50)``
of the quantized angles, and the state-feedback law running at the loop rate (500 Hz) with one
sample of delay. It runs the rig computer's one loop (:mod:`labkit.rig.computer`, over three
angles: encoders, velocity filters, the law, the clamp and the delay line) and the double
pendulum's one compiled right-hand side (:func:`labkit.systems.double.lumped_plant`).

Per student: :func:`rig_truth` derives the hidden parameters from the id with SHA-256 (never
Python's ``hash()``), each within +-15 % (:data:`labkit.rig.sim.SPREAD`) of :data:`NOMINAL`.

Nominal rig (docs/sources.md section 5 for the QUBE-Servo 2 numbers):

- arm, motor, amplifier and the first link as the QUBE-Servo 2 (and :data:`labkit.rig.sim.
  NOMINAL`): arm inertia ``2.33e-4 kg m^2``, ``l1 = 0.085 m``, ``kt = 0.042``, ``Rm = 8.4
  ohm``; first link the QUBE's 0.129 m, 0.024 kg rod;
- the second joint: a 10 g bearing and encoder hub at the first link's tip; the second link a
  0.20 m, 0.020 kg uniform rod (a plausible build, not a catalogue part: a longer upper link
  slows the faster unstable mode, which a 50 rad/s velocity filter must keep up with);
- friction of the second joint as the first's.

Nothing here is a stub: :func:`capture` runs a whole capture and returns the samples and the
metadata of the labkit recording format with ``theta3`` and ``theta3_dot`` columns (``links:
2``); :func:`to_recording` turns them into a :class:`labkit.data.Recording`, and
``open_rig("sim://?links=2")`` (:mod:`labkit.rig.sim`) is this rig behind the rig interface.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from ..params import DoublePendulumParams
from ..rig import computer
from ..rig import sim as sim_rig
from ..rig.sim import SPREAD
from ..simulate import Plant, simulate_plant
from . import double

__all__ = [
    "DoubleRigTruth",
    "NOMINAL",
    "SPREAD",
    "rig_truth",
    "true_coefficients",
    "equivalent_params",
    "hidden_truth",
    "measurements",
    "true_plant",
    "CAPTURE_DEFAULTS",
    "state_feedback_law",
    "capture",
    "Capture",
    "run_capture",
    "to_recording",
]

_SUBSTEPS = 4  # RK4 steps per 2 ms sample, as the single sim rig (resolves the friction)


@dataclass(frozen=True)
class DoubleRigTruth:
    """Hidden physical parameters of one simulated double rig (SI units).

    Parameters
    ----------
    J_arm : float
        Inertia of arm, hub and rotor about the motor axis (links excluded), kg m^2.
    l1 : float
        Motor axis to the first pendulum joint, m.
    m_a, L_a : float
        Mass (kg) and length (m) of the first link, a uniform thin rod hinged at one end; the
        second joint sits at its far end (``L2 = L_a``).
    m_h : float
        Mass of the second joint's bearing and encoder hub at the first link's tip, kg.
    m_b, L_b : float
        Mass (kg) and length (m) of the second link, a uniform thin rod.
    b1, b2, b3 : float
        Viscous friction of the three joints, N m s/rad (back-EMF excluded).
    fc1, fc2, fc3 : float
        Coulomb friction torques of the three joints, N m.
    kt : float
        Motor torque constant, N m/A (= back-EMF constant, V s/rad).
    Rm : float
        Armature resistance, ohm.
    g : float
        Gravitational acceleration, m/s^2.
    """

    J_arm: float
    l1: float
    m_a: float
    L_a: float
    m_h: float
    m_b: float
    L_b: float
    b1: float
    b2: float
    b3: float
    fc1: float
    fc2: float
    fc3: float
    kt: float
    Rm: float
    g: float = 9.81

    @property
    def Km(self) -> float:
        """Torque per volt, ``kt / Rm``, N m/V."""
        return self.kt / self.Rm

    @property
    def b_emf(self) -> float:
        """Damping that back-EMF adds to the arm, ``kt^2 / Rm``, N m s/rad."""
        return self.kt * self.kt / self.Rm


#: The nominal double rig (sources in the module docstring).
NOMINAL = DoubleRigTruth(
    J_arm=0.095 * 0.085**2 / 3 + 4.0e-6 + 0.6e-6, l1=0.085,
    m_a=0.024, L_a=0.129, m_h=0.010, m_b=0.020, L_b=0.20,
    b1=1.5e-4, b2=1.0e-5, b3=1.0e-5, fc1=2.0e-4, fc2=1.5e-5, fc3=1.5e-5,
    kt=0.042, Rm=8.4,
)
_VARIED = tuple(f.name for f in fields(DoubleRigTruth) if f.name != "g")


def _student_key(student: str) -> int:
    return sim_rig._student_key(student, salt="labkit double rig v1")


def _check_student(student: Any) -> str | None:
    return sim_rig._check_student(student, rig="double rig")


def rig_truth(student: str | None = None) -> DoubleRigTruth:
    """The hidden parameters of a student's simulated double rig.

    Parameters
    ----------
    student : str or None
        Student id (surrounding spaces ignored); None for :data:`NOMINAL`.

    Returns
    -------
    DoubleRigTruth
        Each field but ``g`` is nominal times ``1 + u``, ``u`` uniform in ``[-SPREAD,
        SPREAD]``, from a generator seeded with the SHA-256 of the id (same id, same rig, on
        every machine).
    """
    student = _check_student(student)
    if student is None:
        return NOMINAL
    rng = np.random.default_rng(_student_key(student))
    factors = 1.0 + SPREAD * rng.uniform(-1.0, 1.0, len(_VARIED))
    return replace(NOMINAL, **{n: float(getattr(NOMINAL, n) * f)
                               for n, f in zip(_VARIED, factors, strict=True)})


def _truth(truth: Any) -> DoubleRigTruth:
    if isinstance(truth, DoubleRigTruth):
        return truth
    if truth is None or isinstance(truth, str):
        return rig_truth(truth)
    raise TypeError(f"truth must be a DoubleRigTruth, a student id or None, got {truth!r}")


def true_coefficients(truth: DoubleRigTruth | str | None = None) -> double.Coefficients:
    """The rig's lumped coefficients (:class:`labkit.systems.double.Coefficients`).

    Thin rods: the first link's inertia about its joint is ``m_a L_a^2 / 3 + (m_h + m_b)
    L_a^2`` and its mass moment ``m_a L_a / 2 + (m_h + m_b) L_a``; the second link's ``m_b
    L_b^2 / 3`` and ``m_b L_b / 2``; all link masses sit at the arm tip; the back-EMF adds
    ``kt^2 / Rm`` to the arm's damping.
    """
    t = _truth(truth)
    h3 = t.m_b * t.L_b / 2
    return double.Coefficients(
        a0=t.J_arm + (t.m_a + t.m_h + t.m_b) * t.l1**2,
        I2=t.m_a * t.L_a**2 / 3 + (t.m_h + t.m_b) * t.L_a**2,
        h2=t.m_a * t.L_a / 2 + (t.m_h + t.m_b) * t.L_a,
        I3=t.m_b * t.L_b**2 / 3, h3=h3, k23=h3 * t.L_a,
        l1=t.l1, g=t.g, b1=t.b1 + t.b_emf, b2=t.b2, b3=t.b3, Km=t.Km,
    )


def equivalent_params(truth: DoubleRigTruth | str | None = None) -> DoublePendulumParams:
    """The point-mass parameters with exactly the rig's lumped coefficients.

    The second link: ``m3 = h3^2 / I3`` at ``l3 = I3 / h3`` (3/4 of a uniform rod's mass at 2/3
    of its length); the first link: what remains of its moments once ``m3`` sits at ``L2``,
    ``m2 l2 = h2 - m3 L2`` and ``m2 l2^2 = I2 - m3 L2^2``; the arm: ``m1 = a0 / l1^2 - m2 -
    m3`` (the rods' whole masses sit at the arm tip, the point masses only ``m2 + m3``: an
    arm identified with the pendulum removed gives the smaller ``J_arm / l1^2``). Only the
    Coulomb friction is left out.

    Returns
    -------
    DoublePendulumParams
    """
    t = _truth(truth)
    c = true_coefficients(t)
    m3 = c.h3**2 / c.I3
    l3 = c.I3 / c.h3
    h = c.h2 - m3 * t.L_a
    i2 = c.I2 - m3 * t.L_a**2
    m2 = h * h / i2
    return DoublePendulumParams(
        m1=c.a0 / t.l1**2 - m2 - m3, m2=m2, m3=m3, l1=t.l1, l2=i2 / h, L2=t.L_a, l3=l3,
        b1=c.b1, b2=c.b2, b3=c.b3, Km=c.Km, g=t.g,
    )


def hidden_truth(student: str | None = None) -> tuple[DoubleRigTruth, DoublePendulumParams]:
    """For TAs: a student's hidden double rig and its point-mass equivalent."""
    t = rig_truth(student)
    return t, equivalent_params(t)


def measurements(truth: DoubleRigTruth | str | None = None) -> dict[str, float]:
    """What a ruler (1 mm) and a scale (0.1 g) tell about a double rig, SI units: ``l1``,
    ``link1_length``, ``link1_mass`` (rod and hub), ``hub_mass``, ``link2_length``,
    ``link2_mass``."""
    t = _truth(truth)
    return {"l1": round(t.l1, 3), "link1_length": round(t.L_a, 3),
            "link1_mass": round(t.m_a + t.m_h, 4), "hub_mass": round(t.m_h, 4),
            "link2_length": round(t.L_b, 3), "link2_mass": round(t.m_b, 4)}


def true_plant(truth: DoubleRigTruth | str | None = None) -> Plant:
    """The double rig's true plant (rods, viscous and Coulomb friction, back-EMF) as a compiled
    :class:`labkit.simulate.Plant`; input the amplifier output in V."""
    t = _truth(truth)
    return double.lumped_plant(true_coefficients(t), coulomb=(t.fc1, t.fc2, t.fc3),
                               name="simulated double rig (true plant)")


# ------------------------------------------------------------------------------- capture

#: Sensor and loop settings of :func:`capture`: name -> (default, unit, meaning). The same
#: numbers as the single sim rig's options (:data:`labkit.rig.sim.SIM_OPTIONS`).
CAPTURE_DEFAULTS: dict[str, tuple[float, str, str]] = {
    "rate": (500.0, "Hz", "control loop and sample rate"),
    "counts_per_rev": (2048, "", "encoder counts per revolution"),
    "noise": (0.25, "counts", "encoder jitter before quantization, standard deviation"),
    "velocity_filter": (50.0, "rad/s", "cut-off wc of the velocity estimate wc s/(s + wc)"),
    "delay": (1, "samples", "loop delay"),
    "u_max": (10.0, "V", "amplifier saturation"),
}


def state_feedback_law(gains, y, v, reference: str = "up-up") -> float:
    """The rig computer's six-state law in V (handout eq. (17) extended):
    ``u = -(Kp1 th1 + Kp2 phi2 + Kp3 phi3 + Kd1 th1' + Kd2 th2' + Kd3 th3')`` with ``phi2,
    phi3`` the measured angles from the reference equilibrium, wrapped to (-pi, pi].

    Parameters
    ----------
    gains : sequence of 6 float
        In the order of :data:`labkit.systems.double.GAIN_NAMES`, V/rad and V s/rad.
    y : sequence of 3 float
        Measured angles ``theta1, theta2, theta3``, rad.
    v : sequence of 3 float
        Velocity estimates, rad/s.
    reference : str
        One of :data:`labkit.systems.double.EQUILIBRIA`.
    """
    return computer.pd_law(gains, y, v, references(reference))


def references(reference: str = "up-up") -> tuple[float | None, float, float]:
    """The per-angle references of the six-state law for :func:`labkit.rig.computer.pd_law`:
    theta1 as measured, theta2 and theta3 (rad) from the equilibrium ``reference`` (one of
    :data:`labkit.systems.double.EQUILIBRIA`), wrapped."""
    ref = double.EQUILIBRIA[double._about(reference)]
    return (None, float(ref[1]), float(ref[2]))


def _positive(name: str, value: Any, unit: str, *, integer: bool = False, zero: bool = False):
    ok_type = isinstance(value, int | np.integer) if integer else isinstance(
        value, int | float | np.integer | np.floating)
    if isinstance(value, bool) or not ok_type or not math.isfinite(value) or (
            value < 0 if zero else value <= 0):
        kind = "a whole number" if integer else "a number"
        raise ValueError(f"{name} must be {kind} {'>= 0' if zero else '> 0'} {unit}, "
                         f"got {value!r}")
    return int(value) if integer else float(value)


def _gains(gains) -> tuple[float, ...] | None:
    if gains is None:
        return None
    if isinstance(gains, dict):
        return tuple(double.feedback(gains).K)
    return tuple(double.feedback(np.asarray(gains, dtype=float)).K)


class Capture(NamedTuple):
    """What :func:`run_capture` returns: the samples, their metadata, the final true state."""

    frame: pd.DataFrame
    meta: dict[str, Any]
    final: np.ndarray


def run_capture(
    duration: float,
    *,
    truth: DoubleRigTruth | str | None = None,
    start=None,
    gains=None,
    voltage: float | Callable[[float], float] = 0.0,
    reference: str = "up-up",
    seed: int = 0,
    trial: int = 0,
    **settings: Any,
) -> Capture:
    """One capture on the simulated double rig: what the rig computer records, and where the
    rig ends (:func:`capture` without the final state).

    The student holds the links at ``start`` and lets go at t = 0 (the filters settled, the
    delay line holding the output computed from that reading); every sample the encoders are
    read (jitter, then quantization), the velocity filters updated, the output computed (the
    six-state law of :func:`state_feedback_law` with ``gains``, or the open-loop ``voltage``),
    saturated and put into the delay line.

    Parameters
    ----------
    duration : float
        Capture length, s (a whole number of samples).
    truth : DoubleRigTruth, str or None, optional
        The rig: its truth, a student id (:func:`rig_truth`) or None for :data:`NOMINAL`.
    start : array_like, optional
        ``(theta1, theta2, theta3)`` in rad or a full state (6 values, rad and rad/s); default
        the reference equilibrium.
    gains : array_like (6,) or dict, optional
        Voltage gains in the order of :data:`labkit.systems.double.GAIN_NAMES`; None: the
        controller off.
    voltage : float or callable, optional
        Open-loop output in V (or ``voltage(t)``) when the controller is off.
    reference : str, optional
        Equilibrium the law's ``phi2, phi3`` are measured from (default "up-up").
    seed, trial : int, optional
        Seed of the sensor noise and trial number (the generator is seeded with the student,
        the seed and the trial).
    **settings
        Any of :data:`CAPTURE_DEFAULTS` (``rate``, ``counts_per_rev``, ``noise``,
        ``velocity_filter``, ``delay``, ``u_max``).

    Returns
    -------
    Capture
        ``frame``, ``meta`` and ``final``:

    frame : pandas.DataFrame
        Columns ``t, theta1, theta2, theta3, theta1_dot, theta2_dot, theta3_dot, u`` (s, rad,
        rad/s, V): what the computer measured and applied.
    meta : dict
        Recording metadata: ``experiment`` (``closed_loop`` or ``free_response``), ``rate``,
        ``pendulum`` (True), ``links`` (2), ``source``, ``controller``, ``reference``, the six
        gains (V/rad, V s/rad) when on, ``l1``, ``rig`` (``sim-double:<student>``), ``seed``,
        ``trial``.
    final : numpy.ndarray
        The true state at the end, shape (6,), rad and rad/s (where a next capture goes on).

    Raises
    ------
    ValueError
        Unknown or bad settings, a bad start, gains of the wrong size; the message names it.
    """
    unknown = sorted(set(settings) - set(CAPTURE_DEFAULTS))
    if unknown:
        listing = "; ".join(f"{k} ({m}, default {d} {u})".replace(" )", ")")
                            for k, (d, u, m) in CAPTURE_DEFAULTS.items())
        raise ValueError(f"unknown setting(s) {', '.join(unknown)}; valid: {listing}")
    opt = {k: settings.get(k, d) for k, (d, _, _) in CAPTURE_DEFAULTS.items()}
    rate = _positive("rate", opt["rate"], "Hz")
    counts = _positive("counts_per_rev", opt["counts_per_rev"], "", integer=True)
    noise_std = _positive("noise", opt["noise"], "counts", zero=True)
    wc = _positive("velocity_filter", opt["velocity_filter"], "rad/s")
    delay = _positive("delay", opt["delay"], "samples", integer=True, zero=True)
    u_max = _positive("u_max", opt["u_max"], "V")
    seed = _positive("seed", seed, "", integer=True, zero=True)
    trial = _positive("trial", trial, "", integer=True, zero=True)
    duration = _positive("duration", duration, "s")
    t_truth = _truth(truth)
    student = truth if isinstance(truth, str) else None
    ref_name = double._about(reference)
    K = _gains(gains)
    on = K is not None
    steps = round(duration * rate)

    x0 = double.equilibrium(ref_name)
    if start is not None:
        s = np.asarray(start, dtype=float).ravel()
        if s.size not in (3, 6) or not np.isfinite(s).all():
            raise ValueError(
                f"start must be (theta1, theta2, theta3) in rad or a full state of 6 values "
                f"(rad, rad/s), finite; got {start!r}"
            )
        x0 = np.zeros(6)
        x0[: s.size] = s

    step_angle = 2.0 * math.pi / counts
    key = _student_key(student.strip()) if student is not None else 0
    rng = np.random.default_rng([key, seed, trial])
    jitter = rng.normal(0.0, noise_std, (steps + 1, 3)) * step_angle
    coef = computer.velocity_filter_coefficients(wc, rate)
    refs = references(ref_name)

    def read(x, k):
        return [step_angle * computer.encoder_counts(
            x[i], step_angle, jitter[k, i] if k >= 0 else 0.0) for i in range(3)]

    def requested(t, y, rates):
        if on:
            return computer.pd_law(K, y, rates, refs)
        return voltage(t) if callable(voltage) else float(voltage)

    # held still before release: settled filters, the delay line full of the output there
    y0 = read(x0, -1)
    state = computer.settled(y0, computer.saturate(requested(0.0, y0, (0.0,) * 3), u_max),
                             delay)
    rec = np.empty((steps + 1, 7))
    k_box = [0]

    def loop(t: float, x: np.ndarray) -> float:
        nonlocal state
        k = k_box[0]
        tick = computer.step(coef, state, read(x, k), gains=K if on else None, refs=refs,
                             u_open=0.0 if on else requested(t, None, None), clamp=u_max)
        state = tick.state
        rec[k] = (*state.angles, *state.rates, tick.applied)
        k_box[0] = k + 1
        return tick.applied

    true = simulate_plant(true_plant(t_truth), x0, steps / rate, loop, rate=rate,
                          substeps=_SUBSTEPS)
    frame = pd.DataFrame(rec, columns=list(double.STATE_NAMES) + ["u"])
    frame.insert(0, "t", np.arange(steps + 1) / rate)
    meta: dict[str, Any] = {
        "experiment": "closed_loop" if on else "free_response",
        "rate": rate, "pendulum": True, "links": 2,
        "source": (f"labkit simulated double rig ({counts} counts/rev, noise {noise_std:g} "
                   f"counts, velocity filter {wc:g} rad/s, delay {delay} sample(s), "
                   f"+-{u_max:g} V)"),
        "controller": on, "reference": ref_name, "l1": round(t_truth.l1, 3),
        "rig": f"sim-double:{student.strip() if student is not None else 'nominal'}",
        "seed": seed, "trial": trial,
    }
    if on:
        meta.update(dict(zip(double.GAIN_NAMES, map(float, K), strict=True)))
    final = true.iloc[-1][list(double.STATE_NAMES)].to_numpy(dtype=np.float64)
    return Capture(frame, meta, final)


def capture(duration: float, **kwargs: Any) -> tuple[pd.DataFrame, dict[str, Any]]:
    """One capture on the simulated double rig: ``(frame, meta)`` of :func:`run_capture`
    (same parameters; the docstring there), the samples and the recording metadata."""
    frame, meta, _ = run_capture(duration, **kwargs)
    return frame, meta


def to_recording(frame: pd.DataFrame, meta: dict[str, Any]):
    """A :class:`labkit.data.Recording` of a :func:`capture`: the two-link format.

    Parameters
    ----------
    frame, meta : pandas.DataFrame, dict
        What :func:`capture` returned: columns ``t`` (s), ``theta1``, ``theta2``, ``theta3``
        (rad), their rates (rad/s) and ``u`` (V); metadata with ``links: 2``, ``reference``
        and, with the controller on, the six gains (V/rad, V s/rad).

    Returns
    -------
    labkit.data.Recording
        Validated, with ``created`` and ``labkit_version`` filled in (:func:`labkit.data.
        make_meta`); ``save_recording`` writes it and ``load_recording`` reads it back.

    Raises
    ------
    labkit.data.RecordingError
        If the frame or metadata are not a valid double-pendulum recording (the message
        names the column or key).
    """
    from .. import data

    return data.Recording(frame, data.make_meta(**meta))

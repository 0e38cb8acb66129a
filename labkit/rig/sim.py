"""The simulated rig: a benchtop rotary pendulum with hidden "true" parameters.

This module stands for reality. Its plant is *not* the handout's point-mass model
(:mod:`labkit.model`): the arm and the pendulum are rigid bodies with distributed inertia,
both joints have Coulomb friction on top of viscous damping, the motor is voltage-driven with
back-EMF, the amplifier saturates at +-10 V, the encoders quantize the angles (2048 counts per
revolution by default) with a little seeded jitter, the velocities are filtered derivatives
``50 s / (s + 50)`` of the quantized angles, and the PD law of handout eq. (17) runs at the loop
rate (500 Hz) with one sample of delay. The point-mass model is an approximation of it, with
*equivalent* parameters (:func:`equivalent_params`) that a good identification should find.

Every student id gets its own rig: :func:`rig_truth` derives the hidden parameters from the
id with SHA-256 (never Python's ``hash()``, which changes between runs), each within +-15 %
of the nominal value, so the same id always gives the same rig. TAs call
:func:`hidden_truth` to see a student's truth and its equivalent point-mass parameters.

Nominal parameters and where they come from (docs/sources.md):

- Quanser QUBE-Servo 2 catalogue: motor armature resistance ``Rm = 8.4 ohm``, torque and
  back-EMF constants ``kt = km = 0.042`` (N m/A, V s/rad), rotary arm 0.085 m and 0.095 kg,
  pendulum rod 0.129 m and 0.024 kg, 2048 encoder counts per revolution, +-10 V recommended
  input, 500 Hz control loop; its user manual lists a rotor inertia of about 4.0e-6 kg m^2
  and a module hub of about 0.6e-6 kg m^2.
- Geometry: the arm is modelled as a uniform rod turning about one end
  (``m L^2 / 3 = 2.29e-4 kg m^2``), the pendulum as a uniform thin rod hinged at one end
  (``J_p = m L^2 / 3``, centre of mass at ``L / 2``). The equivalent point mass is then
  ``m2 = (m l_cm)^2 / J_p = 0.018 kg`` at ``l2 = J_p / (m l_cm) = 0.086 m`` and the effective
  arm mass ``m1 = J_arm / l1^2 = 0.032 kg`` (within the 0.014-0.038 kg of docs/sources.md).
- Friction: Quanser's published equivalent viscous values are ``Dr = 2.7e-4`` and
  ``Dp = 5e-5`` N m s/rad (a value that lumps Coulomb and viscous friction); here they are
  split into a viscous part and a Coulomb part of similar effect at typical amplitudes. Back-EMF
  adds ``kt ke / Rm = 2.1e-4`` N m s/rad to the arm's damping (docs/sources.md).
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..data import DOUBLE_GAIN_NAMES, META_UNITS, Recording, make_meta, save_recording
from ..params import PendulumParams
from ..simulate import VELOCITY_EPS, Plant, lumped_plant, simulate_plant
from . import Rig, computer, spec
from .options import SETUP_OPTIONS, check_double_setup, to_double_reference
from .options import to_number as _to_number
from .options import to_optional_length as _to_optional_length

__all__ = [
    "NOMINAL",
    "SPREAD",
    "RigTruth",
    "rig_truth",
    "equivalent_params",
    "hidden_truth",
    "true_plant",
    "SIM_OPTIONS",
    "SimRig",
    "DoubleSimRig",
    "open_sim_rig",
]

#: Relative spread of the per-student parameters: each is nominal * (1 + u), |u| <= SPREAD.
SPREAD = 0.15


@dataclass(frozen=True)
class RigTruth:
    """Hidden physical parameters of one simulated rig (SI units).

    Parameters
    ----------
    J_arm : float
        Inertia of arm, hub and motor rotor about the motor axis, kg m^2 (pendulum excluded).
    l1 : float
        Motor axis to pendulum joint, m.
    m_p : float
        Pendulum rod mass, kg.
    L_p : float
        Pendulum rod length (uniform thin rod hinged at one end), m.
    b1 : float
        Viscous friction of the arm joint (bearings, brushes), N m s/rad; back-EMF excluded.
    b2 : float
        Viscous friction of the pendulum joint, N m s/rad.
    fc1, fc2 : float
        Coulomb friction torques of the arm and pendulum joints, N m.
    kt : float
        Motor torque constant, N m/A (the back-EMF constant is the same number in V s/rad).
    Rm : float
        Motor armature resistance, ohm.
    g : float
        Gravitational acceleration, m/s^2.
    """

    J_arm: float
    l1: float
    m_p: float
    L_p: float
    b1: float
    b2: float
    fc1: float
    fc2: float
    kt: float
    Rm: float
    g: float = 9.81

    @property
    def l_cm(self) -> float:
        """Pendulum joint to the rod's centre of mass, m."""
        return self.L_p / 2

    @property
    def J_p(self) -> float:
        """Pendulum inertia about its joint, kg m^2 (thin rod: ``m L^2 / 3``)."""
        return self.m_p * self.L_p**2 / 3

    @property
    def Km(self) -> float:
        """Torque per volt of the voltage-driven motor, ``kt / Rm``, N m/V."""
        return self.kt / self.Rm

    @property
    def b_emf(self) -> float:
        """Damping that back-EMF adds to the arm, ``kt ke / Rm``, N m s/rad."""
        return self.kt * self.kt / self.Rm


#: The nominal rig (sources in the module docstring).
NOMINAL = RigTruth(
    J_arm=0.095 * 0.085**2 / 3 + 4.0e-6 + 0.6e-6,  # arm rod about its end + rotor + hub
    l1=0.085,
    m_p=0.024,
    L_p=0.129,
    b1=1.5e-4,
    b2=1.0e-5,
    fc1=2.0e-4,  # about 0.04 V of motor torque: a small dead band around the PD set point
    fc2=1.5e-5,  # about 4e-3 rad of amplitude lost per swing of the pendulum
    kt=0.042,
    Rm=8.4,
)

_VARIED = ("J_arm", "l1", "m_p", "L_p", "b1", "b2", "fc1", "fc2", "kt", "Rm")


def _student_key(student: str, salt: str = "labkit sim rig v1") -> int:
    """A student's 64-bit seed: SHA-256 of ``salt`` and the id (the same on every machine and
    Python, unlike ``hash``); each kind of rig has its own salt."""
    digest = hashlib.sha256((salt + "\0" + student).encode("utf-8")).digest()
    return int.from_bytes(digest[:8], "little")


def _check_student(student: Any, rig: str = "rig") -> str | None:
    if student is None:
        return None
    if not isinstance(student, str) or not student.strip() or "\n" in student:
        raise ValueError(
            f"student must be a non-empty one-line id such as 'jdoe' (or None for the "
            f"nominal {rig}), got {student!r}"
        )
    return student.strip()


def rig_truth(student: str | None = None) -> RigTruth:
    """The hidden parameters of a student's simulated rig.

    Parameters
    ----------
    student : str or None
        Student id (any non-empty text; surrounding spaces are ignored). None gives the
        nominal rig :data:`NOMINAL`.

    Returns
    -------
    RigTruth
        Each of ``J_arm, l1, m_p, L_p, b1, b2, fc1, fc2, kt, Rm`` is its nominal value times
        ``1 + u`` with ``u`` uniform in ``[-SPREAD, SPREAD]`` (+-15 %), drawn from a generator
        seeded with the SHA-256 of the id: the same id gives the same rig on every machine.
    """
    student = _check_student(student)
    if student is None:
        return NOMINAL
    rng = np.random.default_rng(_student_key(student))
    factors = 1.0 + SPREAD * rng.uniform(-1.0, 1.0, len(_VARIED))
    varied = zip(_VARIED, factors, strict=True)
    return replace(NOMINAL, **{name: float(getattr(NOMINAL, name) * f) for name, f in varied})


def equivalent_params(truth: RigTruth) -> PendulumParams:
    """The point-mass model's parameters (handout Figure 1) that best stand for a rig.

    - ``m1 = J_arm / l1^2`` (arm, hub and rotor inertia as a point mass at the arm tip),
    - ``m2 = (m_p l_cm)^2 / J_p`` at ``l2 = J_p / (m_p l_cm)``: the point mass with the rod's
      inertia about its joint and its gravity torque (docs/conventions.md),
    - ``b1 = b1_viscous + kt ke / Rm`` (back-EMF acts as damping under voltage drive),
      ``b2 = b2_viscous``, and ``Km = kt / Rm``.

    What the point-mass model cannot represent: the Coulomb friction, and that the rod's
    whole mass (not just ``m2``) sits at the arm tip, so it underestimates the arm-side inertia
    with the pendulum attached by ``(m_p - m2) l1^2`` (about a fifth of ``J_arm``).

    Parameters
    ----------
    truth : RigTruth

    Returns
    -------
    PendulumParams
    """
    m_lcm = truth.m_p * truth.l_cm
    return PendulumParams(
        m1=truth.J_arm / truth.l1**2,
        m2=m_lcm**2 / truth.J_p,
        l1=truth.l1,
        l2=truth.J_p / m_lcm,
        b1=truth.b1 + truth.b_emf,
        b2=truth.b2,
        Km=truth.Km,
        g=truth.g,
    )


def hidden_truth(student: str | None = None) -> tuple[RigTruth, PendulumParams]:
    """For TAs: a student's hidden rig parameters and their point-mass equivalent.

    Parameters
    ----------
    student : str or None
        Student id as given to ``open_rig("sim://?student=...")``; None for the nominal rig.

    Returns
    -------
    (RigTruth, PendulumParams)
        ``rig_truth(student)`` and ``equivalent_params`` of it.
    """
    truth = rig_truth(student)
    return truth, equivalent_params(truth)


# ------------------------------------------------------------------------ the true plant

#: Velocity scale of the smoothed Coulomb friction ``fc tanh(v / V_EPS)``, rad/s: far below
#: what the encoders resolve (one count per sample is about 1.5 rad/s), and smooth enough for
#: fixed-step RK4 at 2 kHz. The price is a slow creep (about 1e-3 rad/s) where a real joint
#: would stick. The same smoothing as the point-mass model's (one plant implementation,
#: :func:`labkit.simulate.lumped_plant`).
V_EPS = VELOCITY_EPS
_SUBSTEPS = 4  # RK4 steps per 2 ms sample (0.5 ms): resolves the friction smoothing


def true_plant(
    truth: RigTruth, *, pendulum: bool = True, m0: float = 0.0, r0: float = 0.0,
    arm_held: bool = False,
) -> Plant:
    """The rig's true plant as a :class:`labkit.simulate.Plant` (input: amplifier output, V).

    Parameters
    ----------
    truth : RigTruth
    pendulum : bool
        Pendulum attached (False: the arm alone; theta2 stays constant).
    m0, r0 : float
        Added point mass (kg) at radius r0 (m) on the arm: adds ``m0 r0^2`` to its inertia.
    arm_held : bool
        The arm held still by hand: only the pendulum moves.
    """
    # Lagrange's equations of the arm (inertia a0 with the rod's mass at the tip) and a
    # thin-rod pendulum: handout eq. (8)-(11) with m2 l2^2 -> J_p, m2 l1 l2 -> m_p l_cm l1
    # and m2 g l2 -> m_p g l_cm, plus Coulomb friction and the back-EMF (inside b1)
    a0 = truth.J_arm + m0 * r0**2
    if pendulum:
        a0 += truth.m_p * truth.l1**2
    return lumped_plant(
        a0, truth.J_p, truth.m_p * truth.l_cm * truth.l1, truth.m_p * truth.g * truth.l_cm,
        truth.b1 + truth.b_emf, truth.b2, truth.Km, coulomb=(truth.fc1, truth.fc2),
        pendulum=pendulum, arm_held=arm_held, name="simulated rig (true plant)")


# ----------------------------------------------------------------------------- options


def _to_student(value: Any, name: str) -> str | None:
    return _check_student(value)


def _to_links(value: Any, name: str) -> int:
    if isinstance(value, str) and value.strip() in ("1", "2"):
        return int(value)
    if not isinstance(value, bool) and value in (1, 2):
        return int(value)
    raise ValueError(
        f"option {name} must be 1 (the handout's rig) or 2 (the double pendulum of handout "
        f"section 4), got {value!r}")


def _to_double_reference(value: Any, name: str) -> str | None:
    return None if value is None else to_double_reference(value, name)


#: Options of the simulated rig: name -> (converter, default, description).
SIM_OPTIONS: dict[str, tuple[Callable[[Any, str], Any], Any, str]] = {
    "student": (_to_student, None, "student id: your own rig (default: the nominal rig)"),
    "seed": (_to_number(int, 0, False, ""), 0, "seed of the sensor noise (int >= 0)"),
    "rate": (_to_number(float, 0, True, "Hz"), spec.LOOP_RATE,
             "control loop and sample rate, Hz"),
    "counts_per_rev": (_to_number(int, 4, False, ""), spec.COUNTS_PER_REV,
                       "encoder counts per revolution"),
    "noise": (_to_number(float, 0, False, "counts"), spec.ENCODER_NOISE,
              "encoder jitter before quantization, standard deviation in counts"),
    "velocity_filter": (_to_number(float, 0, True, "rad/s"), spec.VELOCITY_CUTOFF,
                        "cut-off wc of the velocity estimate wc s/(s + wc), rad/s"),
    "delay": (_to_number(int, 0, False, "samples"), spec.LOOP_DELAY, "loop delay, samples"),
    "u_max": (_to_number(float, 0, True, "V"), spec.AMPLIFIER_LIMIT, "amplifier saturation, V"),
    "pendulum": SETUP_OPTIONS["pendulum"],
    "m0": SETUP_OPTIONS["m0"],
    "r0": (_to_optional_length, None, "radius of the added mass, m (default: the arm tip)"),
    "theta2_reference": SETUP_OPTIONS["theta2_reference"],
    "arm_held": SETUP_OPTIONS["arm_held"],
    "links": (_to_links, 1, "links of the pendulum: 1 (the handout's rig) or 2 (the double "
              "pendulum of handout section 4: DoubleSimRig)"),
    "reference": (_to_double_reference, None, "links=2 only: equilibrium of the six-state "
                  "law, down-down, up-up, up-down or down-up (default up-up)"),
}
#: Options that the double rig (``links=2``) does not take: it has both links attached, no
#: added mass and no hand holding the arm; its law's reference is ``reference``.
_SINGLE_ONLY = ("pendulum", "m0", "r0", "theta2_reference", "arm_held")


def parse_options(options: Mapping[str, Any]) -> dict[str, Any]:
    """Validated simulated-rig options with defaults filled in (see :data:`SIM_OPTIONS`).

    Raises
    ------
    ValueError
        An unknown option (the message lists the valid ones) or a bad value (names it).
    """
    unknown = sorted(set(options) - set(SIM_OPTIONS))
    if unknown:
        listing = "; ".join(f"{k} ({d})" for k, (_, _, d) in SIM_OPTIONS.items())
        raise ValueError(f"unknown option(s) {', '.join(unknown)} for sim://; valid: {listing}")
    out = {}
    for name, (convert, default, _) in SIM_OPTIONS.items():
        out[name] = convert(options[name], name) if name in options else default
    if out["links"] == 2:
        single = [k for k in _SINGLE_ONLY if k in options]
        if single:
            raise ValueError(
                f"option(s) {', '.join(single)} are the single rig's; the double rig "
                "(links=2) has both links attached, no added mass and no held arm (its law's "
                "equilibrium is the option reference)")
    elif out["reference"] is not None:
        raise ValueError(
            "option reference is the double rig's (links=2); the single rig's PD law takes "
            "theta2_reference ('down' or 'up')")
    return out


# ------------------------------------------------------------------------ the digital loop


def _make_loop(*, steps, rate, step_angle, noise, wc, u_max, gains, on, reference,
               pendulum, voltage, loop, first):
    """The rig computer's loop as a stateful controller ``(t, x) -> u`` for simulate_plant.

    Each call is one sample: read the encoders (jitter, then quantization), then one
    :func:`labkit.rig.computer.step` (velocity filters, the PD law of eq. (17) or the
    open-loop voltage, the clamp, the delay line); return the output the amplifier applies
    now. The measured values are stored in ``rec`` (one row per sample). ``loop`` is the
    computer's :class:`~labkit.rig.computer.LoopState` at the start.
    """
    rec = np.empty((steps + 1, 5))  # theta1, theta2, theta1_dot, theta2_dot, u
    coef = computer.velocity_filter_coefficients(wc, rate)
    refs = computer.references(reference)
    pd_gains = gains if on else None
    k = 0

    def run(t: float, x: np.ndarray) -> float:
        nonlocal k, loop
        if k == 0 and first is not None:  # continuing: this sample was the last one before
            rec[0] = first
            k = 1
            return float(first[4])
        y1 = step_angle * computer.encoder_counts(x[0], step_angle, noise[k, 0])
        y2 = (step_angle * computer.encoder_counts(x[1], step_angle, noise[k, 1])
              if pendulum else 0.0)
        u_open = 0.0 if on else (voltage(t) if callable(voltage) else voltage)
        tick = computer.step(coef, loop, (y1, y2), gains=pd_gains, refs=refs, u_open=u_open,
                             clamp=u_max)
        loop = tick.state
        rec[k] = (y1, y2, loop.rates[0], loop.rates[1], tick.applied)
        k += 1
        return tick.applied

    def state():
        return {"loop": loop, "first": rec[-1].copy()}

    return run, rec, state


# ---------------------------------------------------------------------------- the sim rig


class SimRig(Rig):
    """The simulated rig behind ``open_rig("sim://...")``; see :class:`labkit.rig.Rig`.

    Create it with :func:`labkit.rig.open_rig`. The rig's time stands still between
    captures: a capture continues from where the previous one ended unless it is given a
    ``start`` (the student holding the arm and the pendulum there and letting go at t = 0).
    """

    kind = "sim"

    def __init__(self, **options: Any) -> None:
        opts = parse_options(options)
        if opts["links"] != 1:
            raise ValueError("SimRig is the single pendulum's rig; the double rig is "
                             "open_rig('sim://?links=2') (DoubleSimRig)")
        self._student = opts["student"]
        self._seed = opts["seed"]
        self._truth = rig_truth(self._student)
        self._counts = opts["counts_per_rev"]
        self._noise = opts["noise"]
        self._wc = opts["velocity_filter"]
        self._delay = opts["delay"]
        self._u_max = opts["u_max"]
        r0 = opts["r0"] if opts["r0"] is not None else self.measurements()["l1"]
        super().__init__(
            rate=opts["rate"], pendulum=opts["pendulum"], m0=opts["m0"], r0=r0,
            theta2_reference=opts["theta2_reference"], arm_held=opts["arm_held"],
        )
        self._x = np.zeros(4)  # true state: at rest, hanging
        self._loop_state = None  # filters and delay line of the last capture
        #: what the real rig would say to the gains of the last controller_on() (None:
        #: they need no approval), from :func:`labkit.rig.approval.real_rig_verdict`
        self.real_rig_verdict: str | None = None

    def configure(self, **changes: Any) -> None:
        """As :meth:`labkit.rig.Rig.configure`; taking the pendulum off or putting it on
        leaves it hanging at rest (and restarts the velocity filters)."""
        before = self.config["pendulum"]
        super().configure(**changes)
        if hasattr(self, "_x") and self.config["pendulum"] != before:
            self._x[1] = self._x[3] = 0.0
            self._loop_state = None

    def controller_on(self, *, override: str | None = None) -> None:
        """As :meth:`labkit.rig.Rig.controller_on` (no approval needed here); sets
        :attr:`real_rig_verdict` to what the real rig would say to these gains."""
        super().controller_on(override=override)
        from .approval import real_rig_verdict

        try:
            self.real_rig_verdict = real_rig_verdict(
                self.gains, self.config["theta2_reference"], student=self._student)
        except ValueError as exc:  # a broken lab file: the sim runs, the real rig would not
            self.real_rig_verdict = f"the real rig would not open: {exc}"

    def _capture_meta(self, kind: str, start: Any, notes: str, trial: int) -> dict[str, Any]:
        meta = super()._capture_meta(kind, start, notes, trial)
        if self.controller_enabled and self.real_rig_verdict is not None:
            meta = {**meta, "real_rig": self.real_rig_verdict}
        return meta

    @property
    def name(self) -> str:
        """``"sim:<student>"`` or ``"sim:nominal"``."""
        return f"sim:{self._student if self._student is not None else 'nominal'}"

    @property
    def seed(self) -> int:
        """Seed of the sensor noise (int)."""
        return self._seed

    def measurements(self) -> dict[str, float]:
        """What a ruler (1 mm) and a scale (0.1 g) tell about this rig, SI units.

        Returns
        -------
        dict
            ``l1`` (motor axis to pendulum joint, m), ``pendulum_length`` (m),
            ``pendulum_mass`` (kg), ``pendulum_cm`` (joint to the balance point, m). For a
            uniform rod the equivalent point mass is 3/4 of its mass at 2/3 of its length.
        """
        t = self._truth
        return {
            "l1": round(float(t.l1), 3),
            "pendulum_length": round(float(t.L_p), 3),
            "pendulum_mass": round(float(t.m_p), 4),
            "pendulum_cm": round(float(t.l_cm), 3),
        }

    def _output_zero(self) -> None:
        # the simulated amplifier has no hardware to switch off: 0 V is the rig's state
        if self._loop_state is not None:
            loop = self._loop_state["loop"]
            self._loop_state["loop"] = loop._replace(pending=(0.0,) * self._delay)
            first = self._loop_state["first"]
            first[4] = 0.0

    def _start_state(self, start: Any) -> np.ndarray:
        cfg = self.config
        if np.ndim(start) == 0:
            start = [start]
        try:
            s = np.array(start, dtype=np.float64).ravel()
        except (TypeError, ValueError):
            raise ValueError(
                f"start must be theta1, (theta1, theta2) or a full state (4 values) in rad "
                f"and rad/s, got {start!r}"
            ) from None
        if s.size not in (1, 2, 4) or not np.isfinite(s).all():
            raise ValueError(
                f"start must be theta1, (theta1, theta2) or [theta1, theta2, theta1_dot, "
                f"theta2_dot] (finite, rad and rad/s), got {start!r}"
            )
        x = np.zeros(4)
        if s.size == 4:
            x[:] = s
        else:
            x[: s.size] = s
        if not cfg["pendulum"] and (x[1] != 0.0 or x[3] != 0.0):
            raise ValueError(
                "the pendulum is removed (pendulum=False): start can only set theta1 and "
                f"theta1_dot, got {start!r}"
            )
        if cfg["arm_held"] and x[2] != 0.0:
            raise ValueError(f"the arm is held still (arm_held=True): theta1_dot must be 0, "
                             f"got {start!r}")
        return x

    def _record(self, steps: int, start: Any, meta: dict[str, Any],
                path: Path | None) -> Recording:
        cfg = self.config
        rate = self.rate
        duration = steps / rate
        trial = int(meta["trial"])
        step_angle = 2.0 * math.pi / self._counts
        key = _student_key(self._student) if self._student is not None else 0
        rng = np.random.default_rng([key, self._seed, trial])
        noise = rng.normal(0.0, self._noise, (steps + 1, 2)) * step_angle
        gains = tuple(self.gains[k] for k in ("Kp1", "Kp2", "Kd1", "Kd2"))
        on = self.controller_enabled
        voltage = self._voltage_source

        if start is not None or self._loop_state is None:
            x0 = self._start_state(start) if start is not None else self._x.copy()
            if not cfg["pendulum"]:
                x0[1] = x0[3] = 0.0
            # held there before release: filters settled, the delay line holds the output
            # the computer computed from that (noise-free) reading
            y1 = step_angle * computer.encoder_counts(x0[0], step_angle)
            y2 = (step_angle * computer.encoder_counts(x0[1], step_angle) if cfg["pendulum"]
                  else 0.0)
            if on:  # at rest: the velocity estimates are 0
                cmd = computer.rig_pd_law(gains, y1, y2, 0.0, 0.0, cfg["theta2_reference"])
            else:
                cmd = voltage(0.0) if callable(voltage) else voltage
            cmd = computer.saturate(cmd, self._u_max)
            loop, first = computer.settled((y1, y2), cmd, self._delay), None
        else:
            x0 = self._x.copy()
            if cfg["arm_held"]:
                x0[2] = 0.0  # a hand that grabs the arm stops it
            loop, first = self._loop_state["loop"], self._loop_state["first"]
        run, rec, state = _make_loop(
            steps=steps, rate=rate, step_angle=step_angle, noise=noise, wc=self._wc,
            u_max=self._u_max, gains=gains, on=on, reference=cfg["theta2_reference"],
            pendulum=cfg["pendulum"], voltage=voltage, loop=loop, first=first,
        )
        plant = true_plant(self._truth, pendulum=cfg["pendulum"], m0=cfg["m0"], r0=cfg["r0"],
                           arm_held=cfg["arm_held"])
        true = simulate_plant(plant, x0, duration, run, rate=rate, substeps=_SUBSTEPS)
        self._x = np.array(true.iloc[-1][["theta1", "theta2", "theta1_dot", "theta2_dot"]],
                           dtype=np.float64)
        self._loop_state = state()
        t = np.arange(steps + 1) / rate
        if cfg["pendulum"]:
            frame = pd.DataFrame({"t": t, "theta1": rec[:, 0], "theta2": rec[:, 1],
                                  "theta1_dot": rec[:, 2], "theta2_dot": rec[:, 3],
                                  "u": rec[:, 4]})
        else:
            frame = pd.DataFrame({"t": t, "theta1": rec[:, 0], "theta1_dot": rec[:, 2],
                                  "u": rec[:, 4]})
        if path is None:
            return Recording(frame, meta)
        recording = Recording(frame, {**meta, "file": str(path)})
        save_recording(recording, path)
        return recording

    def _source(self) -> str:
        return (f"labkit simulated rig ({self._counts} counts/rev, noise {self._noise:g} "
                f"counts, velocity filter {self._wc:g} rad/s, delay {self._delay} sample(s), "
                f"+-{self._u_max:g} V)")


class DoubleSimRig(Rig):
    """The simulated double rig behind ``open_rig("sim://?links=2")`` (handout section 4).

    The rig interface of :class:`labkit.rig.Rig` over :func:`labkit.systems.double_rig.
    run_capture`: the student's own double rig (``student``, its hidden truth
    :func:`labkit.systems.double_rig.rig_truth`), the sensor noise seeded with the student,
    ``seed`` and the trial, and the sensor and loop options of the single rig (``rate``,
    ``counts_per_rev``, ``noise``, ``velocity_filter``, ``delay``, ``u_max``). The law is
    the six-state feedback ``u = -(Kp1 th1 + Kp2 phi2 + Kp3 phi3 + Kd1 th1' + Kd2 th2' +
    Kd3 th3')`` (V) with ``phi2, phi3`` the measured angles from the equilibrium
    ``reference`` (default ``"up-up"``), run by the rig computer's one loop
    (:mod:`labkit.rig.computer`). Recordings have ``links: 2`` and the ``theta3`` columns.

    ``start`` of :meth:`capture`: ``(theta1, theta2, theta3)`` in rad or a full state of six
    values (rad, rad/s), held there and released at t = 0. None: go on from where the last
    capture left the links (first capture: hanging at rest), the rig computer's filters
    settled at that reading. There is no approval for the double rig's gains
    (:attr:`real_rig_verdict` is None).
    """

    kind = "sim"

    def __init__(self, **options: Any) -> None:
        opts = parse_options({"links": 2, **options})
        if opts["links"] != 2:
            raise ValueError("DoubleSimRig is the double rig: links must be 2")
        from ..systems import double, double_rig

        self._student = opts["student"]
        self._seed = opts["seed"]
        self._truth = double_rig.rig_truth(self._student)
        self._settings = {k: opts[k] for k in ("rate", "counts_per_rev", "noise",
                                               "velocity_filter", "delay", "u_max")}
        self._u_max = opts["u_max"]
        self._reference = opts["reference"] if opts["reference"] is not None else "up-up"
        super().__init__(rate=opts["rate"])
        self._gains = dict.fromkeys(DOUBLE_GAIN_NAMES, 0.0)
        self._x = double.equilibrium("down-down")  # true state: hanging at rest
        self.real_rig_verdict: str | None = None

    @property
    def name(self) -> str:
        """``"sim-double:<student>"`` or ``"sim-double:nominal"`` (meta ``rig``)."""
        return f"sim-double:{self._student if self._student is not None else 'nominal'}"

    @property
    def seed(self) -> int:
        """Seed of the sensor noise (int)."""
        return self._seed

    @property
    def reference(self) -> str:
        """The equilibrium the six-state law is measured from (meta ``reference``)."""
        return self._reference

    @property
    def config(self) -> dict[str, Any]:
        """The set-up: ``pendulum`` (True), ``links`` (2), ``reference``; a copy."""
        return {"pendulum": True, "links": 2, "reference": self._reference}

    def configure(self, *, reference: str | None = None, **changes: Any) -> None:
        """Change the set-up: ``reference`` (one of the double's equilibria) only.

        Raises
        ------
        ValueError
            A single-rig setting with another value than the double rig has (the pendulum
            removed, an added mass, a held arm, a theta2_reference), or a bad reference.
        """
        check_double_setup(changes)
        super().configure(**changes)
        if reference is not None:
            self._reference = _to_double_reference(reference, "reference")

    def set_gains(self, *, Kp1: float = 0.0, Kp2: float = 0.0, Kp3: float = 0.0,
                  Kd1: float = 0.0, Kd2: float = 0.0, Kd3: float = 0.0) -> None:
        """Set the six gains of the double rig's law; gains not given are 0.

        Parameters
        ----------
        Kp1, Kp2, Kp3 : float
            On theta1, phi2, phi3 (the angles from the reference equilibrium), V/rad.
        Kd1, Kd2, Kd3 : float
            On the filtered rates, V s/rad.
        """
        self._check_open()
        new = {}
        for key, value in zip(DOUBLE_GAIN_NAMES, (Kp1, Kp2, Kp3, Kd1, Kd2, Kd3), strict=True):
            if (isinstance(value, bool) or not isinstance(value, int | float | np.number)
                    or not math.isfinite(value)):
                raise ValueError(
                    f"gain {key} must be a finite number in {META_UNITS[key]}, got {value!r}")
            new[key] = float(value)
        self._gains = new

    def measurements(self) -> dict[str, float]:
        """What a ruler and a scale tell about this double rig, SI units
        (:func:`labkit.systems.double_rig.measurements`: ``l1``, ``link1_length``,
        ``link1_mass``, ``hub_mass``, ``link2_length``, ``link2_mass``)."""
        from ..systems import double_rig

        return double_rig.measurements(self._truth)

    def _experiment(self) -> str:
        if self._on:
            return "closed_loop" if self._reference == "up-up" else "free_response"
        open_loop = callable(self._voltage_source) or self._voltage_source != 0.0
        return "open_loop" if open_loop else "free_response"

    def _capture_meta(self, kind: str, start: Any, notes: str, trial: int) -> dict[str, Any]:
        return make_meta(
            kind, rate=self._rate, pendulum=True, links=2, source=self._source(),
            controller=self._on, **self._gains, reference=self._reference,
            l1=self.measurements()["l1"], rig=self.name, trial=trial, seed=self._seed,
            notes=notes,
        )

    def _output_zero(self) -> None:
        # no hardware and no loop state kept between captures: 0 V is the rig's state
        return None

    def _record(self, steps: int, start: Any, meta: dict[str, Any],
                path: Path | None) -> Recording:
        from ..systems import double_rig

        gains = [self._gains[k] for k in DOUBLE_GAIN_NAMES] if self._on else None
        frame, _, final = double_rig.run_capture(
            steps / self._rate, truth=self._student,
            start=self._x.copy() if start is None else start, gains=gains,
            voltage=self._voltage_source, reference=self._reference, seed=self._seed,
            trial=int(meta["trial"]), **self._settings)
        self._x = final
        if path is None:
            return Recording(frame, meta)
        recording = Recording(frame, {**meta, "file": str(path)})
        save_recording(recording, path)
        return recording

    def _source(self) -> str:
        st = self._settings
        return (f"labkit simulated double rig ({st['counts_per_rev']} counts/rev, noise "
                f"{st['noise']:g} counts, velocity filter {st['velocity_filter']:g} rad/s, "
                f"delay {st['delay']} sample(s), +-{st['u_max']:g} V)")


def open_sim_rig(resource: str = "", **options: Any) -> SimRig | DoubleSimRig:
    """Open a simulated rig (the back end of ``open_rig("sim://...")``).

    Parameters
    ----------
    resource : str
        The part of the URL after ``sim://`` before the query; must be empty.
    **options
        See :data:`SIM_OPTIONS` (``student``, ``seed``, ``rate``, ``counts_per_rev``, ...);
        ``links=2`` opens the double rig (:class:`DoubleSimRig`).
    """
    if resource.strip("/"):
        raise ValueError(
            f"sim:// takes no path (got {resource!r}); give options as a query, e.g. "
            "sim://?student=jdoe&seed=3"
        )
    if parse_options(options)["links"] == 2:
        return DoubleSimRig(**options)
    return SimRig(**options)

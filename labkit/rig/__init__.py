"""One rig interface, two back ends: the simulated rig (default) and the real one.

>>> from labkit.rig import open_rig
>>> with open_rig("sim://?student=jdoe") as rig:          # doctest: +SKIP
...     rig.configure(pendulum=False)                      # handout section 2.1
...     rig.set_gains(Kp1=2.0)                              # PD law, eq. (17)
...     rig.controller_on()
...     rec = rig.capture(5.0, start=0.785)                 # arm moved to 45 deg, released
...     rec.frame.plot(x="t", y="theta1")

``open_rig(url, **options)`` returns a :class:`Rig`; use it in a ``with`` block: leaving the
block, normally or by an exception, switches the controller off and the motor to 0 V (so
does any exception inside a rig method). URLs:

- ``"sim://"`` (default): the simulated rig, :mod:`labkit.rig.sim`. Options as keywords or as
  a URL query, e.g. ``"sim://?student=jdoe&seed=3"``; see :data:`labkit.rig.sim.SIM_OPTIONS`.
- ``"serial://PORT"``: the real rig over a serial port (``serial:///dev/ttyACM0``,
  ``serial://COM3``), :mod:`labkit.rig.serial`; options in
  :data:`labkit.rig.serial.SERIAL_OPTIONS`. Any firmware that speaks
  ``labkit/rig/PROTOCOL.md`` will do (``docs/hardware.md``); without hardware, run the
  firmware emulator ``python -m labkit.rig.emulator`` and open the device path it prints.
  A rig with the double pendulum (its firmware says two links; the emulator's ``--links
  2``) opens the same way and takes six gains (``Kp1..Kp3, Kd1..Kd3``) and ``reference``.

Units everywhere: rad, rad/s, s, V; gains ``Kp`` in V/rad and ``Kd`` in V s/rad (handout
eq. (17): ``u = -(Kp1 th1 + Kp2 th2 + Kd1 th1d + Kd2 th2d)``, torque ``tau = Km u``).
"""

from __future__ import annotations

import abc
import inspect
import math
import os
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any
from urllib.parse import parse_qsl, urlsplit

from .. import validate
from ..data import GAIN_NAMES, META_UNITS, Recording, make_meta

__all__ = [
    "Rig",
    "RigError",
    "open_rig",
    "BACKENDS",
    "hidden_truth",
    "rig_truth",
    "equivalent_params",
    "active_clamp",
    "approve",
    "Approval",
    "ApprovalError",
    "real_rig_verdict",
    "lab_config",
    "MAX_CAPTURE",
]

_GAINS = GAIN_NAMES
_GAIN_UNITS = {name: META_UNITS[name] for name in GAIN_NAMES}


class RigError(RuntimeError):
    """The rig cannot do what was asked in its present state (closed, controller on, ...)."""


#: Longest capture, s: one hour (an experiment of the handout lasts seconds to minutes; a
#: longer one would fill the memory: 500 Hz x 6 columns x 8 bytes is 86 MB an hour).
MAX_CAPTURE = 3600.0


def _real(value: Any, what: str, unit: str) -> float:
    return validate.real(value, what, unit=unit)


class _VoltageFunction:
    """A student's ``u(t)`` for :meth:`Rig.set_voltage`, each value checked as volts.

    Calling it returns ``u(t)`` as a float; a value that is not one real, finite number (text,
    an array, None, NaN) raises a ``ValueError`` that names the time and what came back.
    ``__wrapped__`` is the student's function.
    """

    def __init__(self, fn: Callable[[float], float]) -> None:
        self.__wrapped__ = fn

    def __call__(self, t: float) -> float:
        value = self.__wrapped__(t)
        if type(value) is float and math.isfinite(value):
            return value
        return validate.real(value, f"the voltage u(t) of set_voltage(u) at t = {t:.6g} s",
                             unit="V")


def _voltage_function(u: Callable[..., Any]) -> _VoltageFunction:
    """``u`` checked once at t = 0 s: callable with one argument, returning one real number."""
    if isinstance(u, _VoltageFunction):
        return u
    try:
        signature = inspect.signature(u)
    except (TypeError, ValueError):  # a builtin without a signature: the call below decides
        signature = None
    if signature is not None:
        try:
            signature.bind(0.0)
        except TypeError:
            raise validate.InputError(
                f"set_voltage(u): u must be a function of one argument, the time t in s, "
                f"returning volts (def u(t): ...), got {getattr(u, '__name__', u)!r} with the "
                f"arguments {signature}"
            ) from None
    checked = _VoltageFunction(u)
    checked(0.0)  # a function that returns text, an array or None is refused now
    return checked


class Rig(abc.ABC):
    """The rig of the handout, as one interface for the simulated and the real back end.

    The computer runs the PD law of handout eq. (17) at the loop rate when the controller is
    on; otherwise it outputs the open-loop voltage (0 V unless :meth:`set_voltage` says
    otherwise). :meth:`capture` records what the rig's computer sees: quantized angles, its
    filtered velocity estimates and the applied voltage.

    Configuration (:meth:`configure`, or options of :func:`open_rig`): pendulum attached or
    removed, an added mass ``m0`` (kg) at radius ``r0`` (m) on the arm, the zero of theta2 in
    the PD law (``"down"``: hanging, ``"up"``: upright; the recorded theta2 is always measured
    from hanging, handout eq. (3)), and whether the arm is held still by hand.

    Do not instantiate it yourself: use :func:`open_rig`.
    """

    kind: str = "rig"

    def __init__(self, *, rate: float, pendulum: bool = True, m0: float = 0.0,
                 r0: float = 0.0, theta2_reference: str = "down", arm_held: bool = False):
        self._rate = _real(rate, "rate", "Hz")
        self._gains = dict.fromkeys(_GAINS, 0.0)
        self._on = False
        self._voltage_source: float | Callable[[float], float] = 0.0
        self._closed = False
        self._trial = 0
        self._capture_lock = threading.Lock()
        self._capturing: str | None = None
        self._config = {"pendulum": True, "m0": 0.0, "r0": 0.0, "theta2_reference": "down",
                        "arm_held": False}
        self.configure(pendulum=pendulum, m0=m0, r0=r0, theta2_reference=theta2_reference,
                       arm_held=arm_held)

    # ------------------------------------------------------------------ back-end hooks
    @property
    @abc.abstractmethod
    def name(self) -> str:
        """``"kind:id"``, e.g. ``"sim:jdoe"`` or ``"serial:/dev/ttyACM0"`` (meta ``rig``)."""

    @abc.abstractmethod
    def measurements(self) -> dict[str, float]:
        """What can be measured with a ruler and a scale (l1, pendulum length and mass), SI."""

    @abc.abstractmethod
    def _record(self, steps: int, start: Any, meta: dict[str, Any],
                path: Path | None) -> Recording:
        """Record ``steps`` samples after the first (``steps + 1`` rows) with ``meta``; save
        to ``path`` if given. An exception that saved a file carries it in ``.path``."""

    @abc.abstractmethod
    def _output_zero(self) -> None:
        """Put the motor output to 0 V now (hardware: send the command)."""

    def _source(self) -> str:
        return f"labkit rig {self.name}"

    def _close_backend(self) -> None:  # noqa: B027 - optional hook, nothing to release
        """Release the back end's resources (a port, a lock); after :meth:`_output_zero`."""

    # ----------------------------------------------------------------------- state
    @property
    def rate(self) -> float:
        """Loop and sample rate, Hz."""
        return self._rate

    @property
    def gains(self) -> dict[str, float]:
        """The PD gains of eq. (17): ``Kp1, Kp2`` (V/rad), ``Kd1, Kd2`` (V s/rad); a copy."""
        return dict(self._gains)

    @property
    def controller_enabled(self) -> bool:
        """Whether the PD law is running."""
        return self._on

    @property
    def voltage(self) -> float | Callable[[float], float]:
        """The open-loop output (V, or a function of time) used while the controller is off."""
        u = self._voltage_source
        return u.__wrapped__ if isinstance(u, _VoltageFunction) else u

    @property
    def config(self) -> dict[str, Any]:
        """``pendulum``, ``m0`` (kg), ``r0`` (m), ``theta2_reference``, ``arm_held``; a copy."""
        return dict(self._config)

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called (also by leaving the ``with`` block)."""
        return self._closed

    def _check_open(self) -> None:
        if self._closed:
            raise RigError(f"rig {self.name} is closed; open a new one with open_rig(...)")

    # --------------------------------------------------------------------- commands
    def set_gains(self, *, Kp1: float = 0.0, Kp2: float = 0.0, Kd1: float = 0.0,
                  Kd2: float = 0.0) -> None:
        """Set all four gains of the PD law, handout eq. (17); gains not given are 0.

        Parameters
        ----------
        Kp1, Kp2 : float
            Proportional gains on theta1 and theta2, V/rad.
        Kd1, Kd2 : float
            Derivative gains on the (filtered) rates, V s/rad.
        """
        self._check_open()
        new = {}
        for key, value in zip(_GAINS, (Kp1, Kp2, Kd1, Kd2), strict=True):
            new[key] = _real(value, f"gain {key}", _GAIN_UNITS[key])
        self._gains = new

    def controller_on(self, *, override: str | None = None) -> None:
        """Start the PD law (eq. (17)) with the present gains.

        The output is then the PD law's alone: the rig never adds an open-loop voltage to it
        (the same rule on every back end, labkit/rig/PROTOCOL.md sections 6 and 8). The real
        rig (``serial://``) runs balancing gains only with an approval record
        (:func:`labkit.rig.approve`); the simulated rig needs none, and says in
        :attr:`real_rig_verdict` (and the recordings' ``real_rig`` metadata) what the real
        rig would say.

        Parameters
        ----------
        override : str, optional
            The real rig: a TA's reason to run gains without an approval record (written
            into the recordings' metadata). Ignored by the simulated rig.

        Raises
        ------
        RigError
            An open-loop voltage is set (nonzero, or a function of time): call
            ``set_voltage(0.0)`` first.
        """
        self._check_open()
        self._check_no_voltage()
        self._on = True

    def _check_no_voltage(self) -> None:
        u = self._voltage_source
        if callable(u) or u != 0.0:
            shown = "a function of time" if callable(u) else f"{u:g} V"
            raise RigError(
                f"an open-loop voltage is set ({shown}); the PD controller's output is never "
                "added to it: call set_voltage(0.0) before controller_on()"
            )

    def controller_off(self) -> None:
        """Stop the PD law; the output returns to the open-loop voltage (normally 0 V)."""
        self._check_open()
        self._on = False

    def set_voltage(self, u: float | Callable[[float], float]) -> None:
        """Set the open-loop output while the controller is off.

        Parameters
        ----------
        u : float or callable
            Volts, or a function ``u(t)`` of the time since the start of each capture (s)
            returning volts (a step, a square wave, ...). The amplifier saturates at its
            limit (+-10 V by default); recordings show the applied, saturated value. A
            function is called once here, at t = 0 s, to check it.

        Raises
        ------
        ValueError
            ``u`` is not a finite number of volts; a function that does not take one argument
            (t) or returns anything but one real number (text, an array, None, NaN), now or
            during a capture (the message names the time).
        RigError
            A nonzero voltage (or a function) while the PD controller is on (call
            :meth:`controller_off`): the rig outputs the PD law or this voltage, never their
            sum.
        """
        self._check_open()
        u = _voltage_function(u) if callable(u) else _real(u, "voltage u", "V")
        if self._on and (callable(u) or u != 0.0):
            raise RigError(
                "the PD controller is on, so the output is the PD law's; call controller_off() "
                "before set_voltage()"
            )
        self._voltage_source = u

    def configure(self, *, pendulum: bool | None = None, m0: float | None = None,
                  r0: float | None = None, theta2_reference: str | None = None,
                  arm_held: bool | None = None) -> None:
        """Change the set-up (only what is given changes).

        Parameters
        ----------
        pendulum : bool, optional
            Pendulum attached (False: removed, handout section 2.1; no theta2 in recordings).
        m0, r0 : float, optional
            Added mass on the arm, kg (>= 0), at radius r0, m (>= 0): handout eq. (22).
        theta2_reference : {"down", "up"}, optional
            Zero of theta2 in the PD law: hanging or upright (deviation wrapped to (-pi, pi]).
        arm_held : bool, optional
            The arm is held still by hand (pendulum free swing; the motor cannot move it).
        """
        self._check_open()
        cfg = dict(self._config)
        if pendulum is not None:
            if not isinstance(pendulum, bool):
                raise ValueError(f"pendulum must be True or False, got {pendulum!r}")
            cfg["pendulum"] = pendulum
        if m0 is not None:
            cfg["m0"] = _real(m0, "m0 (added mass)", "kg")
            if cfg["m0"] < 0:
                raise ValueError(f"m0 (added mass) must be >= 0 kg, got {m0!r}")
        if r0 is not None:
            cfg["r0"] = _real(r0, "r0 (radius of the added mass)", "m")
            if cfg["r0"] < 0:
                raise ValueError(f"r0 (radius of the added mass) must be >= 0 m, got {r0!r}")
        if theta2_reference is not None:
            if theta2_reference not in ("down", "up"):
                raise ValueError(
                    "theta2_reference must be 'down' (theta2 from hanging) or 'up' (from "
                    f"upright), got {theta2_reference!r}"
                )
            cfg["theta2_reference"] = theta2_reference
        if arm_held is not None:
            if not isinstance(arm_held, bool):
                raise ValueError(f"arm_held must be True or False, got {arm_held!r}")
            cfg["arm_held"] = arm_held
        self._config = cfg

    def _experiment(self) -> str:
        cfg = self._config
        open_loop = callable(self._voltage_source) or self._voltage_source != 0.0
        if not cfg["pendulum"]:
            if self._on:
                return "arm_oscillation" if self._gains["Kp1"] != 0.0 else "other"
            return "open_loop" if open_loop else "other"
        if self._on:
            return "closed_loop" if cfg["theta2_reference"] == "up" else "free_response"
        if open_loop:
            return "open_loop"
        return "free_swing" if cfg["arm_held"] else "free_response"

    def _steps(self, duration: Any) -> int:
        duration = validate.real(duration, "duration", unit="s", high=MAX_CAPTURE,
                                 hint=" (a capture of at most one hour; record several)")
        steps = round(duration * self._rate)
        if duration <= 0 or steps < 1 or abs(steps - duration * self._rate) > 1e-6 * steps:
            raise ValueError(
                f"duration must be > 0 s and a whole number of samples at {self._rate:g} Hz "
                f"(a multiple of {1 / self._rate:g} s), got {duration!r}"
            )
        return steps

    def _capture_meta(self, kind: str, start: Any, notes: str, trial: int) -> dict[str, Any]:
        """The recording's metadata (validated: a bad experiment or notes raises here)."""
        cfg = self._config
        return make_meta(
            kind, rate=self._rate, pendulum=cfg["pendulum"], source=self._source(),
            controller=self._on, **self._gains, theta2_reference=cfg["theta2_reference"],
            m0=cfg["m0"], r0=cfg["r0"], l1=self.measurements()["l1"], rig=self.name,
            trial=trial, seed=int(getattr(self, "seed", 0)),
            notes=notes + (" (arm held still)" if cfg["arm_held"] else ""),
        )

    def _before_capture(self, path: Path | None) -> None:  # noqa: B027 - optional hook
        """Checks a back end makes before anything is recorded (a live link, no fault)."""

    def capture(self, duration: float, *, start: Any = None, experiment: str | None = None,
                notes: str = "", path: str | os.PathLike | None = None) -> Recording:
        """Record the rig for ``duration`` seconds.

        The one capture path of every back end: the duration and the metadata are checked
        first, one capture at a time runs per rig (a second, from another thread, is
        refused), and any exception leaves the controller off and the motor at 0 V.

        Parameters
        ----------
        duration : float
            Seconds; a whole number of samples at :attr:`rate`, at most :data:`MAX_CAPTURE`
            (one hour).
        start : float or sequence, optional
            Start from a displaced position: ``theta1``, ``(theta1, theta2)`` or a full state
            ``[theta1, theta2, theta1_dot, theta2_dot]`` (rad, rad/s, theta2 from hanging).
            The rig is held there and released at t = 0, like the student's hand on the real
            rig (where this argument only documents what the hand did). None: go on from the
            rig's present state.
        experiment : str, optional
            ``meta["experiment"]``; default inferred: pendulum removed with the controller on
            -> ``"arm_oscillation"``; pendulum attached, controller on -> ``"closed_loop"``
            (reference up) or ``"free_response"`` (down); controller off -> ``"open_loop"``
            with a voltage, else ``"free_swing"`` with the arm held, else ``"free_response"``.
        notes : str, optional
            Free text for ``meta["notes"]``.
        path : str or path-like, optional
            Also save the recording to this file (it must not exist: a capture never
            overwrites a file). The serial rig always writes a file (default: a new one in
            its ``recordings`` folder).

        Returns
        -------
        Recording
            Columns ``t, theta1, [theta2], theta1_dot, [theta2_dot], u`` (theta2 columns only
            with the pendulum attached); meta with the gains, set-up, rate, rig name, trial
            (and ``file``, the file written, if any).

        Raises
        ------
        RigError
            The rig is closed, or a capture is already running on it.
        FileExistsError
            ``path`` exists.
        """
        self._check_open()
        steps = self._steps(duration)
        if path is not None:
            path = Path(path)
            if path.exists():
                raise FileExistsError(f"{path}: the file exists; a capture never overwrites a "
                                      "recording (choose another path, or leave path=None)")
        if not self._capture_lock.acquire(blocking=False):
            raise RigError(
                f"a capture is already running on {self.name} (started by thread "
                f"{self._capturing!r}); one rig records one stream at a time: wait for it to "
                "end, then capture again")
        try:
            self._capturing = threading.current_thread().name
            self._before_capture(path)
            kind = experiment if experiment is not None else self._experiment()
            trial = self._trial + 1
            # the metadata first: a bad experiment or notes is refused before anything runs
            meta = self._capture_meta(kind, start, notes, trial)
            self._trial = trial
            try:
                return self._record(steps, start, meta, path)
            except BaseException as exc:
                if getattr(exc, "path", None) is None:  # no file carries this trial number
                    self._trial = trial - 1
                self.stop()
                raise
        finally:
            self._capturing = None
            self._capture_lock.release()

    def stop(self) -> None:
        """Controller off and the motor at 0 V (works on a closed rig too)."""
        self._on = False
        self._voltage_source = 0.0
        self._output_zero()

    def close(self) -> None:
        """Stop (0 V) and release the rig; further commands raise :class:`RigError`."""
        if self._closed:
            return
        try:
            self.stop()
        finally:
            self._closed = True
            self._close_backend()

    def __enter__(self) -> Rig:
        self._check_open()
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else ("controller on" if self._on else "controller off")
        return f"<Rig {self.name} at {self._rate:g} Hz, {state}>"


# ------------------------------------------------------------------------------ back ends


def _open_sim(resource: str, **options: Any) -> Rig:
    from .sim import open_sim_rig

    return open_sim_rig(resource, **options)


def _open_serial(resource: str, **options: Any) -> Rig:
    from .serial import open_serial_rig

    return open_serial_rig(resource, **options)


#: URL scheme -> function ``(resource, **options) -> Rig``. A new back end registers here.
BACKENDS: dict[str, Callable[..., Rig]] = {"sim": _open_sim, "serial": _open_serial}


def open_rig(url: str = "sim://", **options: Any) -> Rig:
    """Open a rig: ``"sim://"`` (the simulated rig, default) or ``"serial://PORT"``.

    Parameters
    ----------
    url : str
        ``scheme://resource?option=value&...``. Options may be given in the query (as text)
        or as keywords, not both for the same option.
    **options
        Back-end options; for ``sim://`` see :data:`labkit.rig.sim.SIM_OPTIONS` (``student``,
        ``seed``, ``rate``, ``counts_per_rev``, ``noise``, ``velocity_filter``, ``delay``,
        ``u_max``, ``pendulum``, ``m0``, ``r0``, ``theta2_reference``, ``arm_held``; and
        ``links``: 1, the handout's rig (default), or 2, the double pendulum of handout
        section 4 (:class:`labkit.rig.sim.DoubleSimRig`: six gains, ``links: 2`` recordings,
        none of the single rig's set-up options), with ``reference``, the equilibrium its
        six-state law is measured from, ``"down-down"``, ``"up-up"`` (default), ``"up-down"``
        or ``"down-up"``, e.g. ``"sim://?links=2&reference=up-up"``); for
        ``serial://`` see :data:`labkit.rig.serial.SERIAL_OPTIONS` (``voltage_clamp``, the
        trip limits, ``watchdog_timeout`` - the lab's by default, and only ever lowered
        (:mod:`labkit.rig.limits`) - ``decimation``, ``recordings``, ``student``, ...;
        ``links`` 1 or 2 insists on the single or the double pendulum, default the rig's own
        (a serial rig with two links records ``theta3`` columns and ``links: 2``, as
        ``sim://?links=2``; its six-state law's equilibrium is the option ``reference``)).
        Every option has a working default.

    Returns
    -------
    Rig
        Use it as a context manager (``with open_rig(...) as rig:``).

    Raises
    ------
    ValueError
        Unknown scheme or option (the message lists the valid ones), a bad value, an option
        given twice.
    labkit.rig.RigError
        ``serial://``: the port is busy (:class:`labkit.rig.serial.PortBusy`, naming the
        holder), cannot be opened, or no rig answers the handshake.
    """
    if not isinstance(url, str) or "://" not in url:
        raise ValueError(
            f"rig URL must look like 'sim://' or 'serial://PORT' (schemes: "
            f"{', '.join(BACKENDS)}), got {url!r}"
        )
    parts = urlsplit(url)
    scheme = parts.scheme.lower()
    if scheme not in BACKENDS:
        raise ValueError(
            f"unknown rig URL scheme {parts.scheme!r} in {url!r}; known: "
            + ", ".join(f"{s}://" for s in BACKENDS)
        )
    try:
        query = parse_qsl(parts.query, keep_blank_values=True, strict_parsing=bool(parts.query))
    except ValueError:
        raise ValueError(f"rig URL query {parts.query!r} is not of the form a=1&b=2") from None
    from_url: dict[str, str] = {}
    for key, value in query:
        if key in from_url:
            raise ValueError(f"option {key} appears twice in the rig URL {url!r}")
        from_url[key] = value
    twice = sorted(set(from_url) & set(options))
    if twice:
        raise ValueError(
            f"option(s) {', '.join(twice)} given both in the URL and as keywords; give each once"
        )
    return BACKENDS[scheme](parts.netloc + parts.path, **from_url, **options)


def active_clamp(rig: Rig | None = None) -> float:
    """The voltage limit designs are judged against, V.

    Parameters
    ----------
    rig : Rig, optional
        An open rig: the serial rig's clamp in force (``rig.limits["voltage_clamp"]``), or
        the simulated rig's amplifier saturation (``u_max``). None: the clamp the real rig
        runs with in this lab (the lab configuration file's ``voltage_clamp``, else the safe
        default :data:`labkit.rig.spec.SERIAL_VOLTAGE_CLAMP`, 5 V).

    Returns
    -------
    float
    """
    if rig is None:
        from .limits import lab_config

        return float(lab_config().limits["voltage_clamp"])
    limits = getattr(rig, "limits", None)
    if isinstance(limits, dict) and "voltage_clamp" in limits:
        return float(limits["voltage_clamp"])
    u_max = getattr(rig, "_u_max", None)
    if u_max is None:
        raise TypeError(f"active_clamp: {rig!r} says neither a clamp nor a saturation")
    return float(u_max)


_FROM_SIM = ("equivalent_params", "hidden_truth", "rig_truth")
_FROM_APPROVAL = ("approve", "Approval", "ApprovalError", "real_rig_verdict")


def __getattr__(name: str) -> Any:
    # the simulated rig's helpers, imported on first use: the real rig's driver (serial://)
    # then runs without the simulation code (numba) loaded
    if name in _FROM_SIM:
        from . import sim

        return getattr(sim, name)
    if name in _FROM_APPROVAL:
        from . import approval

        return getattr(approval, name)
    if name == "lab_config":
        from .limits import lab_config

        return lab_config
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

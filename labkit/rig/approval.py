"""Design approval: gains reach a real rig only after they pass on the student's own model.

One job: judge a gain set before the real rig runs it, and keep the record of that judgement.
The handout's rule, "show the results of your controller design to the teaching assistant
before you attempt to use them on the real system", in software: :func:`approve` (and the
``labkit approve`` command, :func:`main`) evaluates the PD gains of handout eq. (17) on the
student's identified point-mass model at the rig's voltage clamp and loop rate, and writes an
approval record when every criterion passes. The serial rig refuses ``controller_on()`` with
balancing gains that match no record for that student (unless the lab configuration file turns
approval off, :mod:`labkit.rig.limits`); the simulated rig needs none, and says what the real
rig would say.

The criteria (each failure names what to change):

1. **Sampled loop with its delay** stable: the spectral radius of the discrete closed loop -
   the model discretized with a zero-order hold at the rig's rate (``scipy.signal.
   cont2discrete``), the velocity filter ``wc s / (s + wc)`` (Tustin), the PD law of eq. (17),
   and the rig's loop delay - is below 1. Wrong-sign gains fail here.
2. **Recovery** on the nonlinear model from each release tilt (0.05 and 0.1 rad by default,
   :data:`labkit.rig.spec.RELEASE_TILTS`), at the clamp and rate (:func:`labkit.design.evaluate`).
   Too slow gains fail here (the arm runs away before the pendulum is caught).
3. **Saturation**: time spent at the clamp at most :data:`MAX_SATURATION_TIME` from each tilt.
   Too large gains fail here (the output chatters at the clamp).
4. **Bandwidth**: the fastest closed-loop pole of the linear model at most the velocity
   filter's cut-off (the handout's bandwidth limitation, section 2.3).

Which gains need a record: the balancing controller - theta2 measured from upright, or any
pendulum gain (``Kp2``, ``Kd2``) nonzero. The arm-only PD laws of the identification
experiments (handout section 2.1: ``Kp1``, ``Kd1`` with the pendulum reference down) need
none; the rig's clamp and trips guard them.

The record (JSON, one file per approval in the lab's records folder, never overwritten): the
student, the gains, the model's parameters, the rate, clamp, delay and filter, the numbers of
every criterion, who approved and when, and a SHA-256 digest of the approved content.

Units: V/rad and V s/rad (gains), Hz, V, rad, s.
"""

from __future__ import annotations

import argparse
import getpass
import hashlib
import json
import math
import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from . import RigError, spec
from . import limits as limits_mod

__all__ = [
    "MAX_SATURATION_TIME",
    "Approval",
    "ApprovalError",
    "approve",
    "needs_approval",
    "find_record",
    "real_rig_verdict",
    "student_id",
    "sampled_loop_matrix",
    "main",
]

#: The most time a design may spend at the voltage clamp after a release, s (from each tilt).
MAX_SATURATION_TIME = 0.05

_GAIN_NAMES = ("Kp1", "Kp2", "Kd1", "Kd2")
_RTOL = 1e-6  # gains match a record to this relative tolerance (float32 on the wire: 6e-8)


class ApprovalError(RigError):
    """A gain set has no approval record the rig can accept (the message says what to run)."""


def student_id() -> tuple[str, str]:
    """Who the student is: ``LABKIT_STUDENT``, else ``JUPYTERHUB_USER``, else the class rig.

    Returns
    -------
    (str, str)
        The id and where it came from (said aloud in messages).
    """
    for var in ("LABKIT_STUDENT", "JUPYTERHUB_USER"):
        value = os.environ.get(var, "").strip()
        if value:
            return value, f"from {var}"
    return "class-rig", "the shared class rig (set LABKIT_STUDENT to your id)"


def needs_approval(gains: Mapping[str, float], theta2_reference: str) -> bool:
    """Whether a gain set is a balancing controller that needs an approval record.

    Parameters
    ----------
    gains : mapping
        ``Kp1, Kp2`` (V/rad), ``Kd1, Kd2`` (V s/rad).
    theta2_reference : {"down", "up"}
    """
    return theta2_reference == "up" or any(float(gains.get(k, 0.0)) != 0.0
                                           for k in ("Kp2", "Kd2"))


@dataclass(frozen=True)
class Approval:
    """The verdict of :func:`approve` on one gain set.

    Attributes
    ----------
    passed : bool
        Every criterion passed.
    failures : tuple of str
        Each failed criterion, what was measured and what to change (empty if passed).
    student : str
    gains : dict
        ``Kp1, Kp2`` (V/rad), ``Kd1, Kd2`` (V s/rad).
    params : dict
        The model's parameters (SI, :meth:`labkit.params.PendulumParams.to_dict`).
    rate, clamp, delay, velocity_cutoff : float
        The rig's loop rate (Hz), voltage clamp (V), loop delay (samples) and velocity
        filter cut-off (rad/s) the gains were judged at.
    numbers : dict
        ``spectral_radius`` of the sampled loop, ``fastest_pole`` (rad/s), ``tilts`` (rad)
        and per tilt ``peak_voltage`` (V), ``saturation_time`` (s), ``recovered``.
    approved_by, approved_at : str
        Who ran the approval, and when (ISO 8601, UTC).
    digest : str
        SHA-256 of the approved content (student, gains, params, rate, clamp, delay, filter).
    path : pathlib.Path or None
        The record written (None if it failed, or ``write=False``).
    """

    passed: bool
    failures: tuple[str, ...]
    student: str
    gains: dict
    params: dict
    rate: float
    clamp: float
    delay: int
    velocity_cutoff: float
    numbers: dict
    approved_by: str
    approved_at: str
    digest: str
    path: Path | None = field(default=None, compare=False)

    def summary(self) -> str:
        """One paragraph: the verdict, the numbers, and what failed."""
        n = self.numbers
        gains = ", ".join(f"{k} = {v:.6g}" for k, v in self.gains.items())
        tilts = "; ".join(
            f"{t:g} rad: not run (unstable)" if pv is None else
            f"{t:g} rad: peak {pv:.3g} V, {st:.3g} s at the clamp, "
            f"{'recovered' if ok else 'NOT recovered'}"
            for t, pv, st, ok in zip(n["tilts"], n["peak_voltage"], n["saturation_time"],
                                     n["recovered"], strict=True))
        head = (f"{'APPROVED' if self.passed else 'NOT APPROVED'}: {gains} for student "
                f"{self.student} at {self.rate:g} Hz, clamp {self.clamp:g} V, delay "
                f"{self.delay} sample(s). Sampled loop spectral radius "
                f"{n['spectral_radius']:.6f} (< 1 is stable); fastest pole "
                f"{n['fastest_pole']:.3g} rad/s (bandwidth {self.velocity_cutoff:g} rad/s); "
                f"{tilts}.")
        if self.passed:
            where = f" Record: {self.path}" if self.path is not None else ""
            return f"{head}{where} (digest {self.digest[:16]})"
        return head + " Failed: " + " ".join(f"({i}) {f}" for i, f in enumerate(
            self.failures, start=1))

    def record(self) -> dict[str, Any]:
        """The approval record's content (what is written to the JSON file)."""
        return {"labkit_approval": 1, "student": self.student, "gains": self.gains,
                "params": self.params, "rate": self.rate, "clamp": self.clamp,
                "delay": self.delay, "velocity_cutoff": self.velocity_cutoff,
                "numbers": self.numbers, "approved_by": self.approved_by,
                "approved_at": self.approved_at, "digest": self.digest}


def _gains(gains: Any) -> dict[str, float]:
    if not isinstance(gains, Mapping):
        raise ValueError(f"gains must be a dict of Kp1, Kp2 (V/rad), Kd1, Kd2 (V s/rad), as "
                         f"from labkit.design.rig_gains, got {type(gains).__name__}")
    unknown = sorted(set(gains) - set(_GAIN_NAMES))
    if unknown:
        raise ValueError(f"unknown gain(s) {', '.join(unknown)}; the rig's gains are "
                         f"{', '.join(_GAIN_NAMES)}")
    out = {}
    for k in _GAIN_NAMES:
        v = gains.get(k, 0.0)
        if isinstance(v, bool) or not isinstance(v, int | float | np.floating | np.integer) or (
                not math.isfinite(v)):
            raise ValueError(f"gain {k} must be a finite number, got {v!r}")
        out[k] = float(v)
    return out


def _positive(name: str, value: Any, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(
            value) or value <= 0:
        raise ValueError(f"{name} must be a number > 0 in {unit}, got {value!r}")
    return float(value)


def sampled_loop_matrix(A, B, gains: Mapping[str, float], *, rate: float, delay: int,
                        velocity_cutoff: float) -> np.ndarray:
    """The rig's sampled closed loop about upright as one discrete-time state matrix.

    The plant ``x' = A x + B u`` (deviation coordinates, voltage input, handout eq. (15)-(16))
    is discretized with a zero-order hold at ``rate`` (``scipy.signal.cont2discrete``). Each
    tick the computer measures the two angles, filters their rates with the Tustin
    discretization of ``wc s / (s + wc)``, computes the PD law of handout eq. (17) and applies
    it ``delay`` ticks later (labkit.rig.computer). State: ``[x (4), previous angles (2),
    rate estimates (2), pending outputs (delay)]``.

    Parameters
    ----------
    A, B : array_like
        The upright linearization with voltage input, shapes (4, 4) and (4, 1).
    gains : mapping
        ``Kp1, Kp2`` (V/rad), ``Kd1, Kd2`` (V s/rad).
    rate : float
        Loop rate, Hz.
    delay : int
        Loop delay, samples (>= 0).
    velocity_cutoff : float
        Cut-off of the velocity filter, rad/s.

    Returns
    -------
    ndarray, shape (8 + delay, 8 + delay)
        Stable when every eigenvalue lies inside the unit circle.
    """
    from scipy.signal import cont2discrete

    from .computer import velocity_filter_coefficients

    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(4, 1)
    Ad, Bd, *_ = cont2discrete((A, B, np.eye(4), np.zeros((4, 1))), 1.0 / rate, method="zoh")
    a, b = velocity_filter_coefficients(velocity_cutoff, rate)
    g = _gains(gains)
    kp = np.array([g["Kp1"], g["Kp2"]])
    kd = np.array([g["Kd1"], g["Kd2"]])
    C = np.hstack([np.eye(2), np.zeros((2, 2))])
    n = 8 + delay
    M = np.zeros((n, n))
    X, YP, V, L = slice(0, 4), slice(4, 6), slice(6, 8), slice(8, n)
    # v_k = a v + b (C x - yp);  c_k = -(kp C x + kd v_k)
    v_x, v_yp, v_v = b * C, -b * np.eye(2), a * np.eye(2)
    c_x = -(kp @ C) - kd @ v_x
    c_yp = -(kd @ v_yp)
    c_v = -(kd @ v_v)
    if delay == 0:
        M[X, X] = Ad + Bd @ c_x[None, :]
        M[X, YP] = Bd @ c_yp[None, :]
        M[X, V] = Bd @ c_v[None, :]
    else:
        M[X, X] = Ad
        M[X, 8:9] = Bd  # the oldest pending output is applied now
        for i in range(delay - 1):
            M[8 + i, 9 + i] = 1.0
        M[n - 1, X] = c_x
        M[n - 1, YP] = c_yp
        M[n - 1, V] = c_v
    M[YP, X] = C
    M[V, X] = v_x
    M[V, YP] = v_yp
    M[V, V] = v_v
    del L
    return M


def _digest(content: Mapping[str, Any]) -> str:
    text = json.dumps(content, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def approve(params, gains: Mapping[str, float], *, student: str | None = None,
            rate: float = spec.LOOP_RATE, clamp: float | None = None,
            delay: int = spec.LOOP_DELAY, velocity_cutoff: float = spec.VELOCITY_CUTOFF,
            tilts: Sequence[float] = spec.RELEASE_TILTS, approved_by: str | None = None,
            folder: str | os.PathLike | None = None, write: bool = True) -> Approval:
    """Judge a gain set on the student's model at the rig's clamp and rate; record a pass.

    Parameters
    ----------
    params : labkit.params.PendulumParams
        The student's identified model (handout section 2.1).
    gains : mapping
        ``Kp1, Kp2`` (V/rad), ``Kd1, Kd2`` (V s/rad), handout eq. (17), theta2 from upright
        (as from :func:`labkit.design.rig_gains`).
    student : str, optional
        Whose record; default :func:`student_id`.
    rate : float, optional
        The rig's loop rate, Hz (default :data:`labkit.rig.spec.LOOP_RATE`; the serial rig
        says its own in ``rig.info["loop_rate"]``, the emulator's default is 1000 Hz).
    clamp : float, optional
        The rig's voltage clamp, V (default: the lab's, :func:`labkit.rig.limits.lab_config`).
    delay : int, optional
        Loop delay, samples (default :data:`labkit.rig.spec.LOOP_DELAY`).
    velocity_cutoff : float, optional
        The velocity filter's cut-off, rad/s (the bandwidth criterion's limit too).
    tilts : sequence of float, optional
        Release tilts from upright, rad (default 0.05 and 0.1 rad).
    approved_by : str, optional
        Who approves (a TA's name); default the user running this.
    folder : str or path-like, optional
        Where the record goes; default the lab's records folder.
    write : bool, optional
        Write the record when the gains pass (default True).

    Returns
    -------
    Approval
        ``passed``, ``failures`` (what to change), the numbers, and ``path`` of the record.

    Raises
    ------
    ValueError
        Bad gains, parameters, rate, clamp, delay or tilts (named).
    """
    from ..design import closed_loop_poles, evaluate
    from ..model import linearize
    from ..params import PendulumParams

    if not isinstance(params, PendulumParams):
        raise ValueError(f"params must be a labkit.params.PendulumParams (the identified "
                         f"model), got {type(params).__name__}")
    g = _gains(gains)
    rate = _positive("rate", rate, "Hz")
    lab = limits_mod.lab_config()
    clamp = lab.limits["voltage_clamp"] if clamp is None else _positive("clamp", clamp, "V")
    if isinstance(delay, bool) or not isinstance(delay, int | np.integer) or delay < 0:
        raise ValueError(f"delay must be an int >= 0 (samples), got {delay!r}")
    delay = int(delay)
    velocity_cutoff = _positive("velocity_cutoff", velocity_cutoff, "rad/s")
    tilts = tuple(float(t) for t in tilts)
    if not tilts:
        raise ValueError("tilts must name at least one release tilt in rad, e.g. (0.05, 0.1)")
    who = student if student is not None else student_id()[0]
    if not isinstance(who, str) or not who.strip() or "\n" in who:
        raise ValueError(f"student must be a one-line id such as 'jdoe', got {who!r}")
    who = who.strip()

    A, B = linearize(params, "up", input="voltage")
    M = sampled_loop_matrix(A, B, g, rate=rate, delay=delay, velocity_cutoff=velocity_cutoff)
    radius = float(np.max(np.abs(np.linalg.eigvals(M))))
    K = np.array([[g[k] for k in _GAIN_NAMES]])
    poles = closed_loop_poles(A, B, K)
    fastest = float(np.max(np.abs(poles)))
    failures = []
    if not radius < 1.0:
        shown = ", ".join(f"{s:.3g}" for s in poles)
        if np.all(poles.real < 0):
            why = ("the continuous design is stable, but not once sampled with the delay and "
                   "the filtered rates: poles this slow (or this fast) are within the loop's "
                   "own dynamics; choose poles a few 1/s to a few tens of 1/s")
        else:
            why = ("check the signs: Kp2 and Kd2 must push the arm under the pendulum (handout "
                   "eq. (17), (27): K_u = K_tau / Km with K_tau from place or lqr), with every "
                   "pole in the left half plane")
        failures.append(
            f"sampled loop unstable: the discrete closed loop at {rate:g} Hz with "
            f"{delay} sample(s) of delay and the {velocity_cutoff:g} rad/s velocity filter "
            f"has spectral radius {radius:.4f} >= 1 (continuous poles {shown}): {why}")
    if radius < 1.0:
        ev = evaluate(params, g, tilts=tilts, rate=rate, u_max=clamp,
                      bandwidth=velocity_cutoff)
        runs = ev.runs
        peak = [float(v) for v in runs["peak_voltage"]]
        sat = [float(v) for v in runs["saturation_time"]]
        rec = [bool(v) for v in runs["stabilized"]]
    else:
        peak, sat, rec = [math.inf] * len(tilts), [math.inf] * len(tilts), [False] * len(tilts)
    if radius < 1.0 and not all(rec):
        bad = [f"{t:g} rad" for t, ok in zip(tilts, rec, strict=True) if not ok]
        failures.append(
            f"not recovered on your model from the release tilt(s) {', '.join(bad)} at the "
            f"{clamp:g} V clamp: the pendulum falls or the arm runs away before the loop "
            "settles. If the slowest poles are slow (|s| of a few 1/s or less), move them "
            "left; if the output saturates, choose slower poles")
    worst = max(sat)
    if radius < 1.0 and worst > MAX_SATURATION_TIME:
        at = tilts[int(np.argmax(sat))]
        failures.append(
            f"saturation: {worst:.3g} s at the {clamp:g} V clamp from {at:g} rad (at most "
            f"{MAX_SATURATION_TIME:g} s allowed; peak demand {max(peak):.3g} V): the gains are "
            "too large for this tilt; choose slower poles (smaller gains)")
    if fastest > velocity_cutoff:
        failures.append(
            f"bandwidth: the fastest closed-loop pole has |s| = {fastest:.3g} rad/s, beyond "
            f"the {velocity_cutoff:g} rad/s the rig's velocity filter follows (handout "
            "section 2.3): choose slower poles")
    numbers = {"spectral_radius": radius, "fastest_pole": fastest, "tilts": list(tilts),
               "peak_voltage": peak, "saturation_time": sat, "recovered": rec}
    pdict = {k: float(v) for k, v in params.to_dict().items()}
    content = {"student": who, "gains": g, "params": pdict, "rate": rate, "clamp": clamp,
               "delay": delay, "velocity_cutoff": velocity_cutoff}
    result = Approval(
        passed=not failures, failures=tuple(failures), student=who, gains=g, params=pdict,
        rate=rate, clamp=clamp, delay=delay, velocity_cutoff=velocity_cutoff,
        numbers=_finite(numbers),
        approved_by=approved_by if approved_by is not None else _user(),
        approved_at=datetime.now(timezone.utc).isoformat(timespec="seconds"),  # noqa: UP017
        digest=_digest(content))
    if result.passed and write:
        target = Path(folder) if folder is not None else lab.records
        path = _write_record(target, result)
        result = Approval(**{**result.__dict__, "path": path})
    return result


def _finite(numbers: dict[str, Any]) -> dict[str, Any]:
    """JSON-safe numbers: inf (not evaluated) becomes None."""
    def fix(v: Any) -> Any:
        if isinstance(v, list):
            return [fix(x) for x in v]
        if isinstance(v, float) and not math.isfinite(v):
            return None
        return v
    return {k: fix(v) for k, v in numbers.items()}


def _user() -> str:
    try:
        return getpass.getuser()
    except (KeyError, OSError):  # pragma: no cover - no passwd entry in a container
        return "unknown"


def _write_record(folder: Path, result: Approval) -> Path:
    """Write the record as a new file (exclusive create: never an overwrite)."""
    folder.mkdir(parents=True, exist_ok=True)
    stamp = result.approved_at.replace(":", "").replace("-", "").replace("+0000", "Z")
    base = f"{_safe(result.student)}-{stamp}-{result.digest[:12]}"
    text = json.dumps(result.record(), indent=2, sort_keys=True) + "\n"
    for k in range(1, 1000):
        path = folder / (base + (f"-{k}" if k > 1 else "") + ".json")
        try:
            with open(path, "x", encoding="utf-8") as f:
                f.write(text)
            return path
        except FileExistsError:
            continue
    raise OSError(f"{folder}: no free file name for the approval record {base}.json")


def _safe(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in text)[:64]


def _close(a: float, b: float, rtol: float = _RTOL) -> bool:
    return abs(a - b) <= rtol * max(abs(a), abs(b)) + 1e-12


def find_record(student: str, gains: Mapping[str, float], *, rate: float, clamp: float,
                folder: str | os.PathLike | None = None) -> dict[str, Any] | None:
    """The approval record for these gains at this rate and clamp, or None.

    Parameters
    ----------
    student : str
    gains : mapping
        ``Kp1, Kp2`` (V/rad), ``Kd1, Kd2`` (V s/rad).
    rate : float
        The rig's loop rate, Hz.
    clamp : float
        The rig's voltage clamp, V.
    folder : str or path-like, optional
        Default: the lab's records folder.

    Returns
    -------
    dict or None
        The record (with ``"path"`` added); a record whose digest does not match its content
        (edited by hand) never matches.
    """
    g = _gains(gains)
    where = Path(folder) if folder is not None else limits_mod.lab_config().records
    if not where.is_dir():
        return None
    for path in sorted(where.glob(f"{_safe(student)}-*.json"), reverse=True):
        try:
            rec = json.loads(path.read_text(encoding="utf-8"))
            content = {k: rec[k] for k in ("student", "gains", "params", "rate", "clamp",
                                           "delay", "velocity_cutoff")}
        except (OSError, ValueError, KeyError, TypeError):
            continue
        if _digest(content) != rec.get("digest") or rec["student"] != student:
            continue
        if not (_close(rec["rate"], rate) and abs(rec["clamp"] - clamp) <= 1e-3):
            continue
        if all(_close(float(rec["gains"][k]), g[k]) for k in _GAIN_NAMES):
            return {**rec, "path": str(path)}
    return None


def real_rig_verdict(gains: Mapping[str, float], theta2_reference: str, *,
                     student: str | None = None, rate: float = spec.LOOP_RATE) -> str | None:
    """What the real rig would say to ``controller_on()`` with these gains (for the sim rig).

    Parameters
    ----------
    gains : mapping
        ``Kp1, Kp2`` (V/rad), ``Kd1, Kd2`` (V s/rad).
    theta2_reference : {"down", "up"}
    student : str, optional
        Default :func:`student_id`.
    rate : float, optional
        The real rig's loop rate, Hz (default :data:`labkit.rig.spec.LOOP_RATE`).

    Returns
    -------
    str or None
        None when the gains need no approval; else one sentence (accept, with the record, or
        refuse, with what to run). The clamp is the lab's.
    """
    if not needs_approval(gains, theta2_reference):
        return None
    lab = limits_mod.lab_config()
    who = student if student is not None else student_id()[0]
    if not lab.approval_required:
        return f"the real rig would run these gains: approval is off ({lab.source})"
    clamp = lab.limits["voltage_clamp"]
    record = find_record(who, gains, rate=rate, clamp=clamp, folder=lab.records)
    if record is not None:
        return (f"the real rig would run these gains: approval record "
                f"{Path(record['path']).name} ({rate:g} Hz, clamp {clamp:g} V)")
    return (f"the real rig would refuse these gains: no approval record for student {who} at "
            f"{rate:g} Hz and clamp {clamp:g} V; run "
            f"{approve_command(who, gains, rate, clamp)} and show the result to your TA")


def approve_command(student: str, gains: Mapping[str, float], rate: float, clamp: float) -> str:
    """The ``labkit approve`` command line that would approve these gains (for messages)."""
    text = ",".join(f"{k}={float(gains.get(k, 0.0))!r}" for k in _GAIN_NAMES)
    return (f"labkit approve --student {student} --params YOUR_IDENTIFIED.json --gains "
            f"{text} --rate {rate:g} --clamp {clamp:g}")


# ----------------------------------------------------------------------------- command line


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one clear line and exit 2, never a traceback
        self.exit(2, f"{self.prog}: error: {message}\n")


def _parse_gains(text: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for part in text.split(","):
        if not part.strip():
            continue
        key, sep, value = part.partition("=")
        key = key.strip()
        if not sep or key not in _GAIN_NAMES:
            raise argparse.ArgumentTypeError(
                f"--gains must be like Kp1=-2.4,Kp2=31.3,Kd1=-1.0,Kd2=2.75 (names "
                f"{', '.join(_GAIN_NAMES)}), got {text!r}")
        try:
            out[key] = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"--gains: {key} must be a number, got "
                                             f"{value!r}") from None
        if not math.isfinite(out[key]):
            raise argparse.ArgumentTypeError(f"--gains: {key} must be finite, got {value!r}")
    return out


def _parser() -> argparse.ArgumentParser:
    ap = _Parser(
        prog="labkit approve",
        description="Evaluate a PD gain set (handout eq. (17)) on a student's identified model "
        "at the rig's clamp and loop rate, and write an approval record when it passes: the "
        "sampled loop with its delay is stable, the pendulum recovers from the release tilts, "
        "the time at the clamp is short and the poles stay within the rig's bandwidth. The "
        "serial rig runs balancing gains only with such a record. Exit 0: approved; 1: not "
        "approved (the reasons are printed); 2: a usage error.")
    ap.add_argument("--params", required=True, metavar="FILE",
                    help="the identified model: a JSON file with the parameters m1, m2, l1, "
                    "l2, b1, b2, Km, g (SI) at the top level or under 'params' (as "
                    "data/identified_class_rig.json)")
    ap.add_argument("--gains", required=True, type=_parse_gains, metavar="Kp1=..,Kp2=..,...",
                    help="the rig gains: Kp1, Kp2 in V/rad, Kd1, Kd2 in V s/rad (missing: 0)")
    ap.add_argument("--student", default=None,
                    help="whose record (default LABKIT_STUDENT, else JUPYTERHUB_USER)")
    ap.add_argument("--rate", type=float, default=spec.LOOP_RATE,
                    help=f"the rig's loop rate, Hz (default {spec.LOOP_RATE:g})")
    ap.add_argument("--clamp", type=float, default=None,
                    help="the rig's voltage clamp, V (default: the lab's)")
    ap.add_argument("--delay", type=int, default=spec.LOOP_DELAY,
                    help=f"loop delay, samples (default {spec.LOOP_DELAY})")
    ap.add_argument("--by", dest="approved_by", default=None,
                    help="who approves (a TA's name; default the user running this)")
    ap.add_argument("--records", default=None, metavar="FOLDER",
                    help="where the record goes (default: the lab's records folder)")
    ap.add_argument("--dry-run", action="store_true", help="evaluate only; write no record")
    return ap


def _load_params(path: str):
    from ..params import PendulumParams

    p = Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ValueError(f"--params {path}: cannot read it ({exc.strerror or exc})") from None
    except ValueError as exc:
        raise ValueError(f"--params {path}: not valid JSON ({exc})") from None
    if isinstance(doc, dict) and isinstance(doc.get("params"), dict):
        doc = doc["params"]
    if not isinstance(doc, dict):
        raise ValueError(f"--params {path}: expected a JSON object of parameters")
    try:
        return PendulumParams.from_json(json.dumps(doc), source=str(p))
    except (TypeError, ValueError, KeyError) as exc:
        raise ValueError(f"--params {path}: {exc}") from None


def main(argv: list[str] | None = None) -> int:
    """The ``labkit approve`` command line.

    Parameters
    ----------
    argv : list of str, optional
        Arguments after ``approve`` (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 approved (the record's path is printed), 1 not approved (the reasons are printed),
        2 a usage error (one line on stderr).
    """
    ap = _parser()
    args = ap.parse_args(argv)
    try:
        params = _load_params(args.params)
        result = approve(params, args.gains, student=args.student, rate=args.rate,
                         clamp=args.clamp, delay=args.delay, approved_by=args.approved_by,
                         folder=args.records, write=not args.dry_run)
    except (ValueError, OSError) as exc:
        print(f"labkit approve: error: {exc}", file=sys.stderr)
        return 2
    print(result.summary())
    return 0 if result.passed else 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

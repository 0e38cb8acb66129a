"""A student's identified parameters on disk: the results file notebook 01 writes.

Notebook 01 identifies ``m1, b1, Km`` (handout eq. (19), (22)) and ``b2`` from the student's
own recordings and saves them, with the covariance of the joint fit, to
``identified_<id>.json`` in the student's folder (the notebook's working folder); notebooks
02 and 03 load it (:func:`load_for_student`), or fall back to the class rig's shipped
parameters (``data/identified_class_rig.json``) and say so.

The file has the layout of ``data/identified_class_rig.json`` (read by
:func:`labkit.datasets.load_identified`), plus three keys that make it a student's:

===================  ==========================================================================
key                  meaning
===================  ==========================================================================
format               ``"labkit-identified 1"``
student              the normalized student id (:mod:`labkit.identity`)
created              ISO 8601 time stamp (UTC) of the save
params               ``PendulumParams`` fields, SI units (kg, m, N m s/rad, N m/V, m/s^2)
std                  standard error of each identified or measured field, same units
covariance_m1_b1_Km  3x3 covariance of ``(m1, b1, Km)`` (kg, N m s/rad, N m/V)
method, ...          how each value was found; ``pendulum_friction`` (Coulomb torque, N m)
===================  ==========================================================================

Nothing is silently overwritten: :func:`save_identified` keeps a file it would replace as a
numbered backup beside it (``identified_jdoe.1.json``, ``.2``, ...), unless the new content
equals the old one (the time stamp aside). This module does I/O and validation only.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from . import identity
from .datasets import CLASS_RIG, IDENTIFIED_JSON, Identified
from .datasets import load_identified as _load_layout
from .datasets import path as _data_path
from .params import PendulumParams

__all__ = [
    "FORMAT",
    "ResultsError",
    "Saved",
    "results_path",
    "make_document",
    "save_identified",
    "load_identified",
    "load_for_student",
]

#: Value of the ``format`` key.
FORMAT = "labkit-identified 1"
_FIELDS = ("m1", "m2", "l1", "l2", "b1", "b2", "Km", "g")
_STD_REQUIRED = ("m1", "b1", "Km", "b2")


class ResultsError(ValueError):
    """A results file is missing, malformed or someone else's; the message names the file."""

    def _render_traceback_(self) -> list[str]:  # IPython shows this one line, no traceback
        return [f"\x1b[31m{type(self).__name__}\x1b[0m: {self}"]


@dataclass(frozen=True)
class Saved:
    """Where :func:`save_identified` wrote, and where the previous file went.

    Attributes
    ----------
    path : Path
        The results file.
    backup : Path or None
        The numbered copy of the file it replaced (None: there was none, or it was equal).
    """

    path: Path
    backup: Path | None

    def __str__(self) -> str:
        kept = f"; the previous file is kept as {self.backup}" if self.backup else ""
        return f"saved the identified parameters to {self.path}{kept}"


def results_path(student: str, folder: str | os.PathLike | None = None) -> Path:
    """``folder/identified_<id>.json`` (default folder: the working folder, the student's).

    Raises
    ------
    labkit.identity.IdentityError
        ``student`` is not a valid id.
    """
    sid = identity.normalize_id(student)
    return Path(folder if folder is not None else Path.cwd()) / f"identified_{sid}.json"


def _finite(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ResultsError(f"{what} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ResultsError(f"{what} must be finite, got {value!r}")
    return value


def make_document(student: str, arm: Any, swing: Any, *, l1: float, pendulum_length: float,
                  pendulum_mass: float, recordings: Mapping[str, Any] | None = None) -> dict:
    """The results document of one student's identification (no file written).

    The same values, in the same layout, as :func:`labkit.datasets.identify_class_rig` gives
    for the class rig: ``m1, b1, Km`` from :func:`labkit.fitting.identify_arm` (handout
    eq. (19), (22)); ``m2, l2`` a uniform rod's equivalent point mass (3/4 of the weighed mass
    at 2/3 of the length); ``b2`` the viscous part of the best-supported friction model of
    :func:`labkit.fitting.identify_pendulum_damping`; ruler (1 mm) and scale (0.1 g) rounding
    as the standard errors of the measured lengths and masses.

    Parameters
    ----------
    student : str
        The student id (normalized here).
    arm : labkit.fitting.ArmIdentification
        ``identify_arm``'s result (``m1``, ``b1``, ``Km`` as ufloats, ``covariance``).
    swing : labkit.fitting.PendulumDamping
        ``identify_pendulum_damping``'s result.
    l1, pendulum_length, pendulum_mass : float
        The rig's measurements (m, m, kg).
    recordings : mapping, optional
        What the values were identified from (stored under ``recordings``), e.g. rig and
        seeds.

    Returns
    -------
    dict
        Ready for :func:`save_identified`.
    """
    sid = identity.normalize_id(student)
    m2, l2 = 0.75 * pendulum_mass, 2.0 / 3.0 * pendulum_length
    b2 = swing.best_b2
    ruler, scale = 1e-3 / math.sqrt(12.0), 1e-4 / math.sqrt(12.0)
    doc = {
        "format": FORMAT,
        "student": sid,
        "description": f"point-mass parameters of student {sid!r}'s rig, identified from "
        "their own recordings (labkit notebook 01)",
        "params": {"m1": arm.m1.n, "m2": m2, "l1": l1, "l2": l2, "b1": arm.b1.n, "b2": b2.n,
                   "Km": arm.Km.n, "g": PendulumParams.g},
        "std": {"m1": arm.m1.s, "b1": arm.b1.s, "Km": arm.Km.s, "b2": b2.s, "l1": ruler,
                "m2": 0.75 * scale, "l2": 2.0 / 3.0 * ruler},
        "covariance_m1_b1_Km": np.asarray(arm.covariance, dtype=float).tolist(),
        "method": {
            "m1_b1_Km": "labkit.fitting.identify_arm (viscous damping), handout eq. (19), (22)",
            "m2_l2": "uniform rod: 3/4 of the pendulum mass at 2/3 of its length",
            "b2": "labkit.fitting.identify_pendulum_damping, viscous part of the "
            "best-supported friction model",
        },
        "pendulum_friction": {
            "best_model": swing.friction.best,
            "coulomb_torque": swing.best_coulomb_torque.n,
            "coulomb_torque_std": swing.best_coulomb_torque.s,
            "omega0": swing.omega0.n,
            "omega0_std": swing.omega0.s,
        },
    }
    if recordings is not None:
        doc["recordings"] = dict(recordings)
    _validate(doc, "the results document")
    return doc


def _validate(doc: Any, where: str) -> None:
    """Raise ResultsError naming ``where`` and the key when ``doc`` is not a results file."""
    if not isinstance(doc, dict):
        raise ResultsError(f"{where}: not a results file (a JSON object is expected)")
    if doc.get("format") != FORMAT:
        raise ResultsError(f"{where}: 'format' must be {FORMAT!r}, got {doc.get('format')!r} "
                           "(not a labkit results file)")
    try:
        sid = identity.normalize_id(doc.get("student"), where=f"{where}: 'student'")
    except identity.IdentityError as exc:
        raise ResultsError(str(exc)) from None
    if sid != doc["student"]:
        raise ResultsError(f"{where}: 'student' must be the normalized id {sid!r}, got "
                           f"{doc['student']!r}")
    for key in ("params", "std"):
        if not isinstance(doc.get(key), dict):
            raise ResultsError(f"{where}: {key!r} must be an object of numbers")
    for name in _FIELDS:
        if name not in doc["params"]:
            raise ResultsError(f"{where}: params.{name} is missing")
        if _finite(doc["params"][name], f"{where}: params.{name}") <= 0:
            raise ResultsError(f"{where}: params.{name} must be > 0, got {doc['params'][name]!r}")
    for name in _STD_REQUIRED:
        if name not in doc["std"]:
            raise ResultsError(f"{where}: std.{name} (standard error) is missing")
    for name, value in doc["std"].items():
        if _finite(value, f"{where}: std.{name}") < 0:
            raise ResultsError(f"{where}: std.{name} must be >= 0, got {value!r}")
    try:
        cov = np.array(doc.get("covariance_m1_b1_Km"), dtype=float)
    except (TypeError, ValueError):
        cov = np.zeros(0)
    if cov.shape != (3, 3) or not np.all(np.isfinite(cov)):
        raise ResultsError(f"{where}: covariance_m1_b1_Km must be a 3x3 matrix of finite "
                           "numbers")
    scale = max(float(np.abs(cov).max()), 1e-300)
    if not np.allclose(cov, cov.T, rtol=1e-6, atol=1e-12 * scale):
        raise ResultsError(f"{where}: covariance_m1_b1_Km is not symmetric")
    if np.linalg.eigvalsh(cov).min() < -1e-9 * scale:
        raise ResultsError(f"{where}: covariance_m1_b1_Km is not positive semi-definite")


def _same(a: dict, b: dict) -> bool:
    strip = lambda d: {k: v for k, v in d.items() if k != "created"}  # noqa: E731
    return strip(a) == strip(b)


def _write_atomic(path: Path, text: str) -> None:
    with tempfile.NamedTemporaryFile("w", dir=path.parent, prefix=f".{path.name}.",
                                     suffix=".tmp", delete=False, encoding="utf-8") as fh:
        fh.write(text)
    Path(fh.name).replace(path)


def _backup(path: Path) -> Path:
    data = path.read_bytes()
    for n in range(1, 10000):
        candidate = path.with_name(f"{path.stem}.{n}{path.suffix}")
        try:
            with open(candidate, "xb") as fh:  # exclusive: never over an earlier backup
                fh.write(data)
            return candidate
        except FileExistsError:
            continue
    raise ResultsError(f"{path}: no free backup name ({path.stem}.N{path.suffix} all taken)")


def save_identified(doc: dict, path: str | os.PathLike | None = None, *,
                    folder: str | os.PathLike | None = None) -> Saved:
    """Write a results document; an existing different file is kept as a numbered backup.

    Parameters
    ----------
    doc : dict
        From :func:`make_document` (validated again here).
    path : path-like, optional
        The file; default :func:`results_path` of the document's student in ``folder``.
    folder : path-like, optional
        The student's folder (default the working folder).

    Returns
    -------
    Saved
        The path written and the backup made (if any); ``str()`` of it is one line to print.

    Raises
    ------
    ResultsError
        The document is not valid, or the existing file belongs to another student.
    """
    _validate(doc, "the results document")
    target = Path(path) if path is not None else results_path(doc["student"], folder)
    doc = {**doc, "created": datetime.now(timezone.utc).isoformat(timespec="seconds")}  # noqa: UP017
    backup = None
    if target.exists():
        try:
            old = json.loads(target.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            old = None
        if isinstance(old, dict) and old.get("student") not in (None, doc["student"]):
            raise ResultsError(f"{target}: holds student {old.get('student')!r}'s results, "
                               f"not {doc['student']!r}'s; save to another file")
        if isinstance(old, dict) and _same(old, doc):
            return Saved(target, None)
        backup = _backup(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    _write_atomic(target, json.dumps(doc, indent=2) + "\n")
    return Saved(target, backup)


def load_identified(path: str | os.PathLike, *, student: str | None = None) -> Identified:
    """Read a student's results file.

    Parameters
    ----------
    path : path-like
        The file.
    student : str, optional
        Refuse a file of another student.

    Returns
    -------
    labkit.datasets.Identified
        ``params``, ``std``, ``covariance``, and the other keys in ``info`` (``student``,
        ``created``, ``pendulum_friction``, ...).

    Raises
    ------
    ResultsError
        Missing file, not JSON, not of this layout (names the key), another student's.
    """
    p = Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ResultsError(f"{p}: no results file; run notebook 01 (live) to make it") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ResultsError(f"{p}: not a readable JSON results file ({exc})") from None
    _validate(doc, str(p))
    if student is not None and doc["student"] != identity.normalize_id(student):
        raise ResultsError(f"{p}: holds student {doc['student']!r}'s results, not "
                           f"{identity.normalize_id(student)!r}'s")
    try:
        return _load_layout(p)
    except ValueError as exc:
        raise ResultsError(str(exc)) from None


def load_for_student(student: str, folder: str | os.PathLike | None = None
                     ) -> tuple[Identified, str]:
    """The parameters notebooks 02 and 03 work with, and one line saying where they are from.

    Parameters
    ----------
    student : str
        The student id; :data:`labkit.datasets.CLASS_RIG` gives the shipped class-rig file.
    folder : path-like, optional
        The student's folder (default the working folder).

    Returns
    -------
    (Identified, str)
        The student's own results when their file exists, else the class rig's shipped
        parameters (the message says so, and how to make one's own).

    Raises
    ------
    ResultsError
        The student's file exists but is broken or someone else's (never a silent fallback).
    """
    sid = identity.normalize_id(student)
    shipped = _data_path(IDENTIFIED_JSON)
    if sid == CLASS_RIG:
        return _load_layout(shipped), f"the class rig's identified parameters ({shipped.name})"
    p = results_path(sid, folder)
    if p.exists():
        ident = load_identified(p, student=sid)
        return ident, (f"your own identified parameters ({p.name}, saved "
                       f"{ident.info.get('created', 'at an unknown time')})")
    return _load_layout(shipped), (
        f"no results file {p.name} here (notebook 01 in live mode writes it): using the class "
        f"rig's identified parameters ({shipped.name}) instead, not your own rig's")

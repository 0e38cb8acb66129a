"""The recording format: one CSV file per experiment run, with a metadata header.

A *recording* is what the rig (simulated or real) produces and what the fitting code reads:
time series of the arm angle ``theta1``, the pendulum angle ``theta2``, their rates and the
computer output ``u``, plus the settings of the run (gains, added mass, sample rate, ...). The
file format below is the course's contract: a TA can write such a file by hand, from a
spreadsheet or from other software, and labkit will read it (or say exactly what is wrong).

Example file
------------
::

    # format: labkit-recording 1
    # experiment: arm_oscillation
    # rate: 500.0 Hz
    # pendulum: false
    # source: sim rig, Kp1 sweep, notebook 1
    # controller: on
    # Kp1: 2.0 V/rad
    # Kd1: 0.0 V s/rad
    # m0: 0.05 kg
    # r0: 0.085 m
    # rig: sim:class-2026
    # created: 2026-09-14T10:31:07+00:00
    # labkit_version: 0.1.0
    # trial: 3
    # rows: 3
    t,theta1,theta1_dot,u
    0.0,0.7853981633974483,0.0,-1.5707963267948966
    0.002,0.785321,-0.0772,-1.570642
    0.004,0.785090,-0.1543,-1.570180

Rules
-----
1. Lines before the column header are metadata lines ``# key: value``. Keys are identifiers
   (letters, digits, ``_``); each key appears at most once. Blank lines and lines holding only
   ``#`` are ignored. Numeric values carry their unit after the number (``# m0: 0.05 kg``); the
   unit must be the SI unit listed below (``50 g`` is refused with "m0 must be in kg").
   Booleans are ``true``/``false`` (also ``yes``/``no``, ``1``/``0``; ``on``/``off`` for
   ``controller``).
2. The first other line is the header: comma-separated column names, in any order:
   ``t`` (s), ``theta1`` (rad), ``theta2`` (rad), ``theta1_dot`` (rad/s), ``theta2_dot``
   (rad/s), ``u`` (V, the computer output; motor torque is ``Km * u``). With the pendulum
   removed (``pendulum: false``) the ``theta2`` columns are absent; with it attached they are
   required. The double pendulum (metadata ``links: 2``, the handout's section 4: a second
   link on the first) adds ``theta3`` (rad, the second link's angle relative to the first,
   ``0`` with the links in line) and ``theta3_dot`` (rad/s); they are required exactly when
   ``links: 2`` is present, and its canonical order is ``t, theta1, theta2, theta3,
   theta1_dot, theta2_dot, theta3_dot, u`` (:data:`DOUBLE_COLUMNS`). A file without
   ``links`` (or with ``links: 1``) is a single-pendulum file as before. No other columns are
   allowed. Angles follow the handout (eq. (3)): ``theta2 = 0``
   hanging down, ``pi`` upright.
3. Then one row per sample: decimal numbers (``1.5``, ``-2e-3``), all finite, ``t`` strictly
   increasing; at least 2 rows. Blank lines are ignored. Lines end with ``\\n`` or
   ``\\r\\n`` (a file whose lines end in ``\\r`` alone is refused as such); labkit ends
   every line with one, a hand-written file may omit the last. The file is UTF-8 text (a
   leading byte-order mark is ignored); a spreadsheet workbook (``.xlsx``, ``.xls``) or UTF-16
   text is refused with a message that says what it is.
   The time stamps must agree with ``rate``: at least half of the steps of ``t``, or their
   mean, within 5 % (:data:`RATE_TOLERANCE`) of ``1 / rate``. Jitter, rounded time stamps
   and a few lost frames pass; a wrong rate does not, and the message names the rate, the
   measured step and the likely slip (``t`` in ms, ``rate`` in kHz, one sample in k kept).
4. Two keys describe the file rather than the run and are not part of ``Recording.meta``:
   ``format`` (``labkit-recording 1``; optional, checked if present) and ``rows`` (optional;
   labkit writes it, and a file with fewer data rows than it declares is reported as
   truncated).
5. Truncated files. A recording being written by :class:`RecordingWriter` carries
   ``incomplete: true`` (and no ``rows``) until it is closed cleanly, so a crash leaves a
   valid partial recording. If a file written by labkit is cut in the middle of a line, or
   has fewer rows than ``rows`` says, :func:`load_recording` refuses it, naming the line,
   and ``load_recording(path, allow_incomplete=True)`` returns the complete rows with
   ``meta["incomplete"] = True``.
6. Limits, so that no file or value asks for something absurd: a metadata line holds at most
   1 MiB, a text value at most :data:`TEXT_MAX` characters, a whole number is below
   :data:`INT_MAX` (``2**128``, the range of ``numpy.random.SeedSequence().entropy``), and
   ``rate``, ``m0``, ``r0``, ``l1`` are at most :data:`META_MAX` (1 MHz, 10 kg, 10 m: larger
   values are unit slips, and the message says which).

The file opens in a spreadsheet (the metadata lands in column A) and in pandas:
``pandas.read_csv(path, comment="#")``.

Metadata keys
-------------
Required: ``experiment``, ``rate``, ``pendulum``, ``source``. Everything else is optional.

================  ===========  =============================================================
key               unit / type  meaning
================  ===========  =============================================================
experiment        text         one of ``arm_oscillation``, ``free_swing``, ``free_response``,
                               ``closed_loop``, ``open_loop``, ``other``
rate              Hz           sample rate (> 0, <= 1e6) of the steps of ``t``
pendulum          bool         pendulum attached (theta2 columns present)
source            text         how the recording was made (free text, non-empty)
Kp1, Kp2          V/rad        proportional gains of the rig PD law, handout eq. (17)
Kd1, Kd2          V s/rad      derivative gains of handout eq. (17)
links             int          ``1`` or ``2``: links of the pendulum; ``2`` (the double
                               pendulum, needs ``pendulum: true``) adds the ``theta3``
                               columns; absent means 1
Kp3, Kd3          V/rad,       gains on ``theta3`` and ``theta3_dot`` of the double's
                  V s/rad      six-state law ``u = -K (x - x_ref)`` (only with ``links: 2``)
reference         text         equilibrium the double's law is measured from, one of
                               ``down-down``, ``up-up``, ``up-down``, ``down-up`` (only
                               with ``links: 2``)
theta2_reference  text         ``down`` or ``up``: equilibrium the PD law's theta2 is
                               measured from
controller        on/off       whether the PD law was running
m0                kg           added mass on the arm (handout eq. (22)), 0 to 10
r0                m            radius at which m0 sits, 0 to 10
l1                m            arm length (> 0, <= 10)
rig               text         ``kind:id``, e.g. ``sim:class-2026``, ``serial:/dev/ttyACM0``
created           text         ISO 8601 time stamp, e.g. ``2026-09-14T10:31:07+00:00``
labkit_version    text         labkit version that wrote the file
trial             int          trial number (0 <= trial < 2**128)
incomplete        bool         a partial recording (e.g. the rig disconnected)
frames_lost       int          samples lost in transmission (0 to 2**128 - 1)
notes             text         free text
seed              int          random seed of a simulated run (0 to 2**128 - 1)
================  ===========  =============================================================

Any other key is kept as text (forward compatible). Text values are single lines; leading
and trailing spaces and trailing commas are dropped (a spreadsheet pads short rows with
commas), also from values given in Python.

Functions
---------
:func:`load_recording`, :func:`save_recording`, :func:`parse_recording`,
:func:`format_recording`, :func:`list_recordings`, :func:`make_meta` and the
:class:`RecordingWriter` that appends samples as they arrive (used by the serial rig), and
:func:`import_free_swing_txt`, the importer of a real free-swing text file (one angle per
line). This module does I/O and validation only, no numerics.

Reading and writing: :func:`load_recording` streams the file through pandas' C reader (about
as fast as ``pandas.read_csv``, memory about that of the result); rows with anything but the
characters labkit writes go through a line-by-line pass that names the line and what is
wrong, with the same values. :func:`save_recording` never replaces a file unless asked, and
then never a read-only file or a symbolic link; a failed write (a full disk) names the file and
leaves an old one as it was. labkit reads back everything it writes (a property test holds it
to that over the whole range of every field).
"""

from __future__ import annotations

import array
import csv
import errno
import io
import math
import os
import re
import stat
import tempfile
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from numbers import Integral, Real
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

__all__ = [
    "COLUMNS",
    "DOUBLE_COLUMNS",
    "DOUBLE_GAIN_NAMES",
    "DOUBLE_REFERENCES",
    "EXPERIMENTS",
    "FORMAT_ID",
    "FREE_SWING_TXT_HEADER",
    "FREE_SWING_TXT_MAX_ANGLE",
    "FREE_SWING_TXT_MAX_BYTES",
    "FREE_SWING_TXT_MAX_DURATION",
    "GAIN_NAMES",
    "INT_MAX",
    "META_MAX",
    "META_UNITS",
    "RATE_TOLERANCE",
    "REQUIRED_META",
    "Recording",
    "RecordingError",
    "RecordingTypeError",
    "RecordingWriter",
    "SYNC_INTERVAL_MAX",
    "TEXT_MAX",
    "columns_for",
    "format_recording",
    "import_free_swing_txt",
    "list_recordings",
    "load_recording",
    "make_meta",
    "parse_recording",
    "save_recording",
]

#: All columns in their canonical order, with their SI units.
COLUMNS: dict[str, str] = {
    "t": "s",
    "theta1": "rad",
    "theta2": "rad",
    "theta1_dot": "rad/s",
    "theta2_dot": "rad/s",
    "u": "V",
}
_NO_PENDULUM = ("t", "theta1", "theta1_dot", "u")

#: The columns of a double-pendulum recording (``links: 2``) in their canonical order, with
#: their SI units (``theta3``: the second link's angle relative to the first).
DOUBLE_COLUMNS: dict[str, str] = {
    "t": "s",
    "theta1": "rad",
    "theta2": "rad",
    "theta3": "rad",
    "theta1_dot": "rad/s",
    "theta2_dot": "rad/s",
    "theta3_dot": "rad/s",
    "u": "V",
}

#: Allowed values of ``meta["experiment"]``.
EXPERIMENTS: tuple[str, ...] = (
    "arm_oscillation",
    "free_swing",
    "free_response",
    "closed_loop",
    "open_loop",
    "other",
)

#: Unit that each numeric metadata value carries on disk (SI; in memory a plain float).
META_UNITS: dict[str, str] = {
    "Kp1": "V/rad",
    "Kp2": "V/rad",
    "Kd1": "V s/rad",
    "Kd2": "V s/rad",
    "Kp3": "V/rad",
    "Kd3": "V s/rad",
    "m0": "kg",
    "r0": "m",
    "l1": "m",
    "rate": "Hz",
}

#: The gains of the rig's PD law, handout eq. (17), in the order of the state they multiply;
#: their units are in :data:`META_UNITS`.
GAIN_NAMES: tuple[str, ...] = ("Kp1", "Kp2", "Kd1", "Kd2")

#: The six gains of the double pendulum's state-feedback law (``links: 2``), in the order of
#: the state ``[theta1, theta2, theta3, theta1_dot, theta2_dot, theta3_dot]`` they multiply;
#: units in :data:`META_UNITS` (V/rad, V s/rad).
DOUBLE_GAIN_NAMES: tuple[str, ...] = ("Kp1", "Kp2", "Kp3", "Kd1", "Kd2", "Kd3")

#: Allowed values of ``meta["reference"]``: the double pendulum's equilibria (first word the
#: first link, second word the second link; those of :mod:`labkit.systems.double`).
DOUBLE_REFERENCES: tuple[str, ...] = ("down-down", "up-up", "up-down", "down-up")

# keys that only a double-pendulum recording (links: 2) may carry
_DOUBLE_ONLY = ("Kp3", "Kd3", "reference")

#: Keys every recording must have.
REQUIRED_META: tuple[str, ...] = ("experiment", "rate", "pendulum", "source")

# kind of every known key; the order is the order keys are written in
_KINDS: dict[str, str] = {
    "experiment": "experiment",
    "rate": "float",
    "pendulum": "bool",
    "links": "links",
    "source": "str",
    "controller": "onoff",
    "Kp1": "float",
    "Kp2": "float",
    "Kp3": "float",
    "Kd1": "float",
    "Kd2": "float",
    "Kd3": "float",
    "reference": "reference2",
    "theta2_reference": "reference",
    "m0": "float",
    "r0": "float",
    "l1": "float",
    "rig": "rig",
    "created": "created",
    "labkit_version": "str",
    "trial": "int",
    "seed": "int",
    "incomplete": "bool",
    "frames_lost": "int",
    "notes": "str",
}
_FLOAT_RANGE = {"m0": ">= 0", "r0": ">= 0", "l1": "> 0", "rate": "> 0"}
#: Upper bounds of the numeric metadata (SI), with what a larger value most likely is. A
#: benchtop rig's loop runs at a few kHz at most, and its masses and lengths are those of a
#: bench, not of a building.
META_MAX: dict[str, float] = {"rate": 1e6, "m0": 10.0, "r0": 10.0, "l1": 10.0}
_TOO_LARGE = {
    "rate": "a sample rate above 1 MHz is beyond any rig's loop",
    "m0": "a mass in g instead of kg? (50 g = 0.05 kg)",
    "r0": "a length in mm or cm instead of m? (85 mm = 0.085 m)",
    "l1": "a length in mm or cm instead of m? (85 mm = 0.085 m)",
}
#: Whole-number metadata (``trial``, ``seed``, ``frames_lost``) are ``0 <= value < INT_MAX``
#: (2**128: the range of ``numpy.random.SeedSequence().entropy``).
INT_MAX = 2**128
#: Longest ``sync_interval`` of a :class:`RecordingWriter`, s.
SYNC_INTERVAL_MAX = 3600.0
#: Longest text value of the metadata, characters.
TEXT_MAX = 100_000
_NONEMPTY_STR = {"source", "labkit_version"}
# keys that describe the file, not the run: handled by the reader/writer, never in meta
_FILE_KEYS = ("format", "rows")
FORMAT_ID = "labkit-recording 1"
_KEY_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_TRAILING = re.compile(r"[\s,]+\Z")  # spreadsheets pad short rows with commas
_RIG_RE = re.compile(r"[A-Za-z][A-Za-z0-9_-]*:\S.*\Z")


class RecordingError(ValueError):
    """A recording (file or in-memory) is not valid.

    The message names the file (if any), the line (if any) and what is wrong.

    Attributes
    ----------
    path : str or None
        The file the error is about, or ``None`` for an in-memory :class:`Recording`.
    line : int or None
        1-based line number in the file, if the error is about one line.
    """

    def __init__(self, message: str, *, path: str | None = None, line: int | None = None):
        self.path = path
        self.line = line
        where = ""
        if path is not None:
            where = f"{path}: " if line is None else f"{path}: line {line}: "
        super().__init__(where + message)


class RecordingTypeError(RecordingError, TypeError):
    """An argument of the wrong type: a :class:`RecordingError` that is also a TypeError."""


def _flag(name: str, value: Any) -> bool:
    """``value`` as a bool; RecordingTypeError unless it is one (``"no"`` is not False)."""
    if isinstance(value, bool | np.bool_):
        return bool(value)
    raise RecordingTypeError(f"{name} must be True or False, got {value!r}")


def _as_path(value: Any, what: str) -> Path:
    """``value`` as a Path; RecordingTypeError/RecordingError naming ``what`` otherwise."""
    if not isinstance(value, str | os.PathLike):
        raise RecordingTypeError(
            f"{what} must be a file name (str or path-like), got {type(value).__name__}")
    try:
        path = Path(value)
    except TypeError as exc:  # a PathLike giving bytes
        raise RecordingTypeError(f"{what} must be a file name (str or path-like): {exc}") from None
    if "\x00" in str(path):
        raise RecordingError(f"{what} {str(path)!r} is not a valid file name (it holds NUL)")
    return path


def columns_for(pendulum: bool, links: int = 1) -> tuple[str, ...]:
    """Columns of a recording, in canonical order.

    Parameters
    ----------
    pendulum : bool
        Whether the pendulum is attached.
    links : int, optional
        Links of the pendulum (metadata ``links``): 1 (default) or 2, the double pendulum,
        which needs ``pendulum=True``.

    Returns
    -------
    tuple of str
        ``("t", "theta1", "theta2", "theta1_dot", "theta2_dot", "u")`` with the pendulum,
        ``("t", "theta1", "theta1_dot", "u")`` without, and with ``links=2``
        ``("t", "theta1", "theta2", "theta3", "theta1_dot", "theta2_dot", "theta3_dot",
        "u")``. Units in :data:`COLUMNS` and :data:`DOUBLE_COLUMNS`.

    Raises
    ------
    RecordingError
        ``links`` is not 1 or 2, or 2 with ``pendulum=False`` (RecordingTypeError for a
        ``pendulum`` that is not a bool or ``links`` that is not an int).
    """
    attached = _flag("pendulum", pendulum)
    if isinstance(links, bool) or not isinstance(links, Integral):
        raise RecordingTypeError(f"links must be 1 or 2 (an int), got {links!r}")
    if links not in (1, 2):
        raise RecordingError(f"links must be 1 or 2 (links of the pendulum), got {links!r}")
    if links == 2:
        if not attached:
            raise RecordingError(_NO_LINKS)
        return tuple(DOUBLE_COLUMNS)
    return tuple(COLUMNS) if attached else _NO_PENDULUM


_NO_LINKS = ("metadata links is 2 (the double pendulum) but pendulum is false: a double "
             "pendulum is attached (pendulum: true), or links must go")


def _meta_columns(meta: Mapping[str, Any]) -> tuple[str, ...]:
    """Columns of a recording with the normalized metadata ``meta``."""
    return columns_for(meta["pendulum"], meta.get("links", 1))


# ----------------------------------------------------------------------------- metadata values


def _bad(key: str, expected: str, value: Any) -> str:
    return f"metadata {key} must be {expected}, got {value!r}"


def _check_text(key: str, value: Any) -> str:
    if not isinstance(value, str):
        raise RecordingError(_bad(key, "text (str)", value))
    if len(value) > TEXT_MAX:
        raise RecordingError(
            f"metadata {key} is {len(value)} characters long; text values hold at most "
            f"{TEXT_MAX} (put long notes in a file beside the recording)"
        )
    if "\n" in value or "\r" in value:
        raise RecordingError(f"metadata {key} must be a single line of text, got {value!r}")
    try:
        value.encode("utf-8")
    except UnicodeEncodeError as exc:
        raise RecordingError(
            f"metadata {key} holds {value[exc.start]!r} at position {exc.start}, a lone "
            "surrogate that UTF-8 cannot encode (text decoded with errors='surrogateescape'?"
            "): the file could not be written; remove or replace it"
        ) from None
    return _TRAILING.sub("", value).strip()


def _normalize_value(key: str, value: Any) -> Any:
    """In-memory value of metadata ``key`` in its canonical Python type (raises RecordingError)."""
    kind = _KINDS.get(key, "str")
    if kind == "float":
        unit = META_UNITS[key]
        if isinstance(value, bool) or not isinstance(value, Real):
            raise RecordingError(_bad(key, f"a real number in {unit}", value))
        try:
            value = float(value)
        except (OverflowError, ValueError, TypeError):  # e.g. an int of 400 digits
            value = math.inf
        if not math.isfinite(value):
            raise RecordingError(_bad(key, f"a finite number in {unit}", value))
        rule = _FLOAT_RANGE.get(key)
        if (rule == ">= 0" and value < 0) or (rule == "> 0" and value <= 0):
            raise RecordingError(f"metadata {key} must be {rule} {unit}, got {value!r}")
        if key in META_MAX and value > META_MAX[key]:
            raise RecordingError(
                f"metadata {key} must be at most {META_MAX[key]:g} {unit}, got {value!r} "
                f"{unit}: {_TOO_LARGE[key]}"
            )
        return value
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, Integral):
            raise RecordingError(_bad(key, "a whole number (int)", value))
        value = int(value)
        if value < 0:
            raise RecordingError(f"metadata {key} must be >= 0, got {value!r}")
        if value >= INT_MAX:
            raise RecordingError(
                f"metadata {key} must be below 2**128 ({len(str(INT_MAX))} digits), got a "
                f"number of {len(str(value))} digits"
            )
        return value
    if kind == "links":
        if isinstance(value, bool) or not isinstance(value, Integral) or value not in (1, 2):
            raise RecordingError(_bad(
                key, "1 or 2 (an int: links of the pendulum; 2 is the double pendulum, "
                "with theta3 columns)", value))
        return int(value)
    if kind in ("bool", "onoff"):
        if isinstance(value, bool | np.bool_):
            return bool(value)
        if kind == "onoff" and isinstance(value, str) and value.strip().lower() in ("on", "off"):
            return value.strip().lower() == "on"
        expected = "True or False" + (' (or "on"/"off")' if kind == "onoff" else "")
        raise RecordingError(_bad(key, expected, value))
    if kind == "created" and isinstance(value, datetime):
        return value.isoformat()
    text = _check_text(key, value)
    if kind == "experiment" and text not in EXPERIMENTS:
        raise RecordingError(_bad(key, "one of " + ", ".join(EXPERIMENTS), text))
    if kind == "reference" and text not in ("down", "up"):
        raise RecordingError(_bad(key, '"down" or "up"', text))
    if kind == "reference2" and text not in DOUBLE_REFERENCES:
        raise RecordingError(_bad(
            key, "one of " + ", ".join(DOUBLE_REFERENCES) + " (the double pendulum's "
            "equilibria: first link, second link)", text))
    if kind == "rig" and not _RIG_RE.match(text):
        raise RecordingError(
            _bad(key, 'of the form "kind:id", e.g. "sim:class-2026" or "serial:/dev/ttyACM0"', text)
        )
    if kind == "created":
        try:
            datetime.fromisoformat(text)
        except ValueError:
            raise RecordingError(
                _bad(key, "an ISO 8601 time stamp like 2026-09-14T10:31:07+00:00", text)
            ) from None
    if key in _NONEMPTY_STR and not text:
        raise RecordingError(f"metadata {key} must not be empty")
    return text


def _normalize_meta(meta: Any) -> dict[str, Any]:
    """Validated copy of a metadata mapping (raises RecordingError naming the key)."""
    if not isinstance(meta, dict):
        raise RecordingError(f"meta must be a dict, got {type(meta).__name__}")
    out: dict[str, Any] = {}
    for key, value in meta.items():
        if not isinstance(key, str) or not _KEY_RE.match(key):
            raise RecordingError(
                f"metadata key {key!r} is not valid: use letters, digits and _ "
                "(not starting with a digit)"
            )
        if key in _FILE_KEYS:
            raise RecordingError(
                f"metadata key {key!r} is reserved for the file format (labkit writes it)"
            )
        out[key] = _normalize_value(key, value)
    missing = [k for k in REQUIRED_META if k not in out]
    if missing:
        raise RecordingError(
            "metadata is missing required key(s) " + ", ".join(missing)
            + f" (every recording needs {', '.join(REQUIRED_META)})"
        )
    if out.get("links", 1) == 2:
        if not out["pendulum"]:
            raise RecordingError(_NO_LINKS)
    else:
        only = [k for k in _DOUBLE_ONLY if k in out]
        if only:
            raise RecordingError(
                f"metadata {', '.join(only)} belong(s) to the double pendulum's six-state law "
                "and need links: 2 (with theta3 and theta3_dot columns); this recording has "
                f"links: {out.get('links', 1)}"
                + ("" if "links" in out else " (no links key)")
            )
    return out


# ------------------------------------------------------------------------------------ frame


def _first_bad_row(frame_values: np.ndarray, names: tuple[str, ...]) -> str | None:
    """Describe the first non-finite cell or non-increasing time, or None if all is well.

    Returns ``"<row>|<message>"`` so callers can map the 0-based row to a line number.
    """
    finite = np.isfinite(frame_values)
    if not finite.all():
        row, col = np.argwhere(~finite)[0]
        value = float(frame_values[row, col])
        return f"{row}|{names[col]} is {value!r}; all values must be finite"
    t = frame_values[:, names.index("t")]
    steps = np.diff(t)
    if not (steps > 0).all():
        row = int(np.argmax(~(steps > 0))) + 1
        return (
            f"{row}|time must strictly increase, but t = {float(t[row])!r} s follows "
            f"t = {float(t[row - 1])!r} s"
        )
    return None


def _check_columns(cols: list[Any], pendulum: bool, links: int = 1) -> None:
    """Raise RecordingError unless ``cols`` are exactly the columns for ``pendulum``, ``links``."""
    names = columns_for(pendulum, links)
    dup = sorted({str(c) for c in cols if cols.count(c) > 1})
    if dup:
        raise RecordingError("duplicate column(s) " + ", ".join(dup))
    missing = [c for c in names if c not in cols]
    unknown = [c for c in cols if c not in names]
    if missing or unknown:
        parts = []
        if missing:
            parts.append("missing column(s) " + ", ".join(missing))
        if unknown:
            parts.append("unknown column(s) " + ", ".join(map(repr, unknown)))
        state = "attached" if pendulum else "removed (pendulum: false)"
        if links == 2:
            state = "a double pendulum (links: 2)"
        elif pendulum and any(c in ("theta3", "theta3_dot") for c in unknown):
            state += (" and no links: 2 (theta3 columns are a double pendulum's: add the "
                      "metadata line '# links: 2')")
        raise RecordingError(
            "; ".join(parts) + f"; with the pendulum {state} the columns are "
            + ", ".join(names)
        )


#: Largest relative difference between the step of the time stamps and ``1 / rate`` that is
#: taken for jitter (or rounded time stamps); see :func:`_check_timing`.
RATE_TOLERANCE = 0.05
_UNIT_SLIPS = (  # (steps / nominal step, what it suggests)
    (1e3, "t looks like it is in milliseconds: t must be in s (divide it by 1000)"),
    (1e6, "t looks like it is in microseconds: t must be in s (divide it by 1e6)"),
    (1e9, "t looks like it is in nanoseconds (numpy datetime64/timedelta64 values read as "
          "numbers?): t must be in s (divide it by 1e9)"),
    (1e-3, "rate looks like it is in kHz: rate must be in Hz (multiply it by 1000)"),
    (60.0, "t looks like it is in minutes: t must be in s (multiply it by 60)"),
)


def _check_timing(t: np.ndarray, rate: float) -> None:
    """Raise RecordingError unless the time stamps ``t`` (s) are ``1 / rate`` apart.

    They agree when at least half of the steps, or their mean (frames lost make it longer,
    rounded time stamps do not move it), are within :data:`RATE_TOLERANCE` of ``1 / rate``:
    jitter, rounding and a few lost frames pass, a wrong rate or unit does not.
    """
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        steps = np.diff(t)
        off = np.abs(steps * rate - 1.0)
        mean = (float(t[-1]) - float(t[0])) / (len(t) - 1)
        if (2 * np.count_nonzero(off <= RATE_TOLERANCE) >= len(steps)
                or abs(mean * rate - 1.0) <= RATE_TOLERANCE):
            return
        median = float(np.median(steps))
        ratio = median * rate
        measured = 1.0 / median
    hint = "correct the rate (Hz) or t (s)"
    for factor, slip in _UNIT_SLIPS:
        if abs(ratio / factor - 1.0) <= 0.1:
            hint = slip
            break
    else:
        k = round(ratio) if math.isfinite(ratio) else 0
        if k >= 2 and abs(ratio - k) <= RATE_TOLERANCE * k:
            hint = (f"the samples are {k} nominal steps apart (one loop sample in {k} "
                    f"kept?): rate must be the file's own sample rate, {rate / k:.6g} Hz")
        elif ratio < 1.0:
            hint = (f"rate must be the file's own sample rate, about {measured:.6g} Hz, or t "
                    "must be in s")
    raise RecordingError(
        f"metadata rate is {rate:.6g} Hz (samples {1.0 / rate:.6g} s apart), but the time "
        f"stamps t are {median:.6g} s apart (median step, {measured:.6g} Hz): {hint}"
    )


def _normalize_frame(frame: Any, pendulum: bool, links: int = 1) -> pd.DataFrame:
    """Validated float64 copy of ``frame`` in canonical column order (raises RecordingError)."""
    if not isinstance(frame, pd.DataFrame):
        raise RecordingError(f"frame must be a pandas DataFrame, got {type(frame).__name__}")
    names = columns_for(pendulum, links)
    _check_columns(list(frame.columns), pendulum, links)
    for c in names:
        dtype = frame[c].dtype
        if c == "t" and (pd.api.types.is_datetime64_any_dtype(dtype)
                         or pd.api.types.is_timedelta64_dtype(dtype)):
            raise RecordingError(
                f"column t must hold seconds as numbers, but its dtype is {dtype} (time "
                "stamps, counted in ns): convert it, e.g. t = (t - t[0]) / "
                "numpy.timedelta64(1, 's')"
            )
        if pd.api.types.is_bool_dtype(dtype) or not (
            pd.api.types.is_float_dtype(dtype) or pd.api.types.is_integer_dtype(dtype)
        ):
            raise RecordingError(f"column {c} must hold numbers, but its dtype is {dtype}")
    if len(frame) < 2:
        raise RecordingError(f"a recording needs at least 2 rows, got {len(frame)}")
    try:
        values = frame[list(names)].to_numpy(dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:  # e.g. nullable integer with <NA>
        raise RecordingError(f"frame values cannot be converted to float: {exc}") from None
    bad = _first_bad_row(values, names)
    if bad is not None:
        row, message = bad.split("|", 1)
        raise RecordingError(f"row {row}: {message}")
    return pd.DataFrame(values, columns=list(names))


# -------------------------------------------------------------------------------- Recording


@dataclass(frozen=True, eq=False)
class Recording:
    """One experiment run: samples and settings, validated on construction.

    Parameters
    ----------
    frame : pandas.DataFrame
        Columns ``t`` (s), ``theta1`` (rad), ``theta2`` (rad), ``theta1_dot`` (rad/s),
        ``theta2_dot`` (rad/s), ``u`` (V, the computer output; torque is ``Km * u``); the
        ``theta2`` columns only when ``meta["pendulum"]`` is true; with ``meta["links"] == 2``
        (the double pendulum) also ``theta3`` (rad) and ``theta3_dot`` (rad/s), in the order
        of :data:`DOUBLE_COLUMNS`. Numeric, finite, ``t``
        strictly increasing, at least 2 rows. Stored as a float64 copy in canonical column
        order with a fresh ``RangeIndex``.
    meta : dict
        Metadata, SI floats / str / bool / int; keys and units in the module docstring
        (required: ``experiment``, ``rate``, ``pendulum``, ``source``). Stored as a
        normalized copy (e.g. ``controller="on"`` becomes ``True``, ints become floats).

    Raises
    ------
    RecordingError
        If a column is missing or unknown, a value is not numeric or not finite, time does
        not strictly increase (or is not in seconds: datetime/timedelta values), there are
        fewer than 2 rows, the time stamps are not ``1 / rate`` apart (rule 3 of the
        format: the message names the rate, the measured step and the likely unit slip),
        or a metadata value has the wrong type or range (:data:`META_MAX`,
        :data:`INT_MAX`, :data:`TEXT_MAX`). The message names the column, row or key.

    Notes
    -----
    Two recordings compare equal when their metadata are equal and their frames hold the
    same numbers (``DataFrame.equals``). Recordings are not hashable.
    """

    frame: pd.DataFrame
    meta: dict

    def __post_init__(self) -> None:
        meta = _normalize_meta(self.meta)
        frame = _normalize_frame(self.frame, meta["pendulum"], meta.get("links", 1))
        _check_timing(frame["t"].to_numpy(), meta["rate"])
        object.__setattr__(self, "meta", meta)
        object.__setattr__(self, "frame", frame)

    __hash__ = None  # type: ignore[assignment]  # a DataFrame is mutable

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Recording):
            return NotImplemented
        return self.meta == other.meta and self.frame.equals(other.frame)

    def __repr__(self) -> str:
        pend = "pendulum attached" if self.pendulum else "pendulum removed"
        if self.links == 2:
            pend = "double pendulum attached"
        flag = ", incomplete" if self.incomplete else ""
        return (
            f"Recording({self.kind}, {len(self.frame)} rows, {self.duration:.6g} s, "
            f"{self.rate:g} Hz, {pend}{flag}, source={self.meta['source']!r})"
        )

    def __len__(self) -> int:
        return len(self.frame)

    @property
    def kind(self) -> str:
        """The experiment kind, ``meta["experiment"]`` (one of :data:`EXPERIMENTS`)."""
        return self.meta["experiment"]

    @property
    def pendulum(self) -> bool:
        """Whether the pendulum was attached (``theta2`` columns present)."""
        return self.meta["pendulum"]

    @property
    def links(self) -> int:
        """Links of the pendulum, ``meta["links"]`` (default 1; 2: the double pendulum)."""
        return int(self.meta.get("links", 1))

    @property
    def rate(self) -> float:
        """Nominal sample rate, Hz (``meta["rate"]``)."""
        return self.meta["rate"]

    @property
    def incomplete(self) -> bool:
        """True for a partial recording (``meta["incomplete"]``, default False)."""
        return bool(self.meta.get("incomplete", False))

    @property
    def t(self) -> np.ndarray:
        """Sample times, s, shape (n,)."""
        return self.frame["t"].to_numpy()

    @property
    def u(self) -> np.ndarray:
        """Computer output, V, shape (n,)."""
        return self.frame["u"].to_numpy()

    @property
    def duration(self) -> float:
        """Time from the first to the last sample, s."""
        t = self.frame["t"]
        return float(t.iloc[-1] - t.iloc[0])

    def state(self) -> np.ndarray:
        """State samples ``x = [theta1, theta2, theta1_dot, theta2_dot]``, shape (n, 4), SI.

        For a double pendulum (``links: 2``) ``x = [theta1, theta2, theta3, theta1_dot,
        theta2_dot, theta3_dot]``, shape (n, 6): the state of :mod:`labkit.systems.double`.

        Raises
        ------
        RecordingError
            If the pendulum was removed (no ``theta2`` columns); use :meth:`arm_state`.
        """
        if not self.pendulum:
            raise RecordingError(
                "this recording has no theta2 columns (pendulum: false); use arm_state()"
            )
        if self.links == 2:
            return self.frame[[c for c in DOUBLE_COLUMNS if c not in ("t", "u")]].to_numpy()
        return self.frame[["theta1", "theta2", "theta1_dot", "theta2_dot"]].to_numpy()

    def arm_state(self) -> np.ndarray:
        """Arm samples ``[theta1, theta1_dot]``, shape (n, 2), rad and rad/s."""
        return self.frame[["theta1", "theta1_dot"]].to_numpy()


def _checked_recording(frame: pd.DataFrame, meta: dict) -> Recording:
    """A Recording of rows read from a file and already checked (float64, finite, ``t``
    increasing; ``meta`` normalized): only the time stamps against the rate are left to
    check. The values are not copied."""
    canonical = list(_meta_columns(meta))
    if list(frame.columns) != canonical:
        frame = frame[canonical]
    _check_timing(frame["t"].to_numpy(), meta["rate"])
    rec = object.__new__(Recording)
    object.__setattr__(rec, "meta", meta)
    object.__setattr__(rec, "frame", frame)
    return rec


# ------------------------------------------------------------------------- metadata on disk

_NUMBER_RE = re.compile(r"([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)(.*)\Z")
_INT_RE = re.compile(r"[+-]?\d{1,39}\Z")  # 2**128 has 39 digits
_TRUE = ("true", "yes", "1")
_FALSE = ("false", "no", "0")


def _norm_unit(unit: str) -> str:
    return " ".join(unit.replace("*", " ").replace("\u00b7", " ").split())


def _format_value(key: str, value: Any) -> str:
    """On-disk text of an in-memory metadata value."""
    kind = _KINDS.get(key, "str")
    if kind == "float":
        return f"{value!r} {META_UNITS[key]}"
    if kind == "bool":
        return "true" if value else "false"
    if kind == "onoff":
        return "on" if value else "off"
    return str(value)


def _parse_value(key: str, text: str) -> Any:
    """Python value of an on-disk metadata value (raises RecordingError without location)."""
    kind = _KINDS.get(key, "str")
    if kind == "float":
        unit = META_UNITS[key]
        m = _NUMBER_RE.match(text)
        if m is None:
            raise RecordingError(
                f"{key} must be a number followed by its unit {unit} "
                f"(e.g. '# {key}: 1.5 {unit}'), got {text!r}"
            )
        got = _norm_unit(m.group(2))
        if got != unit:
            if not got:
                raise RecordingError(
                    f"{key} must be in {unit}: write the unit after the number, "
                    f"e.g. '# {key}: {m.group(1)} {unit}'"
                )
            raise RecordingError(
                f"{key} must be in {unit}, got {text!r}: convert the value to {unit}"
            )
        return float(m.group(1))
    if kind in ("int", "links"):
        if not _INT_RE.match(text):
            raise RecordingError(f"{key} must be a whole number, got {text!r}")
        return int(text)
    if kind in ("bool", "onoff"):
        low = text.lower()
        if kind == "onoff" and low in ("on", "off"):
            return low == "on"
        if low in _TRUE or low in _FALSE:
            return low in _TRUE
        allowed = "true or false" + (" (or on/off)" if kind == "onoff" else "")
        raise RecordingError(f"{key} must be {allowed}, got {text!r}")
    return text


def _meta_lines(meta: Mapping[str, Any], *, rows: int | None) -> list[str]:
    """Metadata lines (without line breaks) for ``meta``, known keys first."""
    keys = [k for k in _KINDS if k in meta] + [k for k in meta if k not in _KINDS]
    lines = [f"# format: {FORMAT_ID}"]
    lines += [f"# {k}: {_format_value(k, meta[k])}" for k in keys]
    if rows is not None:
        lines.append(f"# rows: {rows}")
    return lines


def _data_text(values: np.ndarray) -> str:
    """CSV rows (each ending in a line break) that read back exactly (shortest repr)."""
    return "".join(",".join(map(repr, row)) + "\n" for row in values.tolist())


def format_recording(rec: Recording) -> str:
    """The file text of a recording (see the module docstring for the format).

    Floats are written with Python's shortest round-trip representation, so
    ``parse_recording(format_recording(rec)) == rec`` holds bit for bit.

    Parameters
    ----------
    rec : Recording
        The recording to write.

    Returns
    -------
    str
        Metadata lines, the header and one line per sample, each ending in ``"\\n"``.

    Raises
    ------
    RecordingError
        If the recording's ``meta`` or ``frame`` was changed after it was made (they are a
        dict and a DataFrame, so they can be) into something :func:`load_recording` would
        refuse: they are validated again here, so no file is written that cannot be read.
        (:class:`RecordingTypeError` if ``rec`` is not a Recording.)
    """
    if not isinstance(rec, Recording):
        raise RecordingTypeError(
            f"format_recording needs a Recording, got {type(rec).__name__}")
    try:
        meta = _normalize_meta(rec.meta)
        frame = _normalize_frame(rec.frame, meta["pendulum"], meta.get("links", 1))
    except RecordingError as exc:
        raise RecordingError(
            f"the recording is no longer valid (its meta or frame was changed after it was "
            f"made), so it is not written: {exc}"
        ) from None
    lines = _meta_lines(meta, rows=len(frame))
    lines.append(",".join(frame.columns))
    return "\n".join(lines) + "\n" + _data_text(frame.to_numpy())


def save_recording(rec: Recording, path: str | os.PathLike, *, overwrite: bool = False) -> Path:
    """Write a recording to a CSV file (format in the module docstring).

    Parameters
    ----------
    rec : Recording
        The recording.
    path : str or path-like
        Destination file, conventionally ``*.csv``.
    overwrite : bool, optional
        Replace an existing file (atomically, via a temporary file in the same folder: the
        old file stays intact until the new one is complete). Even then a read-only file, a
        symbolic link, a folder or any other non-regular file is never replaced: that is an
        error. Default False: an existing file is never touched.

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    FileExistsError
        If ``path`` exists and ``overwrite`` is False, or it is a symbolic link (with
        ``overwrite``: save to the file it points to, or remove the link).
    PermissionError
        ``overwrite`` and ``path`` is read-only (make it writable to replace it), or the
        folder cannot be written.
    OSError
        Writing failed (e.g. ``ENOSPC``, a full disk): the message names ``path``; nothing
        of the new file is left behind and an old file is unchanged.
    RecordingError
        The recording is no longer valid (see :func:`format_recording`); nothing is written.
    """
    path = _as_path(path, "path")
    overwrite = _flag("overwrite", overwrite)
    data = format_recording(rec).encode("utf-8")
    if overwrite:
        _check_replaceable(path)
        _atomic_write(path, [data])
        return path
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0),
                     0o666)
    except FileExistsError:
        raise FileExistsError(
            errno.EEXIST,
            "the file exists; save_recording never overwrites a recording unless you pass "
            "overwrite=True (or choose another name)", str(path),
        ) from None
    try:
        try:
            _write_all(fd, data)
            os.fsync(fd)
        finally:
            os.close(fd)
    except BaseException as exc:
        path.unlink(missing_ok=True)  # never leave half a file we created
        if isinstance(exc, OSError):
            raise _named(exc, path, "writing the recording; nothing was kept") from None
        raise
    return path


def _write_all(fd: int, data: bytes) -> None:
    """Write all of ``data`` to the file descriptor ``fd`` (``os.write`` may write less)."""
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def _named(exc: OSError, path: Path, doing: str) -> OSError:
    """The same kind of OSError as ``exc``, naming the user's ``path`` (not a temporary
    file) and what labkit was doing."""
    reason = exc.strerror or str(exc)
    return OSError(exc.errno, f"{reason} while {doing}", str(path))


def _check_replaceable(path: Path) -> None:
    """Raise unless ``path`` is absent or a regular file that its owner may write."""
    try:
        info = path.lstat()
    except FileNotFoundError:
        return
    except OSError as exc:
        raise _named(exc, path, "checking the file to replace") from None
    if stat.S_ISLNK(info.st_mode):
        target = os.readlink(path)
        raise FileExistsError(
            errno.EEXIST,
            f"the path is a symbolic link (to {target}); save_recording(overwrite=True) "
            f"replaces files, not links: save to the file it points to ({path.resolve()}) "
            f"or remove the link first", str(path),
        )
    if stat.S_ISDIR(info.st_mode):
        raise IsADirectoryError(errno.EISDIR, "the path is a folder, not a file",
                                str(path))
    if not stat.S_ISREG(info.st_mode):
        raise FileExistsError(
            errno.EEXIST, "the path is not a regular file (a device, pipe or socket); "
            "save_recording does not replace it", str(path))
    if not info.st_mode & 0o222 or not os.access(path, os.W_OK):
        raise PermissionError(
            errno.EACCES,
            f"the file is read-only (mode {stat.filemode(info.st_mode)}); "
            f"save_recording(overwrite=True) does not replace a read-only file: make it "
            f"writable first (chmod u+w) if you mean to replace it", str(path),
        )


def _new_file_mode(path: Path) -> int:
    """Permission bits for ``path`` written anew: those of the file it replaces, else those
    of a plain ``open()`` (0o666 less the umask), as for a save without ``overwrite``."""
    try:
        return stat.S_IMODE(path.stat().st_mode)
    except OSError:
        pass
    umask = None
    try:  # Linux: read it without changing it (os.umask is process-wide, not thread-safe)
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                umask = int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    if umask is None:
        umask = os.umask(0o022)
        os.umask(umask)
    return 0o666 & ~umask


def _atomic_write(path: Path, chunks: Iterable[bytes | tuple[Path, int]]) -> None:
    """Write ``chunks`` (bytes, or (file, offset) to copy from) to a temp file, then replace.

    The result has the permissions of the file it replaces, or of a plain new file
    (``mkstemp`` alone would leave it readable by its owner only).
    """
    mode = _new_file_mode(path)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise _named(exc, path, "creating a temporary file beside it; nothing was written"
                     ) from None
    try:
        try:
            os.chmod(tmp, mode)
            for chunk in chunks:
                if isinstance(chunk, bytes):
                    _write_all(fd, chunk)
                else:
                    src, offset = chunk
                    with open(src, "rb") as fh:
                        fh.seek(offset)
                        while block := fh.read(_CHUNK):
                            _write_all(fd, block)
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException as exc:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise _named(exc, path, "writing the file; the file at that path (if any) is "
                         "unchanged and the temporary file was removed") from None
        raise


# ------------------------------------------------------------------------------- the parser

_BOM = b"\xef\xbb\xbf"
#: Longest metadata or header line read, bytes: a longer one is not a recording's.
_MAX_LINE = 1 << 20
_CHUNK = 1 << 20  # bytes read at a time from the data rows
_PLAIN_MIN_BYTES = 1 << 16  # data rows of fewer bytes go through the line-by-line pass
# The bytes of the data rows that labkit writes (the shortest repr of finite floats): pandas'
# C reader parses exactly these as Python's float() does, and only these are given to it.
# Anything else (spaces, tabs, quotes, letters, lone CRs, other bytes) goes through the
# line-by-line pass, which is the definition of the format and names what is wrong.
_PLAIN_ROW_BYTES = b"0123456789.eE+-,\n"


def _split_meta_line(line: str) -> str:
    """The ``# key: value`` text of a metadata line, undoing spreadsheet padding/quoting."""
    if line.startswith('"'):  # a spreadsheet quoted the cell (it held a comma)
        try:
            cells = next(csv.reader([line]))
        except (csv.Error, StopIteration) as exc:
            raise RecordingError(f"cannot read the quoted metadata line ({exc})") from None
        if not cells or any(c.strip() for c in cells[1:]):
            raise RecordingError("a quoted metadata line must hold a single cell")
        return cells[0].strip()
    return _TRAILING.sub("", line)


def _sniff(head: bytes) -> str | None:
    """What a file that is plainly not UTF-8 text is, from its first bytes; None otherwise."""
    if head.startswith((b"PK\x03\x04", b"PK\x05\x06")):
        return "a zip archive (an Excel .xlsx or LibreOffice .ods workbook?), not a text file"
    if head.startswith(b"\xd0\xcf\x11\xe0\xa1\xb1\x1a\xe1"):
        return "an OLE2 compound file (an old Excel .xls workbook?), not a text file"
    if head.startswith(b"\x1f\x8b"):
        return "gzip-compressed, not a text file"
    if head.startswith((b"\xff\xfe\x00\x00", b"\x00\x00\xfe\xff")):
        return "UTF-32 text (it starts with a UTF-32 byte-order mark), not UTF-8 text"
    even, odd = head[0::2], head[1::2]
    if len(head) >= 4:
        nul_even, nul_odd = even.count(0) / len(even), odd.count(0) / max(len(odd), 1)
        bom = {b"\xff\xfe": "little", b"\xfe\xff": "big"}.get(head[:2])
        for order, text_nuls, other in (("little", nul_odd, nul_even), ("big", nul_even,
                                                                          nul_odd)):
            if text_nuls >= 0.3 and other < 0.05 and bom in (None, order):
                mark = "with" if bom else "without"
                return (f"UTF-16 text ({order}-endian, {mark} a byte-order mark), not UTF-8 "
                        "text")
    return None


def _decode_line(raw: bytes, cut: bool, src: _Source, index: int) -> str | None:
    """Line ``index`` (0-based) as text without its CR; None if it is cut off and not UTF-8."""
    try:
        return raw.decode("utf-8").removesuffix("\r")
    except UnicodeDecodeError as exc:
        if cut:
            return None
        message = f"not UTF-8 text ({exc.reason} at column {exc.start + 1})"
        raise src.err(message, index + 1) from None


class _Source:
    """A binary file being parsed, with its name for error messages."""

    def __init__(self, fh: Any, name: str) -> None:
        self.fh = fh
        self.name = name

    def err(self, message: str, line: int | None = None) -> RecordingError:
        """A RecordingError naming the file and (1-based) ``line``."""
        return RecordingError(message, path=self.name, line=line)


def _parse_meta_value(key: str, value_text: str) -> Any:
    """In-memory value of one metadata line's value, file keys included."""
    if key == "format":
        if " ".join(value_text.split()) != FORMAT_ID:
            raise RecordingError(
                f"format must be {FORMAT_ID!r} (this labkit reads version 1), got {value_text!r}"
            )
        return FORMAT_ID
    if key == "rows":
        if not _INT_RE.match(value_text) or int(value_text) < 0:
            raise RecordingError(f"rows must be a whole number >= 0, got {value_text!r}")
        return int(value_text)
    return _normalize_value(key, _parse_value(key, value_text))


def _parse_metadata(
    src: _Source,
) -> tuple[dict[str, Any], dict[str, int], int, str, bool]:
    """Read the metadata lines and the column header from ``src.fh``.

    Returns the metadata values (file keys included), the line of each key, the header's
    0-based line index, its text and whether it is cut off (the file ends inside it). The
    file is left positioned at the first data row.
    """
    values: dict[str, Any] = {}
    key_line: dict[str, int] = {}
    blank_so_far = True  # every byte so far is ASCII white space: an "empty" file
    i = 0
    while True:
        raw = src.fh.readline(_MAX_LINE + 1)
        if not raw:
            if blank_so_far:
                raise src.err("the file is empty")
            raise src.err(
                "no column header after the metadata (the file is truncated or has no data); "
                "expected a line like " + ",".join(COLUMNS)
            )
        cut = not raw.endswith(b"\n")
        if cut and (len(raw) > _MAX_LINE or (i == 0 and re.search(rb"\r[^\r]", raw))):
            if re.search(rb"\r[^\r]", raw):
                raise src.err(
                    "the lines of this file end in CR only (the old Mac OS convention), so it "
                    "reads as one line; labkit reads LF (Unix) or CR LF (Windows) line ends: "
                    "save it again with one of those"
                )
            raise src.err(
                f"line {i + 1} is longer than {_MAX_LINE} bytes without a line break: not a "
                "labkit recording (a binary file, or one without line breaks?)"
            )
        if not cut:
            raw = raw[:-1]
        if blank_so_far and raw.strip():
            blank_so_far = False
        text = _decode_line(raw, cut, src, i)
        if text is None:
            raise src.err("the file ends in the middle of this line (truncated, no data)", i + 1)
        stripped = text.strip()
        if not stripped or stripped == "#":
            i += 1
            continue
        if not (stripped.startswith("#") or stripped.startswith('"#')):
            return values, key_line, i, text, cut
        try:
            body = _split_meta_line(stripped)
        except RecordingError as exc:
            raise src.err(str(exc), i + 1) from None
        m = re.match(r"#\s*([^:]*?)\s*:(.*)\Z", body)
        if m is None:
            raise src.err(f"expected a metadata line '# key: value', got {text!r}", i + 1)
        key, value_text = m.group(1), m.group(2).strip()
        if not _KEY_RE.match(key):
            raise src.err(
                f"metadata key {key!r} is not valid: use letters, digits and _ "
                "(not starting with a digit)",
                i + 1,
            )
        if key in key_line:
            raise src.err(
                f"metadata key {key} appears twice (first on line {key_line[key]})", i + 1
            )
        try:
            values[key] = _parse_meta_value(key, value_text)
        except RecordingError as exc:
            raise src.err(str(exc), i + 1) from None
        key_line[key] = i + 1
        i += 1


def _row_problem(text: str, names: list[str]) -> tuple[list[float] | None, str | None]:
    """Parse one data line: (values, None), or (None, what is wrong)."""
    cells = text.split(",")
    if len(cells) != len(names):
        return None, f"has {len(cells)} cells, expected {len(names)} ({','.join(names)})"
    try:
        if "_" in text or not text.isascii():  # float() would take 1_000 and other digits
            raise ValueError
        return [float(c) for c in cells], None
    except ValueError:
        pass
    for name, cell in zip(names, cells, strict=True):
        try:
            if "_" in cell or not cell.isascii():
                raise ValueError
            float(cell)
        except ValueError:
            if not cell.strip():
                return None, f"column {name} is empty"
            return None, f"column {name}: {cell.strip()!r} is not a number"
    raise AssertionError("unreachable: some cell failed to parse")  # pragma: no cover


class _PlainRows:
    """The data rows as a binary stream for pandas' C reader.

    It hands on complete lines only (the last line, if it lacks its line break, is kept in
    :attr:`tail` for the line-by-line rules of a cut line), with CR LF made LF, and it stops
    (``plain`` False, end of stream) at the first byte outside ``_PLAIN_ROW_BYTES``.
    """

    def __init__(self, fh: Any) -> None:
        self._fh = fh
        self.tail = b""
        self.plain = True
        self._done = False

    def __iter__(self) -> _PlainRows:  # pandas takes an object with read and __iter__
        return self

    def __next__(self) -> bytes:
        raise StopIteration

    def read(self, size: int = -1) -> bytes:
        if self._done or not self.plain:
            return b""
        chunk = self._fh.read(_CHUNK)
        if chunk[-1:] != b"\n":
            chunk += self._fh.readline(_MAX_LINE)  # complete the last line
            if chunk[-1:] != b"\n":  # the end of the file, or a line of 1 MiB
                self._done = True
                if self._fh.read(1):
                    self.plain = False  # the line-by-line pass judges such a line
                    return b""
                end = chunk.rfind(b"\n") + 1
                chunk, self.tail = chunk[:end], chunk[end:]
        if b"\r" in chunk:
            chunk = chunk.replace(b"\r\n", b"\n")
        if chunk.translate(None, _PLAIN_ROW_BYTES):
            self.plain = False
            return b""
        return chunk


def _plain_rows(fh: Any, names: list[str]) -> tuple[pd.DataFrame, bytes] | None:
    """The complete data rows by pandas' C reader, columns ``names``, and the cut-off last
    line (``b""`` if none); None if the line-by-line pass must judge the rows: a byte other
    than those labkit writes, a cell that is not a number, a row of another length."""
    rows = _PlainRows(fh)
    try:
        frame = pd.read_csv(rows, header=None, dtype=np.float64, na_filter=False,
                            quoting=csv.QUOTE_NONE, engine="c")
    except pd.errors.EmptyDataError:  # nothing but blank lines
        frame = pd.DataFrame(np.empty((0, len(names))))
    except (ValueError, OverflowError):  # pandas' ParserError is a ValueError too
        return None
    rest = b"".join(iter(rows.read, b""))  # pandas reads to the end; make sure of it
    if not rows.plain or rest.strip(b"\n") or frame.shape[1] != len(names):
        return None
    frame.columns = names
    return frame, rows.tail


def _rows_ok(frame: pd.DataFrame) -> bool:
    """Whether every value is finite and ``t`` strictly increases (column by column: no
    2-D copy)."""
    if not all(np.isfinite(frame[c].to_numpy()).all() for c in frame.columns):
        return False
    with np.errstate(over="ignore", invalid="ignore"):
        return bool((np.diff(frame["t"].to_numpy()) > 0).all())


def _count_newlines(fh: Any, start: int) -> int:
    fh.seek(start)
    count = 0
    while chunk := fh.read(_CHUNK):
        count += chunk.count(b"\n")
    return count


def _line_rows(
    src: _Source, first: int, names: list[str], labkit_written: bool
) -> tuple[np.ndarray, array.array, int | None]:
    """The data rows line by line from the file's position (line index ``first``, 0-based).

    Returns the rows, shape (n, len(names)), the 1-based line of each, and the line where
    the file is cut off (None if it is not). Raises RecordingError naming the first bad line.
    """
    values = array.array("d")
    row_lines = array.array("q")
    cut_line = None
    for i, raw in enumerate(src.fh, start=first):
        cut = not raw.endswith(b"\n")
        text = _decode_line(raw if cut else raw[:-1], cut, src, i)
        if text is None:
            cut_line = i + 1
            break
        if not text.strip():
            continue
        row, problem = _row_problem(text, names)
        if cut and (problem is not None or labkit_written):
            cut_line = i + 1
            break
        if problem is not None:
            raise src.err(f"data row {problem}", i + 1)
        values.extend(row)
        row_lines.append(i + 1)
    rows = np.frombuffer(values, dtype=np.float64) if values else np.empty(0)
    return rows.reshape(-1, len(names)), row_lines, cut_line


def _parse(fh: Any, name: str, allow_incomplete: bool) -> Recording:
    """Read a recording from the binary file ``fh`` (seekable), called ``name``."""
    src = _Source(fh, name)
    start = fh.tell()
    head = fh.read(4096)
    what = _sniff(head)
    if what is not None:
        raise src.err(
            f"this file is {what}; a recording is a UTF-8 text (CSV) file, see the format in "
            "the docstring of labkit.data (export a spreadsheet as CSV UTF-8)"
        )
    fh.seek(start + (len(_BOM) if head.startswith(_BOM) else 0))

    # --- metadata and header
    values, key_line, h, header, header_cut = _parse_metadata(src)
    declared = values.pop("rows", None)
    values.pop("format", None)
    try:
        meta = _normalize_meta(values)
    except RecordingError as exc:
        raise src.err(str(exc)) from None
    header = header.strip()
    if header_cut:
        raise src.err("the file ends inside the column header (truncated, no data)", h + 1)
    names = [c.strip() for c in header.split(",")]
    try:
        _check_columns(names, meta["pendulum"], meta.get("links", 1))
    except RecordingError as exc:
        raise src.err(f"bad column header {header!r}: {exc}", h + 1) from None

    # --- data rows: pandas' C reader, the line-by-line pass where it must judge
    labkit_written = meta.get("incomplete", False) or declared is not None
    body = fh.tell()
    size = fh.seek(0, os.SEEK_END) - body
    fh.seek(body)
    # small files: the line-by-line pass is quicker than setting up the C reader
    plain = _plain_rows(fh, names) if size >= _PLAIN_MIN_BYTES else None
    row_lines = None
    cut_line: int | None = None
    if plain is not None:
        frame, tail = plain
        if tail:  # the last line lacks its line break: the line-by-line rules decide
            line = h + 2 + _count_newlines(fh, body)
            text = _decode_line(tail, True, src, line - 1)
            if text is None:
                cut_line = line
            elif text.strip():
                row, problem = _row_problem(text, names)
                if problem is not None or labkit_written:
                    cut_line = line
                else:
                    frame = pd.concat([frame, pd.DataFrame([row], columns=names)],
                                      ignore_index=True)
        if not _rows_ok(frame):
            plain = None  # the line-by-line pass names the line
    if plain is None:
        fh.seek(body)
        rows, row_lines, cut_line = _line_rows(src, h + 1, names, labkit_written)
        frame = pd.DataFrame(rows, columns=names, copy=False)

    # --- truncation
    n = len(frame)
    if declared is not None and n > declared:
        raise src.err(
            f"the file declares rows: {declared} but has {n} data rows "
            f"(edited by hand? correct or delete the rows line, line {key_line['rows']})"
        )
    if cut_line is not None or (declared is not None and n < declared):
        if not allow_incomplete:
            if cut_line is not None:
                what = "the file ends in the middle of this line (it is truncated"
                what += ", and marked incomplete)" if meta.get("incomplete") else ")"
            else:
                what = (
                    f"the file declares rows: {declared} but has only {n} data rows "
                    "(it is truncated)"
                )
            raise src.err(
                f"{what}; load it with allow_incomplete=True to get the {n} complete rows",
                cut_line,
            )
        meta["incomplete"] = True
    if n < 2:
        raise src.err(f"a recording needs at least 2 data rows, the file has {n}")

    # --- values
    if row_lines is not None:
        bad = _first_bad_row(rows, tuple(names))
        if bad is not None:
            row_index, message = bad.split("|", 1)
            raise src.err(message, row_lines[int(row_index)])
    try:
        return _checked_recording(frame, meta)
    except RecordingError as exc:
        raise src.err(str(exc)) from None


def parse_recording(
    data: bytes | str, *, name: str = "<string>", allow_incomplete: bool = False
) -> Recording:
    """Read a recording from the text of a file (format in the module docstring).

    Parameters
    ----------
    data : bytes or str
        The file contents (UTF-8; a leading byte-order mark and ``\\r\\n`` line ends are
        accepted).
    name : str, optional
        What to call the text in error messages (a file name).
    allow_incomplete : bool, optional
        If True, a truncated file (its last line cut off, or fewer rows than its ``rows``
        line declares) yields its complete rows with ``meta["incomplete"] = True`` instead
        of an error. Errors anywhere else are still errors.

    Returns
    -------
    Recording

    Raises
    ------
    RecordingError
        On any problem; the message names ``name``, the line and what is wrong.

    Notes
    -----
    The last line counts as cut off (truncated) if it has no line break and either does
    not parse, or the file was written by labkit (it has a ``rows`` line or is marked
    ``incomplete``: labkit ends every line with a line break). A hand-written file may
    lack the final line break.

    The data rows (of files above 64 KiB) are parsed by pandas' C reader when they hold
    only the characters labkit writes (digits, ``.``, ``e``, ``E``, ``+``, ``-``, commas,
    line breaks), which it reads exactly as Python's ``float``; other rows, and those of
    smaller files, go through a line-by-line pass that names the line and what is wrong.
    Both give the same values, bit for bit.
    """
    if isinstance(data, str):
        data = data.encode("utf-8", errors="surrogatepass")
    if not isinstance(data, bytes | bytearray):
        raise RecordingTypeError(
            f"parse_recording needs bytes or str, got {type(data).__name__}")
    if not isinstance(name, str):
        raise RecordingTypeError(f"name must be a str, got {type(name).__name__}")
    return _parse(io.BytesIO(bytes(data)), name, _flag("allow_incomplete", allow_incomplete))


def load_recording(path: str | os.PathLike, *, allow_incomplete: bool = False) -> Recording:
    """Read a recording file (format in the module docstring).

    The file is read as a stream: memory use is about that of the result (8 bytes per
    value), not of the file's text.

    Parameters
    ----------
    path : str or path-like
        The CSV file.
    allow_incomplete : bool, optional
        If True, a truncated file (cut in its last line, e.g. by a disconnect or crash while
        recording, or with fewer rows than its ``rows`` line declares) loads its complete
        rows with ``meta["incomplete"] = True``. Default False: such a file is an error
        naming the truncated line.

    Returns
    -------
    Recording

    Raises
    ------
    RecordingError
        The file is not a valid recording: missing or unknown columns, non-numeric cells,
        NaN/inf, time not strictly increasing, a sample rate that does not match the time
        stamps, wrong units or bad values in the metadata, an empty or truncated file, a
        spreadsheet workbook or UTF-16 text instead of UTF-8 CSV. The message names the
        file, the line and the problem.
    FileNotFoundError
        The file does not exist (other ``OSError`` for a folder or a file that cannot be
        read; the message names the path).
    """
    path = _as_path(path, "path")
    allow_incomplete = _flag("allow_incomplete", allow_incomplete)
    with open(path, "rb") as fh:
        return _parse(fh, str(path), allow_incomplete)


# ------------------------------------------------------------------------ incremental writer


class RecordingWriter:
    """Append samples to a recording file as they arrive (for a real rig).

    The file is created exclusively (an existing file is never overwritten) with the
    metadata and ``incomplete: true``; every :meth:`append` / :meth:`extend` hands its
    rows to the operating system at once (a crash or kernel restart keeps them), and the
    file is also synced to disk at most every ``sync_interval`` seconds. At any moment the
    file is a valid partial recording that :func:`load_recording` reads (with
    ``allow_incomplete=True`` if it was cut in the middle of a line).

    A clean :meth:`close` (also leaving a ``with`` block normally) writes the complete
    file - the metadata without the ``incomplete`` mark, plus its ``rows`` count - to a
    temporary file in the same folder and moves it over the partial one with
    :func:`os.replace`, so no data are at risk. Leaving the ``with`` block by an
    exception keeps the partial file as it is.

    Parameters
    ----------
    path : str or path-like
        The file to create; must not exist.
    meta : dict
        Metadata as for :class:`Recording` (validated now). ``meta["pendulum"]`` and
        ``meta["links"]`` fix the columns, see :attr:`columns`.
    sync_interval : float, optional
        Seconds between ``os.fsync`` calls (default 0.5), from 0 (sync after every append)
        to :data:`SYNC_INTERVAL_MAX`.

    Raises
    ------
    RecordingError
        Bad metadata or ``sync_interval`` (nothing is created).
    FileExistsError
        The file exists.
    OSError
        Creating or writing the file failed; the message names the file.

    Examples
    --------
    >>> with RecordingWriter(path, meta) as w:            # doctest: +SKIP
    ...     for sample in rig_samples():
    ...         w.append(sample)                          # t, theta1, ..., u
    """

    def __init__(
        self, path: str | os.PathLike, meta: Mapping[str, Any], *, sync_interval: float = 0.5
    ) -> None:
        self.path = _as_path(path, "path")
        if not isinstance(meta, Mapping):
            raise RecordingTypeError(f"meta must be a dict, got {type(meta).__name__}")
        self._meta = _normalize_meta(dict(meta))
        self.columns: tuple[str, ...] = _meta_columns(self._meta)
        if (isinstance(sync_interval, bool) or not isinstance(sync_interval, Real)
                or not 0.0 <= sync_interval <= SYNC_INTERVAL_MAX):
            raise RecordingError(
                f"sync_interval must be a number of seconds from 0 to {SYNC_INTERVAL_MAX:g} "
                f"(how long appended rows may wait for a sync to disk), got {sync_interval!r}"
            )
        self.sync_interval = float(sync_interval)
        self._first_t: float | None = None
        self._steps_off = 0  # steps differing from 1 / rate by more than RATE_TOLERANCE
        partial = {**self._meta, "incomplete": True}
        head = "\n".join([*_meta_lines(partial, rows=None), ",".join(self.columns)]) + "\n"
        head_bytes = head.encode("utf-8")
        try:
            self._fh = open(self.path, "xb", buffering=0)
        except FileExistsError:
            raise FileExistsError(
                f"{self.path}: the file exists; RecordingWriter never overwrites a recording"
            ) from None
        self._data_offset = len(head_bytes)
        self._rows = 0
        self._last_t: float | None = None
        self._last_sync = time.monotonic()
        self._closed = False
        try:
            self._write(head_bytes)
            os.fsync(self._fh.fileno())
        except BaseException:
            self._fh.close()
            self.path.unlink(missing_ok=True)  # we created it; nothing recorded yet
            raise

    @property
    def rows(self) -> int:
        """Number of samples written so far."""
        return self._rows

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` or :meth:`abort` was called."""
        return self._closed

    @property
    def meta(self) -> dict[str, Any]:
        """A copy of the metadata the complete file will carry."""
        return dict(self._meta)

    def _err(self, message: str) -> RecordingError:
        return RecordingError(message, path=str(self.path))

    def _write(self, data: bytes) -> None:
        try:
            _write_all(self._fh.fileno(), data)
        except OSError as exc:
            raise _named(exc, self.path, "appending to the recording (the rows written "
                         "before are kept)") from None

    def append(self, sample: Sequence[float] | Mapping[str, float]) -> None:
        """Write one sample.

        Parameters
        ----------
        sample : sequence of float or mapping
            Values in the order of :attr:`columns` (SI, ``u`` in V), or a mapping from
            column name to value.

        Raises
        ------
        RecordingError
            Wrong number of values, a missing or unknown column, a non-finite value, or a
            time not after the previous sample's. Nothing is written then.
        """
        if isinstance(sample, Mapping):
            missing = [c for c in self.columns if c not in sample]
            unknown = [str(c) for c in sample if c not in self.columns]
            if missing or unknown:
                raise self._err(
                    f"sample has missing {missing} / unknown {unknown} columns; "
                    f"expected {', '.join(self.columns)}"
                )
            sample = [sample[c] for c in self.columns]
        self.extend([sample])

    def extend(self, samples: Any) -> None:
        """Write several samples at once.

        Parameters
        ----------
        samples : array_like, shape (k, len(columns))
            Rows in the order of :attr:`columns`, SI units.

        Raises
        ------
        RecordingError
            As for :meth:`append`; then none of the rows is written.
        """
        if self._closed:
            raise self._err("the writer is closed")
        try:
            arr = np.asarray(samples, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise self._err(f"samples must be numbers: {exc}") from None
        if arr.ndim != 2 or arr.shape[1] != len(self.columns):
            raise self._err(
                f"samples must have shape (k, {len(self.columns)}) for columns "
                f"{', '.join(self.columns)}, got shape {arr.shape}"
            )
        if len(arr) == 0:
            return
        check = arr if self._last_t is None else np.vstack([np.full(arr.shape[1], 0.0), arr])
        if self._last_t is not None:
            check[0, 0] = self._last_t
        bad = _first_bad_row(check, self.columns)
        if bad is not None:
            row, message = bad.split("|", 1)
            k = int(row) - (self._last_t is not None)
            raise self._err(f"sample {self._rows + k}: {message}; nothing was written")
        self._write(_data_text(arr).encode("ascii"))
        t = arr[:, 0] if self._last_t is None else np.concatenate([[self._last_t], arr[:, 0]])
        with np.errstate(over="ignore", invalid="ignore"):
            off = np.abs(np.diff(t) * self._meta["rate"] - 1.0) > RATE_TOLERANCE
        self._steps_off += int(np.count_nonzero(off))
        if self._first_t is None:
            self._first_t = float(arr[0, 0])
        self._rows += len(arr)
        self._last_t = float(arr[-1, 0])
        now = time.monotonic()
        if now - self._last_sync >= self.sync_interval:
            self._sync()
            self._last_sync = now

    def _sync(self) -> None:
        try:
            os.fsync(self._fh.fileno())
        except OSError as exc:
            raise _named(exc, self.path, "syncing the recording to disk") from None

    def update_meta(self, **changes: Any) -> None:
        """Change metadata for the complete file, e.g. ``frames_lost=3`` or ``notes``.

        ``pendulum`` and ``links`` (they fix the columns) and ``rate`` (the rows written are
        spaced by it) cannot change. Validated at once.
        """
        new = _normalize_meta({**self._meta, **changes})
        if new["pendulum"] != self._meta["pendulum"]:
            raise self._err("pendulum cannot change while recording (it fixes the columns)")
        if new.get("links", 1) != self._meta.get("links", 1):
            raise self._err("links cannot change while recording (it fixes the columns)")
        if new["rate"] != self._meta["rate"]:
            raise self._err("rate cannot change while recording (the rows written are "
                            "spaced by it)")
        self._meta = new

    def abort(self) -> None:
        """Stop writing and keep the partial file (marked ``incomplete: true``)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._sync()
        finally:
            self._fh.close()

    def close(self) -> Path:
        """Finish cleanly: replace the partial file by the complete one.

        Returns
        -------
        pathlib.Path
            The recording file.

        Raises
        ------
        RecordingError
            Fewer than 2 samples were written, or their time stamps do not match
            ``meta["rate"]`` (as :func:`load_recording` would say); the partial file is
            kept.
        """
        if self._closed:
            return self.path
        self.abort()
        if self._rows < 2:
            raise self._err(
                f"only {self._rows} sample(s) were written and a recording needs at least 2; "
                "the partial file is kept (incomplete: true)"
            )
        if 2 * self._steps_off > self._rows - 1:  # the loader's test, without the rows
            try:
                _check_timing(load_recording(self.path, allow_incomplete=True).t,
                              self._meta["rate"])
            except RecordingError as exc:
                raise self._err(
                    f"the partial file is kept (incomplete: true), but it will not load: "
                    f"{str(exc).removeprefix(f'{self.path}: ')}; edit its '# rate:' line"
                ) from None
        head = "\n".join(
            [*_meta_lines(self._meta, rows=self._rows), ",".join(self.columns)]
        ) + "\n"
        _atomic_write(self.path, [head.encode("utf-8"), (self.path, self._data_offset)])
        return self.path

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


# --------------------------------------------------------------------------------- helpers


def make_meta(
    experiment: str,
    *,
    rate: float,
    pendulum: bool,
    source: str,
    created: str | datetime | None = None,
    **extra: Any,
) -> dict[str, Any]:
    """Validated metadata with ``created`` (now, UTC) and ``labkit_version`` filled in.

    Parameters
    ----------
    experiment : str
        One of :data:`EXPERIMENTS`.
    rate : float
        Nominal sample rate, Hz.
    pendulum : bool
        Whether the pendulum is attached.
    source : str
        How the recording was made (free text).
    created : str or datetime, optional
        ISO 8601 time stamp; default: now, UTC, to the second.
    **extra
        Any other keys of the module docstring (SI units: ``Kp1`` in V/rad, ``m0`` in kg,
        ...) or unknown keys with text values.

    Returns
    -------
    dict
        Normalized metadata, ready for :class:`Recording` or :class:`RecordingWriter`.

    Raises
    ------
    RecordingError
        A value of the wrong type or out of its range (the message names the key); e.g. a
        ``seed`` of 2**128 or more, or text that UTF-8 cannot encode (a lone surrogate).
    """
    if created is None:
        created = datetime.now(timezone.utc).isoformat(timespec="seconds")  # noqa: UP017
    meta = {"experiment": experiment, "rate": rate, "pendulum": pendulum, "source": source,
            "created": created, **extra}
    if "labkit_version" not in meta:
        from importlib.metadata import PackageNotFoundError, version

        try:
            meta["labkit_version"] = version("labkit")
        except PackageNotFoundError:
            meta["labkit_version"] = "0.0.0+unknown"
    return _normalize_meta(meta)


_SUMMARY_COLUMNS = ("file", "experiment", "pendulum", "links", "Kp1", "m0", "trial", "rows",
                    "duration", "rate", "incomplete")


def list_recordings(
    folder: str | os.PathLike, *, pattern: str = "*.csv", errors: str = "raise"
) -> pd.DataFrame:
    """Summary table of the recordings in a folder, one row per file, sorted by name.

    Truncated files are loaded with ``allow_incomplete=True`` and flagged in the
    ``incomplete`` column.

    Parameters
    ----------
    folder : str or path-like
        The folder (not searched recursively).
    pattern : str, optional
        Glob pattern of the files (default ``"*.csv"``).
    errors : {"raise", "report"}, optional
        ``"raise"`` (default): a file that is not a valid recording (or cannot be read)
        raises its :class:`RecordingError` (or ``OSError``). ``"report"``: it gets a row
        with the message in an ``error`` column (empty for good files).

    Returns
    -------
    pandas.DataFrame
        Columns ``file`` (name within the folder), ``experiment``, ``pendulum``, ``links``
        (1, or 2 for the double pendulum of handout section 4), ``Kp1`` (V/rad), ``m0`` (kg),
        ``trial``, ``rows``, ``duration`` (s), ``rate`` (Hz), ``incomplete`` (and
        ``error``); NaN/NA where a file lacks a value.
    """
    if not isinstance(errors, str) or errors not in ("raise", "report"):
        raise RecordingError(f"errors must be 'raise' or 'report', got {errors!r}")
    folder = _as_path(folder, "folder")
    if not isinstance(pattern, str) or not pattern or os.path.isabs(pattern):
        raise RecordingError(
            f"pattern must be a glob pattern relative to the folder, e.g. '*.csv', got "
            f"{pattern!r}")
    if not folder.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, "not a folder", str(folder))
    try:
        paths = sorted(folder.glob(pattern))
    except (ValueError, NotImplementedError) as exc:
        raise RecordingError(f"pattern {pattern!r} is not a glob pattern labkit can use "
                             f"({exc})") from None
    records = []
    for path in paths:
        if not path.is_file():
            continue
        try:
            rec = load_recording(path, allow_incomplete=True)
        except (RecordingError, OSError) as exc:
            if errors == "raise":
                raise
            records.append({"file": path.name, "error": str(exc)})
            continue
        m = rec.meta
        records.append({
            "file": path.name, "experiment": m["experiment"], "pendulum": m["pendulum"],
            "links": rec.links, "Kp1": m.get("Kp1", np.nan), "m0": m.get("m0", np.nan),
            "trial": m.get("trial"), "rows": len(rec), "duration": rec.duration, "rate": m["rate"],
            "incomplete": rec.incomplete, "error": "",
        })
    columns = list(_SUMMARY_COLUMNS) + (["error"] if errors == "report" else [])
    table = pd.DataFrame.from_records(records, columns=columns)
    for column in ("links", "trial", "rows"):
        table[column] = table[column].astype("Int64")
    return table


# ------------------------------------------------------------------ importers for other layouts

#: Header of the free-swing text layout read by :func:`import_free_swing_txt`.
FREE_SWING_TXT_HEADER: tuple[str, ...] = ("trigger_start_deg", "sample_rate", "duration_sec")
_PLAIN_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?\Z")
#: Largest free-swing text file read, bytes, and longest duration its line 2 may announce, s.
FREE_SWING_TXT_MAX_BYTES = 200 * 10**6
FREE_SWING_TXT_MAX_DURATION = 1e5
#: Largest pendulum angle (less ``zero_deg``) the importer takes, deg (about 2800 turns).
FREE_SWING_TXT_MAX_ANGLE = 1e6


def _txt_number(text: str, what: str, path: str, line: int) -> float:
    cell = text.strip()
    if not _PLAIN_NUMBER.match(cell):
        raise RecordingError(f"{what} must be a decimal number, got {_shorten(cell)!r}",
                             path=path, line=line)
    value = float(cell)
    if not math.isfinite(value):
        raise RecordingError(f"{what} must be finite, got {_shorten(cell)!r}", path=path,
                             line=line)
    return value


def import_free_swing_txt(
    path: str | os.PathLike,
    *,
    source: str,
    zero_deg: float = 0.0,
    sign: int = 1,
    rig: str = "real:unknown",
    allow_incomplete: bool = False,
    **meta: Any,
) -> Recording:
    """Read a pendulum free-swing text file (one encoder angle per line) as a Recording.

    The layout (that of the real free swing shipped in ``data/``, from a home-built rotary
    pendulum with an AS5600 encoder)::

        trigger_start_deg, sample_rate, duration_sec
        90, 1000, 5
        -90.36
        -90.64
        ...

    Line 1 is that header, line 2 its three values (trigger angle in deg, sample rate in Hz,
    duration in s), then exactly ``sample_rate * duration_sec`` lines with one pendulum
    angle each, in degrees; blank lines may only follow the last angle.

    The file holds the pendulum angle only. Nothing is invented silently; the metadata say
    what is what:

    - measured: ``theta2 = sign * (angle - zero_deg)`` converted to rad, and ``t = k /
      sample_rate`` (s) from the line number, starting at 0 when the trigger fired;
    - assumed: ``theta1 = 0`` and ``theta1_dot = 0`` (the arm held still) and ``u = 0`` V
      (no controller): those columns are constant zeros;
    - derived: ``theta2_dot = numpy.gradient(theta2, t)`` (second-order central differences
      of the quantized angle, first-order at the two ends), not measured.

    With the defaults the encoder's own zero and sign are kept (``encoder_zero: 0 deg``,
    ``encoder_sign: +1`` in the metadata): theta2 is then the encoder angle, not necessarily
    zero when hanging as the recording format's convention says; fit the rest angle as an
    offset (as :func:`labkit.fitting.pendulum_damping` does) or pass the hanging reading as
    ``zero_deg``. This function does I/O only; it does not estimate anything from the data.

    Parameters
    ----------
    path : str or path-like
        The text file.
    source : str
        Where the data come from (repository, file, commit, licence): ``meta["source"]``.
    zero_deg : float, optional
        Encoder reading (deg) taken as theta2 = 0. Default 0: the encoder's zero.
    sign : {1, -1}, optional
        +1 keeps the encoder's sense of rotation, -1 reverses it.
    rig : str, optional
        ``meta["rig"]``, ``"kind:id"`` (default ``"real:unknown"``).
    allow_incomplete : bool, optional
        Accept fewer angles than ``sample_rate * duration_sec`` (a truncated file) and mark
        the recording ``incomplete``. Default False: that is an error.
    **meta
        Further metadata (e.g. ``licence``, ``notes``, ``trial``), validated as usual.

    Returns
    -------
    Recording
        ``experiment: free_swing``, pendulum attached, controller off, all six columns (SI).

    Raises
    ------
    RecordingError
        A wrong header (one padded with trailing commas is named as such), a bad value on
        line 2 (``sample_rate`` above 1 MHz or ``duration_sec`` above
        :data:`FREE_SWING_TXT_MAX_DURATION` included), an angle that is not a finite decimal
        number (in degrees) or beyond :data:`FREE_SWING_TXT_MAX_ANGLE`, a blank line before
        the last angle, too many or (unless ``allow_incomplete``) too few angles; a file that
        is not UTF-8 text says what it is (a zip archive such as an ``.xlsx`` workbook,
        UTF-16 text, CR-only line ends). A UTF-8 byte-order mark is accepted, as by
        :func:`load_recording`. The message names the file and the line.
    FileNotFoundError
        The file does not exist.
    """
    path = _as_path(path, "path")
    name = str(path)
    if isinstance(sign, bool) or not isinstance(sign, Integral) or sign not in (1, -1):
        raise RecordingError(f"sign must be +1 or -1, got {sign!r}")
    if isinstance(zero_deg, bool) or not isinstance(zero_deg, Real) or not math.isfinite(
        zero_deg
    ):
        raise RecordingError(f"zero_deg must be a finite number of degrees, got {zero_deg!r}")
    allow_incomplete = _flag("allow_incomplete", allow_incomplete)
    layout = f"one angle per line after the header '{', '.join(FREE_SWING_TXT_HEADER)}'"
    size = path.stat().st_size
    if size > FREE_SWING_TXT_MAX_BYTES:
        raise RecordingError(
            f"the file has {size} bytes; a free-swing text file ({layout}) of "
            f"{FREE_SWING_TXT_MAX_BYTES // 10**6} MB or more is not one (millions of angles)",
            path=name)
    raw = path.read_bytes().removeprefix(_BOM)  # a BOM, as load_recording takes it
    what = _sniff(raw[:4096])
    if what is not None:
        raise RecordingError(
            f"not a UTF-8 text file: this file is {what}; save it as UTF-8 text ({layout})",
            path=name)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise RecordingError(
            f"not a UTF-8 text file ({exc.reason} at byte {exc.start}, line {line}); save it "
            f"as UTF-8 text ({layout})", path=name) from None
    if "\n" not in text and re.search(r"\r[^\r]", text):
        raise RecordingError(
            "the lines of this file end in CR only (the old Mac OS convention), so it reads "
            "as one line; save it again with LF (Unix) or CR LF (Windows) line ends",
            path=name)
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    lines = [ln[:-1] if ln.endswith("\r") else ln for ln in lines]
    if not lines or not text.strip():
        raise RecordingError("the file is empty", path=name)
    header = tuple(c.strip() for c in lines[0].split(","))
    if header != FREE_SWING_TXT_HEADER:
        padded = len(header) > 3 and header[:3] == FREE_SWING_TXT_HEADER and not any(
            header[3:])
        hint = (": the header is padded with empty cells (trailing commas, as a spreadsheet "
                "writes them); remove them, from line 2 too" if padded else "")
        raise RecordingError(
            f"expected the header '{', '.join(FREE_SWING_TXT_HEADER)}', got "
            f"{_shorten(lines[0])!r}{hint}", path=name, line=1,
        )
    if len(lines) < 2:
        raise RecordingError(
            "the file ends after its header: line 2 must hold the trigger angle, sample rate "
            "and duration", path=name,
        )
    cells = lines[1].split(",")
    if len(cells) != 3:
        raise RecordingError(
            f"line 2 must hold 3 comma-separated values ({', '.join(FREE_SWING_TXT_HEADER)}), "
            f"got {_shorten(lines[1])!r}", path=name, line=2,
        )
    trigger, rate, duration = (
        _txt_number(c, w, name, 2) for c, w in zip(cells, FREE_SWING_TXT_HEADER, strict=True)
    )
    if rate <= 0 or duration <= 0:
        raise RecordingError(
            f"sample_rate and duration_sec must be > 0, got {rate!r} Hz and {duration!r} s",
            path=name, line=2,
        )
    if rate > META_MAX["rate"] or duration > FREE_SWING_TXT_MAX_DURATION:
        raise RecordingError(
            f"sample_rate must be at most {META_MAX['rate']:g} Hz and duration_sec at most "
            f"{FREE_SWING_TXT_MAX_DURATION:g} s, got {rate!r} Hz and {duration!r} s (a "
            "unit slip? sample_rate is in Hz, duration_sec in s)", path=name, line=2,
        )
    expected = round(rate * duration)
    body = lines[2:]
    while body and not body[-1].strip():  # blank lines after the last angle
        body.pop()
    angles = np.empty(len(body))
    for i, cell in enumerate(body):
        line_no = i + 3
        if not cell.strip():
            raise RecordingError(
                "blank line among the angles (a lost sample?); each line after line 2 must "
                "hold one angle in degrees", path=name, line=line_no,
            )
        if i >= expected:
            raise RecordingError(
                f"more angles than sample_rate x duration_sec = {rate:g} Hz x {duration:g} s "
                f"= {expected} announce on line 2", path=name, line=line_no,
            )
        angles[i] = _txt_number(cell, "the pendulum angle (deg)", name, line_no)
    n = angles.size
    if n < expected and not allow_incomplete:
        raise RecordingError(
            f"line 2 announces {expected} angles ({rate:g} Hz x {duration:g} s) but the file "
            f"has {n}: it is truncated; pass allow_incomplete=True to import the {n} angles",
            path=name, line=len(lines) + 1,
        )
    if n < 2:
        raise RecordingError(f"a recording needs at least 2 angles, the file has {n}", path=name)
    with np.errstate(over="ignore", invalid="ignore"):
        shifted = angles - float(zero_deg)
    if not (np.abs(shifted) <= FREE_SWING_TXT_MAX_ANGLE).all():
        k = int(np.argmax(~(np.abs(shifted) <= FREE_SWING_TXT_MAX_ANGLE)))
        raise RecordingError(
            f"the angle {angles[k]!r} deg less zero_deg = {float(zero_deg)!r} deg is beyond "
            f"+-{FREE_SWING_TXT_MAX_ANGLE:g} deg (a pendulum angle in degrees is far smaller; "
            "encoder counts or another unit?)", path=name, line=k + 3)
    t = np.arange(n) / rate
    theta2 = sign * np.deg2rad(shifted)
    zeros = np.zeros(n)
    frame = pd.DataFrame({
        "t": t, "theta1": zeros, "theta2": theta2, "theta1_dot": zeros,
        "theta2_dot": np.gradient(theta2, t), "u": zeros,
    })
    info = {
        "controller": False,
        "rig": rig,
        "measured": "theta2 (encoder angle; deg in the file) and t (line number / sample_rate, "
        "0 when the trigger fired)",
        "assumed": "theta1 = 0 and theta1_dot = 0 (arm held still); u = 0 V (no controller)",
        "derived": "theta2_dot = numpy.gradient(theta2, t): central differences of the "
        "quantized angle, not measured",
        "encoder_zero": f"{float(zero_deg)!r} deg (theta2 = encoder_sign * (reading - "
        "encoder_zero); 0 keeps the encoder's zero, which need not be hanging)",
        "encoder_sign": "+1" if sign == 1 else "-1",
        "trigger_start": f"{trigger!r} deg (recording starts when the angle passes it)",
        "imported_from": f"{path.name} ({FREE_SWING_TXT_HEADER[0]} layout, {n} angles)",
    }
    if n < expected:
        info["incomplete"] = True
    try:
        return Recording(frame, {"experiment": "free_swing", "rate": rate, "pendulum": True,
                                 "source": source, **info, **meta})
    except RecordingError as exc:
        raise RecordingError(str(exc), path=name) from None


def _shorten(text: str, limit: int = 120) -> str:
    """``text`` cut to ``limit`` characters for an error message."""
    return text if len(text) <= limit else text[:limit] + f"... ({len(text)} characters)"

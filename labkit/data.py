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
   required. No other columns are allowed. Angles follow the handout (eq. (3)): ``theta2 = 0``
   hanging down, ``pi`` upright.
3. Then one row per sample: decimal numbers (``1.5``, ``-2e-3``), all finite, ``t`` strictly
   increasing; at least 2 rows. Every line ends with a line break (``\\n`` or ``\\r\\n``).
4. Two keys describe the file rather than the run and are not part of ``Recording.meta``:
   ``format`` (``labkit-recording 1``; optional, checked if present) and ``rows`` (optional;
   labkit writes it, and a file with fewer data rows than it declares is reported as
   truncated).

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
rate              Hz           nominal sample rate (> 0)
pendulum          bool         pendulum attached (theta2 columns present)
source            text         how the recording was made (free text, non-empty)
Kp1, Kp2          V/rad        proportional gains of the rig PD law, handout eq. (17)
Kd1, Kd2          V s/rad      derivative gains of handout eq. (17)
theta2_reference  text         ``down`` or ``up``: equilibrium the PD law's theta2 is
                               measured from
controller        on/off       whether the PD law was running
m0                kg           added mass on the arm (handout eq. (22)), >= 0
r0                m            radius at which m0 sits, >= 0
l1                m            arm length (> 0)
rig               text         ``kind:id``, e.g. ``sim:class-2026``, ``serial:/dev/ttyACM0``
created           text         ISO 8601 time stamp, e.g. ``2026-09-14T10:31:07+00:00``
labkit_version    text         labkit version that wrote the file
trial             int          trial number (>= 0)
incomplete        bool         a partial recording (e.g. the rig disconnected)
frames_lost       int          samples lost in transmission (>= 0)
notes             text         free text
seed              int          random seed of a simulated run (>= 0)
================  ===========  =============================================================

Any other key is kept as text (forward compatible). Text values are single lines; leading
and trailing spaces are dropped.

Functions
---------
:func:`load_recording`, :func:`save_recording`, :func:`parse_recording`,
:func:`format_recording`, :func:`list_recordings`, :func:`make_meta` and the
:class:`RecordingWriter` that appends samples as they arrive (used by the serial rig). This
module does I/O and validation only, no numerics.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from datetime import datetime
from numbers import Integral, Real
from typing import Any

import numpy as np
import pandas as pd

__all__ = [
    "COLUMNS",
    "EXPERIMENTS",
    "META_UNITS",
    "REQUIRED_META",
    "Recording",
    "RecordingError",
    "columns_for",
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
    "m0": "kg",
    "r0": "m",
    "l1": "m",
    "rate": "Hz",
}

#: Keys every recording must have.
REQUIRED_META: tuple[str, ...] = ("experiment", "rate", "pendulum", "source")

# kind of every known key; the order is the order keys are written in
_KINDS: dict[str, str] = {
    "experiment": "experiment",
    "rate": "float",
    "pendulum": "bool",
    "source": "str",
    "controller": "onoff",
    "Kp1": "float",
    "Kp2": "float",
    "Kd1": "float",
    "Kd2": "float",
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
_NONEMPTY_STR = {"source", "labkit_version"}
# keys that describe the file, not the run: handled by the reader/writer, never in meta
_FILE_KEYS = ("format", "rows")
FORMAT_ID = "labkit-recording 1"
_KEY_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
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


def columns_for(pendulum: bool) -> tuple[str, ...]:
    """Columns of a recording, in canonical order.

    Parameters
    ----------
    pendulum : bool
        Whether the pendulum is attached.

    Returns
    -------
    tuple of str
        ``("t", "theta1", "theta2", "theta1_dot", "theta2_dot", "u")`` with the pendulum,
        ``("t", "theta1", "theta1_dot", "u")`` without. Units in :data:`COLUMNS`.
    """
    return tuple(COLUMNS) if pendulum else _NO_PENDULUM


# ----------------------------------------------------------------------------- metadata values


def _bad(key: str, expected: str, value: Any) -> str:
    return f"metadata {key} must be {expected}, got {value!r}"


def _check_text(key: str, value: Any) -> str:
    if not isinstance(value, str):
        raise RecordingError(_bad(key, "text (str)", value))
    if "\n" in value or "\r" in value:
        raise RecordingError(f"metadata {key} must be a single line of text, got {value!r}")
    return value.strip()


def _normalize_value(key: str, value: Any) -> Any:
    """In-memory value of metadata ``key`` in its canonical Python type (raises RecordingError)."""
    kind = _KINDS.get(key, "str")
    if kind == "float":
        unit = META_UNITS[key]
        if isinstance(value, bool) or not isinstance(value, Real):
            raise RecordingError(_bad(key, f"a real number in {unit}", value))
        value = float(value)
        if not math.isfinite(value):
            raise RecordingError(_bad(key, f"a finite number in {unit}", value))
        rule = _FLOAT_RANGE.get(key)
        if (rule == ">= 0" and value < 0) or (rule == "> 0" and value <= 0):
            raise RecordingError(f"metadata {key} must be {rule} {unit}, got {value!r}")
        return value
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, Integral):
            raise RecordingError(_bad(key, "a whole number (int)", value))
        value = int(value)
        if value < 0:
            raise RecordingError(f"metadata {key} must be >= 0, got {value!r}")
        return value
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
    return out


# ------------------------------------------------------------------------------------ frame


def _first_bad_row(frame_values: np.ndarray, names: tuple[str, ...]) -> str | None:
    """Describe the first non-finite cell or non-increasing time, or None if all is well.

    Returns ``"<row>|<message>"`` so callers can map the 0-based row to a line number.
    """
    finite = np.isfinite(frame_values)
    if not finite.all():
        row, col = np.argwhere(~finite)[0]
        return f"{row}|{names[col]} is {float(frame_values[row, col])!r}; all values must be finite"
    t = frame_values[:, names.index("t")]
    steps = np.diff(t)
    if not (steps > 0).all():
        row = int(np.argmax(~(steps > 0))) + 1
        return (
            f"{row}|time must strictly increase, but t = {float(t[row])!r} s follows "
            f"t = {float(t[row - 1])!r} s"
        )
    return None


def _normalize_frame(frame: Any, pendulum: bool) -> pd.DataFrame:
    """Validated float64 copy of ``frame`` in canonical column order (raises RecordingError)."""
    if not isinstance(frame, pd.DataFrame):
        raise RecordingError(f"frame must be a pandas DataFrame, got {type(frame).__name__}")
    names = columns_for(pendulum)
    cols = list(frame.columns)
    dup = sorted({str(c) for c in cols if cols.count(c) > 1})
    if dup:
        raise RecordingError("duplicate column(s) " + ", ".join(dup))
    missing = [c for c in names if c not in cols]
    unknown = [str(c) for c in cols if c not in names]
    if missing or unknown:
        parts = []
        if missing:
            parts.append("missing column(s) " + ", ".join(missing))
        if unknown:
            parts.append("unknown column(s) " + ", ".join(unknown))
        state = "attached" if pendulum else "removed (pendulum: false)"
        raise RecordingError(
            "; ".join(parts) + f"; with the pendulum {state} the columns are "
            + ", ".join(names)
        )
    for c in names:
        dtype = frame[c].dtype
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
        ``theta2`` columns only when ``meta["pendulum"]`` is true. Numeric, finite, ``t``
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
        not strictly increase, there are fewer than 2 rows, or a metadata value has the
        wrong type or range. The message names the column, row or key.

    Notes
    -----
    Two recordings compare equal when their metadata are equal and their frames hold the
    same numbers (``DataFrame.equals``). Recordings are not hashable.
    """

    frame: pd.DataFrame
    meta: dict

    def __post_init__(self) -> None:
        meta = _normalize_meta(self.meta)
        object.__setattr__(self, "meta", meta)
        object.__setattr__(self, "frame", _normalize_frame(self.frame, meta["pendulum"]))

    __hash__ = None  # type: ignore[assignment]  # a DataFrame is mutable

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Recording):
            return NotImplemented
        return self.meta == other.meta and self.frame.equals(other.frame)

    def __repr__(self) -> str:
        pend = "pendulum attached" if self.pendulum else "pendulum removed"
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

        Raises
        ------
        RecordingError
            If the pendulum was removed (no ``theta2`` columns); use :meth:`arm_state`.
        """
        if not self.pendulum:
            raise RecordingError(
                "this recording has no theta2 columns (pendulum: false); use arm_state()"
            )
        return self.frame[["theta1", "theta2", "theta1_dot", "theta2_dot"]].to_numpy()

    def arm_state(self) -> np.ndarray:
        """Arm samples ``[theta1, theta1_dot]``, shape (n, 2), rad and rad/s."""
        return self.frame[["theta1", "theta1_dot"]].to_numpy()

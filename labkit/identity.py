"""Who the student is: one function, :func:`current_student`, for every notebook and command.

The id comes from, in this order:

1. the environment variable ``LABKIT_STUDENT`` (set by a TA, a test, or
   ``LABKIT_STUDENT=jdoe jupyter nbconvert --execute ...``);
2. ``JUPYTERHUB_USER`` (set by JupyterHub for every student's server, so a hub's students
   never type an id);
3. neither: the shared **class rig** (:data:`labkit.datasets.CLASS_RIG`), whose recordings
   ship in ``data/``. The notebooks say so in their output, so nobody mistakes it for their
   own rig.

Ids are normalized (:func:`normalize_id`): surrounding and inner white space removed, lower
case, so ``" JDoe "`` and ``"jdoe"`` are one student (and one simulated rig). An optional
**roster** (a TA's list of ids) turns an unknown id into a clear error listing the closest
matches (:mod:`difflib`), instead of silently giving the typo its own valid rig. The roster's
path comes from ``LABKIT_ROSTER``, else from the course configuration (:func:`roster_path`).

Roster files (:func:`load_roster`) are either plain text, one id per line (``#`` starts a
comment), or CSV with a header row naming an id column (``id``, ``student``, ``student_id``,
``username`` or ``user``; a first line that is one of these names alone is such a header;
nbgrader's ``nbgrader export`` / ``db student list`` CSV has
``id``). The course configuration is a TOML file, ``labkit_course.toml``, from
``LABKIT_COURSE_CONFIG`` or the first one found in the working folder or above it, with a
``roster = "roster.csv"`` key (relative to the configuration file).

This module does I/O and validation only; it knows nothing of rigs or notebooks.
"""

from __future__ import annotations

import csv
import difflib
import io
import os
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

__all__ = [
    "CLASS_RIG",
    "STUDENT_ENV",
    "HUB_ENV",
    "ROSTER_ENV",
    "COURSE_CONFIG_ENV",
    "COURSE_CONFIG_NAME",
    "IdentityError",
    "Student",
    "normalize_id",
    "load_roster",
    "roster_path",
    "check_roster",
    "current_student",
    "rig_url",
]

#: The shared class rig's id (same value as :data:`labkit.datasets.CLASS_RIG`).
CLASS_RIG = "class-rig"
#: Environment variables, in the order they are read.
STUDENT_ENV = "LABKIT_STUDENT"
HUB_ENV = "JUPYTERHUB_USER"
#: Environment variable with the path of the roster file.
ROSTER_ENV = "LABKIT_ROSTER"
#: Environment variable with the path of the course configuration, and its default name.
COURSE_CONFIG_ENV = "LABKIT_COURSE_CONFIG"
COURSE_CONFIG_NAME = "labkit_course.toml"

_ID_COLUMNS = ("id", "student", "student_id", "username", "user")
_VALID = re.compile(r"[a-z0-9][a-z0-9._@+-]*\Z")
_MAX_LEN = 64


class IdentityError(ValueError):
    """A student id or a roster is not usable; the message says what and where."""

    def _render_traceback_(self) -> list[str]:  # IPython shows this one line, no traceback
        return [f"\x1b[31m{type(self).__name__}\x1b[0m: {self}"]


@dataclass(frozen=True)
class Student:
    """Who runs the notebook.

    Attributes
    ----------
    id : str
        The normalized id (:data:`CLASS_RIG` when none is set).
    source : str
        Where it came from: ``"LABKIT_STUDENT"``, ``"JUPYTERHUB_USER"``, ``"argument"`` or
        ``"default"`` (the class rig).
    roster : str or None
        The roster file the id was checked against, if any.
    """

    id: str
    source: str
    roster: str | None = None

    @property
    def is_class_rig(self) -> bool:
        """True when no id was set (the shared class rig and its shipped data)."""
        return self.source == "default"

    @property
    def live(self) -> bool:
        """The notebooks' default mode: live on the student's own rig when an id is set."""
        return not self.is_class_rig

    @property
    def rig_url(self) -> str:
        """``sim://?student=ID``: this student's simulated rig."""
        return rig_url(self.id)

    def describe(self, live: bool | None = None) -> str:
        """One line for a notebook's output: who, from where, and which data.

        Parameters
        ----------
        live : bool, optional
            The mode the notebook actually runs in (default :attr:`live`): a student with an
            id may switch back to the shipped data.
        """
        live = self.live if live is None else live
        if self.is_class_rig:
            return (f"no student id set ({STUDENT_ENV}, {HUB_ENV}): working on the shared class "
                    f"rig {CLASS_RIG!r} and its shipped recordings in data/, not on your own rig")
        checked = f", on the roster {self.roster}" if self.roster else ""
        who = f"student {self.id!r} (from {self.source}{checked})"
        if live:
            return f"{who}: live mode, your own simulated rig {self.rig_url}"
        return (f"{who}: LIVE = False, so this notebook works on the shared class rig's shipped "
                f"recordings, not on your own rig")


def normalize_id(value: object, *, where: str = "student id") -> str:
    """A student id in its one spelling: white space removed, lower case.

    Parameters
    ----------
    value : str
        The id as typed or as the environment gives it.
    where : str, optional
        Where it came from, for the error message (e.g. ``"LABKIT_STUDENT"``).

    Returns
    -------
    str
        Letters, digits and ``. _ @ + -``, starting with a letter or digit, at most 64 long.

    Raises
    ------
    IdentityError
        Not a string, empty, or with other characters (the message names them).
    """
    if not isinstance(value, str):
        raise IdentityError(f"{where} must be text such as 'jdoe', got {value!r}")
    text = "".join(value.split()).lower()
    if not text:
        raise IdentityError(f"{where} is empty; give an id such as 'jdoe'")
    if len(text) > _MAX_LEN or not _VALID.match(text):
        bad = sorted({c for c in text if not re.match(r"[a-z0-9._@+-]", c)})
        detail = (f"characters {''.join(bad)!r} are not allowed" if bad else
                  f"it must start with a letter or digit and be at most {_MAX_LEN} long")
        raise IdentityError(
            f"{where} {value!r} is not a valid student id: {detail} (use letters, digits and "
            ". _ @ + -)")
    return text


def load_roster(path: str | os.PathLike) -> tuple[str, ...]:
    """Read a roster: plain text (one id per line) or CSV with an id column.

    Parameters
    ----------
    path : path-like
        The file.

    Returns
    -------
    tuple of str
        Normalized ids in file order.

    Raises
    ------
    IdentityError
        Missing or unreadable file, a CSV without an id column, an invalid or repeated id,
        no ids at all; the message names the file and the line.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise IdentityError(f"roster {p}: no such file (set {ROSTER_ENV} or the course "
                            f"configuration's 'roster' to an existing file)") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise IdentityError(f"roster {p}: cannot be read ({exc})") from None
    lines = [(n, line) for n, line in enumerate(text.splitlines(), 1)
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise IdentityError(f"roster {p}: holds no student ids (one per line, or CSV with an "
                            f"{'/'.join(_ID_COLUMNS)} column)")
    entries: list[tuple[int, str]] = []
    first = lines[0][1]
    if "," in first or first.strip().lower() in _ID_COLUMNS:  # CSV (maybe one column)
        rows = list(csv.reader(io.StringIO("\n".join(line for _, line in lines))))
        header = [h.strip().lower() for h in rows[0]]
        column = next((header.index(c) for c in _ID_COLUMNS if c in header), None)
        if column is None:
            raise IdentityError(
                f"roster {p}, line {lines[0][0]}: a CSV roster needs a header with one of the "
                f"columns {', '.join(_ID_COLUMNS)}; found {', '.join(header) or 'nothing'}")
        for (n, _), row in zip(lines[1:], rows[1:], strict=True):
            if column >= len(row) or not row[column].strip():
                raise IdentityError(f"roster {p}, line {n}: no value in column "
                                    f"{header[column]!r}")
            entries.append((n, row[column]))
    else:
        entries = [(n, line) for n, line in lines]
    out: dict[str, int] = {}
    for n, raw in entries:
        sid = normalize_id(raw, where=f"roster {p}, line {n}:")
        if sid in out:
            raise IdentityError(f"roster {p}, line {n}: {sid!r} appears twice (first on line "
                                f"{out[sid]}; ids are compared without case and spaces)")
        out[sid] = n
    if not out:
        raise IdentityError(f"roster {p}: the CSV has a header but no student rows")
    return tuple(out)


def _course_config(environ: Mapping[str, str], cwd: Path) -> Path | None:
    if environ.get(COURSE_CONFIG_ENV):
        p = Path(environ[COURSE_CONFIG_ENV])
        if not p.is_file():
            raise IdentityError(f"{COURSE_CONFIG_ENV}={p}: no such course configuration file")
        return p
    for folder in (cwd, *cwd.parents):
        p = folder / COURSE_CONFIG_NAME
        if p.is_file():
            return p
    return None


def roster_path(environ: Mapping[str, str] | None = None,
                cwd: str | os.PathLike | None = None) -> Path | None:
    """The roster's path: ``LABKIT_ROSTER``, else the course configuration's ``roster``.

    Parameters
    ----------
    environ : mapping, optional
        Environment (default ``os.environ``).
    cwd : path-like, optional
        Where to start looking for ``labkit_course.toml`` (default the working folder).

    Returns
    -------
    Path or None
        None when there is no roster (any id is accepted).

    Raises
    ------
    IdentityError
        The configuration file does not parse, or its ``roster`` is not text.
    """
    environ = os.environ if environ is None else environ
    if environ.get(ROSTER_ENV):
        return Path(environ[ROSTER_ENV])
    config = _course_config(environ, Path(cwd) if cwd is not None else Path.cwd())
    if config is None:
        return None
    try:
        doc = tomllib.loads(config.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise IdentityError(f"course configuration {config}: does not parse as TOML ({exc})") \
            from None
    roster = doc.get("roster")
    if roster is None:
        return None
    if not isinstance(roster, str) or not roster.strip():
        raise IdentityError(f"course configuration {config}: 'roster' must be a file name "
                            f"(text), got {roster!r}")
    p = Path(roster)
    return p if p.is_absolute() else config.parent / p


def check_roster(student: str, roster: Sequence[str], *, where: str = "the roster") -> str:
    """``student`` normalized, if it is on ``roster``; else an error with the closest ids.

    Raises
    ------
    IdentityError
        The id is not on the roster: the message lists up to three close matches.
    """
    sid = normalize_id(student)
    if sid in roster:
        return sid
    close = difflib.get_close_matches(sid, list(roster), n=3, cutoff=0.6)
    hint = (f"closest: {', '.join(close)}" if close else
            f"no id there is close to it ({len(roster)} ids)")
    raise IdentityError(f"student id {sid!r} is not on {where}; {hint}. Check the spelling "
                        f"(or ask your TA to add you)")


def current_student(student: str | None = None, *, environ: Mapping[str, str] | None = None,
                    roster: str | os.PathLike | Sequence[str] | None = None,
                    cwd: str | os.PathLike | None = None) -> Student:
    """Decide who the student is (see the module docstring for the order).

    Parameters
    ----------
    student : str, optional
        An explicit id (a TA's command line); it wins over the environment.
    environ : mapping, optional
        Environment (default ``os.environ``).
    roster : path-like or sequence of str, optional
        A roster file or a list of ids; default: :func:`roster_path`'s file, if any.
    cwd : path-like, optional
        Where to look for the course configuration (default the working folder).

    Returns
    -------
    Student
        The class rig (``source="default"``) when no id is set; the class rig is never
        checked against the roster.

    Raises
    ------
    IdentityError
        An invalid id, an id not on the roster (closest matches listed), a bad roster.
    """
    environ = os.environ if environ is None else environ
    if student is not None:
        raw, source = student, "argument"
    elif environ.get(STUDENT_ENV, "").strip():
        raw, source = environ[STUDENT_ENV], STUDENT_ENV
    elif environ.get(HUB_ENV, "").strip():
        raw, source = environ[HUB_ENV], HUB_ENV
    else:
        return Student(CLASS_RIG, "default")
    sid = normalize_id(raw, where=source if source != "argument" else "student id")
    if roster is None:
        roster = roster_path(environ, cwd)
    if roster is None:
        return Student(sid, source)
    if isinstance(roster, str | os.PathLike):
        ids, where = load_roster(roster), f"the roster {roster}"
        label: str | None = str(roster)
    else:
        ids = tuple(normalize_id(r, where="roster entry") for r in roster)
        where, label = "the roster", "the given list"
    return Student(check_roster(sid, ids, where=where), source, label)


def rig_url(student: str) -> str:
    """The simulated rig of one student, ``sim://?student=ID`` (the id URL-quoted)."""
    return f"sim://?student={quote(normalize_id(student), safe='')}"

"""What a TA sees of a submission before grading it: the self-checks of each exercise.

``labkit grade-summary SUBMISSION...`` executes student notebooks (a temporary copy, errors
allowed, so one wrong answer does not hide the rest) and lists every exercise:

========  ===============================================================================
status    meaning
========  ===============================================================================
ok        the check cell printed ``[ok] ...`` (:class:`labkit.checks.CheckResult`)
todo      the check printed ``[todo] ...``: the placeholder ``...`` is still there
wrong     the check raised :class:`labkit.checks.AnswerError` (or another AssertionError):
          the message says what is wrong
error     the check cell raised another exception (often a name an earlier cell failed
          to define), or ran past the time limit (``CellTimeoutError``)
not run   the check cell has no output (the kernel died before it, or the notebook was
          summarized with ``--no-execute`` without having been run)
written   a written answer (nbgrader "manually graded answer" cell) that has text
blank     a written answer still holding the stub
========  ===============================================================================

Exercises are identified by the nbgrader ``grade_id`` of their grade cell, the id nbgrader's
gradebook uses. The summary is the students' self-checks, not the grade: nbgrader's
``autograde`` also runs the hidden tests (docs/ta-guide.md).

This module reads notebooks and runs kernels only at its edges (:func:`read_notebook`,
:func:`execute_notebook`, :func:`grade_summary`); :func:`summarize` and the formatters are plain
functions of a notebook's cells. It computes nothing numerical.
"""

from __future__ import annotations

import csv
import io
import json
import os
import re
import shutil
import subprocess
import tempfile
import warnings
from collections import Counter
from dataclasses import astuple, dataclass, fields
from pathlib import Path

__all__ = [
    "GradingError",
    "ExerciseResult",
    "STATUSES",
    "read_notebook",
    "check_labkit_notebook",
    "summarize",
    "classify_check_outputs",
    "execute_notebook",
    "student_from_path",
    "grade_summary",
    "format_table",
    "to_csv",
]

#: Every status :func:`summarize` gives, in the order the counts are printed.
STATUSES = ("ok", "todo", "wrong", "error", "not run", "written", "blank")

#: How a check's printed line starts (``repr`` of :class:`labkit.checks.CheckResult`).
_MARK = re.compile(r"^\s*\[(ok|todo|wrong|partial)\]\s*(.*)$")
#: Exceptions that mean "the answer is wrong" rather than "the notebook broke".
_WRONG = ("AnswerError", "AssertionError")
#: Written-answer stubs (labkit.release.TEXT_STUB and nbgrader's default).
_TEXT_STUBS = ("_YOUR ANSWER HERE_", "YOUR ANSWER HERE")
_ANSI = re.compile(r"\x1b\[[0-9;]*m")
#: The nbgrader course layout: .../<submitted|autograded|feedback>/<student>/<assignment>/x
_NBGRADER_STEPS = ("submitted", "autograded", "feedback")


class GradingError(ValueError):
    """A submission cannot be summarized (not a notebook, not a labkit notebook, ...)."""


@dataclass(frozen=True)
class ExerciseResult:
    """One exercise of one notebook.

    Attributes
    ----------
    notebook : str
        The notebook's path as given.
    student : str
        The student's id ("" when unknown).
    exercise : str
        The nbgrader ``grade_id`` of the exercise's grade cell (``ex2-check``).
    points : float
        The points nbgrader gives the cell.
    status : str
        One of :data:`STATUSES`.
    message : str
        The check's message (for ``wrong``: the AnswerError's text).
    """

    notebook: str
    student: str
    exercise: str
    points: float
    status: str
    message: str


def _nbformat():
    import nbformat  # lazily: about a second to import

    return nbformat


def read_notebook(path: str | os.PathLike):
    """Read a notebook file (nbformat 4), or raise :class:`GradingError` saying why not.

    Parameters
    ----------
    path : path-like
        An ``.ipynb`` file.

    Returns
    -------
    nbformat.NotebookNode
    """
    path = Path(path)
    if not path.exists():
        raise GradingError(f"{path}: no such file")
    if path.is_dir():
        raise GradingError(f"{path}: is a folder; give the notebook files (*.ipynb) in it")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise GradingError(f"{path}: cannot be read as a notebook ({exc})") from None
    try:  # plain JSON first: quick, and a clear message for a file that is no notebook
        raw = json.loads(text)
    except ValueError as exc:
        raise GradingError(f"{path}: not a Jupyter notebook (not JSON: {exc})") from None
    if not isinstance(raw, dict) or "cells" not in raw or "nbformat" not in raw:
        raise GradingError(
            f"{path}: not a Jupyter notebook (JSON without 'cells' and 'nbformat')"
        )
    try:
        with warnings.catch_warnings():  # e.g. nbformat's MissingIDFieldWarning: not ours to fix
            warnings.simplefilter("ignore")
            nb = _nbformat().reads(text, as_version=4)
    except Exception as exc:  # nbformat raises several types for a broken file
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise GradingError(
            f"{path}: not a Jupyter notebook (expected .ipynb JSON: {first})"
        ) from None
    if not isinstance(nb.get("cells"), list):
        raise GradingError(f"{path}: not a Jupyter notebook (no 'cells' list)")
    return nb


def _grade_cells(nb) -> list[tuple[int, dict, object]]:
    out = []
    for index, cell in enumerate(nb.cells):
        grading = cell.get("metadata", {}).get("nbgrader", {})
        if grading.get("grade") and grading.get("grade_id"):
            out.append((index, grading, cell))
    return out


def check_labkit_notebook(nb, where: str = "notebook") -> None:
    """Raise :class:`GradingError` unless ``nb`` is a labkit exercise notebook.

    A labkit notebook imports ``labkit`` and has nbgrader grade cells (each with a
    ``grade_id``): a student notebook from ``notebooks/``, a submission of one, or a
    solution notebook.
    """
    grade = _grade_cells(nb)
    uses_labkit = any(
        cell.cell_type == "code" and re.search(r"^\s*(from|import)\s+labkit\b", cell.source, re.M)
        for cell in nb.cells
    )
    if not grade or not uses_labkit:
        lacks = "nbgrader grade cells" if not grade else "an import of labkit"
        raise GradingError(
            f"{where}: not a labkit notebook (it has no {lacks}); give a student notebook "
            "from notebooks/ or a submission of one"
        )


def _output_text(output) -> str:
    if output.get("output_type") == "stream":
        return output.get("text", "")
    if output.get("output_type") in ("execute_result", "display_data"):
        return output.get("data", {}).get("text/plain", "")
    return ""


def classify_check_outputs(outputs) -> tuple[str, str]:
    """Status and message of one executed check cell from its outputs.

    Parameters
    ----------
    outputs : list of dict
        The cell's nbformat outputs.

    Returns
    -------
    (status, message) : tuple of str
        ``wrong`` / ``error`` when the cell raised (message: the exception's text), else the
        marks of its printed lines: ``ok`` when every marked line is ``[ok]``, ``todo`` when
        one is ``[todo]``, ``wrong`` when one is ``[wrong]`` or ``[partial]``; ``not run``
        without any output; ``error`` when it printed but no marked line.
    """
    if not outputs:
        return "not run", "the check cell has no output (it was not executed)"
    errors = [o for o in outputs if o.get("output_type") == "error"]
    # a time-out gives the kernel's KeyboardInterrupt and nbclient's CellTimeoutError
    errors.sort(key=lambda o: o.get("ename") != "CellTimeoutError")
    if errors:
        name = errors[0].get("ename", "Error")
        value = _ANSI.sub("", str(errors[0].get("evalue", ""))).strip()
        if name in _WRONG:
            return "wrong", value or f"{name} (no message)"
        if name == "KeyboardInterrupt":
            return "error", "KeyboardInterrupt: the cell was interrupted (a time-out?)"
        return "error", f"{name}: {value}" if value else name
    marks: list[tuple[str, str]] = []
    for output in outputs:
        for line in _ANSI.sub("", _output_text(output)).splitlines():
            match = _MARK.match(line)
            if match:
                marks.append((match.group(1), match.group(2).strip()))
    if not marks:
        text = " ".join(_output_text(o).strip() for o in outputs).strip()
        return "error", f"the check printed no [ok]/[todo] line: {text[:200]!r}"
    kinds = {kind for kind, _ in marks}
    status = "wrong" if kinds & {"wrong", "partial"} else "todo" if "todo" in kinds else "ok"
    message = "; ".join(msg for kind, msg in marks if status == "ok" or kind != "ok")
    return status, message


def _written(cell) -> tuple[str, str]:
    text = cell.source
    for marker in ("### BEGIN SOLUTION", "### END SOLUTION"):
        text = text.replace(marker, "")
    for stub in _TEXT_STUBS:
        text = text.replace(stub, "")
    words = len(text.split())
    if not words:
        return "blank", "written answer still empty (grade it by hand)"
    return "written", f"written answer, {words} words (grade it by hand)"


def summarize(nb, *, notebook: str = "", student: str = "") -> list[ExerciseResult]:
    """Every exercise of an executed labkit notebook, from its stored outputs.

    Parameters
    ----------
    nb : nbformat.NotebookNode
        An executed notebook (see :func:`execute_notebook`).
    notebook, student : str
        Copied into each result.

    Returns
    -------
    list of ExerciseResult
        One per nbgrader grade cell, in notebook order.

    Raises
    ------
    GradingError
        The notebook is not a labkit notebook.
    """
    check_labkit_notebook(nb, notebook or "notebook")
    results = []
    for _, grading, cell in _grade_cells(nb):
        if cell.cell_type == "code":
            status, message = classify_check_outputs(cell.get("outputs", []))
        else:
            status, message = _written(cell)
        points = float(grading.get("points") or 0.0)
        results.append(
            ExerciseResult(notebook, student, grading["grade_id"], points, status, message)
        )
    return results


def execute_notebook(nb, *, cwd: str | os.PathLike, timeout: float = 300.0, env=None):
    """Run every cell of ``nb`` in a fresh kernel, errors allowed, and return it.

    Parameters
    ----------
    nb : nbformat.NotebookNode
        Changed in place: its stored outputs are cleared, then replaced by this run's.
    cwd : path-like
        The kernel's working directory (the notebook's folder, or a copy of it).
    timeout : float
        Seconds per cell; a cell that takes longer is interrupted and gets a
        ``CellTimeoutError`` output, and the cells after it still run.
    env : dict, optional
        The kernel's environment (default: this process's).

    Returns
    -------
    nbformat.NotebookNode
    """
    from nbclient import NotebookClient
    from nbclient.exceptions import DeadKernelError
    from nbformat.v4 import new_output

    def record_timeout(cell, cell_index, execute_reply):
        # nbclient reports a time-out in the reply only; put it in the cell for summarize()
        content = (execute_reply or {}).get("content", {})
        if content.get("ename") == "CellTimeoutError":
            cell.outputs.append(
                new_output(
                    "error", ename=content["ename"], evalue=content["evalue"], traceback=[]
                )
            )

    for cell in nb.cells:  # outputs stored by the student never pass for this run's
        if cell.cell_type == "code":
            cell.outputs, cell.execution_count = [], None
    client = NotebookClient(
        nb,
        on_cell_executed=record_timeout,
        timeout=timeout,
        interrupt_on_timeout=True,
        error_on_timeout={
            "ename": "CellTimeoutError",
            "evalue": f"the cell ran longer than {timeout:g} s and was stopped",
            "traceback": [],
        },
        allow_errors=True,
        store_widget_state=True,
        kernel_name=nb.metadata.get("kernelspec", {}).get("name", "python3"),
        resources={"metadata": {"path": str(cwd)}},
    )
    try:
        # the kernel process's own log (a warning about local TCP) is noise on a TA's screen;
        # what the cells print reaches the notebook, not this stream
        client.execute(env=dict(os.environ if env is None else env), stderr=subprocess.DEVNULL)
    except DeadKernelError:
        pass  # the kernel died (memory, a crash): the cells after it stay "not run"
    return nb


def student_from_path(path: str | os.PathLike) -> str:
    """The student id of a file in an nbgrader course layout, else "".

    ``course/submitted/jdoe/pendulum/01.ipynb`` (also ``autograded/``, ``feedback/``) gives
    ``"jdoe"``.
    """
    parts = Path(path).resolve().parts
    for i in range(len(parts) - 3, -1, -1):
        if parts[i] in _NBGRADER_STEPS and i + 3 < len(parts):
            return parts[i + 1]
    return ""


def _copy_folder(src: Path, dst: Path) -> None:
    """Copy the files a notebook may read beside it (results files, data), not hidden ones."""
    shutil.copytree(
        src,
        dst,
        dirs_exist_ok=True,
        ignore=lambda folder, names: [n for n in names if n.startswith(".")],
    )


def grade_summary(
    paths,
    *,
    execute: bool = True,
    timeout: float = 300.0,
    student: str | None = None,
    progress=None,
) -> list[ExerciseResult]:
    """The exercises of each submission (``labkit grade-summary``).

    Parameters
    ----------
    paths : iterable of path-like
        Student notebooks (``.ipynb``). Notebooks in one folder run in one temporary copy of
        that folder, in name order, so notebook 02 finds what 01 saved; the originals are
        never written to.
    execute : bool
        Run each notebook first (default); False summarizes the stored outputs as they are.
    timeout : float
        Seconds per cell when executing.
    student : str, optional
        The student id to run as (``LABKIT_STUDENT`` in the kernel). Default: the id in an
        nbgrader course path (``submitted/<id>/...``), else the environment's.
    progress : callable, optional
        Called with each path before it is run (for a progress line).

    Returns
    -------
    list of ExerciseResult

    Raises
    ------
    GradingError
        A path is missing, not a notebook, or not a labkit notebook (checked for every path
        before anything runs).
    """
    paths = [Path(p) for p in paths]
    if not paths:
        raise GradingError("no submissions given")
    notebooks = []
    for path in paths:
        nb = read_notebook(path)
        check_labkit_notebook(nb, str(path))
        notebooks.append((path, nb))
    results: list[ExerciseResult] = []
    by_folder: dict[Path, list] = {}
    for path, nb in notebooks:
        by_folder.setdefault(path.resolve().parent, []).append((path, nb))
    for folder, items in by_folder.items():
        items.sort(key=lambda item: item[0].name)
        with tempfile.TemporaryDirectory(prefix="lkg-") as scratch:
            workdir = Path(scratch) / "nb"
            if execute:
                _copy_folder(folder, workdir)
            for path, nb in items:
                who = student if student is not None else student_from_path(path)
                if execute:
                    if progress is not None:
                        progress(path)
                    env = dict(os.environ)
                    if who:
                        env["LABKIT_STUDENT"] = who
                    execute_notebook(nb, cwd=workdir, timeout=timeout, env=env)
                who = who or os.environ.get("LABKIT_STUDENT", "")
                results.extend(summarize(nb, notebook=str(path), student=who))
    return results


def format_table(results: list[ExerciseResult]) -> str:
    """A plain-text table of the results, a count line after each notebook's rows."""
    if not results:
        return "(no exercises)"
    show_student = any(r.student for r in results)
    header = (["student"] if show_student else []) + ["notebook", "exercise", "pts", "status"]
    rows = []
    for r in results:
        row = [r.student] if show_student else []
        row += [Path(r.notebook).name, r.exercise, f"{r.points:g}", r.status]
        rows.append((row, r.message))
    widths = [max(len(h), *(len(row[i]) for row, _ in rows)) for i, h in enumerate(header)]

    def line(cells, message):
        return "  ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)) + "  " + message

    out = [line(header, "message"), line(["-" * w for w in widths], "-------")]
    for i, (row, message) in enumerate(rows):
        out.append(line(row, message))
        last = i == len(rows) - 1 or (
            results[i + 1].notebook != results[i].notebook
            or results[i + 1].student != results[i].student
        )
        if last:
            mine = [
                r
                for r in results
                if r.notebook == results[i].notebook and r.student == results[i].student
            ]
            counts = Counter(r.status for r in mine)
            summary = ", ".join(f"{counts[s]} {s}" for s in STATUSES if counts[s])
            out.append(f"  -> {Path(results[i].notebook).name}: {summary}")
    return "\n".join(out)


def to_csv(results: list[ExerciseResult]) -> str:
    """The results as CSV text, one row per exercise, a header row first."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow([f.name for f in fields(ExerciseResult)])
    for r in results:
        writer.writerow(astuple(r))
    return buffer.getvalue()

"""nbgrader's autograde run as each submission's student (docs/course/nbgrader_config.py).

One job: the kernel that grades a submission starts with ``LABKIT_STUDENT`` set to that
submission's student id, so the notebooks analyse that student's rig and data and the hidden
tests compare with what those data give. Kept out of :mod:`labkit.grading` so that the
``labkit`` command does not import nbconvert to start.
"""

from __future__ import annotations

import os

from nbconvert.preprocessors import Preprocessor

__all__ = ["RestoreStudentEnvironment", "StudentEnvironment", "autograde_preprocessors"]

# nbgrader (docs/course/nbgrader_config.py): autograde each submission as its student, so
# that the notebooks' identity (LABKIT_STUDENT) picks that student's rig and data. This is a
# preprocessor, not Autograde's pre_convert_hook: the hook is given the --student option as
# typed (the glob "*" for a plain `nbgrader autograde ps1`), while a preprocessor sees each
# notebook's own student, taken by nbgrader from the submission's path.


class StudentEnvironment(Preprocessor):
    """nbgrader Autograde preprocessor, placed before ``Execute``: the kernel that grades a
    submission starts with ``LABKIT_STUDENT`` set to that submission's student id
    (``resources["nbgrader"]["student"]``); :class:`RestoreStudentEnvironment` after it puts
    back the grader's own value."""

    saved: list = []  # the grader's values, a stack (a class attribute: one grading process)

    def preprocess(self, nb, resources):
        student = (resources.get("nbgrader") or {}).get("student")
        if not isinstance(student, str) or not student or any(ch in student for ch in "*?["):
            raise ValueError(f"nbgrader gave no student id for this notebook (got {student!r}); "
                             "labkit cannot pick the student's rig")
        StudentEnvironment.saved.append(os.environ.get("LABKIT_STUDENT"))
        os.environ["LABKIT_STUDENT"] = student
        return nb, resources


class RestoreStudentEnvironment(Preprocessor):
    """nbgrader Autograde preprocessor after ``Execute``: undo :class:`StudentEnvironment`."""

    def preprocess(self, nb, resources):
        previous = StudentEnvironment.saved.pop() if StudentEnvironment.saved else None
        if previous is None:
            os.environ.pop("LABKIT_STUDENT", None)
        else:
            os.environ["LABKIT_STUDENT"] = previous
        return nb, resources


def autograde_preprocessors() -> list:
    """nbgrader's own Autograde preprocessors with :class:`StudentEnvironment` before them
    and :class:`RestoreStudentEnvironment` after the kernel's run (for
    ``c.Autograde.autograde_preprocessors``)."""
    from nbgrader.converters import Autograde
    from nbgrader.preprocessors import Execute

    default = list(Autograde.class_traits()["autograde_preprocessors"].default())
    at = default.index(Execute) + 1
    return [StudentEnvironment, *default[:at], RestoreStudentEnvironment, *default[at:]]

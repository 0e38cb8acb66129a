"""nbgrader configuration of the ME 96 rotary pendulum course (labkit).

Copy this file into the course folder (docs/ta-guide.md): the folder holding ``source/``,
``release/``, ``submitted/``, ``autograded/``, ``feedback/`` and nbgrader's ``gradebook.db``.
The assignment ``pendulum`` is the four notebooks of ``solutions/`` (copied or linked to
``source/pendulum/``). With these settings ``nbgrader generate_assignment pendulum`` gives the
same cells as labkit's own release (``make notebooks``, ``labkit/release.py``), and
``nbgrader autograde pendulum`` runs each student's notebooks as that student
(``LABKIT_STUDENT``), so that they analyse that student's own rig and data.
"""

import os
from pathlib import Path

from labkit.autograde import autograde_preprocessors
from labkit.release import CODE_STUB, TEXT_STUB

c = get_config()  # noqa: F821 (nbgrader provides it)

c.CourseDirectory.course_id = "me96-pendulum"
# The course folder: LABKIT_COURSE_DIR, else the folder of this file (so nbgrader finds its
# folders from anywhere with --config), else the working directory.
_here = globals().get("__file__")
c.CourseDirectory.root = os.environ.get(
    "LABKIT_COURSE_DIR", str(Path(_here).resolve().parent) if _here else os.getcwd()
)

# Student versions exactly as labkit's release makes them: the same stubs, markers only in
# cells marked as nbgrader solution / grade cells.
c.ClearSolutions.code_stub = {"python": CODE_STUB}
c.ClearSolutions.text_stub = TEXT_STUB
c.ClearSolutions.enforce_metadata = True
c.ClearHiddenTests.enforce_metadata = True
# Check cells are read-only, and autograde restores them from the gradebook whatever a
# student did to them (nbgrader's OverwriteCells).
c.LockCells.lock_grade_cells = True
c.LockCells.lock_readonly_cells = True
c.LockCells.lock_solution_cells = True

# Autograde: each notebook with a fresh kernel in the student's autograded folder; 5 min per
# cell at most (a live rig capture takes well under a minute).
c.Execute.timeout = 300
c.Execute.interrupt_on_timeout = True
# Each submission's kernel runs as its student (LABKIT_STUDENT = the submission's id, from its
# path), so the notebooks analyse that student's rig and data: nbgrader's own preprocessors
# with labkit's StudentEnvironment before Execute and RestoreStudentEnvironment after it.
c.Autograde.autograde_preprocessors = autograde_preprocessors()

# Where release_assignment / collect exchange files on a shared machine or hub (a folder
# every student can write to); the nbgrader default, stated so a TA knows where to change it.
c.Exchange.root = os.environ.get("LABKIT_EXCHANGE", "/srv/nbgrader/exchange")

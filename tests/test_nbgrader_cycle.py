"""The whole nbgrader cycle in a scratch course, with the course config that ships.

``generate_assignment`` of all four solution notebooks gives the cells of notebooks/; then one
notebook (the prelab, 00: the quickest to execute and independent of any rig) goes through
``autograde`` for a correct, a partly wrong and a blank submission with the expected scores,
``generate_feedback`` and ``export``. Autograding all four notebooks for three students would
take about five minutes on this 2-core machine.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "docs" / "course" / "nbgrader_config.py"
NOTEBOOK = "00_prelab_derivation"
ASSIGNMENT = "pendulum"

pytestmark = pytest.mark.slow


def _nbgrader(course: Path, *args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    # nbgrader upgrades its gradebook with the alembic executable of its own environment
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.pop("LABKIT_STUDENT", None)
    proc = subprocess.run(
        [sys.executable, "-m", "nbgrader", *args],
        cwd=course,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )
    assert proc.returncode == 0, f"nbgrader {' '.join(args)} failed:\n{proc.stderr[-3000:]}"
    return proc


def _strip_markers(source: str) -> str:
    lines = [
        line
        for line in source.splitlines()
        if line.strip() not in ("### BEGIN SOLUTION", "### END SOLUTION")
    ]
    return "\n".join(lines)


def _cells(nb) -> list[tuple[str, str]]:
    return [(cell["cell_type"], "".join(cell["source"])) for cell in nb["cells"]]


def _submission(released: dict, answers: dict[str, str]) -> dict:
    """The released notebook with the solution cells named in ``answers`` filled in."""
    nb = json.loads(json.dumps(released))
    for cell in nb["cells"]:
        grade_id = cell.get("metadata", {}).get("nbgrader", {}).get("grade_id")
        if grade_id in answers:
            cell["source"] = answers[grade_id]
    return nb


@pytest.fixture(scope="module")
def course(tmp_path_factory) -> Path:
    course = tmp_path_factory.mktemp("course")
    shutil.copy(CONFIG, course / "nbgrader_config.py")
    source = course / "source" / ASSIGNMENT
    source.mkdir(parents=True)
    for path in sorted((ROOT / "solutions").glob("*.ipynb")):
        shutil.copy(path, source / path.name)
    _nbgrader(course, "generate_assignment", ASSIGNMENT)
    return course


def test_generate_assignment_gives_the_student_notebooks(course):
    released = sorted((course / "release" / ASSIGNMENT).glob("*.ipynb"))
    students = sorted(p.name for p in (ROOT / "notebooks").glob("*.ipynb"))
    assert [p.name for p in released] == students
    for path in released:
        mine = json.loads(path.read_text())
        theirs = json.loads((ROOT / "notebooks" / path.name).read_text())
        assert _cells(mine) == _cells(theirs), path.name
        # check cells are locked by nbgrader, and no marker or hidden test survives
        for cell in mine["cells"]:
            grading = cell.get("metadata", {}).get("nbgrader", {})
            if grading.get("grade") and not grading.get("solution"):
                assert grading.get("locked") is True, (path.name, grading.get("grade_id"))
            assert "BEGIN HIDDEN TESTS" not in "".join(cell["source"])
            assert "BEGIN SOLUTION" not in "".join(cell["source"])


def test_autograde_feedback_and_export(course):
    released = json.loads((course / "release" / ASSIGNMENT / f"{NOTEBOOK}.ipynb").read_text())
    solution = json.loads((ROOT / "solutions" / f"{NOTEBOOK}.ipynb").read_text())
    answers = {
        cell["metadata"]["nbgrader"]["grade_id"]: _strip_markers("".join(cell["source"]))
        for cell in solution["cells"]
        if cell.get("metadata", {}).get("nbgrader", {}).get("solution")
    }
    assert set(answers) == {
        "ex1-down-linearization",
        "ex2-identification",
        "ex3-two-kp",
        "ex4-b2",
    }
    submissions = {
        "correct": _submission(released, answers),
        # Exercise 1 right, Exercise 2 wrong (b1 doubled), Exercise 4 left as released
        "partly": _submission(
            released,
            {
                "ex1-down-linearization": answers["ex1-down-linearization"],
                "ex2-identification": answers["ex2-identification"] + "\nb1_expr = 2 * b1_expr",
                "ex3-two-kp": "A second Kp gives no new information.",
            },
        ),
        "blank": released,
    }
    for student, nb in submissions.items():
        folder = course / "submitted" / student / ASSIGNMENT
        folder.mkdir(parents=True)
        (folder / f"{NOTEBOOK}.ipynb").write_text(json.dumps(nb, indent=1))

    _nbgrader(course, "autograde", ASSIGNMENT)

    from nbgrader.api import Gradebook

    expected = {  # autograded points of each check cell (ex3 is graded by hand)
        "correct": {"ex1-check": 3, "ex2-check": 3, "ex4-check": 1},
        "partly": {"ex1-check": 3, "ex2-check": 0, "ex4-check": 0},
        "blank": {"ex1-check": 0, "ex2-check": 0, "ex4-check": 0},
    }
    with Gradebook(f"sqlite:///{course / 'gradebook.db'}") as gradebook:
        for student, points in expected.items():
            nb = gradebook.find_submission_notebook(NOTEBOOK, ASSIGNMENT, student)
            got = {g.name: g.auto_score for g in nb.grades if g.name in points}
            assert got == points, student
            written = [g for g in nb.grades if g.name == "ex3-two-kp"][0]
            assert written.needs_manual_grade == (student != "blank"), student

    _nbgrader(course, "generate_feedback", ASSIGNMENT)
    for student in expected:
        page = course / "feedback" / student / ASSIGNMENT / f"{NOTEBOOK}.html"
        assert page.is_file(), student
    partly = (course / "feedback" / "partly" / ASSIGNMENT / f"{NOTEBOOK}.html").read_text()
    assert "AnswerError" in partly  # the student sees why Exercise 2 lost its points

    _nbgrader(course, "export")
    with open(course / "grades.csv", newline="") as handle:
        rows = {row["student_id"]: row for row in csv.DictReader(handle)}
    assert {s: float(rows[s]["raw_score"]) for s in expected} == {
        "correct": 7.0,
        "partly": 3.0,
        "blank": 0.0,
    }

"""The whole nbgrader cycle in a scratch course, with the course config that ships.

``generate_assignment`` of all the solution notebooks gives the cells of notebooks/; then one
notebook (the prelab, 00: the quickest to execute and independent of any rig) goes through
``autograde`` for a correct, a partly wrong and a blank submission with the expected scores
(partial credit where a check has several parts),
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
        "exA-kinetic-energy",
        "exB-lagrange-theta2",
        "ex1-down-linearization",
        "ex2a-oscillator",
        "ex2-identification",
        "ex3-two-kp",
        "ex4-b2",
    }
    submissions = {
        "correct": _submission(released, answers),
        # A and 1 right; B without its centrifugal term and 2b with b1 doubled (partial
        # credit); 2a and 4 left as released
        "partly": _submission(
            released,
            {
                "exA-kinetic-energy": answers["exA-kinetic-energy"],
                "exB-lagrange-theta2": answers["exB-lagrange-theta2"]
                + "\neq_theta2 += l2**2 * m2 * th1d**2 * sp.sin(theta2) * sp.cos(theta2)",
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

    checks_ = ("exA-check", "exB-check", "ex1-check", "ex2a-check", "ex2-check", "ex4-check")
    expected = {  # autograded points of each check cell (ex3 is graded by hand)
        "correct": dict(zip(checks_, (2, 3, 3, 2, 3, 1), strict=True)),
        "partly": dict(zip(checks_, (2, 2, 3, 0, 2, 0), strict=True)),
        "blank": dict.fromkeys(checks_, 0),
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
    # the student sees why Exercises B and 2b lost points (the term, the expression)
    assert "[wrong] 1 term is wrong: the term in" in partly and "[wrong] b1_expr" in partly

    _nbgrader(course, "export")
    with open(course / "grades.csv", newline="") as handle:
        rows = {row["student_id"]: row for row in csv.DictReader(handle)}
    assert {s: float(rows[s]["raw_score"]) for s in expected} == {
        "correct": 14.0,
        "partly": 9.0,
        "blank": 0.0,
    }


# ------------------------------------------------ notebook 01 (system identification), issue 14

NOTEBOOK_01 = "01_system_identification"


def test_autograde_notebook_01_partial_credit(course):
    """Notebook 01 through ``autograde`` for a correct, a partly wrong and a blank submission.

    Autograde runs each as its student (live mode: the student's own rig), so the hidden tests
    grade what these data give. Partly wrong: a plan whose 14 V/rad saturates (1 of 2),
    omega_d from the spacing of alternating peaks taken as a full period (sigma right: 1 of
    2), m1 propagated right from those measurements (2), b1 doubled in the closed form (2 of
    3), no choice of m1 and the wrong friction law (0)."""
    released = json.loads((course / "release" / ASSIGNMENT / f"{NOTEBOOK_01}.ipynb").read_text())
    solution = json.loads((ROOT / "solutions" / f"{NOTEBOOK_01}.ipynb").read_text())
    answers = {
        cell["metadata"]["nbgrader"]["grade_id"]: _strip_markers("".join(cell["source"]))
        for cell in solution["cells"]
        if cell.get("metadata", {}).get("nbgrader", {}).get("solution")
    }
    assert set(answers) == {"ex0-plan", "ex-hand", "ex-m1-hand", "ex1-closed-form",
                            "ex2-choice", "ex2-written", "ex3-friction"}
    slip = answers["ex-hand"].replace("omega_d = math.pi / half", "omega_d = 2 * math.pi / half")
    assert slip != answers["ex-hand"]
    submissions = {
        "nb01-correct": _submission(released, answers),
        "nb01-partly": _submission(released, {
            "ex0-plan": "KP1_CHOICE = [4.0, 14.0]\nM0_CHOICE = [0.0, 0.05]",
            "ex-hand": slip,
            "ex-m1-hand": answers["ex-m1-hand"],
            "ex1-closed-form": answers["ex1-closed-form"] + "\nb1_cf = 2 * b1_cf",
            "ex3-friction": 'friction_choice = "viscous"',
        }),
        "nb01-blank": released,
    }
    for student, nb in submissions.items():
        folder = course / "submitted" / student / ASSIGNMENT
        folder.mkdir(parents=True)
        (folder / f"{NOTEBOOK_01}.ipynb").write_text(json.dumps(nb, indent=1))

    # the whole class at once, as a TA types it: each kernel runs as its own student
    _nbgrader(course, "autograde", ASSIGNMENT)

    from nbgrader.api import Gradebook

    expected = {  # autograded points of each check cell (ex2-written is graded by hand)
        "nb01-correct": {"ex0-check": 2, "ex-hand-check": 2, "ex-m1-check": 2, "ex1-check": 3,
                         "ex2-check": 2, "ex3-check": 2},
        "nb01-partly": {"ex0-check": 1, "ex-hand-check": 1, "ex-m1-check": 2, "ex1-check": 2,
                        "ex2-check": 0, "ex3-check": 0},
        "nb01-blank": {"ex0-check": 0, "ex-hand-check": 0, "ex-m1-check": 0, "ex1-check": 0,
                       "ex2-check": 0, "ex3-check": 0},
    }
    with Gradebook(f"sqlite:///{course / 'gradebook.db'}") as gradebook:
        for student, points in expected.items():
            nb = gradebook.find_submission_notebook(NOTEBOOK_01, ASSIGNMENT, student)
            got = {g.name: g.auto_score for g in nb.grades if g.name in points}
            assert got == points, student

"""labkit.grading: the per-exercise summary of student notebooks (labkit grade-summary)."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import nbformat
import pytest
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook, new_output

from labkit import autograde, grading
from labkit.checks import CheckResult

ROOT = Path(__file__).resolve().parents[1]


def _grade(cell, grade_id, points=1, solution=False):
    cell.metadata["nbgrader"] = {
        "grade": True,
        "grade_id": grade_id,
        "points": points,
        "solution": solution,
        "locked": not solution,
        "schema_version": 3,
    }
    return cell


def _stream(text):
    return new_output("stream", name="stdout", text=text)


def _notebook(*cells):
    return new_notebook(cells=[new_code_cell("from labkit import checks"), *cells])


# --- classify_check_outputs: what a check cell's outputs mean ----------------------------


def test_ok_and_todo_lines_are_the_check_results_repr():
    ok = CheckResult("pendulum damping", "correct", "b2 is correct")
    todo = CheckResult("pendulum damping", "unanswered", "b2_expr is still ...")
    assert grading.classify_check_outputs([_stream(repr(ok) + "\n")]) == (
        "ok",
        "pendulum damping: b2 is correct",
    )
    assert grading.classify_check_outputs([_stream(repr(todo) + "\n")]) == (
        "todo",
        "pendulum damping: b2_expr is still ...",
    )


def test_an_answer_error_is_wrong_with_its_message_and_other_errors_are_errors():
    wrong = new_output("error", ename="AnswerError", evalue="b2 lacks l2", traceback=[])
    assert grading.classify_check_outputs([wrong]) == ("wrong", "b2 lacks l2")
    plain = new_output("error", ename="AssertionError", evalue="", traceback=[])
    assert grading.classify_check_outputs([plain])[0] == "wrong"
    name = new_output("error", ename="NameError", evalue="name 'b2_expr' is not defined",
                      traceback=[])
    assert grading.classify_check_outputs([name]) == (
        "error",
        "NameError: name 'b2_expr' is not defined",
    )
    # an error wins over an [ok] printed before it
    assert grading.classify_check_outputs([_stream("[ok] x: fine\n"), wrong])[0] == "wrong"


def test_several_parts_no_output_and_unmarked_output():
    parts = [_stream("[ok] part a: right\n[todo] part b: still ...\n")]
    assert grading.classify_check_outputs(parts) == ("todo", "part b: still ...")
    result = new_output("execute_result", data={"text/plain": "[ok] x: fine"}, execution_count=1)
    assert grading.classify_check_outputs([result]) == ("ok", "x: fine")
    assert grading.classify_check_outputs([])[0] == "not run"
    assert grading.classify_check_outputs([_stream("hello\n")])[0] == "error"
    # colours from IPython's rendering do not hide the mark
    assert grading.classify_check_outputs([_stream("\x1b[32m[ok]\x1b[0m y: fine\n")])[0] == "ok"


# --- summarize: every grade cell of a notebook -------------------------------------------


def test_summarize_lists_every_grade_cell_with_points_in_order():
    check = _grade(new_code_cell("print(checks.a(x))"), "ex1-check", points=3)
    check.outputs = [_stream("[ok] a: right\n")]
    written = _grade(new_markdown_cell("Because the ratio is fixed."), "ex2-written", 2, True)
    blank = _grade(new_markdown_cell("_YOUR ANSWER HERE_"), "ex3-written", 2, True)
    unrun = _grade(new_code_cell("print(checks.b(y))"), "ex4-check")
    nb = _notebook(check, new_code_cell("x = 1"), written, blank, unrun)
    results = grading.summarize(nb, notebook="nb.ipynb", student="jdoe")
    assert [(r.exercise, r.points, r.status) for r in results] == [
        ("ex1-check", 3.0, "ok"),
        ("ex2-written", 2.0, "written"),
        ("ex3-written", 2.0, "blank"),
        ("ex4-check", 1.0, "not run"),
    ]
    assert {r.student for r in results} == {"jdoe"}
    assert "5 words" in results[1].message


def test_a_notebook_without_grade_cells_or_labkit_is_refused():
    with pytest.raises(grading.GradingError, match="not a labkit notebook.*grade cells"):
        grading.summarize(_notebook(new_code_cell("print(1)")), notebook="plain.ipynb")
    foreign = new_notebook(cells=[_grade(new_code_cell("assert True"), "t1")])
    with pytest.raises(grading.GradingError, match="import of labkit"):
        grading.check_labkit_notebook(foreign, "other-course.ipynb")


def test_read_notebook_says_what_is_wrong(tmp_path):
    with pytest.raises(grading.GradingError, match="no such file"):
        grading.read_notebook(tmp_path / "missing.ipynb")
    with pytest.raises(grading.GradingError, match="is a folder"):
        grading.read_notebook(tmp_path)
    text = tmp_path / "notes.ipynb"
    text.write_text("these are my notes, not JSON")
    with pytest.raises(grading.GradingError, match=r"notes.ipynb: not a Jupyter notebook"):
        grading.read_notebook(text)
    other = tmp_path / "data.ipynb"
    other.write_text(json.dumps({"some": "json"}))
    with pytest.raises(grading.GradingError, match="not a Jupyter notebook"):
        grading.read_notebook(other)


def test_student_from_an_nbgrader_path():
    assert grading.student_from_path("/c/submitted/jdoe/pendulum/01.ipynb") == "jdoe"
    assert grading.student_from_path("/c/autograded/asmith/pendulum/01.ipynb") == "asmith"
    assert grading.student_from_path("/home/ta/notebooks/01.ipynb") == ""


def test_table_and_csv_carry_every_result():
    results = [
        grading.ExerciseResult("a/01.ipynb", "", "ex1-check", 3.0, "ok", "m1: right"),
        grading.ExerciseResult("a/01.ipynb", "", "ex2-check", 2.0, "wrong", "b1 is off, a, b"),
    ]
    table = grading.format_table(results)
    assert "ex1-check" in table and "b1 is off, a, b" in table
    assert "01.ipynb: 1 ok, 1 wrong" in table
    assert "student" not in table.splitlines()[0]  # no student column without ids
    rows = list(csv.DictReader(io.StringIO(grading.to_csv(results))))
    assert rows[1] == {
        "notebook": "a/01.ipynb",
        "student": "",
        "exercise": "ex2-check",
        "points": "2.0",
        "status": "wrong",
        "message": "b1 is off, a, b",
    }


def test_the_stored_solution_outputs_are_all_ok():
    results = grading.grade_summary([ROOT / "solutions" / "00_prelab_derivation.ipynb"],
                                    execute=False)
    assert {r.exercise: r.status for r in results} == {
        "exA-check": "ok",
        "exB-check": "ok",
        "ex1-check": "ok",
        "ex2a-check": "ok",
        "ex2-check": "ok",
        "ex3-two-kp": "written",
        "ex4-check": "ok",
    }


def test_autograde_runs_each_kernel_as_the_submissions_student(monkeypatch):
    """The preprocessor takes the student from nbgrader's resources (the submission's path),
    not from the --student option, which is a glob for a plain `nbgrader autograde ps1`."""
    import os

    from nbgrader.preprocessors import Execute

    chain = autograde.autograde_preprocessors()
    assert chain[0] is autograde.StudentEnvironment
    assert chain.index(autograde.RestoreStudentEnvironment) == chain.index(Execute) + 1
    monkeypatch.setenv("LABKIT_STUDENT", "ta")
    nb = nbformat.v4.new_notebook()
    autograde.StudentEnvironment().preprocess(nb, {"nbgrader": {"student": "jdoe"}})
    assert os.environ["LABKIT_STUDENT"] == "jdoe"
    autograde.RestoreStudentEnvironment().preprocess(nb, {})
    assert os.environ["LABKIT_STUDENT"] == "ta"
    monkeypatch.delenv("LABKIT_STUDENT")
    autograde.StudentEnvironment().preprocess(nb, {"nbgrader": {"student": "bchen"}})
    autograde.RestoreStudentEnvironment().preprocess(nb, {})
    assert "LABKIT_STUDENT" not in os.environ
    for bad in ("*", "", None):
        with pytest.raises(ValueError, match="no student id"):
            autograde.StudentEnvironment().preprocess(nb, {"nbgrader": {"student": bad}})


# --- executing a real student notebook ---------------------------------------------------


def _answers(name: str) -> dict[str, str]:
    solution = nbformat.read(ROOT / "solutions" / name, as_version=4)
    out = {}
    for cell in solution.cells:
        grading_meta = cell.metadata.get("nbgrader", {})
        if grading_meta.get("solution"):
            lines = [
                line
                for line in cell.source.splitlines()
                if line.strip() not in ("### BEGIN SOLUTION", "### END SOLUTION")
            ]
            out[grading_meta["grade_id"]] = "\n".join(lines)
    return out


@pytest.mark.slow
def test_one_wrong_answer_does_not_hide_the_rest(tmp_path):
    name = "00_prelab_derivation.ipynb"
    student = nbformat.read(ROOT / "notebooks" / name, as_version=4)
    answers = _answers(name)
    filled = {
        "ex1-down-linearization": answers["ex1-down-linearization"],
        "ex2-identification": answers["ex2-identification"] + "\nb1_expr = 2 * b1_expr",
        "ex3-two-kp": "A second Kp only repeats the ratio Km/m1.",
    }
    for cell in student.cells:
        grade_id = cell.metadata.get("nbgrader", {}).get("grade_id")
        if grade_id in filled:
            cell.source = filled[grade_id]
    folder = tmp_path / "submitted" / "jdoe" / "pendulum"
    folder.mkdir(parents=True)
    path = folder / name
    nbformat.write(student, path)
    before = path.read_bytes()
    seen = []
    results = grading.grade_summary([path], timeout=120, progress=seen.append)
    assert seen == [path]
    by_id = {r.exercise: r for r in results}
    assert {k: r.status for k, r in by_id.items()} == {
        "exA-check": "todo",
        "exB-check": "todo",
        "ex1-check": "ok",
        "ex2a-check": "todo",
        "ex2-check": "wrong",
        "ex3-two-kp": "written",
        "ex4-check": "todo",
    }
    assert "b1" in by_id["ex2-check"].message
    assert {r.student for r in results} == {"jdoe"}  # from the nbgrader layout
    assert path.read_bytes() == before  # executed in a copy
    assert sorted(p.name for p in folder.iterdir()) == [name]


@pytest.mark.slow
def test_a_cell_that_hangs_is_stopped_and_the_checks_after_it_still_run(tmp_path):
    hang = _grade(new_code_cell("import time\ntime.sleep(600)"), "ex1-check", points=2)
    after = _grade(new_code_cell("print('[ok] b: fine')"), "ex2-check", points=1)
    nb = _notebook(hang, after)
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    path = tmp_path / "slow.ipynb"
    nbformat.write(nb, path)
    results = grading.grade_summary([path], timeout=20)
    assert [(r.exercise, r.status) for r in results] == [
        ("ex1-check", "error"),
        ("ex2-check", "ok"),
    ]
    assert "longer than 20 s" in results[0].message


@pytest.mark.slow
def test_stored_outputs_never_pass_for_the_run_and_a_dead_kernel_leaves_not_run(tmp_path):
    crash = _grade(new_code_cell("import os\nos._exit(1)"), "ex1-check", points=2)
    crash.outputs = [_stream("[ok] a: typed in by hand\n")]
    later = _grade(new_code_cell("print('[ok] b: fine')"), "ex2-check", points=1)
    later.outputs = [_stream("[ok] b: stored from an earlier run\n")]
    nb = _notebook(crash, later)
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    path = tmp_path / "crash.ipynb"
    nbformat.write(nb, path)
    assert [r.status for r in grading.grade_summary([path], execute=False)] == ["ok", "ok"]
    results = grading.grade_summary([path], timeout=60)
    assert [(r.exercise, r.status) for r in results] == [
        ("ex1-check", "not run"),
        ("ex2-check", "not run"),
    ]

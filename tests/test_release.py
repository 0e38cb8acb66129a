"""The notebook pipeline: solutions/ -> notebooks/ (labkit.release)."""

import subprocess
import sys
from pathlib import Path

import nbformat
import pytest
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook, new_output

from labkit import release

ROOT = Path(__file__).resolve().parents[1]
SOLUTIONS = sorted((ROOT / "solutions").glob("*.ipynb"))


def read(path):
    return nbformat.read(str(path), as_version=4)


def nbgrader(solution=False, grade=False, points=None, grade_id="x"):
    meta = {
        "grade": grade,
        "grade_id": grade_id,
        "locked": not solution,
        "schema_version": 3,
        "solution": solution,
        "task": False,
    }
    if points is not None:
        meta["points"] = points
    return {"nbgrader": meta}


def tiny_solution():
    nb = new_notebook(
        cells=[
            new_markdown_cell("# Tiny"),
            new_code_cell(
                "x = 1\nprint(x)", outputs=[new_output("stream", text="1\n")], execution_count=1
            ),
            new_code_cell(
                "answer = ...\n### BEGIN SOLUTION\nanswer = secret_formula(42)\n### END SOLUTION",
                metadata=nbgrader(solution=True, grade_id="ex1"),
            ),
            new_code_cell(
                "print(answer)\n### BEGIN HIDDEN TESTS\n"
                "assert hidden_check(answer)\n### END HIDDEN TESTS",
                metadata=nbgrader(grade=True, points=1, grade_id="ex1-check"),
            ),
            new_markdown_cell(
                "### BEGIN SOLUTION\nBecause the ratio Km/m1 is all the data show.\n"
                "### END SOLUTION",
                metadata=nbgrader(solution=True, grade=True, points=1, grade_id="ex2"),
            ),
        ]
    )
    nb.metadata["kernelspec"] = {
        "name": "python3",
        "language": "python",
        "display_name": "Python 3",
    }
    for i, cell in enumerate(nb.cells):
        cell["id"] = f"c{i}"
    return nb


def test_solutions_exist_and_are_executed_top_to_bottom():
    assert SOLUTIONS, "no solution notebooks"
    for path in SOLUTIONS:
        counts = [c.execution_count for c in read(path).cells if c.cell_type == "code"]
        assert counts == list(range(1, len(counts) + 1)), f"{path.name}: run it top to bottom"


def test_committed_student_notebooks_are_up_to_date():
    stale = release.release(ROOT / "solutions", ROOT / "notebooks", check=True)
    assert stale == [], f"run `make notebooks`: stale {stale}"
    assert sorted(p.name for p in (ROOT / "notebooks").glob("*.ipynb")) == [
        p.name for p in SOLUTIONS
    ]


@pytest.mark.parametrize("path", SOLUTIONS, ids=lambda p: p.name)
def test_student_notebook_leaks_nothing(path):
    student = read(ROOT / "notebooks" / path.name)
    assert release.find_leaks(read(path), student) == []
    text = (ROOT / "notebooks" / path.name).read_text()
    assert '"outputs": []' in text and "BEGIN SOLUTION" not in text and "HIDDEN TESTS" not in text


@pytest.mark.parametrize("path", SOLUTIONS, ids=lambda p: p.name)
def test_student_notebook_keeps_order_and_prose(path):
    solution, student = read(path), read(ROOT / "notebooks" / path.name)
    assert [c.cell_type for c in solution.cells] == [c.cell_type for c in student.cells]
    assert [c.id for c in solution.cells] == [c.id for c in student.cells]
    exercises = 0
    for sol, stu in zip(solution.cells, student.cells, strict=True):
        meta = sol.metadata.get("nbgrader", {})
        if meta.get("solution") or "HIDDEN TESTS" in sol.source:
            exercises += meta.get("solution", False)
            assert stu.source != sol.source
            if sol.cell_type == "code" and meta.get("solution"):
                assert release.CODE_STUB in stu.source
                assert "= ..." in stu.source, (
                    "keep placeholder assignments above the solution region"
                )
        else:
            assert stu.source == sol.source
    assert exercises >= 1


def test_find_leaks_catches_each_kind_of_leak():
    solution = tiny_solution()
    student = release.student_version(solution, source_name="tiny.ipynb")
    assert release.find_leaks(solution, student) == []
    assert "secret_formula" not in nbformat.writes(student)
    assert "hidden_check" not in nbformat.writes(student)
    assert "Because the ratio" not in nbformat.writes(student)

    leaky = release.student_version(solution)
    leaky.cells[1].outputs = [new_output("stream", text="1\n")]
    assert any("stored output" in p for p in release.find_leaks(solution, leaky))

    leaky = release.student_version(solution)
    leaky.cells[2].source += "\nanswer = secret_formula(42)"
    assert any("secret_formula" in p for p in release.find_leaks(solution, leaky))

    leaky = release.student_version(solution)
    leaky.cells[3].source += "\nassert hidden_check(answer)"
    assert any("hidden_check" in p for p in release.find_leaks(solution, leaky))

    leaky = release.student_version(solution)
    leaky.cells[4].source = "Because the ratio Km/m1 is all the data show."
    assert any("Because the ratio" in p for p in release.find_leaks(solution, leaky))

    leaky = release.student_version(solution)
    leaky.cells[0].source += "\n### BEGIN SOLUTION"
    assert any("marker" in p for p in release.find_leaks(solution, leaky))


def test_generation_is_deterministic_and_hash_stamped():
    solution = tiny_solution()
    a = nbformat.writes(release.student_version(solution, source_name="t"))
    b = nbformat.writes(release.student_version(solution, source_name="t"))
    assert a == b
    assert "generated_sha256" in a


def test_solution_region_outside_a_solution_cell_is_refused():
    nb = tiny_solution()
    nb.cells[1].source = "### BEGIN SOLUTION\nx = 2\n### END SOLUTION"
    with pytest.raises(release.ReleaseError, match="tiny.ipynb.*non-solution cell"):
        release.student_version(nb, source_name="tiny.ipynb")
    nb = tiny_solution()
    del nb.cells[3].metadata["nbgrader"]["points"]
    with pytest.raises(release.ReleaseError, match="grade cell without 'points'"):
        release.student_version(nb, source_name="tiny.ipynb")


def test_release_never_overwrites_student_work_silently(tmp_path):
    src, dst = tmp_path / "solutions", tmp_path / "notebooks"
    src.mkdir()
    nbformat.write(tiny_solution(), str(src / "tiny.ipynb"))
    assert release.release(src, dst) == ["tiny.ipynb"]
    assert release.release(src, dst) == []  # up to date: nothing rewritten
    assert release.release(src, dst, check=True) == []

    # a student answers and saves
    work = read(dst / "tiny.ipynb")
    work.cells[2].source = "answer = 42"
    nbformat.write(work, str(dst / "tiny.ipynb"))
    saved = (dst / "tiny.ipynb").read_text()
    # the solution changes; regeneration must not clobber the student's file
    sol = tiny_solution()
    sol.cells[0].source = "# Tiny, revised"
    nbformat.write(sol, str(src / "tiny.ipynb"))
    assert release.release(src, dst, check=True) == ["tiny.ipynb"]
    with pytest.raises(release.ReleaseError, match="was changed after it was generated"):
        release.release(src, dst)
    assert (dst / "tiny.ipynb").read_text() == saved
    # --force keeps a backup
    assert release.release(src, dst, force=True) == ["tiny.ipynb"]
    backups = list((dst / ".backup").glob("tiny-*.ipynb"))
    assert len(backups) == 1 and backups[0].read_text() == saved
    assert "Tiny, revised" in (dst / "tiny.ipynb").read_text()


def test_release_errors_name_the_folder(tmp_path):
    with pytest.raises(release.ReleaseError, match="no solution notebooks"):
        release.release(tmp_path, tmp_path / "out")
    (tmp_path / "broken.ipynb").write_text("{not json")
    with pytest.raises(release.ReleaseError, match=r"broken\.ipynb: not a readable notebook"):
        release.release(tmp_path, tmp_path / "out")


def test_cli_check_exit_status(tmp_path):
    src = tmp_path / "solutions"
    src.mkdir()
    nbformat.write(tiny_solution(), str(src / "tiny.ipynb"))
    assert release.main([str(src), str(tmp_path / "nb"), "--check"]) == 1
    assert release.main([str(src), str(tmp_path / "nb")]) == 0
    assert release.main([str(src), str(tmp_path / "nb"), "--check"]) == 0


def test_nbval_strict_mode_catches_a_changed_output(tmp_path):
    """Guards the suite's own configuration: the sanitize file must not mask real numbers."""
    nb = new_notebook(
        cells=[
            new_code_cell(
                "print(f'{2 * 0.1234:.4f}')",
                execution_count=1,
                outputs=[new_output("stream", text="0.2468\n")],
            )
        ]
    )
    nb.metadata["kernelspec"] = {
        "name": "python3",
        "language": "python",
        "display_name": "Python 3",
    }
    nbformat.write(nb, str(tmp_path / "n.ipynb"))
    args = [
        sys.executable,
        "-m",
        "pytest",
        "-q",
        "-p",
        "no:cacheprovider",
        "--nbval",
        "--nbval-sanitize-with",
        str(ROOT / "tests" / "nbval_sanitize.cfg"),
        str(tmp_path / "n.ipynb"),
        "-c",
        str(tmp_path / "none.ini"),
        "--rootdir",
        str(tmp_path),
    ]
    (tmp_path / "none.ini").write_text("[pytest]\n")
    ok = subprocess.run(args, capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    nb.cells[0].outputs[0].text = "0.2469\n"
    nbformat.write(nb, str(tmp_path / "n.ipynb"))
    bad = subprocess.run(args, capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert bad.returncode == 1, bad.stdout + bad.stderr


@pytest.mark.parametrize("path", SOLUTIONS, ids=lambda p: p.name)
def test_check_cells_are_read_only_and_nbgrader_locked(path):
    solution, student = read(path), read(ROOT / "notebooks" / path.name)
    checked = 0
    for sol, stu in zip(solution.cells, student.cells, strict=True):
        meta = sol.metadata.get("nbgrader", {})
        if meta.get("solution"):
            assert stu.metadata.get("deletable") is False and "editable" not in stu.metadata
        elif meta.get("grade") or meta.get("locked"):
            assert meta.get("locked") is True, sol.id  # nbgrader checks them for changes
            assert stu.metadata.get("editable") is False and stu.metadata.get("deletable") is False
            checked += 1
        else:
            assert "editable" not in stu.metadata and "deletable" not in stu.metadata
    assert checked >= 1


# --- no answer before its check (release.answer_leaks) -------------------------------------

LEAKY_FORMS = {
    "assign": "answer = 1",
    "tuple target": "a, (b, answer) = 1, (2, 3)",
    "starred target": "*rest, answer = [1, 2]",
    "augmented": "answer += 1",
    "annotated": "answer: int = 1",
    "for target": "for answer in range(3):\n    pass",
    "with target": "with open(__file__) as answer:\n    pass",
    "walrus": "if (answer := 3):\n    pass",
    "walrus in a comprehension": "[(answer := i) for i in range(2)]",
    "def": "def answer():\n    return 1",
    "class": "class answer:\n    pass",
    "import": "import answer",
    "dotted import": "import answer.sub",
    "import as": "from labkit import checks as answer",
    "global in a function": "def f():\n    global answer\n    answer = 1",
    "except as": "try:\n    pass\nexcept Exception as answer:\n    pass",
    "inside if and try": "if True:\n    try:\n        answer = 1\n    finally:\n        pass",
    "after a magic line": "%matplotlib inline\nanswer = 1",
    "shell capture": "answer = !echo 1",
    "timed cell": "%%time\nanswer = 1",
}

CLEAN_FORMS = {
    "local in a function": "def f():\n    answer = 1\n    return answer",
    "comprehension variable": "[answer for answer in range(3)]",
    "lambda argument": "g = lambda answer: answer",
    "attribute and item": "import types\nns = types.SimpleNamespace()\nns.answer = {}\n"
    "ns.answer['answer'] = 1",
    "a magic only": "%matplotlib inline",
    "other cell magic": "%%bash\nanswer=1",
    "mention, no binding": "print(answer if 'answer' in dir() else None)",
}


def leak_notebook(visible_source, *, before=False, answer_names=None):
    """setup, [visible], solution (binds `answer`), [visible], check, reveal."""
    cells = [
        new_code_cell("x = 1", metadata={}),
        new_code_cell(
            "answer = ...\n### BEGIN SOLUTION\nanswer = 2 * x\nhelper = 3\n### END SOLUTION",
            metadata=nbgrader(solution=True, grade_id="ex1"),
        ),
        new_code_cell(
            "print(answer)\n### BEGIN HIDDEN TESTS\nanswer = 5\n### END HIDDEN TESTS",
            metadata=nbgrader(grade=True, points=1, grade_id="ex1-check"),
        ),
        new_code_cell("answer = 2 * x  # labkit's own, after the check"),
    ]
    cells.insert(1 if before else 2, new_code_cell(visible_source))
    nb = new_notebook(cells=cells)
    for i, cell in enumerate(nb.cells):
        cell["id"] = f"c{i}"
    if answer_names is not None:
        nb.metadata["labkit"] = {"answer_names": answer_names}
    return nb


@pytest.mark.parametrize("form", LEAKY_FORMS, ids=list(LEAKY_FORMS))
@pytest.mark.parametrize("before", [False, True], ids=["after-exercise", "before-exercise"])
def test_a_visible_cell_binding_an_answer_before_its_check_is_a_leak(form, before):
    nb = leak_notebook(LEAKY_FORMS[form], before=before)
    problems = release.answer_leaks(nb, source_name="leaky.ipynb")
    cell = "c1" if before else "c2"
    assert len(problems) == 1, problems
    assert all(word in problems[0] for word in ("leaky.ipynb", f"'{cell}'", "'answer'", "'ex1'"))
    # find_leaks reports it too, whatever the student version holds
    student = release.student_version(nb)
    assert problems[0] in release.find_leaks(nb, student, source_name="leaky.ipynb")


@pytest.mark.parametrize("form", CLEAN_FORMS, ids=list(CLEAN_FORMS))
def test_a_visible_cell_that_binds_no_answer_passes(form):
    assert release.answer_leaks(leak_notebook(CLEAN_FORMS[form])) == []
    assert release.answer_leaks(leak_notebook(CLEAN_FORMS[form], before=True)) == []


def test_answer_names_add_derived_names_and_are_checked():
    nb = leak_notebook("gains = {'Kp': 1}", answer_names={"ex1": ["gains"]})
    (problem,) = release.answer_leaks(nb, source_name="n.ipynb")
    assert "'gains'" in problem and "'ex1'" in problem and "'c2'" in problem
    assert release.answer_leaks(leak_notebook("gains = {}")) == []  # not listed: not an answer
    # every name the solution cell binds is an answer, helpers included
    assert release.answer_leaks(leak_notebook("helper = 1"))
    with pytest.raises(release.ReleaseError, match=r"n\.ipynb.*answer_names.*'ex9'.*ex1"):
        release.answer_leaks(leak_notebook("y = 1", answer_names={"ex9": ["y"]}),
                             source_name="n.ipynb")
    with pytest.raises(release.ReleaseError, match=r"answer_names\['ex1'\] must be a list"):
        release.answer_leaks(leak_notebook("y = 1", answer_names={"ex1": "gains"}))
    with pytest.raises(release.ReleaseError, match="answer_names must be a dict"):
        release.answer_leaks(leak_notebook("y = 1", answer_names=["ex1"]))


def test_the_release_refuses_a_notebook_that_computes_an_answer_early(tmp_path):
    src = tmp_path / "solutions"
    src.mkdir()
    nbformat.write(leak_notebook("answer = 2 * x", before=True), str(src / "early.ipynb"))
    with pytest.raises(release.ReleaseError) as info:
        release.release(src, tmp_path / "notebooks")
    assert all(w in str(info.value) for w in ("early.ipynb", "'c1'", "'answer'", "'ex1'"))
    assert not (tmp_path / "notebooks" / "early.ipynb").exists()
    nbformat.write(leak_notebook("x = (", before=True), str(src / "early.ipynb"))
    with pytest.raises(release.ReleaseError, match=r"early\.ipynb: cell 'c1'.*not valid Python"):
        release.release(src, tmp_path / "notebooks")


@pytest.mark.parametrize("path", SOLUTIONS, ids=lambda p: p.name)
def test_shipped_solutions_compute_no_answer_before_its_check(path):
    assert release.answer_leaks(read(path), source_name=path.name) == []

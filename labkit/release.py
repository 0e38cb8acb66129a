"""Generate the student notebooks in ``notebooks/`` from the solution notebooks in ``solutions/``.

The solution notebooks are the source of truth: complete, executed, with exercise answers
between nbgrader markers (``### BEGIN SOLUTION`` / ``### END SOLUTION``) in cells marked as
nbgrader solution cells, and hidden checks between ``### BEGIN HIDDEN TESTS`` /
``### END HIDDEN TESTS`` in nbgrader grade cells. A student notebook is the solution run
through nbgrader's own preprocessors (ClearSolutions, ClearHiddenTests, ClearOutput) and
normalized so that generating it twice gives the same bytes. Check cells (nbgrader grade
cells and read-only cells) are locked as nbgrader's ``LockCells`` locks them: Jupyter's
``editable: false`` and ``deletable: false`` (solution cells are only undeletable).

Nothing a student wrote is overwritten silently: every generated notebook carries the hash of
its own content in its metadata, and :func:`release` refuses to replace a notebook whose
content no longer matches its hash (it was edited, or run and saved, after generation) unless
``force=True``, which first copies it to ``notebooks/.backup/``.

Command line (``make notebooks``)::

    python -m labkit.release solutions notebooks [--check] [--force]

``--check`` writes nothing and exits 1 when a student notebook is missing or stale.

No answer before its check: for each solution code cell (an exercise), the names it binds at
top level, plus the names the notebook lists for it in ``metadata.labkit.answer_names``
(``{"<grade_id of the solution cell>": ["name", ...]}``: derived values that would give the
answer away), must not be bound by any visible cell (a code cell that is not a solution cell)
that runs before the exercise's check, the first graded or locked code cell after the
solution cell (:func:`answer_leaks`, part of :func:`find_leaks`). Cells after the check may show
labkit's own answer, gated with ``labkit.checks.answered``.
"""

from __future__ import annotations

import argparse
import ast
import copy
import hashlib
import json
import shutil
import sys
import time
from pathlib import Path

__all__ = [
    "CODE_STUB",
    "TEXT_STUB",
    "student_version",
    "find_leaks",
    "answer_leaks",
    "top_level_names",
    "release",
    "ReleaseError",
]

#: What replaces a solution region in a code cell. It does not raise: the placeholder
#: assignments above the region (``answer = ...``) stay, so "Run All" on an unanswered
#: notebook runs every cell and the checks report the exercise as unanswered.
CODE_STUB = "# YOUR CODE HERE (replace the ... placeholders above)"
#: What replaces a written (markdown) answer.
TEXT_STUB = "_YOUR ANSWER HERE_"

_MARKERS = ("BEGIN SOLUTION", "END SOLUTION", "BEGIN HIDDEN TESTS", "END HIDDEN TESTS")
_KEEP_CELL_METADATA = ("nbgrader", "tags", "editable", "deletable")


class ReleaseError(RuntimeError):
    """A solution notebook cannot be released, or a student notebook would be overwritten."""


def _nbformat():
    import nbformat  # imported lazily: it costs about a second

    return nbformat


def _content_hash(nb) -> str:
    nb = copy.deepcopy(nb)
    nb.metadata.get("labkit", {}).pop("generated_sha256", None)
    text = json.dumps(nb, sort_keys=True, ensure_ascii=False, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def student_version(solution, *, source_name: str = "") -> object:
    """The student notebook for one solution notebook (a new ``NotebookNode``).

    Parameters
    ----------
    solution : nbformat.NotebookNode
        A solution notebook (version 4).
    source_name : str, optional
        Recorded in the metadata (``labkit.generated_from``) and used in error messages.

    Raises
    ------
    ReleaseError
        A solution region outside an nbgrader solution cell, a hidden-test region outside a
        grade cell, unbalanced markers, or a grade cell without points.
    """
    from nbgrader.preprocessors import ClearHiddenTests, ClearOutput, ClearSolutions, LockCells

    nb = copy.deepcopy(solution)
    where = source_name or "notebook"
    for index, cell in enumerate(nb.cells):
        grading = cell.get("metadata", {}).get("nbgrader", {})
        if grading.get("grade") and grading.get("points") is None:
            raise ReleaseError(f"{where}: cell {index} is a grade cell without 'points'")
    resources: dict = {}
    preprocessors = [
        ClearSolutions(code_stub={"python": CODE_STUB}, text_stub=TEXT_STUB, enforce_metadata=True),
        ClearHiddenTests(enforce_metadata=True),
        ClearOutput(),
        LockCells(),  # grade and read-only cells: not editable, not deletable (as nbgrader does)
    ]
    for pre in preprocessors:
        pre.log.disabled = True  # we raise our own message with the notebook's name
        try:
            nb, resources = pre.preprocess(nb, resources)
        except RuntimeError as exc:
            raise ReleaseError(f"{where}: {exc}") from None
    for cell in nb.cells:
        meta = cell.get("metadata", {})
        cell["metadata"] = {k: meta[k] for k in _KEEP_CELL_METADATA if k in meta}
        if cell.cell_type == "code":
            cell["outputs"] = []
            cell["execution_count"] = None
    kernelspec = nb.metadata.get("kernelspec", {})
    nb.metadata = {
        "kernelspec": kernelspec,
        "language_info": {"name": nb.metadata.get("language_info", {}).get("name", "python")},
        "labkit": {"generated_from": source_name, "do_not_edit": "generated by make notebooks"},
    }
    nb.metadata["labkit"]["generated_sha256"] = _content_hash(nb)
    return nb


def _regions(source: str) -> list[str]:
    """Lines inside solution or hidden-test regions of one cell's source."""
    inside, lines = False, []
    for line in source.splitlines():
        if "BEGIN SOLUTION" in line or "BEGIN HIDDEN TESTS" in line:
            inside = True
        elif "END SOLUTION" in line or "END HIDDEN TESTS" in line:
            inside = False
        elif inside:
            lines.append(line)
    return lines


def find_leaks(solution, student, *, source_name: str = "") -> list[str]:
    """Everything in a student notebook that should not be there.

    Returns a list of human-readable problems (empty when clean): stored outputs or execution
    counts, nbgrader markers, any line of solution code or hidden test from the solution
    notebook (ignoring blank lines, comments and lines that also occur outside the regions),
    written answers of markdown solution cells, and any answer a visible cell binds before
    its exercise's check (:func:`answer_leaks`).

    Raises
    ------
    ReleaseError
        The solution's ``metadata.labkit.answer_names`` is malformed or names an exercise
        that is not there, or a cell is not valid Python (see :func:`answer_leaks`).
    """
    problems: list[str] = answer_leaks(solution, source_name=source_name)
    for i, cell in enumerate(student.cells):
        if cell.cell_type == "code" and (cell.get("outputs") or cell.get("execution_count")):
            problems.append(f"cell {i} has stored output or an execution count")
        for marker in _MARKERS:
            if marker in cell.source:
                problems.append(f"cell {i} contains the marker {marker!r}")
    public = set()
    secret = set()
    for cell in solution.cells:
        region = set(_regions(cell.source))
        grading = cell.get("metadata", {}).get("nbgrader", {})
        if cell.cell_type == "markdown" and grading.get("solution"):
            secret.update(line for line in cell.source.splitlines())
        secret.update(region)
        public.update(line for line in cell.source.splitlines() if line not in region)
    secret = {
        line.strip()
        for line in secret
        if line.strip() and not line.strip().startswith("#") and line not in public
    }
    for i, cell in enumerate(student.cells):
        for line in cell.source.splitlines():
            if line.strip() in secret:
                problems.append(f"cell {i} leaks the solution line {line.strip()!r}")
    return problems


# --- no answer before its check ------------------------------------------------------------

#: Cell magics whose body is Python run in the notebook's namespace.
_PYTHON_CELL_MAGICS = ("time", "timeit", "prun", "capture")


def _python_source(source: str, where: str) -> str:
    """The cell's source as plain Python: IPython's own transformer turns ``%magic`` and
    ``!shell`` lines into calls (``x = !ls`` still binds ``x``); a timing cell magic's body
    is kept, any other cell magic (``%%bash``, ...) is no Python at all."""
    from IPython.core.inputtransformer2 import TransformerManager

    stripped = source.lstrip()
    if stripped.startswith("%%"):
        first, _, body = stripped.partition("\n")
        if first[2:].split(" ")[0] not in _PYTHON_CELL_MAGICS:
            return ""
        source = body
    try:
        return TransformerManager().transform_cell(source)
    except Exception as exc:  # IPython's transformer raises several types on broken input
        raise ReleaseError(f"{where} cannot be read as IPython input ({exc})") from None


class _Bindings(ast.NodeVisitor):
    """Names bound in the module scope of one cell (see :func:`top_level_names`)."""

    def __init__(self) -> None:
        self.names: set[str] = set()

    def _target(self, node) -> None:
        if isinstance(node, ast.Name):
            self.names.add(node.id)
        elif isinstance(node, ast.Tuple | ast.List):
            for elt in node.elts:
                self._target(elt)
        elif isinstance(node, ast.Starred):
            self._target(node.value)
        else:  # d[k] = ..., obj.attr = ...: binds no name, but its parts are evaluated
            self.visit(node)

    def visit_Assign(self, node):
        for target in node.targets:
            self._target(target)
        self.visit(node.value)

    def visit_AugAssign(self, node):
        self._target(node.target)
        self.visit(node.value)

    def visit_AnnAssign(self, node):
        self._target(node.target)
        if node.value is not None:
            self.visit(node.value)

    def visit_For(self, node):
        self._target(node.target)
        self.generic_visit(node)

    visit_AsyncFor = visit_For

    def visit_withitem(self, node):
        if node.optional_vars is not None:
            self._target(node.optional_vars)
        self.visit(node.context_expr)

    def visit_NamedExpr(self, node):
        self._target(node.target)
        self.visit(node.value)

    def visit_ExceptHandler(self, node):
        if node.name:
            self.names.add(node.name)
        self.generic_visit(node)

    def visit_MatchAs(self, node):
        if node.name:
            self.names.add(node.name)
        self.generic_visit(node)

    def visit_MatchStar(self, node):
        if node.name:
            self.names.add(node.name)

    def visit_MatchMapping(self, node):
        if node.rest:
            self.names.add(node.rest)
        self.generic_visit(node)

    def visit_Import(self, node):
        for alias in node.names:
            self.names.add(alias.asname or alias.name.split(".")[0])

    def visit_ImportFrom(self, node):
        for alias in node.names:
            if alias.name != "*":
                self.names.add(alias.asname or alias.name)

    def visit_Global(self, node):  # only reached inside functions: see _function
        self.names.update(node.names)

    def _function(self, node) -> None:
        self.names.add(node.name)
        # decorators, defaults and annotations run in the cell's scope (a walrus there binds)
        for expr in node.decorator_list:
            self.visit(expr)
        if not isinstance(node, ast.ClassDef):
            self.visit(node.args)
        else:
            for expr in [*node.bases, *node.keywords]:
                self.visit(expr)
        # the body has its own scope: only its `global` statements bind names here
        for inner in node.body:
            for sub in ast.walk(inner):
                if isinstance(sub, ast.Global):
                    self.names.update(sub.names)

    visit_FunctionDef = visit_AsyncFunctionDef = visit_ClassDef = _function

    def visit_arguments(self, node):
        for expr in [*node.defaults, *node.kw_defaults]:
            if expr is not None:
                self.visit(expr)

    def visit_Lambda(self, node):
        self.visit(node.args)  # its body has its own scope

    def _comprehension(self, node):
        # the loop variables are local to the comprehension; a walrus inside binds here
        for sub in ast.walk(node):
            if isinstance(sub, ast.NamedExpr):
                self._target(sub.target)

    visit_ListComp = visit_SetComp = visit_DictComp = visit_GeneratorExp = _comprehension


def top_level_names(source: str, where: str = "cell") -> set[str]:
    """The names one notebook cell binds in the notebook's namespace.

    Assignments (tuple and starred targets included), augmented and annotated assignments,
    ``for`` and ``with`` targets, the walrus ``:=`` (also inside a comprehension), ``except
    ... as``, ``match`` captures, ``def`` and ``class``, imports, and the names a function
    defined in the cell declares ``global``. Compound statements (``if``, ``try``, loops) are
    looked into; function, class and lambda bodies are not (their names are local).
    IPython syntax (``%matplotlib``, ``!ls``, ``%%time``) is read as IPython reads it.

    Raises
    ------
    ReleaseError
        The cell is not valid Python; the message names ``where``.
    """
    code = _python_source(source, where)
    try:
        tree = ast.parse(code)
    except SyntaxError as exc:
        raise ReleaseError(
            f"{where} is not valid Python (line {exc.lineno}: {exc.msg})"
        ) from None
    visitor = _Bindings()
    visitor.visit(tree)
    return visitor.names


def _without_hidden_tests(source: str) -> str:
    out, inside = [], False
    for line in source.splitlines():
        if "BEGIN HIDDEN TESTS" in line:
            inside = True
        elif "END HIDDEN TESTS" in line:
            inside = False
        elif not inside:
            out.append(line)
    return "\n".join(out)


def _answer_names(solution, where: str, exercises: dict[str, int]) -> dict[str, list[str]]:
    """``metadata.labkit.answer_names`` of a solution notebook, checked."""
    meta = solution.get("metadata", {}).get("labkit", {})
    names = meta.get("answer_names", {}) if hasattr(meta, "get") else {}
    field = f"{where}: metadata.labkit.answer_names"
    if not isinstance(names, dict):
        raise ReleaseError(
            f"{field} must be a dict {{grade_id of a solution cell: [names]}}, got "
            f"{type(names).__name__}"
        )
    for grade_id, listed in names.items():
        if grade_id not in exercises:
            known = ", ".join(sorted(exercises)) or "none"
            raise ReleaseError(
                f"{field} names the exercise {grade_id!r}, which is not the grade_id of a "
                f"solution code cell in this notebook (they are: {known})"
            )
        if not isinstance(listed, list) or not all(
            isinstance(n, str) and n.isidentifier() for n in listed
        ):
            raise ReleaseError(
                f"{field}[{grade_id!r}] must be a list of Python names, got {listed!r}"
            )
    return names


def answer_leaks(solution, *, source_name: str = "") -> list[str]:
    """Answers that a visible cell of a solution notebook binds before their exercise's check.

    An exercise is a solution code cell (nbgrader ``solution: true``); its answers are the
    names it binds at top level (:func:`top_level_names`) and those listed for its grade_id
    in ``metadata.labkit.answer_names``. Its check is the first graded or locked code cell
    after it (the end of the notebook if there is none). Every visible code cell (not a
    solution cell; hidden tests are not visible) above that check must bind none of them.

    Returns
    -------
    list of str
        One problem per (cell, name): the notebook, the cell's id, the name and the exercise.

    Raises
    ------
    ReleaseError
        A malformed ``answer_names`` (not a dict of lists of names), a grade_id there that is
        no solution code cell, or a cell that is not valid Python.
    """
    where = source_name or "notebook"
    cells = solution.cells

    def grading(cell) -> dict:
        return cell.get("metadata", {}).get("nbgrader", {})

    def label(i: int) -> str:
        cell_id = cells[i].get("id")
        return f"cell {cell_id!r} (cell {i})" if cell_id else f"cell {i}"

    exercises = {
        grading(c).get("grade_id", f"cell {i}"): i
        for i, c in enumerate(cells)
        if c.cell_type == "code" and grading(c).get("solution")
    }
    extra = _answer_names(solution, where, exercises)
    bound: dict[int, set[str]] = {}
    for i, cell in enumerate(cells):
        if cell.cell_type == "code":
            source = cell.source if grading(cell).get("solution") else _without_hidden_tests(
                cell.source)
            bound[i] = top_level_names(source, f"{where}: {label(i)}")
    problems: list[str] = []
    for grade_id, start in exercises.items():
        end = next(
            (
                j
                for j in range(start + 1, len(cells))
                if cells[j].cell_type == "code"
                and (grading(cells[j]).get("grade") or grading(cells[j]).get("locked"))
                and not grading(cells[j]).get("solution")
            ),
            len(cells),
        )
        answers = bound[start] | set(extra.get(grade_id, []))
        check = label(end) if end < len(cells) else "the end of the notebook"
        for j in range(end):
            if j == start or j not in bound or grading(cells[j]).get("solution"):
                continue
            for name in sorted(bound[j] & answers):
                problems.append(
                    f"{where}: {label(j)} binds {name!r}, an answer of exercise {grade_id!r} "
                    f"({label(start)}), before that exercise's check ({check}): compute it "
                    "only after the check, gated with checks.answered(...)"
                )
    return problems


def _read(path: Path):
    nbformat = _nbformat()
    try:
        return nbformat.read(str(path), as_version=4)
    except Exception as exc:  # nbformat raises several types for broken files
        raise ReleaseError(f"{path}: not a readable notebook ({exc})") from None


def _dumps(nb) -> str:
    return _nbformat().writes(nb) + "\n"


def release(
    src: str | Path = "solutions",
    dst: str | Path = "notebooks",
    *,
    check: bool = False,
    force: bool = False,
) -> list[str]:
    """Generate ``dst/NAME.ipynb`` for every ``src/NAME.ipynb``.

    Parameters
    ----------
    src, dst : path
        Folder of solution notebooks and folder of student notebooks.
    check : bool
        Write nothing; return the names of student notebooks that are missing or differ from
        a fresh generation.
    force : bool
        Replace student notebooks that were edited after generation (a backup is copied to
        ``dst/.backup/NAME-YYYYmmdd-HHMMSS-ffffff.ipynb`` first, never over an earlier backup).

    Returns
    -------
    list of str
        With ``check``: the stale notebooks. Otherwise: the notebooks written or rewritten.

    Raises
    ------
    ReleaseError
        A solution cannot be released (see :func:`student_version`), it leaks into its
        student version, or a student notebook was edited and ``force`` is not set.
    """
    src, dst = Path(src), Path(dst)
    sources = sorted(src.glob("*.ipynb"))
    if not sources:
        raise ReleaseError(f"{src}: no solution notebooks (*.ipynb) found")
    changed: list[str] = []
    for path in sources:
        solution = _read(path)
        student = student_version(solution, source_name=f"{src.name}/{path.name}")
        leaks = find_leaks(solution, student, source_name=f"{src.name}/{path.name}")
        if leaks:
            raise ReleaseError(f"{path}: the student version would leak: " + "; ".join(leaks))
        text = _dumps(student)
        target = dst / path.name
        current = target.read_text(encoding="utf-8") if target.exists() else None
        if current == text:
            continue
        changed.append(target.name)
        if check:
            continue
        if current is not None:
            existing = _read(target)
            stored = existing.metadata.get("labkit", {}).get("generated_sha256")
            if stored != _content_hash(existing):
                if not force:
                    raise ReleaseError(
                        f"{target} was changed after it was generated (a student's work, or "
                        "saved from JupyterLab); refusing to overwrite it. Move it away, or run "
                        "with --force to replace it after a backup copy in "
                        f"{dst / '.backup'}"
                    )
                backup = _backup_path(dst / ".backup", target.stem, ".ipynb")
                shutil.copy2(target, backup)
        dst.mkdir(parents=True, exist_ok=True)
        tmp = target.with_suffix(".ipynb.tmp")
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(target)
    return changed


def _backup_path(folder: Path, stem: str, suffix: str) -> Path:
    """A new, unused ``folder/STEM-YYYYmmdd-HHMMSS-ffffff[-N]SUFFIX`` (microseconds, and a
    counter if even that is taken), so two forced runs within a second keep both backups;
    the file is created empty, exclusively, to claim the name."""
    folder.mkdir(parents=True, exist_ok=True)
    stamp = time.strftime("%Y%m%d-%H%M%S") + f"-{time.time_ns() // 1000 % 1_000_000:06d}"
    for n in range(1000):
        path = folder / f"{stem}-{stamp}{f'-{n}' if n else ''}{suffix}"
        try:
            path.open("xb").close()
            return path
        except FileExistsError:
            continue
    raise ReleaseError(f"{folder}: cannot find a free backup name for {stem}{suffix}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m labkit.release", description=__doc__.split("\n")[0]
    )
    parser.add_argument("src", nargs="?", default="solutions")
    parser.add_argument("dst", nargs="?", default="notebooks")
    parser.add_argument(
        "--check", action="store_true", help="report stale notebooks, write nothing"
    )
    parser.add_argument(
        "--force", action="store_true", help="replace edited notebooks (after a backup)"
    )
    args = parser.parse_args(argv)
    try:
        changed = release(args.src, args.dst, check=args.check, force=args.force)
    except ReleaseError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.check:
        for name in changed:
            print(f"stale: {args.dst}/{name} (run make notebooks)")
        return 1 if changed else 0
    for name in changed:
        print(f"wrote {args.dst}/{name}")
    if not changed:
        print(f"{args.dst}/ is up to date")
    return 0


if __name__ == "__main__":
    sys.exit(main())

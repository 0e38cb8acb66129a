"""`pytest --nbval` at the repository root collects what `make test` runs (root conftest.py)."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("labkit_root_conftest", ROOT / "conftest.py")
root = importlib.util.module_from_spec(_spec)  # the repository root's conftest.py
_spec.loader.exec_module(root)


def _collect(*args: str) -> list[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run(
        [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-p", "no:xdist",
         "--nbval", "--collect-only", "-q", *args],
        cwd=ROOT, capture_output=True, text=True, timeout=300, env=env, check=True).stdout
    return [line for line in out.splitlines() if "::" in line]


def test_a_root_run_collects_units_solutions_and_student_notebooks_once():
    # what a root run collects, on a few test files (all of them take 10 s to import)
    ids = _collect("tests/test_model.py", "tests/test_key.py", "tests/test_browser.py",
                   "tests/test_hub.py", "solutions", "notebooks")
    files = [i.split("::")[0] for i in ids]
    solutions = sorted({f for f in files if f.startswith("solutions/")})
    assert solutions == sorted(f"solutions/{p.name}" for p in (ROOT / "solutions").glob("*.ipynb"))
    students = sorted(p.name for p in (ROOT / "notebooks").glob("*.ipynb"))
    by_nbval = sorted({Path(f).name for f in files if f.startswith("notebooks/")})
    in_browser = [i for i in ids if i.startswith("tests/test_browser.py::")]
    if by_nbval:  # no browser here: nbval runs every student notebook
        assert by_nbval == students
    else:  # the browser tests run every student notebook (03 in the explorer test)
        assert len(in_browser) >= len(students)
        assert all(f"notebooks/{n}" in "".join(in_browser) or n.startswith("03_")
                   for n in students)
    assert any(f.startswith("tests/test_model.py") for f in files)
    # the heavy files first, in the conftest's order, so the workers finish together
    heavy = [f for f in root.HEAVY_FIRST if f in files]
    assert len(heavy) == 3
    assert list(dict.fromkeys(files))[: len(heavy)] == heavy


def test_a_student_notebook_named_on_the_command_line_is_run_by_nbval():
    ids = _collect("notebooks/00_prelab_derivation.ipynb")
    assert ids and all(i.startswith("notebooks/00_prelab_derivation.ipynb::") for i in ids)


def test_a_test_file_outside_the_repository_is_collected_beside_the_repositorys(tmp_path):
    outside = tmp_path / "test_outside.py"
    outside.write_text("def test_outside():\n    assert True\n")
    ids = _collect("--rootdir", str(ROOT), str(outside), "tests/test_report.py")
    assert any(i.endswith("::test_outside") for i in ids)
    assert any(i.startswith("tests/test_report.py::") for i in ids)

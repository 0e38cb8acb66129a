"""End to end in a real browser: every solution notebook (what TAs grade from, hidden tests
included) runs in JupyterLab under Debian's headless chromium without an error in a cell, the
page, the log console or the kernel websocket (tests/test_browser.py does the student
notebooks and the explorer; a file of its own so the two share the test workers).

Skipped with one line when chromium is not installed. Screenshots go to the test's output
folder.
"""

from __future__ import annotations

import pytest

browser_support = pytest.importorskip("browser", reason="tests/browser.py")
browser_support.skip_unless_available()

NOTEBOOKS = sorted(f"solutions/{nb.name}"
                   for nb in (browser_support.REPO / "solutions").glob("*.ipynb"))

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def lab():
    with browser_support.served(folders=("solutions",)) as server:
        yield server


@pytest.fixture(scope="module")
def context():
    with browser_support.launched() as ctx:
        yield ctx


@pytest.mark.parametrize("path", NOTEBOOKS)
def test_solution_runs_in_the_browser(context, lab, path, tmp_path):
    errors = browser_support.run_notebook(context, lab, path, (1400, 1000), tmp_path)
    assert errors == [], f"{path}: screenshots in {tmp_path}"

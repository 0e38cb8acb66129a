"""pytest at the repository root: ``pytest --nbval`` runs everything ``make test`` runs.

The unit tests in tests/; the solution notebooks in solutions/ with their stored outputs
compared (nbval strict, with tests/nbval_sanitize.cfg); the student notebooks in notebooks/
run end to end without comparing outputs (they are generated without outputs: nbval-lax).
Without ``--nbval`` only the unit tests run (notebooks are not collected).

The student notebooks are run once per session: when the end-to-end browser tests run in the
same session (Debian's chromium and Playwright installed, tests/test_browser.py collected),
those run every student notebook to the end in JupyterLab and fail on any error in a cell,
the page or the kernel, so nbval does not run them a second time (the run says so in one
line); otherwise nbval runs them in lax mode. A notebook named on the command line is always
run by nbval.

The heaviest test files are scheduled first (:data:`HEAVY_FIRST`): with ``-n auto --dist
loadfile`` each file runs whole on one worker, and starting the long ones first keeps the
two workers busy to the end instead of leaving one file running alone.
"""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent
SANITIZE = ROOT / "tests" / "nbval_sanitize.cfg"
LAX_FOLDERS = (ROOT / "notebooks",)
BROWSER_TESTS = ROOT / "tests" / "test_browser.py"
#: test files (relative to the root) that take a minute or more of one worker, longest first
HEAVY_FIRST = (
    "tests/test_browser.py",
    "tests/test_browser_solutions.py",
    "tests/test_live_notebooks.py",
    "tests/test_hub.py",
    "tests/test_nbgrader_cycle.py",
    "tests/test_fitting_noise.py",
    "tests/test_cli.py",
    "tests/test_grading.py",
    "tests/test_key.py",
)


def _browser_runs_student_notebooks(config) -> bool:
    """True when this session also runs tests/test_browser.py with a browser to run it."""
    import shutil
    from importlib.util import find_spec

    if not (shutil.which("chromium") or shutil.which("chromium-browser")):
        return False
    if find_spec("playwright") is None:
        return False
    args = [Path(a.split("::")[0]).resolve() for a in config.args] or [ROOT]
    return any(a == BROWSER_TESTS or a in BROWSER_TESTS.parents for a in args)


def _named_on_command_line(config, file_path: Path) -> bool:
    return any(Path(a.split("::")[0]).resolve() == file_path.resolve() for a in config.args)


def pytest_configure(config):
    option = config.option
    if getattr(option, "nbval", False) and getattr(option, "nbval_sanitize_with", None) is None:
        option.nbval_sanitize_with = str(SANITIZE)


@pytest.hookimpl(wrapper=True)
def pytest_collect_file(file_path, parent):
    collected = yield
    if file_path.suffix == ".ipynb" and any(f in file_path.parents for f in LAX_FOLDERS):
        config = parent.config
        if (collected and not _named_on_command_line(config, file_path)
                and _browser_runs_student_notebooks(config)):
            config.stash[_RUN_IN_BROWSER] = config.stash.get(_RUN_IN_BROWSER, 0) + 1
            return []
        for node in collected or ():
            if hasattr(node, "compare_outputs"):  # nbval's IPyNbFile: run, do not compare
                node.compare_outputs = False
    return collected


_RUN_IN_BROWSER = pytest.StashKey[int]()


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(HEAVY_FIRST)}

    def key(item):
        path = Path(str(item.path)).resolve()
        rel = path.relative_to(ROOT).as_posix() if path.is_relative_to(ROOT) else ""
        return rank.get(rel, len(HEAVY_FIRST))  # a file outside the repository: unranked

    items.sort(key=key)  # stable: the order inside each file and among the rest is kept


def pytest_report_header(config):
    if getattr(config.option, "nbval", False) and _browser_runs_student_notebooks(config):
        return ("student notebooks: run end to end in JupyterLab by tests/test_browser.py "
                "(not again by nbval)")
    return None

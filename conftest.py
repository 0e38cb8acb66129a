"""pytest at the repository root: ``pytest --nbval`` runs everything ``make test`` runs.

The unit tests in tests/; the solution notebooks in solutions/ with their stored outputs
compared (nbval strict, with tests/nbval_sanitize.cfg); the student notebooks in notebooks/
run end to end without comparing outputs (they are generated without outputs: nbval-lax).
Without ``--nbval`` only the unit tests run (notebooks are not collected).
"""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent
SANITIZE = ROOT / "tests" / "nbval_sanitize.cfg"
LAX_FOLDERS = (ROOT / "notebooks",)


def pytest_configure(config):
    option = config.option
    if getattr(option, "nbval", False) and getattr(option, "nbval_sanitize_with", None) is None:
        option.nbval_sanitize_with = str(SANITIZE)


@pytest.hookimpl(wrapper=True)
def pytest_collect_file(file_path, parent):
    collected = yield
    if file_path.suffix == ".ipynb" and any(f in file_path.parents for f in LAX_FOLDERS):
        for node in collected or ():
            if hasattr(node, "compare_outputs"):  # nbval's IPyNbFile: run, do not compare
                node.compare_outputs = False
    return collected

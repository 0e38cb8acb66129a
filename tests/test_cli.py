"""The ``labkit`` command: subcommands, --help, and one clear line for every user mistake."""

from __future__ import annotations

import csv
import io
import json
import os
import subprocess
import sys
import tomllib
import types
from pathlib import Path

import pytest

from labkit import cli

ROOT = Path(__file__).resolve().parents[1]
SOLVED = ROOT / "solutions" / "00_prelab_derivation.ipynb"


def labkit(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.pop("LABKIT_DEBUG", None)
    return subprocess.run(
        [sys.executable, "-m", "labkit", *args],
        cwd=cwd or ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


def one_line_error(proc: subprocess.CompletedProcess, *fragments: str) -> str:
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


def test_the_console_script_is_declared():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert meta["project"]["scripts"]["labkit"] == "labkit.cli:main"


def test_help_lists_every_subcommand():
    proc = labkit("--help")
    assert proc.returncode == 0
    for name in ("key", "approve", "grade-summary", "report"):
        assert name in proc.stdout
    bare = labkit()
    assert bare.returncode == 2 and "grade-summary" in bare.stdout


@pytest.mark.parametrize("name", ["grade-summary", "report"])
def test_help_of_each_own_subcommand(name):
    proc = labkit(name, "--help")
    assert proc.returncode == 0, proc.stderr
    assert f"labkit {name}" in proc.stdout


@pytest.mark.parametrize(
    ("name", "module"), [("key", "labkit.key"), ("approve", "labkit.rig.approval")]
)
def test_delegated_subcommands_help_or_say_they_are_missing(name, module):
    import importlib.util

    try:
        present = importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        present = False
    proc = labkit(name, "--help")
    if present:
        assert proc.returncode == 0, proc.stderr
        assert proc.stdout.strip()
    else:
        one_line_error(proc, f"labkit {name}", "not available", module)


def test_delegation_forwards_the_arguments_and_the_exit_status(monkeypatch):
    seen = []

    def fake_main(argv=None):
        seen.append(argv)
        return 3

    monkeypatch.setitem(sys.modules, "labkit.key", types.SimpleNamespace(main=fake_main))
    assert cli.main(["key", "--roster", "class.csv", "--csv"]) == 3
    assert seen == [["--roster", "class.csv", "--csv"]]

    def exits(argv=None):
        raise SystemExit(0)  # what argparse does for --help

    monkeypatch.setitem(sys.modules, "labkit.key", types.SimpleNamespace(main=exits))
    assert cli.main(["key", "--help"]) == 0


def test_a_missing_delegated_module_is_one_line(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "labkit.rig.approval", None)  # import fails as if absent
    assert cli.main(["approve", "--design", "A"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "labkit approve" in err[0] and "not available" in err[0]


def test_an_unexpected_error_is_one_line_unless_debugging(monkeypatch, capsys):
    def broken(argv=None):
        raise KeyError("oops")

    monkeypatch.setitem(sys.modules, "labkit.key", types.SimpleNamespace(main=broken))
    monkeypatch.delenv("LABKIT_DEBUG", raising=False)
    assert cli.main(["key"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "KeyError" in err[0] and "LABKIT_DEBUG" in err[0]
    monkeypatch.setenv("LABKIT_DEBUG", "1")
    with pytest.raises(KeyError):
        cli.main(["key"])


def test_usage_mistakes_are_one_line():
    one_line_error(labkit("frobnicate"), "invalid choice", "--help")
    one_line_error(labkit("grade-summary"), "required", "SUBMISSION")
    one_line_error(labkit("grade-summary", "--timeout", "soon", str(SOLVED)), "--timeout")
    one_line_error(labkit("report"), "required", "NOTEBOOK")
    one_line_error(labkit("report", str(SOLVED), "--pdf", "--no-pdf"), "not allowed")


def test_bad_files_are_one_line(tmp_path):
    one_line_error(labkit("grade-summary", str(tmp_path / "nope.ipynb")), "no such file")
    notes = tmp_path / "notes.txt"
    notes.write_text("not a notebook at all\n")
    one_line_error(labkit("grade-summary", str(notes)), "notes.txt", "not a Jupyter notebook")
    plain = tmp_path / "plain.ipynb"
    plain.write_text(
        json.dumps(
            {
                "cells": [{"cell_type": "code", "source": "print(1)", "metadata": {},
                           "outputs": [], "execution_count": None}],
                "metadata": {},
                "nbformat": 4,
                "nbformat_minor": 5,
            }
        )
    )
    one_line_error(labkit("grade-summary", str(plain)), "plain.ipynb", "not a labkit notebook")
    # checked before anything runs: a good notebook and a bad one give the error, no table
    proc = labkit("grade-summary", str(SOLVED), str(plain))
    one_line_error(proc, "not a labkit notebook")
    assert proc.stdout == ""
    one_line_error(labkit("report", str(tmp_path / "nope.ipynb")), "no such file")
    one_line_error(labkit("report", str(notes)), "not a Jupyter notebook")


def test_grade_summary_of_stored_outputs_table_and_csv(tmp_path):
    proc = labkit("grade-summary", "--no-execute", str(SOLVED))
    assert proc.returncode == 0, proc.stderr
    assert "ex2-check" in proc.stdout and "6 ok, 1 written" in proc.stdout
    out = tmp_path / "summary.csv"
    proc = labkit("grade-summary", "--no-execute", "--csv", str(out), str(SOLVED))
    assert proc.returncode == 0, proc.stderr
    rows = list(csv.DictReader(io.StringIO(out.read_text())))
    assert [r["status"] for r in rows] == ["ok"] * 5 + ["written", "ok"]
    again = labkit("grade-summary", "--no-execute", "--csv", str(out), str(SOLVED))
    one_line_error(again, "exists already")
    assert list(csv.DictReader(io.StringIO(out.read_text()))) == rows  # not overwritten
    stdout_csv = labkit("grade-summary", "--no-execute", "--csv", "-", str(SOLVED))
    assert list(csv.DictReader(io.StringIO(stdout_csv.stdout))) == rows


def test_report_writes_html_and_refuses_to_overwrite(tmp_path):
    target = tmp_path / "prelab.html"
    proc = labkit("report", str(SOLVED), "-o", str(target), "--no-pdf")
    assert proc.returncode == 0, proc.stderr
    assert f"wrote {target}" in proc.stdout
    first = target.read_bytes()
    assert b"<mjx" not in first and b"MathJax" in first
    one_line_error(labkit("report", str(SOLVED), "-o", str(target), "--no-pdf"), "exists already")
    assert target.read_bytes() == first
    proc = labkit("report", str(SOLVED), "-o", str(target), "--no-pdf", "--force")
    assert proc.returncode == 0, proc.stderr

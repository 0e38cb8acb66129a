"""Printed lines fit a narrow browser window: at most 72 characters in every stored output of
the solution notebooks (what students see is the same code's output).

JupyterLab wraps a longer output line at the window's edge (between words with the lab's
binder/custom/custom.css, anywhere in a word without it), which breaks tables and readouts.
Checked: stream outputs (stdout, stderr) and text/plain results that JupyterLab shows as text
(no richer type such as HTML, an image or a widget view beside them).
"""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest

REPO = Path(__file__).resolve().parents[1]
WIDTH = 72
SOLUTIONS = sorted((REPO / "solutions").glob("*.ipynb"))


def long_lines(nb, width: int = WIDTH) -> list[str]:
    """Every printed line of ``nb``'s stored outputs longer than ``width`` characters, as
    "cell <id>, <output kind>, line <n> (<length> chars): <start of the line>"."""
    found = []
    for cell in nb.cells:
        for out in cell.get("outputs", []) if cell.cell_type == "code" else []:
            if out.output_type == "stream":
                kind, text = out.name, out.text
            elif out.output_type in ("execute_result", "display_data") and set(
                    out.get("data", {})) == {"text/plain"}:
                kind, text = "text/plain", out.data["text/plain"]
            else:
                continue
            for n, line in enumerate(text.splitlines(), 1):
                if len(line) > width:
                    found.append(f"cell {cell.get('id', '?')}, {kind}, line {n} "
                                 f"({len(line)} chars): {line[:40]}...")
    return found


def test_long_lines_are_found():
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(id="c1", outputs=[
        nbformat.v4.new_output("stream", name="stdout", text="ok\n" + "x" * 73 + "\n"),
        nbformat.v4.new_output("execute_result", data={"text/plain": "y" * 80},
                               execution_count=1),
        # a widget's text/plain is not what the browser shows
        nbformat.v4.new_output("display_data", data={
            "text/plain": "z" * 80, "application/vnd.jupyter.widget-view+json": {}}),
        nbformat.v4.new_output("stream", name="stdout", text="w" * 72 + "\n"),
    ])])
    assert long_lines(nb) == [
        "cell c1, stdout, line 2 (73 chars): " + "x" * 40 + "...",
        "cell c1, text/plain, line 1 (80 chars): " + "y" * 40 + "...",
    ]


@pytest.mark.parametrize("path", SOLUTIONS, ids=[p.name for p in SOLUTIONS])
def test_printed_lines_fit_72_characters(path):
    found = long_lines(nbformat.read(path, as_version=4))
    assert found == [], (f"solutions/{path.name}: {len(found)} printed line(s) longer than "
                         f"{WIDTH} characters:\n" + "\n".join(found))

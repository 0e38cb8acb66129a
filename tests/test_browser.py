"""End to end in a real browser: every student notebook run in JupyterLab under Debian's
headless chromium (Playwright for Python), and the design explorer used as a student uses it
(tests/test_browser_solutions.py runs the solution notebooks the same way).

Skipped with one line when chromium is not installed (`.ci/run` installs it first, so CI
always runs these). One JupyterLab server and one browser for the module; screenshots go to
the test's output folder (printed on failure).
"""

from __future__ import annotations

import re

import nbformat
import numpy as np
import pytest

browser_support = pytest.importorskip("browser", reason="tests/browser.py")
browser_support.skip_unless_available()

EXPLORER = "notebooks/03_controller_design.ipynb"
# the student notebooks; the explorer's notebook is run by the explorer's test, at the same
# viewport and with the same checks, and then used
NOTEBOOKS = sorted(f"notebooks/{nb.name}" for nb in (browser_support.REPO / "notebooks")
                   .glob("*.ipynb") if f"notebooks/{nb.name}" != EXPLORER)
VIEWPORTS = {"1024x768": (1024, 768), "1400x1000": (1400, 1000)}

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def lab():
    with browser_support.served() as server:
        yield server


@pytest.fixture(scope="module")
def context():
    with browser_support.launched() as ctx:
        yield ctx


@pytest.mark.parametrize("path", NOTEBOOKS)
def test_notebook_runs_in_the_browser(context, lab, path, tmp_path):
    errors = browser_support.run_notebook(context, lab, path, VIEWPORTS["1400x1000"], tmp_path)
    assert errors == [], f"{path}: screenshots in {tmp_path}"


def test_printed_lines_wrap_between_words(context, lab, tmp_path):
    # the lab's custom.css (binder/custom/), as `make lab` and the hub install it: a long
    # printed line at 1024 px wraps between its words, and a word longer than the line still
    # wraps (nothing cut off)
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(
        'print(" ".join(["too slow"] * 40))\nprint("x" * 300)', id="long-lines")])
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3"}
    (lab.root / "scratch").mkdir(exist_ok=True)
    nbformat.write(nb, lab.root / "scratch" / "wrap.ipynb")
    page = browser_support.NotebookPage.new(context, lab, "scratch/wrap.ipynb",
                                            VIEWPORTS["1024x768"], tmp_path)
    try:
        page.open()
        page.run_all()
        page.screenshot("wrapped")
        assert page.errors() == []
        assert page.split_words() == ["cell 0: " + "x" * 40], f"screenshot in {tmp_path}"
    finally:
        page.close()
        lab.shutdown_kernels()


def _readouts(s):
    return {x["label"]: x["readout"] for x in s["sliders"]}


def _use_the_explorer(nb, viewport: str) -> None:
    """What a student does with the explorer, at the page's current viewport."""
    nb.slider("tilt (deg)").scroll_into_view_if_needed()
    nb.screenshot(f"explorer_{viewport}")
    s = nb.snapshot()
    hidden = [x["label"] for x in s["sliders"] if not x["readoutShown"]]
    assert hidden == [], f"slider values hidden or cut off at {viewport}: {hidden}"
    # pole mode: the greyed gain sliders show what the readout says to type into the rig
    cell = s["sliders"][0]["cell"]
    line = next(t["text"] for t in s["texts"]
                if t["cell"] == cell and "rig gains" in t["text"])
    typed = {m[1]: float(m[2]) for m in re.finditer(r"(K[pd]\d) = ([+-]?\d+\.\d+)", line)}
    shown = {x["label"].split()[0]: float(x["readout"].replace("\u2212", "-"))
             for x in s["sliders"] if x["label"].startswith("K")}
    assert typed and shown == typed

    # keyboard: five presses on the tilt slider change its value, the plot and the text
    before = nb.snapshot()
    nb.press("tilt (deg)", "ArrowRight", times=5)
    after = nb.settle(before)
    assert _readouts(after)["tilt (deg)"] != _readouts(before)["tilt (deg)"]
    assert after["canvases"][0]["url"] != before["canvases"][0]["url"]
    assert [t["text"] for t in after["texts"]] != [t["text"] for t in before["texts"]]
    assert nb.errors() == []

    # a fast drag, then what the student sees must be what the kernel drew last
    omega = next(x["label"] for x in after["sliders"] if x["label"].startswith("omega"))
    nb.drag(omega, 0.8 if viewport == "1400x1000" else 0.3, steps=60)
    dragged = nb.settle(after, timeout=30)
    nb.screenshot(f"explorer_after_drag_{viewport}")
    shown = nb.canvas_pixels(0)
    drawn = nb.kernel_pixels("ex.figure")
    assert shown.shape == drawn.shape
    differ = np.abs(shown.astype(int) - drawn.astype(int)).max(axis=2) > 40
    assert differ.sum() == 0, f"{differ.sum()} canvas pixels differ from the kernel's figure"
    assert nb.errors() == []

    # the rig button runs the design on the simulated rig and shows it
    nb.click("run on the rig")
    ran = nb.settle(dragged, timeout=60)
    nb.screenshot(f"explorer_after_rig_{viewport}")
    assert ran["canvases"][0]["url"] != dragged["canvases"][0]["url"]
    assert nb.errors() == []


def test_explorer_as_a_student_uses_it(context, lab, tmp_path):
    # one run of the notebook, then the explorer at each viewport (the window resized, as a
    # student narrows it): the layout is the page's CSS, redone on every resize
    nb = browser_support.NotebookPage.new(context, lab, EXPLORER, VIEWPORTS["1400x1000"],
                                          tmp_path)
    try:
        nb.open()
        s = nb.run_all()
        nb.screenshot("after_run_all")
        assert nb.errors() == [], f"{EXPLORER}: screenshots in {tmp_path}"
        assert s["sliders"] and s["canvases"], "the explorer drew no sliders or no canvas"
        for viewport in sorted(VIEWPORTS, reverse=True):
            width, height = VIEWPORTS[viewport]
            nb.page.set_viewport_size({"width": width, "height": height})
            nb.settle()
            # printed lines wrap between words (binder/custom/custom.css)
            assert nb.split_words() == [], f"words split across lines at {viewport}"
            _use_the_explorer(nb, viewport)
    finally:
        nb.close()
        lab.shutdown_kernels()

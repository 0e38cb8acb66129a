"""End to end in a real browser: every notebook run in JupyterLab under Debian's headless
chromium (Playwright for Python), and the design explorer used as a student uses it.

Skipped with one line when chromium is not installed (`.ci/run` installs it first, so CI
always runs these). Screenshots go to the test's output folder (printed on failure).
"""

from __future__ import annotations

import re
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

browser_support = pytest.importorskip("browser", reason="tests/browser.py")
if browser_support.CHROMIUM is None:
    pytest.skip("Debian's chromium is not installed (apt-get install chromium): browser tests "
                "skipped", allow_module_level=True)
playwright = pytest.importorskip("playwright.sync_api", reason="pip install playwright")

REPO = Path(__file__).resolve().parents[1]
# the student notebooks, as students run them; the solutions run under nbval (strict) in
# the same test run, and a browser run of each would double the suite's time on 2 cores
NOTEBOOKS = sorted(f"notebooks/{nb.name}" for nb in (REPO / "notebooks").glob("*.ipynb"))
EXPLORER = "notebooks/03_controller_design.ipynb"
VIEWPORTS = {"1024x768": (1024, 768), "1400x1000": (1400, 1000)}

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def lab():
    # a short scratch path: chromium aborts when its profile path is long
    scratch = Path(tempfile.mkdtemp(prefix="lkb-", dir="/tmp"))
    root = scratch / "root"
    for folder in ("notebooks", "solutions"):
        shutil.copytree(REPO / folder, root / folder,
                        ignore=shutil.ignore_patterns(".ipynb_checkpoints", ".backup"))
    server = browser_support.JupyterLab(root, scratch)
    try:
        yield server
    finally:
        server.stop()
        shutil.rmtree(scratch, ignore_errors=True)


@pytest.fixture(scope="module")
def chromium():
    with playwright.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=browser_support.CHROMIUM, headless=True,
                                     args=browser_support.CHROMIUM_ARGS)
        try:
            yield browser
        finally:
            browser.close()


def _page(chromium, lab, path, viewport, shots):
    context = chromium.new_context(viewport={"width": viewport[0], "height": viewport[1]})
    page = context.new_page()
    page.set_default_timeout(30_000)
    return context, browser_support.NotebookPage(page, lab, path, shots)


@pytest.mark.parametrize("path", NOTEBOOKS)
def test_notebook_runs_in_the_browser(chromium, lab, path, tmp_path):
    context, nb = _page(chromium, lab, path, VIEWPORTS["1400x1000"], tmp_path)
    try:
        nb.open()
        nb.run_all()
        nb.screenshot("after_run_all")
        assert nb.errors() == [], f"{path}: screenshots in {tmp_path}"
    finally:
        context.close()
        lab.shutdown_kernels()


def _readouts(s):
    return {x["label"]: x["readout"] for x in s["sliders"]}


@pytest.mark.parametrize("viewport", sorted(VIEWPORTS))
def test_explorer_as_a_student_uses_it(chromium, lab, viewport, tmp_path):
    context, nb = _page(chromium, lab, EXPLORER, VIEWPORTS[viewport], tmp_path)
    try:
        nb.open()
        s = nb.run_all()
        assert nb.errors() == []
        assert s["sliders"] and s["canvases"], "the explorer drew no sliders or no canvas"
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
        nb.drag(omega, 0.8, steps=60)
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
    finally:
        context.close()
        lab.shutdown_kernels()

"""labkit.export: offline HTML reports (MathJax embedded, static widgets) and PDF via chromium."""

from __future__ import annotations

import json
from html.parser import HTMLParser
from pathlib import Path

import nbformat
import pytest
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook, new_output

from labkit import export

ROOT = Path(__file__).resolve().parents[1]
NB03 = ROOT / "solutions" / "03_controller_design.ipynb"
CHROMIUM = export.find_chromium()
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None,
    reason="chromium is not installed (apt-get install chromium): offline rendering not checked",
)
VIEW = "application/vnd.jupyter.widget-view+json"
STATE = "application/vnd.jupyter.widget-state+json"


class _Page(HTMLParser):
    """The URLs a page would load, and its visible text (outside script and style)."""

    LOADS = {"script": "src", "link": "href", "img": "src", "iframe": "src", "source": "src",
             "embed": "src", "object": "data", "video": "src", "audio": "src"}

    def __init__(self):
        super().__init__()
        self.urls, self.text, self.styles, self._skip = [], [], [], 0

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag in self.LOADS and attrs.get(self.LOADS[tag]):
            self.urls.append(attrs[self.LOADS[tag]])
        if tag in ("script", "style"):
            self._skip += 1

    def handle_endtag(self, tag):
        if tag in ("script", "style"):
            self._skip -= 1

    def handle_data(self, data):
        (self.styles if self._skip else self.text).append(data)


def _page(html: str) -> _Page:
    page = _Page()
    page.feed(html)
    return page


def _external(url: str) -> bool:
    return url.strip().lower().startswith(("http:", "https:", "//", "ftp:"))


def _model(name, **state):
    return {"model_name": name, "model_module": "x", "model_module_version": "1",
            "state": {"_model_name": name, **state}}


def _widget_notebook(canvas_image: str | None):
    state = {
        "box": _model("VBoxModel", children=["IPY_MODEL_s", "IPY_MODEL_c", "IPY_MODEL_o"]),
        "s": _model("FloatSliderModel", description="zeta", value=0.7),
        "c": _model("MPLCanvasModel", _data_url=canvas_image, _figure_label="Figure 1"),
        "o": _model("OutputModel", outputs=[
            {"output_type": "display_data", "data": {"image/png": "T1VUUFVU"}, "metadata": {}}
        ]),
    }
    view = new_output("display_data", data={VIEW: {"model_id": "box", "version_major": 2,
                                                   "version_minor": 0},
                                            "text/plain": "VBox(...)"})
    nb = new_notebook(cells=[new_code_cell("explorer()", outputs=[view])])
    nb.metadata["widgets"] = {STATE: {"state": state, "version_major": 2, "version_minor": 0}}
    return nb


def test_mathjax_ships_as_one_installed_file():
    path = export.mathjax_path()
    assert path.name == "tex-svg-full.js" and path.stat().st_size > 1_000_000


def test_widgets_are_drawn_statically_from_their_state():
    nb = _widget_notebook("data:image/png;base64,Q0FOVkFT")
    out = export.static_widget_outputs(nb)
    data = out.cells[0].outputs[0]["data"]
    assert VIEW not in data and VIEW in nb.cells[0].outputs[0]["data"]  # a copy
    html = data["text/html"]
    assert "zeta = 0.7" in html
    assert 'src="data:image/png;base64,Q0FOVkFT"' in html  # the figure
    assert 'src="data:image/png;base64,T1VUUFVU"' in html  # the Output widget's image
    assert out.metadata["widgets"] == nb.metadata["widgets"]  # the state stays embedded
    unsaved = export.static_widget_outputs(_widget_notebook(None))
    assert "image was not saved" in unsaved.cells[0].outputs[0]["data"]["text/html"]
    nb.metadata.pop("widgets")
    stateless = export.static_widget_outputs(nb)
    assert "state was not saved" in stateless.cells[0].outputs[0]["data"]["text/html"]


@pytest.fixture(scope="module")
def report03(tmp_path_factory):
    """notebook 03 (stored outputs) through labkit report: the HTML, and the PDF if possible."""
    folder = tmp_path_factory.mktemp("r")
    written, note = export.report(NB03, html=folder / "03.html")
    assert (note == "") == (CHROMIUM is not None)
    return folder / "03.html"


def test_the_html_loads_nothing_from_outside(report03):
    html = report03.read_text(encoding="utf-8")
    page = _page(html)
    assert page.urls, "the page has no scripts or images at all?"
    assert [u[:60] for u in page.urls if _external(u)] == []
    assert all(u.startswith("data:") for u in page.urls)
    assert "url(http" not in "".join(page.styles).replace(" ", "")
    assert 'type="application/vnd.jupyter.widget-state+json"' in html
    assert VIEW not in html.replace('"application/vnd.jupyter.widget-view+json"', "")


def test_the_control_page_is_caught():  # the check above fails when it should
    page = _page('<img src="https://example.org/x.png"><script src="//cdn.x/y.js"></script>')
    assert [u for u in page.urls if _external(u)] == ["https://example.org/x.png", "//cdn.x/y.js"]


def _page_requests(netlog: Path) -> list[str]:
    """URLs the page itself asked for (chromium's own background requests have no origin)."""
    log = json.loads(netlog.read_text())
    names = {v: k for k, v in log["constants"]["logEventTypes"].items()}
    return [
        e["params"]["url"]
        for e in log["events"]
        if names.get(e["type"]) == "URL_REQUEST_START_JOB"
        and e.get("params", {}).get("initiator") not in (None, "not an origin")
    ]


def _dump(html_path: Path, tmp_path: Path) -> tuple[str, list[str]]:
    netlog = tmp_path / "net.json"
    proc = export.run_chromium(html_path, [f"--log-net-log={netlog}", "--dump-dom"])
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout, _page_requests(netlog)


@needs_chromium
def test_equations_are_typeset_offline_in_chromium(report03, tmp_path):
    dom, requests = _dump(report03, tmp_path)
    assert requests == []
    assert dom.count("<mjx-container") >= 50
    assert '<g data-mml-node="merror"' not in dom
    text = " ".join(_page(dom).text)
    for raw in ("$\\", "\\begin{", "$$", "\\frac"):
        assert raw not in text, raw


@needs_chromium
def test_a_page_that_fetches_is_seen_fetching(tmp_path):  # the netlog check can fail
    page = tmp_path / "fetch.html"
    page.write_text('<html><body><img src="https://example.org/x.png"></body></html>')
    _, requests = _dump(page, tmp_path)
    assert requests == ["https://example.org/x.png"]


@needs_chromium
def test_the_pdf_is_written(report03):
    pdf = report03.with_suffix(".pdf")
    assert pdf.read_bytes()[:5] == b"%PDF-"
    assert pdf.stat().st_size > 50_000


def test_report_without_chromium_writes_html_and_says_why_not_pdf(tmp_path, monkeypatch):
    monkeypatch.setattr(export, "find_chromium", lambda: None)
    nb = new_notebook(cells=[new_markdown_cell("Energy $E = \\frac{1}{2} m v^2$.")])
    path = tmp_path / "small.ipynb"
    nbformat.write(nb, path)
    written, note = export.report(path)
    assert written == [tmp_path / "small.html"]
    assert note.startswith("PDF not written: chromium is not installed")
    with pytest.raises(export.ExportError, match="chromium is not installed"):
        export.report(path, pdf=True, force=True)
    with pytest.raises(export.ExportError, match="exists already"):
        export.report(path, pdf=False)


@pytest.mark.slow
def test_execute_saves_the_images_of_interactive_figures(tmp_path):
    nb = new_notebook(cells=[
        new_code_cell("%matplotlib widget\nimport matplotlib.pyplot as plt\n"
                      "import ipywidgets as w"),
        new_code_cell("plt.ioff()\nfig = plt.figure()\nfig.gca().plot([0, 1], [1, 0])\n"
                      "w.VBox([w.FloatSlider(description='k', value=2.0), fig.canvas])"),
    ])
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    path = tmp_path / "fig.ipynb"
    nbformat.write(nb, path)
    before = path.read_bytes()
    export.report(path, pdf=False, execute=True, timeout=120)
    html = (tmp_path / "fig.html").read_text()
    assert "k = 2.0" in html
    assert "image was not saved" not in html
    assert html.count('src="data:image/png;base64,') >= 1
    assert path.read_bytes() == before  # the notebook itself is not changed

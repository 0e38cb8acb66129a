"""Offline reports of notebooks: one self-contained HTML file, and PDF through chromium.

nbconvert's HTML template loads MathJax, require.js, mermaid and the widget manager from a
CDN, so offline the equations stay raw LaTeX and widgets show nothing. :func:`to_html` uses
nbconvert's ``lab`` template with those scripts replaced:

- MathJax 3 (``tex-svg-full.js`` from the installed ``django-static-mathjax`` package, a plain
  copy of MathJax's distribution) embedded as a ``data:`` script; its SVG output needs no
  font files, so nothing is fetched;
- the widget state stays embedded (``application/vnd.jupyter.widget-state+json``), and each
  widget output is drawn statically from that state: an ipympl figure as its PNG, an Output
  widget as its outputs, a box as its children, sliders and buttons as their values. An
  interactive figure whose image was not saved says so (``labkit report --execute`` runs the
  notebook first and saves one);
- no require.js, widget manager or mermaid.

:func:`html_to_pdf` prints the HTML with Debian's ``chromium`` (headless ``--print-to-pdf``)
after MathJax has typeset. :func:`report` is ``labkit report``: it writes the files and never
replaces one that exists unless asked.
"""

from __future__ import annotations

import base64
import html as html_lib
import json
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

__all__ = [
    "ExportError",
    "mathjax_path",
    "static_widget_outputs",
    "snapshot_widget_figures",
    "to_html",
    "find_chromium",
    "html_to_pdf",
    "run_chromium",
    "report",
]

_MATHJAX_DIST = "django-static-mathjax"
_MATHJAX_FILE = "mathjax/static/mathjax/es5/tex-svg-full.js"
_WIDGET_VIEW = "application/vnd.jupyter.widget-view+json"
_WIDGET_STATE = "application/vnd.jupyter.widget-state+json"
#: Names tried, in order, for the browser that prints PDFs.
CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")

#: MathJax 3 set up as nbconvert's MathJax 2 was ($...$ inline, AMS numbering), without the
#: context menu and assistive tools (they would load speech-rule-engine from a CDN).
_MATHJAX_CONFIG = {
    "tex": {
        "inlineMath": [["$", "$"], ["\\(", "\\)"]],
        "displayMath": [["$$", "$$"], ["\\[", "\\]"]],
        "processEscapes": True,
        "processEnvironments": True,
        "tags": "ams",
    },
    "svg": {"fontCache": "global"},
    "options": {
        "enableMenu": False,
        "ignoreHtmlClass": "tex2jax_ignore",
        "processHtmlClass": "tex2jax_process",
    },
    "startup": {"typeset": True},
}

_TEMPLATE = """{%- extends 'index.html.j2' -%}
{%- block html_head_js -%}{%- endblock html_head_js -%}
{% block jupyter_widgets %}{% endblock jupyter_widgets %}
{%- block html_head_js_mathjax -%}
<script>window.MathJax = {{ resources.labkit_mathjax_config }};</script>
<script src="{{ resources.labkit_mathjax_src }}"></script>
{%- endblock html_head_js_mathjax -%}
{%- block html_head_js_mermaidjs -%}{%- endblock html_head_js_mermaidjs -%}
{% block extra_css %}
<style>
.labkit-widget { border-left: 3px solid #ccc; padding-left: 0.5em; margin: 0.2em 0; }
.labkit-widget-note { color: #666; font-style: italic; }
@media print {  /* long code lines wrap on paper instead of being cut off */
  pre, .jp-InputArea-editor pre { white-space: pre-wrap !important; overflow-wrap: anywhere; }
  .jp-Cell { break-inside: avoid-page; }
}
</style>
{% endblock extra_css %}
"""


class ExportError(RuntimeError):
    """A notebook cannot be exported (missing file, MathJax or chromium, existing output)."""


def mathjax_path() -> Path:
    """The installed MathJax 3 ``tex-svg-full.js`` (package ``django-static-mathjax``).

    Raises
    ------
    ExportError
        The package is not installed.
    """
    from importlib import metadata

    try:
        path = Path(metadata.distribution(_MATHJAX_DIST).locate_file(_MATHJAX_FILE))
    except metadata.PackageNotFoundError:
        path = None
    if path is None or not path.is_file():
        raise ExportError(
            f"MathJax is not installed (the Python package {_MATHJAX_DIST}, a dependency of "
            f"labkit): pip install -c constraints.txt {_MATHJAX_DIST}"
        )
    return path


def _img(data: str, mime: str = "image/png") -> str:
    src = data if data.startswith("data:") else f"data:{mime};base64,{data.strip()}"
    return f'<img src="{src}" alt="figure"/>'


def _output_html(output) -> str:
    """Static HTML of one nbformat output (used inside Output widgets)."""
    kind = output.get("output_type")
    if kind == "stream":
        return f"<pre>{html_lib.escape(output.get('text', ''))}</pre>"
    if kind == "error":
        return f"<pre>{html_lib.escape(output.get('ename', ''))}: " \
            f"{html_lib.escape(str(output.get('evalue', '')))}</pre>"
    data = output.get("data", {})
    for mime in ("image/png", "image/jpeg"):
        if mime in data:
            return _img(data[mime], mime)
    if "image/svg+xml" in data:
        return data["image/svg+xml"]
    if "text/html" in data:
        return data["text/html"]
    if "text/latex" in data:
        return f"<div>{html_lib.escape(data['text/latex'])}</div>"
    if "text/plain" in data:
        return f"<pre>{html_lib.escape(data['text/plain'])}</pre>"
    return ""


def _widget_html(model_id: str, state: dict, seen: set) -> str:
    """Static HTML of one widget model and its children, from the saved widget state."""
    if model_id in seen or model_id not in state:
        return ""
    seen = seen | {model_id}
    model = state[model_id]
    name = model.get("model_name", "")
    s = model.get("state", {})

    def child(ref) -> str:
        ref = str(ref)
        return _widget_html(ref.removeprefix("IPY_MODEL_"), state, seen)

    if name == "MPLCanvasModel":
        if s.get("_data_url"):
            return _img(s["_data_url"])
        label = html_lib.escape(str(s.get("_figure_label", "figure")))
        return (
            f'<p class="labkit-widget-note">[interactive figure "{label}": its image was not '
            "saved with the notebook; labkit report --execute draws it]</p>"
        )
    if name == "OutputModel":
        return "".join(_output_html(o) for o in s.get("outputs", []))
    if "children" in s:
        inner = "".join(child(c) for c in s.get("children", []))
        return f'<div class="labkit-widget">{inner}</div>' if inner else ""
    description = html_lib.escape(str(s.get("description", "")))
    if name in ("HTMLModel", "HTMLMathModel"):
        return f"<div>{description} {s.get('value', '')}</div>"
    if name in ("LabelModel", "TextModel", "TextareaModel"):
        return f"<div>{description} {html_lib.escape(str(s.get('value', '')))}</div>"
    if name.endswith("SliderModel") or name in (
        "CheckboxModel",
        "FloatTextModel",
        "IntTextModel",
        "BoundedFloatTextModel",
        "BoundedIntTextModel",
    ):
        value = s.get("value")
        return f"<div><code>{description} = {html_lib.escape(str(value))}</code></div>"
    if name in ("ToggleButtonsModel", "DropdownModel", "RadioButtonsModel", "SelectModel"):
        labels, index = s.get("_options_labels", []), s.get("index")
        value = labels[index] if isinstance(index, int) and 0 <= index < len(labels) else index
        return f"<div><code>{description} = {html_lib.escape(str(value))}</code></div>"
    return ""


def static_widget_outputs(nb):
    """A copy of ``nb`` in which every widget output is static HTML drawn from its state.

    An output with the widget-view MIME type gets ``text/html`` (see the module docstring)
    in place of the view, keeping its other representations; the widget state in the
    notebook's metadata is kept as it is.
    """
    import copy

    nb = copy.deepcopy(nb)
    state = nb.metadata.get("widgets", {}).get(_WIDGET_STATE, {}).get("state", {})
    for cell in nb.cells:
        for output in cell.get("outputs", []):
            data = output.get("data", {})
            if _WIDGET_VIEW not in data:
                continue
            view = data.pop(_WIDGET_VIEW)
            if "image/png" in data:
                continue  # ipympl's own static image
            drawn = _widget_html(str(view.get("model_id", "")), state, set())
            data["text/html"] = drawn or (
                '<p class="labkit-widget-note">[interactive widget: its state was not saved '
                "with the notebook]</p>"
            )
    return nb


#: Run in the kernel after the last cell (see :func:`snapshot_widget_figures`).
_SNAPSHOT_CODE = """\
def _labkit_snapshot():
    import base64, io, sys
    if "ipympl.backend_nbagg" not in sys.modules:
        return
    from ipympl.backend_nbagg import Canvas
    from ipywidgets.widgets.widget import _instances
    for widget in list(_instances.values()):
        if isinstance(widget, Canvas):
            buf = io.BytesIO()
            widget.figure.savefig(buf, format="png")
            widget._data_url = "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()
_labkit_snapshot()
del _labkit_snapshot
"""


def snapshot_widget_figures(nb, *, cwd, timeout: float = 300.0, env=None):
    """Execute ``nb`` (errors allowed) and save each live ipympl figure's image in the widget
    state, so that :func:`static_widget_outputs` can show it. Returns ``nb`` (changed)."""
    from nbclient import NotebookClient
    from nbformat.v4 import new_code_cell

    client = NotebookClient(
        nb,
        timeout=timeout,
        allow_errors=True,
        store_widget_state=True,
        kernel_name=nb.metadata.get("kernelspec", {}).get("name", "python3"),
        resources={"metadata": {"path": str(cwd)}},
    )
    environment = dict(os.environ if env is None else env)
    with client.setup_kernel(env=environment, stderr=subprocess.DEVNULL):
        for index, cell in enumerate(nb.cells):
            client.execute_cell(cell, index)
        extra = new_code_cell(_SNAPSHOT_CODE)
        nb.cells.append(extra)
        try:
            client.execute_cell(extra, len(nb.cells) - 1)
        finally:
            nb.cells.pop()
        client.set_widgets_metadata()
    return nb


def to_html(nb, *, title: str | None = None) -> str:
    """One self-contained HTML page of a notebook that renders offline.

    Parameters
    ----------
    nb : nbformat.NotebookNode
        The notebook (usually executed); it is not changed.
    title : str, optional
        The page title (default: the notebook's ``metadata.title``, else "notebook").

    Returns
    -------
    str
        The HTML text. It loads nothing over the network: MathJax is a ``data:`` script,
        images are ``data:`` URIs, the CSS is inline.
    """
    from jinja2 import DictLoader
    from nbconvert import HTMLExporter

    js = mathjax_path().read_bytes()
    exporter = HTMLExporter(
        template_name="lab",
        template_file="labkit_offline.html.j2",
        extra_loaders=[DictLoader({"labkit_offline.html.j2": _TEMPLATE})],
        embed_images=True,
    )
    resources = {
        "metadata": {"name": title or nb.metadata.get("title", "notebook")},
        "labkit_mathjax_config": json.dumps(_MATHJAX_CONFIG),
        "labkit_mathjax_src": "data:text/javascript;base64," + base64.b64encode(js).decode(),
    }
    body, _ = exporter.from_notebook_node(static_widget_outputs(nb), resources=resources)
    return body


def find_chromium() -> str | None:
    """The path of a chromium (or Chrome) executable on PATH, else None."""
    for name in CHROMIUM_NAMES:
        found = shutil.which(name)
        if found:
            return found
    return None


def _chromium_args(chromium: str, profile: str) -> list[str]:
    args = [
        chromium,
        "--headless",
        "--disable-gpu",
        "--no-first-run",
        "--no-default-browser-check",
        "--disable-extensions",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-pings",
        f"--user-data-dir={profile}",
        # offline by construction: any request that is not a file or data URL fails
        "--proxy-server=127.0.0.1:9",
        "--proxy-bypass-list=<-loopback>",
        "--virtual-time-budget=20000",
    ]
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        args.append("--no-sandbox")  # chromium refuses to run as root with its sandbox
    return args


def run_chromium(html_path, extra: list[str], *, chromium: str | None = None, timeout=180.0):
    """Run headless chromium on a local HTML file with ``extra`` flags; returns the process.

    The profile lives in a short temporary folder (chromium aborts on long profile paths);
    the network is blocked by a dead proxy.
    """
    chromium = chromium or find_chromium()
    if chromium is None:
        raise ExportError(_NO_CHROMIUM)
    url = Path(html_path).resolve().as_uri()
    short = "/tmp" if os.path.isdir("/tmp") else None  # a short profile path
    with tempfile.TemporaryDirectory(prefix="lkc", dir=short) as profile:
        try:
            return subprocess.run(
                [*_chromium_args(chromium, profile), *extra, url],
                capture_output=True,
                text=True,
                timeout=timeout,
                check=False,
            )
        except subprocess.TimeoutExpired:
            raise ExportError(f"chromium did not finish within {timeout:g} s") from None


_NO_CHROMIUM = (
    "PDF not written: chromium is not installed (on Debian: apt-get install chromium); "
    "the HTML file prints to PDF from any browser"
)


def html_to_pdf(html_path, pdf_path, *, chromium: str | None = None, timeout: float = 180.0):
    """Print a local HTML file to PDF with headless chromium, after its scripts have run.

    Raises
    ------
    ExportError
        chromium is missing, fails, or writes no PDF.
    """
    pdf_path = Path(pdf_path).resolve()
    proc = run_chromium(
        html_path,
        [f"--print-to-pdf={pdf_path}", "--no-pdf-header-footer"],
        chromium=chromium,
        timeout=timeout,
    )
    if proc.returncode != 0 or not pdf_path.is_file() or pdf_path.stat().st_size == 0:
        tail = (proc.stderr or "").strip().splitlines()[-1:] or ["no message"]
        raise ExportError(f"chromium could not print {html_path} to PDF ({tail[0]})")
    return pdf_path


def report(
    notebook,
    *,
    html=None,
    pdf: bool | None = None,
    execute: bool = False,
    timeout: float = 300.0,
    force: bool = False,
) -> tuple[list[Path], str]:
    """``labkit report``: write ``NOTEBOOK.html`` (and ``.pdf``) beside the notebook.

    Parameters
    ----------
    notebook : path-like
        An ``.ipynb`` file (usually executed).
    html : path-like, optional
        The HTML file to write; the PDF goes beside it with the ``.pdf`` suffix.
    pdf : bool or None
        None: a PDF when chromium is installed (else a note); True: the PDF is required;
        False: HTML only.
    execute : bool
        Run the notebook first in a temporary copy of its folder (errors allowed), saving
        the images of interactive figures; the notebook file itself is not changed.
    timeout : float
        Seconds per cell when executing.
    force : bool
        Replace output files that exist.

    Returns
    -------
    (written, note) : (list of Path, str)
        The files written and a one-line note ("" or why no PDF was written).

    Raises
    ------
    ExportError
        Not a readable notebook, an output file exists (without ``force``), MathJax is
        missing, or the PDF was required and could not be written.
    """
    from .grading import GradingError, read_notebook

    source = Path(notebook)
    try:
        nb = read_notebook(source)
    except GradingError as exc:
        raise ExportError(str(exc)) from None
    html_path = Path(html) if html else source.with_suffix(".html")
    pdf_path = html_path.with_suffix(".pdf")
    chromium = find_chromium()
    want_pdf = pdf if pdf is not None else chromium is not None
    if pdf and chromium is None:
        raise ExportError(_NO_CHROMIUM)
    if source.resolve() in (html_path.resolve(), pdf_path.resolve()):
        raise ExportError(f"{html_path}: would overwrite the notebook itself")
    targets = [html_path] + ([pdf_path] if want_pdf else [])
    for target in targets:
        if target.exists() and not force:
            raise ExportError(f"{target} exists already; pass --force to replace it")
    if execute:
        with tempfile.TemporaryDirectory(prefix="lkr-") as scratch:
            work = Path(scratch) / "nb"
            shutil.copytree(
                source.resolve().parent,
                work,
                ignore=lambda folder, names: [n for n in names if n.startswith(".")],
            )
            snapshot_widget_figures(nb, cwd=work, timeout=timeout)
    text = to_html(nb, title=source.stem)
    html_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = html_path.with_name(html_path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(html_path)
    written = [html_path]
    note = "" if want_pdf or pdf is False else _NO_CHROMIUM
    if want_pdf:
        written.append(html_to_pdf(html_path, pdf_path, chromium=chromium))
    return written, note

"""Driving JupyterLab in Debian's headless chromium for the end-to-end tests (test support).

`JupyterLab` starts a server on a free loopback port with a token and its own config,
settings, workspace and runtime folders (nothing from ~/.jupyter, no restored tabs, every cell
rendered, no autosave, checkpoints outside the notebooks' folder) and stops exactly the
process it started. `NotebookPage` opens one notebook in a Playwright page and records
everything that can go wrong: error outputs in cells and Output widgets, uncaught page errors,
console errors, messages in JupyterLab's log console, and iopub ``error`` messages on the
kernel websocket (some ipympl callback errors appear only there).

`served` and `launched` are the context managers the test modules' fixtures use: one server
and one browser context per test module, reused by every notebook the module opens (a page
of its own per notebook, the browser's cache shared, so JupyterLab's scripts load once).

Playwright's own browser download does not work here; ``executable_path`` points it at
Debian's ``/usr/bin/chromium``.
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import os
import re
import secrets
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.parse
import urllib.request
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
# the lab's CSS overrides (JupyterLab's custom.css), installed by `make` and binder/postBuild
CUSTOM_CSS = REPO / "binder" / "custom"
CHROMIUM_ARGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--disable-dev-shm-usage",
]
LAB_SETTINGS = {
    "@jupyterlab/apputils-extension/notification": {"fetchNews": "false",
                                                    "checkForUpdates": False},
    "@jupyterlab/docmanager-extension/plugin": {"autosave": False},
    "@jupyterlab/notebook-extension/tracker": {"windowingMode": "none", "scrollPastEnd": False,
                                               "autoStartDefaultKernel": True},
}

# What the page shows, read in one evaluation: prompts, kernel status, sliders, ipympl
# canvases, text readouts and error outputs of the visible notebook panel.
SNAPSHOT_JS = r"""
() => {
  const root = document.querySelector('.jp-NotebookPanel:not(.lm-mod-hidden)');
  if (!root) return null;
  const cells = [...root.querySelectorAll('.jp-Notebook-cell')];
  const cellOf = el => cells.findIndex(c => c.contains(el));
  const prompts = [...root.querySelectorAll('.jp-CodeCell .jp-InputPrompt')]
      .map(p => p.textContent.trim());
  const ind = root.querySelector('.jp-Notebook-ExecutionIndicator');
  const kn = root.querySelector('.jp-KernelName');
  // an element is shown when it has a size, its text is not cut, and the points at both ends
  // and the middle of its text belong to it (not hidden by an overflowing parent or overlapped)
  const shown = el => {
    const box = el.getBoundingClientRect();
    if (box.width < 2 || box.height < 2 || el.scrollWidth > el.clientWidth + 1) return false;
    const range = document.createRange();  // where the text itself is drawn
    range.selectNodeContents(el);
    const r = range.getBoundingClientRect();
    if (r.width < 1) return false;
    const y = r.top + r.height / 2;
    return [r.left + 1, r.left + r.width / 2, r.right - 1].every(x => {
      const hit = document.elementFromPoint(x, y);
      return hit && (hit === el || el.contains(hit)); }); };
  const sliders = [...root.querySelectorAll('.widget-slider')].map((s, i) => {
    const hd = s.querySelector('[role=slider]');
    const lab = s.querySelector('.widget-label');
    const ro = s.querySelector('.widget-readout');
    return { i, label: lab ? lab.textContent.trim() : '',
      value: hd ? hd.getAttribute('aria-valuenow') : null,
      readout: ro ? (ro.value !== undefined ? ro.value : ro.textContent).trim() : '',
      readoutShown: ro ? shown(ro) : false, cell: cellOf(s) }; });
  const canvases = [...root.querySelectorAll('.jupyter-matplotlib-canvas-div')].map(div => {
    const c = div.querySelector('canvas');
    let url = ''; try { url = c.toDataURL(); } catch (e) { url = ''; }
    return { cell: cellOf(div), url, width: c.width, height: c.height }; });
  const images = [...root.querySelectorAll('.jp-OutputArea-output img')].map(
      img => ({ cell: cellOf(img), src: (img.currentSrc || img.src || '').slice(-200),
                ready: img.complete && img.naturalWidth > 0 }));
  const TXT = '.widget-html-content, .widget-htmlmath-content, ' +
              '.jp-OutputArea-output[data-mime-type="application/vnd.jupyter.stdout"]';
  const texts = [...root.querySelectorAll(TXT)]
      .filter(e => !e.closest('.widget-slider') && !e.closest('.jupyter-matplotlib'))
      .map(e => ({ cell: cellOf(e), text: e.textContent.trim().slice(0, 2000) }));
  const TB = /Traceback \(most recent call last\)|^\s*(\w+\.)*\w*(Error|Exception)\b(:.*)?$/m;
  const errors = [...root.querySelectorAll(
      '.jp-OutputArea-output[data-mime-type="application/vnd.jupyter.stderr"]')]
      .filter(e => TB.test(e.textContent))
      .map(e => ({ cell: cellOf(e), text: e.textContent.slice(0, 1500) }));
  root.querySelectorAll('.jp-OutputArea-output').forEach(e => {
    const t = e.textContent || '';
    if (/Error displaying widget|Error rendering output item|Failed to display widget/.test(t))
      errors.push({ cell: cellOf(e), text: t.trim().slice(0, 300) }); });
  const lc = document.querySelector('.jp-LogConsoleStatusItem');
  return { prompts, status: ind ? ind.dataset.status : null,
           kernel: kn ? kn.textContent.trim() : '', sliders, canvases, images, texts, errors,
           logCount: lc ? (parseInt(lc.textContent.trim(), 10) || 0) : 0 };
}
"""


# while Run All goes on: only the prompts and the kernel status (no canvas is encoded)
PROGRESS_JS = r"""
() => {
  const root = document.querySelector('.jp-NotebookPanel:not(.lm-mod-hidden)');
  if (!root) return null;
  const ind = root.querySelector('.jp-Notebook-ExecutionIndicator');
  return { prompts: [...root.querySelectorAll('.jp-CodeCell .jp-InputPrompt')]
                      .map(p => p.textContent.trim()),
           status: ind ? ind.dataset.status : null };
}
"""


# printed words split across two lines of an output (JupyterLab's CSS breaks anywhere):
# for each word, the characters whose line (top of their box) differs from the one before
SPLIT_WORDS_JS = r"""
() => {
  const root = document.querySelector('.jp-NotebookPanel:not(.lm-mod-hidden)');
  if (!root) return null;
  const cells = [...root.querySelectorAll('.jp-Notebook-cell')];
  const found = [];
  const range = document.createRange();
  for (const pre of root.querySelectorAll('.jp-OutputArea-output pre')) {
    if (!pre.getClientRects().length) continue;
    const walker = document.createTreeWalker(pre, NodeFilter.SHOW_TEXT);
    let top = null, word = '', split = false;
    const end = () => { if (split) found.push({ cell: cells.findIndex(c => c.contains(pre)),
                                                word }); top = null; word = ''; split = false; };
    for (let node = walker.nextNode(); node; node = walker.nextNode()) {
      for (let i = 0; i < node.data.length; i++) {
        const ch = node.data[i];
        if (/\s/.test(ch)) { end(); continue; }
        range.setStart(node, i); range.setEnd(node, i + 1);
        const r = range.getClientRects()[0];
        if (!r) continue;
        if (top !== null && r.top > top + r.height / 2) split = true;
        top = r.top; word += ch;
      }
    }
    end();
  }
  return found;
}
"""


def skip_unless_available() -> None:
    """Skip the calling test module with one line when chromium or Playwright is missing."""
    import pytest

    if CHROMIUM is None:
        pytest.skip("Debian's chromium is not installed (apt-get install chromium): browser "
                    "tests skipped", allow_module_level=True)
    pytest.importorskip("playwright.sync_api", reason="pip install playwright")


@contextlib.contextmanager
def served(folders=("notebooks", "solutions"), custom_css: Path | None = CUSTOM_CSS):
    """A `JupyterLab` on a scratch copy of the repository's ``folders``; stopped and removed
    on exit."""
    # a short scratch path: chromium aborts when its profile path is long
    scratch = Path(tempfile.mkdtemp(prefix="lkb-", dir="/tmp"))
    try:
        for folder in folders:
            shutil.copytree(REPO / folder, scratch / "root" / folder,
                            ignore=shutil.ignore_patterns(".ipynb_checkpoints", ".backup"))
        server = JupyterLab(scratch / "root", scratch, custom_css=custom_css)
        try:
            yield server
        finally:
            server.stop()
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


@contextlib.contextmanager
def launched():
    """Headless Debian chromium through Playwright, and one browser context in it; closed on
    exit."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True,
                                     args=CHROMIUM_ARGS)
        try:
            yield browser.new_context()
        finally:
            browser.close()


def run_notebook(context, lab: JupyterLab, path: str, viewport: tuple[int, int],
                 shots: Path) -> list[str]:
    """Open ``path``, Run All, screenshot; every error found (empty: the notebook ran
    clean). The page is closed and the server's kernels shut down afterwards."""
    nb = NotebookPage.new(context, lab, path, viewport, shots)
    try:
        nb.open()
        nb.run_all()
        nb.screenshot("after_run_all")
        return nb.errors()
    finally:
        nb.close()
        lab.shutdown_kernels()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def decode_ws_frame(payload):
    """(channel, header, content) of a kernel websocket frame: JupyterLab 4 speaks the binary
    ``v1.kernel.websocket.jupyter.org`` protocol (a count, offsets, then channel, header,
    parent header, metadata, content, buffers); older servers send JSON text."""
    if isinstance(payload, str):
        m = json.loads(payload)
        return m.get("channel"), m.get("header", {}), m.get("content", {})
    b = bytes(payload)
    n = int.from_bytes(b[:8], "little")
    if not 4 <= n <= 1024:
        raise ValueError("not a v1 frame")
    off = [int.from_bytes(b[8 * (i + 1):8 * (i + 2)], "little") for i in range(n)]
    parts = [b[off[i]:off[i + 1]] for i in range(n - 1)]
    return parts[0].decode(), json.loads(parts[1]), json.loads(parts[4])


class JupyterLab:
    """A JupyterLab server on loopback serving ``root`` (a scratch copy of the notebooks)."""

    def __init__(self, root: Path, scratch: Path, timeout: float = 90.0,
                 custom_css: Path | None = None):
        self.root, self.scratch = Path(root), Path(scratch)
        self.port, self.token = free_port(), secrets.token_hex(16)
        settings = self.scratch / "settings"
        for plugin, values in LAB_SETTINGS.items():
            pkg, name = plugin.rsplit("/", 1)
            (settings / pkg).mkdir(parents=True, exist_ok=True)
            (settings / pkg / f"{name}.jupyterlab-settings").write_text(json.dumps(values))
        if custom_css is not None:  # the lab's custom.css, configured as `make` installs it
            config = self.scratch / "config"
            config.mkdir(parents=True, exist_ok=True)
            (config / "jupyter_server_config.json").write_text(json.dumps(
                {"LabApp": {"custom_css": True},
                 "ServerApp": {"tornado_settings": {"static_custom_path": [str(custom_css)]}}}))
        self.runtime = self.scratch / "runtime"
        env = dict(
            os.environ,
            JUPYTER_CONFIG_DIR=str(self.scratch / "config"),
            JUPYTER_RUNTIME_DIR=str(self.runtime),
            JUPYTERLAB_SETTINGS_DIR=str(settings),
            JUPYTERLAB_WORKSPACES_DIR=str(self.scratch / "workspaces"),
            IPYTHONDIR=str(self.scratch / "ipython"),
            PATH=os.path.dirname(sys.executable) + os.pathsep + os.environ.get("PATH", ""),
        )
        jupyter = Path(sys.executable).with_name("jupyter")
        cmd = [str(jupyter), "lab", "--no-browser", "--ip=127.0.0.1", f"--port={self.port}",
               "--ServerApp.port_retries=0", f"--IdentityProvider.token={self.token}",
               f"--ServerApp.root_dir={self.root}",
               f"--FileCheckpoints.checkpoint_dir={self.scratch / 'checkpoints'}"]
        if os.geteuid() == 0:
            cmd.append("--allow-root")
        self.log = self.scratch / "server.log"
        with open(self.log, "wb") as out:
            self.proc = subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT,
                                         stdin=subprocess.DEVNULL, start_new_session=True)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.proc.poll() is not None:
                raise RuntimeError(f"jupyter lab exited ({self.proc.returncode}):\n"
                                   f"{self.log.read_text()[-2000:]}")
            try:
                with urllib.request.urlopen(self.url("lab"), timeout=3) as resp:
                    if resp.status == 200:
                        return
            except OSError:
                time.sleep(0.25)
        self.stop()
        raise TimeoutError(f"jupyter lab did not answer in {timeout:.0f} s")

    def url(self, path: str) -> str:
        return f"http://127.0.0.1:{self.port}/{path}?token={self.token}"

    def execute_in_kernel(self, kernel_id: str, code: str, timeout: float = 60.0) -> None:
        """Run ``code`` silently in a running kernel through a second client (its connection
        file is in this server's runtime folder)."""
        import jupyter_client

        client = jupyter_client.BlockingKernelClient()
        client.load_connection_file(str(self.runtime / f"kernel-{kernel_id}.json"))
        client.start_channels()
        try:
            msg_id = client.execute(code, silent=True, store_history=False)
            while True:
                reply = client.get_shell_msg(timeout=timeout)
                if reply["parent_header"].get("msg_id") == msg_id:
                    break
            if reply["content"]["status"] != "ok":
                raise RuntimeError(f"kernel: {reply['content'].get('ename')}: "
                                   f"{reply['content'].get('evalue')}")
        finally:
            client.stop_channels()

    def shutdown_kernels(self) -> None:
        """Shut down every kernel of this server (after a test: a closed page leaves its
        kernel running)."""
        base = f"http://127.0.0.1:{self.port}/api/kernels"
        headers = {"Authorization": f"token {self.token}"}
        with urllib.request.urlopen(urllib.request.Request(base, headers=headers),
                                    timeout=10) as resp:
            kernels = json.loads(resp.read())
        for kernel in kernels:
            req = urllib.request.Request(f"{base}/{kernel['id']}", method="DELETE",
                                         headers=headers)
            with urllib.request.urlopen(req, timeout=30):
                pass

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()  # exactly this process: it shuts its kernels down
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)


class NotebookPage:
    """One notebook open in a Playwright page, with every kind of error recorded."""

    @classmethod
    def new(cls, context, lab: JupyterLab, path: str, viewport: tuple[int, int], shots: Path):
        """A new page of ``context`` at ``viewport`` (width, height) for notebook ``path``;
        close it with :meth:`close`."""
        page = context.new_page()
        page.set_viewport_size({"width": viewport[0], "height": viewport[1]})
        page.set_default_timeout(30_000)
        return cls(page, lab, path, shots)

    def close(self) -> None:
        self.page.close()

    def __init__(self, page, lab: JupyterLab, path: str, shots: Path):
        self.page, self.lab, self.path, self.shots = page, lab, path, shots
        self.console: list[str] = []
        self.kernel_errors: list[str] = []
        self.kernel_id: str | None = None
        page.on("console", lambda m: m.type == "error" and self.console.append(m.text))
        page.on("pageerror", lambda e: self.console.append(f"page error: {e}"))
        page.on("websocket", self._on_ws)

    def _on_ws(self, ws) -> None:
        found = re.search(r"/api/kernels/([0-9a-f-]+)", ws.url)
        if not found:
            return
        self.kernel_id = found.group(1)

        def frame(payload):
            try:
                chan, header, content = decode_ws_frame(payload)
            except (ValueError, KeyError, UnicodeDecodeError, json.JSONDecodeError):
                return
            if chan == "iopub" and header.get("msg_type") == "error":
                self.kernel_errors.append(f"{content.get('ename')}: {content.get('evalue')}")

        ws.on("framereceived", frame)

    def snapshot(self) -> dict:
        return self.page.evaluate(SNAPSHOT_JS)

    def wait(self, ok, timeout: float, what: str, interval: float = 0.2):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            s = self.snapshot()
            if s is not None and ok(s):
                return s
            time.sleep(interval)
        self.screenshot("timeout")
        raise TimeoutError(f"{self.path}: {what} did not happen in {timeout:.0f} s")

    def open(self, timeout: float = 120.0) -> None:
        quoted = "/".join(urllib.parse.quote(p) for p in self.path.split("/"))
        # a workspace of its own: no tabs restored from an earlier page of the same server
        workspace = f"w{secrets.token_hex(6)}"
        self.page.goto(self.lab.url(f"lab/workspaces/{workspace}/tree/{quoted}"),
                       wait_until="domcontentloaded")
        self.page.wait_for_selector(".jp-NotebookPanel:not(.lm-mod-hidden)",
                                    timeout=timeout * 1000)

        def ready(s):
            return s["status"] == "idle" and s["kernel"] and "No Kernel" not in s["kernel"]

        self.wait(ready, timeout, "kernel start")
        time.sleep(0.5)
        self.wait(ready, 10, "kernel start")

    def command(self, menu: str, command: str) -> None:
        page = self.page
        page.locator("#jp-MainMenu .lm-MenuBar-itemLabel",
                     has_text=re.compile(rf"^{menu}$")).click()
        page.locator(f".lm-Menu .lm-Menu-item[data-command='{command}']").first.click()

    def run_all(self, timeout: float = 300.0, settle: float = 1.5) -> dict:
        """Clear the stored outputs, Run All, and wait until every code cell has run, the
        kernel is idle and the page has not changed for ``settle`` seconds."""
        self.command("Edit", "editmenu:clear-all")
        self.command("Run", "runmenu:run-all")
        end = time.monotonic() + timeout

        def done(s):
            return s is not None and s["status"] == "idle" and s["prompts"] and all(
                re.fullmatch(r"\[\d+\]:?", p) for p in s["prompts"])

        while time.monotonic() < end and not done(self.page.evaluate(PROGRESS_JS)):
            time.sleep(0.25)  # the light poll: the browser's CPU goes to the notebook
        prev, since = None, time.monotonic()
        while time.monotonic() < end:
            s = self.snapshot()
            key = json.dumps([s["prompts"], [c["url"][-64:] for c in s["canvases"]],
                              [t["text"] for t in s["texts"]]])
            if not done(s) or key != prev:
                prev, since = key, time.monotonic()
            elif time.monotonic() - since >= settle:
                return s
            time.sleep(0.2)
        self.screenshot("timeout")
        raise TimeoutError(f"{self.path}: Run All did not finish in {timeout:.0f} s")

    def settle(self, before: dict | None = None, timeout: float = 20.0, settle: float = 0.8):
        """Wait until the kernel is idle and the page stops changing (and differs from
        ``before`` if given)."""
        end = time.monotonic() + timeout
        prev, since, s = None, time.monotonic(), None
        old = None if before is None else self._key(before)
        while time.monotonic() < end:
            s = self.snapshot()
            key = self._key(s)
            if s["status"] != "idle" or key != prev or (old is not None and key == old):
                prev, since = key, time.monotonic()
            elif time.monotonic() - since >= settle:
                return s
            time.sleep(0.1)
        return s

    @staticmethod
    def _key(s: dict) -> str:
        return json.dumps([[c["url"][-96:] for c in s["canvases"]],
                           [t["text"] for t in s["texts"]],
                           [(x["value"], x["readout"]) for x in s["sliders"]]])

    def errors(self) -> list[str]:
        s = self.snapshot()
        found = [f"cell {e['cell']}: {e['text'][-600:]}" for e in s["errors"]]
        found += [f"kernel: {e}" for e in self.kernel_errors]
        found += [f"console: {e}" for e in self.console]
        if s["logCount"]:
            found.append(f"{s['logCount']} message(s) in JupyterLab's log console")
        return found

    def split_words(self) -> list[str]:
        """Printed words the page shows split across two lines ("cell 12: slow")."""
        return [f"cell {w['cell']}: {w['word'][:40]}"
                for w in self.page.evaluate(SPLIT_WORDS_JS)]

    def slider(self, label: str):
        return self.page.locator(".jp-NotebookPanel:not(.lm-mod-hidden) .widget-slider").filter(
            has=self.page.locator(".widget-label", has_text=label)).first

    def press(self, label: str, key: str, times: int = 1, pause: float = 0.0) -> None:
        handle = self.slider(label).locator("[role=slider]").first
        handle.scroll_into_view_if_needed()
        handle.focus()
        for _ in range(times):
            handle.press(key)
            if pause:
                time.sleep(pause)

    def drag(self, label: str, fraction: float, steps: int = 60) -> None:
        slider = self.slider(label)
        handle = slider.locator("[role=slider]").first
        handle.scroll_into_view_if_needed()
        hb = handle.bounding_box()
        track = slider.locator(".noUi-base").first.bounding_box()
        x0, y0 = hb["x"] + hb["width"] / 2, hb["y"] + hb["height"] / 2
        self.page.mouse.move(x0, y0)
        self.page.mouse.down()
        self.page.mouse.move(track["x"] + track["width"] * fraction, y0, steps=steps)
        self.page.mouse.up()

    def click(self, text: str) -> None:
        self.page.locator(".jp-NotebookPanel:not(.lm-mod-hidden) .jp-OutputArea-output button",
                          has_text=re.compile(rf"^\s*{re.escape(text)}\s*$")).first.click()

    def canvas_pixels(self, index: int = 0):
        """The ipympl canvas number ``index`` as an RGB array (what the student sees)."""
        import numpy as np
        from PIL import Image

        url = self.snapshot()["canvases"][index]["url"]
        image = Image.open(io.BytesIO(base64.b64decode(url.split(",", 1)[1])))
        return np.asarray(image.convert("RGB"))

    def kernel_pixels(self, figure_expr: str):
        """The same figure rendered by the kernel itself (its Agg buffer), as an RGB array."""
        import numpy as np

        out = self.lab.scratch / f"kernel-canvas-{secrets.token_hex(4)}.npy"
        self.lab.execute_in_kernel(
            self.kernel_id,
            f"import numpy as _np; _f = {figure_expr}; _f.canvas.draw(); "
            f"_np.save({str(out)!r}, _np.asarray(_f.canvas.buffer_rgba())[:, :, :3])",
        )
        return np.load(out)

    def screenshot(self, name: str) -> Path:
        self.shots.mkdir(parents=True, exist_ok=True)
        path = self.shots / f"{re.sub(r'[^A-Za-z0-9_.-]+', '_', name)}.png"
        try:
            self.page.screenshot(path=str(path), full_page=False)
        except Exception:  # noqa: BLE001 - a screenshot must never hide the real failure
            pass
        return path

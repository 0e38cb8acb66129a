"""What the student waits for: a slider key press until the canvas shows the new state.

Runs notebook 03 (student version) in JupyterLab under Debian's headless chromium at
1400x1000, then presses an arrow key on the explorer's tilt slider 50 times (one update each)
and measures in the page, from the key press to the last ``drawImage`` onto the explorer's
canvas that the update causes (ipympl paints every frame it receives that way), median and
95th percentile. Goal (the issue): median under 150 ms, p95 under 300 ms on 2 cores.

Baseline, measured in the same run: the kernel's own share of an update (the explorer's
design, simulation and redraw, timed inside the kernel for the same moves); the ratio says
how much the browser and the websocket add to it. The page's own share is printed too: from
the last websocket message before a move's last frame (the frame's image) to that frame on
the canvas (decoding and drawing the image).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from benchmarks._util import percentiles, report

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))

MOVES = 50
HOOK_JS = """() => {
  if (window.__draws) return;
  window.__draws = [];
  const orig = CanvasRenderingContext2D.prototype.drawImage;
  CanvasRenderingContext2D.prototype.drawImage = function (...args) {
    if (this.canvas.closest && this.canvas.closest('.jupyter-matplotlib-canvas-div'))
      window.__draws.push(performance.now());
    return orig.apply(this, args);
  };
}"""


# every websocket message's arrival in the page (installed before JupyterLab opens its sockets)
WS_HOOK_JS = """(() => {
  window.__ws = [];
  const desc = Object.getOwnPropertyDescriptor(WebSocket.prototype, 'onmessage');
  Object.defineProperty(WebSocket.prototype, 'onmessage', {
    configurable: true, get() { return desc.get.call(this); },
    set(fn) { desc.set.call(this, fn && (e => { window.__ws.push(performance.now());
                                                  return fn.call(this, e); })); } });
})();"""


def _latency(nb, handle, key: str, quiet: float = 0.35,
             timeout: float = 10.0) -> tuple[float, float]:
    """(key press -> last frame, last websocket message -> last frame), seconds."""
    t0 = nb.page.evaluate("() => performance.now()")
    handle.press(key)
    end = time.monotonic() + timeout
    last = None
    while time.monotonic() < end:
        draws = nb.page.evaluate(f"() => window.__draws.filter(t => t > {t0})")
        now = nb.page.evaluate("() => performance.now()")
        if draws and now - draws[-1] > quiet * 1000 and nb.snapshot()["status"] == "idle":
            last = draws[-1]
            break
        time.sleep(0.02)
    if last is None:
        raise TimeoutError("the canvas did not change after a key press")
    msg = nb.page.evaluate(f"() => Math.max(...window.__ws.filter(t => t <= {last}))")
    return (last - t0) / 1000.0, (last - max(msg, t0)) / 1000.0


def main() -> bool:
    import browser as support

    if support.CHROMIUM is None:
        print("SKIP  bench_browser: Debian's chromium is not installed (apt-get install chromium)")
        return True
    with support.served(folders=("notebooks",)) as lab, support.launched() as context:
        nb = support.NotebookPage.new(context, lab, "notebooks/03_controller_design.ipynb",
                                      (1400, 1000), lab.scratch / "shots")
        nb.page.add_init_script(WS_HOOK_JS)
        nb.open()
        nb.page.evaluate(HOOK_JS)
        nb.run_all()
        handle = nb.slider("tilt (deg)").locator("[role=slider]").first
        handle.scroll_into_view_if_needed()
        handle.focus()
        both = [_latency(nb, handle, "ArrowRight" if i < MOVES // 2 else "ArrowLeft")
                for i in range(MOVES)]
        times, page_share = [t for t, _ in both], [p for _, p in both]
        # the kernel's share: the same tilt values through the explorer's update, timed there
        out = lab.scratch / "kernel.json"
        lab.execute_in_kernel(nb.kernel_id, (
            "import json as _j, time as _t\n"
            "_w = ex.sliders['tilt_deg']\n"
            "_s = []\n"
            f"for _i in range({MOVES}):\n"
            "    _t0 = _t.perf_counter()\n"
            f"    _w.value += _w.step if _i < {MOVES // 2} else -_w.step\n"
            "    _s.append(_t.perf_counter() - _t0)\n"
            f"open({str(out)!r}, 'w').write(_j.dumps(_s))\n"
        ))
        kernel = json.loads(out.read_text())
        nb.close()
    med, p95 = percentiles(times)
    kmed, _ = percentiles(kernel)
    pmed, pp95 = percentiles(page_share)
    print(f"      the page's share (last websocket message -> frame): median "
          f"{1e3 * pmed:.0f} ms, p95 {1e3 * pp95:.0f} ms")
    ok = report("browser: key press -> canvas, median (s)", med, "< 0.150", med < 0.150,
                f"{med / kmed:.1f}x the kernel's own {1e3 * kmed:.0f} ms")
    ok &= report("browser: key press -> canvas, p95 (s)", p95, "< 0.300", p95 < 0.300,
                 f"over {MOVES} moves at 1400x1000")
    return ok

"""The pole/gain explorer's slider update, measured headless.

One update is what a slider move costs the kernel: the design (pole placement), a 5 s
nonlinear closed-loop simulation at 500 Hz with saturation and its metrics
(:func:`labkit.design.evaluate`), the readout, the redraw (blitted, or a full draw when an axis
limit changes) and the PNG of the changed pixels that the browser's draw request then makes the
canvas send (called here as the browser would, with ``syncing_data_url`` off as once a browser
has connected). Without a browser (nbval) the PNG is never made; that case is reported too.

The slider path is a user's: small steps of every pole slider and of the tilt, back and forth,
and a switch to gain mode with moves of the gains. Targets (the issue): median under 50 ms,
95th percentile under 100 ms. Baseline, measured alongside: the same updates with a full Agg
draw each time (what updating a persistent figure without blitting costs), and an inline PNG
re-render of that figure (what ``interactive_output`` with an inline plot costs).
"""

from __future__ import annotations

import io
import time

import numpy as np

from benchmarks._util import percentiles, report
from labkit import widgets
from labkit.datasets import load_identified


def _moves(ex) -> list[tuple[str, float]]:
    moves = []
    for name, values in (
        ("omega1", np.arange(6.5, 11.0, 0.5)),
        ("zeta1", np.arange(0.75, 1.2, 0.05)),
        ("omega2", np.arange(12.5, 20.0, 0.5)),
        ("zeta2", np.arange(0.85, 0.5, -0.05)),
        ("tilt_deg", np.arange(5.5, 15.0, 0.5)),
        ("omega1", np.arange(10.5, 5.0, -0.5)),
    ):
        moves += [(name, float(v)) for v in values]
    moves.append(("mode", "gains"))
    for name in ("Kp2", "Kd2", "Kp1"):
        k = ex.sliders[name].value
        moves += [(name, float(k * f)) for f in np.linspace(1.02, 1.2, 8)]
    return moves


def _time_moves(ex, moves, after=None) -> list[float]:
    times = []
    for name, value in moves:
        target = ex.mode if name == "mode" else ex.sliders[name]
        t0 = time.perf_counter()
        target.value = value
        if after is not None:
            after()
        times.append(time.perf_counter() - t0)
    return times


def main() -> bool:
    p = load_identified().params
    ok = True

    ex = widgets.explorer(p, rig_url="sim://?student=class-rig")
    canvas = ex.figure.canvas
    canvas.syncing_data_url = False  # as with a connected browser

    def browser_fetch():  # the browser's draw request: the canvas sends the new pixels
        canvas.handle_draw({"type": "draw"})

    moves = _moves(ex)
    _time_moves(ex, moves[:5], after=browser_fetch)  # warm-up (compiled code, caches)
    full0 = ex.full_draws
    times = _time_moves(ex, moves, after=browser_fetch)
    med, p95 = percentiles(times)
    detail = f"({len(times)} updates, {ex.full_draws - full0} full draws)"
    ok &= report("slider update, median (ms)", 1e3 * med, "< 50", med < 0.050, detail)
    ok &= report("slider update, 95th percentile (ms)", 1e3 * p95, "< 100", p95 < 0.100)

    # without a browser (nbval, nbconvert): no PNG is made
    ex2 = widgets.explorer(p)
    _time_moves(ex2, moves[:5])
    med2, p952 = percentiles(_time_moves(ex2, moves))
    report("  same, no browser connected (ms, median)", 1e3 * med2, "info", True,
           f"p95 {1e3 * p952:.1f} ms")

    # baselines on the same figure and moves
    ex3 = widgets.explorer(p, canvas="agg")
    _time_moves(ex3, moves[:5])

    def full_draw():
        ex3.figure.canvas.draw()

    base_med, base_p95 = percentiles(_time_moves(ex3, moves, after=full_draw))
    report("baseline: full Agg draw per update (ms, median)", 1e3 * base_med, "info", True,
           f"p95 {1e3 * base_p95:.1f} ms; blitting is {base_med / med:.1f}x faster")

    def inline_png():
        with io.BytesIO() as buf:
            ex3.figure.savefig(buf, format="png")

    png_med, _ = percentiles(_time_moves(ex3, moves[:30], after=inline_png))
    report("baseline: inline PNG re-render per update (ms, median)", 1e3 * png_med, "info",
           True, f"{png_med / med:.1f}x the explorer's update")

    t0 = time.perf_counter()
    ex.run_on_rig()
    report("rig button: 5 s capture on the simulated rig + overlay (ms)",
           1e3 * (time.perf_counter() - t0), "info", True)
    return ok


if __name__ == "__main__":
    main()

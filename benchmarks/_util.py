"""Small helpers shared by the benchmark modules: timing, reporting and the python-control
baseline the engine benchmarks compare with."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


def best_time(fn: Callable[[], object], *, repeat: int = 7, number: int = 1) -> float:
    """Best wall-clock time of ``number`` calls of ``fn`` over ``repeat`` rounds, in seconds per
    call. The minimum is the least noisy estimate on a shared machine."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    return min(times)


def percentiles(samples: list[float]) -> tuple[float, float]:
    """Median and 95th percentile of a list of timings."""
    ordered = sorted(samples)
    p95 = ordered[min(len(ordered) - 1, int(round(0.95 * (len(ordered) - 1))))]
    return statistics.median(ordered), p95


def report(name: str, value: float, target: str, ok: bool, detail: str = "") -> bool:
    """Print one benchmark line: ``PASS|MISS name value (target) detail``; returns ``ok``."""
    flag = "PASS" if ok else "MISS"
    print(f"{flag}  {name:<48s} {value:>12.4g}   target {target}  {detail}".rstrip())
    return ok


@dataclass(frozen=True)
class ControlBaseline:
    """Result of :func:`control_baseline`: python-control's time for a closed loop and the
    solver settings that reach the accuracy asked for."""

    seconds: float
    """Best time of one ``control.input_output_response``, s."""
    solve_ivp_kwargs: dict
    """``rtol``/``atol`` used (the loosest that reaches the accuracy)."""
    rtol: float
    error: float
    """Largest error of the first ``n_angles`` states against the reference, rad."""


def control_baseline(closed_loop, x0, t_final: float, rate: float, *, n_angles: int,
                     name: str = "closed loop", tol: float = 1e-6,
                     repeat: int = 3) -> ControlBaseline:
    """Time python-control on a closed loop the way every engine benchmark compares with it.

    ``closed_loop(t, x, u, params) -> x_dot`` (continuous state feedback) becomes a
    ``control.nlsys``; its solver tolerance is the loosest of 1e-4 .. 1e-8 whose response
    comes within ``tol`` rad of a tight ``solve_ivp`` reference (DOP853, rtol 1e-12) on the
    first ``n_angles`` states over ``t_final`` s sampled at ``rate`` Hz; that response is
    then timed (best of ``repeat``).
    """
    import control
    from scipy.integrate import solve_ivp

    n = len(x0)
    sys = control.nlsys(closed_loop, None, inputs=0, outputs=n, states=n, name=name)
    T = np.arange(int(round(t_final * rate)) + 1) / rate
    ref = solve_ivp(lambda t, x: closed_loop(t, x, None, None), (0, t_final), x0,
                    method="DOP853", rtol=1e-12, atol=1e-13, t_eval=T).y
    for rtol in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8):
        kw = {"rtol": rtol, "atol": rtol * 1e-2}
        resp = control.input_output_response(sys, T, 0, X0=x0, solve_ivp_kwargs=kw)
        err = float(np.abs(resp.states - ref)[:n_angles].max())
        if err <= tol:
            break
    seconds = best_time(lambda: control.input_output_response(sys, T, 0, X0=x0,
                                                              solve_ivp_kwargs=kw),
                        repeat=repeat)
    print(f"      control.input_output_response: {seconds * 1e3:.1f} ms at rtol {rtol:g} "
          f"(error {err:.1e} rad)")
    return ControlBaseline(seconds, kw, rtol, err)

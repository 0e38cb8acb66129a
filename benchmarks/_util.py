"""Small helpers shared by the benchmark modules."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable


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

"""Run every ``benchmarks/bench_*.py`` (or the ones named) and summarise.

Each module exposes ``main() -> bool`` (True when every target is met) and prints its own
lines through :func:`benchmarks._util.report`. The exit status is 0 even when a target is
missed: a benchmark informs, it does not gate CI.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys
from pathlib import Path


def main(argv: list[str]) -> int:
    here = Path(__file__).parent
    names = sorted(m.name for m in pkgutil.iter_modules([str(here)]) if m.name.startswith("bench_"))
    if argv:
        wanted = {a if a.startswith("bench_") else f"bench_{a}" for a in argv}
        unknown = wanted - set(names)
        if unknown:
            print(f"unknown benchmark(s) {sorted(unknown)}; have {names}", file=sys.stderr)
            return 2
        names = [n for n in names if n in wanted]
    results = {}
    for name in names:
        print(f"== {name}")
        module = importlib.import_module(f"benchmarks.{name}")
        results[name] = bool(module.main())
    summary = ", ".join(f"{n} {'PASS' if ok else 'MISS'}" for n, ok in results.items())
    print(f"== summary: {summary}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

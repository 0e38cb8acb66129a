"""Run every ``benchmarks/bench_*.py`` (or the ones named) and summarise.

Each module exposes ``main() -> bool`` (True when every target is met) and prints its own
lines through :func:`benchmarks._util.report`. A benchmark that raises (or cannot be
imported) is reported as a MISS with its error, and the run goes on with the rest. The exit
status is 0 even when a target is missed: a benchmark informs, it does not gate CI.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys
import traceback
from pathlib import Path


def run(name: str) -> tuple[bool, str]:
    """Run one benchmark module; ``(met, note)``, never raising (the error is the note)."""
    try:
        module = importlib.import_module(f"benchmarks.{name}")
        return bool(module.main()), ""
    except (Exception, SystemExit) as exc:  # noqa: BLE001 - report it and go on
        traceback.print_exc()
        return False, f"raised {type(exc).__name__}: {exc}"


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
        print(f"== {name}", flush=True)
        ok, note = run(name)
        if note:
            print(f"== {name} MISS: {note}", flush=True)
        results[name] = ok
    summary = ", ".join(f"{n} {'PASS' if ok else 'MISS'}" for n, ok in results.items())
    print(f"== summary: {summary}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

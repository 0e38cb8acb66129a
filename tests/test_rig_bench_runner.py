"""The benchmark runner (benchmarks/__main__.py): a benchmark that raises is a MISS, the rest
still run (issue 10: a watchdog trip in the serial benchmark ended `make bench`)."""

from __future__ import annotations

import sys
import types

import pytest

bench_main = pytest.importorskip("benchmarks.__main__")


def _module(name, main):
    module = types.ModuleType(f"benchmarks.{name}")
    module.main = main
    return module


def test_a_raising_benchmark_is_a_miss_and_the_run_goes_on(monkeypatch, capsys):
    ran = []

    def boom():
        ran.append("boom")
        raise RuntimeError("the rig tripped WATCHDOG")

    def fine():
        ran.append("fine")
        return True

    def exits():
        ran.append("exits")
        raise SystemExit(1)

    fakes = {"bench_a_boom": boom, "bench_b_exit": exits, "bench_c_fine": fine}
    for name, fn in fakes.items():
        monkeypatch.setitem(sys.modules, f"benchmarks.{name}", _module(name, fn))
    entries = [types.SimpleNamespace(name=n) for n in fakes]
    monkeypatch.setattr(bench_main.pkgutil, "iter_modules", lambda paths: entries)
    assert bench_main.main([]) == 0
    assert ran == ["boom", "exits", "fine"]
    out = capsys.readouterr().out
    assert "bench_a_boom MISS: raised RuntimeError: the rig tripped WATCHDOG" in out
    assert "== summary: bench_a_boom MISS, bench_b_exit MISS, bench_c_fine PASS" in out

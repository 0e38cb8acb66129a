"""Loading a 1e6-row recording: :func:`labkit.data.load_recording` against ``pandas.read_csv``.

One file of 10**6 samples at 500 Hz with the pendulum attached (six columns, about 100 MB,
written by :func:`labkit.data.save_recording`), loaded in fresh interpreters, alternately by

* the baseline, ``pandas.read_csv(path, comment="#")`` (what the format's docstring offers
  for pandas users: it parses, but checks nothing), and
* ``labkit.data.load_recording(path)`` (metadata, columns, every value, time order, the
  rate against the time stamps; pandas' C reader for the rows).

Targets, as ratios measured in this run (3 rounds each, the best of each kind):

* load time <= 2x the baseline's;
* peak memory (the process's peak resident set, ``VmHWM``, above its size after the
  imports) <= 2x the baseline's.

The loaded values must equal pandas' bit for bit. The file is written first (about 10-30 s:
``repr`` of 6e6 floats); the whole module runs in about a minute.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from benchmarks._util import report
from labkit.data import Recording, columns_for, load_recording, save_recording

ROWS = 10**6
RATE = 500.0
ROUNDS = 3

_CHILD = r"""
import json, sys, time
import numpy as np, pandas as pd
import labkit.data

def status_mb(field):  # VmRSS now, VmHWM its peak (Linux; reset by exec, unlike ru_maxrss)
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1e3

kind, path = sys.argv[1], sys.argv[2]
before = status_mb("VmRSS")
t0 = time.perf_counter()
if kind == "pandas":
    frame = pd.read_csv(path, comment="#")
else:
    frame = labkit.data.load_recording(path).frame
elapsed = time.perf_counter() - t0
peak = status_mb("VmHWM") - before
values = frame.to_numpy()
print(json.dumps({"seconds": elapsed, "peak_mb": peak, "shape": list(values.shape),
                  "digest": __import__("hashlib").sha256(values.tobytes()).hexdigest()}))
"""


def _make_file(path: Path) -> None:
    rng = np.random.default_rng(20261217)
    t = np.arange(ROWS) / RATE
    swing = 0.3 * np.exp(-0.05 * t) * np.cos(6.0 * t)
    values = np.column_stack([
        t, 0.1 * np.sin(2.0 * t), np.pi + swing, 0.2 * np.cos(2.0 * t),
        np.gradient(swing, t), rng.normal(0.0, 1.0, ROWS),
    ])
    frame = pd.DataFrame(values, columns=list(columns_for(True)))
    meta = {"experiment": "closed_loop", "rate": RATE, "pendulum": True,
            "source": "benchmarks/bench_data.py", "Kp1": -2.0, "Kp2": 30.0, "seed": 1}
    save_recording(Recording(frame, meta), path)


def _run(kind: str, path: Path) -> dict:
    out = subprocess.run([sys.executable, "-c", _CHILD, kind, str(path)], check=True,
                         capture_output=True, text=True)
    return json.loads(out.stdout)


def main() -> bool:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "big.csv"
        t0 = time.perf_counter()
        _make_file(path)
        size = path.stat().st_size
        print(f"      wrote {ROWS} rows, {size / 1e6:.0f} MB in {time.perf_counter() - t0:.1f} s")
        runs: dict[str, list[dict]] = {"pandas": [], "labkit": []}
        for _ in range(ROUNDS):
            for kind in runs:
                runs[kind].append(_run(kind, path))
        rec = load_recording(path)
    best = {k: (min(r["seconds"] for r in v), min(r["peak_mb"] for r in v))
            for k, v in runs.items()}
    digests = {r["digest"] for v in runs.values() for r in v}
    ok = report("identical values (labkit vs pandas)", float(len(digests) == 1), "== 1",
                len(digests) == 1, f"{len(rec)} rows")
    (t_pd, m_pd), (t_lk, m_lk) = best["pandas"], best["labkit"]
    ok &= report("load time / pandas.read_csv (1e6 rows)", t_lk / t_pd, "<= 2",
                 t_lk / t_pd <= 2.0, f"labkit {t_lk:.2f} s, pandas {t_pd:.2f} s")
    ok &= report("peak memory / pandas.read_csv (1e6 rows)", m_lk / m_pd, "<= 2",
                 m_lk / m_pd <= 2.0, f"labkit {m_lk:.0f} MB, pandas {m_pd:.0f} MB")
    return ok


if __name__ == "__main__":
    sys.exit(0 if main() else 1)

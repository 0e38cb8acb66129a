"""The serial rig under a busy host: 60 s captures at 500 Hz with both cores kept busy.

Runs ``python -m labkit.rig.emulator --rate 500`` (the design rate) and, beside it, a CPU
hog (one process keeping every core busy), and drives the emulator with
:class:`labkit.rig.serial.SerialRig` in this process with the default 200 ms watchdog and
the controller on (arm-only gains, approval not needed). Targets, per issue 10:

- no watchdog trip in 5 tries of a 60 s capture (each 30001 rows, the recording complete);
- reported: the worst gap between this process's own writes (``link.worst_gap``: the
  interpreter's keepalive thread, against the 200 ms watchdog; the feeder process covers
  what it misses), and the worst gap between frames the emulator read (its
  ``max_rx_gap_us``; the emulator is a Python process on the same busy machine, so this
  includes its own stalls, which a microcontroller does not have).

The keepalive feeder process (labkit.rig.serial.FEEDER_CODE) is what keeps the rig fed when
this interpreter is starved. ``LABKIT_BENCH_BUSY_TRIES`` and ``LABKIT_BENCH_BUSY_SECONDS``
shorten the run (defaults 5 and 60: about 5.5 minutes). Run it alone with
``python -m benchmarks rig_busy``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

from benchmarks._util import report
from labkit.rig import open_rig
from labkit.rig import serial as S

RATE = 500
HOG = textwrap.dedent("""
    import multiprocessing as mp, os
    def spin():
        while True:
            pass
    if __name__ == "__main__":
        for _ in range(os.cpu_count() or 2):
            mp.Process(target=spin, daemon=True).start()
        mp.Event().wait()
""")


def _status(emu: subprocess.Popen) -> dict:
    emu.stdin.write("status\n")
    emu.stdin.flush()
    return json.loads(emu.stdout.readline())


def main() -> bool:
    tries = int(os.environ.get("LABKIT_BENCH_BUSY_TRIES", "5"))
    seconds = float(os.environ.get("LABKIT_BENCH_BUSY_SECONDS", "60"))
    ok = True
    with tempfile.TemporaryDirectory() as folder:
        lab = Path(folder) / "lab.toml"
        lab.write_text("[approval]\nrequired = false\n")  # defaults: 5 V, 200 ms watchdog
        env = {**os.environ, "LABKIT_LAB_CONFIG": str(lab)}
        os.environ["LABKIT_LAB_CONFIG"] = str(lab)
        emu = subprocess.Popen([sys.executable, "-m", "labkit.rig.emulator", "--rate",
                                str(RATE)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                               stderr=subprocess.DEVNULL, text=True, env=env)
        hog = None
        trips, rig_gaps, host_gaps, rows = 0, [], [], []
        try:
            path = emu.stdout.readline().strip()
            hog = subprocess.Popen([sys.executable, "-c", HOG], stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL)
            time.sleep(1.0)
            for _ in range(tries):
                with open_rig(f"serial://{path}", recordings=folder, pendulum=False) as rig:
                    rig.set_gains(Kp1=1.0, Kd1=0.02)
                    rig.controller_on()
                    try:
                        rec = rig.capture(seconds)
                        rows.append(len(rec))
                    except S.RigFault as exc:
                        trips += 1
                        print(f"   trip: {exc}")
                    host_gaps.append(rig._link.worst_gap)
                    rig_gaps.append(_status(emu)["max_rx_gap_us"] / 1e6)
                    if rig.faults:
                        rig.reset_fault()
        finally:
            if hog is not None:
                hog.terminate()
                hog.wait(10)
            emu.kill()
            emu.wait(10)
    expected = round(seconds * RATE) + 1
    ok &= report(f"watchdog trips in {tries} x {seconds:g} s at {RATE} Hz, cores busy", trips,
                 "== 0", trips == 0)
    ok &= report("complete recordings", sum(r == expected for r in rows), f"== {tries}",
                 sum(r == expected for r in rows) == tries, f"({expected} rows each)")
    report("worst gap between frames the emulator read (s, info)", max(rig_gaps, default=0.0),
           "-", True, "(includes the emulator's own stalls on the busy machine)")
    report("worst gap between this process's own writes (s, info)", max(host_gaps, default=0.0),
           "-", True, "(the keepalive thread alone; the feeder process covers it)")
    return ok


if __name__ == "__main__":
    sys.exit(0 if main() else 1)

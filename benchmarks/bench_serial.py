"""The serial rig over the firmware emulator's pty: a 60 s stream at 1 kHz, CPU and latency.

Runs ``python -m labkit.rig.emulator --rate 1000`` in its own process (a real-time device on
a pseudo-terminal) and drives it with :class:`labkit.rig.serial.SerialRig` in this one:

- Loss: one ``capture(60.0)`` with the controller on: target 60001 rows, no frame lost, no
  corrupt frame, nothing dropped by the host buffer.
- Host CPU: CPU time of this process (all its threads: reader, keepalive, the capture
  writing the file, the final ``load_recording`` of the 60001 rows) over the wall time of
  the capture: target under 30 % of one core. The emulator's own CPU share is reported for
  information (it stands for the rig's microcontroller).
- Latency: command round trip (PING -> ACK, host to device and back, including the
  device's wait for its next loop tick): median and 99th percentile of the keepalive PINGs
  during the stream, and of 500 PINGs with the stream off; reported, no target.

About 65 s. Run it alone with ``python -m benchmarks serial``.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks._util import report
from labkit.rig import open_rig

DURATION = 60.0
RATE = 1000


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process from /proc (Linux), s."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _p99(values) -> float:
    return float(np.percentile(np.asarray(values), 99))


def main() -> bool:
    emu = subprocess.Popen([sys.executable, "-m", "labkit.rig.emulator", "--rate", str(RATE)],
                           stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                           stderr=subprocess.DEVNULL, text=True)
    ok = True
    try:
        path = emu.stdout.readline().strip()
        with tempfile.TemporaryDirectory() as folder, \
                open_rig(f"serial://{path}", recordings=folder) as rig:
            rig.set_gains(Kp1=1.0, Kd1=0.02)
            rig.controller_on()
            rig.keepalive_round_trips(clear=True)
            emu_cpu0 = _cpu_seconds(emu.pid)
            cpu0, wall0 = time.process_time(), time.perf_counter()
            rec = rig.capture(DURATION)
            cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
            emu_cpu = _cpu_seconds(emu.pid) - emu_cpu0
            stats = rig.link_stats()
            stream_rtt = rig.keepalive_round_trips()
            rig.controller_off()
            idle_rtt = [rig.ping() for _ in range(500)]
        expected = round(DURATION * RATE) + 1
        lost = rec.meta.get("frames_lost", 0)
        ok &= report("rows recorded of 60 s at 1 kHz", len(rec), f"== {expected}",
                     len(rec) == expected, f"({len(rec)} rows)")
        ok &= report("frames lost", lost, "== 0", lost == 0)
        errors = stats["bad_crc"] + stats["malformed"] + stats["oversized"]
        ok &= report("corrupt frames + host buffer drops", errors + stats["buffer_dropped"],
                     "== 0", errors + stats["buffer_dropped"] == 0)
        share = cpu / wall
        ok &= report("host CPU share of one core", share, "< 0.30", share < 0.30,
                     f"({cpu:.1f} s CPU in {wall:.1f} s)")
        report("emulator CPU share of one core (info)", emu_cpu / wall, "-", True)
        report("round trip, streaming: median (ms)", 1e3 * statistics.median(stream_rtt),
               "-", True, f"({len(stream_rtt)} keepalive PINGs)")
        report("round trip, streaming: p99 (ms)", 1e3 * _p99(stream_rtt), "-", True)
        report("round trip, idle: median (ms)", 1e3 * statistics.median(idle_rtt), "-", True,
               "(500 PINGs)")
        report("round trip, idle: p99 (ms)", 1e3 * _p99(idle_rtt), "-", True)
    finally:
        emu.kill()
        emu.wait(10)
    return ok


if __name__ == "__main__":
    sys.exit(0 if main() else 1)

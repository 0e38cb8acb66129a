"""The firmware emulator as a subprocess, for the tests of the serial rig (one copy).

``Emulator(*args)`` runs ``python -m labkit.rig.emulator *args`` exactly as a student without
hardware would, reads the device path it prints and talks to its standard input (the hand's
commands, ``status``). The ``procs`` and ``emulator`` fixtures of tests/conftest.py start
them and kill every one at the end of the test.
"""

from __future__ import annotations

import json
import queue
import subprocess
import sys
import textwrap
import threading
import time

#: The lab file of the serial tests: the clamp up to the emulator's 10 V and a watchdog up to
#: 1 s (students may only tighten), approval off (tests/test_rig_approval.py tests it).
LAB_TOML = """
[limits]
voltage_clamp = 10.0
watchdog_timeout = 1.0

[approval]
required = false
"""


def use_lab_file(tmp_path_factory, monkeypatch):
    """Point LABKIT_LAB_CONFIG at a file of :data:`LAB_TOML` (one per session); its path."""
    path = tmp_path_factory.getbasetemp() / "lab.toml"
    if not path.exists():
        path.write_text(LAB_TOML)
    monkeypatch.setenv("LABKIT_LAB_CONFIG", str(path))
    return path


class Proc:
    """A subprocess whose stdout lines arrive in a queue (read with timeouts)."""

    def __init__(self, argv, **kwargs):
        self.proc = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, **kwargs)
        self.lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self):
        for line in self.proc.stdout:
            self.lines.put(line)

    def line(self, timeout=30):
        return self.lines.get(timeout=timeout).strip()

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(10)
        for f in (self.proc.stdin, self.proc.stdout, self.proc.stderr):
            f.close()


class Emulator(Proc):
    """``python -m labkit.rig.emulator *args``: ``path`` and ``url`` of its device."""

    def __init__(self, *args, wait=True):
        super().__init__([sys.executable, "-m", "labkit.rig.emulator", *args])
        self.path = self.url = None
        if wait:
            self.ready()

    def ready(self, timeout=60):
        """Wait for the device path (the emulator's first line); ``self``."""
        if self.path is None:
            self.path = self.line(timeout=timeout)
            self.url = f"serial://{self.path}"
        return self

    def ask(self, text):
        self.proc.stdin.write(text + "\n")
        self.proc.stdin.flush()
        return json.loads(self.line(timeout=10))

    def status(self):
        return self.ask("status")


def host(procs, code, *args):
    """Run a host script (a second kernel) in a subprocess; its stdout lines are queued."""
    p = Proc([sys.executable, "-c", textwrap.dedent(code), *args])
    procs.append(p)
    return p


def wait_for(predicate, timeout=10.0, what="condition"):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")

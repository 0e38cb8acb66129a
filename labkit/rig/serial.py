"""The real rig over a serial port: ``open_rig("serial:///dev/ttyACM0")``.

:class:`SerialRig` drives any rig whose firmware speaks ``labkit/rig/PROTOCOL.md`` (see
``docs/hardware.md``), through the same :class:`labkit.rig.Rig` interface as the simulated
rig, and :meth:`SerialRig.capture` returns the same :class:`labkit.data.Recording`. Without
hardware, run the firmware emulator (``python -m labkit.rig.emulator``) and open the device
path it prints.

What it does for you:

- **One kernel per rig.** Opening takes an exclusive lock on the port; a second kernel (or a
  second rig object) gets :class:`PortBusy` naming the process that holds it.
- **Handshake and keepalive.** HELLO (retried every 0.25 s for up to 3 s), the version
  check, then the safety limits; a PING every 50 ms feeds the rig's watchdog (200 ms), from
  a thread and from a small feeder process that a blocked interpreter cannot stop
  (:data:`FEEDER_CODE`). Commands that get no reply within 0.1 s are resent (every command
  is safe to repeat).
- **The lab's limits, the lab's approval.** The limits come from the lab configuration file
  (:mod:`labkit.rig.limits`) capped by the rig's ``max_voltage``; options may only lower
  them. Balancing gains run only with an approval record (:mod:`labkit.rig.approval`).
- **Background reading.** A thread reads the port into a bounded buffer, so a busy notebook
  cell does not lose samples; a capture drains it.
- **Nothing captured is lost.** Samples are appended to the recording file as they arrive
  (handed to the operating system every 20 ms, synced to disk every 0.5 s). A disconnect, a
  crash or a kernel restart leaves a valid partial recording marked ``incomplete``; on a
  disconnect :class:`RigDisconnected` says how many samples were saved and where.
- **Gaps are reported, never filled.** Sample sequence numbers that jump count as lost
  frames: ``meta["frames_lost"]`` and ``meta["gaps"]`` (where and how many). The time
  column is the rig's own clock, so a gap shows as a missing row, not an invented one.
- **Safety on both sides.** The rig clamps the voltage (default +-5 V, the lab's clamp),
  trips on the arm angle and on the arm and
  pendulum speeds (motor 0 V, fault latched until :meth:`SerialRig.reset_fault`), and its
  watchdog zeroes the motor when the host goes silent for 200 ms. The host clamps what it
  sends, checks every sample against the same limits (a firmware that does not trip is
  caught and stopped: :class:`RigFault` with ``host_trip``), and puts the motor to 0 V on
  :meth:`~labkit.rig.Rig.close`, on any exception out of a rig method, on SIGINT (the
  kernel's interrupt button), SIGTERM and SIGHUP, and at interpreter exit.

Where captures go: ``capture(duration, path=None)`` writes to
``<recordings>/<YYYYmmdd-HHMMSS>-<experiment>-trial<NNN>.csv`` (``recordings`` is an option,
default ``recordings/`` in the working directory, i.e. next to the notebook, named once at
the first capture and in ``meta["file"]`` of every recording), adding
``-2``, ``-3``, ... if that name exists: a capture never overwrites a file. Give ``path`` to
choose the file yourself (it must not exist). The returned Recording is exactly what
:func:`labkit.data.load_recording` reads back from that file.

Units: rad, rad/s, s, V. Encoder counts become radians with the counts per revolution from
the rig's HELLO_REPLY.
"""

from __future__ import annotations

import atexit
import collections
import functools
import getpass
import json
import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import weakref
from collections.abc import Callable
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import serial  # pyserial

from .. import validate
from ..data import (
    DOUBLE_GAIN_NAMES,
    META_UNITS,
    Recording,
    RecordingError,
    RecordingWriter,
    load_recording,
    make_meta,
)
from . import Rig, RigError, spec
from . import approval as approval_mod
from . import limits as limits_mod
from . import protocol as P
from .options import (
    SETUP_OPTIONS,
    check_double_setup,
    to_double_reference,
    to_number,
    to_optional_length,
)
from .protocol import DEFAULT_LIMITS

try:  # POSIX: our own lock file names the holder; Windows ports are exclusive anyway
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None

__all__ = [
    "DEFAULT_LIMITS",
    "LINK_TIMEOUT",
    "SERIAL_OPTIONS",
    "PortBusy",
    "RigDisconnected",
    "RigFault",
    "SerialRig",
    "open_serial_rig",
]

#: The host declares the link dead after this long without any byte from the rig, s
#: (keepalive PINGs are answered every 50 ms, samples arrive at the loop rate).
LINK_TIMEOUT = 1.0
#: Attempts per command (each waits :data:`labkit.rig.protocol.REPLY_TIMEOUT`, so a rig
#: that answers nothing for 1 s is declared lost, like :data:`LINK_TIMEOUT`).
COMMAND_ATTEMPTS = 10
#: The keepalive feeder: a process of a few lines (no labkit, no numpy) that writes a PING to
#: the rig's port every KEEPALIVE_INTERVAL while this process sends it heartbeats over a pipe.
#: Why a process: a thread of this interpreter needs the GIL to send, and a cell holding it
#: (a long NumPy call, a busy loop) or a busy machine that preempts the thread holding it
#: silenced the keepalive for 0.2-0.7 s and tripped the watchdog with nothing wrong. The
#: feeder stops feeding as soon as this process is gone (the pipe's end closes: the rig's
#: watchdog then fires within its timeout, as before) or has been silent for
#: labkit.rig.spec.HOST_STALL_LIMIT (a hung kernel: the watchdog fires that much later;
#: meanwhile the firmware's own PD law, clamp and trips keep acting).
FEEDER_CODE = """\
import os, select, signal, sys, time
signal.signal(signal.SIGINT, signal.SIG_IGN)
port, pipe = int(sys.argv[1]), int(sys.argv[2])
frame = bytes.fromhex(sys.argv[3])
interval, stall = float(sys.argv[4]), float(sys.argv[5])
heard = time.monotonic()
sent = 0.0
try:  # ready: the parent waits for this before it relies on the feeder
    os.write(1, b"r")
    os.close(1)
except OSError:
    pass
while True:
    ready = select.select([pipe], [], [], interval / 4)[0]
    now = time.monotonic()
    if ready:
        data = os.read(pipe, 4096)
        if not data or b"q" in data:
            break
        heard = now
    if now - heard > stall:
        break
    if now - sent >= interval:
        try:
            os.write(port, frame)
        except OSError:
            break
        sent = now
"""
#: Seconds between two passes of a capture over the sample buffer (each pass writes the new
#: samples to the file).
_DRAIN_INTERVAL = 0.02
#: Host-side checks allow this much beyond a limit before calling the firmware faulty.
_SPEED_TOLERANCE = 1.01
_VOLT_TOLERANCE = 0.0015  # V: the wire resolution is 1 mV


# ------------------------------------------------------------------------------ errors


class RigFault(RigError):
    """The rig tripped (or has a latched fault): the motor is at 0 V, the controller off.

    Attributes
    ----------
    faults : labkit.rig.protocol.Fault
        The latched fault flags reported by the rig (0 for a host-side trip).
    host_trip : str or None
        What the host's own check saw, if it was the host that stopped the rig.
    path : pathlib.Path or None
        The recording file of the capture that tripped, if any (marked incomplete).
    recording : Recording or None
        That recording (up to and including the sample that tripped).
    """

    def __init__(self, message: str, *, faults: int = 0, host_trip: str | None = None,
                 path: Path | None = None, recording: Recording | None = None) -> None:
        super().__init__(message)
        self.faults = P.Fault(int(faults))
        self.host_trip = host_trip
        self.path = path
        self.recording = recording


class RigDisconnected(RigError):
    """The link to the rig is gone (unplugged, powered off, the emulator stopped).

    Attributes
    ----------
    port : str
        The serial port.
    reason : str
        What the host saw (a read error, or silence).
    path : pathlib.Path or None
        The partial recording saved, if a capture was running (marked incomplete).
    rows : int
        Samples saved in it.
    recording : Recording or None
        The partial recording (``load_recording(path, allow_incomplete=True)``), or None.
    """

    def __init__(self, message: str, *, port: str, reason: str, path: Path | None = None,
                 rows: int = 0, recording: Recording | None = None) -> None:
        super().__init__(message)
        self.port = port
        self.reason = reason
        self.path = path
        self.rows = rows
        self.recording = recording


class PortBusy(RigError):
    """The serial port is held by another process (or another rig object in this one).

    Attributes
    ----------
    port : str
        The port.
    holder : dict
        What is known about the holder: ``pid``, ``program``, ``user``, ``host``, ``since``.
    """

    def __init__(self, message: str, *, port: str, holder: dict[str, Any]) -> None:
        super().__init__(message)
        self.port = port
        self.holder = holder


# ----------------------------------------------------------------------------- options


def _folder(value: Any, name: str) -> Path:
    """A folder option; None: ``recordings/`` in the working directory (beside the notebook:
    a Jupyter kernel runs in its notebook's folder), made absolute when the rig opens."""
    if value is None:
        return (Path.cwd() / "recordings").resolve()
    if not isinstance(value, str | os.PathLike) or not str(value).strip():
        raise ValueError(f"option {name} must be a folder path, got {value!r}")
    return Path(value).expanduser().resolve()


def _student(value: Any, name: str) -> str:
    if not isinstance(value, str) or not value.strip() or "\n" in value:
        raise ValueError(f"option {name} must be a one-line student id such as 'jdoe', got "
                         f"{value!r}")
    return value.strip()


def _optional(convert: Callable[[Any, str], Any]) -> Callable[[Any, str], Any]:
    """``convert``, with None (or empty text) meaning "the lab's value"."""
    def optional(value: Any, name: str) -> Any:
        if value is None or (isinstance(value, str) and not value.strip()):
            return None
        return convert(value, name)
    return optional


def _links(value: Any, name: str) -> int:
    if isinstance(value, str) and value.strip() in ("1", "2"):
        return int(value)
    if not isinstance(value, bool) and value in (1, 2):
        return int(value)
    raise ValueError(f"option {name} must be 1 (the handout's rig) or 2 (the double pendulum "
                     f"of handout section 4), got {value!r}")


_WD_LOW, _WD_HIGH = P.WATCHDOG_RANGE

#: Options of the serial rig: name -> (converter, default, description). Every default goes
#: through its converter. The safety limits default to the lab's (:mod:`labkit.rig.limits`:
#: the lab configuration file, else the safe defaults of :mod:`labkit.rig.spec`); a value
#: given here may only tighten them. The set-up options (``pendulum``, ``m0``, ``r0``,
#: ``theta2_reference``, ``arm_held``) mean what they mean for the simulated rig and only
#: describe the hardware in the metadata.
SERIAL_OPTIONS: dict[str, tuple[Callable[[Any, str], Any], Any, str]] = {
    "voltage_clamp": (_optional(to_number(float, 0.0, True, "V")), None,
                      "output clamp |u| <= clamp, V (default and most: the lab's, "
                      f"{spec.SERIAL_VOLTAGE_CLAMP:g} V without a lab file)"),
    "arm_angle_limit": (_optional(to_number(float, 0.0, True, "rad")), None,
                        "trip when |theta1| exceeds it, rad (at most the lab's)"),
    "arm_speed_limit": (_optional(to_number(float, 0.0, True, "rad/s")), None,
                        "trip when |theta1_dot| exceeds it, rad/s (at most the lab's)"),
    "pendulum_speed_limit": (_optional(to_number(float, 0.0, True, "rad/s")), None,
                             "trip when |theta2_dot| exceeds it, rad/s (at most the lab's)"),
    "watchdog_timeout": (_optional(to_number(float, _WD_LOW, False, "s", high=_WD_HIGH)), None,
                         f"motor off after this long without a frame, s ({_WD_LOW:g}-"
                         f"{_WD_HIGH:g}; at most the lab's)"),
    "decimation": (to_number(int, 1, False, "", high=65535), 1,
                   "record every n-th loop sample (rate = loop rate / n)"),
    "recordings": (_folder, None, "folder of the capture files (default: recordings/ beside "
                                  "the notebook, i.e. in the working directory)"),
    "baudrate": (to_number(int, 0, True, "baud"), 1_000_000,
                 "UART baud rate (ignored by USB CDC and pseudo-terminals)"),
    "l1": (to_optional_length, None, "arm length motor axis to pendulum joint, m (metadata)"),
    "student": (_optional(_student), None,
                "student id of the approval records (default: LABKIT_STUDENT, else "
                "JUPYTERHUB_USER, else the shared class rig)"),
    "pendulum": SETUP_OPTIONS["pendulum"],
    "m0": SETUP_OPTIONS["m0"],
    "r0": (to_optional_length, None, "radius of the added mass, m (default: l1 if given)"),
    "theta2_reference": SETUP_OPTIONS["theta2_reference"],
    "arm_held": SETUP_OPTIONS["arm_held"],
    "links": (_optional(_links), None,
              "links of the pendulum the rig must have: 1 (the handout's) or 2 (the double "
              "pendulum); default: what the rig says (its CAPABILITIES)"),
    "reference": (_optional(to_double_reference), None,
                  "two links only: equilibrium of the six-state law, down-down, up-up, "
                  "up-down or down-up (default up-up)"),
}
#: Set-up options of the single rig, refused on a two-link rig (both links attached, no added
#: mass, no held arm; its law's equilibrium is ``reference``), as by ``sim://?links=2``.
_SINGLE_ONLY = ("pendulum", "m0", "r0", "theta2_reference", "arm_held")


def _parse_options(options: dict[str, Any]) -> dict[str, Any]:
    unknown = sorted(set(options) - set(SERIAL_OPTIONS))
    if unknown:
        listing = "; ".join(f"{k} ({d})" for k, (_, _, d) in SERIAL_OPTIONS.items())
        raise ValueError(f"unknown option(s) {', '.join(unknown)} for serial://; valid: "
                         f"{listing}")
    return {name: conv(options.get(name, default), name)
            for name, (conv, default, _) in SERIAL_OPTIONS.items()}


# ------------------------------------------------------------------------------ port lock


def _lock_path(port: str) -> Path:
    real = os.path.realpath(port)
    name = "".join(c if c.isalnum() or c in "-." else "_" for c in real).strip("_")
    return Path(tempfile.gettempdir()) / "labkit-serial-locks" / f"{name}.lock"


def _processes_holding(port: str) -> list[str]:
    """``"pid (program)"`` of the processes that have ``port`` open (Linux /proc; else [])."""
    real = os.path.realpath(port)
    found = []
    for entry in Path("/proc").glob("[0-9]*"):
        try:
            for fd in (entry / "fd").iterdir():
                if os.path.realpath(fd) == real:
                    cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(
                        "utf-8", "replace").strip()
                    found.append(f"{entry.name} ({cmd[:120] or '?'})")
                    break
        except OSError:
            continue
    return found


class _PortLock:
    """An exclusive ``flock`` on a lock file that records who holds the port."""

    def __init__(self, port: str) -> None:
        self.port = port
        self.fd = -1
        self.writable = False
        if fcntl is None:  # pragma: no cover - Windows opens ports exclusively
            return
        path = _lock_path(port)
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
            writable = True
        except PermissionError:  # another user's lock file: lock it, but cannot sign it
            fd = os.open(path, os.O_RDONLY)
            writable = False
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            try:
                holder = json.loads(os.pread(fd, 4096, 0).decode("utf-8") or "{}")
            except (OSError, ValueError):
                holder = {}
            os.close(fd)
            raise PortBusy(self._busy_text(holder), port=port, holder=holder) from None
        info = {"pid": os.getpid(), "program": " ".join(sys.argv)[:200] or sys.executable,
                "user": _user(), "host": socket.gethostname(), "port": port,
                "since": datetime.now(timezone.utc).isoformat(timespec="seconds")}  # noqa: UP017
        if writable:
            os.ftruncate(fd, 0)
            os.pwrite(fd, json.dumps(info).encode("utf-8"), 0)
        self.writable = writable
        self.fd = fd

    def _busy_text(self, holder: dict[str, Any]) -> str:
        pid = holder.get("pid", "?")
        if pid == os.getpid():
            who = (f"another rig object in this same Python process (pid {pid}, opened "
                   f"{holder.get('since', '?')}); close it (rig.close()) before opening the "
                   "port again")
        else:
            who = (f"process {pid} ({holder.get('program', '?')}) of user "
                   f"{holder.get('user', '?')} on {holder.get('host', '?')}, since "
                   f"{holder.get('since', '?')}. Only one kernel can drive a rig: close the "
                   "rig there (rig.close(), or leave its with-block) or shut that kernel down")
        return f"the serial port {self.port} is in use by {who}"

    def release(self) -> None:
        if self.fd >= 0:
            try:
                if self.writable:
                    os.ftruncate(self.fd, 0)
                fcntl.flock(self.fd, fcntl.LOCK_UN)
            finally:
                os.close(self.fd)
                self.fd = -1


def _user() -> str:
    try:
        return getpass.getuser()
    except (KeyError, OSError):  # pragma: no cover - no passwd entry in a container
        return str(os.getuid()) if hasattr(os, "getuid") else "?"


# ------------------------------------------------------------------------- sample buffer


class _SampleBuffer:
    """A bounded FIFO of sample arrays between the reader thread and a capture.

    When full it drops the oldest samples (counted in :attr:`dropped`); a capture sees the
    drop as a jump in the sequence numbers, so it is reported, never hidden.
    """

    def __init__(self, capacity: int) -> None:
        self.capacity = int(capacity)
        #: the dtype of the samples (a two-link rig's: :data:`labkit.rig.protocol.
        #: DOUBLE_SAMPLE_DTYPE`)
        self.dtype = P.SAMPLE_DTYPE
        self._chunks: collections.deque[np.ndarray] = collections.deque()
        self._count = 0
        self.dropped = 0
        self._lock = threading.Lock()

    def push(self, samples: np.ndarray) -> None:
        with self._lock:
            self._chunks.append(samples)
            self._count += len(samples)
            while self._count > self.capacity:
                over = self._count - self.capacity
                first = self._chunks[0]
                if len(first) <= over:
                    self._chunks.popleft()
                    self._count -= len(first)
                    self.dropped += len(first)
                else:
                    self._chunks[0] = first[over:]
                    self._count -= over
                    self.dropped += over

    def take(self) -> np.ndarray:
        with self._lock:
            chunks = list(self._chunks)
            self._chunks.clear()
            self._count = 0
        if not chunks:
            return np.empty(0, dtype=self.dtype)
        return chunks[0] if len(chunks) == 1 else np.concatenate(chunks)

    def clear(self) -> None:
        self.take()


# --------------------------------------------------------------------------------- link

_LIVE_LINKS: weakref.WeakSet[_Link] = weakref.WeakSet()
#: Recording folders already named to the user in this process (printed once each).
_ANNOUNCED: set[Path] = set()
#: The signals that zero every open rig before their usual effect: SIGINT (the kernel's
#: interrupt button), SIGTERM (a kernel shut down, a service stopped) and SIGHUP (the
#: terminal or the SSH session closed).
ZEROING_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP")
                        if hasattr(signal, name))
_PREVIOUS: dict[int, Any] = {}


def _on_signal(signum: int, frame: Any) -> None:
    """Every open rig to 0 V first, then what the signal did before labkit's handler."""
    for link in list(_LIVE_LINKS):
        link.emergency_zero()
    previous = _PREVIOUS.get(signum, signal.SIG_DFL)
    if callable(previous):
        previous(signum, frame)
    elif previous == signal.SIG_IGN:
        return
    elif signum == signal.SIGINT:
        raise KeyboardInterrupt
    else:  # the default action (terminate): let it happen, now that the motor is at 0 V
        for link in list(_LIVE_LINKS):
            link.stop_feeder()
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)


def _install_signals() -> None:
    if _PREVIOUS or threading.current_thread() is not threading.main_thread():
        return
    try:
        for signum in ZEROING_SIGNALS:
            previous = signal.getsignal(signum)
            _PREVIOUS[signum] = previous if previous is not _on_signal else signal.SIG_DFL
            signal.signal(signum, _on_signal)
    except (ValueError, OSError):  # pragma: no cover - not the main interpreter
        pass


def _uninstall_signals() -> None:
    if (_PREVIOUS and not _LIVE_LINKS
            and threading.current_thread() is threading.main_thread()):
        for signum, previous in list(_PREVIOUS.items()):
            if signal.getsignal(signum) is _on_signal:
                signal.signal(signum, previous if previous is not None else signal.SIG_DFL)
        _PREVIOUS.clear()


def _zero_all_at_exit() -> None:
    for link in list(_LIVE_LINKS):
        link.shutdown()


atexit.register(_zero_all_at_exit)


_OWN_REPLIES = frozenset(P.REPLY_TYPES.values())


class _Waiter:
    __slots__ = ("event", "expect", "reply")

    def __init__(self, expect: P.MsgType) -> None:
        self.event = threading.Event()
        self.expect = expect
        self.reply: P.Message | None = None


class _Link:
    """The serial link: port and lock, reader and keepalive threads, replies, samples."""

    def __init__(self, port: str, *, baudrate: int, buffer_samples: int) -> None:
        self.port_name = port
        self.dead: str | None = None
        self.closed = False
        self.decoder = P.FrameDecoder()
        self.buffer = _SampleBuffer(buffer_samples)
        self._seq = 0
        self._seq_lock = threading.Lock()
        # not reentrant: a write from a signal handler must never land inside a half-written
        # frame; emergency frames that cannot take it are handed to the keepalive thread
        self._write_lock = threading.Lock()
        self._emergency: bytes | None = None
        self._wake = threading.Event()
        #: set when the host zeroed the rig outside a rig method (SIGINT, exit): the
        #: SerialRig resets its own state from it (controller off, 0 V)
        self.zeroed = threading.Event()
        self._waiters: dict[int, _Waiter] = {}
        self._pings: dict[int, float] = {}
        self.rtt: collections.deque[float] = collections.deque(maxlen=100_000)
        self.last_rx = self.last_tx = time.monotonic()
        #: the longest this process went without writing to the rig, s (since the keepalive
        #: started): a busy host or a blocked interpreter shows here
        self.worst_gap = 0.0
        #: the rig's watchdog timeout in force (set by the SerialRig after SET_LIMITS), s
        self.watchdog_timeout = P.DEFAULT_WATCHDOG_TIMEOUT
        #: set when this host went silent for longer than the watchdog timeout: the rig has
        #: then switched the output off (and latched WATCHDOG if it was on)
        self.watchdog_suspect = threading.Event()
        self._feeder: subprocess.Popen | None = None
        self._heartbeat = -1
        self._fed_at = time.monotonic()
        self._keepalive_started = False
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self.lock = _PortLock(port)
        try:
            self.port = serial.Serial(port, baudrate=baudrate, timeout=0.1, write_timeout=0.5,
                                      exclusive=True)
        except serial.SerialException as exc:
            self.lock.release()
            text = str(exc)
            if "exclusively lock" in text or "Resource temporarily unavailable" in text:
                holders = _processes_holding(port)
                raise PortBusy(
                    f"the serial port {port} is in use by another program"
                    + (f": {', '.join(holders)}" if holders else "")
                    + "; close it there and try again", port=port,
                    holder={"processes": holders}) from None
            raise RigError(f"cannot open the serial port {port}: {text}. Is the rig plugged "
                           f"in and powered? Serial ports here: {_port_list()}") from None
        except BaseException:
            self.lock.release()
            raise
        try:
            self.port.reset_input_buffer()  # stale bytes of an earlier session
        except (serial.SerialException, OSError):
            pass
        _LIVE_LINKS.add(self)
        _install_signals()
        self._start(self._reader, "labkit-serial-reader")

    def _start(self, target: Callable[[], None], name: str) -> None:
        thread = threading.Thread(target=target, name=f"{name} {self.port_name}", daemon=True)
        thread.start()
        self._threads.append(thread)

    # -------------------------------------------------------------------- threads
    def _reader(self) -> None:
        port = self.port
        decoder = self.decoder
        while not self._stop.is_set():
            try:
                waiting = port.in_waiting
                data = port.read(waiting if waiting else 1)
            except Exception as exc:  # noqa: BLE001 - any failure of the port ends the link
                if not self._stop.is_set():
                    self._die(f"reading the port failed ({exc})")
                return
            if not data:
                continue
            self.last_rx = time.monotonic()
            samples, others = decoder.feed_arrays(data)
            if len(samples):
                self.buffer.push(samples)
            for msg in others:
                self._route(msg)

    def _route(self, msg: P.Message) -> None:
        seq = getattr(msg, "seq", None)
        if isinstance(msg, P.Ack) and msg.command == P.MsgType.PING:
            sent = self._pings.pop(seq, None)
            if sent is not None:
                self.rtt.append(time.monotonic() - sent)
        waiter = self._waiters.get(seq)
        if waiter is None:
            return
        if msg.TYPE in _OWN_REPLIES:  # HELLO_REPLY, CAPABILITIES
            ok = P.REPLY_TYPES.get(waiter.expect) == msg.TYPE
        else:
            ok = isinstance(msg, P.Ack | P.Nak) and msg.command == waiter.expect
        if ok:
            waiter.reply = msg
            waiter.event.set()

    def _keepalive(self) -> None:
        tick = P.KEEPALIVE_INTERVAL / 5
        prev = quiet_from = time.monotonic()
        while not self._stop.is_set():
            self._wake.wait(tick)
            self._wake.clear()
            if self._stop.is_set():
                return
            if self._emergency is not None:
                self._send_emergency()
            self._feed()
            now = time.monotonic()
            if now - prev > 5 * tick:
                # this thread itself did not run (a stretch of Python holding the GIL, a
                # stalled process): the reader did not either, so silence is only judged
                # from now on, after it has had its chance to drain what arrived
                quiet_from = now
            prev = now
            silence = now - max(self.last_rx, quiet_from)
            if silence > LINK_TIMEOUT and not self._bytes_waiting():
                self._die(f"no byte from the rig for {silence:.1f} s (keepalive PINGs "
                          "unanswered)")
                return
            if now - self.last_tx >= P.KEEPALIVE_INTERVAL:
                seq = self.next_seq()
                if len(self._pings) > 1000:
                    self._pings.clear()
                self._pings[seq] = time.monotonic()
                try:
                    self.write(P.encode(P.Ping(seq)))
                except RigError:
                    return

    def _bytes_waiting(self) -> bool:
        try:
            return bool(self.port.in_waiting)
        except Exception:  # noqa: BLE001 - a failing port is the reader's to report
            return False

    def start_keepalive(self) -> None:
        self.last_tx = self._fed_at = time.monotonic()
        self._keepalive_started = True
        self._start_feeder()
        self._start(self._keepalive, "labkit-serial-keepalive")

    # ------------------------------------------------------------- the feeder process
    def _start_feeder(self, *, wait: bool = True) -> None:
        """Start the keepalive feeder: a small process that PINGs the rig (see
        :data:`FEEDER_CODE`); POSIX only (elsewhere the keepalive thread alone feeds it).
        ``wait``: until it runs (its Python start takes a while on a loaded machine)."""
        fd = getattr(self.port, "fd", None)
        if os.name != "posix" or not isinstance(fd, int) or fd < 0:
            return
        read_end, write_end = os.pipe()
        try:
            self._feeder = subprocess.Popen(
                [sys.executable, "-I", "-S", "-c", FEEDER_CODE, str(fd), str(read_end),
                 P.encode(P.Ping(0)).hex(), repr(P.KEEPALIVE_INTERVAL),
                 repr(spec.HOST_STALL_LIMIT)],
                pass_fds=(fd, read_end), stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, close_fds=True)
        except OSError:  # pragma: no cover - cannot start a process: the thread alone feeds
            os.close(write_end)
            self._feeder = None
            return
        finally:
            os.close(read_end)
        os.set_blocking(write_end, False)
        self._heartbeat = write_end
        if wait:
            import select

            select.select([self._feeder.stdout], [], [], 5.0)
        self._feeder.stdout.close()
        self._fed_at = time.monotonic()

    def _feed(self) -> None:
        """One heartbeat to the feeder (it feeds the rig while these keep coming); restart it
        if it stopped after a stall of this process; note a silence the rig's watchdog saw."""
        now = time.monotonic()
        feeder = self._feeder
        alive = feeder is not None and feeder.poll() is None
        # how long the rig may have heard nothing: the feeder PINGs until this process has
        # been silent for HOST_STALL_LIMIT; without it, since the last frame written
        silent = (now - self._fed_at - spec.HOST_STALL_LIMIT) if alive else (now - self.last_tx)
        if silent > self.watchdog_timeout and not self.watchdog_suspect.is_set():
            self.watchdog_suspect.set()
            # the rig's watchdog has switched the output off: make sure of it, so that host
            # and rig agree even if the frames did get through in time
            self.emergency_zero()
        if alive:
            try:
                os.write(self._heartbeat, b"h")
            except (BlockingIOError, InterruptedError):
                pass
            except OSError:  # pragma: no cover - the feeder's end is gone
                alive = False
        if feeder is not None and not alive and not self._stop.is_set() and self.dead is None:
            self.stop_feeder()
            self._start_feeder(wait=False)
        self._fed_at = now

    def stop_feeder(self) -> None:
        """Stop the feeder process (shutdown, or a signal about to end this process)."""
        feeder, self._feeder = self._feeder, None
        if self._heartbeat >= 0:
            try:
                os.write(self._heartbeat, b"q")
            except OSError:
                pass
            try:
                os.close(self._heartbeat)
            except OSError:  # pragma: no cover
                pass
            self._heartbeat = -1
        if feeder is not None:
            try:
                feeder.wait(1.0)
            except subprocess.TimeoutExpired:  # pragma: no cover - it exits on EOF
                feeder.kill()
                feeder.wait(1.0)

    def _die(self, reason: str) -> None:
        if self.dead is None:
            self.dead = reason
        for waiter in list(self._waiters.values()):
            waiter.event.set()

    # -------------------------------------------------------------------- sending
    def next_seq(self) -> int:
        with self._seq_lock:
            self._seq = (self._seq + 1) & 0xFFFF
            return self._seq

    def write(self, data: bytes) -> None:
        """Write whole frames (never interleaved with another thread's frames)."""
        if self.dead is not None or self.closed:
            raise self.disconnected()
        with self._write_lock:
            self._write_locked(data)

    def _write_locked(self, data: bytes) -> None:
        try:
            self.port.write(data)
            now = time.monotonic()
            if self._keepalive_started and now - self.last_tx > self.worst_gap:
                self.worst_gap = now - self.last_tx
            self.last_tx = now
        except Exception as exc:  # noqa: BLE001 - any failure of the port ends the link
            self._die(f"writing to the port failed ({exc})")
            raise self.disconnected() from None

    def disconnected(self, *, path: Path | None = None, rows: int = 0,
                     recording: Recording | None = None, during: str = "") -> RigDisconnected:
        reason = self.dead or "the link was closed"
        text = f"lost the rig on {self.port_name}: {reason}"
        if during:
            text += f", {during}"
        if path is not None:
            text += (f"; the {rows} samples received are saved in {path} (marked incomplete: "
                     "load_recording(path, allow_incomplete=True))")
        text += ". Check the cable and power, then rig.reconnect() (or open_rig again)"
        return RigDisconnected(text, port=self.port_name, reason=reason, path=path, rows=rows,
                               recording=recording)

    def request_once(self, make: Callable[[int], P.Message]) -> P.Message | None:
        """Send a command once; its reply, or None after :data:`REPLY_TIMEOUT`."""
        seq = self.next_seq()
        msg = make(seq)
        waiter = _Waiter(msg.TYPE)
        self._waiters[seq] = waiter
        try:
            self.write(P.encode(msg))
            got = waiter.event.wait(P.REPLY_TIMEOUT)
        finally:
            self._waiters.pop(seq, None)
        if self.dead is not None:
            raise self.disconnected(during=f"waiting for the reply to {msg.TYPE.name}")
        return waiter.reply if got else None

    def request(self, make: Callable[[int], P.Message], *,
                attempts: int = COMMAND_ATTEMPTS) -> P.Message:
        """Send a command, wait for its reply; resend (new seq) when none comes."""
        for _ in range(attempts):
            reply = self.request_once(make)
            if reply is not None:
                return reply
        name = make(0).TYPE.name
        self._die(f"no reply to {name} after {attempts} attempts of "
                  f"{P.REPLY_TIMEOUT * 1e3:.0f} ms")
        raise self.disconnected()

    def handshake(self) -> P.HelloReply:
        """PROTOCOL.md section 7: HELLO every 0.25 s until a reply or 3 s."""
        start = time.monotonic()
        while time.monotonic() - start < P.HELLO_TIMEOUT:
            seq = self.next_seq()
            waiter = _Waiter(P.MsgType.HELLO)
            self._waiters[seq] = waiter
            try:
                self.write(b"\x00" + P.encode(P.Hello(seq)))
                waiter.event.wait(P.HELLO_RETRY_INTERVAL)
            finally:
                self._waiters.pop(seq, None)
            if self.dead is not None:
                raise self.disconnected(during="during the handshake")
            if waiter.reply is not None:
                return waiter.reply
        raise RigError(
            f"no HELLO_REPLY from {self.port_name} within {P.HELLO_TIMEOUT:g} s: is this the "
            "rig's port, and does its firmware speak labkit/rig/PROTOCOL.md (see "
            f"docs/hardware.md)? Decoder counters: {self.decoder.stats()}")

    def emergency_zero(self) -> None:
        """Controller off and 0 V without waiting for replies (signal handlers, exit).

        The frames start with a lone 0x00, so a frame the interrupted code had half written
        is dropped by the rig instead of swallowing them. If another write holds the port
        (the code this signal interrupted, or the keepalive), the keepalive thread sends them
        as soon as it is done. :attr:`zeroed` tells the rig object its state changed.
        """
        if self.dead is not None or self.closed:
            return
        self.zeroed.set()
        self._emergency = (b"\x00" + P.encode(P.SetController(self.next_seq(), False))
                           + P.encode(P.SetVoltage(self.next_seq(), 0.0)))
        if self._write_lock.acquire(blocking=False):
            try:
                self._send_emergency(locked=True)
            finally:
                self._write_lock.release()
        else:
            self._wake.set()

    def _send_emergency(self, *, locked: bool = False) -> None:
        frames, self._emergency = self._emergency, None
        if frames is None or self.dead is not None or self.closed:
            return
        try:
            if locked:
                self._write_locked(frames)
            else:
                self.write(frames)
        except RigError:
            pass

    def shutdown(self) -> None:
        """0 V, stop the threads, close the port, release the lock (idempotent)."""
        if self.closed:
            return
        if self.dead is None:
            try:
                self.request(lambda s: P.SetController(s, False), attempts=2)
                self.request(lambda s: P.SetVoltage(s, 0.0), attempts=2)
                self.request(lambda s: P.StopStream(s), attempts=2)
            except RigError:
                self.emergency_zero()
        self.closed = True
        self._stop.set()
        self._wake.set()
        self.stop_feeder()  # before the port closes: it holds a copy of the port's lock
        try:
            self.port.cancel_read()
        except Exception:  # noqa: BLE001, S110 - closing anyway
            pass
        for thread in self._threads:
            if thread is not threading.current_thread():
                thread.join(timeout=1.0)
        try:
            self.port.close()
        except Exception:  # noqa: BLE001, S110 - closing anyway
            pass
        self.lock.release()
        _LIVE_LINKS.discard(self)
        _uninstall_signals()


def _port_list() -> str:
    try:
        from serial.tools import list_ports

        ports = [p.device for p in list_ports.comports()]
    except Exception:  # noqa: BLE001 - only for the message
        ports = []
    return ", ".join(ports) if ports else "none found"


# ---------------------------------------------------------------------------- the rig


def _check_reply(reply: P.Message, what: str) -> None:
    if isinstance(reply, P.Nak):
        if reply.reason == P.NakReason.FAULT_ACTIVE:
            flags = P.Fault(reply.detail)
            raise RigFault(
                f"the rig refused {what}: latched fault {_fault_names(flags)}. The motor is at "
                f"0 V; {_fault_advice(flags)}, then rig.reset_fault()", faults=flags)
        raise RigError(f"the rig refused {what}: NAK {reply.reason.name} (detail "
                       f"{reply.detail})")


def _fault_names(flags: int) -> str:
    names = [f.name for f in P.Fault if flags & f and f & P.LATCHING_FAULTS]
    return "|".join(names) if names else "none"


def _fault_advice(flags: int, rig: SerialRig | None = None) -> str:
    """What likely happened and what to do, for the latched ``flags``."""
    advice = []
    if flags & P.Fault.ARM_ANGLE:
        advice.append("the arm went past the arm angle limit (a design that drives the arm "
                      "away, or a push): move the arm back inside the limit by hand (or zero "
                      "the encoders there with rig.zero_encoders())")
    if flags & (P.Fault.ARM_SPEED | P.Fault.PENDULUM_SPEED):
        advice.append("the arm or the pendulum moved faster than its speed limit (gains too "
                      "large or of the wrong sign, or the pendulum fell): wait for them to "
                      "come to rest")
    if flags & P.Fault.WATCHDOG:
        timeout = rig.limits["watchdog_timeout"] if rig is not None else None
        gap = rig._link.worst_gap if rig is not None and rig._link is not None else None
        said = f" for longer than its watchdog timeout ({timeout:g} s)" if timeout else (
            " for longer than its watchdog timeout")
        seen = (f"; the worst gap between this host's keepalives was {gap:.3f} s" if gap
                else "")
        advice.append(
            f"the rig heard nothing from this host{said}{seen}. Likely a busy machine (other "
            "programs using the CPU) or a kernel blocked in a long computation with the "
            "controller on, or a crashed or restarted kernel: close CPU-heavy programs, keep "
            "long computations out of cells that run while the controller is on, and if it "
            "happens again ask your TA about watchdog_timeout in the lab configuration file")
    if flags & P.Fault.ESTOP:
        advice.append("the emergency stop is pressed: release it")
    if flags & (P.Fault.ENCODER | P.Fault.DRIVER):
        advice.append("an encoder or the motor driver reported a fault: check their wiring "
                      "and supply")
    return "; ".join(advice) if advice else "check the rig"


def _zero_on_error(method: Callable[..., Any]) -> Callable[..., Any]:
    """Any exception out of ``method`` leaves the motor at 0 V with the controller off."""
    @functools.wraps(method)
    def guarded(self: SerialRig, *args: Any, **kwargs: Any) -> Any:
        try:
            return method(self, *args, **kwargs)
        except BaseException:
            self.stop()
            raise
    return guarded


class SerialRig(Rig):
    """The real rig behind ``open_rig("serial://PORT")``; see :class:`labkit.rig.Rig`.

    Create it with :func:`labkit.rig.open_rig` (options: :data:`SERIAL_OPTIONS`). Every
    command goes to the rig at once and waits for its acknowledgement; any exception out of
    a method leaves the motor at 0 V with the controller off.
    """

    kind = "serial"

    def __init__(self, port: str, **options: Any) -> None:
        self._opts = _parse_options(options)
        self._given = {k for k, v in options.items() if v is not None}
        self._links: int | None = None  # the rig's, from its CAPABILITIES
        self._lab = limits_mod.lab_config()
        self._requested = {name: self._opts[name] for name in limits_mod.LIMIT_NAMES}
        if self._opts["student"] is not None:
            self._student, self._student_source = self._opts["student"], "from the option"
        else:
            self._student, self._student_source = approval_mod.student_id()
        self._approval: dict[str, str] | None = None
        self._port = port
        self._link: _Link | None = None
        self._finalizer: weakref.finalize | None = None
        self._faults = P.Fault(0)
        info = self._connect()
        o = self._opts
        try:
            rate = info.loop_rate / o["decimation"]
            if self._links == 2:
                single = sorted(self._given & set(_SINGLE_ONLY))
                if single:
                    raise ValueError(
                        f"option(s) {', '.join(single)} are the single rig's; the double rig "
                        f"on {port} (2 links) has both links attached, no added mass and no "
                        "held arm (its law's equilibrium is the option reference)")
                self._r0_known = False
                super().__init__(rate=rate)
                self._gains = dict.fromkeys(DOUBLE_GAIN_NAMES, 0.0)
                self._reference = o["reference"] if o["reference"] is not None else "up-up"
            else:
                if o["reference"] is not None:
                    raise ValueError(
                        f"option reference is the double rig's (2 links); the rig on {port} "
                        "has 1 link, its PD law takes theta2_reference ('down' or 'up')")
                # the added mass's radius: as given, else the arm tip if l1 is known, else
                # unknown (left out of the metadata; the analysis then takes the arm tip)
                r0 = o["r0"] if o["r0"] is not None else o["l1"]
                self._r0_known = r0 is not None
                super().__init__(rate=rate, pendulum=o["pendulum"], m0=o["m0"], r0=r0,
                                 theta2_reference=o["theta2_reference"], arm_held=o["arm_held"])
            self._start_session()
        except BaseException:
            self._drop_link()
            raise

    # --------------------------------------------------------------- connection
    def _connect(self) -> P.HelloReply:
        o = self._opts
        buffer = 10 * 65535 // o["decimation"]  # 10 s at the fastest loop rate (u16 Hz)
        link = _Link(self._port, baudrate=o["baudrate"], buffer_samples=buffer)
        try:
            info = link.handshake()
            mismatch = P.version_mismatch(info.protocol_version, f"the rig on {self._port}")
            if mismatch is not None:
                raise RigError(mismatch)
            links, link2_counts = self._check_links(link)
            # the lab's limits (lab file, else safe defaults) and the rig's own maximum;
            # the student's options may only tighten them
            o.update(limits_mod.resolve_limits(self._requested, self._lab,
                                               max_voltage=info.max_voltage))
            link.start_keepalive()
        except BaseException:
            link.shutdown()
            raise
        self._link = link
        self._info = info
        self._finalizer = weakref.finalize(self, link.shutdown)  # GC and interpreter exit
        self._arm_step = 2 * math.pi / info.arm_counts_per_rev
        self._pend_step = 2 * math.pi / info.pendulum_counts_per_rev
        self._links = links
        self._link2_counts = link2_counts
        self._link2_step = 2 * math.pi / link2_counts if links == 2 else math.nan
        return info

    def _check_links(self, link: _Link) -> tuple[int, int]:
        """The rig's links (CAPABILITIES), refused when they are not the ones asked for
        (the option ``links``, or those of the rig this object was opened on); the sample
        type of the link set to match."""
        reply = link.request(lambda s: P.GetCapabilities(s))
        if not isinstance(reply, P.Capabilities) or reply.links not in (1, 2) or (
                reply.links == 2 and reply.link2_counts_per_rev < 1):
            raise RigError(f"the rig on {self._port} did not say what it is (GET_CAPABILITIES "
                           f"answered {reply!r}); its firmware does not follow "
                           "labkit/rig/PROTOCOL.md section 13")
        links = reply.links
        wanted = self._links if self._links is not None else self._opts["links"]
        if wanted is not None and wanted != links:
            if links == 1:
                raise RigError(
                    f"the rig on {self._port} has 1 link (the handout's pendulum, as its "
                    f"CAPABILITIES say); {'this rig object' if self._links else 'links=2'} "
                    "asks for the double pendulum: open it without links=2, or connect the "
                    "double rig")
            raise RigError(
                f"the rig on {self._port} is the double pendulum (2 links, as its CAPABILITIES "
                f"say); {'this rig object' if self._links else 'links=1'} asks for the "
                "handout's single pendulum: open it without links=1 (its recordings have "
                "theta3 columns), or connect the single rig")
        sample = P.DoubleSample if links == 2 else P.Sample
        link.decoder.samples = sample
        link.buffer.dtype = P.DOUBLE_SAMPLE_DTYPE if links == 2 else P.SAMPLE_DTYPE
        return links, reply.link2_counts_per_rev

    def _drop_link(self) -> None:
        if self._finalizer is not None:
            self._finalizer.detach()
            self._finalizer = None
        if self._link is not None:
            self._link.shutdown()

    def _start_session(self) -> None:
        o = self._opts
        self._send(lambda s: P.SetLimits(s, o["voltage_clamp"], o["arm_angle_limit"],
                                         o["arm_speed_limit"], o["pendulum_speed_limit"],
                                         o["watchdog_timeout"]), "SET_LIMITS")
        self._link.watchdog_timeout = o["watchdog_timeout"]
        self._send_gains()
        self._send(lambda s: P.SetController(s, False), "controller off")
        self._send(lambda s: P.SetVoltage(s, 0.0), "0 V")

    def _live(self) -> _Link:
        self._check_open()
        link = self._link
        if link is None or link.closed:
            raise RigDisconnected(f"the rig on {self._port} is not connected; call "
                                  "rig.reconnect()", port=self._port, reason="not connected")
        if link.dead is not None:
            raise link.disconnected()
        self._sync_zeroed(link)
        return link

    def _sync_zeroed(self, link: _Link | None) -> None:
        # the link zeroed the rig behind our back (SIGINT between two rig calls): the
        # controller is off and the output 0 V on the device, so here too
        if link is None:
            return
        # this host went silent for longer than the watchdog timeout: the rig switched the
        # output off, and latched WATCHDOG if it was on (PROTOCOL.md section 7)
        if link.watchdog_suspect.is_set():
            link.watchdog_suspect.clear()
            if self._on or callable(self._voltage_source) or self._voltage_source != 0.0:
                self._faults = P.Fault(int(self._faults) | int(P.Fault.WATCHDOG))
            self._on = False
            self._voltage_source = 0.0
        if link.zeroed.is_set():
            link.zeroed.clear()
            self._on = False
            self._voltage_source = 0.0

    @property
    def controller_enabled(self) -> bool:
        """Whether the PD law is running (False after an interrupt zeroed the rig)."""
        self._sync_zeroed(self._link)
        return self._on

    @property
    def voltage(self) -> float:
        """The open-loop output, V (0 after an interrupt zeroed the rig)."""
        self._sync_zeroed(self._link)
        return self._voltage_source

    @property
    def links(self) -> int:
        """Links of the pendulum: 1 (the handout's rig) or 2 (the double pendulum), as the rig
        says in its CAPABILITIES."""
        return self._links

    @property
    def reference(self) -> str:
        """The two-link rig's law equilibrium (one of :data:`labkit.rig.protocol.
        DOUBLE_REFERENCES`); the single rig's ``theta2_reference``."""
        return self._reference if self._links == 2 else self._config["theta2_reference"]

    @property
    def config(self) -> dict[str, Any]:
        """As :attr:`labkit.rig.Rig.config`; ``r0`` is None while unknown (no ``r0`` and
        no ``l1`` option given). A two-link rig: ``pendulum`` (True), ``links`` (2),
        ``reference``, as ``sim://?links=2``."""
        if self._links == 2:
            return {"pendulum": True, "links": 2, "reference": self._reference}
        cfg = dict(self._config)
        if not self._r0_known:
            cfg["r0"] = None
        return cfg

    def _send(self, make: Callable[[int], P.Message], what: str) -> P.Message:
        reply = self._live().request(make)
        if isinstance(reply, P.Nak) and reply.reason == P.NakReason.FAULT_ACTIVE:
            self._faults = P.Fault(reply.detail)
        _check_reply(reply, what)
        return reply

    def _send_gains(self) -> None:
        g = self._gains
        if self._links == 2:
            ref2 = self._reference
            six = [g[k] for k in DOUBLE_GAIN_NAMES]
            self._send(lambda s: P.SetDoubleGains(s, *six, ref2), "SET_DOUBLE_GAINS")
            return
        ref = self._config["theta2_reference"]
        self._send(lambda s: P.SetGains(s, g["Kp1"], g["Kp2"], g["Kd1"], g["Kd2"], ref),
                   "SET_GAINS")

    def reconnect(self, port: str | None = None) -> None:
        """Open the link again (after :class:`RigDisconnected`, or to start a new session).

        A new session: handshake, limits and gains sent again; controller off, 0 V. Latched
        faults survive (the rig keeps them); :meth:`reset_fault` clears them.

        Parameters
        ----------
        port : str, optional
            A new device path (an emulator restarted on another pty); default the same.
        """
        self._check_open()
        self._drop_link()
        self._link = None
        if port is not None:
            self._port = port
        self._on = False
        self._voltage_source = 0.0
        info = self._connect()
        try:
            self._rate = info.loop_rate / self._opts["decimation"]
            self._start_session()
        except BaseException:
            self._drop_link()
            raise

    # ------------------------------------------------------------------- identity
    @property
    def name(self) -> str:
        """``"serial:<port>"``."""
        return f"serial:{self._port}"

    @property
    def port(self) -> str:
        """The serial port (device path)."""
        return self._port

    @property
    def info(self) -> dict[str, Any]:
        """The rig's HELLO_REPLY: ``device_id``, ``firmware_version``, ``loop_rate`` (Hz),
        ``arm_counts_per_rev``, ``pendulum_counts_per_rev``, ``max_voltage`` (V),
        ``velocity_cutoff`` (rad/s), ``protocol_version``; and its CAPABILITIES: ``links``,
        ``link2_counts_per_rev``."""
        i = self._info
        return {**{k: getattr(i, k) for k in (
            "device_id", "firmware_version", "loop_rate", "arm_counts_per_rev",
            "pendulum_counts_per_rev", "max_voltage", "velocity_cutoff", "protocol_version")},
            "links": self._links, "link2_counts_per_rev": self._link2_counts}

    @property
    def limits(self) -> dict[str, float]:
        """The safety limits sent to the rig: ``voltage_clamp`` (V), ``arm_angle_limit``
        (rad), ``arm_speed_limit``, ``pendulum_speed_limit`` (rad/s), ``watchdog_timeout``
        (s)."""
        return {k: self._opts[k] for k in ("voltage_clamp", "arm_angle_limit",
                                           "arm_speed_limit", "pendulum_speed_limit",
                                           "watchdog_timeout")}

    @property
    def faults(self) -> P.Fault:
        """Latched fault flags last reported by the rig (in a sample or a refusal), or
        inferred (WATCHDOG after this host went silent with the output on)."""
        self._sync_zeroed(self._link)
        return self._faults

    def measurements(self) -> dict[str, float]:
        """What the lab measured and gave as options: ``l1`` (m) if known; else empty."""
        return {"l1": self._opts["l1"]} if self._opts["l1"] is not None else {}

    def link_stats(self) -> dict[str, Any]:
        """Link health: decoder counters, samples dropped by the host buffer, and the
        round-trip time of the keepalive PINGs (``rtt_median``, ``rtt_p99``, s)."""
        link = self._link
        if link is None:
            return {}
        rtt = np.array(link.rtt) if link.rtt else np.array([np.nan])
        return {**link.decoder.stats(), "buffer_dropped": link.buffer.dropped,
                "pings": len(link.rtt), "rtt_median": float(np.median(rtt)),
                "rtt_p99": float(np.percentile(rtt, 99)), "dead": link.dead}

    def keepalive_round_trips(self, *, clear: bool = False) -> np.ndarray:
        """Round-trip times (PING sent -> ACK received) of the keepalive PINGs so far, s.

        Parameters
        ----------
        clear : bool, optional
            Forget them afterwards (to measure the next stretch on its own).
        """
        link = self._link
        if link is None:
            return np.empty(0)
        out = np.array(link.rtt, dtype=np.float64)
        if clear:
            link.rtt.clear()
        return out

    def _source(self) -> str:
        i = self._info
        counts = f"{i.arm_counts_per_rev}/{i.pendulum_counts_per_rev}"
        kind = "serial rig"
        if self._links == 2:
            counts += f"/{self._link2_counts}"
            kind = "serial double rig"
        return (f"labkit {kind} {self._port} (device {i.device_id}, firmware "
                f"{i.firmware_version}, loop {i.loop_rate} Hz, {counts} counts/rev, clamp "
                f"+-{self._opts['voltage_clamp']:g} V)")

    # ------------------------------------------------------------------- commands
    @_zero_on_error
    def set_gains(self, *, Kp1: float = 0.0, Kp2: float = 0.0, Kp3: float = 0.0,
                  Kd1: float = 0.0, Kd2: float = 0.0, Kd3: float = 0.0) -> None:
        """Set the gains of the rig's law (V/rad, V s/rad); gains not given are 0.

        The single rig: the four gains of the PD law, handout eq. (17) (see
        :meth:`labkit.rig.Rig.set_gains`); ``Kp3`` and ``Kd3`` are refused there. A two-link
        rig: the six gains of its state-feedback law ``u = -(Kp1 th1 + Kp2 phi2 + Kp3 phi3 +
        Kd1 th1' + Kd2 th2' + Kd3 th3')`` (``phi2, phi3`` from :attr:`reference`), as
        ``sim://?links=2``.
        """
        self._live()
        before = self._gains
        if self._links == 2:
            new = {}
            for key, value in zip(DOUBLE_GAIN_NAMES, (Kp1, Kp2, Kp3, Kd1, Kd2, Kd3),
                                  strict=True):
                new[key] = validate.real(value, f"gain {key}", unit=META_UNITS[key])
            self._gains = new
        else:
            extra = [k for k, v in (("Kp3", Kp3), ("Kd3", Kd3)) if v is not None and v != 0]
            if extra:
                raise RigError(f"{' and '.join(extra)} are the double rig's gains; the rig on "
                               f"{self._port} has 1 link (its law is handout eq. (17): Kp1, "
                               "Kp2, Kd1, Kd2)")
            super().set_gains(Kp1=Kp1, Kp2=Kp2, Kd1=Kd1, Kd2=Kd2)
        try:
            if self._on:  # new gains on a running loop need their own approval
                self._approval = self._approved(self._gains, self.reference, None)
            self._send_gains()
        except BaseException:
            self._gains = before
            raise

    @_zero_on_error
    def controller_on(self, *, override: str | None = None) -> None:
        """Start the PD law on the rig (:class:`RigFault` while a fault is latched).

        Balancing gains (theta2 from upright, or ``Kp2``/``Kd2`` nonzero) run only with an
        approval record for this student, rate and clamp (:mod:`labkit.rig.approval`),
        unless the lab configuration file turns approval off.

        Parameters
        ----------
        override : str, optional
            A TA's override of the approval: the reason, in words (who and why). It is
            written into the metadata of every recording made with these gains.

        Raises
        ------
        labkit.rig.approval.ApprovalError
            No approval record matches (the message says what to run), or an empty reason.
        RigError
            An open-loop voltage is set: the output is the PD law or that voltage, never
            their sum (call ``set_voltage(0.0)`` first).
        """
        self._live()
        self._check_no_voltage()
        approval = self._approved(self._gains, self.reference, override)
        self._send(lambda s: P.SetController(s, True), "controller on")
        super().controller_on()
        self._approval = approval

    def _approved(self, gains: dict[str, float], reference: str,
                  override: str | None) -> dict[str, str] | None:
        """The approval metadata of a gain set, or raise ApprovalError (nothing sent)."""
        if override is not None and (not isinstance(override, str) or not override.strip()):
            raise approval_mod.ApprovalError(
                "override needs a reason in words, e.g. controller_on(override='TA jsmith: "
                "first test of the new pendulum, hand on the stop'); it is written into the "
                f"recordings' metadata, got {override!r}")
        if self._links == 2:
            return self._double_approved(gains, reference, override)
        if not approval_mod.needs_approval(gains, reference):
            return None
        if not self._lab.approval_required:
            return {"approval": f"not required ({self._lab.source})"}
        rate = float(self._info.loop_rate)
        clamp = self._opts["voltage_clamp"]
        record = approval_mod.find_record(self._student, gains, rate=rate, clamp=clamp,
                                          folder=self._lab.records)
        if record is not None:
            return {"approval": (f"{Path(record['path']).name} (digest "
                                 f"{record['digest'][:16]}, approved by "
                                 f"{record['approved_by']} at {record['approved_at']})")}
        if override is not None:
            return {"approval_override": f"{override.strip()} (by {_user()}, "
                    f"{datetime.now(timezone.utc).isoformat(timespec='seconds')})"}  # noqa: UP017
        raise approval_mod.ApprovalError(
            f"these gains have no approval record: the real rig runs a balancing controller "
            f"only after it passed on your model (handout: show your design to the TA first). "
            f"No record for student {self._student} ({self._student_source}) with "
            + ", ".join(f"{k} = {v:.6g}" for k, v in gains.items())
            + f" at {rate:g} Hz and clamp {clamp:g} V in {self._lab.records}. Run "
            f"labkit.rig.approve(params, gains, rate={rate:g}, clamp={clamp:g}) in the "
            f"notebook, or on a terminal: "
            f"{approval_mod.approve_command(self._student, gains, rate, clamp)}; show the "
            "result to your TA. A TA may override with "
            "rig.controller_on(override='who and why')")

    def _double_approved(self, gains: dict[str, float], reference: str,
                         override: str | None) -> dict[str, str] | None:
        """The two-link rig: its balancing laws have no approval records (labkit.rig.approve
        judges the single pendulum's designs), so they run where the lab requires approval
        only with a TA's override."""
        balancing = reference != "down-down" or any(
            gains[k] != 0.0 for k in ("Kp2", "Kp3", "Kd2", "Kd3"))
        if not balancing:
            return None
        if not self._lab.approval_required:
            return {"approval": f"not required ({self._lab.source})"}
        if override is not None:
            return {"approval_override": f"{override.strip()} (by {_user()}, "
                    f"{datetime.now(timezone.utc).isoformat(timespec='seconds')})"}  # noqa: UP017
        raise approval_mod.ApprovalError(
            f"the double rig's gains have no approval records (labkit.rig.approve judges the "
            f"single pendulum's designs), and this lab requires approval ({self._lab.source}): "
            "show your design to your TA; a TA runs it with rig.controller_on(override='who "
            "and why')")

    @_zero_on_error
    def controller_off(self) -> None:
        """Stop the PD law on the rig."""
        self._send(lambda s: P.SetController(s, False), "controller off")
        super().controller_off()

    @_zero_on_error
    def set_voltage(self, u: float | Callable[[float], float]) -> None:
        """Set the open-loop voltage ``u_ff`` (V), clamped here to the voltage clamp too.

        Parameters
        ----------
        u : float
            Volts. A function of time is not supported over the serial link (the rig holds
            one voltage; send steps from your code between captures instead).

        Raises
        ------
        RigError
            A callable, or a nonzero voltage with the controller on.
        RigFault
            A nonzero voltage while a fault is latched.
        """
        self._live()
        if callable(u):
            raise RigError("set_voltage(u(t)): a function of time is not supported on the "
                           "serial rig; give a constant voltage in V")
        u = validate.real(u, "voltage u", unit="V")
        clamp = self._opts["voltage_clamp"]
        u = min(max(u, -clamp), clamp)  # the host enforces the clamp too
        super().set_voltage(u)
        self._send(lambda s: P.SetVoltage(s, u), f"{u:g} V")

    @_zero_on_error
    def configure(self, **changes: Any) -> None:
        """As :meth:`labkit.rig.Rig.configure`; a new ``theta2_reference`` is sent to the
        rig with the gains. The other items describe the hardware (metadata only).

        A two-link rig takes ``reference`` only (one of :data:`labkit.rig.protocol.
        DOUBLE_REFERENCES`), sent with the gains; the single rig's settings are refused
        unless they say what the double rig is (pendulum attached, no mass, no held arm).
        """
        if self._links == 2:
            self._configure_double(**changes)
            return
        if "reference" in changes:
            raise RigError(f"reference is the double rig's setting; the rig on {self._port} "
                           "has 1 link: configure(theta2_reference='down' or 'up')")
        before = self._config["theta2_reference"]
        ref = changes.get("theta2_reference")
        if self._on and ref is not None and ref != before:  # a new law needs its approval
            self._approval = self._approved(self._gains, ref, None)
        super().configure(**changes)
        if changes.get("r0") is not None:
            self._r0_known = True
        if self._link is not None and self._config["theta2_reference"] != before:
            self._send_gains()

    def _configure_double(self, *, reference: str | None = None, **changes: Any) -> None:
        self._check_open()
        check_double_setup(changes)
        if reference is None:
            return
        reference = to_double_reference(reference, "reference")
        if reference == self._reference:
            return
        if self._on:  # a new law needs its approval
            self._approval = self._approved(self._gains, reference, None)
        before, self._reference = self._reference, reference
        try:
            self._send_gains()
        except BaseException:
            self._reference = before
            raise

    def _experiment(self) -> str:
        if self._links != 2:
            return super()._experiment()
        if self._on:
            return "closed_loop" if self._reference == "up-up" else "free_response"
        return "open_loop" if self._voltage_source != 0.0 else "free_response"

    @_zero_on_error
    def zero_encoders(self, *, arm: bool = True, pendulum: bool = True) -> None:
        """Make the present positions 0 counts (the pendulum must hang at rest).

        Raises
        ------
        RigError
            The controller is on (the rig refuses: the PD law would jump).
        """
        if self._on:
            raise RigError("zero_encoders() with the controller on would make the PD law "
                           "jump; call controller_off() first")
        self._send(lambda s: P.ZeroEncoders(s, bool(arm), bool(pendulum)), "ZERO_ENCODERS")

    @_zero_on_error
    def reset_fault(self) -> None:
        """Clear latched faults whose cause is gone; the controller stays off, ``u_ff = 0``.

        Raises
        ------
        RigFault
            A cause is still present (the message says what to do).
        """
        link = self._live()
        reply = link.request(lambda s: P.ResetFault(s))
        self._on = False
        self._voltage_source = 0.0
        if isinstance(reply, P.Nak) and reply.reason == P.NakReason.FAULT_ACTIVE:
            self._faults = P.Fault(reply.detail)
            raise RigFault(f"the fault {_fault_names(reply.detail)} cannot be cleared yet: "
                           f"{_fault_advice(reply.detail, self)}; then call reset_fault() again",
                           faults=reply.detail)
        _check_reply(reply, "RESET_FAULT")
        self._faults = P.Fault(0)

    @_zero_on_error
    def ping(self) -> float:
        """Round-trip time of one PING to the rig and its ACK, s."""
        link = self._live()
        t0 = time.perf_counter()
        link.request(lambda s: P.Ping(s))
        return time.perf_counter() - t0

    def _output_zero(self) -> None:
        link = self._link
        if link is None or link.closed or link.dead is not None:
            return  # no link: the rig's watchdog zeroes the motor within its timeout
        try:
            link.request(lambda s: P.SetController(s, False), attempts=2)
            link.request(lambda s: P.SetVoltage(s, 0.0), attempts=2)
        except RigError:
            link.emergency_zero()

    def _close_backend(self) -> None:
        self._drop_link()

    # -------------------------------------------------------------------- capture
    def _open_writer(self, path: Path | None, meta: dict[str, Any]) -> RecordingWriter:
        """A new recording file (``meta["file"]`` names it): ``path``, or a timestamped name
        in the ``recordings`` folder (``-2``, ``-3``, ... if taken: never an overwrite)."""
        if path is not None:
            return RecordingWriter(path, {**meta, "file": str(path)})
        folder = self._opts["recordings"]
        folder.mkdir(parents=True, exist_ok=True)
        if folder not in _ANNOUNCED:
            _ANNOUNCED.add(folder)
            print(f"labkit: captures of {self.name} are saved in {folder} (option "
                  "recordings=... chooses another folder)", flush=True)
        stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
        base = f"{stamp}-{meta['experiment']}-trial{int(meta['trial']):03d}"
        for k in range(1, 1000):
            name = base + (f"-{k}" if k > 1 else "") + ".csv"
            try:
                return RecordingWriter(folder / name, {**meta, "file": str(folder / name)})
            except FileExistsError:
                continue
        raise RecordingError(f"{folder}: could not find a free file name for {base}.csv")

    def _capture_meta(self, kind: str, start: Any, notes: str, trial: int) -> dict[str, Any]:
        cfg = self._config
        o = self._opts
        extra: dict[str, Any] = {}
        if o["l1"] is not None:
            extra["l1"] = o["l1"]
        if self._r0_known:
            extra["r0"] = cfg["r0"]
        if start is not None:
            extra["start"] = f"{start!r} (rad, rad/s; set by hand)"
        if self._on and self._approval is not None:
            extra.update(self._approval)
        if self._links == 2:
            return make_meta(
                kind, rate=self._rate, pendulum=True, links=2, source=self._source(),
                controller=self._on, **self._gains, reference=self._reference, rig=self.name,
                trial=trial, student=self._student, notes=notes, device=self._device_text(),
                limits=self._limits_text(), **extra)
        return make_meta(
            kind, rate=self._rate, pendulum=cfg["pendulum"], source=self._source(),
            controller=self._on, **self._gains, theta2_reference=cfg["theta2_reference"],
            m0=cfg["m0"], rig=self.name, trial=trial, student=self._student,
            notes=notes + (" (arm held still)" if cfg["arm_held"] else ""),
            device=self._device_text(), limits=self._limits_text(), **extra,
        )

    def _device_text(self) -> str:
        i = self._info
        links = ", 2 links" if self._links == 2 else ""
        return f"id {i.device_id}, firmware {i.firmware_version}, loop {i.loop_rate} Hz{links}"

    def _limits_text(self) -> str:
        o = self._opts
        return (f"clamp {o['voltage_clamp']:g} V, arm {o['arm_angle_limit']:g} rad, "
                f"{o['arm_speed_limit']:g} rad/s, pendulum {o['pendulum_speed_limit']:g} "
                f"rad/s, watchdog {o['watchdog_timeout']:g} s ({self._lab.source})")

    def _before_capture(self, path: Path | None) -> None:
        self._live()
        latched = int(self._faults) & int(P.LATCHING_FAULTS)
        if latched:  # known before anything streams: refused, no file
            raise RigFault(
                f"capture refused: the rig has the latched fault {_fault_names(latched)} "
                f"(nothing was recorded, no file written). {_fault_advice(latched, self)}, "
                "then call rig.reset_fault()", faults=latched)

    @_zero_on_error
    def capture(self, duration: float, *, start: Any = None, experiment: str | None = None,
                notes: str = "", path: str | os.PathLike | None = None) -> Recording:
        """Record the rig for ``duration`` seconds, writing the file as samples arrive.

        :meth:`labkit.rig.Rig.capture` (one capture at a time, metadata checked first), with
        these differences:

        Parameters
        ----------
        duration : float
            Seconds; a whole number of samples at :attr:`rate`. The recording has
            ``duration * rate + 1`` rows (t = 0 to duration) unless frames were lost.
        start : optional
            What the hand did before the capture (e.g. ``0.785``: the arm held at 45 deg and
            released at t = 0); recorded in ``meta["start"]`` only. With the emulator,
            ``hold THETA1 [THETA2]`` on its input does it (released when the capture starts).
        experiment : str, optional
            ``meta["experiment"]``; default inferred as for the simulated rig.
        notes : str, optional
            Free text for ``meta["notes"]``.
        path : str or path-like, optional
            The file to write (must not exist). Default: a new timestamped file in the
            ``recordings`` folder (see the module docstring), named once when first used.

        Returns
        -------
        Recording
            Equal to ``load_recording(rec.meta["file"])``, the file written.
            ``meta["frames_lost"]`` and ``meta["gaps"]`` report lost samples (rows missing,
            not interpolated).

        Raises
        ------
        RigFault
            The rig tripped: ``.recording`` and ``.path`` hold the samples up to the trip
            (marked incomplete). A fault latched before the capture: refused, no file.
        RigDisconnected
            The link was lost: ``.path``, ``.rows`` and ``.recording`` hold what was saved.
        """
        return super().capture(duration, start=start, experiment=experiment, notes=notes,
                               path=path)

    def _record(self, steps: int, start: Any, meta: dict[str, Any],
                path: Path | None) -> Recording:
        link = self._live()
        writer = _LazyWriter(lambda: self._open_writer(path, meta))
        try:
            return self._stream(link, writer, steps)
        except RigDisconnected as exc:
            writer.abort()
            recording = _load_partial(writer.path) if writer.path is not None else None
            raise link.disconnected(
                path=writer.path, rows=writer.rows, recording=recording,
                during=f"{writer.rows / self._rate:.2f} s into a {steps / self._rate:g} s "
                       "capture",
            ) from exc
        except RigFault as exc:
            if not writer.closed:  # refused at START_STREAM, or the stream stopped
                _discard_if_empty(writer)
                if writer.rows and exc.path is None:
                    exc.path, exc.recording = writer.path, _load_partial(writer.path)
                    exc.args = (f"{exc.args[0]}. The {writer.rows} samples received are "
                                f"saved in {writer.path} (marked incomplete)",)
            raise
        except BaseException as exc:
            _discard_if_empty(writer)
            if hasattr(exc, "add_note") and writer.rows:
                exc.add_note(f"labkit: the {writer.rows} samples recorded so far are saved in "
                             f"{writer.path} (marked incomplete)")
                if getattr(exc, "path", None) is None:
                    try:
                        exc.path = writer.path  # Rig.capture: this trial number is used
                    except AttributeError:
                        pass
            raise

    def _start_stream(self, link: _Link, dec: int) -> None:
        """START_STREAM with nothing of an earlier stream left in the buffer.

        START_STREAM restarts the rig's sample numbers (PROTOCOL.md section 6): when its ACK
        is lost the rig may already be streaming, and a resent START_STREAM would splice two
        streams. So every retry first stops the stream (STOP_STREAM's ACK comes after the
        last SAMPLE) and empties the buffer.
        """
        for _ in range(COMMAND_ATTEMPTS):
            link.request(lambda s: P.StopStream(s))
            link.buffer.clear()
            reply = link.request_once(lambda s: P.StartStream(s, dec))
            if reply is not None:
                _check_reply(reply, "START_STREAM")
                return
        link._die(f"no reply to START_STREAM after {COMMAND_ATTEMPTS} attempts")
        raise link.disconnected()

    def _stream(self, link: _Link, writer: _LazyWriter, steps: int) -> Recording:
        dec = self._opts["decimation"]
        errors0 = link.decoder.errors
        dropped0 = link.buffer.dropped
        self._start_stream(link, dec)
        state = _StreamState(steps=steps, period_us=1e6 * dec / self._info.loop_rate)
        pendulum = self._config["pendulum"]
        limits = self._opts
        last_data = time.monotonic()
        # a fallback only: the capture ends when a sample numbered >= steps arrives (also
        # one past the end, if the last ones were lost), or on silence (LINK_TIMEOUT)
        deadline = last_data + 2.0 * steps / self._rate + 2.0
        prev = last_data
        try:
            while True:
                time.sleep(_DRAIN_INTERVAL)
                batch = link.buffer.take()
                if link.dead is not None:
                    self._write_rows(writer, state, batch, pendulum, limits, check=False)
                    raise link.disconnected()
                now = time.monotonic()
                if now - prev > 10 * _DRAIN_INTERVAL:  # this loop itself stalled: judge
                    last_data = max(last_data, now - _DRAIN_INTERVAL)  # silence from now
                    deadline = max(deadline, now + 2.0)
                prev = now
                if not len(batch):
                    if now - last_data > LINK_TIMEOUT:
                        self._stream_stopped(link, now - last_data)
                    if now > deadline:
                        break  # the last samples were lost on the wire
                    continue
                last_data = now
                newest = int(batch["seq"].max())
                trip = self._write_rows(writer, state, batch, pendulum, limits, check=True)
                if trip is not None:
                    return self._tripped(link, writer, state, trip)
                if newest >= steps:
                    break
        finally:
            if link.dead is None and not link.closed:
                try:
                    link.request(lambda s: P.StopStream(s))
                except RigError:
                    pass
        state.finish()
        lost = state.lost
        changes: dict[str, Any] = {}
        if lost:
            changes["frames_lost"] = lost
            changes["gaps"] = state.gaps_text()
        errors = link.decoder.errors - errors0
        if errors or link.buffer.dropped - dropped0:
            changes["link_errors"] = (f"{errors} corrupt frames dropped, "
                                      f"{link.buffer.dropped - dropped0} samples dropped by "
                                      "the host buffer")
        if changes:
            writer.update_meta(**changes)
        file = writer.close()
        return load_recording(file)

    def _stream_stopped(self, link: _Link, silence: float) -> None:
        """No samples for LINK_TIMEOUT: a lost link, or a rig that stopped its stream."""
        reply = None
        if link.dead is None:
            try:
                reply = link.request_once(lambda s: P.Ping(s)) or link.request_once(
                    lambda s: P.Ping(s))
            except RigDisconnected:
                reply = None
        if reply is None:
            link._die(f"no samples for {silence:.1f} s during a capture")
            raise link.disconnected()
        self._on = False
        self._voltage_source = 0.0
        raise RigFault(
            f"the rig answers but stopped sending samples {silence:.1f} s ago: its watchdog "
            f"stops the stream and the motor when it hears nothing from the host for "
            f"{self._opts['watchdog_timeout']:g} s (this Python process was too busy or "
            "stalled). The controller is off; call rig.reset_fault() (it clears a latched "
            "WATCHDOG) and capture again", faults=P.Fault(0))

    def _write_rows(self, writer: _LazyWriter, state: _StreamState, batch: np.ndarray,
                    pendulum: bool, limits: dict[str, Any], *, check: bool) -> str | None:
        """Convert, check and append a batch; return a trip description or None."""
        batch = state.accept(batch)
        if not len(batch):
            return None
        theta1 = batch["arm_counts"] * self._arm_step
        theta2 = batch["pendulum_counts"] * self._pend_step
        w1 = batch["arm_velocity"].astype(np.float64)
        w2 = batch["pendulum_velocity"].astype(np.float64)
        double = self._links == 2
        if double:  # the second link: theta3 relative to the first
            theta3 = batch["link2_counts"] * self._link2_step
            w3 = batch["link2_velocity"].astype(np.float64)
            # the pendulum speed limit watches both links: the faster one stands for them
            w_links = np.where(np.abs(w3) > np.abs(w2), w3, w2)
        else:
            w_links = w2
        u = batch["voltage"].astype(np.float64)
        faults = batch["faults"].astype(np.int64)
        t = state.times(batch)
        trip_at = None
        trip = None
        if check:
            latched = (faults & int(P.LATCHING_FAULTS)) != 0
            host = _host_violations(theta1, w1, w_links, u, faults, limits, self._arm_step)
            bad = latched | (host != "")
            if bad.any():
                trip_at = int(np.argmax(bad))
                if latched[trip_at]:
                    flags = int(faults[trip_at]) & int(P.LATCHING_FAULTS)
                    self._faults = P.Fault(flags)
                    trip = f"rig:{flags}"
                    if trip_at == 0 and writer.rows == 0:
                        # latched before this capture's first sample: refused, no file
                        state.trip_time = float(t[0])
                        state.trip_values = (float(theta1[0]), float(w1[0]),
                                             float(w_links[0]), float(u[0]))
                        return f"refused:{flags}"
                else:
                    trip = f"host:{host[trip_at]}"
                state.trip_time = float(t[trip_at])
                state.trip_values = (float(theta1[trip_at]), float(w1[trip_at]),
                                     float(w_links[trip_at]), float(u[trip_at]))
        n = len(batch) if trip_at is None else trip_at + 1
        if double:
            rows = np.column_stack([t, theta1, theta2, theta3, w1, w2, w3, u])[:n]
        elif pendulum:
            rows = np.column_stack([t, theta1, theta2, w1, w2, u])[:n]
        else:
            rows = np.column_stack([t, theta1, w1, u])[:n]
        writer.extend(rows)
        state.last_seq = int(batch["seq"][n - 1])
        return trip

    def _tripped(self, link: _Link, writer: _LazyWriter, state: _StreamState,
                 trip: str) -> Recording:
        source, what = trip.split(":", 1)
        if source == "refused":
            self.stop()
            flags = int(what)
            raise RigFault(
                f"capture refused: the rig has the latched fault {_fault_names(flags)} from "
                f"before this capture (nothing was recorded, no file written). "
                f"{_fault_advice(flags, self)}, then call rig.reset_fault()", faults=flags)
        if source == "host":  # the firmware did not act: stop the rig from here
            link.emergency_zero()
            self._on = False
            self._voltage_source = 0.0
        self.stop()
        th1, w1, w2, u = state.trip_values
        at = f"t = {state.trip_time:.3f} s"
        rate_name = "theta2_dot" if self._links != 2 else "the faster link's rate"
        state_text = (f"theta1 = {th1:.3f} rad, theta1_dot = {w1:.2f} rad/s, {rate_name} = "
                      f"{w2:.2f} rad/s, u = {u:.3f} V")
        if source == "rig":
            flags = int(what)
            fault_text = _fault_names(flags)
            advice = _fault_advice(flags, self)
            message = (f"the rig tripped {fault_text} at {at} ({state_text}): motor at 0 V, "
                       f"controller off. {advice[0].upper() + advice[1:]}, then call "
                       "rig.reset_fault()")
            changes = {"faults": fault_text}
        else:
            flags = 0
            message = (f"host-side trip at {at}: {what} ({state_text}), but the rig did not "
                       "trip: its firmware does not enforce the limits. The host switched the "
                       "controller off and sent 0 V; fix the firmware before going on")
            changes = {"faults": f"host trip: {what}"}
        if writer.rows == 0:  # pragma: no cover - the trip sample itself is always written
            _discard_if_empty(writer)
            raise RigFault(message + " (nothing was recorded)", faults=flags,
                           host_trip=what if source == "host" else None)
        if writer.rows == 1:  # kept, but one row is not a loadable Recording
            writer.abort()
            raise RigFault(f"{message}. The 1 sample recorded (the trip) is saved in "
                           f"{writer.path} (marked incomplete; too short to load as a "
                           "recording)", faults=flags,
                           host_trip=what if source == "host" else None, path=writer.path)
        state.finish(tripped=True)
        if state.lost:
            changes.update(frames_lost=state.lost, gaps=state.gaps_text())
        writer.update_meta(incomplete=True, **changes)
        file = writer.close()
        recording = load_recording(file)
        raise RigFault(f"{message}. The {writer.rows} samples up to the trip are saved in "
                       f"{file} (marked incomplete)", faults=flags,
                       host_trip=what if source == "host" else None, path=file,
                       recording=recording)


def _host_violations(theta1, w1, w2, u, faults, limits, step) -> np.ndarray:
    """Per sample: what exceeds a limit without the rig having tripped for it ("" if fine).
    ``w2``: the pendulum's rate (a two-link rig: the faster link's)."""
    out = np.full(len(theta1), "", dtype=object)
    checks = (
        (np.abs(theta1) > limits["arm_angle_limit"] + step, P.Fault.ARM_ANGLE,
         f"|theta1| beyond the arm angle limit {limits['arm_angle_limit']:g} rad"),
        (np.abs(w1) > limits["arm_speed_limit"] * _SPEED_TOLERANCE, P.Fault.ARM_SPEED,
         f"|theta1_dot| beyond the arm speed limit {limits['arm_speed_limit']:g} rad/s"),
        (np.abs(w2) > limits["pendulum_speed_limit"] * _SPEED_TOLERANCE, P.Fault.PENDULUM_SPEED,
         f"|theta2_dot| beyond the pendulum speed limit {limits['pendulum_speed_limit']:g} "
         "rad/s"),
        (np.abs(u) > limits["voltage_clamp"] + _VOLT_TOLERANCE, 0,
         f"|u| beyond the voltage clamp {limits['voltage_clamp']:g} V"),
    )
    for bad, flag, text in checks:
        bad = bad & ((faults & int(flag)) == 0) if flag else bad
        out[bad & (out == "")] = text
    return out


class _StreamState:
    """Sequence numbers, gaps and the time base of one capture's stream."""

    def __init__(self, *, steps: int, period_us: float) -> None:
        self.steps = steps
        self.period_us = period_us
        self.last_seq = -1
        self.received = 0
        self.gaps: list[tuple[int, int]] = []  # (first missing seq, how many)
        self.lost = 0
        self.ignored = 0
        self._t_prev_raw: int | None = None
        self._t_abs = 0
        self._t_ref = 0.0
        self.trip_time = math.nan
        self.trip_values = (math.nan,) * 4

    def accept(self, batch: np.ndarray) -> np.ndarray:
        """Rows in order with new sequence numbers up to ``steps``; count the gaps."""
        seq = batch["seq"].astype(np.int64)
        keep = seq <= self.steps
        prev = np.concatenate([[self.last_seq], seq[:-1]])
        keep &= seq > np.maximum.accumulate(prev)  # never a repeated or older sample
        self.ignored += int((~keep & (seq <= self.steps)).sum())
        batch = batch[keep]
        if not len(batch):
            return batch
        seq = batch["seq"].astype(np.int64)
        jumps = np.diff(np.concatenate([[self.last_seq if self.received else -1], seq]))
        for i in np.flatnonzero(jumps > 1):
            self.gaps.append((int(seq[i] - jumps[i] + 1), int(jumps[i] - 1)))
            self.lost += int(jumps[i] - 1)
        self.received += len(batch)
        return batch

    def times(self, batch: np.ndarray) -> np.ndarray:
        """Time since seq 0 on the rig's clock (t_us unwrapped), s."""
        raw = batch["t_us"].astype(np.int64)
        if self._t_prev_raw is None:
            self._t_prev_raw = int(raw[0])
            self._t_abs = int(raw[0])
            self._t_ref = raw[0] - batch["seq"][0] * self.period_us
        steps = np.diff(np.concatenate([[self._t_prev_raw], raw])) % (1 << 32)
        absolute = self._t_abs + np.cumsum(steps)
        self._t_prev_raw = int(raw[-1])
        self._t_abs = int(absolute[-1])
        return (absolute - self._t_ref) / 1e6

    def finish(self, *, tripped: bool = False) -> None:
        """Count the samples missing at the end (unless the capture stopped at a trip)."""
        if not tripped and self.last_seq < self.steps:
            missing = self.steps - self.last_seq
            self.gaps.append((self.last_seq + 1, missing))
            self.lost += missing
            self.last_seq = self.steps

    def gaps_text(self, limit: int = 20) -> str:
        """``"N gaps: seq 120 (2 lost, t = 0.120 s), ..."``."""
        parts = [f"seq {s} ({n} lost, t = {s * self.period_us / 1e6:.3f} s)"
                 for s, n in self.gaps[:limit]]
        more = f", ... {len(self.gaps) - limit} more" if len(self.gaps) > limit else ""
        return f"{len(self.gaps)} gap(s): " + ", ".join(parts) + more


class _LazyWriter:
    """A :class:`RecordingWriter` opened with the first sample written: a capture that is
    refused before its first sample (a latched fault) leaves no file behind."""

    def __init__(self, open_writer: Callable[[], RecordingWriter]) -> None:
        self._open = open_writer
        self.writer: RecordingWriter | None = None

    @property
    def rows(self) -> int:
        return 0 if self.writer is None else self.writer.rows

    @property
    def path(self) -> Path | None:
        return None if self.writer is None else self.writer.path

    @property
    def closed(self) -> bool:
        return self.writer is None or self.writer.closed

    def extend(self, rows: np.ndarray) -> None:
        if self.writer is None:
            self.writer = self._open()
        self.writer.extend(rows)

    def update_meta(self, **changes: Any) -> None:
        if self.writer is None:
            self.writer = self._open()
        self.writer.update_meta(**changes)

    def abort(self) -> None:
        if self.writer is not None and not self.writer.closed:
            self.writer.abort()

    def close(self) -> Path:
        if self.writer is None:
            self.writer = self._open()
        return self.writer.close()


def _discard_if_empty(writer: _LazyWriter) -> None:
    """Abort the writer; delete its file if it holds no sample (only the header)."""
    if writer.writer is None:
        return
    if not writer.closed:
        writer.abort()
    if writer.rows == 0:
        writer.path.unlink(missing_ok=True)


def _load_partial(path: Path) -> Recording | None:
    try:
        return load_recording(path, allow_incomplete=True)
    except (RecordingError, OSError):
        return None  # fewer than 2 rows


def open_serial_rig(resource: str, **options: Any) -> SerialRig:
    """Open the real rig on a serial port (the back end of ``open_rig("serial://PORT")``).

    Parameters
    ----------
    resource : str
        The port: ``"/dev/ttyACM0"`` (from ``serial:///dev/ttyACM0``), ``"COM3"``.
    **options
        See :data:`SERIAL_OPTIONS` (``voltage_clamp``, limits, ``watchdog_timeout``,
        ``decimation``, ``recordings``, ``l1``, set-up options).

    Returns
    -------
    SerialRig

    Raises
    ------
    PortBusy
        Another process (another kernel) holds the port; the message names it.
    RigError
        The port cannot be opened, or no valid HELLO_REPLY within 3 s.
    ValueError
        A bad option (named), or a clamp above the rig's ``max_voltage``.
    """
    if not isinstance(resource, str) or not resource.strip():
        raise ValueError("serial:// needs a port, e.g. serial:///dev/ttyACM0 or serial://COM3")
    return SerialRig(resource, **options)

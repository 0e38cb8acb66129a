"""Firmware emulator: a rig on a pseudo-terminal, speaking labkit/rig/PROTOCOL.md.

Run ``python -m labkit.rig.emulator`` and it prints the device path (e.g. ``/dev/pts/5``)
as its first line, then serves until stopped (Ctrl-C, SIGTERM or ``quit`` on its input).
Open it like real hardware::

    $ python -m labkit.rig.emulator --student jdoe
    /dev/pts/5

    >>> rig = open_rig("serial:///dev/pts/5")              # doctest: +SKIP

It is what the tests use and what a student without hardware uses to exercise the serial
code path. Inside it is the simulated rig's physics (:func:`labkit.rig.sim.true_plant` with
the per-student hidden parameters of :func:`labkit.rig.sim.rig_truth`, integrated by
:func:`labkit.simulate.simulate_plant`) and a firmware (:class:`Firmware`) that does what
PROTOCOL.md asks of a device: quantized encoders with seeded jitter, the same filtered
velocities and loop delay as the simulated rig (``wc s / (s + wc)``, Tustin), the PD law of
handout eq. (17), the voltage clamp, latching arm-angle and speed trips, the 200 ms
watchdog, and sample streaming. The loop runs in real time, paced by a monotonic clock at
``--rate`` Hz (default 1000); the device clock ``t_us`` counts loop ticks.

The hand (emulator input)
-------------------------
On the real rig a student moves the arm by hand. The emulator reads one command per line
on its standard input (type them in its terminal, or write them from a test):

``hold THETA1 [THETA2 [THETA3]]``
    The hand holds the arm at ``THETA1`` and the pendulum at ``THETA2`` (rad; theta2 from
    hanging, default 0; ``THETA3``, the second link relative to the first, with ``--links
    2``), still. It lets go at the next START_STREAM (the start of the next
    capture), like a student releasing the arm when the recording starts.
``release``
    Let go now.
``kick W1 [W2 [W3]]``
    Flick the arm (and the pendulum's links): add ``W1`` (``W2``, ``W3``) rad/s to their
    velocities now.
``estop on|off``
    Press or release the emergency stop (fault ESTOP).
``status``
    Print one JSON line on standard output: device time, state, output, faults, counters.
``quit``
    Stop serving.

Options mirror the simulated rig's (:data:`labkit.rig.sim.SIM_OPTIONS`: ``--student``,
``--seed``, ``--rate``, ``--counts-per-rev``, ``--noise``, ``--velocity-filter``,
``--delay``, ``--u-max`` (the rig's ``max_voltage``), ``--pendulum``, ``--m0``, ``--r0``,
``--arm-held``, ``--links``), plus ``--start THETA1[,THETA2[,THETA3]]`` (held there until
the first capture) and
fault injection on the wire: ``--corrupt-rate P`` flips one bit in a fraction ``P`` of the
frames, ``--drop-rate P`` drops one byte from a fraction ``P`` of the frames (both
directions; a dropped delimiter merges two frames, so both are lost), seeded by
``--fault-seed``. ``--disable-safety`` turns the device's clamp and trips off (a broken
firmware, to test that the host's own checks catch it); the watchdog stays on.
``--protocol-version 1`` makes it a firmware of protocol version 1 for tests of the host's
version check (it answers HELLO and refuses everything else).

The double pendulum (``--links 2``)
-----------------------------------
``python -m labkit.rig.emulator --links 2 --student jdoe`` is the double rig of
``open_rig("sim://?links=2&student=jdoe")`` on a pseudo-terminal: the same hidden truth and
true plant (:mod:`labkit.systems.double_rig`), the firmware's loop over three angles, the
six-state law of SET_DOUBLE_GAINS on the device, DOUBLE_SAMPLE frames, and the same clamp,
trips (the pendulum speed limit on both links) and watchdog. It says ``links = 2`` in
CAPABILITIES, and ``open_rig("serial://<its path>")`` captures double recordings. The
single rig's set-up options (``--pendulum``, ``--m0``, ``--r0``, ``--arm-held``) are refused
with it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import queue
import signal
import struct
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from . import computer, spec
from . import protocol as P
from .sim import SIM_OPTIONS, parse_options, rig_truth, true_plant

__all__ = [
    "DEFAULT_LIMITS",
    "FIRMWARE_VERSION",
    "Firmware",
    "Emulator",
    "main",
]

#: Firmware build number the emulator reports in HELLO_REPLY.
FIRMWARE_VERSION = 1

#: The firmware's safe default limits (PROTOCOL.md section 7), from the protocol module.
DEFAULT_LIMITS = P.DEFAULT_LIMITS

_TWO_PI = 2.0 * math.pi
_HOST_COMMANDS = frozenset(t for t in P.MsgType if not t & 0x80)
_PAYLOAD_SIZE = {
    t: struct.calcsize("<" + "".join(f.code for f in P.MESSAGE_TYPES[t].FIELDS))
    for t in P.MsgType
}


def _cause_text(flags: int) -> str:
    names = [f.name for f in P.Fault if flags & f]
    return "|".join(names) if names else "none"


class Firmware:
    """The device side of PROTOCOL.md as plain logic: no port, no clock, no physics.

    :meth:`receive` takes bytes from the host and returns the encoded replies;
    :meth:`tick` runs one control-loop tick (PROTOCOL.md section 8) on the true state of
    the plant and returns the voltage to apply and the encoded SAMPLE frame (or None).
    The device time is given by the caller (microseconds), so a test can drive it.

    Parameters
    ----------
    rate : int
        Loop rate, Hz (1 to 65535).
    counts_per_rev : int
        Encoder counts per revolution (both encoders).
    max_voltage : float
        Hardware voltage limit, V (the amplifier's saturation); the clamp may go up to it.
    velocity_cutoff : float
        Cut-off ``wc`` of the velocity filter ``wc s / (s + wc)``, rad/s (Tustin, as in the
        simulated rig's loop).
    delay : int
        Loop delay in ticks: the voltage computed in a tick is applied ``delay`` ticks
        later (as in the simulated rig); a fault zeroes the output at once.
    noise : float
        Encoder jitter before quantization, standard deviation in counts.
    seed : int or sequence of int
        Seed of the jitter (``numpy.random.default_rng``).
    pendulum : bool
        Pendulum attached (otherwise its encoder reads 0).
    device_id : int
        Reported in HELLO_REPLY.
    safety : bool
        False disables the clamp and the trips (a broken firmware, for tests of the host's
        checks); the watchdog stays on.
    log : callable, optional
        ``log(text)`` for events (session start, watchdog, trips, resets).
    links : {1, 2}
        Links of the pendulum: 1, the handout's rig (SET_GAINS, SAMPLE), or 2, the double
        pendulum of handout section 4 (SET_DOUBLE_GAINS, DOUBLE_SAMPLE; a third encoder,
        ``theta3`` the second link relative to the first, with the same counts per
        revolution; the pendulum speed trip watches both links' rates). Said in
        CAPABILITIES.
    protocol_version : int
        The version this firmware speaks (default :data:`labkit.rig.protocol.
        PROTOCOL_VERSION`). An older one is a firmware of that version for tests of the
        host's version check: it answers HELLO with it and NAKs every other frame (VERSION).
    """

    def __init__(self, *, rate: int, counts_per_rev: int = spec.COUNTS_PER_REV,
                 max_voltage: float = spec.AMPLIFIER_LIMIT,
                 velocity_cutoff: float = spec.VELOCITY_CUTOFF, delay: int = spec.LOOP_DELAY,
                 noise: float = spec.ENCODER_NOISE,
                 seed: int | Sequence[int] = 0, pendulum: bool = True, device_id: int = 1,
                 safety: bool = True, log: Callable[[str], None] | None = None,
                 links: int = 1, protocol_version: int = P.PROTOCOL_VERSION) -> None:
        if links not in (1, 2) or isinstance(links, bool):
            raise ValueError(f"links must be 1 (the handout's rig) or 2 (the double pendulum), "
                             f"got {links!r}")
        if (isinstance(protocol_version, bool) or not isinstance(protocol_version, int)
                or not 1 <= protocol_version <= P.PROTOCOL_VERSION):
            raise ValueError(f"protocol_version must be a whole number from 1 to "
                             f"{P.PROTOCOL_VERSION}, got {protocol_version!r}")
        if isinstance(rate, bool) or int(rate) != rate or not 1 <= rate <= 65535:
            raise ValueError(f"rate must be a whole number of Hz from 1 to 65535 (it is sent "
                             f"as HELLO_REPLY.loop_rate, u16), got {rate!r}")
        if not 0 < max_voltage <= 65.535:
            raise ValueError(f"max_voltage must be > 0 and <= 65.535 V (u16 mV), got "
                             f"{max_voltage!r}")
        self.rate = int(rate)
        self.counts_per_rev = int(counts_per_rev)
        self.max_voltage = float(max_voltage)
        self.velocity_cutoff = float(velocity_cutoff)
        self.delay = int(delay)
        self.noise = float(noise)
        self.pendulum = bool(pendulum)
        self.device_id = int(device_id)
        self.safety = bool(safety)
        self.links = int(links)
        self.protocol_version = protocol_version
        self._n = self.links + 1  # angles: the arm and each link
        self._log = log if log is not None else (lambda text: None)
        self._rng = np.random.default_rng(seed)
        self._noise_block = np.empty((0, self._n))
        self._noise_i = 0
        self._step = _TWO_PI / self.counts_per_rev
        # Tustin discretization of wc s / (s + wc): the simulated rig's loop, labkit.rig.sim
        self._coef = computer.velocity_filter_coefficients(self.velocity_cutoff, self.rate)
        self._rx = b""
        self._rx_discard = False
        # state kept across sessions: latched faults, encoder zero, filters
        self.faults = 0
        self.estop = False
        self._zero = [0] * self._n
        self._raw = [0] * self._n
        self._settle = True  # next tick initializes the velocity filters (no spike)
        # the rig computer's loop state (labkit.rig.computer): angles, rates, delay line
        self._loop = computer.settled((0.0,) * self._n, 0.0, self.delay)
        self.applied = 0.0
        self.now_us = 0
        self.last_rx_us = 0
        self._wd_expired = True  # no host yet: the watchdog has nothing to guard
        self.watchdog_expired_us: int | None = None  # device time of the last expiry
        self.counters = {"rx_frames": 0, "rx_dropped": 0, "naks": 0, "samples": 0,
                         "watchdog_expiries": 0, "trips": 0, "sessions": 0,
                         "max_rx_gap_us": 0}
        self.on_stream_start: Callable[[], None] | None = None
        self._idle()

    # ----------------------------------------------------------------- session state
    def _idle(self) -> None:
        """PROTOCOL.md section 7 step 3: stream stopped, output off, defaults restored."""
        self.streaming = False
        self.decimation = 1
        self.stream_seq = 0
        self._stream_tick = 0
        self.controller = False
        self.u_ff = 0.0
        self.gains = (0.0,) * (2 * self._n)
        self.reference = "down" if self.links == 1 else "down-down"
        self._refs = self._references(self.reference)
        self.clamp = min(P.DEFAULT_VOLTAGE_CLAMP, self.max_voltage)
        self.limits = dict(DEFAULT_LIMITS)
        self.watchdog_timeout = P.DEFAULT_WATCHDOG_TIMEOUT

    def _references(self, reference: str) -> tuple[float | None, ...]:
        """The per-angle references of the law (labkit.rig.computer.pd_law)."""
        if self.links == 1:
            return computer.references(reference)
        from ..systems import double_rig  # the double rig's law, one definition

        return double_rig.references(reference)

    def _output_enabled(self) -> bool:
        return self.controller or self.u_ff != 0.0

    def _zero_output(self) -> None:
        self.controller = False
        self.u_ff = 0.0
        self._loop = self._loop._replace(pending=(0.0,) * self.delay)

    def settle(self) -> None:
        """The rig was moved while nobody watched (the hand): restart the velocity filters
        at the next reading instead of seeing a jump."""
        self._settle = True

    @property
    def angles(self) -> tuple[float, ...]:
        """Last measured theta1, theta2 (and theta3 with two links), rad, from the encoder
        zero."""
        return tuple(self._step * (raw - zero) for raw, zero in zip(self._raw, self._zero,
                                                                     strict=True))

    def status(self) -> dict[str, Any]:
        """What the firmware knows now (for the emulator's ``status`` command)."""
        angles = self.angles
        measured = {}
        for i, angle in enumerate(angles):
            measured[f"theta{i + 1}"] = angle
        for i, rate in enumerate(self._loop.rates):
            measured[f"theta{i + 1}_dot"] = rate
        return {
            "t_us": self.now_us, "links": self.links, **measured,
            "voltage": self.applied, "controller": self.controller,
            "u_ff": self.u_ff, "gains": list(self.gains), "reference": self.reference,
            "clamp": self.clamp, **self.limits, "watchdog_timeout": self.watchdog_timeout,
            "streaming": self.streaming, "faults": int(self.faults),
            "fault_names": _cause_text(self.faults), "estop": self.estop,
            "last_rx_us": self.last_rx_us, "watchdog_expired_us": self.watchdog_expired_us,
            **self.counters,
        }

    # ---------------------------------------------------------------------- receive
    def receive(self, data: bytes, *, arrived_us: int | None = None) -> list[bytes]:
        """Handle bytes from the host at the present device time; return the reply frames.

        ``arrived_us`` is the device time the bytes arrived, if later than the present tick's
        (the emulator catching up after its own process was starved: a microcontroller would
        have seen them then); the watchdog counts from it.

        Frames are split at 0x00; a piece longer than the longest valid frame is dropped
        (and the rest of it up to the next 0x00), as are pieces with bad COBS or CRC, with
        no reply (PROTOCOL.md sections 2 and 6).
        """
        self._arrived_us = self.now_us if arrived_us is None else max(self.now_us, arrived_us)
        out = []
        parts = data.split(b"\x00")
        tail = parts.pop()
        for k, part in enumerate(parts):
            if k == 0:
                if self._rx_discard:
                    self._rx_discard = False
                    self._rx = b""
                    continue
                part = self._rx + part
                self._rx = b""
            if part:
                reply = self._handle(part)
                if reply is not None:
                    out.append(P.encode(reply))
        if parts:
            self._rx = tail
        elif not self._rx_discard:
            self._rx += tail
        if len(self._rx) > P.MAX_WIRE_LEN:
            self.counters["rx_dropped"] += 1
            self._rx = b""
            self._rx_discard = True
        return out

    def _nak(self, seq: int, command: int, reason: P.NakReason, detail: int = 0) -> P.Nak:
        self.counters["naks"] += 1
        return P.Nak(seq & 0xFFFF, command, reason, detail)

    def _handle(self, piece: bytes) -> P.Message | None:
        if len(piece) > P.MAX_WIRE_LEN:
            self.counters["rx_dropped"] += 1
            return None
        try:
            body = P.cobs_decode(piece)
        except P.MalformedFrameError:
            self.counters["rx_dropped"] += 1
            return None
        if len(body) < 4 or P.crc16(body[:-2]) != body[-2] | (body[-1] << 8):
            self.counters["rx_dropped"] += 1
            return None
        version, type_code, payload = body[0], body[1], body[2:-2]
        seq = payload[0] | (payload[1] << 8) if len(payload) >= 2 else 0
        if type_code == P.MsgType.HELLO and len(payload) == _PAYLOAD_SIZE[P.MsgType.HELLO]:
            self._fed()
            return self._hello(seq)  # any version: HELLO and HELLO_REPLY are frozen
        if version != self.protocol_version or version != P.PROTOCOL_VERSION:
            self.counters["rx_dropped"] += 1
            return self._nak(seq, type_code, P.NakReason.VERSION, self.protocol_version)
        self._fed()
        if type_code not in _HOST_COMMANDS:
            return self._nak(seq, type_code, P.NakReason.UNKNOWN_TYPE, type_code)
        if len(payload) != _PAYLOAD_SIZE[type_code]:
            return self._nak(seq, type_code, P.NakReason.BAD_LENGTH, len(payload))
        cls = P.MESSAGE_TYPES[P.MsgType(type_code)]
        try:
            msg = P.decode_body(body)
        except P.MalformedFrameError:  # an enumerated byte out of range: name its field
            raw = struct.unpack("<" + "".join(f.code for f in cls.FIELDS), payload)
            index = next(i for i, (f, r) in enumerate(zip(cls.FIELDS, raw, strict=True))
                         if f.kind in ("bool", "ref", "ref2")
                         and r > (3 if f.kind == "ref2" else 1))
            return self._nak(seq, type_code, P.NakReason.BAD_VALUE, index)
        self.counters["rx_frames"] += 1
        return self._command(msg)

    def _fed(self) -> None:
        at = getattr(self, "_arrived_us", self.now_us)
        if not self._wd_expired:  # the longest silence of the host the watchdog watched
            gap = at - self.last_rx_us
            if gap > self.counters["max_rx_gap_us"]:
                self.counters["max_rx_gap_us"] = gap
        self.last_rx_us = max(self.last_rx_us, at)
        self._wd_expired = False

    def _hello(self, seq: int) -> P.HelloReply:
        self.counters["rx_frames"] += 1
        self.counters["sessions"] += 1
        self.counters["max_rx_gap_us"] = 0
        self._idle()
        self._loop = self._loop._replace(pending=(0.0,) * self.delay)
        self._log(f"session {self.counters['sessions']}: HELLO (latched faults: "
                  f"{_cause_text(self.faults)})")
        return P.HelloReply(seq, FIRMWARE_VERSION, self.device_id, self.rate,
                            self.counts_per_rev, self.counts_per_rev, self.max_voltage,
                            self.velocity_cutoff, protocol_version=self.protocol_version)

    def _command(self, msg: P.Message) -> P.Message:
        t = msg.TYPE
        ack = P.Ack(msg.seq, t)
        latched = self.faults & P.LATCHING_FAULTS
        if isinstance(msg, P.Ping | P.StopStream):
            if isinstance(msg, P.StopStream):
                self.streaming = False
            return ack
        if isinstance(msg, P.GetCapabilities):
            return P.Capabilities(msg.seq, self.links,
                                  self.counts_per_rev if self.links == 2 else 0)
        if isinstance(msg, P.SetGains | P.SetDoubleGains):
            if (self.links == 2) != isinstance(msg, P.SetDoubleGains):
                return self._nak(msg.seq, t, P.NakReason.LINKS, self.links)
            if isinstance(msg, P.SetGains):
                gains = (msg.kp1, msg.kp2, msg.kd1, msg.kd2)
                reference = msg.theta2_reference
            else:
                gains = (msg.kp1, msg.kp2, msg.kp3, msg.kd1, msg.kd2, msg.kd3)
                reference = msg.reference
            for i, g in enumerate(gains):
                if not math.isfinite(g):
                    return self._nak(msg.seq, t, P.NakReason.BAD_VALUE, i + 1)
            self.gains = gains
            self.reference = reference
            self._refs = self._references(reference)
            return ack
        if isinstance(msg, P.SetController):
            if msg.enabled and latched:
                return self._nak(msg.seq, t, P.NakReason.FAULT_ACTIVE, int(latched))
            if msg.enabled and self.u_ff != 0.0:  # PD law or u_ff, never their sum
                return self._nak(msg.seq, t, P.NakReason.BAD_STATE, 0)
            self.controller = msg.enabled
            return ack
        if isinstance(msg, P.SetVoltage):
            if msg.voltage != 0.0 and latched:
                return self._nak(msg.seq, t, P.NakReason.FAULT_ACTIVE, int(latched))
            if msg.voltage != 0.0 and self.controller:
                return self._nak(msg.seq, t, P.NakReason.BAD_STATE, 0)
            self.u_ff = msg.voltage
            return ack
        if isinstance(msg, P.SetLimits):
            if not 0 < msg.voltage_clamp <= self.max_voltage:
                return self._nak(msg.seq, t, P.NakReason.BAD_VALUE, 1)
            for i, name in enumerate(DEFAULT_LIMITS, start=2):
                value = getattr(msg, name)
                if not (math.isfinite(value) and value > 0):
                    return self._nak(msg.seq, t, P.NakReason.BAD_VALUE, i)
            low, high = P.WATCHDOG_RANGE
            if not low <= msg.watchdog_timeout <= high:
                return self._nak(msg.seq, t, P.NakReason.BAD_VALUE, 5)
            self.clamp = msg.voltage_clamp
            self.limits = {name: getattr(msg, name) for name in DEFAULT_LIMITS}
            self.watchdog_timeout = msg.watchdog_timeout
            return ack
        if isinstance(msg, P.StartStream):
            if msg.decimation < 1:
                return self._nak(msg.seq, t, P.NakReason.BAD_VALUE, 1)
            self.streaming = True
            self.decimation = msg.decimation
            self.stream_seq = 0
            self._stream_tick = 0
            if self.on_stream_start is not None:
                self.on_stream_start()
            return ack
        if isinstance(msg, P.ZeroEncoders):
            if self.controller:
                return self._nak(msg.seq, t, P.NakReason.BAD_STATE, 0)
            # the pendulum flag zeroes every link's encoder (the links hang at rest)
            for i in range(self._n):
                if msg.arm if i == 0 else msg.pendulum:
                    shift = self._raw[i] - self._zero[i]
                    self._zero[i] = self._raw[i]
                    angles = list(self._loop.angles)
                    angles[i] -= shift * self._step  # the filter sees no jump
                    self._loop = self._loop._replace(angles=tuple(angles))
            return ack
        if isinstance(msg, P.ResetFault):
            remaining = self._causes_present() & latched
            if latched & ~remaining:
                self._log(f"reset: cleared {_cause_text(latched & ~remaining)}")
            self.faults = (self.faults & ~P.LATCHING_FAULTS) | remaining
            self._zero_output()
            if remaining:
                return self._nak(msg.seq, t, P.NakReason.FAULT_ACTIVE, int(remaining))
            return ack
        return self._nak(msg.seq, t, P.NakReason.UNKNOWN_TYPE, int(t))  # pragma: no cover

    def _causes_present(self) -> int:
        th1 = self.angles[0]
        causes = 0
        if abs(th1) > self.limits["arm_angle_limit"]:
            causes |= P.Fault.ARM_ANGLE
        v1, *links = self._loop.rates
        if abs(v1) > self.limits["arm_speed_limit"]:
            causes |= P.Fault.ARM_SPEED
        if any(abs(v) > self.limits["pendulum_speed_limit"] for v in links):
            causes |= P.Fault.PENDULUM_SPEED
        if self.estop:
            causes |= P.Fault.ESTOP
        return int(causes)

    # ------------------------------------------------------------------------- tick
    def _jitter(self) -> np.ndarray:
        if self._noise_i >= len(self._noise_block):
            self._noise_block = self._rng.normal(0.0, self.noise, (1024, self._n))
            self._noise_i = 0
        row = self._noise_block[self._noise_i]
        self._noise_i += 1
        return row

    def tick(self, x: Sequence[float], now_us: int, *, overrun: bool = False
             ) -> tuple[float, bytes | None]:
        """One loop tick (PROTOCOL.md section 8) on the plant's true state ``x``.

        Parameters
        ----------
        x : sequence of float
            True state ``[theta1, theta2, theta1_dot, theta2_dot]`` (rad, rad/s; theta2 = 0
            hanging, handout eq. (3)); with two links ``[theta1, theta2, theta3, theta1_dot,
            theta2_dot, theta3_dot]`` (:data:`labkit.systems.double.STATE_NAMES`).
        now_us : int
            Device time of this tick, us (wrapped to 32 bits in the sample).
        overrun : bool
            The loop missed its deadline since the previous tick (flag OVERRUN).

        Returns
        -------
        u : float
            Voltage applied to the motor from now until the next tick, V.
        frame : bytes or None
            The encoded SAMPLE of this tick, if streaming and due.
        """
        self.now_us = now_us
        # 1. encoders (jitter, quantization); 2. filtered velocities (labkit.rig.computer)
        noise = self._jitter()
        step = self._step
        raw = self._raw
        for i in range(self._n):
            raw[i] = (computer.encoder_counts(x[i], step, noise[i] * step)
                      if i == 0 or self.pendulum else 0)
        y = self.angles
        if self._settle:
            self._loop = computer.settled(y, 0.0, 0)._replace(pending=self._loop.pending)
            self._settle = False
        self._loop = computer.filter_rates(self._coef, self._loop, y)
        y1 = y[0]
        v1, v2 = self._loop.rates[:2]
        # 2. watchdog and trips
        if not self._wd_expired and now_us - self.last_rx_us > self.watchdog_timeout * 1e6:
            self._wd_expired = True
            self.counters["watchdog_expiries"] += 1
            self.watchdog_expired_us = now_us
            if self._output_enabled():
                self.faults |= P.Fault.WATCHDOG
            self._log(f"watchdog: no frame for {(now_us - self.last_rx_us) / 1e3:.0f} ms at "
                      f"t = {now_us / 1e6:.3f} s; output off, stream stopped"
                      + (", WATCHDOG latched" if self.faults & P.Fault.WATCHDOG else ""))
            self._zero_output()
            self._stop_after_this = self.streaming
        else:
            self._stop_after_this = False
        if self.safety:
            new = self._causes_present() & ~self.faults
            if new:
                self.faults |= new
                self.counters["trips"] += 1
                self._log(f"trip {_cause_text(new)} at t = {now_us / 1e6:.3f} s "
                          f"(theta1 {y1:.3f} rad, theta1_dot {v1:.2f} rad/s, theta2_dot "
                          f"{v2:.2f} rad/s); motor 0 V, latched until RESET_FAULT")
        # 3. the output: the PD law (handout eq. (17), phi wrapped) or u_ff, never both
        # (section 6); 4. the clamp and the delay line (labkit.rig.computer.output)
        flags = 0
        if self.controller:
            u_req = computer.pd_law(self.gains, self._loop.angles, self._loop.rates,
                                    self._refs)
        else:
            u_req = self.u_ff
        clamp = self.clamp if self.safety else self.max_voltage
        if self.faults & P.LATCHING_FAULTS:
            self._zero_output()
            applied = 0.0
            if self.safety and computer.saturate(u_req, clamp) != u_req:
                flags |= P.Fault.CLAMPED
        else:
            tick = computer.output(self._loop, u_req, clamp)
            self._loop = tick.state
            applied = tick.applied
            if tick.command != u_req and self.safety:
                flags |= P.Fault.CLAMPED
        applied = computer.saturate(applied, self.max_voltage)  # the amplifier
        self.applied = applied
        if overrun:
            flags |= P.Fault.OVERRUN
        # 5. the sample
        frame = None
        if self.streaming:
            if self._stream_tick % self.decimation == 0:
                counts = [r - z for r, z in zip(raw, self._zero, strict=True)]
                cls = P.Sample if self.links == 1 else P.DoubleSample
                frame = P.encode(cls(self.stream_seq, now_us & 0xFFFFFFFF, *counts,
                                     *self._loop.rates, applied, P.Fault(self.faults | flags)))
                self.stream_seq = (self.stream_seq + 1) & 0xFFFFFFFF
                self.counters["samples"] += 1
            self._stream_tick += 1
            if self._stop_after_this:
                self.streaming = False
        return applied, frame


# ------------------------------------------------------------------------------ the device


class _Restart(Exception):
    """Raised inside the physics callback to change the plant's state (the hand)."""


class Emulator:
    """The emulated device: a pty, the real-time loop, the physics and the wire faults.

    Parameters
    ----------
    options : dict
        Simulated-rig options (see :data:`labkit.rig.sim.SIM_OPTIONS`; ``rate`` in Hz).
    start : tuple of float, optional
        Held at ``(theta1, theta2)`` (with two links ``(theta1, theta2, theta3)``), rad,
        until the first START_STREAM; missing angles are 0.
    corrupt_rate, drop_rate : float
        Fractions of frames (each direction) with one bit flipped / one byte dropped.
    fault_seed : int
        Seed of the wire faults.
    safety : bool
        False: no clamp and no trips in the firmware (the watchdog stays).
    out, err : file
        Where the device path and ``status`` lines go, and the log.
    protocol_version : int
        The protocol version of the firmware (an older one only for tests of the host's
        version check, :class:`Firmware`).

    With ``options["links"] = 2`` it is the double rig of ``open_rig("sim://?links=2")``:
    the same student's hidden truth and true plant (:func:`labkit.systems.double_rig.
    true_plant`), integrated by :func:`labkit.simulate.simulate_plant` with the firmware's
    loop (:mod:`labkit.rig.computer` over three angles) as its controller.
    """

    #: Physics chunk, s: the plant is integrated by simulate_plant over this many seconds
    #: per call, the firmware running as its sampled controller.
    CHUNK = 1.0
    #: A loop this far behind its schedule (s) stops catching up and skips ahead.
    MAX_LAG = 0.5
    #: Bytes waiting to be written beyond which SAMPLE frames are dropped (whole).
    TX_LIMIT = 8192

    def __init__(self, options: dict[str, Any], *, start: Sequence[float] | None = None,
                 corrupt_rate: float = 0.0, drop_rate: float = 0.0, fault_seed: int = 0,
                 safety: bool = True, out: Any = None, err: Any = None,
                 protocol_version: int = P.PROTOCOL_VERSION) -> None:
        if "reference" in options:
            raise ValueError("option reference is the host's choice (sent in SET_DOUBLE_GAINS), "
                             "not the emulator's")
        self.opts = opts = parse_options(options)
        self.links = opts["links"]
        self.out = out if out is not None else sys.stdout
        self.err = err if err is not None else sys.stderr
        rate = opts["rate"]
        if self.links == 2:
            from ..systems import double_rig  # the simulated double rig's physics, one copy

            truth = double_rig.rig_truth(opts["student"])
            self.plant = double_rig.true_plant(truth)
        else:
            truth = rig_truth(opts["student"])
            r0 = opts["r0"] if opts["r0"] is not None else truth.l1
            self.plant = true_plant(truth, pendulum=opts["pendulum"], m0=opts["m0"], r0=r0,
                                    arm_held=opts["arm_held"])
        self.truth = truth
        self._n = self.links + 1  # angles
        key = list(opts["student"].encode("utf-8")) if opts["student"] else []
        self.fw = Firmware(
            rate=rate, counts_per_rev=opts["counts_per_rev"], max_voltage=opts["u_max"],
            velocity_cutoff=opts["velocity_filter"], delay=opts["delay"],
            noise=opts["noise"], seed=[opts["seed"], *key], pendulum=opts["pendulum"],
            device_id=8230, safety=safety, log=self.log, links=self.links,
            protocol_version=protocol_version,
        )
        self.fw.on_stream_start = self._stream_started
        self.rate = int(rate)
        self.substeps = max(1, math.ceil(2000.0 / self.rate))  # RK4 steps of <= 0.5 ms
        for name, value in (("corrupt_rate", corrupt_rate), ("drop_rate", drop_rate)):
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be a fraction from 0 to 1, got {value!r}")
        self.corrupt_rate = float(corrupt_rate)
        self.drop_rate = float(drop_rate)
        self._frng = np.random.default_rng(fault_seed)
        self.wire = {"tx_frames": 0, "tx_corrupted": 0, "tx_dropped_bytes": 0,
                     "tx_dropped_full": 0, "rx_corrupted": 0, "rx_dropped_bytes": 0}
        self.x = np.zeros(2 * self._n)
        self.held: np.ndarray | None = None
        if start is not None:
            self.held = self._state(start)
        self._requests: queue.Queue[str] = queue.Queue()
        self._restart: Callable[[np.ndarray], None] | None = None
        self._k = 0
        self._t0 = 0.0
        self._u_last = 0.0
        self._replay = False
        self._late = False
        self._tx = bytearray()
        self._rx_partial = b""  # fault injection works on whole received frames
        self.master = self.slave = -1
        self.stopping = False

    # ------------------------------------------------------------------------ helpers
    def log(self, text: str) -> None:
        """Write an event line to the log (stderr), prefixed with the device time."""
        print(f"[emulator {self.fw.now_us / 1e6:9.3f} s] {text}", file=self.err, flush=True)

    def warm_up(self) -> None:
        """Run the physics once off-line (numba compiles it on a fresh checkout, which takes
        seconds), so that the device answers from the moment its path is printed."""
        from ..simulate import simulate_plant

        simulate_plant(self.plant, np.zeros(2 * self._n), 2.0 / self.rate, lambda t, x: 0.0,
                       rate=self.rate, substeps=self.substeps)

    def open_pty(self) -> str:
        """Create the pseudo-terminal; return the device path the host opens."""
        import tty  # POSIX only; imported here so that the host driver imports anywhere

        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)  # no echo, no line discipline: a binary link
        os.set_blocking(self.master, False)
        return os.ttyname(self.slave)

    def close(self) -> None:
        """Close the pseudo-terminal (the host then sees the device disappear)."""
        for fd in (self.master, self.slave):
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self.master = self.slave = -1

    def _state(self, angles: Sequence[float]) -> np.ndarray:
        """The rig held still at ``angles`` (theta1 first; missing ones 0; theta2 0 with the
        pendulum removed)."""
        if not 1 <= len(angles) <= self._n:
            raise ValueError(f"{len(angles)} angles for a rig of {self._n} (theta1 to "
                             f"theta{self._n}), rad")
        x = np.zeros(2 * self._n)
        x[:len(angles)] = angles
        if not self.opts["pendulum"]:
            x[1] = 0.0
        return x

    def _stream_started(self) -> None:
        if self.held is not None:  # the hand lets go when the capture starts
            self._request_release()

    def _request_release(self) -> None:
        held = self.held

        def release(x: np.ndarray) -> None:
            self.held = None
            if held is not None:
                self.x = self._state(held[:self._n])
        self._restart = release

    def _inject(self, frame: bytes, direction: str) -> bytes:
        """Wire faults on one frame (``direction`` "tx" device->host or "rx")."""
        if self.corrupt_rate and self._frng.random() < self.corrupt_rate:
            i = int(self._frng.integers(len(frame)))
            b = bytearray(frame)
            b[i] ^= 1 << int(self._frng.integers(8))
            frame = bytes(b)
            self.wire[f"{direction}_corrupted"] += 1
        if self.drop_rate and self._frng.random() < self.drop_rate:
            i = int(self._frng.integers(len(frame)))
            frame = frame[:i] + frame[i + 1:]
            self.wire[f"{direction}_dropped_bytes"] += 1
        return frame

    def _send(self, frame: bytes, *, droppable: bool) -> None:
        if droppable and len(self._tx) > self.TX_LIMIT:
            self.wire["tx_dropped_full"] += 1  # the link is busy: drop whole samples
            return
        self.wire["tx_frames"] += 1
        if self.corrupt_rate or self.drop_rate:
            frame = self._inject(frame, "tx")
        self._tx += frame

    def _flush(self) -> None:
        while self._tx:
            try:
                n = os.write(self.master, self._tx)
            except BlockingIOError:
                return
            except OSError:  # nobody on the other end: the bytes are lost, like on a wire
                self._tx.clear()
                return
            del self._tx[:n]

    def _read(self) -> bytes:
        try:
            data = os.read(self.master, 65536)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError:  # EIO: no host has the port open
            return b""
        if not (self.corrupt_rate or self.drop_rate) or not data:
            return data
        parts = (self._rx_partial + data).split(b"\x00")
        self._rx_partial = parts.pop()
        return b"".join(self._inject(part + b"\x00", "rx") for part in parts)

    # ------------------------------------------------------------------ control input
    def _stdin_reader(self, stream: Any) -> None:
        for line in stream:
            self._requests.put(line)

    def _control(self, line: str) -> None:
        words = line.split()
        if not words:
            return
        cmd, args = words[0].lower(), words[1:]
        try:
            values = [float(a) for a in args] if cmd in ("hold", "kick") else []
        except ValueError:
            self._reply({"error": f"{cmd}: arguments must be numbers (rad or rad/s), got "
                                  f"{' '.join(args)!r}"})
            return
        n = self._n
        if cmd == "hold" and 1 <= len(values) <= n and all(map(math.isfinite, values)):
            target = self._state(values)

            def hold(x: np.ndarray) -> None:
                self.held = target
                self.fw.settle()
            self._restart = hold
            self._reply({"ok": "hold", **{f"theta{i + 1}": float(target[i])
                                          for i in range(n)}})
        elif cmd == "release" and not args:
            self._request_release()
            self._reply({"ok": "release"})
        elif cmd == "kick" and 1 <= len(values) <= n and all(map(math.isfinite, values)):
            w = values + [0.0] * (n - len(values))
            if not self.opts["pendulum"]:
                w[1] = 0.0

            def kick(x: np.ndarray) -> None:
                self.x = x.copy()
                self.x[n:] += w
            self._restart = kick
            self._reply({"ok": "kick", **{f"theta{i + 1}_dot": w[i] for i in range(n)}})
        elif cmd == "estop" and args in (["on"], ["off"]):
            self.fw.estop = args[0] == "on"
            self._reply({"ok": "estop", "estop": self.fw.estop})
        elif cmd == "status" and not args:
            true = self.held if self.held is not None else self.x
            self._reply({**self.fw.status(), "true_state": [float(v) for v in true],
                         "held": self.held is not None, **self.wire})
        elif cmd == "quit" and not args:
            self._reply({"ok": "quit"})
            self.stopping = True
        else:
            more = " [THETA3]" if n == 3 else ""
            self._reply({"error": f"unknown command {line.strip()!r}; commands: hold THETA1 "
                                  f"[THETA2{more}], release, kick W1 [W2{' [W3]' if more else ''}"
                                  "], estop on|off, status, quit"})

    def _reply(self, obj: dict[str, Any]) -> None:
        print(json.dumps(obj), file=self.out, flush=True)

    # ------------------------------------------------------------------------ the loop
    def _pace(self) -> None:
        period = 1.0 / self.rate
        deadline = self._t0 + self._k * period
        now = time.monotonic()
        if now < deadline:
            time.sleep(deadline - now)
        elif now - deadline > self.MAX_LAG:
            self._t0 = now - self._k * period  # too far behind: skip ahead
            self._late = True
        elif now - deadline > period:
            self._late = True

    def _tick(self, x: np.ndarray) -> float:
        self._pace()
        if self.stopping:
            raise SystemExit(0)
        while not self._requests.empty():
            self._control(self._requests.get_nowait())
        now_us = round(self._k * 1e6 / self.rate)
        self.fw.now_us = now_us
        data = self._read()
        if data:
            # when this loop runs behind its schedule (its own process starved), the bytes
            # arrived at the schedule's present, not at the tick being caught up
            arrived = round((time.monotonic() - self._t0) * 1e6)
            for reply in self.fw.receive(data, arrived_us=arrived):
                self._send(reply, droppable=False)
        u, frame = self.fw.tick(x, now_us, overrun=self._late)
        self._late = False
        if frame is not None:
            self._send(frame, droppable=True)
        self._flush()
        self._k += 1
        self._u_last = u
        return u

    def _controller(self, t: float, x: np.ndarray) -> float:
        # the firmware is simulate_plant's sampled controller; the first call of a chunk is
        # at the state where the previous chunk ended: that tick was already run
        if self._replay:
            self._replay = False
            return self._u_last
        self.x = x
        u = self._tick(x)
        if self._restart is not None:
            raise _Restart
        return u

    def run(self) -> None:
        """Serve until ``quit``, SIGTERM or Ctrl-C (call :meth:`open_pty` first)."""
        from ..simulate import simulate_plant

        self._t0 = time.monotonic()
        names = self.plant.state_names
        while not self.stopping:
            if self._restart is not None:
                change, self._restart = self._restart, None
                change(self.x)
                self._replay = True
            if self.held is not None:
                self._tick(self.held)
                continue
            try:
                self._replay = self._replay or self._k > 0
                run = simulate_plant(self.plant, self.x, self.CHUNK, self._controller,
                                     rate=self.rate, substeps=self.substeps)
                self.x = run.iloc[-1][list(names)].to_numpy(dtype=np.float64)
                self._replay = True
            except _Restart:
                self._replay = True


def _start_angles(text: str) -> tuple[float, ...]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if not 1 <= len(values) <= 3 or not all(map(math.isfinite, values)):
        raise argparse.ArgumentTypeError(
            f"--start must be THETA1 or THETA1,THETA2 (THETA1,THETA2,THETA3 with --links 2) "
            f"in rad, got {text!r}")
    return tuple(values)


# simulated-rig options that are no emulator command-line options: the law's reference is
# the host's choice (sent in SET_GAINS or SET_DOUBLE_GAINS)
_NOT_CLI = ("theta2_reference", "reference")


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m labkit.rig.emulator",
        description="Emulated rig firmware on a pseudo-terminal (labkit/rig/PROTOCOL.md). "
        "Prints the device path as its first line, then serves until stopped. Commands on "
        "standard input: hold THETA1 [THETA2 [THETA3]], release, kick W1 [W2 [W3]], estop "
        "on|off, status, quit.",
    )
    for name, (_, default, text) in SIM_OPTIONS.items():
        if name in _NOT_CLI:
            continue
        if name == "rate":
            default, text = 1000, "control loop rate, Hz (a whole number)"
        ap.add_argument("--" + name.replace("_", "-"), dest=name, default=None,
                        help=f"{text} (default {default})")
    ap.add_argument("--start", type=_start_angles, default=None,
                    help="THETA1[,THETA2[,THETA3]]: held there (rad) until the first capture")
    ap.add_argument("--corrupt-rate", type=float, default=0.0,
                    help="fraction of frames (both directions) with one bit flipped")
    ap.add_argument("--drop-rate", type=float, default=0.0,
                    help="fraction of frames (both directions) with one byte dropped")
    ap.add_argument("--fault-seed", type=int, default=0, help="seed of the wire faults")
    ap.add_argument("--disable-safety", action="store_true",
                    help="no clamp and no trips (a broken firmware, to test the host's checks)")
    ap.add_argument("--protocol-version", type=int, default=P.PROTOCOL_VERSION,
                    help="protocol version of the firmware: an older one answers HELLO only "
                    f"(tests of a host's version check; default {P.PROTOCOL_VERSION})")
    return ap


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point: ``python -m labkit.rig.emulator [options]``.

    Returns
    -------
    int
        Exit status (0 after a clean stop, 2 for bad options).
    """
    ap = _parser()
    args = ap.parse_args(argv)
    options = {name: getattr(args, name) for name in SIM_OPTIONS
               if name not in _NOT_CLI and getattr(args, name) is not None}
    options.setdefault("rate", "1000")
    try:
        emu = Emulator(options, start=args.start, corrupt_rate=args.corrupt_rate,
                       drop_rate=args.drop_rate, fault_seed=args.fault_seed,
                       safety=not args.disable_safety, protocol_version=args.protocol_version)
        if emu.rate != emu.opts["rate"]:
            raise ValueError(f"option rate must be a whole number of Hz, got {args.rate!r}")
    except ValueError as exc:
        ap.error(str(exc))
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    emu.warm_up()  # compile the physics first: the device answers HELLO from its first tick
    path = emu.open_pty()
    print(path, flush=True)
    threading.Thread(target=emu._stdin_reader, args=(sys.stdin,), daemon=True).start()
    kind = "double rig" if emu.links == 2 else "rig"
    emu.log(f"serving on {path} at {emu.rate} Hz ({emu.opts['student'] or 'nominal'} {kind}, "
            f"protocol version {emu.fw.protocol_version})")
    try:
        emu.run()
    except (KeyboardInterrupt, SystemExit):
        pass
    finally:
        emu.close()
        emu.log(f"stopped; wire: {json.dumps(emu.wire)}; firmware: "
                f"{json.dumps(emu.fw.counters)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

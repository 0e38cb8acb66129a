"""Tests of the firmware emulator (labkit/rig/emulator.py).

The device logic (:class:`Firmware`) is tested in-process, tick by tick, against
labkit/rig/PROTOCOL.md; a few tests run the emulator as a process on its pseudo-terminal.
The host driver over the emulator is tested in tests/test_rig_serial.py.
"""

from __future__ import annotations

import json
import math
import queue
import struct
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import serial

from labkit.rig import open_rig
from labkit.rig import protocol as P
from labkit.rig.emulator import DEFAULT_LIMITS, Emulator, Firmware

RATE = 1000
V = P.PROTOCOL_VERSION
STEP = 2 * math.pi / 2048
REST = (0.0, 0.0, 0.0, 0.0)


class Device:
    """A Firmware driven by hand: one command or tick at a time, time in ms ticks."""

    def __init__(self, **kwargs):
        kwargs.setdefault("noise", 0.0)
        self.fw = Firmware(rate=RATE, **kwargs)
        self.k = 0
        self.seq = 0
        self.samples = []

    def send(self, msg_or_bytes):
        data = msg_or_bytes if isinstance(msg_or_bytes, bytes) else P.encode(msg_or_bytes)
        self.fw.now_us = self.k * 1000
        return [P.decode(frame) for frame in self.fw.receive(data)]

    def command(self, cls, *args, **kwargs):
        self.seq += 1
        (reply,) = self.send(cls(self.seq, *args, **kwargs))
        assert reply.seq == self.seq
        return reply

    def tick(self, x=REST, n=1):
        u = None
        for _ in range(n):
            u, frame = self.fw.tick(x, self.k * 1000)
            if frame is not None:
                self.samples.append(P.decode(frame))
            self.k += 1
        return u


def acked(reply, cls):
    return isinstance(reply, P.Ack) and reply.command == cls.TYPE


def nak(reply, reason, detail=None):
    assert isinstance(reply, P.Nak), reply
    assert reply.reason == reason, reply
    if detail is not None:
        assert reply.detail == detail, reply
    return True


@pytest.fixture
def dev():
    d = Device()
    (reply,) = d.send(P.Hello(1))
    assert isinstance(reply, P.HelloReply)
    return d


# ------------------------------------------------------------------------- commands


def test_hello_reply_describes_the_device_and_any_version_is_answered():
    d = Device(counts_per_rev=1000, max_voltage=12.0, velocity_cutoff=40.0, device_id=77)
    (reply,) = d.send(P.Hello(9, protocol_version=7))  # a future host still gets an answer
    assert reply == P.HelloReply(9, 1, 77, RATE, 1000, 1000, 12.0, 40.0,
                                 protocol_version=P.PROTOCOL_VERSION)


def test_every_command_is_answered_with_its_seq_and_type(dev):
    for cls, args in [(P.Ping, ()), (P.SetGains, (1.0, 2.0, 0.1, 0.2, "up")),
                      (P.SetController, (True,)), (P.SetController, (False,)),
                      (P.SetVoltage, (0.5,)), (P.SetLimits, (4.0, 2.0, 20.0, 30.0, 0.3)),
                      (P.StartStream, (2,)), (P.StopStream, ()), (P.ZeroEncoders, (True, False)),
                      (P.ResetFault, ())]:
        assert acked(dev.command(cls, *args), cls), cls
    assert dev.fw.gains == (1.0, 2.0, np.float32(0.1), np.float32(0.2))
    assert dev.fw.reference == "up" and dev.fw.clamp == 4.0 and dev.fw.watchdog_timeout == 0.3


def _raw_frame(version, type_code, payload):
    body = bytes([version, type_code]) + payload
    return P.cobs_encode(body + P.crc16(body).to_bytes(2, "little")) + b"\x00"


def test_naks_follow_the_protocol_table(dev):
    (r,) = dev.send(_raw_frame(V, 0x55, b"\x07\x00"))
    assert nak(r, P.NakReason.UNKNOWN_TYPE, 0x55) and r.seq == 7 and r.command == 0x55
    (r,) = dev.send(_raw_frame(V, P.MsgType.SAMPLE, bytes(28)))  # not a command
    assert nak(r, P.NakReason.UNKNOWN_TYPE, P.MsgType.SAMPLE)
    (r,) = dev.send(_raw_frame(V, P.MsgType.SET_VOLTAGE, b"\x08\x00\x01"))
    assert nak(r, P.NakReason.BAD_LENGTH, 3) and r.seq == 8
    (r,) = dev.send(_raw_frame(V, P.MsgType.SET_CONTROLLER, b"\x09\x00\x02"))
    assert nak(r, P.NakReason.BAD_VALUE, 1)  # field 1: enabled
    (r,) = dev.send(_raw_frame(V - 1, P.MsgType.PING, b"\x0a\x00"))  # a version-1 host
    assert nak(r, P.NakReason.VERSION, V)
    good = P.encode(P.Ping(11))
    assert dev.send(good[:3] + bytes([good[3] ^ 0x10]) + good[4:]) == []  # bad CRC: silence
    # values labkit's encoder refuses, as a foreign host could send them
    gains = struct.pack("<HffffB", 12, math.inf, 0, 0, 0, 0)
    (r,) = dev.send(_raw_frame(V, P.MsgType.SET_GAINS, gains))
    assert nak(r, P.NakReason.BAD_VALUE, 1)
    gains = struct.pack("<HffffB", 13, 0, 0, 0, math.nan, 0)
    (r,) = dev.send(_raw_frame(V, P.MsgType.SET_GAINS, gains))
    assert nak(r, P.NakReason.BAD_VALUE, 4)
    assert nak(dev.command(P.SetLimits, 11.0, 2, 20, 30, 0.2), P.NakReason.BAD_VALUE, 1)
    limits = struct.pack("<HHfffH", 14, 5000, 2.0, math.inf, 30.0, 200)
    (r,) = dev.send(_raw_frame(V, P.MsgType.SET_LIMITS, limits))
    assert nak(r, P.NakReason.BAD_VALUE, 3)
    limits = struct.pack("<HHfffH", 15, 5000, -1.0, 20.0, 30.0, 200)
    (r,) = dev.send(_raw_frame(V, P.MsgType.SET_LIMITS, limits))
    assert nak(r, P.NakReason.BAD_VALUE, 2)
    assert nak(dev.command(P.SetLimits, 5.0, 2, 20, 30, 0.005), P.NakReason.BAD_VALUE, 5)
    assert dev.fw.clamp == 5.0  # SET_LIMITS: all or nothing
    (r,) = dev.send(_raw_frame(V, P.MsgType.START_STREAM, struct.pack("<HH", 16, 0)))
    assert nak(r, P.NakReason.BAD_VALUE, 1) and not dev.fw.streaming
    assert acked(dev.command(P.SetController, True), P.SetController)
    assert nak(dev.command(P.ZeroEncoders), P.NakReason.BAD_STATE, 0)


def test_frames_in_any_chunks_and_garbage_between_them(dev):
    data = b"\x13\x37garbage\x00" + P.encode(P.Ping(20)) + bytes(range(1, 90)) + b"\x00"
    data += P.encode(P.Ping(21))
    replies = []
    for i in range(0, len(data), 5):
        replies += [P.decode(f) for f in dev.fw.receive(data[i:i + 5])]
    assert [r.seq for r in replies] == [20, 21]
    assert dev.fw.counters["rx_dropped"] >= 2


# ------------------------------------------------------------------------- the loop


@pytest.mark.parametrize("turns", [0, -1, 2])
def test_pd_law_with_loop_delay_and_wrapped_upright_reference(turns):
    dev = Device()
    dev.send(P.Hello(1))
    dev.command(P.SetGains, 2.0, -20.0, 0.0, 0.0, "up")
    dev.command(P.SetController, True)
    x = (0.1, math.pi + 0.2 + 2 * math.pi * turns, 0.0, 0.0)  # the same pendulum position
    y1 = STEP * math.floor(0.1 / STEP + 0.5)
    y2 = STEP * math.floor((math.pi + 0.2) / STEP + 0.5)
    expected = -(2.0 * y1 - 20.0 * (y2 - math.pi))  # handout eq. (17), phi = theta2 - pi
    assert dev.tick(x) == 0.0  # one tick of delay, as on the simulated rig
    assert dev.tick(x) == pytest.approx(expected, abs=1e-9)
    dev.command(P.SetGains, 2.0, 0.25, 0.0, 0.0, "down")  # phi = wrap(theta2)
    dev.tick(x)
    assert dev.tick(x) == pytest.approx(-(2.0 * y1 + 0.25 * (y2 - 2 * math.pi)), abs=1e-9)


def test_the_output_is_the_pd_law_or_the_voltage_never_their_sum(dev):
    assert acked(dev.command(P.SetVoltage, 1.0), P.SetVoltage)
    assert nak(dev.command(P.SetController, True), P.NakReason.BAD_STATE, 0)
    assert not dev.fw.controller
    dev.command(P.SetVoltage, 0.0)
    dev.command(P.SetGains, 1.0, 0.0, 0.0, 0.0, "down")
    assert acked(dev.command(P.SetController, True), P.SetController)
    assert nak(dev.command(P.SetVoltage, 1.0), P.NakReason.BAD_STATE, 0)
    assert acked(dev.command(P.SetVoltage, 0.0), P.SetVoltage)  # 0 V always accepted
    assert dev.fw.u_ff == 0.0
    dev.tick((0.5, 0.0, 0.0, 0.0), n=3)
    assert dev.tick((0.5, 0.0, 0.0, 0.0)) == pytest.approx(-STEP * round(0.5 / STEP))


def test_firmware_and_simulated_rig_run_the_same_law_at_large_angles():
    """theta2 = 3.5 rad from hanging (over the top): phi = wrap(theta2) on both back ends."""
    dev = Device()
    dev.send(P.Hello(1))
    dev.command(P.SetGains, 0.0, 1.0, 0.0, 0.0, "down")
    dev.command(P.SetController, True)
    x = (0.0, 3.5, 0.0, 0.0)
    dev.tick(x)
    u_fw = dev.tick(x)
    with open_rig("sim://?noise=0") as sim:
        sim.set_gains(Kp2=1.0)
        sim.controller_on()
        rec = sim.capture(0.002, start=(0.0, 3.5))
    y2 = STEP * math.floor(3.5 / STEP + 0.5)
    assert u_fw == rec.u[0] == pytest.approx(-(y2 - 2 * math.pi), abs=1e-12)  # +2.78 V


def test_voltage_clamp_and_its_flag(dev):
    dev.command(P.SetVoltage, 8.0)
    dev.command(P.StartStream)
    dev.tick(n=3)
    assert dev.samples[-1].voltage == 5.0 and dev.samples[-1].faults & P.Fault.CLAMPED
    dev.command(P.SetLimits, 9.0, *DEFAULT_LIMITS.values(), 0.2)
    dev.tick(n=2)
    assert dev.samples[-1].voltage == 8.0 and not dev.samples[-1].faults & P.Fault.CLAMPED


def test_stream_seq_decimation_and_stop(dev):
    assert acked(dev.command(P.StartStream, 3), P.StartStream)
    dev.tick(n=10)
    assert [s.seq for s in dev.samples] == [0, 1, 2, 3]
    assert [s.t_us for s in dev.samples] == [0, 3000, 6000, 9000]
    dev.command(P.StartStream, 1)  # restarts at 0
    dev.tick(n=2)
    assert [s.seq for s in dev.samples[-2:]] == [0, 1]
    dev.command(P.StopStream)
    dev.tick(n=5)
    assert len(dev.samples) == 6


@pytest.mark.parametrize(("x", "fault"), [
    ((2.6, 0.0, 0.0, 0.0), P.Fault.ARM_ANGLE),
    ((-2.6, 0.0, 0.0, 0.0), P.Fault.ARM_ANGLE),
])
def test_arm_angle_trip_zeroes_the_motor_and_latches_until_reset(dev, x, fault):
    dev.command(P.SetLimits, 5.0, 2.5, 1e6, 1e6, 0.2)  # the jumps below are not speed trips
    dev.command(P.SetVoltage, 2.0)
    dev.command(P.StartStream)
    dev.tick(n=3)
    assert dev.samples[-1].voltage == 2.0
    dev.tick(x)
    assert dev.samples[-1].voltage == 0.0 and dev.samples[-1].faults & fault
    assert dev.fw.u_ff == 0.0 and not dev.fw.controller
    dev.tick(n=5)  # back inside the limit: still latched, still 0 V
    assert dev.samples[-1].faults & fault and dev.samples[-1].voltage == 0.0
    assert nak(dev.command(P.SetController, True), P.NakReason.FAULT_ACTIVE, int(fault))
    assert nak(dev.command(P.SetVoltage, 1.0), P.NakReason.FAULT_ACTIVE, int(fault))
    assert acked(dev.command(P.SetVoltage, 0.0), P.SetVoltage)
    assert acked(dev.command(P.SetController, False), P.SetController)
    dev.tick(x)
    assert nak(dev.command(P.ResetFault), P.NakReason.FAULT_ACTIVE, int(fault))  # cause present
    dev.tick()
    assert acked(dev.command(P.ResetFault), P.ResetFault)
    dev.tick()
    assert dev.samples[-1].faults == 0
    assert acked(dev.command(P.SetVoltage, 1.0), P.SetVoltage)


def test_speed_trips_use_the_filtered_velocities(dev):
    dev.command(P.SetLimits, 5.0, 2.5, 30.0, 10.0, 0.2)
    w = 12.0  # rad/s of pendulum, above its 10 rad/s limit once the filter has caught up
    for k in range(40):
        dev.tick((0.0, w * k / RATE, 0.0, w))
    assert dev.fw.faults == P.Fault.PENDULUM_SPEED
    dev.command(P.SetLimits, 5.0, 2.5, 0.5, 40.0, 0.2)
    for k in range(40):
        dev.tick((0.6 * k / RATE, 0.0, 0.6, 0.0))
    assert dev.fw.faults == P.Fault.PENDULUM_SPEED | P.Fault.ARM_SPEED


def test_watchdog_trips_200_ms_after_the_last_frame_and_latches_if_output_was_on(dev):
    dev.command(P.SetVoltage, 1.0)
    dev.command(P.StartStream)
    last_rx = dev.fw.last_rx_us
    dev.tick(n=200)
    assert dev.fw.u_ff == 1.0 and dev.samples[-1].voltage == 1.0  # 199 ms: still on
    dev.tick(n=3)
    trip = dev.samples[-1]
    assert trip.faults & P.Fault.WATCHDOG and trip.voltage == 0.0
    assert 200_000 < trip.t_us - last_rx <= 202_000
    assert dev.fw.watchdog_expired_us == trip.t_us
    assert not dev.fw.streaming and len(dev.samples) == trip.seq + 1  # the stream stopped
    assert nak(dev.command(P.SetVoltage, 1.0), P.NakReason.FAULT_ACTIVE, int(P.Fault.WATCHDOG))
    assert acked(dev.command(P.ResetFault), P.ResetFault)  # its cause (silence) is gone


def test_keepalive_prevents_the_watchdog_and_an_idle_device_latches_nothing(dev):
    dev.command(P.SetVoltage, 1.0)
    for _ in range(20):  # 1 s with a PING every 50 ms
        dev.tick(n=50)
        dev.command(P.Ping)
    assert dev.fw.faults == 0 and dev.fw.u_ff == 1.0
    dev.command(P.SetVoltage, 0.0)
    dev.tick(n=400)  # the host leaves with the output off
    assert dev.fw.counters["watchdog_expiries"] == 1 and dev.fw.faults == 0


def test_hello_resets_the_session_but_keeps_faults_and_the_encoder_zero(dev):
    dev.command(P.SetGains, 1.0, 2.0, 3.0, 4.0, "up")
    dev.command(P.SetLimits, 3.0, 1.0, 1e6, 1e6, 0.5)  # angle trips only (jumps below)
    dev.tick((0.5, 0.0, 0.0, 0.0))
    dev.command(P.ZeroEncoders, True, False)
    dev.tick((1.2, 0.0, 0.0, 0.0))  # 0.7 rad from the new zero: inside the 1 rad limit
    assert dev.fw.faults == 0
    dev.tick((1.6, 0.0, 0.0, 0.0))  # 1.1 rad: trips
    assert dev.fw.faults == P.Fault.ARM_ANGLE
    dev.command(P.StartStream)
    dev.send(P.Hello(50))
    fw = dev.fw
    assert (fw.gains, fw.reference, fw.clamp, fw.limits, fw.streaming) == (
        (0.0, 0.0, 0.0, 0.0), "down", 5.0, DEFAULT_LIMITS, False)
    assert fw.faults == P.Fault.ARM_ANGLE
    counts = round(1.6 / STEP) - round(0.5 / STEP)  # from the zero set at 0.5 rad
    assert fw.angles[0] == pytest.approx(STEP * counts, abs=1e-12)


def test_zeroing_does_not_make_the_velocity_filter_jump(dev):
    for _ in range(50):
        dev.tick((1.0, 0.3, 0.0, 0.0))
    dev.command(P.ZeroEncoders)
    dev.command(P.StartStream)
    dev.tick((1.0, 0.3, 0.0, 0.0), n=5)
    assert all(s.arm_counts == 0 and s.pendulum_counts == 0 for s in dev.samples)
    assert all(abs(s.arm_velocity) < 1e-9 and abs(s.pendulum_velocity) < 1e-9
               for s in dev.samples)


def test_disabled_safety_is_a_firmware_without_clamp_or_trips():
    d = Device(safety=False)
    d.send(P.Hello(1))
    d.command(P.SetVoltage, 8.0)
    d.tick((3.0, 0.0, 0.0, 0.0), n=3)
    assert d.fw.applied == 8.0 and d.fw.faults == 0
    d.tick((3.0, 0.0, 0.0, 0.0), n=250)  # the watchdog still works
    assert d.fw.faults == P.Fault.WATCHDOG and d.fw.applied == 0.0


# ------------------------------------------------------------------- the process


class Process:
    """The emulator as a subprocess: path from its first line, JSON replies on stdout."""

    def __init__(self, *args):
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "labkit.rig.emulator", *args], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._pump, daemon=True).start()
        self.path = self.lines.get(timeout=30).strip()

    def _pump(self):
        for line in self.proc.stdout:
            self.lines.put(line)

    def ask(self, text):
        self.proc.stdin.write(text + "\n")
        self.proc.stdin.flush()
        return json.loads(self.lines.get(timeout=10))

    def stop(self):
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(10)
        for f in (self.proc.stdin, self.proc.stdout, self.proc.stderr):
            f.close()


@pytest.fixture
def process():
    started = []

    def start(*args):
        p = Process(*args)
        started.append(p)
        return p

    yield start
    for p in started:
        p.stop()


def test_bad_options_exit_with_a_message():
    out = subprocess.run([sys.executable, "-m", "labkit.rig.emulator", "--rate", "abc"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "option rate must be a number" in out.stderr
    out = subprocess.run([sys.executable, "-m", "labkit.rig.emulator", "--start", "x"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "--start must be THETA1 or THETA1,THETA2" in out.stderr


def test_first_line_is_a_device_path_and_the_hand_commands(process):
    emu = process("--start", "0.4,0.1", "--rate", "500")
    assert emu.path.startswith("/dev/")
    st = emu.ask("status")
    assert st["held"] and st["true_state"] == [0.4, 0.1, 0.0, 0.0]
    assert emu.ask("kick 1") == {"ok": "kick", "theta1_dot": 1.0, "theta2_dot": 0.0}
    assert "unknown command" in emu.ask("jump")["error"]
    assert "must be numbers" in emu.ask("hold a")["error"]
    assert emu.ask("estop on") == {"ok": "estop", "estop": True}
    time.sleep(0.05)
    assert emu.ask("status")["faults"] & P.Fault.ESTOP
    assert emu.ask("quit") == {"ok": "quit"}
    assert emu.proc.wait(10) == 0


def test_the_device_runs_in_real_time_on_its_pty(process):
    emu = process("--rate", "500")
    port = serial.Serial(emu.path, timeout=0.1)
    try:
        dec = P.FrameDecoder()
        port.write(b"\x00" + P.encode(P.Hello(1)) + P.encode(P.StartStream(2)))
        got = []
        t0 = None
        end = time.monotonic() + 30  # a first start may compile the physics loop
        while time.monotonic() < end:
            arr, _ = dec.feed_arrays(port.read(max(1, port.in_waiting)))
            if len(arr) and t0 is None:
                t0 = time.monotonic()  # pacing is judged from the first sample on
                end = t0 + 0.15  # inside the watchdog timeout
            got.append(arr)
        assert t0 is not None, "no sample within 30 s"
        wall = time.monotonic() - t0
        samples = np.concatenate(got)
    finally:
        port.close()
    assert dec.errors == 0
    assert (np.diff(samples["seq"]) == 1).all() and (np.diff(samples["t_us"]) == 2000).all()
    # paced by the clock: about 500 samples per second of wall time, not as fast as possible
    # (which would be thousands); the lower bound is loose for a loaded machine
    assert len(samples) < 2.0 * 500 * wall + 10
    assert len(samples) > 0.2 * 500 * wall


def test_emulator_physics_is_the_simulated_rigs(process, tmp_path):
    """Same student, same release: the serial path gives the simulated rig's motion."""
    emu = process("--student", "jdoe", "--rate", "500", "--noise", "0")
    with open_rig(f"serial://{emu.path}", recordings=tmp_path) as rig:
        emu.ask("hold 0.6 0.3")
        rig.set_gains(Kp1=1.5, Kd1=0.04)
        rig.controller_on()
        got = rig.capture(2.0, start=(0.6, 0.3))
    with open_rig("sim://?student=jdoe&rate=500&noise=0") as sim:
        sim.set_gains(Kp1=1.5, Kd1=0.04)
        sim.controller_on()
        want = sim.capture(2.0, start=(0.6, 0.3))
    assert len(got) == len(want) == 1001
    # the same plant, loop, quantization, filter and delay: the same counts, tick by tick
    np.testing.assert_array_equal(got.frame[["t", "theta1", "theta2"]],
                                  want.frame[["t", "theta1", "theta2"]])
    for col, tol in (("theta1_dot", 1e-5), ("theta2_dot", 1e-5), ("u", 0.0005 + 1e-9)):
        assert np.abs(got.frame[col] - want.frame[col]).max() <= tol, col  # float32, mV
    other = open_rig("sim://?student=asmith&rate=500&noise=0")
    other.set_gains(Kp1=1.5, Kd1=0.04)
    other.controller_on()
    far = other.capture(2.0, start=(0.6, 0.3))
    assert np.abs(far.frame["theta2"] - got.frame["theta2"]).max() > 0.03  # the test can fail


@pytest.mark.parametrize(("corrupt", "drop"), [(1.0, 0.0), (0.0, 1.0), (0.0, 0.0)])
def test_wire_faults_hit_what_the_host_sends_too(corrupt, drop):
    emu = Emulator({"rate": 1000}, corrupt_rate=corrupt, drop_rate=drop)
    path = emu.open_pty()
    try:
        with serial.Serial(path, timeout=0.1) as port:
            port.write(b"".join(P.encode(P.Ping(k)) for k in range(1, 11)))
            port.flush()
            time.sleep(0.05)
            data = emu._read()
        replies = [P.decode(f) for f in emu.fw.receive(data)]
    finally:
        emu.close()
    if corrupt or drop:  # every frame hit: no valid command, so no reply at all
        assert replies == [] and emu.fw.counters["rx_dropped"] >= 5
        assert emu.wire["rx_corrupted" if corrupt else "rx_dropped_bytes"] == 10
    else:
        assert [r.seq for r in replies] == list(range(1, 11))


def test_the_emulator_is_the_double_rig_with_links_2_and_refuses_single_rig_options():
    from labkit.rig.emulator import Emulator, _parser

    emu = Emulator({"links": 2, "student": "jdoe"})
    assert emu.fw.links == 2 and emu.plant.state_names == (
        "theta1", "theta2", "theta3", "theta1_dot", "theta2_dot", "theta3_dot")
    with pytest.raises(ValueError, match=r"option\(s\) m0 are the single rig's"):
        Emulator({"links": 2, "m0": 0.1})
    with pytest.raises(ValueError, match="reference is the host's choice"):
        Emulator({"links": 2, "reference": "up-up"})
    with pytest.raises(ValueError, match="3 angles for a rig of 2"):
        Emulator({}, start=(0.1, 0.2, 0.3))
    assert "--links" in _parser().format_help()

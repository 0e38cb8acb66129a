"""Protocol version 2 on the firmware emulator: the double rig over the serial link (issue 13)
and the solution's gains on each student's emulated rig (issue 12).

The device logic (:class:`labkit.rig.emulator.Firmware` with two links) is tested in-process,
tick by tick; the version and links checks of the host against in-process emulators on a
pty; the captures against emulator processes (``python -m labkit.rig.emulator``), which run in
real time: the durations here are a few seconds each, and the issue-12 rigs run side by side.
"""

from __future__ import annotations

import io
import math
import struct
import threading
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager

import numpy as np
import pytest
from _emu import Emulator, use_lab_file

from labkit.data import load_recording
from labkit.rig import RigError, open_rig, spec
from labkit.rig import protocol as P
from labkit.rig import serial as S
from labkit.rig.emulator import Emulator as InProcessEmulator
from labkit.rig.emulator import Firmware
from labkit.systems import double, double_design, double_rig

RATE = 500  # the double rig's loop rate (double_rig.CAPTURE_DEFAULTS, labkit.rig.spec)
TILT = math.radians(2.5)  # both links, as tests/test_double_rig.py
STEP = 2 * math.pi / spec.COUNTS_PER_REV


@pytest.fixture(autouse=True)
def lab_file(tmp_path_factory, monkeypatch):
    return use_lab_file(tmp_path_factory, monkeypatch)


# ------------------------------------------------------------------ the device, in-process


class Device:
    """A Firmware driven by hand (as tests/test_emulator.py's), one tick = 1/RATE s."""

    def __init__(self, **kwargs):
        kwargs.setdefault("noise", 0.0)
        self.fw = Firmware(rate=RATE, **kwargs)
        self.k = 0
        self.seq = 0
        self.samples = []
        (reply,) = self.send(P.Hello(1))
        assert isinstance(reply, P.HelloReply)

    def send(self, msg_or_bytes):
        data = msg_or_bytes if isinstance(msg_or_bytes, bytes) else P.encode(msg_or_bytes)
        self.fw.now_us = self.k * 1_000_000 // RATE
        return [P.decode(frame) for frame in self.fw.receive(data)]

    def command(self, cls, *args, **kwargs):
        self.seq += 1
        (reply,) = self.send(cls(self.seq, *args, **kwargs))
        assert reply.seq == self.seq
        return reply

    def tick(self, x, n=1):
        u = None
        for _ in range(n):
            u, frame = self.fw.tick(x, self.k * 1_000_000 // RATE)
            if frame is not None:
                self.samples.append(P.decode(frame))
            self.k += 1
        return u


def _nak(reply, reason, detail):
    return isinstance(reply, P.Nak) and (reply.reason, reply.detail) == (reason, detail)


def test_the_reference_byte_is_the_double_rigs_equilibria():
    assert set(P.DOUBLE_REFERENCES) == set(double.EQUILIBRIA)
    for name, bits in P.DOUBLE_REFERENCES.items():
        _, ref2, ref3 = double_rig.references(name)
        assert (ref2, ref3) == (math.pi * (bits & 1), math.pi * (bits >> 1 & 1)), name


def test_capabilities_say_the_links_and_the_wrong_law_is_refused():
    single, two = Device(), Device(links=2, counts_per_rev=4096)
    assert single.command(P.GetCapabilities) == P.Capabilities(1, 1, 0)
    assert two.command(P.GetCapabilities) == P.Capabilities(1, 2, 4096)
    six = (1.0, 2.0, 3.0, 0.1, 0.2, 0.3)
    assert _nak(single.command(P.SetDoubleGains, *six, "up-up"), P.NakReason.LINKS, 1)
    assert _nak(two.command(P.SetGains, 1.0, 2.0, 0.1, 0.2, "up"), P.NakReason.LINKS, 2)
    assert two.fw.gains == (0.0,) * 6 and single.fw.gains == (0.0,) * 4  # no effect
    assert isinstance(two.command(P.SetDoubleGains, *six, "up-down"), P.Ack)
    assert two.fw.gains == tuple(np.float32(six)) and two.fw.reference == "up-down"
    # values labkit's encoder refuses, as a foreign host could send them
    V = P.PROTOCOL_VERSION
    for index, payload in ((3, struct.pack("<HffffffB", 9, 0, 0, math.nan, 0, 0, 0, 1)),
                           (7, struct.pack("<HffffffB", 9, *[0.0] * 6, 4))):
        body = bytes([V, P.MsgType.SET_DOUBLE_GAINS]) + payload
        (r,) = two.send(P.cobs_encode(body + P.crc16(body).to_bytes(2, "little")) + b"\x00")
        assert _nak(r, P.NakReason.BAD_VALUE, index)
    assert two.fw.reference == "up-down"


def test_the_six_state_law_runs_on_the_device_with_its_delay_and_wrap():
    d = Device(links=2)
    gains = (1.5, -2.0, 1.0, 0.25, -1.5, 2.0)  # |u| < the 10 V clamp for every reference
    d.command(P.SetDoubleGains, *gains, "up-up")
    d.command(P.SetLimits, 10.0, 2.0, 30.0, 40.0, 0.2)
    d.command(P.SetController, True)
    d.command(P.StartStream, 1)
    x = np.array([0.1, math.pi + 0.03 + 2 * math.pi, -0.02, 0.0, 0.0, 0.0])  # over the top once
    us = [d.tick(x) for _ in range(4)]
    y = [STEP * round(v / STEP) for v in x[:3]]
    g = [float(v) for v in np.float32(gains)]  # what the wire carries
    want = double_rig.state_feedback_law(g, y, (0.0, 0.0, 0.0), "up-up")
    # by hand: phi2 = theta2 - pi wrapped (the turn over the top gone), phi3 = theta3
    assert want == pytest.approx(-(g[0] * y[0] + g[1] * (y[1] - 3 * math.pi) + g[2] * y[2]))
    assert us[0] == 0.0 and us[1] == pytest.approx(want, abs=1e-9)  # one tick of delay
    s = d.samples[-1]
    assert isinstance(s, P.DoubleSample)
    assert (s.arm_counts, s.pendulum_counts, s.link2_counts) == tuple(
        round(v / STEP) for v in x[:3])
    assert s.voltage == pytest.approx(want, abs=5e-4)
    for name, (up2, up3) in (("down-down", (0, 0)), ("up-down", (1, 1)), ("down-up", (0, 1))):
        d.command(P.SetDoubleGains, *gains, name)  # at once, also with the controller on
        d.tick(x, 2)
        phi2 = math.remainder(y[1] - math.pi * up2, 2 * math.pi)
        phi3 = math.remainder(y[2] - math.pi * up3, 2 * math.pi)
        assert d.samples[-1].voltage == pytest.approx(
            -(g[0] * y[0] + g[1] * phi2 + g[2] * phi3), abs=5e-4), name


def test_the_double_rigs_interlocks_clamp_trip_watchdog_and_zeroing():
    d = Device(links=2)
    d.command(P.SetDoubleGains, 0.0, 0.0, 100.0, 0.0, 0.0, 0.0, "up-up")
    d.command(P.SetLimits, 2.0, 2.0, 30.0, 5.0, 0.2)
    d.command(P.SetController, True)
    d.command(P.StartStream, 1)
    x = np.array([0.0, math.pi, 0.3, 0.0, 0.0, 0.0])
    assert d.tick(x, 3) == -2.0 and d.samples[-1].faults & P.Fault.CLAMPED  # the clamp
    moving = np.array([0.0, math.pi, 0.3, 0.0, 0.0, 0.0])
    for _ in range(40):  # the second link alone speeds up: the pendulum speed trip
        moving[2] += 8.0 / RATE
        d.tick(moving)
    assert d.fw.faults & P.Fault.PENDULUM_SPEED and d.tick(moving) == 0.0
    assert not d.fw.controller
    assert _nak(d.command(P.SetController, True), P.NakReason.FAULT_ACTIVE,
                int(P.Fault.PENDULUM_SPEED))
    d.tick(moving, 40)  # at rest again (the filter settles): the fault can be cleared
    assert isinstance(d.command(P.ResetFault), P.Ack)
    # zeroing: the pendulum flag zeroes both links, with no jump in the filtered rates
    assert isinstance(d.command(P.ZeroEncoders, False, True), P.Ack)
    d.tick(moving)
    # (a jump of 0.3 rad would read as some 14 rad/s through the 50 rad/s filter)
    assert d.fw.angles == (0.0, 0.0, 0.0) and abs(d.fw.status()["theta3_dot"]) < 0.5
    # the watchdog: 200 ms without a frame with the output on latches WATCHDOG
    d.command(P.SetController, True)
    d.tick(moving, int(0.25 * RATE))
    assert d.fw.faults & P.Fault.WATCHDOG and not d.fw.controller and not d.fw.streaming


def test_a_version_1_firmware_answers_hello_only():
    d = Device(protocol_version=1)
    (reply,) = d.send(P.Hello(7))
    assert reply.protocol_version == 1  # HELLO_REPLY keeps its layout: any host reads this
    assert _nak(d.command(P.Ping), P.NakReason.VERSION, 1)


# -------------------------------------------------------- the host's checks, in-process pty


@contextmanager
def running(options, **kwargs):
    """An in-process emulator serving on a pty from a thread; yields its device path."""
    emu = InProcessEmulator(options, out=io.StringIO(), err=io.StringIO(), **kwargs)
    emu.warm_up()
    path = emu.open_pty()
    def serve():
        try:
            emu.run()
        except SystemExit:  # how it stops (emu.stopping)
            pass

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield path
    finally:
        emu.stopping = True
        thread.join(10)
        emu.close()


def test_version_errors_both_ways_name_both_versions_and_what_to_update(monkeypatch):
    with running({"rate": 500}, protocol_version=1) as path:  # an old firmware
        with pytest.raises(RigError) as err:
            open_rig(f"serial://{path}", watchdog_timeout=1.0)
    text = str(err.value)
    assert "\n" not in text
    assert (f"the rig on {path} speaks protocol version 1; this labkit speaks version 2: "
            "update the rig's firmware to protocol version 2") in text
    # a host of version 1 (this driver with the version byte of version 1) on this firmware
    with running({"rate": 500}) as path:
        monkeypatch.setattr(P, "PROTOCOL_VERSION", 1)
        with pytest.raises(RigError) as err:
            open_rig(f"serial://{path}", watchdog_timeout=1.0)
    text = str(err.value)
    assert "\n" not in text
    assert ("speaks protocol version 2; this labkit speaks version 1: update labkit to a "
            "release that speaks protocol version 2") in text


def test_the_wrong_number_of_links_is_refused_both_ways(tmp_path):
    with running({"rate": 500}) as path:
        with pytest.raises(RigError, match=r"has 1 link .*links=2 asks for the double"):
            open_rig(f"serial://{path}", links=2, watchdog_timeout=1.0)
        with open_rig(f"serial://{path}", watchdog_timeout=1.0, recordings=tmp_path) as rig:
            assert rig.links == 1 and "links" not in rig.config
            with pytest.raises(RigError, match="Kp3 are the double rig's gains"):
                rig.set_gains(Kp1=1.0, Kp3=2.0)
    with running({"rate": 500, "links": 2}) as path:
        with pytest.raises(RigError, match=r"is the double pendulum .*links=1 asks for the "
                                           r"handout's single pendulum"):
            open_rig(f"serial://{path}", links=1, watchdog_timeout=1.0)
        with pytest.raises(ValueError, match=r"option\(s\) m0 are the single rig's"):
            open_rig(f"serial://{path}", m0=0.05, watchdog_timeout=1.0)
        with open_rig(f"serial://{path}", watchdog_timeout=1.0, links=2,
                      reference="up-down") as rig:
            assert rig.links == 2 and rig.config == {"pendulum": True, "links": 2,
                                                     "reference": "up-down"}
            with pytest.raises(ValueError, match="pendulum cannot change on the double rig"):
                rig.configure(pendulum=False)


def test_the_double_rigs_balancing_laws_need_a_tas_override_where_approval_is_required(
        tmp_path, monkeypatch):
    lab = tmp_path / "lab.toml"
    lab.write_text("[limits]\nwatchdog_timeout = 1.0\n\n[approval]\nrequired = true\n"
                   f"records = \"{tmp_path / 'approvals'}\"\n")
    monkeypatch.setenv("LABKIT_LAB_CONFIG", str(lab))
    with running({"rate": 500, "links": 2}) as path, open_rig(
            f"serial://{path}", recordings=tmp_path, reference="down-down") as rig:
        rig.set_gains(Kp1=1.0, Kd1=0.05)  # the arm alone about hanging: no balancing law
        rig.controller_on()
        rig.controller_off()
        rig.set_gains(Kp1=1.0, Kp3=2.0)
        with pytest.raises(S.approval_mod.ApprovalError, match=r"override='who and why'"):
            rig.controller_on()
        assert not rig.controller_enabled
        rig.configure(reference="up-up")
        rig.controller_on(override="TA jsmith: first test of the double rig")
        rec = rig.capture(0.02)
    assert "TA jsmith" in rec.meta["approval_override"] and rec.meta["Kp3"] == 2.0


# ----------------------------------------------------------- the double rig over the wire


@pytest.mark.slow
def test_lqr_balances_the_emulated_double_rig_and_it_is_the_simulated_one(tmp_path):
    """Issue 13: the default LQR of the student's double rig (labkit.systems.double_design),
    released from a 2.5 deg tilt of both links, at the rig's 500 Hz and the serial rig's
    default clamp of 5 V (labkit.rig.spec.SERIAL_VOLTAGE_CLAMP) - run by the device's own
    six-state law - balances; and the emulator is the simulated double rig of the same
    student, count for count."""
    emu = Emulator("--links", "2", "--student", "jdoe", "--rate", str(RATE), "--noise", "0")
    try:
        K = double_design.lqr(double_rig.equivalent_params("jdoe")).K[0]
        # float32 gains, as the wire carries them, so that sim:// runs the very same law
        gains = dict(zip(double.GAIN_NAMES, map(float, K.astype(np.float32)), strict=True))
        start = tuple(float(v) for v in double_design.tilted_state(TILT, TILT)[:3])
        clamp = spec.SERIAL_VOLTAGE_CLAMP
        emu.ask("hold {} {} {}".format(*start))  # the hand: released when the capture starts
        with open_rig(emu.url, recordings=tmp_path, watchdog_timeout=1.0,
                      voltage_clamp=clamp) as rig:
            assert rig.links == 2 and rig.rate == RATE
            rig.set_gains(**gains)
            rig.controller_on()
            got = rig.capture(3.0, start=start)
            # the interlocks of the double rig: a pendulum speed limit below what the falling
            # links reach trips the device (not only the host), motor 0 V
            rig.controller_off()
        with open_rig(emu.url, recordings=tmp_path, watchdog_timeout=1.0,
                      pendulum_speed_limit=1.0) as rig:
            with pytest.raises(S.RigFault, match="PENDULUM_SPEED") as trip:
                rig.capture(3.0)
        status = emu.status()
    finally:
        emu.kill()
    assert trip.value.faults & P.Fault.PENDULUM_SPEED
    assert status["faults"] & P.Fault.PENDULUM_SPEED and status["voltage"] == 0.0
    # a double recording, in the labkit format, loaded back by labkit.data
    assert got == load_recording(got.meta["file"]) and not got.incomplete
    assert list(got.frame.columns) == ["t", *double.STATE_NAMES, "u"]
    m = got.meta
    assert (m["links"], m["reference"], m["controller"], m["experiment"]) == (
        2, "up-up", True, "closed_loop")
    assert [m[k] for k in double.GAIN_NAMES] == list(gains.values())
    assert "frames_lost" not in m and "link_errors" not in m
    x = got.frame[list(double.STATE_NAMES)].to_numpy()
    dev = np.abs(double.deviation(x))
    assert dev[:, 1:3].max() < 0.3 and dev[-250:, 1:3].max() < 0.02  # balanced in the end
    assert np.abs(got.frame["u"]).max() <= clamp
    assert np.abs(got.frame["u"]).max() > 0.5 * clamp  # the clamp mattered, nearly
    with open_rig(f"sim://?links=2&student=jdoe&rate={RATE}&noise=0&u_max={clamp}") as sim:
        sim.set_gains(**gains)
        sim.controller_on()
        want = sim.capture(3.0, start=start)
    cols = ["t", "theta1", "theta2", "theta3"]
    np.testing.assert_array_equal(got.frame[cols], want.frame[cols])
    for col, tol in (("theta1_dot", 1e-5), ("theta2_dot", 1e-5), ("theta3_dot", 1e-5),
                     ("u", 0.0005 + 1e-9)):  # float32 and mV on the wire
        assert np.abs(got.frame[col] - want.frame[col]).max() <= tol, col


# ------------------------------------------------- issue 12: the key's gains, emulated rigs

#: Three ids the issue names (tests/test_key.py): the solution pipeline for each (labkit.key,
#: a few seconds of CPU each) and the key's 5 s capture on each one's emulated rig (500 Hz, the
#: simulated rig's rate), each capture running while the next id's pipeline computes.
KEY_IDS = ("jdoe", "asmith", "bchen")


@pytest.mark.slow
def test_the_keys_gains_balance_each_students_emulated_rig(tmp_path):
    from labkit import key

    emus = [Emulator("--student", sid, "--rate", str(RATE), "--start",
                     f"0,{math.pi + key.TILT!r}", wait=False) for sid in KEY_IDS]
    try:
        def balance(emu, row):
            url = f"{emu.ready().url}?watchdog_timeout=1.0&recordings={tmp_path / row['student']}"
            gains = {k: row[k] for k in ("Kp1", "Kp2", "Kd1", "Kd2")}
            return key._balanced_on_rig(url, gains, row["u_max"])  # the key's own judgement

        rows, runs = [], []
        with ThreadPoolExecutor(len(emus)) as pool:
            for emu, sid in zip(emus, KEY_IDS, strict=True):
                rows.append(key.solve_student(sid))  # while the rigs before it balance
                runs.append(pool.submit(balance, emu, rows[-1]))
            results = [run.result() for run in runs]
        for row in rows:
            assert row["error"] is None and row["balances_rig"], row  # sim://, as the key says
    finally:
        for emu in emus:
            emu.kill()
    for sid, row, (ok, peak) in zip(KEY_IDS, rows, results, strict=True):
        assert ok, (sid, peak)
        assert 0.3 * row["u_max"] < peak <= row["u_max"]
        assert peak == pytest.approx(row["rig_peak_u"], rel=0.2)  # the same student's rig
    assert len({round(row["Kp2"], 6) for row in rows}) == len(KEY_IDS)  # each its own gains

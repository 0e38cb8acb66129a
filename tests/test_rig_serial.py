"""Tests of the serial rig (labkit/rig/serial.py) against the firmware emulator on a pty.

The emulator runs as a subprocess (``python -m labkit.rig.emulator``), exactly as a student
without hardware would run it; every fixture kills its processes. Safety is checked from
the device's side: the emulator's ``status`` says what the motor gets and which faults are
latched. "No WATCHDOG latched after the host left" proves the host zeroed the output itself,
because the watchdog latches only when it has to switch an enabled output off.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from datetime import datetime
from pathlib import Path

import numpy as np
import pytest
from _emu import Emulator, host, use_lab_file, wait_for

from labkit.data import load_recording
from labkit.rig import RigError
from labkit.rig import open_rig as _open_rig
from labkit.rig import protocol as P
from labkit.rig import serial as S

WD = int(P.Fault.WATCHDOG)


def open_rig(url, **options):
    """labkit.rig.open_rig with a 1 s watchdog: a loaded CI machine may pause this process
    for longer than the default 200 ms. The watchdog tests open their rigs themselves."""
    options.setdefault("watchdog_timeout", 1.0)
    return _open_rig(url, **options)


@pytest.fixture(autouse=True)
def lab_file(tmp_path_factory, monkeypatch):
    return use_lab_file(tmp_path_factory, monkeypatch)


@pytest.fixture(scope="module")
def shared_device():
    emu = Emulator("--student", "jdoe")
    yield emu
    emu.kill()


@pytest.fixture
def shared(shared_device):
    """The module's emulator, handed to each test at rest with no fault latched (a test that
    fails leaves the next one a clean rig)."""
    yield shared_device
    if shared_device.proc.poll() is None and shared_device.status()["faults"]:
        shared_device.ask("hold 0 0")
        with _open_rig(shared_device.url, watchdog_timeout=1.0) as rig:
            rig.reset_fault()
        shared_device.ask("release")


# ---------------------------------------------------------------------- happy path


def test_notebook_flow_through_the_serial_code_path(shared, tmp_path):
    folder = tmp_path / "recordings"
    with open_rig(shared.url, recordings=folder, l1=0.085) as rig:
        assert rig.rate == 1000.0 and rig.info["loop_rate"] == 1000
        shared.ask("hold 0.5 0.2")  # the student's hand: released when the capture starts
        rig.set_gains(Kp1=2.0, Kd1=0.05)
        rig.controller_on()
        rec = rig.capture(2.0, start=(0.5, 0.2))
        again = rig.capture(0.5)
    files = sorted(folder.iterdir())
    assert [f.name[16:] for f in files] == ["free_response-trial001.csv",
                                            "free_response-trial002.csv"]
    assert rec == load_recording(files[0]) and again == load_recording(files[1])
    f = rec.frame
    assert len(f) == 2001 and list(f.columns) == ["t", "theta1", "theta2", "theta1_dot",
                                                  "theta2_dot", "u"]
    np.testing.assert_array_equal(f["t"], np.arange(2001) / 1000)  # the rig's clock
    assert f["theta1"].iloc[0] == pytest.approx(0.5, abs=3 * 2 * math.pi / 2048)
    assert f["theta2"].iloc[0] == pytest.approx(0.2, abs=3 * 2 * math.pi / 2048)
    # handout eq. (17) on the rig, one loop tick of delay, sent in mV
    pd = -(2.0 * f["theta1"] + 0.05 * f["theta1_dot"]).to_numpy()
    assert np.abs(f["u"].to_numpy()[1:] - pd[:-1]).max() <= 0.0006
    assert abs(f["theta1"].iloc[-1]) < 0.1 * 0.5  # the PD law brought the arm back
    m = rec.meta
    assert (m["controller"], m["Kp1"], m["Kd1"], m["rig"], m["trial"], m["l1"]) == (
        True, 2.0, 0.05, f"serial:{shared.path}", 1, 0.085)
    assert "(0.5, 0.2)" in m["start"] and "frames_lost" not in m and not rec.incomplete
    assert again.meta["trial"] == 2 and again.frame["t"].iloc[0] == 0.0


def test_angles_use_the_counts_per_revolution_of_the_handshake(emulator, tmp_path):
    emu = emulator("--counts-per-rev", "500", "--noise", "0", "--start", "1.0,0.5")
    with open_rig(emu.url, recordings=tmp_path) as rig:
        assert rig.info["arm_counts_per_rev"] == 500
        rec = rig.capture(0.01)
    step = 2 * math.pi / 500
    assert rec.frame["theta1"].iloc[0] == step * round(1.0 / step)  # 80 counts
    assert rec.frame["theta2"].iloc[0] == step * round(0.5 / step)
    with open_rig(emu.url, recordings=tmp_path, decimation=4) as rig:  # every 4th loop
        assert rig.rate == 250.0
        rec = rig.capture(0.1)
    assert rec.rate == 250.0 and len(rec) == 26
    np.testing.assert_array_equal(rec.t, np.arange(26) / 250)


def test_default_file_names_never_overwrite(shared, tmp_path, monkeypatch):
    class Frozen(datetime):
        @classmethod
        def now(cls, tz=None):
            return datetime(2026, 9, 14, 10, 31, 7, tzinfo=tz)

    monkeypatch.setattr(S, "datetime", Frozen)
    names = []
    for _ in range(2):  # two sessions, both trial 1, in the same second
        with open_rig(shared.url, recordings=tmp_path) as rig:
            names.append(rig.capture(0.01) and sorted(p.name for p in tmp_path.iterdir()))
    assert names[-1] == ["20260914-103107-free_response-trial001-2.csv",
                         "20260914-103107-free_response-trial001.csv"]
    target = tmp_path / "mine.csv"
    target.write_text("precious")
    with open_rig(shared.url, recordings=tmp_path) as rig:
        with pytest.raises(FileExistsError, match="never overwrites"):
            rig.capture(0.01, path=target)
        assert rig.capture(0.01, path=tmp_path / "new.csv") == load_recording(tmp_path / "new.csv")
    assert target.read_text() == "precious"


def test_a_second_kernel_gets_an_error_naming_the_holder(shared, procs):
    rig = open_rig(shared.url)
    try:
        with pytest.raises(S.PortBusy, match="same Python process"):
            open_rig(shared.url)
        other = host(procs, """
            import sys
            from labkit.rig import open_rig
            try:
                open_rig("serial://" + sys.argv[1])
            except Exception as exc:
                print(type(exc).__name__, exc)
            """, shared.path)
        text = other.line(timeout=60)
        assert text.startswith("PortBusy") and f"process {os.getpid()}" in text
        assert "in use" in text and "rig.close()" in text
    finally:
        rig.close()
    with open_rig(shared.url) as again:  # free again once closed
        assert again.ping() < 0.5


def test_open_errors_are_clear(shared, tmp_path):
    with pytest.raises(RigError, match="cannot open the serial port /dev/nonexistent-rig"):
        open_rig("serial:///dev/nonexistent-rig")
    with pytest.raises(ValueError, match="unknown option.*colour.*valid: voltage_clamp"):
        open_rig(shared.url, colour="red")
    with pytest.raises(ValueError, match="option watchdog_timeout must be >= 0.01"):
        open_rig(shared.url, watchdog_timeout=0.001)
    with pytest.raises(ValueError, match="voltage_clamp = 12 V would loosen a safety limit: "
                                         "the most allowed is 10 V .the lab configuration "
                                         "file .*lab.toml"):
        open_rig(shared.url, voltage_clamp=12)
    master, slave = os.openpty()  # a port with no firmware behind it
    try:
        t0 = time.monotonic()
        with pytest.raises(RigError, match="no HELLO_REPLY .* within 3 s"):
            open_rig(f"serial://{os.ttyname(slave)}")
        assert 2.9 < time.monotonic() - t0 < 60  # it tried for 3 s, then gave up
    finally:
        os.close(master)
        os.close(slave)
    with open_rig(shared.url) as rig:  # the failed attempts left the port free
        assert rig.faults == 0


# -------------------------------------------------------------------------- safety


def test_voltage_clamp_on_the_host_and_on_the_rig(shared, tmp_path):
    shared.ask("hold 0 0")  # the hand holds the arm (until the capture starts): no trip
    with open_rig(shared.url, recordings=tmp_path, pendulum=False, voltage_clamp=5.0) as rig:
        rig.set_voltage(8.0)
        assert rig.voltage == 5.0 and shared.status()["u_ff"] == 5.0  # the host clamped it
        rec = rig.capture(0.02)
        assert (rec.u == 5.0).all() and list(rec.frame.columns) == ["t", "theta1",
                                                                    "theta1_dot", "u"]
        rig.set_voltage(-1.0)
    shared.ask("hold 0 0")
    with open_rig(shared.url, recordings=tmp_path, voltage_clamp=8.0) as rig:
        rig.set_voltage(9.0)
        assert shared.status()["u_ff"] == 8.0 and shared.status()["clamp"] == 8.0
        rig.set_voltage(0.0)
    shared.ask("hold 0 0")


def test_a_trip_during_a_capture_latches_until_reset(emulator, tmp_path):
    emu = emulator()
    with open_rig(emu.url, recordings=tmp_path) as rig:
        rig.set_voltage(3.0)
        with pytest.raises(S.RigFault, match="tripped ARM_ANGLE") as info:
            rig.capture(3.0)
        exc = info.value
        assert exc.faults == P.Fault.ARM_ANGLE and "reset_fault" in str(exc)
        rec = exc.recording
        assert rec.incomplete and rec.meta["faults"] == "ARM_ANGLE"
        assert load_recording(exc.path) == rec and str(exc.path) in str(exc)
        assert abs(rec.frame["theta1"].iloc[-1]) > 2.5 and rec.u[-1] == 0.0
        assert (rec.u[:-2] == 3.0).all() and 0.2 < rec.duration < 1.0
        assert not rig.controller_enabled and rig.voltage == 0.0
        with pytest.raises(S.RigFault, match="latched fault ARM_ANGLE"):
            rig.controller_on()
        with pytest.raises(S.RigFault, match="move the arm back"):
            rig.reset_fault()  # the arm coasted on, beyond the limit
        emu.ask("hold 0 0")  # the hand brings it back
        time.sleep(0.02)
        rig.reset_fault()
        assert rig.faults == 0 and emu.status()["faults"] == 0
        emu.ask("release")
        rig.reconnect()  # a new session after the fault
        rig.set_gains(Kp1=1.0)
        rig.controller_on()
        assert not rig.capture(0.2).incomplete


def test_host_side_checks_stop_a_firmware_that_does_not_trip(emulator, tmp_path):
    emu = emulator("--disable-safety")
    with open_rig(emu.url, recordings=tmp_path, voltage_clamp=5.0) as rig:
        rig.set_voltage(3.0)
        with pytest.raises(S.RigFault, match="host-side trip.*arm angle limit") as info:
            rig.capture(3.0)
        assert info.value.faults == 0 and "arm angle" in info.value.host_trip
        assert abs(info.value.recording.frame["theta1"].iloc[-1]) > 2.5
        st = emu.status()
        assert st["u_ff"] == 0.0 and not st["controller"] and st["faults"] == 0
        emu.ask("hold 0.5 0")
        rig.set_gains(Kp1=50.0)  # asks for -25 V; this firmware applies its 10 V maximum
        rig.controller_on()
        with pytest.raises(S.RigFault, match="voltage clamp 5 V") as info:
            rig.capture(1.0)
        exc = info.value  # the first sample tripped: kept, though too short to load
        assert "1 sample recorded (the trip) is saved in" in str(exc) and exc.recording is None
        text = exc.path.read_text()
        assert "incomplete: true" in text and len(text.strip().splitlines()[-1].split(",")) == 6
        assert not emu.status()["controller"]


def _stopped(pid):
    with open(f"/proc/{pid}/stat") as f:
        return f.read().rsplit(")", 1)[1].split()[0] == "T"


def test_watchdog_trips_within_250_ms_when_the_host_goes_silent(emulator, procs):
    emu = emulator()
    emu.ask("hold 0 0")  # the arm held: the 0.3 V cannot drive it to a trip meanwhile
    frozen = host(procs, """
        import os, signal, sys
        from labkit.rig import open_rig
        rig = open_rig("serial://" + sys.argv[1], watchdog_timeout=0.2)
        rig.set_voltage(0.3)
        print("ready", flush=True)
        os.kill(os.getpid(), signal.SIGSTOP)  # a hung kernel: no keepalive any more
        """, emu.path)
    assert frozen.line(timeout=60) == "ready"
    wait_for(lambda: _stopped(frozen.proc.pid), what="the host to freeze")
    wait_for(lambda: emu.status()["faults"] & WD, timeout=3, what="the watchdog")
    st = emu.status()
    assert st["u_ff"] == 0.0 and st["voltage"] == 0.0 and not st["streaming"]
    silent = st["watchdog_expired_us"] - st["last_rx_us"]  # on the emulator's clock
    assert 200_000 < silent <= 250_000
    frozen.kill()
    with open_rig(emu.url) as rig:  # a new kernel finds the fault and clears it
        with pytest.raises(S.RigFault, match="WATCHDOG.*heard nothing from this host"):
            rig.set_voltage(0.2)
        rig.reset_fault()
        rig.set_voltage(0.2)
        assert emu.status()["u_ff"] == 0.2


SIGINT_HOST = """
    import os, signal, sys, time
    # a process started in the background inherits SIGINT ignored (and Python then installs
    # no KeyboardInterrupt handler): set the handler this test needs
    signal.signal(signal.SIGINT, signal.default_int_handler)
    from labkit.rig import open_rig
    rig = open_rig("serial://" + sys.argv[1])
    rig.set_voltage(0.3)
    if sys.argv[2] == "sigint":
        try:
            print("ready", flush=True)
            time.sleep(30)
        except KeyboardInterrupt:
            print("interrupted", flush=True)
            os._exit(0)  # no clean-up: only the SIGINT handler can have zeroed the motor
    print("ready", flush=True)
    if sys.argv[2] == "crash":
        os._exit(0)  # the negative control: nobody zeroes the motor, the watchdog latches
    # "exit": the script ends without closing the rig; interpreter exit must zero it
    """


@pytest.mark.parametrize("how", ["close", "exception", "method_error", "sigint", "exit",
                                 "crash"])
def test_zero_volts_on_close_exception_sigint_and_exit(shared, procs, how):
    before = shared.status()
    assert before["faults"] == 0
    if how in ("close", "exception", "method_error"):
        rig = _open_rig(shared.url)  # the default 200 ms watchdog: waited for below
        rig.set_voltage(0.3)
        assert shared.status()["u_ff"] == 0.3
        if how == "close":
            rig.close()
        elif how == "exception":
            with pytest.raises(ZeroDivisionError), rig:
                1 / 0  # noqa: B018
        else:
            with pytest.raises(ValueError, match="whole number of samples"):
                rig.capture(0.0015)
            st = shared.status()  # still connected: zeroed at once
            assert st["u_ff"] == 0.0 and st["faults"] == 0
            rig.close()
    else:
        child = host(procs, SIGINT_HOST, shared.path, how)
        assert child.line(timeout=60) == "ready"
        if how == "sigint":
            child.proc.send_signal(signal.SIGINT)
            assert child.line(timeout=10) == "interrupted"
        child.proc.wait(20)
    # the host is gone: wait for the watchdog to expire after its last frame (a busy machine
    # may have let it expire once before, while the host was still connecting)
    def expired_after_the_host(st):
        return st["watchdog_expired_us"] is not None and (
            st["watchdog_expired_us"] > st["last_rx_us"])

    wait_for(lambda: expired_after_the_host(shared.status()), what="the watchdog to expire")
    st = shared.status()
    assert st["watchdog_expiries"] > before["watchdog_expiries"]
    assert st["u_ff"] == 0.0 and not st["controller"]
    if how == "crash":
        assert st["faults"] == WD  # what happens without the host's clean-up
        with open_rig(shared.url) as rig:
            rig.reset_fault()
    else:
        assert st["faults"] == 0, how


def _interrupt_me():
    os.kill(os.getpid(), signal.SIGINT)
    time.sleep(5)


def test_an_interrupt_between_rig_calls_leaves_host_and_rig_agreeing(shared, tmp_path):
    # the handler this test needs, whatever pytest inherited (SIGINT ignored in a background
    # job): the rig's handler chains to it
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        _interrupt_between_calls(shared, tmp_path)
    finally:
        signal.signal(signal.SIGINT, previous)


def _interrupt_between_calls(shared, tmp_path):
    with open_rig(shared.url, recordings=tmp_path, pendulum=False) as rig:
        rig.set_gains(Kp1=2.0)
        rig.controller_on()
        assert shared.status()["controller"]
        with pytest.raises(KeyboardInterrupt):  # the kernel's interrupt, outside a rig call
            _interrupt_me()
        wait_for(lambda: not shared.status()["controller"], timeout=2, what="controller off")
        assert shared.status()["u_ff"] == 0.0
        assert not rig.controller_enabled and rig.voltage == 0.0  # the host agrees
        rec = rig.capture(0.05)
    assert rec.meta["controller"] is False and rec.meta["experiment"] == "other"
    assert (rec.u == 0.0).all()


def test_the_added_mass_radius_is_left_out_when_unknown(shared, tmp_path):
    with open_rig(shared.url, recordings=tmp_path, m0=0.05) as rig:  # no l1, no r0
        assert rig.config["r0"] is None
        assert "r0" not in rig.capture(0.01).meta  # not 0 m: the analysis takes the arm tip
        rig.configure(r0=0.05)
        assert rig.capture(0.01).meta["r0"] == 0.05
    with open_rig(shared.url, recordings=tmp_path, m0=0.05, l1=0.085) as rig:
        assert rig.capture(0.01).meta["r0"] == 0.085  # the arm tip, as on the sim rig


def test_a_lost_start_stream_ack_never_splices_two_streams(shared, tmp_path, monkeypatch):
    with open_rig(shared.url, recordings=tmp_path) as rig:
        link = rig._link
        route = link._route
        lost = []

        def lose_first_start_ack(msg):
            if isinstance(msg, P.Ack) and msg.command == P.MsgType.START_STREAM and not lost:
                lost.append(msg)  # the rig streams, but the host never hears the ACK
                return
            route(msg)

        monkeypatch.setattr(link, "_route", lose_first_start_ack)
        rec = rig.capture(0.5)
    assert lost and len(rec) == 501 and "frames_lost" not in rec.meta
    np.testing.assert_array_equal(rec.t, np.arange(501) / 1000)  # one stream, no hole


def test_the_serial_rig_never_adds_the_pd_law_to_a_voltage(shared):
    with open_rig(shared.url) as rig:
        rig.set_voltage(1.0)
        with pytest.raises(RigError, match="open-loop voltage is set"):
            rig.controller_on()
        st = shared.status()
        assert not st["controller"] and st["u_ff"] == 0.0  # and the error zeroed the output


# --------------------------------------------------------------- fault injection


def test_corrupted_and_dropped_bytes_are_counted_never_interpolated(emulator, tmp_path):
    emu = emulator("--corrupt-rate", "0.03", "--drop-rate", "0.03", "--fault-seed", "3")
    with open_rig(emu.url, recordings=tmp_path) as rig:  # commands get through by resending
        rig.set_gains(Kp1=1.0)
        rig.controller_on()
        rec = rig.capture(1.0)
        assert rig.link_stats()["bad_crc"] + rig.link_stats()["malformed"] > 0
    lost = rec.meta["frames_lost"]
    assert 10 < lost < 200 and len(rec) + lost == 1001
    ticks = rec.t * 1000
    np.testing.assert_array_equal(ticks, np.round(ticks))  # only real samples, on their ticks
    missing = sorted(set(range(1001)) - set(np.round(ticks).astype(int)))
    assert len(missing) == lost
    gaps = rec.meta["gaps"]
    assert gaps.startswith(f"{int((np.diff(missing) > 1).sum()) + 1} gap(s): seq {missing[0]} ")
    assert "corrupt frames dropped" in rec.meta["link_errors"]
    st = emu.status()
    assert st["tx_corrupted"] > 0 and st["tx_dropped_bytes"] > 0
    assert st["tx_corrupted"] + st["tx_dropped_bytes"] >= 0.5 * lost  # (a lost 0x00 costs 2)


def test_emulator_killed_mid_capture_then_reconnect(emulator, procs, tmp_path):
    emu = emulator()
    with open_rig(emu.url, recordings=tmp_path) as rig:
        killer = threading.Timer(0.6, emu.proc.kill)
        killer.start()
        try:
            with pytest.raises(S.RigDisconnected) as info:
                rig.capture(5.0)
        finally:
            killer.cancel()
        exc = info.value
        assert str(exc.path) in str(exc) and "allow_incomplete=True" in str(exc)
        assert 200 < exc.rows < 2000 and len(exc.recording) == exc.rows
        assert exc.recording.incomplete
        assert load_recording(exc.path, allow_incomplete=True) == exc.recording
        with pytest.raises(S.RigDisconnected):
            rig.set_voltage(0.1)
        fresh = emulator()  # the rig comes back (here on a new pty)
        rig.reconnect(fresh.path)
        assert len(rig.capture(0.1)) == 101


def test_a_killed_kernel_leaves_a_valid_partial_recording(shared, procs, tmp_path):
    child = host(procs, """
        import sys
        from labkit.rig import open_rig
        rig = open_rig("serial://" + sys.argv[1], recordings=sys.argv[2])
        print("ready", flush=True)
        rig.capture(10.0)
        """, shared.path, str(tmp_path))
    assert child.line(timeout=60) == "ready"
    wait_for(lambda: list(tmp_path.iterdir()), what="the recording file")
    time.sleep(1.2)
    child.proc.kill()  # a kernel restart: no clean-up at all
    child.proc.wait(10)
    (file,) = tmp_path.iterdir()
    rec = load_recording(file, allow_incomplete=True)
    assert rec.incomplete and 1.2 - 0.5 < rec.duration < 10.0  # flushed at least every 0.5 s
    assert isinstance(file, Path) and "incomplete: true" in file.read_text()


def test_the_hardware_driver_loads_no_simulation_code():
    code = ("import sys; import labkit.rig.serial; "
            "print(sorted(m for m in ('numba', 'labkit.simulate', 'labkit.rig.sim', "
            "'labkit.rig.emulator') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=60)
    assert out.stdout.strip() == "[]"

"""Issue 10 on the firmware emulator: defaults that work, the lab's limits, design approval,
the host side of the link (signals, one capture at a time, state after a trip).

Safety is judged from the device's side (the emulator's ``status``): what the motor gets and
which faults are latched. Faults are injected on the emulator (the emergency stop, a host
that holds the GIL, a killed or signalled host).
"""

from __future__ import annotations

import json
import math
import re
import signal
import sys
import threading
import time

import numpy as np
import pytest
from _emu import host, wait_for

from labkit import datasets, design, model
from labkit.data import list_recordings
from labkit.rig import RigError, active_clamp, approval, limits, open_rig, spec
from labkit.rig import protocol as P
from labkit.rig import serial as S

WD = int(P.Fault.WATCHDOG)


def _lab(tmp_path, monkeypatch, text):
    path = tmp_path / "lab.toml"
    path.write_text(text)
    monkeypatch.setenv("LABKIT_LAB_CONFIG", str(path))
    return path


@pytest.fixture
def no_lab(monkeypatch):
    monkeypatch.delenv("LABKIT_LAB_CONFIG", raising=False)
    if limits.DEFAULT_PATH.exists():  # pragma: no cover - a machine with a lab file
        pytest.skip(f"{limits.DEFAULT_PATH} exists on this machine")


@pytest.fixture(scope="module")
def solution():
    """The identified model and notebook 03's design A (poles at zeta 0.7/0.9, 6/12 rad/s)."""
    p = datasets.load_identified().params
    A, B = model.linearize(p, "up")
    K = design.place(A, B, design.poles_from_specs([0.7, 0.9], [6.0, 12.0]))
    return p, design.rig_gains(K, p.Km), A, B


# ---------------------------------------------------------------------- defaults


def test_each_back_end_captures_with_no_options_at_all(emulator, tmp_path, monkeypatch,
                                                       capsys, no_lab):
    with open_rig() as rig:
        assert len(rig.capture(0.1)) == 51
    emu = emulator()
    monkeypatch.chdir(tmp_path)  # the notebook's folder
    with open_rig(emu.url) as rig:
        first = rig.capture(0.05)
        second = rig.capture(0.05)
    folder = (tmp_path / "recordings").resolve()
    for rec in (first, second):
        assert len(rec) == 51
        assert rec.meta["file"].startswith(str(folder))  # named in the return value
    out = capsys.readouterr().out
    assert out.count(f"saved in {folder}") == 1  # printed once
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        p.rsplit("/", 1)[1] for p in (first.meta["file"], second.meta["file"]))


# ------------------------------------------------------------------------ limits


def test_the_lab_file_sets_the_limits_and_students_only_tighten(emulator, tmp_path,
                                                                monkeypatch):
    emu = emulator()
    lab = _lab(tmp_path, monkeypatch, "[limits]\nvoltage_clamp = 15.0\narm_angle_limit = 2.0\n"
               "watchdog_timeout = 0.5\n[approval]\nrequired = false\n")
    with open_rig(emu.url, recordings=tmp_path) as rig:
        # the clamp is also capped by the rig's max_voltage from the handshake (10 V)
        assert rig.limits == {"voltage_clamp": 10.0, "arm_angle_limit": 2.0,
                              "arm_speed_limit": 30.0, "pendulum_speed_limit": 40.0,
                              "watchdog_timeout": 0.5}
        assert emu.status()["arm_angle_limit"] == 2.0 and active_clamp(rig) == 10.0
        assert "lab.toml" in rig.capture(0.01).meta["limits"]
    with open_rig(emu.url, recordings=tmp_path, voltage_clamp=4, arm_angle_limit=1.5) as rig:
        assert rig.limits["voltage_clamp"] == 4.0 and emu.status()["arm_angle_limit"] == 1.5
    with pytest.raises(ValueError, match=f"arm_angle_limit = 3 rad would loosen.*most allowed "
                                         f"is 2 rad .the lab configuration file {lab}"):
        open_rig(emu.url, arm_angle_limit=3)
    with pytest.raises(ValueError, match="voltage_clamp = 12 V would loosen.*rig's "
                                         "max_voltage 10 V"):
        open_rig(emu.url, voltage_clamp="12")  # from the URL query, as text
    monkeypatch.delenv("LABKIT_LAB_CONFIG")
    if not limits.DEFAULT_PATH.exists():
        with pytest.raises(ValueError, match="voltage_clamp = 10 V would loosen.*safe "
                                             "defaults .no lab configuration file"):
            open_rig(f"{emu.url}?voltage_clamp=10&arm_angle_limit=1000")
        assert active_clamp() == spec.SERIAL_VOLTAGE_CLAMP == 5.0


@pytest.mark.parametrize(("text", "match"), [
    ("[limits]\nvoltage_clamp = -1\n", r"\[limits\] voltage_clamp must be a number > 0 in V"),
    ("[limits]\nclamp = 5\n", r"unknown key\(s\) clamp in \[limits\]; valid: voltage_clamp"),
    ("[limit]\n", r"unknown section\(s\) limit"),
    ("[limits]\nwatchdog_timeout = 5\n", "watchdog_timeout must be from 0.01 to 1 s"),
    ("[approval]\nrequired = 'no'\n", r"\[approval\] required must be true or false"),
    ("[limits\n", "not valid TOML"),
])
def test_a_bad_lab_file_is_named_with_what_is_wrong(tmp_path, text, match):
    path = tmp_path / "lab.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=f"lab configuration file {path}: .*{match}"):
        limits.lab_config(path)


def test_a_missing_lab_file_named_by_the_environment_is_an_error(tmp_path, monkeypatch):
    monkeypatch.setenv("LABKIT_LAB_CONFIG", str(tmp_path / "nope.toml"))
    with pytest.raises(ValueError, match="LABKIT_LAB_CONFIG names .*nope.toml, which is not"):
        limits.lab_config()


# ---------------------------------------------------------------------- approval


def test_approval_criteria_on_the_students_model(solution, tmp_path):
    p, gains, A, B = solution
    ok = approval.approve(p, gains, student="jdoe", rate=1000, clamp=5.0, folder=tmp_path)
    assert ok.passed and ok.failures == () and ok.path.parent == tmp_path
    assert ok.numbers["spectral_radius"] < 1 and all(ok.numbers["recovered"])
    record = json.loads(ok.path.read_text())
    assert record["gains"] == gains and record["digest"] == ok.digest
    assert record["params"]["m1"] == p.m1 and record["clamp"] == 5.0
    cases = {
        "wrong sign": ({k: -v for k, v in gains.items()}, "sampled loop unstable.*signs"),
        "too large": ({k: 30 * v for k, v in gains.items()}, "bandwidth"),
        "too slow": (design.rig_gains(design.place(A, B, [-0.5] * 4), p.Km),
                     "sampled loop unstable.*slow|not recovered"),
        "saturating": (design.rig_gains(design.place(A, B, [-20, -22, -24, -26]), p.Km),
                       "saturation|not recovered"),
    }
    for name, (bad, why) in cases.items():
        res = approval.approve(p, bad, student="jdoe", rate=1000, clamp=5.0, folder=tmp_path)
        assert not res.passed and res.path is None, name
        assert any(re.search(why, f) for f in res.failures), (name, res.failures)
    assert list(tmp_path.iterdir()) == [ok.path]  # failures write nothing
    # the discrete loop matrix is the sampled loop: with a fast filter, no delay and a high
    # rate its spectral radius tends to exp(max Re(s) T) of the continuous design
    Au, Bu = model.linearize(p, "up", input="voltage")
    M = approval.sampled_loop_matrix(Au, Bu, gains, rate=20000, delay=0, velocity_cutoff=1e5)
    poles = design.closed_loop_poles(Au, Bu, [[gains[k] for k in ("Kp1", "Kp2", "Kd1", "Kd2")]])
    assert max(abs(np.linalg.eigvals(M))) == pytest.approx(
        math.exp(max(poles.real) / 20000), abs=2e-5)


def _approval_lab(tmp_path, monkeypatch):
    records = tmp_path / "approvals"
    _lab(tmp_path, monkeypatch, f"[limits]\nwatchdog_timeout = 1.0\n[approval]\n"
         f"records = '{records}'\n")
    return records


def test_the_serial_rig_runs_balancing_gains_only_with_an_approval(emulator, solution,
                                                                   tmp_path, monkeypatch):
    p, gains, A, B = solution
    records = _approval_lab(tmp_path, monkeypatch)
    emu = emulator("--start", f"0,{math.pi + 0.05}")
    bad = {"wrong sign": {k: -v for k, v in gains.items()},
           "too large": {k: 30 * v for k, v in gains.items()},
           "too slow": design.rig_gains(design.place(A, B, [-0.5] * 4), p.Km)}
    with open_rig(emu.url, recordings=tmp_path, student="jdoe",
                  theta2_reference="up") as rig:
        for name, g in bad.items():
            assert not approval.approve(p, g, student="jdoe", rate=1000, clamp=5.0).passed
            rig.set_gains(**g)
            with pytest.raises(approval.ApprovalError, match="no approval record.*jdoe.*"
                                                             "labkit approve --student jdoe"):
                rig.controller_on()
            st = emu.status()  # refused before any voltage reached the motor
            assert not st["controller"] and st["voltage"] == 0.0 and st["u_ff"] == 0.0, name
            assert not rig.controller_enabled
        rig.set_gains(**gains)
        with pytest.raises(approval.ApprovalError):
            rig.controller_on()
        res = approval.approve(p, gains, student="jdoe", rate=rig.info["loop_rate"],
                               clamp=rig.limits["voltage_clamp"])
        assert res.passed and res.path.parent == records
        rig.controller_on()
        assert emu.status()["controller"]
        rec = rig.capture(0.5)
        assert res.path.name in rec.meta["approval"] and rec.meta["student"] == "jdoe"
        # new gains on the running loop need their own approval: refused, motor off
        with pytest.raises(approval.ApprovalError):
            rig.set_gains(**bad["too large"])
        assert not emu.status()["controller"] and not rig.controller_enabled
        assert rig.gains == gains
        with pytest.raises(approval.ApprovalError, match="needs a reason"):
            rig.controller_on(override="  ")
        rig.set_gains(**bad["wrong sign"])
        rig.controller_on(override="TA jsmith: sign test with a hand on the stop")
        rec = rig.capture(0.01)
        assert "TA jsmith: sign test" in rec.meta["approval_override"]
        assert "approval" not in rec.meta
        rig.controller_off()
        # arm-only identification gains (handout 2.1) need no record
        rig.configure(theta2_reference="down")
        rig.set_gains(Kp1=2.0)
        rig.controller_on()
        assert "approval" not in rig.capture(0.01).meta


def test_the_sim_rig_says_what_the_real_rig_would_say(solution, tmp_path, monkeypatch):
    p, gains, _, _ = solution
    records = _approval_lab(tmp_path, monkeypatch)
    with open_rig("sim://", theta2_reference="up") as rig:
        rig.set_gains(**gains)
        rig.controller_on()  # no approval needed here
        assert rig.real_rig_verdict.startswith("the real rig would refuse these gains")
        assert "labkit approve" in rig.real_rig_verdict
        rec = rig.capture(0.01, start=(0.0, math.pi + 0.05))
        assert rec.meta["real_rig"] == rig.real_rig_verdict
        approval.approve(p, gains, student=approval.student_id()[0], rate=spec.LOOP_RATE,
                         clamp=active_clamp())
        rig.controller_on()
        assert rig.real_rig_verdict.startswith("the real rig would run these gains")
        assert str(records) not in rig.real_rig_verdict
        rig.controller_off()
        rig.set_gains(Kp1=2.0)
        rig.configure(theta2_reference="down")
        rig.controller_on()
        assert rig.real_rig_verdict is None


def test_labkit_approve_command_line(solution, tmp_path, capsys):
    p, gains, _, _ = solution
    params = tmp_path / "identified.json"
    params.write_text(json.dumps({"params": p.to_dict()}))
    text = ",".join(f"{k}={v!r}" for k, v in gains.items())
    args = ["--params", str(params), "--gains", text, "--student", "jdoe", "--rate", "1000",
            "--clamp", "5", "--records", str(tmp_path / "rec"), "--by", "TA jsmith"]
    assert approval.main(args) == 0
    out = capsys.readouterr().out
    assert out.startswith("APPROVED") and "Record:" in out
    record = json.loads(next((tmp_path / "rec").iterdir()).read_text())
    assert record["approved_by"] == "TA jsmith"
    wrong = ",".join(f"{k}={-v!r}" for k, v in gains.items())
    assert approval.main([*args[:2], "--gains", wrong, *args[4:]]) == 1
    assert "NOT APPROVED" in capsys.readouterr().out
    assert approval.main(["--params", str(tmp_path / "missing.json"), "--gains", text]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "missing.json: cannot read it" in err
    with pytest.raises(SystemExit) as info:
        approval.main(["--params", str(params), "--gains", "Kp=1"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--gains must be like Kp1=" in err
    with pytest.raises(SystemExit) as info:
        approval.main(["--help"])
    assert info.value.code == 0 and "approval record" in capsys.readouterr().out


# ------------------------------------------------------------ the host side of the link


def test_a_second_capture_while_one_runs_is_refused(emulator, tmp_path, monkeypatch):
    _lab(tmp_path, monkeypatch, "[limits]\nwatchdog_timeout = 1.0\n")
    emu = emulator()
    with open_rig(emu.url, recordings=tmp_path) as rig:
        out = {}

        def first():
            out["rec"] = rig.capture(1.0)
        worker = threading.Thread(target=first, name="first-capture")
        worker.start()
        wait_for(lambda: rig._capturing is not None, what="the first capture to start")
        with pytest.raises(RigError, match="a capture is already running on serial:.*"
                                           "first-capture"):
            rig.capture(0.5)
        worker.join(30)
        rec = out["rec"]
        assert len(rec) == 1001 and "frames_lost" not in rec.meta and not rec.incomplete
        assert len(list(tmp_path.glob("*.csv"))) == 1


def test_a_capture_refused_by_a_latched_fault_writes_no_file(emulator, tmp_path, monkeypatch):
    _lab(tmp_path, monkeypatch, "[limits]\nwatchdog_timeout = 1.0\n")
    emu = emulator()
    folder = tmp_path / "recs"
    with open_rig(emu.url, recordings=folder) as rig:
        emu.ask("estop on")  # the host does not know yet: the first sample says so
        wait_for(lambda: emu.status()["faults"] & int(P.Fault.ESTOP), what="ESTOP")
        for _ in range(2):  # then the host knows, and refuses at once
            with pytest.raises(S.RigFault, match="capture refused: .*ESTOP.*no file written"):
                rig.capture(0.1)
        assert rig.faults & P.Fault.ESTOP
        assert not folder.exists() or not any(folder.iterdir())
        emu.ask("estop off")
        rig.reset_fault()
        assert len(rig.capture(0.1)) == 101
    assert len(list_recordings(folder)) == 1  # and it loads what labkit wrote


def _hold_the_gil(seconds):
    """A cell that holds the GIL (one long C call, as NumPy on a big array can)."""
    old = sys.getswitchinterval()
    sys.setswitchinterval(seconds + 5)
    try:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            pass
    finally:
        sys.setswitchinterval(old)


def test_a_blocked_interpreter_is_survived_and_the_host_follows_a_trip(emulator, tmp_path,
                                                                      monkeypatch):
    _lab(tmp_path, monkeypatch, "[approval]\nrequired = false\n")
    emu = emulator("--pendulum", "false")
    with open_rig(emu.url, recordings=tmp_path, pendulum=False) as rig:
        assert rig.limits["watchdog_timeout"] == 0.2
        rig.set_gains(Kp1=1.0)
        rig.controller_on()
        _hold_the_gil(0.7)  # the 0.7 s cell: the feeder process kept the rig fed
        st = emu.status()
        assert st["faults"] == 0 and st["controller"] and rig.controller_enabled
        _hold_the_gil(spec.HOST_STALL_LIMIT + 0.6)  # a hung kernel: the watchdog fires
        st = emu.status()
        assert st["faults"] == WD and not st["controller"]
        wait_for(lambda: not rig.controller_enabled, timeout=2, what="the host to agree")
        assert rig.faults & P.Fault.WATCHDOG
        with pytest.raises(S.RigFault, match="capture refused.*WATCHDOG.*heard nothing from "
                                             "this host.*worst gap"):
            rig.capture(0.1)
        assert not list(tmp_path.glob("*.csv"))
        rig.reset_fault()
        assert len(rig.capture(0.1)) == 101


SIGNAL_HOST = """
    import signal, sys, time
    for name in ("SIGTERM", "SIGHUP"):  # the default action, whatever was inherited
        signal.signal(getattr(signal, name), signal.SIG_DFL)
    from labkit.rig import open_rig
    rig = open_rig("serial://" + sys.argv[1], watchdog_timeout=0.2)
    rig.set_gains(Kp1=1.0)
    rig.controller_on()
    print("ready", flush=True)
    time.sleep(30)
    """


@pytest.mark.parametrize("signame", ["SIGTERM", "SIGHUP"])
def test_sigterm_and_sighup_zero_the_motor(emulator, procs, tmp_path, monkeypatch, signame):
    _lab(tmp_path, monkeypatch, "[approval]\nrequired = false\n")
    emu = emulator("--pendulum", "false")
    child = host(procs, SIGNAL_HOST, emu.path)
    assert child.line(timeout=60) == "ready"
    assert emu.status()["controller"]
    child.proc.send_signal(getattr(signal, signame))
    assert child.proc.wait(20) == -getattr(signal, signame)  # it still ends as the signal says
    wait_for(lambda: emu.status()["watchdog_expiries"] >= 1, what="the watchdog to expire")
    st = emu.status()
    # zeroed by the host before it died: the watchdog found the output off, latched nothing
    assert not st["controller"] and st["faults"] == 0 and st["voltage"] == 0.0


def test_a_broken_lab_file_stops_the_real_rig_not_the_simulated_one(emulator, tmp_path,
                                                                      monkeypatch):
    _lab(tmp_path, monkeypatch, "[limits]\nvoltage_clamp = 'five'\n")
    with open_rig("sim://", theta2_reference="up") as rig:
        rig.set_gains(Kp2=30.0)
        rig.controller_on()
        assert rig.real_rig_verdict.startswith("the real rig would not open: lab "
                                               "configuration file")
    emu = emulator()
    with pytest.raises(ValueError, match=r"\[limits\] voltage_clamp must be a number > 0"):
        open_rig(emu.url)

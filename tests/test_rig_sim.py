"""Tests for labkit.rig: the Rig interface, open_rig URLs and the simulated rig."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from dataclasses import fields

import numpy as np
import pytest
from scipy.optimize import curve_fit
from scipy.signal import bilinear, lfilter, place_poles

from labkit import model
from labkit.data import Recording
from labkit.rig import RigError, equivalent_params, hidden_truth, open_rig, rig_truth
from labkit.rig.sim import NOMINAL, SIM_OPTIONS, SPREAD, RigTruth, true_plant

COUNT = 2 * math.pi / 2048


def damped_cosine(t, a, sigma, omega, phase, offset):
    return a * np.exp(-sigma * t) * np.cos(omega * t + phase) + offset


def fit_frequency(t, y, omega_guess):
    """Damped frequency (rad/s) of a decaying oscillation, by nonlinear least squares."""
    p0 = [y[0] - y[-1], 0.5, omega_guess, 0.0, y[-1]]
    popt, _ = curve_fit(damped_cosine, t, y, p0=p0, maxfev=20000)
    return abs(popt[2])


# ------------------------------------------------------------------ hidden parameters


def test_same_student_gives_the_same_rig_and_recordings():
    def session(student, seed):
        with open_rig(f"sim://?student={student}&seed={seed}") as rig:
            rig.set_gains(Kp1=1.0)
            rig.controller_on()
            a = rig.capture(1.0, start=(0.3, 0.2))
            b = rig.capture(0.5)  # goes on from where the first ended
        return a, b

    a1, b1 = session("jdoe", 3)
    a2, b2 = session("jdoe", 3)
    for x, y in ((a1, a2), (b1, b2)):
        assert x.frame.equals(y.frame)
        assert {k: v for k, v in x.meta.items() if k != "created"} == {
            k: v for k, v in y.meta.items() if k != "created"}
    assert (a1.meta["trial"], b1.meta["trial"]) == (1, 2)
    assert b1.frame["theta1"].iloc[0] == a1.frame["theta1"].iloc[-1]  # continuous
    other_seed, _ = session("jdoe", 4)  # same rig, other noise
    assert not other_seed.frame.equals(a1.frame)
    assert np.abs(other_seed.frame["theta2"] - a1.frame["theta2"]).max() < 5 * COUNT
    other_student, _ = session("asmith", 3)
    assert np.abs(other_student.frame["theta2"] - a1.frame["theta2"]).max() > 10 * COUNT
    assert rig_truth("jdoe") == rig_truth("  jdoe ") != rig_truth("asmith")


def test_hidden_parameters_do_not_depend_on_python_hash_seed():
    code = "from labkit.rig import rig_truth; print(repr(rig_truth('jdoe')))"
    outs = set()
    for hash_seed in ("1", "977"):
        env = {**os.environ, "PYTHONHASHSEED": hash_seed}
        outs.add(subprocess.run([sys.executable, "-c", code], env=env, check=True,
                                capture_output=True, text=True).stdout.strip())
    assert outs == {repr(rig_truth("jdoe"))}


def test_per_student_parameters_vary_within_15_percent():
    varied = [f.name for f in fields(RigTruth) if f.name != "g"]
    ratios = np.array([[getattr(rig_truth(f"student{i:03d}"), n) / getattr(NOMINAL, n)
                        for n in varied] for i in range(60)])
    assert SPREAD == 0.15
    assert (ratios >= 1 - SPREAD).all() and (ratios <= 1 + SPREAD).all()
    # each parameter really varies, over most of the band, and independently
    assert (ratios.min(axis=0) < 0.9).all() and (ratios.max(axis=0) > 1.1).all()
    corr = np.corrcoef(ratios.T)
    assert np.abs(corr[np.triu_indices(len(varied), 1)]).max() < 0.6
    assert rig_truth(None) == NOMINAL
    with pytest.raises(ValueError, match="student must be a non-empty"):
        rig_truth("  ")


def test_equivalent_point_mass_parameters():
    t = NOMINAL
    p = equivalent_params(t)
    assert p.m2 == pytest.approx(0.75 * t.m_p)  # uniform rod: 3/4 of its mass ...
    assert p.l2 == pytest.approx(2 / 3 * t.L_p)  # ... at 2/3 of its length
    assert p.m1 == pytest.approx(t.J_arm / t.l1**2)
    assert p.b1 == pytest.approx(t.b1 + t.kt**2 / t.Rm)  # back-EMF adds kt ke / Rm
    assert p.Km == pytest.approx(t.kt / t.Rm)
    assert p.b2 == t.b2 and p.l1 == t.l1
    # plausible benchtop numbers (docs/sources.md)
    assert 0.014 < p.m1 < 0.038 and p.Km == pytest.approx(0.005)
    assert p.b1 - t.b1 == pytest.approx(2.1e-4, rel=0.01)
    truth, params = hidden_truth("jdoe")
    assert truth == rig_truth("jdoe") and params == equivalent_params(truth)


def test_true_plant_has_rod_inertia_friction_and_back_emf():
    t = rig_truth("jdoe")
    p = equivalent_params(t)
    # arm alone, turning at 1 rad/s with 0 V: viscous + back-EMF + Coulomb all brake it
    arm = true_plant(t, pendulum=False, m0=0.05, r0=0.08)
    J = t.J_arm + 0.05 * 0.08**2
    acc = arm.derivative([0.0, 0.0, 1.0, 0.0], 0.0)[2]
    assert acc == pytest.approx(-(t.b1 + t.kt**2 / t.Rm + t.fc1) / J, rel=1e-9)
    # Coulomb friction does not vanish at small speeds (it is not viscous)
    held = true_plant(t, arm_held=True)
    slow = held.derivative([0.0, 0.0, 0.0, 0.01])[3]
    assert slow == pytest.approx(-(0.01 * t.b2 + t.fc2 * math.tanh(10.0)) / t.J_p, rel=1e-9)
    assert abs(slow) * t.J_p > 0.9 * t.fc2
    # 1 V at rest, hanging: the rod's whole mass sits at the arm tip, J_p about its joint
    full = true_plant(t)
    M = np.array([[t.J_arm + t.m_p * t.l1**2, t.m_p * t.l_cm * t.l1],
                  [t.m_p * t.l_cm * t.l1, t.J_p]])
    expected = np.linalg.solve(M, [t.kt / t.Rm * 1.0, 0.0])
    np.testing.assert_allclose(full.derivative([0.0, 0.0, 0.0, 0.0], 1.0)[2:], expected,
                               rtol=1e-12)
    # ... which the point-mass model only approximates (it puts m2 < m_p at the tip)
    approx = model.dynamics(p, [0.0, 0.0, 0.0, 0.0], p.Km * 1.0)[2:]
    assert not np.allclose(approx, expected, rtol=0.02)
    np.testing.assert_allclose(approx, expected, rtol=0.5)


# -------------------------------------------------------------- the handout's experiments


@pytest.mark.parametrize("m0", [0.0, 0.05])
def test_arm_oscillation_matches_point_mass_prediction(m0):
    # handout section 2.1: pendulum removed, controller on with Kp1, arm released at 45 deg
    truth, p = hidden_truth("jdoe")
    Kp1 = 2.0
    with open_rig("sim://?student=jdoe", pendulum=False, m0=m0) as rig:
        rig.set_gains(Kp1=Kp1)
        rig.controller_on()
        rec = rig.capture(3.0, start=math.radians(45))
        later = rig.capture(4.0)  # the rig goes on where the first capture ended
    assert rec.kind == "arm_oscillation" and not rec.pendulum
    assert list(rec.frame.columns) == ["t", "theta1", "theta1_dot", "u"]
    assert rec.meta["m0"] == m0 and rec.meta["r0"] == rig.measurements()["l1"]
    J = p.m1 * p.l1**2 + m0 * rec.meta["r0"] ** 2  # handout eq. (22), errata item 10
    sigma = p.b1 / (2 * J)
    omega = math.sqrt(p.Km * Kp1 / J - sigma**2)
    f = rec.frame[rec.frame.t <= 2.5]
    measured = fit_frequency(f.t.to_numpy(), f.theta1.to_numpy(), omega)
    assert measured == pytest.approx(omega, rel=0.03)
    # realistic imperfections: Coulomb friction stops the arm off zero (a dead band), and
    # the angles are whole encoder counts
    rest = later.frame.theta1.iloc[-100:]
    assert np.allclose(rest / COUNT, np.round(rest / COUNT), atol=1e-9)
    assert np.ptp(rest) <= 2 * COUNT + 1e-12
    assert abs(rest.mean()) > 3 * COUNT


def test_free_swing_with_the_arm_held():
    _, p = hidden_truth("jdoe")
    with open_rig("sim://?student=jdoe", arm_held=True) as rig:
        rec = rig.capture(4.0, start=(0.0, 0.3))
    assert rec.kind == "free_swing"
    assert np.abs(rec.frame.theta1).max() <= COUNT * (1 + 1e-9)  # held: jitter of one count
    omega0 = math.sqrt(p.g / p.l2)  # pendulum alone: equivalent length l2
    omega = omega0 * (1 - 0.3**2 / 16)  # amplitude correction of the large swing
    measured = fit_frequency(rec.t, rec.frame.theta2.to_numpy(), omega)
    assert measured == pytest.approx(omega, rel=0.01)
    peaks = rec.frame.theta2.rolling(101, center=True).max()
    assert 0.2 < peaks.iloc[-60] < peaks.iloc[60] <= 0.3 + 2 * COUNT  # friction: it decays


def test_free_response_pendulum_down_close_to_point_mass_model():
    # handout section 2.2: initial condition with the pendulum down, controller off
    _, p = hidden_truth("jdoe")
    with open_rig("sim://?student=jdoe") as rig:
        rec = rig.capture(4.0, start=(0.0, 0.3))
    assert rec.kind == "free_response"
    poles = model.open_loop_poles(p, about="down")
    omega = float(np.abs(poles.imag).max())
    measured = fit_frequency(rec.t, rec.frame.theta2.to_numpy(), omega)
    # the point-mass model misses (m_p - m2) l1^2 of arm inertia: a few percent
    assert measured == pytest.approx(omega, rel=0.05)
    assert abs(measured / omega - 1) > 1e-3  # ... and it is not the point-mass model
    assert np.ptp(rec.frame.theta1) > 0.05  # the arm moves with the pendulum


def test_closed_loop_upright_stabilizes_with_pole_placement_gains():
    for student in ("jdoe", "asmith"):
        _, p = hidden_truth(student)
        A, B = model.linearize(p, about="up", input="voltage")
        poles = np.array([-6 + 3j, -6 - 3j, -15, -20])
        K = place_poles(A, B, poles).gain_matrix[0]
        assert np.allclose(np.sort_complex(np.linalg.eigvals(A - B @ K[None, :])),
                           np.sort_complex(poles), atol=1e-6)
        with open_rig("sim://", student=student, theta2_reference="up") as rig:
            rig.set_gains(Kp1=K[0], Kp2=K[1], Kd1=K[2], Kd2=K[3])
            rig.controller_on()
            rec = rig.capture(4.0, start=(0.0, math.pi + 0.1))
        assert rec.kind == "closed_loop" and rec.meta["theta2_reference"] == "up"
        end = rec.frame[rec.frame.t > 2.5]
        assert np.abs(end.theta2 - math.pi).max() < 0.02
        assert np.abs(end.theta1).max() < 0.1
        # with the pendulum upright and no control it falls
        with open_rig("sim://", student=student) as rig:
            fall = rig.capture(2.0, start=(0.0, math.pi + 0.1))
        assert np.abs(fall.frame.theta2 - math.pi).max() > 1.0


# -------------------------------------------------------------------- imperfections


def test_voltage_saturates_at_10_volts():
    with open_rig("sim://", pendulum=False) as rig:
        rig.set_gains(Kp1=100.0)
        rig.controller_on()
        rec = rig.capture(1.0, start=0.5)
        assert np.abs(rec.u).max() == 10.0
        assert (rec.u == -10.0).sum() > 5
        rig.controller_off()
        rig.set_voltage(15.0)
        rec = rig.capture(0.2)
        assert rec.kind == "open_loop"
        assert rec.u.max() == 10.0
    with open_rig("sim://?u_max=5", pendulum=False) as rig:
        rig.set_voltage(8.0)
        assert rig.capture(0.1).u.max() == 5.0


@pytest.mark.parametrize("counts", [2048, 512])
def test_angles_are_quantized_to_encoder_counts(counts):
    step = 2 * math.pi / counts
    with open_rig(f"sim://?counts_per_rev={counts}") as rig:
        rec = rig.capture(2.0, start=(0.1, 0.4))
    for col in ("theta1", "theta2"):
        y = rec.frame[col].to_numpy() / step
        np.testing.assert_allclose(y, np.round(y), atol=1e-9)
        jumps = np.diff(np.round(y))
        assert np.min(np.abs(jumps[jumps != 0])) == 1  # single-count steps are visible
    assert len(np.unique(rec.frame.theta2)) < len(rec.frame) / 2


def test_velocities_are_filtered_derivatives_of_the_measured_angles():
    wc, rate = 50.0, 500.0
    with open_rig("sim://?student=jdoe") as rig:
        rec = rig.capture(1.0, start=(0.0, 0.3))
    b, a = bilinear([wc, 0.0], [1.0, wc], fs=rate)  # 50 s / (s + 50), Tustin
    for angle, rate_col in (("theta1", "theta1_dot"), ("theta2", "theta2_dot")):
        y = rec.frame[angle].to_numpy()
        v = lfilter(b, a, y - y[0])  # at rest before the release
        np.testing.assert_allclose(rec.frame[rate_col], v, atol=1e-9)


def test_loop_has_one_sample_of_delay():
    def step(t):
        return 2.0 if t >= 0.1 - 1e-9 else 0.0

    for delay, first in ((None, 0.102), (0, 0.1), (3, 0.106)):
        with open_rig("sim://" if delay is None else f"sim://?delay={delay}") as rig:
            rig.set_voltage(step)
            rec = rig.capture(0.2)
        t_on = rec.t[np.argmax(rec.u > 0)]
        assert t_on == pytest.approx(first)


def test_sensor_noise_is_seeded_and_can_be_switched_off():
    with open_rig("sim://?seed=1&noise=0") as rig:
        quiet = rig.capture(1.0, start=(0.0, 0.0))
    assert (quiet.frame.theta2 == 0.0).all()
    with open_rig("sim://?seed=1&noise=0.6") as rig:
        noisy = rig.capture(1.0, start=(0.0, 0.0))
    assert 10 < (noisy.frame.theta2 != 0.0).sum() < 900
    assert noisy.meta["seed"] == 1


# ---------------------------------------------------------------------- safety, errors


def test_exception_in_with_block_leaves_motor_at_zero_volts():
    opened = []

    def lab_session():
        with open_rig("sim://") as rig:
            opened.append(rig)
            rig.set_voltage(3.0)
            assert rig.voltage == 3.0
            rig.set_gains(Kp1=1.0)
            with pytest.raises(RigError, match=r"open-loop voltage is set \(3 V\).*set_voltage"):
                rig.controller_on()  # the PD law is never added to a voltage
            assert not rig.controller_enabled
            raise KeyboardInterrupt  # the student stops the kernel

    with pytest.raises(KeyboardInterrupt):
        lab_session()
    rig = opened[0]
    assert rig.closed and rig.voltage == 0.0 and not rig.controller_enabled
    with pytest.raises(RigError, match="closed"):
        rig.capture(1.0)
    with pytest.raises(RigError, match="closed"):
        rig.set_voltage(1.0)


def test_exception_during_capture_stops_the_rig():
    def broken(t):
        if t > 0.05:
            raise RuntimeError("signal generator failed")
        return 1.0

    with open_rig("sim://") as rig:
        rig.set_voltage(broken)
        with pytest.raises(RuntimeError, match="signal generator failed"):
            rig.capture(0.5)
        assert rig.voltage == 0.0 and not rig.controller_enabled
        after = rig.capture(0.1)  # the rig is still usable, at 0 V
        assert (after.u[1:] == 0.0).all()
        assert after.meta["trial"] == 1
    with open_rig("sim://") as rig:
        rig.set_voltage(4.0)
    assert rig.voltage == 0.0  # a normal exit too


@pytest.mark.parametrize(
    ("url", "options", "error", "match"),
    [
        ("sim://?colour=red", {}, ValueError, r"unknown option\(s\) colour.*student.*seed"),
        ("sim://", {"studnet": "x"}, ValueError, "valid: student"),
        ("sim://?seed=abc", {}, ValueError, "option seed must be an integer"),
        ("sim://?seed=-1", {}, ValueError, "option seed must be >= 0"),
        ("sim://?rate=0", {}, ValueError, "option rate must be > 0"),
        ("sim://?pendulum=maybe", {}, ValueError, "option pendulum must be true or false"),
        ("sim://?theta2_reference=top", {}, ValueError, "'down'.*'up'"),
        ("sim://?seed=1", {"seed": 2}, ValueError, "both in the URL and as keywords"),
        ("sim://?seed=1&seed=2", {}, ValueError, "appears twice"),
        ("sim://rig1", {}, ValueError, "sim:// takes no path"),
        ("usb://rig", {}, ValueError, "unknown rig URL scheme 'usb'.*sim://, serial://"),
        ("jdoe", {}, ValueError, "must look like 'sim://'"),
        ("serial:///dev/no-such-rig", {}, RigError, "cannot open the serial port"),
        ("serial://", {}, ValueError, "serial:// needs a port"),
    ],
)
def test_bad_urls_and_options_raise_clear_errors(url, options, error, match):
    with pytest.raises(error, match=match):
        open_rig(url, **options)


def test_bad_commands_raise_clear_errors():
    with open_rig("sim://") as rig:
        with pytest.raises(ValueError, match="gain Kp2 must be a finite number in V/rad"):
            rig.set_gains(Kp2=float("nan"))
        with pytest.raises(TypeError):
            rig.set_gains(1.0)  # keywords only: which gain would it be?
        with pytest.raises(ValueError, match="whole number of samples"):
            rig.capture(0.0031)
        with pytest.raises(ValueError, match="start must be theta1"):
            rig.capture(1.0, start=(0.1, 0.2, 0.3))
        with pytest.raises(ValueError, match="m0 .* must be >= 0 kg"):
            rig.configure(m0=-0.1)
        rig.controller_on()
        with pytest.raises(RigError, match="controller_off"):
            rig.set_voltage(1.0)
        rig.configure(pendulum=False)
        with pytest.raises(ValueError, match="pendulum is removed"):
            rig.capture(1.0, start=(0.1, 0.2))


def test_options_documented_and_recording_meta():
    assert {"student", "seed", "rate", "counts_per_rev", "noise", "velocity_filter", "delay",
            "u_max", "pendulum", "m0", "r0", "theta2_reference", "arm_held",
            "links", "reference"} == set(SIM_OPTIONS)
    with open_rig("sim://?student=jdoe&seed=7&rate=250") as rig:
        rig.set_gains(Kp1=1.5, Kd1=0.1)
        rig.controller_on()
        rec = rig.capture(1.0, start=0.2, notes="first try")
    assert isinstance(rec, Recording)
    assert len(rec) == 251 and rec.rate == 250.0
    m = rec.meta
    assert m["rig"] == "sim:jdoe" and m["seed"] == 7 and m["trial"] == 1
    assert (m["Kp1"], m["Kp2"], m["Kd1"], m["Kd2"]) == (1.5, 0.0, 0.1, 0.0)
    assert m["controller"] is True and m["experiment"] == "free_response"
    assert m["l1"] == rig.measurements()["l1"] and m["notes"] == "first try"
    with open_rig("sim://") as rig:
        assert rig.name == "sim:nominal"


def test_rig_state_carries_over_between_captures_and_reconfiguration():
    with open_rig("sim://?student=jdoe") as rig:
        swing = rig.capture(1.0, start=(0.0, 0.5))
        rig.configure(arm_held=True)
        held = rig.capture(1.0)  # grabbing the arm: the pendulum swings on
        assert held.frame.theta2.iloc[0] == swing.frame.theta2.iloc[-1]
        assert np.abs(held.frame.theta2).max() > 0.3
        assert np.ptp(held.frame.theta1) <= 2 * COUNT + 1e-12
        rig.configure(arm_held=False, pendulum=False)
        arm = rig.capture(0.5)
        assert "theta2" not in arm.frame.columns
        rig.configure(pendulum=True)  # put back on: hanging at rest
        again = rig.capture(0.5)
        assert np.abs(again.frame.theta2).max() <= 2 * COUNT + 1e-12


# ------------------------------------------------ issue 13: the double rig, sim://?links=2


def _double_lqr(student):
    from labkit.systems import double, double_design, double_rig

    K = double_design.lqr(double_rig.equivalent_params(student)).K[0]
    return dict(zip(double.GAIN_NAMES, map(float, K), strict=True))


@pytest.mark.parametrize("u_max", [10.0, 5.0])
def test_the_double_rig_balances_from_a_tilt_of_both_links(tmp_path, u_max):
    from labkit import data
    from labkit.systems import double, double_design

    tilt = math.radians(2.5)
    with open_rig(f"sim://?links=2&student=jdoe&seed=3&u_max={u_max}") as rig:
        assert rig.name == "sim-double:jdoe" and rig.rate == 500.0
        rig.set_gains(**_double_lqr("jdoe"))
        rig.controller_on()
        rec = rig.capture(5.0, start=double_design.tilted_state(tilt, tilt),
                          path=tmp_path / "double.csv")
    dev = np.abs(double.deviation(rec.state()))
    assert dev[:, 1:3].max() < 0.3 and dev[-250:, 1:3].max() < 0.02
    assert np.abs(rec.u).max() <= u_max
    assert rec.links == 2 and rec.kind == "closed_loop" and rec.meta["reference"] == "up-up"
    assert [rec.meta[k] for k in data.DOUBLE_GAIN_NAMES] == list(_double_lqr("jdoe").values())
    assert data.load_recording(tmp_path / "double.csv") == rec


def test_the_double_rig_is_double_rig_capture_behind_the_rig_interface():
    from labkit.systems import double_rig

    start = [0.1, 0.3, -0.2]
    with open_rig("sim://", links=2, student="asmith", seed=5, noise=0.5, delay=2) as rig:
        assert rig.measurements() == double_rig.measurements("asmith")
        first = rig.capture(0.4, start=start)
        rig.set_voltage(lambda t: math.sin(10 * t))
        second = rig.capture(0.2)  # goes on from where the first ended
    frame, meta = double_rig.capture(0.4, truth="asmith", start=start, seed=5, trial=1,
                                     noise=0.5, delay=2)
    assert first.frame.equals(frame) and first.meta["trial"] == 1 and not meta["controller"]
    assert first.kind == "free_response" and second.kind == "open_loop"
    assert abs(second.frame["theta2"].iloc[0] - first.frame["theta2"].iloc[-1]) < 0.05
    np.testing.assert_allclose(second.u[2:10], [math.sin(10 * t) for t in second.t[:8]])  # delay 2
    with open_rig("sim://?links=2&student=asmith&seed=6") as rig:  # other noise
        assert not rig.capture(0.4, start=start).frame.equals(frame)


def test_the_double_rig_refuses_what_it_does_not_have():
    with pytest.raises(ValueError, match="option links must be 1 .* or 2"):
        open_rig("sim://?links=3")
    with pytest.raises(ValueError, match=r"option\(s\) pendulum, m0 are the single rig's"):
        open_rig("sim://?links=2&pendulum=false&m0=0.05")
    with pytest.raises(ValueError, match="option reference is the double rig's"):
        open_rig("sim://?reference=up-up")
    with pytest.raises(ValueError, match="option reference must be one of down-down, up-up"):
        open_rig("sim://?links=2&reference=up")
    with open_rig("sim://?links=2&reference=down-down") as rig:
        assert rig.config == {"pendulum": True, "links": 2, "reference": "down-down"}
        with pytest.raises(ValueError, match="m0 cannot change on the double rig"):
            rig.configure(m0=0.1)
        with pytest.raises(ValueError, match="gain Kd3 must be a finite number in V s/rad"):
            rig.set_gains(Kd3=math.nan)
        with pytest.raises(ValueError, match="start must be"):
            rig.capture(0.1, start=[0.0, 0.1])
        rig.configure(reference="up-up")
        assert rig.reference == "up-up" and rig.gains == dict.fromkeys(
            ("Kp1", "Kp2", "Kp3", "Kd1", "Kd2", "Kd3"), 0.0)
    with open_rig("sim://") as rig, pytest.raises(TypeError):
        rig.set_gains(Kp3=1.0)  # the single rig keeps its four gains

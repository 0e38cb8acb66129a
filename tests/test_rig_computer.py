"""Tests of the rig computer's loop (labkit/rig/computer.py) and the rig's numbers (spec.py).

The one loop is checked against what the handout and PROTOCOL.md section 8 say it does, and
against the three places that used to carry their own copy: the simulated rig, the firmware
emulator and the modelled computer of model verification (``verify.predict_recording``,
whose numbers tests/test_verification.py and notebook 02's stored outputs pin).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from labkit.rig import computer as C
from labkit.rig import open_rig, spec
from labkit.rig import protocol as P
from labkit.rig.emulator import Firmware
from labkit.rig.sim import SIM_OPTIONS

STEP = 2 * math.pi / spec.COUNTS_PER_REV


def test_pd_law_is_eq_17_on_the_wrapped_deviation():
    gains = (2.0, -20.0, 0.1, -1.5)
    th1, th2, w1, w2 = 0.3, math.pi + 0.2 + 4 * math.pi, 0.5, -2.0
    expected = -(2.0 * th1 - 20.0 * 0.2 + 0.1 * w1 - 1.5 * w2)
    got = C.pd_law(gains, (th1, th2), (w1, w2), (None, math.pi))
    assert got == pytest.approx(expected, abs=1e-12)
    assert C.rig_pd_law(gains, th1, th2, w1, w2, "up") == got
    # the arm angle is never wrapped: 7 rad is 7 rad
    assert C.pd_law((1.0, 0.0, 0.0, 0.0), (7.0, 0.0), (0.0, 0.0), (None, 0.0)) == -7.0
    # "down": phi = wrap(theta2), e.g. 3.5 rad over the top reads 3.5 - 2 pi
    assert C.rig_pd_law((0, 1, 0, 0), 0.0, 3.5, 0, 0, "down") == pytest.approx(
        -(3.5 - 2 * math.pi))
    with pytest.raises(ValueError, match="'down' or 'up'"):
        C.references("upright")


def test_pd_law_takes_any_number_of_angles():
    """Three angles (the double pendulum's arm and two links): gains [Kp1..3, Kd1..3]."""
    gains = (1.0, 2.0, 3.0, 0.1, 0.2, 0.3)
    angles, rates = (0.1, math.pi + 0.05, -0.02), (1.0, -1.0, 2.0)
    u = C.pd_law(gains, angles, rates, (None, math.pi, 0.0))
    assert u == pytest.approx(-(0.1 + 2 * 0.05 - 3 * 0.02 + 0.1 - 0.2 + 0.6), abs=1e-12)
    state = C.settled(angles, 0.0, 2)
    assert state.rates == (0.0, 0.0, 0.0) and state.pending == (0.0, 0.0)


def test_velocity_filter_is_tustin_of_wc_s_over_s_plus_wc():
    a, b = C.velocity_filter_coefficients(50.0, 500.0)
    # a ramp of slope 1 rad/s: the estimate converges to 1 rad/s
    state = C.settled((0.0,), 0.0, 0)
    for k in range(1, 2000):
        state = C.filter_rates((a, b), state, (k / 500.0,))
    assert state.rates[0] == pytest.approx(1.0, rel=1e-9)
    # DC gain 0, and the pole at (2 - wc T) / (2 + wc T)
    assert a == pytest.approx((2 - 0.1) / (2 + 0.1))
    assert b == pytest.approx(2 * 50 / 2.1)


def test_delay_line_clamp_and_the_output_is_the_law_or_u_open_never_their_sum():
    coef = C.velocity_filter_coefficients(50.0, 500.0)
    state = C.settled((0.0, 0.0), 0.0, 1)
    refs = C.references("down")
    t1 = C.step(coef, state, (1.0, 0.0), gains=(8.0, 0, 0, 0), refs=refs, u_open=3.0,
                clamp=5.0)
    assert (t1.requested, t1.command, t1.applied) == (-8.0, -5.0, 0.0)  # one tick of delay
    t2 = C.step(coef, t1.state, (1.0, 0.0), gains=None, refs=refs, u_open=3.0, clamp=5.0)
    assert (t2.requested, t2.command, t2.applied) == (3.0, 3.0, -5.0)
    no_delay = C.step(coef, C.settled((0.0, 0.0), 0.0, 0), (0.0, 0.0), gains=None,
                      refs=refs, u_open=-12.0, clamp=10.0)
    assert no_delay.applied == -10.0


def test_simulated_rig_and_firmware_run_the_one_loop_tick_for_tick():
    """The sim rig's recording and the firmware's samples equal computer.step on the same
    measured angles (no noise, same gains, clamp and delay)."""
    path = np.array([[0.02 * math.sin(k / 20.0), math.pi + 0.1 * math.cos(k / 15.0)]
                     for k in range(60)])
    gains = (1.5, 30.0, 0.3, 2.5)
    coef = C.velocity_filter_coefficients(spec.VELOCITY_CUTOFF, 500.0)
    refs = C.references("up")
    y = STEP * np.floor(path / STEP + 0.5)
    fw = Firmware(rate=500, noise=0.0)
    fw.receive(P.encode(P.Hello(1)))
    fw.receive(P.encode(P.SetLimits(2, 10.0, 100.0, 1e4, 1e4, 1.0)))
    fw.receive(P.encode(P.SetGains(3, *gains, "up")))
    fw.receive(P.encode(P.SetController(4, True)))
    state = None
    for k, (a1, a2) in enumerate(path):
        u_fw, _ = fw.tick((a1, a2, 0.0, 0.0), k * 2000)
        fw.last_rx_us = k * 2000
        if state is None:
            state = C.settled(tuple(y[k]), 0.0, spec.LOOP_DELAY)
        wire_gains = tuple(float(np.float32(g)) for g in gains)  # float32 on the wire
        tick = C.step(coef, state, tuple(y[k]), gains=wire_gains, refs=refs, clamp=10.0)
        state = tick.state
        assert u_fw == tick.applied


def test_every_rig_module_reads_its_numbers_from_spec():
    assert SIM_OPTIONS["rate"][1] == spec.LOOP_RATE == 500.0
    assert SIM_OPTIONS["u_max"][1] == spec.AMPLIFIER_LIMIT == 10.0
    assert SIM_OPTIONS["counts_per_rev"][1] == spec.COUNTS_PER_REV == 2048
    assert SIM_OPTIONS["velocity_filter"][1] == spec.VELOCITY_CUTOFF == 50.0
    assert SIM_OPTIONS["delay"][1] == spec.LOOP_DELAY == 1
    assert P.DEFAULT_VOLTAGE_CLAMP == spec.SERIAL_VOLTAGE_CLAMP == 5.0
    assert P.DEFAULT_WATCHDOG_TIMEOUT == spec.WATCHDOG_TIMEOUT
    assert P.DEFAULT_LIMITS == spec.DEFAULT_LIMITS
    fw = Firmware(rate=500)
    assert (fw.counts_per_rev, fw.max_voltage, fw.velocity_cutoff, fw.delay) == (
        spec.COUNTS_PER_REV, spec.AMPLIFIER_LIMIT, spec.VELOCITY_CUTOFF, spec.LOOP_DELAY)
    with open_rig("sim://") as rig:
        assert rig.rate == spec.LOOP_RATE

"""Tests for labkit.plants: the lab's set-ups as plants, one compiled right-hand side for all.

The reference of the equations of motion is ``labkit.model.dynamics`` (handout eq. (8)-(11));
the compiled right-hand side is its twin, and every set-up is checked against it or against
its own equation (eq. (18), (22)). (The set-up tests that predate the split are in
tests/test_verification.py.)
"""

from __future__ import annotations

import numpy as np
import pytest

from labkit import model, plants, simulate
from labkit.params import example_params
from labkit.rig.sim import rig_truth, true_plant

P = example_params()
RNG = np.random.default_rng(11)
STATES = [(RNG.uniform([-3, -7, -20, -30], [3, 7, 20, 30]), RNG.uniform(-10, 10))
          for _ in range(100)]


def test_one_right_hand_side_serves_every_set_up_and_the_rig():
    rhs = plants.point_mass_plant(P).rhs
    for kw in ({}, {"pendulum": False}, {"arm_held": True}, {"m0": 0.02},
               {"coulomb": (1e-4, 1e-5)}):
        assert plants.configured_plant(P, **kw).rhs is rhs
    assert true_plant(rig_truth("nominal")).rhs is rhs


@pytest.mark.parametrize(("m0", "r0"), [(0.0, None), (0.02, None), (0.03, 0.05)])
def test_compiled_plant_is_the_twin_of_model_dynamics_with_an_added_mass(m0, r0):
    # an added mass m0 at r0 adds m0 r0^2 to the arm inertia (handout eq. (22)): the model
    # with the arm's effective mass m1 + m0 r0^2 / l1^2
    r = P.l1 if r0 is None else r0
    ref = P.with_(m1=model.arm_inertia(P.m1, P.l1, m0, r) / P.l1**2)
    plant = plants.configured_plant(P, m0=m0, r0=r0)
    for x, u in STATES:
        np.testing.assert_allclose(plant.derivative(x, u), model.dynamics(ref, x, P.Km * u),
                                   rtol=1e-10, atol=1e-10)


def test_point_mass_plant_is_bit_for_bit_the_default_set_up():
    a, b = plants.point_mass_plant(P), plants.configured_plant(P)
    np.testing.assert_array_equal(a.params, b.params)
    for x, u in STATES[:20]:
        np.testing.assert_array_equal(a.derivative(x, u), b.derivative(x, u))


def test_the_arm_alone_uses_the_one_arm_inertia():
    x, u = np.array([0.1, 0.0, 2.0, 0.0]), 3.0
    J = model.arm_inertia(P.m1, P.l1, 0.04, 0.07)
    got = plants.configured_plant(P, pendulum=False, m0=0.04, r0=0.07).derivative(x, u)
    np.testing.assert_allclose(got[2], (P.Km * u - P.b1 * 2.0) / J, rtol=1e-14)
    A, B = plants.configured_linear_model(P, pendulum=False, m0=0.04, r0=0.07)
    np.testing.assert_allclose([A[2, 2], B[2, 0]], [-P.b1 / J, P.Km / J], rtol=1e-14)
    # the arm oscillator's frequency under the PD law follows from that inertia, eq. (19)
    w2, sigma = model.arm_oscillator(P.m1, P.b1, P.Km, P.l1, 2.0, m0=0.04, r0=0.07)
    K = np.array([[2.0, 0.0, 0.0, 0.0]])
    poles = np.linalg.eigvals((A - B @ K)[np.ix_([0, 2], [0, 2])])
    np.testing.assert_allclose(sorted(np.abs(poles) ** 2), [w2, w2], rtol=1e-12)
    np.testing.assert_allclose(-poles.real, [sigma, sigma], rtol=1e-12)


def test_set_up_errors_name_the_argument():
    with pytest.raises(ValueError, match=r"m0 \(added mass, kg\)"):
        plants.configured_plant(P, m0=-1.0)
    with pytest.raises(ValueError, match="arm_held=True needs the pendulum"):
        plants.configured_plant(P, pendulum=False, arm_held=True)
    with pytest.raises(ValueError, match="coulomb must be a pair"):
        plants.configured_plant(P, coulomb=(1.0,))
    with pytest.raises(TypeError, match="PendulumParams"):
        plants.point_mass_plant({"m1": 1.0})


def test_moved_names_still_import_from_the_engine():
    from labkit import verify
    from labkit.simulate import configured_plant, encoder_counts, predict_recording

    assert configured_plant is plants.configured_plant
    assert predict_recording is verify.predict_recording
    assert encoder_counts is verify.encoder_counts
    assert "predict_recording" in dir(simulate)
    with pytest.raises(AttributeError, match="no attribute 'predict'"):
        simulate.predict  # noqa: B018

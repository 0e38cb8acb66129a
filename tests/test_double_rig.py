"""The simulated double rig and the double pendulum's design and closed-loop evaluation."""

import dataclasses
import math

import numpy as np
import pytest

from labkit import data
from labkit.design import PlacementError
from labkit.params import example_double_params
from labkit.systems import double, double_design, double_rig

P = example_double_params()
TILT = math.radians(2.5)


@pytest.fixture(scope="module")
def K():
    return double_design.lqr(double_rig.equivalent_params()).K[0]


# ------------------------------------------------------------------------------- the truth


def test_rig_truth_is_per_student_deterministic_and_within_spread():
    a, b = double_rig.rig_truth("jdoe"), double_rig.rig_truth(" jdoe ")
    assert a == b and a != double_rig.rig_truth("asmith")
    assert double_rig.rig_truth(None) == double_rig.NOMINAL
    for name in ("J_arm", "m_a", "L_b", "fc3", "Rm"):
        ratio = getattr(a, name) / getattr(double_rig.NOMINAL, name)
        assert abs(ratio - 1) <= double_rig.SPREAD
    with pytest.raises(ValueError, match="non-empty one-line id"):
        double_rig.rig_truth("  ")


def test_equivalent_point_masses_have_the_rods_coefficients():
    for student in (None, "jdoe"):
        c = double_rig.true_coefficients(student)
        p = double_rig.equivalent_params(student)
        got = double.coefficients(p)
        np.testing.assert_allclose(np.array(got), np.array(c), rtol=1e-12)
        # uniform rod: 3/4 of its mass at 2/3 of its length
        t = double_rig.rig_truth(student)
        assert p.m3 == pytest.approx(0.75 * t.m_b) and p.l3 == pytest.approx(2 * t.L_b / 3)
    rounded = example_double_params()
    exact = double_rig.equivalent_params()
    for k, v in rounded.to_dict().items():
        assert v == pytest.approx(exact.to_dict()[k], rel=2e-3), k


def test_true_plant_is_the_point_mass_model_plus_coulomb_friction():
    t = double_rig.NOMINAL
    x = np.array([0.2, 3.0, 0.1, 0.5, -1.0, 2.0])
    true = double_rig.true_plant(t).derivative(x, 1.0)
    model = double.plant(double_rig.equivalent_params(t)).derivative(x, 1.0)
    assert not np.allclose(true, model, rtol=1e-6)  # friction acts
    frictionless = double_rig.true_plant(
        dataclasses.replace(t, fc1=0.0, fc2=0.0, fc3=0.0)).derivative(x, 1.0)
    np.testing.assert_allclose(frictionless, model, rtol=1e-10)


# -------------------------------------------------------------------------------- capture


def test_capture_records_quantized_angles_and_delayed_clamped_output(K):
    start = double_design.tilted_state(TILT, TILT)
    frame, meta = double_rig.capture(1.0, start=start, gains=K, seed=3)
    assert list(frame.columns) == ["t", *double.STATE_NAMES, "u"]
    assert len(frame) == 501
    step = 2 * math.pi / 2048
    for col in ("theta1", "theta2", "theta3"):
        counts = frame[col].to_numpy() / step
        np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
    # one sample of delay: the output applied at k is the law at sample k - 1
    law = [double_rig.state_feedback_law(K, row[1:4], row[4:7], "up-up")
           for row in frame.to_numpy()]
    np.testing.assert_allclose(frame["u"].to_numpy()[1:], np.clip(law[:-1], -10, 10),
                               atol=1e-12)
    assert meta["links"] == 2 and meta["controller"] is True
    assert meta["Kp3"] == pytest.approx(K[2]) and meta["rig"] == "sim-double:nominal"
    again, _ = double_rig.capture(1.0, start=start, gains=K, seed=3)
    assert again.equals(frame)
    other, _ = double_rig.capture(1.0, start=start, gains=K, seed=4)
    assert not other.equals(frame)


@pytest.mark.parametrize("u_max", [10.0, 5.0])
@pytest.mark.parametrize("phi3", [0.0, TILT])
def test_default_lqr_balances_the_true_rig_from_a_tilt_of_both_links(K, u_max, phi3):
    # 500 Hz, encoders, 50 rad/s velocity filter, one sample of delay, the clamp
    frame, _ = double_rig.capture(5.0, start=double_design.tilted_state(TILT, phi3), gains=K,
                                  u_max=u_max)
    x = frame[list(double.STATE_NAMES)].to_numpy()
    dev = np.abs(double.deviation(x))
    assert dev[:, 1:3].max() < 0.3
    assert dev[-250:, 1:3].max() < 0.02
    assert np.abs(frame["u"]).max() <= u_max


def test_capture_with_the_controller_off_is_a_free_response():
    frame, meta = double_rig.capture(0.5, start=[0.0, 0.3, 0.0], truth="jdoe")
    assert meta["experiment"] == "free_response" and "Kp1" not in meta
    assert meta["rig"] == "sim-double:jdoe"
    assert (frame["u"] == 0).all()
    assert frame["theta2"].iloc[-1] < 0.3  # it swung


def test_capture_refuses_bad_settings_by_name():
    with pytest.raises(ValueError, match=r"unknown setting\(s\) wobble"):
        double_rig.capture(1.0, wobble=1)
    with pytest.raises(ValueError, match="u_max must be a number > 0 V"):
        double_rig.capture(1.0, u_max=-1)
    with pytest.raises(ValueError, match="start must be"):
        double_rig.capture(1.0, start=[0.0, 1.0])
    with pytest.raises(ValueError, match="6 gains"):
        double_rig.capture(1.0, gains=[1.0, 2.0])
    with pytest.raises(ValueError, match="about must be one of"):
        double_rig.capture(1.0, reference="sideways")


def test_to_recording_saves_and_loads_as_a_two_link_file(tmp_path):
    frame, meta = double_rig.capture(0.1, start=[0.0, 0.2, 0.0], gains=[1, 2, 3, 4, 5, 6])
    rec = double_rig.to_recording(frame, meta)
    assert rec.links == 2 and list(rec.frame.columns) == list(data.DOUBLE_COLUMNS)
    assert rec.frame["theta3"].equals(frame["theta3"])
    assert [rec.meta[k] for k in data.DOUBLE_GAIN_NAMES] == [1, 2, 3, 4, 5, 6]
    path = data.save_recording(rec, tmp_path / "double.csv")
    back = data.load_recording(path)
    assert back == rec and back.state().shape == (len(frame), 6)
    assert "# links: 2\n" in path.read_text() and "# Kp3: 3.0 V/rad\n" in path.read_text()
    # the folder's table says which files are the double's
    data.save_recording(data.Recording(rec.frame.drop(columns=["theta3", "theta3_dot"]),
                                       {k: v for k, v in rec.meta.items() if k not in (
                                           "links", "reference", "Kp3", "Kd3")}),
                        tmp_path / "single.csv")
    table = data.list_recordings(tmp_path)
    assert table.set_index("file")["links"].to_dict() == {"double.csv": 2, "single.csv": 1}


# -------------------------------------------------------------------------------- design


def test_lqr_and_place_give_the_poles_they_promise():
    res = double_design.lqr(P)
    A, B = double.linearize(P, "up-up", input="voltage")
    assert np.all(np.linalg.eigvals(A - B @ res.K).real < 0)
    poles = [-3, -4, -9, -10, -18, -20]
    Kp = double_design.place(P, poles)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(A - B @ Kp).real), np.sort(poles),
                               rtol=1e-6)
    with pytest.raises(PlacementError):
        double_design.place(P, [-1, -2, -3, -4])


def test_conditioning_shows_why_pole_placement_is_hard():
    c = double_design.conditioning(P)
    assert c.cond_double > 100 * c.cond_single
    assert c.unstable_double.size == 2 and c.unstable_single.size == 1
    assert c.volts_per_degree_double > 5 * c.volts_per_degree_single
    assert np.abs(c.gain_double).max() > np.abs(c.gain_single).max()


def test_initial_voltage_is_the_proportional_part():
    K = np.array([1.0, -10.0, -100.0, 0.0, 0.0, 0.0])
    assert double_design.initial_voltage(K, 0.01, 0.02) == pytest.approx(2.1)


def test_tilted_state_tilts_the_links_from_upright():
    x = double_design.tilted_state(0.1, -0.2)
    np.testing.assert_array_equal(x, double.equilibrium("up-up") + [0, 0.1, -0.2, 0, 0, 0])
    assert double_design.tilted_state(0.1, about="down-down")[1] == 0.1


def test_the_evaluation_moved_to_the_generic_closed_loop():
    # issue 13: run, recovered, region_of_attraction and robustness are labkit.closedloop's
    # (with system=DOUBLE, tested in tests/test_closedloop.py); the old names say where
    for name in ("run", "recovered", "region_of_attraction", "robustness", "RECOVERY_TOL"):
        with pytest.raises(AttributeError, match=rf"{name} moved .*labkit\.closedloop"):
            getattr(double_design, name)
    with pytest.raises(AttributeError, match="has no attribute 'rnu'"):
        double_design.rnu  # noqa: B018


def test_the_double_rigs_references_are_one_list():
    """The rig options, the model's equilibria and the protocol's reference byte name the
    same four equilibria."""
    from labkit.rig import options, protocol
    from labkit.systems import double

    assert set(options.DOUBLE_REFERENCES) == set(double.EQUILIBRIA)
    assert set(options.DOUBLE_REFERENCES) == set(protocol.DOUBLE_REFERENCES)
    with pytest.raises(ValueError, match="must be one of down-down"):
        options.to_double_reference("sideways", "reference")
    with pytest.raises(TypeError, match="unknown setting"):
        options.check_double_setup({"colour": 1})
    with pytest.raises(ValueError, match="m0 cannot change on the double rig"):
        options.check_double_setup({"m0": 0.05})
    options.check_double_setup({"pendulum": True, "m0": None})  # the double rig's own values

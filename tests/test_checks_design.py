"""labkit.checks for notebook 03's exercises of issue 14: controllability, the rig gains, the
student's own designs criterion by criterion, the redesign on the rod-corrected model.

Every wrong answer a student is likely to give is named; every check answers any input with a
CheckResult or an AnswerError that has a message (Hypothesis)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from labkit import checks, datasets, design, model

P = datasets.load_identified().params  # the class rig's identified parameters
A, B = model.linearize(P, "up")
C = np.hstack([B, A @ B, A @ A @ B, A @ A @ A @ B])
COND = float(np.linalg.cond(C))
POLES_A = design.poles_from_specs([0.7, 0.9], [6.0, 12.0])
K_A = design.place(A, B, POLES_A)
GAINS_A = dict(zip(("Kp1", "Kp2", "Kd1", "Kd2"), (K_A[0] / P.Km).tolist(), strict=True))
QUICK = design.poles_from_specs([0.8, 0.9], [7.0, 14.0])
GENTLE = design.poles_from_specs([0.9, 1.0], [4.0, 9.0])
M_ROD = 0.0243  # kg, the class rig's rod (rig.measurements())
P_ROD = P.with_(m1=P.m1 + M_ROD - P.m2)
A_ROD, B_ROD = model.linearize(P_ROD, "up")
ROD_POLES = np.linalg.eigvals(A_ROD - B_ROD @ K_A)
K_ROD = design.place(A_ROD, B_ROD, POLES_A)
ROD = dict(p=P, m_rod=M_ROD, K_point=K_A, poles=POLES_A)


def fails(call, match):
    with pytest.raises(checks.AnswerError, match=match):
        call()


# ------------------------------------------------------------------------- controllability


def test_controllability_right_answers_and_the_scaling_they_name():
    ok = checks.controllability_matrix(C, 4, COND, A, B, Km=P.Km)
    assert ok and "torque input, SI units" in ok.message and "another norm" not in ok.message
    assert "controllable" in ok.message
    for norm in ("fro", 1, np.inf):  # another norm's condition number is of the same size
        other = checks.controllability_matrix(C, 4, np.linalg.cond(C, norm), A, B)
        assert other and "another norm's condition number" in other.message
    assert checks.controllability_matrix(C.tolist(), np.int64(4), np.float32(COND), A, B)


def test_controllability_names_each_mistake():
    for C_bad, rank, cond, message in (
        (C.T, 4, COND, "transposed"),
        (C[:, ::-1], 4, COND, "reverse order"),
        (P.Km * C, 4, COND, r"voltage input B_u = Km B"),
        (C / P.Km, 4, COND, "divided by Km"),
        (-C, 4, COND, "wrong sign"),
        (7.0 * C, 4, COND, r"7 times \[B, A B"),
        (np.hstack([B, A @ B, (A**2) @ B, (A**3) @ B]), 4, COND, r"A\*\*2 and A\*\*3"),
        (np.hstack([B, A.T @ B, A.T @ A.T @ B, A.T @ A.T @ A.T @ B]), 4, COND, r"A\.T"),
        (np.hstack([B, A @ B, A @ B, A @ A @ A @ B]), 4, COND, r"column 2 \(A\^2 B\) is wrong"),
        (C, 3, COND, "ctrb_rank = 3 is wrong"),
        (C, 4, 1 / COND, "reciprocal"),
        (C, 4, COND**2, r"C\^T C"),
        (C, 4, np.linalg.cond(A), "A is singular"),  # cond(A) = inf: theta1 is not in A
        (C, 4, 40 * COND, "not of the size"),
        (C, 4, -1.0, "finite number >= 1"),
    ):
        fails(lambda c=C_bad, r=rank, k=cond: checks.controllability_matrix(c, r, k, A, B,
                                                                            Km=P.Km), message)
    # every wrong part is named at once
    fails(lambda: checks.controllability_matrix(C.T, 3, 1 / COND, A, B),
          "transposed.*ctrb_rank = 3.*reciprocal")
    fails(lambda: checks.controllability_matrix(C, 4.5, COND, A, B), "whole number")
    fails(lambda: checks.controllability_matrix(C[:3], 4, COND, A, B), r"shape \(4, 4\)")


def test_controllability_unanswered():
    for args in ((..., ..., ...), (C, ..., COND), (C, 4, None)):
        result = checks.controllability_matrix(*args, A, B)
        assert not result and result.status == "unanswered"


# ------------------------------------------------------------------------------- rig gains


def test_rig_gain_conversion_right_and_each_slip_named():
    assert checks.rig_gain_conversion(GAINS_A, K_A, P.Km)
    assert checks.rig_gain_conversion({k: np.float64(v) for k, v in GAINS_A.items()},
                                      K_A[0], P.Km)
    scaled = {k: v * P.Km for k, v in GAINS_A.items()}  # K itself, not divided
    for wrong, message in (
        (scaled, "K's own numbers"),
        ({k: v * P.Km**2 for k, v in GAINS_A.items()}, "multiplied K by Km"),
        ({k: v / P.Km for k, v in GAINS_A.items()}, "divided by Km twice"),
        ({k: -v for k, v in GAINS_A.items()}, "every sign is flipped"),
        ({**GAINS_A, "Kp1": -GAINS_A["Kp1"]}, "Kp1 has the wrong sign"),
        ({**GAINS_A, "Kp2": GAINS_A["Kd1"], "Kd1": GAINS_A["Kp2"]}, "Kp2 and Kd1 are swapped"),
        ({k: float(f"{v:.3g}") for k, v in GAINS_A.items()}, "close but not exact"),
        ({**GAINS_A, "Kd2": 2 * GAINS_A["Kd2"]}, "Kd2 is wrong"),
        (list(GAINS_A.values()), "must be a dict"),
        ({**GAINS_A, "Kp3": 1.0}, "unknown Kp3"),
        ({k: v for k, v in GAINS_A.items() if k != "Kd2"}, "missing Kd2"),
        ({**GAINS_A, "Kp1": "-2.4"}, r"my_rig_gains\['Kp1'\] must be a number"),
    ):
        fails(lambda w=wrong: checks.rig_gain_conversion(w, K_A, P.Km), message)
    assert not checks.rig_gain_conversion({k: ... for k in GAINS_A}, K_A, P.Km)
    assert checks.rig_gain_conversion(..., K_A, P.Km).status == "unanswered"


# ------------------------------------------------------------------------ the own designs


def test_own_designs_right_reports_every_criterion_of_every_design():
    ok = checks.own_designs({"quick": QUICK, "gentle": GENTLE}, P, choice="quick", u_max=5.0)
    assert ok
    for name in ("quick", "gentle"):
        assert f"{name}: " in ok.message
    assert ok.message.count("bandwidth ok") == 2 and ok.message.count("clamp ok") == 2
    assert ok.message.count("settling ok") == 2 and "on the rig: 'quick'" in ok.message
    assert "peak 4.30 V <= 5 V from 0.1 rad" in ok.message


def test_own_designs_names_the_missed_criterion_and_the_way_to_move():
    at_10 = {"quick": QUICK, "fast": design.poles_from_specs([0.7, 0.9], [10.0, 20.0])}
    assert checks.own_designs(at_10, P, choice="fast", u_max=10.0)
    # the same designs at the real rig's 5 V clamp: the fast one asks for too much
    fails(lambda: checks.own_designs(at_10, P, choice="fast", u_max=5.0),
          r"fast: .*\n  bandwidth ok.*\n  clamp MISSED: peak .* > 5 V")
    for bad, message in (
        ([-1.0] * 4, r"clamp MISSED: falls after 0\.\d\d s: .*too slow.*\n  settling MISSED"),
        ([-60.0] * 4, r"bandwidth MISSED: fastest \|s\| = 60 rad/s.*\n  clamp MISSED: not run"),
        (design.poles_from_specs([0.15, 0.9], [6.0, 12.0]),
         r"clamp ok.*\n  settling MISSED: 4\.6 s > 3 s: the least-damped pair"),
    ):
        fails(lambda b=bad: checks.own_designs({"quick": QUICK, "mine": b}, P, choice="quick",
                                               u_max=5.0), message)
    fails(lambda: checks.own_designs({"quick": QUICK}, P, choice="quick"), "two or three")
    four = {str(i): QUICK * (1 + 0.01 * i) for i in range(4)}
    fails(lambda: checks.own_designs(four, P, choice="0"), "two or three designs, yours has 4")
    fails(lambda: checks.own_designs({"a": QUICK, "b": QUICK[::-1]}, P, choice="a"),
          "are the same poles")
    fails(lambda: checks.own_designs({"a": QUICK, "b": GENTLE}, P, choice="c"),
          "my_choice must be one of 'a', 'b'")
    fails(lambda: checks.own_designs({"a": QUICK, "b": [0.7, 6.0, 0.9, 12.0]}, P, choice="a"),
          r"my_designs\['b'\].*not \(zeta, omega_n\)")
    fails(lambda: checks.own_designs({"a": QUICK, "b": QUICK[:3]}, P, choice="a"),
          r"my_designs\['b'\] must be 4 poles")
    fails(lambda: checks.own_designs([QUICK, GENTLE], P, choice="a"), "must be a dict")


def test_own_designs_unanswered():
    for designs, choice in (({"first": ..., "second": ...}, ...), ({"a": QUICK, "b": GENTLE},
                                                                   ...), (..., "a")):
        assert checks.own_designs(designs, P, choice=choice).status == "unanswered"


# ------------------------------------------------------------------------- the rod model


def test_rod_redesign_right_and_each_part_named():
    assert checks.rod_redesign(P_ROD, ROD_POLES, K_ROD, **ROD)
    assert checks.rod_redesign(P_ROD, list(ROD_POLES[::-1]), K_ROD[0].tolist(), **ROD)
    for p_rod, poles, K, message in (
        (P, ROD_POLES, K_ROD, "p_rod is p unchanged"),
        (P.with_(m1=P.m1 + M_ROD), ROD_POLES, K_ROD, "counts m2 twice"),
        (P.with_(m2=M_ROD), ROD_POLES, K_ROD, "p_rod changes m2"),
        (P_ROD.with_(l2=0.1), ROD_POLES, K_ROD, "p_rod changes l2"),
        (P.with_(m1=1.5 * P.m1), ROD_POLES, K_ROD, r"p_rod\.m1 is wrong"),
        (P_ROD, POLES_A, K_ROD, "the poles you asked for"),
        (P_ROD, np.linalg.eigvals(A_ROD), K_ROD, "open-loop poles"),
        (P_ROD, ROD_POLES * 1.1, K_ROD, r"not eig\(A_rod - B_rod K_point\)"),
        (P_ROD, ROD_POLES, K_A, "K_rod is the point-mass gain"),
        (P_ROD, ROD_POLES, K_ROD / P.Km, "voltage input"),
        (P_ROD, ROD_POLES, 1.2 * K_ROD, "does not place the chosen poles"),
    ):
        fails(lambda a=p_rod, b=poles, c=K: checks.rod_redesign(a, b, c, **ROD), message)
    # a wrong p_rod and the poles that follow from it: both said, the second as a consequence
    wrong = P.with_(m1=P.m1 + M_ROD)
    follow = design.closed_loop_poles(*model.linearize(wrong, "up"), K_A)
    fails(lambda: checks.rod_redesign(wrong, follow, K_ROD, **ROD),
          r"counts m2 twice.*rod_poles follow from your p_rod")
    fails(lambda: checks.rod_redesign(P.to_dict(), ROD_POLES, K_ROD, **ROD), "got a dict")
    fails(lambda: checks.rod_redesign(P_ROD, ROD_POLES, K_ROD, **{**ROD, "m_rod": 0.01}),
          "must exceed m2")
    assert checks.rod_redesign(..., ROD_POLES, K_ROD, **ROD).status == "unanswered"


# ------------------------------------------------------------ any input: a result or a message

anything = st.one_of(
    st.none(), st.just(...), st.booleans(), st.integers(-10, 10),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=4),
    st.complex_numbers(max_magnitude=1e3),
    st.lists(st.floats(-1e3, 1e3), max_size=6),
    st.lists(st.complex_numbers(max_magnitude=60), min_size=4, max_size=4),
    st.dictionaries(st.text(max_size=4), st.floats(-1e3, 1e3), max_size=4),
    st.sampled_from([C, C.T, A, B, K_A, POLES_A, GAINS_A, P, P.to_dict(), [[1, 2], [3]],
                     object(), {"a": QUICK}, {"Kp1": "x", "Kp2": 1, "Kd1": 1, "Kd2": 1}]),
)


def either(valid):
    return st.one_of(st.just(valid), anything)


def _answers_or_refuses(check, *args, **kwargs):
    try:
        result = check(*args, **kwargs)
    except checks.AnswerError as exc:
        message = str(exc).strip()
    else:
        assert isinstance(result, checks.CheckResult)
        assert result.status in ("correct", "unanswered")
        message = result.message
    assert message


@settings(max_examples=60, deadline=None)
@given(either(C), either(4), either(COND), either(A), either(B), either(None))
def test_controllability_matrix_any_input(C_, rank, cond, A_, B_, Km):
    _answers_or_refuses(checks.controllability_matrix, C_, rank, cond, A_, B_, Km=Km)


@settings(max_examples=60, deadline=None)
@given(either(GAINS_A), either(K_A), either(P.Km))
def test_rig_gain_conversion_any_input(gains, K, Km):
    _answers_or_refuses(checks.rig_gain_conversion, gains, K, Km)


@settings(max_examples=25, deadline=None)
@given(either({"quick": QUICK, "gentle": GENTLE}) | st.dictionaries(
           st.sampled_from(["a", "b", "c"]), anything, max_size=3),
       either(P), either("quick") | st.sampled_from(["a", "b"]), either(0.1), either(5.0))
def test_own_designs_any_input(designs, p, choice, tilt, u_max):
    _answers_or_refuses(checks.own_designs, designs, p, choice=choice, tilt=tilt, u_max=u_max)


@settings(max_examples=40, deadline=None)
@given(either(P_ROD), either(ROD_POLES), either(K_ROD), either(P), either(M_ROD),
       either(K_A), either(POLES_A))
def test_rod_redesign_any_input(p_rod, poles, K, p, m_rod, K_point, poles_a):
    _answers_or_refuses(checks.rod_redesign, p_rod, poles, K, p=p, m_rod=m_rod,
                        K_point=K_point, poles=poles_a)


def test_new_checks_are_exported():
    for name in ("controllability_matrix", "rig_gain_conversion", "own_designs",
                 "rod_redesign"):
        assert name in checks.__all__ and callable(getattr(checks, name))
    assert math.isclose(COND, design.controllability(A, B).cond, rel_tol=1e-12)

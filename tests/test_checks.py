"""labkit.checks: unanswered, correct and wrong answers to the prelab exercises."""

import numpy as np
import pytest
import sympy as sp

from labkit import checks, derivation

S = derivation.symbols()
A_DOWN, B_DOWN = derivation.linearize("down")
A_UP, B_UP = derivation.linearize("up")
SOL = derivation.identification_solution()
W = SOL["symbols"]
SIGMA, M2, L2 = sp.symbols("sigma m2 l2")


def fails(check, *args, match):
    with pytest.raises(checks.AnswerError, match=match):
        check(*args)


@pytest.mark.parametrize("placeholder", [..., None])
def test_unanswered_is_reported_not_raised(placeholder):
    for result in (
        checks.down_linearization(placeholder, placeholder),
        checks.arm_identification(placeholder, placeholder, placeholder),
        checks.pendulum_damping(placeholder),
    ):
        assert not result
        assert result.status == "unanswered"
        assert "not answered yet" in repr(result)


def test_correct_answers_pass_in_any_equivalent_form():
    # expanded, with the student's own symbols (no assumptions), and as nested lists
    m1, m2, l1, l2, b1, b2, g = sp.symbols("m1 m2 l1 l2 b1 b2 g")
    mine = {S.m1: m1, S.m2: m2, S.l1: l1, S.l2: l2, S.b1: b1, S.b2: b2, S.g: g}
    A = A_DOWN.subs(mine).applyfunc(sp.expand)
    assert checks.down_linearization(A.tolist(), list(B_DOWN.subs(mine)))
    assert checks.down_linearization(np.array(A_DOWN.tolist(), dtype=object), B_DOWN.T)
    assert checks.arm_identification(SOL["m1"], SOL["Km"], SOL["b1_from_b"])
    assert checks.arm_identification(SOL["m1"], SOL["Km"], SOL["b1"])
    assert checks.pendulum_damping(2 * SIGMA * M2 * L2**2)


def test_upright_answer_is_recognised_only_when_both_matrices_are_upright():
    fails(checks.down_linearization, A_UP, B_UP, match="UPRIGHT linearization")
    # one sign slip in B (which makes B alone equal the upright B) is a sign slip
    fails(
        checks.down_linearization,
        A_DOWN,
        sp.Matrix([0, 0, B_DOWN[2], -B_DOWN[3]]),
        match=r"1 wrong entry: B_down\[3, 0\] \(row theta2_ddot\) has the wrong sign",
    )


def test_wrong_entries_are_located_and_explained():
    wrong = A_DOWN.copy()
    wrong[3, 1] = 2 * wrong[3, 1]
    fails(
        checks.down_linearization,
        wrong,
        B_DOWN,
        match=r"1 wrong entry: A_down\[3, 1\] \(row theta2_ddot, column theta2\) should be",
    )
    fails(checks.down_linearization, A_DOWN.subs(S.g, 9.81), B_DOWN, match=r"it lacks g")
    fails(
        checks.down_linearization, A_DOWN * sp.Float(0.99999), B_DOWN, match="close but not exact"
    )
    fails(
        checks.down_linearization,
        A_DOWN.subs({S.b1: 0, S.b2: 0}),
        B_DOWN,
        match="damping terms are missing",
    )


def test_shapes_symbols_numbers_and_functions():
    fails(checks.down_linearization, sp.zeros(3, 3), B_DOWN, match=r"shape \(4, 4\)")
    fails(
        checks.down_linearization,
        A_DOWN.subs({S.m1: sp.Symbol("m_1"), S.l1: sp.Symbol("l_1")}),
        B_DOWN,
        match=r"uses l_1, m_1, which are not among",
    )
    fails(checks.down_linearization, A_DOWN, S.Km * B_DOWN, match="torque input tau")
    fails(checks.down_linearization, A_DOWN.subs(S.g, S.x[0]), B_DOWN, match="state symbol")
    fails(checks.down_linearization, A_DOWN.subs(S.g, S.theta2), B_DOWN, match="functions of time")
    numeric = sp.Matrix(4, 4, lambda i, j: i + j)
    fails(checks.down_linearization, numeric, sp.Matrix([0, 0, 1, -1]), match="no symbols")


def test_identification_errors():
    # a wrong formula that only depends on omega_b / omega_a must not pass
    fails(
        checks.arm_identification,
        S.m0 * S.r0**2 / (3 * S.l1**2),
        SOL["Km"],
        SOL["b1"],
        match="m1_expr should evaluate",
    )
    fails(
        checks.arm_identification,
        SOL["m1"],
        -SOL["Km"],
        SOL["b1"],
        match="Km_expr has the wrong sign",
    )
    fails(
        checks.arm_identification,
        SOL["m1"],
        W.omega_a**2 * S.m1 * S.l1**2 / S.Kp,
        SOL["b1"],
        match="substitute your m1_expr",
    )
    fails(
        checks.arm_identification,
        SOL["m1"].subs(S.r0, S.l1),
        SOL["Km"],
        SOL["b1"],
        match="r0 is a symbol of its own",
    )
    fails(
        checks.arm_identification,
        [SOL["m1"]],
        SOL["Km"],
        SOL["b1"],
        match=r"take its element \[0\]",
    )


def test_pendulum_damping_errors():
    fails(checks.pendulum_damping, SIGMA == 1, match="equation or a True/False")
    fails(checks.pendulum_damping, sp.Eq(S.b2, 2 * SIGMA * M2 * L2**2), match="equation")
    fails(checks.pendulum_damping, 2 * sp.Symbol("zeta") * M2 * L2**2, match="decay rate")
    fails(checks.pendulum_damping, sp.Function("f")(M2), match="undefined functions")
    fails(checks.pendulum_damping, sp.Matrix([1, 2]), match="one expression")
    fails(checks.pendulum_damping, SIGMA * M2 * L2**2, match="should evaluate to")


def test_answer_error_renders_without_traceback():
    try:
        checks.pendulum_damping(-2 * SIGMA * M2 * L2**2)
    except checks.AnswerError as exc:
        lines = exc._render_traceback_()
    assert "wrong sign" in lines[0]
    assert len(lines) == 2


# ------------------------------------------- notebooks 01 and 02: review findings (review_12)
import math  # noqa: E402

from uncertainties import ufloat  # noqa: E402


def _cf_data():
    # two runs computed from m1 = 0.0338 kg, Km = 0.005 N m/V, b1 = 3.4e-4 N m s/rad (< 1 in SI)
    l1, r0, m0, kp, m1, km, b1 = 0.083, 0.083, 0.05, 2.0, 0.0338, 0.005, 3.4e-4
    ja, jb = m1 * l1**2, m1 * l1**2 + m0 * r0**2
    return dict(omega_a=math.sqrt(km * kp / ja), omega_b=math.sqrt(km * kp / jb),
                sigma_a=b1 / (2 * ja), sigma_b=b1 / (2 * jb), Kp=kp, m0=m0, r0=r0, l1=l1)


CF_TRUE = (0.0338, 0.005, 3.4e-4)


def test_closed_form_tolerance_is_relative():
    d = _cf_data()
    assert checks.closed_form_identification(*CF_TRUE, **d)
    # 0.1 % off was accepted by the old absolute tolerance 1e-6 on b1 ~ 3e-4
    for i in range(3):
        off = list(CF_TRUE)
        off[i] *= 1.001
        fails(lambda *a: checks.closed_form_identification(*a, **d), *off,
              match="close but not exact")
    # three significant figures of m1 read as rounding, not as a wrong formula
    fails(lambda *a: checks.closed_form_identification(*a, **d), 0.03381, *CF_TRUE[1:],
          match="close but not exact")


def test_closed_form_diagnoses_typical_slips():
    d = _cf_data()
    m1, km, b1 = CF_TRUE
    ja_over = d["omega_a"] ** 2 / d["omega_b"] ** 2  # J_b / J_a
    cases = [
        ((m1, km, b1 / 2), "sigma = b1/\\(2J\\)"),
        ((m1, km, b1 * d["omega_a"]), "errata item 5"),
        ((1e3 * m1, 1e3 * km, 1e3 * b1), "kg"),
        ((m1, km, b1 * ja_over), "its own run"),
        ((m1, km * 180 / math.pi, b1), "V/rad"),
        ((m1, km * (1 - d["sigma_a"] ** 2 / d["omega_a"] ** 2), b1), "damped omega_a"),
    ]
    for args, message in cases:
        fails(lambda *a: checks.closed_form_identification(*a, **d), *args, match=message)


def test_closed_form_number_types():
    d = _cf_data()
    fails(lambda *a: checks.closed_form_identification(*a, **d), "0.0338", *CF_TRUE[1:],
          match="text")
    assert checks.closed_form_identification(np.array([CF_TRUE[0]]), *CF_TRUE[1:], **d)
    fails(lambda *a: checks.closed_form_identification(*a, **d), np.full(3, CF_TRUE[0]),
          *CF_TRUE[1:], match="average the trials")


def test_closed_form_reference_catches_changed_data():
    d = _cf_data()
    assert checks.closed_form_identification(*CF_TRUE, **d, reference_m1=ufloat(0.0335, 1e-4))
    changed = d | {"m0": 50.0}  # a student's `m0 = 50  # g` copied into the data
    m1 = CF_TRUE[0] * 1e3
    fails(lambda *a: checks.closed_form_identification(*a, **changed, reference_m1=0.0335),
          m1, CF_TRUE[1] * 1e3, CF_TRUE[2] * 1e3, match="data were changed")


def test_least_sensitive_m1_rounded_and_types():
    good, bad = ufloat(0.033808, 0.000055), ufloat(0.03223, 0.00073)
    kw = dict(from_frequencies=good, from_decay_rates=bad)
    assert checks.least_sensitive_m1(np.array([good.n]), **kw)
    fails(lambda v: checks.least_sensitive_m1(v, **kw), 0.0338, match="rounded")
    fails(lambda v: checks.least_sensitive_m1(v, **kw), "0.0338", match="text")


def test_friction_model_message_grammar():
    from labkit import datasets, fitting

    rec = datasets.load(datasets.REAL_FREE_SWING)
    sel = fitting.identify_pendulum_damping(rec, m2=0.012, l2=0.082).friction
    wrong = next(k for k in ("viscous", "coulomb") if k != sel.best)
    fails(checks.friction_model, wrong, sel, match="as the best model")


def test_linear_validity_limit_degrees_and_between():
    angles = [0.05, 0.1, 0.15, 0.2, 0.3]
    fits = [99.0, 97.0, 93.0, 89.0, 91.0]
    for deg in (8.6, 9.0):  # read off in degrees, not the exact conversion
        fails(lambda v: checks.linear_validity_limit(v, angles, fits, threshold=90.0), deg,
              match="looks like degrees")
    fails(lambda v: checks.linear_validity_limit(v, angles, fits, threshold=90.0), 0.16,
          match="between 0.15 and 0.2")
    assert checks.linear_validity_limit(0.15 * (1 + 1e-9), angles, fits, threshold=90.0)


def test_largest_discrepancy_ignores_case_and_names_the_table():
    gains = {"distributed inertia": 27.4, "arm friction": 21.6, "loop delay": 0.5}
    assert checks.largest_discrepancy("Distributed  Inertia", gains)
    fails(checks.largest_discrepancy, "Arm friction", gains, match="removed from the full model")


def test_prediction_linearization_reminds_of_the_state_order():
    from labkit import model
    from labkit.params import example_params

    p = example_params()
    A, B = model.linearize(p, "down", input="voltage")
    perm = [2, 3, 0, 1]  # rates first
    fails(checks.prediction_linearization, A[np.ix_(perm, perm)], B[perm], p,
          match="state order")


# ------------------------------------------- notebook 03 (matched_gain, voltage_limited_poles)
# review_03 findings: tolerances, entry-by-entry diagnoses, directions of the pole advice


@pytest.fixture(scope="module")
def class_rig():
    from labkit import datasets, design, model

    p = datasets.load_identified().params
    A, B = model.linearize(p, "up")
    poles = design.poles_from_specs([0.7, 0.9], [6.0, 12.0])
    return p, A, B, poles, design.place(A, B, poles)[0]


def test_matched_gain_accepts_the_printed_precision(class_rig):
    # design.verify_placement used to reject these with a raw PlacementError (condition
    # number ~1e3), and 6 significant figures (what the notebook prints) read as rounded
    p, A, B, poles, K = class_rig
    for near in (K * (1 + 9e-7), [float(f"{v:.7g}") for v in K],
                 [float(f"{v:.6g}") for v in K]):
        assert checks.matched_gain(near, A, B, poles, params=p)
    fails(checks.matched_gain, [float(f"{v:.5g}") for v in K], A, B, poles,
          match="close but not exact.*places the closed-loop poles at")
    fails(checks.matched_gain, np.round(K, 3), A, B, poles, match="rounded to 3 decimal places")


def test_matched_gain_compares_entry_by_entry_and_names_the_mistake(class_rig):
    from labkit import design, model

    p, A, B, poles, K = class_rig
    swapped = design.place(A, B, design.poles_from_specs([0.9, 0.7], [6.0, 12.0]))[0]
    undamped = design.place(*model.linearize(p.with_(b1=0.0, b2=0.0), "up"), poles)[0]
    down = design.place(*model.linearize(p, "down"), poles)[0]
    decay = np.concatenate([np.roots([1, 2 * 0.7, 36]), np.roots([1, 2 * 0.9, 144])])
    voltage = design.place(*model.linearize(p, "up", input="voltage"), poles)[0]
    for wrong, message in (
        (swapped, r"k3, k4 are wrong\. K_matched places the closed-loop poles at -8\.400"),
        (undamped, "without damping"),
        (down, "hanging"),
        (K * [1, -1, 1, -1], "k2 and k4"),
        (K * [-1, 1, -1, 1], "k1 and k3"),
        (design.place(A, B, decay)[0], "erratum 5"),
        (voltage, r"voltage input B_u = Km B"),
        (K + [1e14, 0, 0, 0], "spurious root"),
    ):
        with pytest.raises(checks.AnswerError, match=message):
            checks.matched_gain(wrong, A, B, poles, params=p)
    # without params a design on another model is still not called "rounding"
    fails(checks.matched_gain, undamped, A, B, poles, match=r"k3 is wrong\. K_matched places")


def test_matched_gain_explains_sympy_output(class_rig):
    p, A, B, poles, K = class_rig
    ks = sp.symbols("k1:5")
    sol = {k: sp.Float(v) for k, v in zip(ks, K, strict=True)}
    fails(checks.matched_gain, [sol], A, B, poles, match=r"list of dicts: use \[sol\[0\]\[k\]")
    fails(checks.matched_gain, sol, A, B, poles, match=r"a dict: use \[sol\[k\]")
    fails(checks.matched_gain, list(ks), A, B, poles, match="still contains the symbols k1, k2")
    fails(checks.matched_gain, [sol[ks[0]], ks[1], 0, 0], A, B, poles, match="symbols k2")
    assert checks.matched_gain([sol[k] for k in ks], A, B, poles)
    # a complex NumPy array with zero imaginary parts (no ComplexWarning: warnings are errors)
    assert checks.matched_gain(K.astype(complex), A, B, poles)
    fails(checks.matched_gain, K + 1e-3j * np.abs(K), A, B, poles, match="complex entries")


def test_voltage_limited_poles_says_which_way_to_move(class_rig):
    from labkit import design

    p = class_rig[0]
    for wrong, message in (
        ([-1.0] * 4, r"falls over after 0\.78 s: the arm swings 3\.45 rad .* too slow"),
        ([-1.5] * 4, "falls over after .* too slow"),
        ([-15.0] * 4, r"asks for 11\.1 V at release .* too fast"),
        ([-2.0] * 4, r"not settled to 2 % within the 5 s simulated: the slowest poles"),
        (design.poles_from_specs([0.1, 0.9], [6.0, 12.0]),
         r"least-damped pair \(zeta = 0\.10, Re s = -0\.60 1/s\) decays too slowly "
         r"\(4/\|Re s\| ~ 6\.7 s\)"),
        ([0.7, 6.0, 0.9, 12.0], r"not \(zeta, omega_n\): use design\.poles_from_specs"),
        ([(0.7, 6.0), (0.9, 12.0)], r"not \(zeta, omega_n\)"),
        ([-1e6] * 4, "beyond the rig's bandwidth of 50 rad/s"),  # before simulating or placing
        (design.poles_from_specs([0.7, 0.7], [20.0, 60.0]), "bandwidth"),
    ):
        fails(checks.voltage_limited_poles, wrong, p, match=message)
    fails(lambda q: checks.voltage_limited_poles(q, p, tilt=0.2),
          design.poles_from_specs([0.7, 0.1], [6.0, 12.0]), match="too lightly damped")


def test_answered_is_true_only_for_a_right_answer():
    from labkit.checks import answered

    def check(x):
        if x is ...:
            return checks.CheckResult("ex", "unanswered", "not answered yet")
        if x != 1:
            raise checks.AnswerError("wrong")
        return checks.CheckResult("ex", "correct", "right")

    assert answered(check, 1) is True
    assert answered(check, ...) is False  # unanswered
    assert answered(check, 2) is False  # wrong: no AnswerError escapes

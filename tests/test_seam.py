"""The system seam holds: a system labkit has never seen runs through the generic parts.

This file defines a third system of its own, a pendulum on the motor shaft (no arm): state
``[theta, theta_dot]``, ``theta = 0`` hanging, ``pi`` upright,

    m l^2 theta'' = Km u - b theta' - m g l sin(theta),

with its own parameter dataclass, NumPy dynamics, analytic linearization, energy and compiled
plant, and runs it through ``simulate``, ``linearize``, ``place``, ``lqr``, ``evaluate``,
``region_of_attraction``, ``robustness``, the explorer and the plots with no change to labkit.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from labkit import closedloop, design, plots, simulate, widgets
from labkit.params import example_params
from labkit.simulate import LinearFeedback, Plant, plant_rhs
from labkit.systems import System
from labkit.systems.single import SINGLE

# ------------------------------------------------------------------ the system, defined here


@dataclasses.dataclass(frozen=True, kw_only=True)
class ShaftParams:
    """Point mass ``m`` (kg) at ``l`` (m) on the motor shaft; damping ``b`` (N m s/rad);
    torque per volt ``Km`` (N m/V); gravity ``g`` (m/s^2)."""

    m: float = 0.05
    l: float = 0.1  # noqa: E741 - the pendulum's length, as the handout names it
    b: float = 1e-4
    Km: float = 0.005
    g: float = 9.81

    def __post_init__(self):
        for f in ("m", "l", "Km", "g"):
            if not getattr(self, f) > 0:
                raise ValueError(f"{f} must be > 0, got {getattr(self, f)!r}")
        if not self.b >= 0:
            raise ValueError(f"b must be >= 0, got {self.b!r}")


def shaft_dynamics(p: ShaftParams, x, tau=0.0):
    x = np.asarray(x, dtype=float)
    th, thd = x[..., 0], x[..., 1]
    thdd = (tau - p.b * thd - p.m * p.g * p.l * np.sin(th)) / (p.m * p.l**2)
    return np.stack([thd, thdd], axis=-1)


def shaft_linearize(p: ShaftParams, about="up", input="torque"):
    c = math.cos(SHAFT_EQUILIBRIA[about][0])  # +1 hanging, -1 upright
    J = p.m * p.l**2
    A = np.array([[0.0, 1.0], [-c * p.g / p.l, -p.b / J]])
    B = np.array([[0.0], [1.0 / J]])
    return A, (p.Km * B if input == "voltage" else B)


def shaft_energy(p: ShaftParams, x):
    x = np.asarray(x, dtype=float)
    return 0.5 * p.m * p.l**2 * x[..., 1] ** 2 + p.m * p.g * p.l * (1 - np.cos(x[..., 0]))


@plant_rhs
def _shaft_rhs(x, u, c, out):  # pragma: no cover - compiled
    # c = [m l^2, m g l, b, Km]; u in V
    out[0] = x[1]
    out[1] = (c[3] * u - c[2] * x[1] - c[1] * math.sin(x[0])) / c[0]


def shaft_plant(p: ShaftParams) -> Plant:
    c = [p.m * p.l**2, p.m * p.g * p.l, p.b, p.Km]
    return Plant(_shaft_rhs, np.array(c), ("theta", "theta_dot"), "pendulum on the shaft")


SHAFT_EQUILIBRIA = {"down": (0.0, 0.0), "up": (math.pi, 0.0)}

SHAFT = System(
    name="pendulum on the motor shaft",
    state_names=("theta", "theta_dot"),
    state_units=("rad", "rad/s"),
    wrapped=(True, False),
    equilibria=SHAFT_EQUILIBRIA,
    input_name="tau",
    input_unit="N m",
    voltage_gain=lambda p: p.Km,
    dynamics=shaft_dynamics,
    linearize=shaft_linearize,
    energy=shaft_energy,
    plant=shaft_plant,
    gain_names=("Kp", "Kd"),
    params_type=ShaftParams,
    arm=None,
    nonnegative=("b",),
)

P = ShaftParams()
U_MAX = 0.5 * P.m * P.g * P.l / P.Km  # the motor holds at most 30 degrees against gravity
POLES = [-8.0 + 4.0j, -8.0 - 4.0j]


def _gain():
    A, B = SHAFT.linearize(P, "up", input="voltage")
    return design.place(A, B, POLES)


# ------------------------------------------------------------------------------ the contract


def test_the_system_fills_in_the_defaults_from_its_fields():
    assert SHAFT.n_states == 2 and SHAFT.n_coordinates == 1
    assert SHAFT.tilt == 0  # the first wrapped coordinate
    assert SHAFT.balance == "up"  # every wrapped angle at pi
    assert SHAFT.wrap_indices == (0,)
    np.testing.assert_array_equal(SHAFT.equilibrium(), [math.pi, 0.0])
    d = SHAFT.deviation([[math.pi + 0.1 + 2 * math.pi, 0.5]])
    np.testing.assert_allclose(d, [[0.1, 0.5]], atol=1e-12)
    # the single pendulum's seam is the model's own functions, not a copy
    from labkit import model, plants

    assert SINGLE.dynamics is model.dynamics and SINGLE.linearize is model.linearize
    assert SINGLE.plant is plants.point_mass_plant
    assert (SINGLE.tilt, SINGLE.arm, SINGLE.balance) == (1, 0, "up")
    np.testing.assert_array_equal(SINGLE.equilibrium("up"), [0.0, math.pi, 0.0, 0.0])
    with pytest.raises(TypeError):
        SINGLE.equilibria["up"] = (0.0,) * 4  # read-only
    # a controller (and the system it refers to) pickles and copies, as frozen values should
    import copy
    import pickle

    fb = pickle.loads(pickle.dumps(LinearFeedback([1.0, 2.0, 3.0, 4.0])))
    np.testing.assert_array_equal(fb.x_ref, [0.0, math.pi, 0.0, 0.0])
    assert copy.deepcopy(SINGLE).equilibria["up"] == SINGLE.equilibria["up"]


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"state_names": ("theta", "theta_dot", "x")}, "even number"),
        ({"state_units": ("rad",)}, "state_units must have one entry per state"),
        ({"equilibria": {"up": (math.pi,)}}, r"equilibrium 'up' must be a finite state of sh"),
        ({"equilibria": {}}, "at least one equilibrium"),
        ({"gain_names": ("Kp",)}, "gain_names must have one entry per state"),
        ({"tilt": 1}, r"tilt must be the index of a coordinate \(0..0: theta\)"),
        ({"balance": "sideways"}, "balance must be one of the equilibria"),
        ({"nonnegative": ("c",)}, "not fields of ShaftParams"),
        ({"state_names": ("t", "theta_dot")}, "not 't' or 'u'"),
    ],
)
def test_a_system_that_contradicts_itself_is_refused_with_the_field_named(change, match):
    good = {f.name: getattr(SHAFT, f.name) for f in dataclasses.fields(SHAFT)}
    good["equilibria"] = dict(SHAFT_EQUILIBRIA)
    System(**good)  # the fields as they are make a system
    with pytest.raises(ValueError, match=match):
        System(**(good | change))
    with pytest.raises(TypeError, match="dynamics must be callable"):
        System(**(good | {"dynamics": None}))
    with pytest.raises(ValueError, match="about must name an equilibrium of the pendulum on"):
        SHAFT.equilibrium("left")


# ------------------------------------------------------------------------------- the engine


def test_simulate_runs_the_systems_compiled_plant_against_its_own_dynamics():
    p = dataclasses.replace(P, b=0.0)
    x0 = [2.5, 0.0]
    df = simulate.simulate(p, x0, 2.0, system=SHAFT)
    assert list(df.columns) == ["t", "theta", "theta_dot", "u"]
    ref = solve_ivp(lambda _, x: SHAFT.dynamics(p, x, 0.0), (0.0, 2.0), x0, method="DOP853",
                    rtol=1e-11, atol=1e-12, t_eval=df["t"].to_numpy()).y.T
    assert np.abs(df[["theta", "theta_dot"]].to_numpy() - ref).max() < 1e-6
    e = SHAFT.energy(p, df[["theta", "theta_dot"]].to_numpy())
    assert np.ptp(e) < 1e-8 * e[0]
    # the plant's compiled rhs is the twin of the system's dynamics
    plant = SHAFT.plant(p)
    for x, u in (([0.3, -1.0], 2.0), ([3.0, 4.0], -1.0)):
        np.testing.assert_allclose(plant.derivative(x, u), SHAFT.dynamics(p, x, p.Km * u),
                                   rtol=1e-13)
    with pytest.raises(TypeError, match="ShaftParams"):
        simulate.simulate(example_params(), x0, 1.0, system=SHAFT)
    with pytest.raises(TypeError, match="PendulumParams"):
        simulate.simulate(P, [0.0, 0.1, 0.0, 0.0], 1.0)  # the default system is the single one


def test_linearize_is_the_jacobian_of_the_dynamics_at_each_equilibrium():
    for about in SHAFT.equilibria:
        A, B = SHAFT.linearize(P, about)
        x_eq = SHAFT.equilibrium(about)
        h = 1e-6
        J = np.column_stack([(SHAFT.dynamics(P, x_eq + h * e) - SHAFT.dynamics(P, x_eq - h * e))
                             / (2 * h) for e in np.eye(2)])
        np.testing.assert_allclose(A, J, rtol=1e-6, atol=1e-8)
        db = (SHAFT.dynamics(P, x_eq, h) - SHAFT.dynamics(P, x_eq, -h)) / (2 * h)
        np.testing.assert_allclose(B[:, 0], db, rtol=1e-6)


def test_place_and_lqr_design_for_the_system_and_feedback_wraps_its_angle():
    A, B = SHAFT.linearize(P, "up", input="voltage")
    K = _gain()
    np.testing.assert_allclose(np.sort_complex(design.closed_loop_poles(A, B, K)),
                               np.sort_complex(POLES), rtol=1e-9)
    res = design.lqr(A, B, np.diag([10.0, 1.0]), np.array([[1.0]]))
    assert np.all(res.poles.real < 0)
    fb = design.state_feedback(K, input="voltage", system=SHAFT)
    np.testing.assert_array_equal(fb.x_ref, [math.pi, 0.0])
    assert fb.wrap == (0,)
    # a pendulum that turned over once is upright again
    assert fb(0.0, [math.pi + 0.1, 0.0]) == pytest.approx(fb(0.0, [3 * math.pi + 0.1, 0.0]))
    gains = design.rig_gains(K * P.Km, P.Km, system=SHAFT)
    assert set(gains) == {"Kp", "Kd"}
    np.testing.assert_allclose(design.gain_vector(gains, P.Km, system=SHAFT), K * P.Km)
    with pytest.raises(ValueError, match=r"exactly the keys Kp, Kd \(Kp in V/rad, Kd in V s/rad\)"):
        design.gain_vector({"Kp1": 1.0}, P.Km, system=SHAFT)
    with pytest.raises(ValueError, match=r"equilibrium of the pendulum on the motor shaft \(2 st"):
        LinearFeedback([1.0, 2.0, 3.0, 4.0], about="up", system=SHAFT)


# ---------------------------------------------------------------------- closed-loop evaluation


def test_evaluate_balances_the_system_and_reports_its_own_figures():
    ev = closedloop.evaluate(P, _gain(), input="voltage", tilts=[0.05, 0.2], u_max=U_MAX,
                             system=SHAFT)
    np.testing.assert_allclose(np.sort_complex(ev.poles), np.sort_complex(POLES), rtol=1e-9)
    assert ev.stabilizes and ev.warnings == ()
    assert set(ev.gains) == {"Kp", "Kd"}
    assert ev.response.x.shape[2] == 2
    run = ev.runs.loc[0.2]
    assert math.isnan(run["arm_peak"])  # there is no arm
    assert 0 < run["settling_time"] < 1.5
    np.testing.assert_allclose(run["initial_voltage"], abs(ev.K[0]) * 0.2, rtol=1e-12)
    # the deviation is from the upright, the tilt on theta
    np.testing.assert_allclose(ev.deviation()[:, 0, 0], [0.05, 0.2], atol=1e-12)
    # the old import path of the evaluation takes the system too
    assert design.evaluate is closedloop.evaluate


def test_evaluate_sees_the_motor_give_up_past_its_static_limit():
    # 35 degrees needs more than the motor's static torque (30 degrees): no gain recovers it
    ev = closedloop.evaluate(P, _gain(), input="voltage", tilts=[math.radians(35)],
                             u_max=U_MAX, system=SHAFT)
    assert not ev.stabilizes
    assert any(w.startswith("saturation") for w in ev.warnings)
    assert any(w.startswith("not recovered") for w in ev.warnings)


def test_region_of_attraction_stops_at_the_static_torque_limit():
    roa = closedloop.region_of_attraction(
        P, _gain(), input="voltage", phi=np.linspace(-1.0, 1.0, 11), phi_dot=[-2.0, 0.0, 2.0],
        t_final=2.0, u_max=U_MAX, tilt_resolution=0.01, system=SHAFT)
    assert roa.recovered.shape == (3, 11)  # no arm: the map is (phi_dot, phi) alone
    static = math.asin(P.Km * U_MAX / (P.m * P.g * P.l))  # 30 degrees
    assert 0.8 * static < roa.max_tilt <= static
    assert roa.recovered[1, 5] and not roa.recovered[1, 0]
    with pytest.raises(ValueError, match="has no arm"):
        closedloop.region_of_attraction(P, _gain(), input="voltage", theta1=[0.0, 0.5],
                                        system=SHAFT)


def test_robustness_draws_the_systems_own_parameters():
    rob = closedloop.robustness(P, _gain(), {"m": 0.002, "b": 2e-4}, input="voltage", n=20,
                                tilt=0.1, t_final=2.0, u_max=U_MAX, system=SHAFT)
    assert rob.poles.shape == (20, 2)
    assert rob.fraction_stable == 1.0 and rob.fraction_recovered == 1.0
    assert (rob.draws["b"] >= 0).all()
    with pytest.raises(ValueError, match="fields of ShaftParams"):
        closedloop.robustness(P, _gain(), {"m1": 0.1}, input="voltage", system=SHAFT)


# ------------------------------------------------------------------------ explorer and plots


def test_explorer_and_plots_take_the_system():
    ex = widgets.explorer(P, zeta=(0.8,), omega=(9.0,), tilt_deg=5.0, t_final=2.0,
                          u_max=U_MAX, canvas="agg", system=SHAFT)
    assert set(ex.sliders) == {"zeta1", "omega1", "Kp", "Kd", "tilt_deg"}
    assert ex.result.evaluation.stabilizes
    ex.sliders["omega1"].value = 12.0
    np.testing.assert_allclose(ex.result.evaluation.omega_n, [12.0, 12.0], rtol=1e-9)
    assert ex.run_on_rig() is None and "single pendulum" in ex.readout.value
    with pytest.raises(ValueError, match="give 1 damping ratios"):
        widgets.explorer(P, canvas="agg", system=SHAFT)  # two pairs for a 2-state system

    from matplotlib.figure import Figure

    fig = Figure()
    axes = plots.response_axes(fig)
    lines = plots.evaluation_response(axes, ex.result.evaluation)
    t, phi = lines[0]["pendulum"].get_data()
    np.testing.assert_allclose(phi[0], math.radians(5.0), rtol=1e-12)
    assert np.isnan(lines[0]["arm"].get_ydata()).all()

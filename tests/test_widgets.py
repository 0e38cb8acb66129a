"""Tests for labkit.widgets: the pole/gain explorer (headless, by setting slider values)."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from labkit import design, example_params, widgets
from labkit.model import linearize


@pytest.fixture(scope="module")
def params():
    return example_params()


@pytest.fixture
def ex(params):
    return widgets.explorer(params, canvas="agg")


def placed_gains(p, zeta, omega):
    A, B = linearize(p, "up", input="voltage")
    K = design.place(A, B, design.poles_from_specs(zeta, omega))[0]
    return dict(zip(design.GAIN_NAMES, K, strict=True))


def test_explorer_result_is_the_pure_update_of_its_values(ex):
    again = widgets.explorer_update(ex.settings, ex.values())
    assert ex.result.gains == again.gains
    np.testing.assert_array_equal(ex.result.evaluation.response.x, again.evaluation.response.x)


def test_pole_slider_moves_the_design(ex, params):
    ex.sliders["omega2"].value = 14.0
    ex.sliders["zeta1"].value = 0.8
    ev = ex.result.evaluation
    np.testing.assert_allclose(sorted(ev.omega_n), sorted([6.0, 6.0, 14.0, 14.0]), rtol=1e-8)
    np.testing.assert_allclose(sorted(np.unique(np.round(ev.damping, 9))), [0.8, 0.9])
    want = placed_gains(params, (0.8, 0.9), (6.0, 14.0))
    for name in design.GAIN_NAMES:
        assert ex.result.gains[name] == pytest.approx(want[name], rel=1e-9)
        # the gain sliders show the design (what to type into the rig)
        assert ex.sliders[name].value == pytest.approx(want[name], rel=1e-9, abs=1e-12)
        assert ex.sliders[name].disabled


def test_gain_mode_uses_the_typed_gains(ex):
    ex.mode.value = "gains"
    assert all(not ex.sliders[n].disabled for n in design.GAIN_NAMES)
    assert all(ex.sliders[n].disabled for n in widgets.POLE_SLIDERS)
    ex.sliders["Kp2"].value = 25.0
    gains = {n: ex.sliders[n].value for n in design.GAIN_NAMES}
    assert ex.result.gains == pytest.approx(gains)
    A, B = linearize(ex.settings.p, "up", input="voltage")
    K = np.array([[gains[n] for n in design.GAIN_NAMES]])
    np.testing.assert_allclose(ex.result.evaluation.poles, design.closed_loop_poles(A, B, K))
    assert ex.result.requested is None


def test_gain_sliders_widen_for_a_fast_design(ex):
    ex.sliders["omega1"].value = 40.0
    ex.sliders["omega2"].value = 45.0
    for name in design.GAIN_NAMES:  # the slider kept the value instead of clipping it
        assert ex.sliders[name].value == pytest.approx(ex.result.gains[name], rel=1e-9)


def test_tilt_slider_and_readout(ex):
    ex.sliders["tilt_deg"].value = 10.0
    assert ex.result.tilt == pytest.approx(math.radians(10.0))
    assert ex.result.evaluation.runs.index[0] == pytest.approx(math.radians(10.0))
    text = ex.readout.value
    for name, value in ex.result.gains.items():
        assert f"{name} = {value:+.4f}" in text
    assert "settles in" in text


def test_saturating_design_shows_the_warning(ex):
    ex.sliders["omega1"].value = 30.0
    ex.sliders["omega2"].value = 55.0
    ex.sliders["tilt_deg"].value = 20.0
    ev = ex.result.evaluation
    assert any(w.startswith("saturation") for w in ev.warnings)
    assert any(w.startswith("bandwidth") for w in ev.warnings)
    assert "warning: saturation" in ex.readout.value
    assert np.max(np.abs(ev.response.u)) <= ex.settings.u_max + 1e-12


def test_rig_button_overlays_a_measurement_and_a_slider_clears_it(params):
    ex = widgets.explorer(params, canvas="agg", rig_url="sim://?student=class-rig",
                          t_final=2.0)
    ex.button.click()
    rec = ex.measured
    assert rec is not None
    assert rec.meta["experiment"] == "closed_loop"
    assert rec.meta["Kp2"] == pytest.approx(ex.result.gains["Kp2"])
    assert rec.meta["rig"] == "sim:class-rig"
    np.testing.assert_allclose(ex._meas["arm"].get_xdata(), rec.frame["t"])
    assert "measured on sim:class-rig" in ex.readout.value
    # the same press on a fresh rig gives the same recording (seeded noise)
    again = widgets.run_on_rig(ex.settings.rig_url, ex.result.gains, ex.result.tilt, 2.0)
    np.testing.assert_array_equal(again.frame.to_numpy(), rec.frame.to_numpy())
    ex.sliders["zeta2"].value = 0.8
    assert ex.measured is None
    assert len(ex._meas["arm"].get_xdata()) == 0


def test_rig_failure_is_reported_in_the_readout(params):
    ex = widgets.explorer(params, canvas="agg", rig_url="nosuch://")
    assert ex.run_on_rig() is None
    assert "the rig run failed: ValueError" in ex.readout.value


def test_blitted_update_draws_what_a_full_draw_draws(ex):
    ex.sliders["omega1"].value = 6.5  # small move: no limit change, blitted
    blitted = np.array(ex.figure.canvas.buffer_rgba()).copy()
    before = ex.full_draws
    ex.figure.canvas.draw()  # full draw: the draw_event handler adds the animated lines
    assert ex.full_draws == before + 1
    np.testing.assert_array_equal(np.array(ex.figure.canvas.buffer_rgba()), blitted)


def test_limits_follow_the_response(ex):
    ex.sliders["tilt_deg"].value = 30.0
    top = ex._axes[1].get_ylim()[1]
    assert top >= 1.1 * math.radians(30.0)
    ex.sliders["tilt_deg"].value = 1.0
    assert ex._axes[1].get_ylim()[1] < top / 3


def test_nice_ladder():
    assert [widgets._nice(v) for v in (0.9, 1.0, 1.2, 2.5, 6.0, 7.5, 0.031)] == pytest.approx(
        [1.0, 1.0, 1.5, 3.0, 7.0, 10.0, 0.05]
    )


def test_update_values_are_validated(ex):
    with pytest.raises(ValueError, match="mode"):
        widgets.explorer_update(ex.settings, ex.values() | {"mode": "both"})


def test_ipympl_canvas_keeps_the_global_backend():
    code = (
        "import matplotlib; matplotlib.use('agg'); import matplotlib.pyplot as plt\n"
        "from labkit import example_params, widgets\n"
        "ex = widgets.explorer(example_params(), t_final=1.0)\n"
        "assert matplotlib.get_backend() == 'agg', matplotlib.get_backend()\n"
        "from ipympl.backend_nbagg import Canvas\n"
        "assert isinstance(ex.figure.canvas, Canvas)\n"
        "ex.sliders['omega1'].value = 7.0\n"
        "assert ex.figure.canvas.frame_ready\n"
        "ex.figure.canvas.handle_draw({})\n"
        "assert not ex.figure.canvas.frame_ready\n"
        "assert ex.widget.children[-1] is ex.figure.canvas\n"
        "assert plt.get_fignums() == []\n"
    )
    subprocess.run([sys.executable, "-W", "error", "-c", code], check=True, timeout=120)


# ------------------------------------------------------------------ review_03 findings


def test_gain_sliders_respan_when_entering_gain_mode(ex):
    ex.sliders["omega1"].value = 60.0
    ex.sliders["omega2"].value = 60.0  # widens the (disabled) gain sliders a lot
    wide = ex.sliders["Kp1"].max
    ex.sliders["omega1"].value = 6.0
    ex.sliders["omega2"].value = 12.0
    ex.mode.value = "gains"
    for name in design.GAIN_NAMES:
        s = ex.sliders[name]
        k = ex.result.gains[name]
        assert s.value == pytest.approx(k, rel=1e-12)  # the design is kept
        assert s.max == pytest.approx(4 * abs(k)) and s.min == pytest.approx(-4 * abs(k))
        assert s.step == pytest.approx(s.max / 400)
    assert ex.sliders["Kp1"].max < wide / 10
    # moving a gain in gain mode does not re-span
    ex.sliders["Kp2"].value = 1.1 * ex.sliders["Kp2"].value
    assert ex.sliders["Kp2"].max == pytest.approx(4 * abs(ex.result.gains["Kp2"]) / 1.1)


def test_callbacks_never_raise_into_the_ui(ex):
    ex.mode.value = "gains"
    ex.sliders["Kp1"].value = float("nan")  # from Python: traitlets accepts it
    assert ex.result.evaluation is None and "finite" in ex.result.error
    assert "no design" in ex.readout.value and "finite" in ex.readout.value
    assert ex.run_on_rig() is None  # no design to run
    ex.sliders["Kp1"].value = -1.0  # and it recovers
    assert ex.result.evaluation is not None


def test_readout_units_poles_and_damping(ex):
    ex.sliders["tilt_deg"].value = 10.0
    text = ex.readout.value
    assert f"from a tilt of {math.radians(10):.3f} rad" in text and "deg" not in text
    # pole mode: the requested poles, not eig's rounding split of a 4-fold pole
    for name, v in (("zeta1", 1.0), ("zeta2", 1.0), ("omega1", 12.0), ("omega2", 12.0)):
        ex.sliders[name].value = v
    row = [r for r in ex.readout.value.split("<br>") if "closed-loop poles" in r][0]
    assert "requested" in row and "j" not in row.split("damping")[0]
    assert row.count("-12.000") == 4 and row.endswith("1.00, 1.00, 1.00, 1.00")
    # gain mode with zero gains: "-" for the poles at 0, the unstable one marked, no nan
    ex.mode.value = "gains"
    for name in design.GAIN_NAMES:
        ex.sliders[name].value = 0.0
    row = [r for r in ex.readout.value.split("<br>") if "closed-loop poles" in r][0]
    assert "nan" not in row and "- (pole at 0)" in row and "(unstable)" in row


def test_readout_of_a_fall_gives_voltages_before_the_fall(ex):
    ex.sliders["omega1"].value = 1.0
    ex.sliders["omega2"].value = 1.0
    run = ex.result.evaluation.runs.iloc[0]
    assert not run["stabilized"] and run["fall_time"] < ex.settings.t_final
    assert run["peak_voltage"] < 1e3  # not the millions of volts after the fall
    assert "falls after" in ex.readout.value and "at release" in ex.readout.value
    assert "slower poles" not in ex.readout.value  # too slow, not too fast
    # and the response is drawn up to the fall only (not the arm's hundreds of rad afterwards)
    assert ex._model["arm"].get_xdata().max() <= run["fall_time"] + 1e-12
    assert np.max(np.abs(ex._model["arm"].get_ydata())) < 10.0


def test_model_lines_share_one_colour_and_the_circle_is_marked_off_scale(ex):
    from matplotlib.colors import to_rgba

    colours = {to_rgba(line.get_color()) for line in ex._model.values()}
    assert len(colours) == 1
    assert ex._offscale.get_visible()  # design A: axes at about +-15 1/s, circle at 50
    ex.sliders["omega2"].value = 45.0
    assert not ex._offscale.get_visible()


def test_readout_lists_the_pole_pairs_in_the_sliders_order(ex):
    ex.sliders["omega1"].value = 20.0  # pair 1 now the faster one: still listed first
    row = [r for r in ex.readout.value.split("<br>") if "closed-loop poles" in r][0]
    first = complex(*design.poles_from_specs([ex.sliders["zeta1"].value], [20.0])[0:1])
    assert row.index(f"{first.real:+.3f}") < row.index(f"{-0.9 * 12.0:+.3f}")
    zetas = row.split("damping ratios")[1]
    assert zetas.index("0.70") < zetas.index("0.90")


def test_greyed_gain_sliders_show_the_rig_gains_to_the_typed_digit(ex):
    ex.sliders["omega1"].value = 7.5
    for name, k in ex.result.gains.items():
        s = ex.sliders[name]
        # the browser snaps a value to its slider's step: fine enough to change no digit
        assert s.step <= 1e-6 * max(abs(s.min), abs(s.max))
        assert s.readout_format == ".4f" and f"{s.value:.4f}" == f"{k:.4f}"
    ex.mode.value = "gains"  # the coarse step for keyboard moves again
    assert all(ex.sliders[n].step == pytest.approx(ex.sliders[n].max / 400)
               for n in ex.result.gains)


def test_mode_switches_keep_the_overlay_and_say_when_typed_gains_are_replaced(params):
    ex = widgets.explorer(params, canvas="agg", rig_url="sim://?student=class-rig")
    ex.button.click()
    assert ex.measured is not None
    ex.mode.value = "gains"  # the same design: the measured overlay stays
    assert ex.measured is not None and len(ex._meas["arm"].get_xdata()) > 0
    assert "measured on" in ex.readout.value
    ex.sliders["Kp1"].value = ex.sliders["Kp1"].value * 0.5  # a hand edit: a new design
    assert ex.measured is None
    typed = ex.result.gains
    ex.mode.value = "poles"
    assert "were replaced by the pole design" in ex.readout.value
    assert f"Kp1 = {typed['Kp1']:+.4f}" in ex.readout.value
    ex.mode.value = "gains"
    ex.mode.value = "poles"  # nothing typed this time: no note
    assert "were replaced" not in ex.readout.value

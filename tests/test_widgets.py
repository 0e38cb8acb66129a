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

"""Slider UIs for the lab notebooks, built on labkit's functions (no numerics of their own).

:func:`explorer` builds the pole/gain explorer of notebook 03: sliders for the damping ratios
and natural frequencies of two closed-loop pole pairs (or, switchable, for the rig gains
``Kp1 .. Kd2`` directly) and for the initial tilt; live plots of the closed-loop pole map and
of the nonlinear closed-loop response (arm, pendulum, voltage with the saturation band); a
readout of the rig gains to type into the rig and of the evaluation metrics; and a button that
runs the design on the (simulated) rig and overlays the measured response.

Layout of the code
------------------
- Pure functions of the widget values: :func:`explorer_update` (``values -> ExplorerResult``:
  the design by :func:`labkit.design.place` or the typed gains, then
  :func:`labkit.closedloop.evaluate` on the nonlinear model), :func:`readout_html` (the text) and
  :func:`run_on_rig` (a fresh rig from its URL, the gains, one capture). They read nothing but
  their arguments: no notebook globals, no widget state.
- :class:`Explorer` holds the widgets and the figure and only wires them to those functions.
  A test (or a notebook cell) sets slider values and reads :attr:`Explorer.result`.

The explorer takes a :class:`labkit.systems.System` (default the single pendulum): one pair of
pole sliders per coordinate (``zeta1, omega1, ...``), one gain slider per ``gain_names``, the
tilt on ``system.tilt``, the design about ``system.balance``. The "run on the rig" button
drives the lab's rig, so it is there for the single pendulum only.

Display (JupyterLab and nbval)
------------------------------
The figure is a persistent ipympl canvas (``ipympl.backend_nbagg.Canvas``) made for this figure
only: the kernel's global backend stays inline, so the notebook's other plots stay PNGs
(importing ``ipympl`` switches the global backend, which is undone here; docs/sources.md).
A slider update changes the lines in place and blits them onto a cached background (the axes,
ticks and labels are not redrawn), so the kernel pays a few milliseconds of drawing and one
PNG diff instead of a full Agg draw (about 40-90 ms) or an inline re-render (about 90 ms); the
axis limits snap to a 1-1.5-2-3-5-7 ladder and a full draw happens only when one changes. The
frame is sent when the browser asks for it (ipympl's draw request), never pushed: pushed
images overtake each other in ipympl's front end, which then loses the full frame under the
diffs.
Under nbval (no browser) the same canvas renders a static PNG into the output and the
callbacks run when a cell sets a slider value; the explorer's cell output is a widget view, so
that cell is tagged ``nbval-ignore-output``. With ``canvas="agg"`` (headless tests and
benchmarks) a plain Agg canvas is used and nothing is sent anywhere.
"""

from __future__ import annotations

import html
import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import closedloop, design, plots
from .params import PendulumParams
from .report import fmt, fmt_poles
from .systems import System
from .systems.single import SINGLE

__all__ = [
    "POLE_SLIDERS",
    "pole_sliders",
    "ExplorerSettings",
    "ExplorerResult",
    "default_values",
    "explorer_update",
    "readout_html",
    "run_on_rig",
    "Explorer",
    "explorer",
]

def pole_sliders(system: System = SINGLE) -> tuple[str, ...]:
    """Names of the pole-mode sliders of ``system``: ``zeta_i, omega_i`` for each of its
    ``n/2`` closed-loop pole pairs ``s^2 + 2 zeta_i omega_i s + omega_i^2``."""
    return tuple(f"{k}{i}" for i in range(1, system.n_coordinates + 1)
                 for k in ("zeta", "omega"))


#: Pole-mode sliders of the single pendulum: damping ratios (dimensionless) and natural
#: frequencies (rad/s) of the two closed-loop pole pairs, ``s^2 + 2 zeta omega_n s +
#: omega_n^2`` each.
POLE_SLIDERS = pole_sliders(SINGLE)
_LADDER = (1.0, 1.5, 2.0, 3.0, 5.0, 7.0)


# ------------------------------------------------------------------------ pure functions


@dataclass(frozen=True)
class ExplorerSettings:
    """What the explorer's callbacks need besides the slider values (fixed per explorer).

    Attributes
    ----------
    p : PendulumParams
        The model designed and evaluated on (identified parameters).
    t_final : float
        Length of the simulated (and captured) response, s.
    rate, u_max, bandwidth : float
        Controller rate (Hz), amplifier saturation (V), bandwidth limit (rad/s) of
        :func:`labkit.closedloop.evaluate`.
    rig_url : str
        The rig the button runs the design on (:func:`labkit.rig.open_rig`).
    system : labkit.systems.System
        The system designed for (default the single pendulum).
    """

    p: PendulumParams
    t_final: float = 5.0
    rate: float = design.RIG_RATE
    u_max: float = design.RIG_U_MAX
    bandwidth: float = design.RIG_BANDWIDTH
    rig_url: str = "sim://"
    system: System = SINGLE


@dataclass(frozen=True, eq=False)
class ExplorerResult:
    """Result of :func:`explorer_update` for one set of slider values.

    Attributes
    ----------
    values : dict
        The values it was computed from (``mode``, ``tilt_deg``, the pole sliders, the gains).
    requested : ndarray of complex or None
        The requested poles (pole mode), 1/s.
    evaluation : labkit.closedloop.Evaluation or None
        The design evaluated on the nonlinear model from the tilt (None if the design failed).
    error : str or None
        Why there is no design (a :class:`labkit.design.PlacementError` message).
    """

    values: dict
    requested: np.ndarray | None
    evaluation: closedloop.Evaluation | None = field(repr=False)
    error: str | None = None

    @property
    def gains(self) -> dict[str, float] | None:
        """Rig gains ``Kp1, Kp2`` (V/rad), ``Kd1, Kd2`` (V s/rad), or None without a design."""
        return None if self.evaluation is None else dict(self.evaluation.gains)

    @property
    def tilt(self) -> float:
        """Initial tilt, rad."""
        return math.radians(self.values["tilt_deg"])


def default_values(p: PendulumParams, *, zeta=(0.7, 0.9), omega=(6.0, 12.0),
                   tilt_deg: float = 5.0, system: System = SINGLE) -> dict[str, Any]:
    """Starting slider values: a pole-placement design and its rig gains.

    Parameters
    ----------
    p : PendulumParams (or the system's ``params_type``)
    zeta, omega : sequence of float, optional
        Damping ratios and natural frequencies (rad/s) of the pole pairs, one per coordinate
        of the system (two for the single pendulum).
    tilt_deg : float, optional
        Initial tilt, degrees.
    system : labkit.systems.System, optional
        The system (default the single pendulum).

    Returns
    -------
    dict
        ``mode`` ("poles"), ``tilt_deg``, ``zeta1, omega1, zeta2, omega2``, ``Kp1 .. Kd2``
        (:func:`pole_sliders` and the system's ``gain_names``).
    """
    pairs = system.n_coordinates
    if len(zeta) != pairs or len(omega) != pairs:
        raise ValueError(f"the {system.name} has {system.n_states} states: give {pairs} "
                         f"damping ratios and {pairs} natural frequencies (rad/s), got "
                         f"zeta={tuple(zeta)!r}, omega={tuple(omega)!r}")
    A, B = system.linearize(p, system.balance, input="voltage")
    K = design.place(A, B, design.poles_from_specs(zeta, omega))[0]
    values: dict[str, Any] = {"mode": "poles", "tilt_deg": float(tilt_deg)}
    for i in range(pairs):
        values |= {f"zeta{i + 1}": float(zeta[i]), f"omega{i + 1}": float(omega[i])}
    values |= {name: float(k) for name, k in zip(system.gain_names, K, strict=True)}
    return values


def explorer_update(settings: ExplorerSettings, values: Mapping[str, Any]) -> ExplorerResult:
    """Design and evaluate for one set of slider values (a pure function of its arguments).

    Pole mode: the poles of ``s^2 + 2 zeta_i omega_i s + omega_i^2`` (i = 1, 2;
    :func:`labkit.design.poles_from_specs`) are placed on the voltage-input linearization
    (handout eq. (28)-(29), :func:`labkit.design.place`). Gain mode: the rig gains ``Kp1 ..
    Kd2`` are used as they are (eq. (17)). Either way :func:`labkit.closedloop.evaluate` runs the
    nonlinear model from the tilt with the rig's rate and saturation.

    Parameters
    ----------
    settings : ExplorerSettings
    values : mapping
        ``mode`` ("poles" or "gains"), ``tilt_deg`` (degrees), ``zeta1, omega1, zeta2,
        omega2`` (pole mode), ``Kp1, Kp2, Kd1, Kd2`` (gain mode; V/rad, V s/rad).

    Returns
    -------
    ExplorerResult
        With ``error`` set (and no evaluation) when the poles cannot be placed.
    """
    values = dict(values)
    mode = values.get("mode")
    if mode not in ("poles", "gains"):
        raise ValueError(f"values['mode'] must be 'poles' or 'gains', got {mode!r}")
    p = settings.p
    system = settings.system
    requested = None
    if mode == "poles":
        # pair by pair in the sliders' order, so the readout lists them as the sliders do
        requested = np.concatenate([
            design.poles_from_specs([values[f"zeta{i}"]], [values[f"omega{i}"]])
            for i in range(1, system.n_coordinates + 1)])
        A, B = system.linearize(p, system.balance, input="voltage")
        try:
            K = design.place(A, B, requested)[0]
        except design.PlacementError as exc:
            return ExplorerResult(values, requested, None, str(exc))
        gains = dict(zip(system.gain_names, (float(k) for k in K), strict=True))
    else:
        gains = {name: float(values[name]) for name in system.gain_names}
    ev = closedloop.evaluate(
        p, gains, tilts=[math.radians(values["tilt_deg"])], t_final=settings.t_final,
        rate=settings.rate, u_max=settings.u_max, bandwidth=settings.bandwidth, system=system,
    )
    return ExplorerResult(values, requested, ev)


def readout_html(result: ExplorerResult, *, measured_note: str = "") -> str:
    """The explorer's readout: rig gains to type in, poles, metrics and warnings (HTML).

    Parameters
    ----------
    result : ExplorerResult
    measured_note : str, optional
        A line about the rig run shown in the plots (plain text).

    Returns
    -------
    str
    """
    if result.evaluation is None:
        return (f"<b>no design:</b> <span style='color:#b00'>{html.escape(result.error or '')}"
                "</span>")
    ev = result.evaluation
    run = ev.runs.iloc[0]
    gains = " &nbsp; ".join(
        f"<code>{name} = {fmt(value, 4)}</code>" for name, value in ev.gains.items()
    )
    if result.requested is not None:
        # pole mode: the request (design.place verified eig(A - B K) against it); repeated
        # poles of the request come out of eig split by rounding, which says nothing
        poles = np.asarray(result.requested, dtype=complex)
        what = "closed-loop poles</b> (requested; placed and verified)"
    else:
        poles, what = ev.poles, "closed-loop poles</b>"
    zeta = ", ".join(_damping_text(s) for s in poles if s.imag >= -1e-12)
    rows = [
        f"<b>rig gains</b> (V/rad, V s/rad; handout eq. (17)): {gains}",
        f"<b>{what}: {fmt_poles(poles, 3)} &nbsp; damping ratios {zeta}",
    ]
    tilt = f"from a tilt of {result.tilt:.3f} rad"
    if run["stabilized"]:
        rows.append(
            f"<b>{tilt}</b>: settles in {run['settling_time']:.2f} s; arm peak "
            f"{run['arm_peak']:.3f} rad, overshoot {run['arm_overshoot']:.3f} rad; pendulum "
            f"overshoot {run['pendulum_overshoot']:.3f} rad; peak voltage "
            f"{run['peak_voltage']:.2f} V; saturated {run['saturation_time']:.3f} s"
        )
    else:
        fall = ("" if math.isnan(run["fall_time"])
                else f"; falls after {run['fall_time']:.2f} s")
        rows.append(f"<b>{tilt}</b>: <span style='color:#b00'>does not recover</span>{fall} "
                    f"(asks for {run['initial_voltage']:.2f} V at release, at most "
                    f"{run['peak_voltage']:.2f} V before {'the fall' if fall else 'the end'})")
    rows += [f"<span style='color:#b00'>warning: {html.escape(w)}</span>" for w in ev.warnings]
    if measured_note:
        rows.append(html.escape(measured_note))
    return "<br>".join(rows)


def _same_gains(a: Mapping[str, float], b: Mapping[str, float]) -> bool:
    """The same design to the digits a student reads (relative 1e-9)."""
    return a.keys() == b.keys() and all(math.isclose(a[k], b[k], rel_tol=1e-9, abs_tol=1e-12)
                                        for k in a)


def _damping_text(s: complex) -> str:
    """Damping ratio of one pole for the readout: "-" at 0, marked when unstable."""
    if abs(s) < 1e-9:
        return "- (pole at 0)"
    z = float(design.damping_ratios(s))
    return f"{z:.2f}" + (" (unstable)" if s.real > 0 else "")


def run_on_rig(rig_url: str, gains: Mapping[str, float], tilt: float, duration: float):
    """Balance on a freshly opened rig with the given gains, released from a tilt.

    The rig's PD law (handout eq. (17)) with ``theta2`` measured from upright, the pendulum held
    at ``theta2 = pi + tilt`` with the arm at 0 and released at t = 0. A fresh rig from the
    same URL gives the same recording every time (its noise is seeded).

    Parameters
    ----------
    rig_url : str
        E.g. ``"sim://?student=class-rig"``.
    gains : mapping
        ``Kp1, Kp2`` (V/rad), ``Kd1, Kd2`` (V s/rad).
    tilt : float
        Initial tilt from upright, rad.
    duration : float
        Seconds to record.

    Returns
    -------
    labkit.data.Recording
    """
    from .rig import open_rig

    with open_rig(rig_url) as rig:
        rig.configure(pendulum=True, theta2_reference="up", arm_held=False)
        rig.set_gains(**{k: float(v) for k, v in gains.items()})
        rig.controller_on()
        return rig.capture(duration, start=[0.0, math.pi + tilt, 0.0, 0.0],
                           notes="labkit.widgets explorer")


def _nice(value: float) -> float:
    """Smallest number of the 1-1.5-2-3-5-7 ladder (times a power of ten) >= value."""
    if not (value > 0 and math.isfinite(value)):
        return 1.0
    k = math.floor(math.log10(value))
    for m in (*_LADDER, 10.0):
        if m * 10.0**k >= value * (1 - 1e-12):
            return m * 10.0**k
    return 10.0 ** (k + 1)  # pragma: no cover - the loop always returns


def _snap(need: float, present: float) -> float:
    """Axis half-range for data reaching ``need``: keep ``present`` while the data fill more than
    a third of it (fewer full redraws), else the next ladder value (:func:`_nice`)."""
    if present > 0 and need <= present and need >= present / 3:
        return present
    return _nice(need)


def _wrap(a):
    """``a`` wrapped to (-pi, pi], rad, as an array (:func:`labkit.model.wrap_angle`)."""
    from .model import wrap_angle

    return np.asarray(wrap_angle(a))


def _peak(y) -> float:
    """Largest ``|y|`` over the finite values of a line's data, 0 if there are none (a system
    without an arm draws no arm line)."""
    y = np.abs(np.asarray(y, dtype=float))
    y = y[np.isfinite(y)]
    return float(y.max()) if y.size else 0.0


def _gain_span(k: float) -> float:
    """Half-range of a gain slider around 0 for the gain ``k`` (V/rad or V s/rad)."""
    return 4.0 * max(abs(k), 1e-3) if math.isfinite(k) else 1.0


# ------------------------------------------------------------------------------ the widget


_IPYMPL: tuple = ()


def _ipympl_classes():
    """ipympl's canvas, made to send a frame the explorer has already drawn, and its manager.

    The browser asks for a frame (a "draw" message) when it has shown the previous one;
    ipympl's canvas then redraws the whole figure. When the explorer has blitted a frame into
    the Agg buffer (``frame_ready``), this canvas sends that buffer instead (a PNG of the
    changed pixels), so a slider move costs no full draw and frames stay in order.
    """
    global _IPYMPL
    if not _IPYMPL:
        import matplotlib

        before = matplotlib.get_backend()
        from ipympl.backend_nbagg import Canvas, FigureManager  # switches the global backend

        if matplotlib.get_backend() != before:
            matplotlib.use(before)  # keep the notebook's other figures inline

        class BlitCanvas(Canvas):
            frame_ready = False

            def handle_draw(self, event):
                if self.frame_ready:
                    self.frame_ready = False
                    self._png_is_old = True
                    self.manager.refresh_all()
                else:
                    super().handle_draw(event)

        _IPYMPL = (BlitCanvas, FigureManager)
    return _IPYMPL


def _canvas(fig, kind: str):
    if kind == "agg":
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        return FigureCanvasAgg(fig)
    if kind != "ipympl":
        raise ValueError(f"canvas must be 'ipympl' (notebooks) or 'agg' (headless), got {kind!r}")
    Canvas, FigureManager = _ipympl_classes()
    canvas = Canvas(fig)
    canvas.toolbar_visible = False
    canvas.header_visible = False
    canvas.footer_visible = False
    canvas.resizable = False
    with warnings.catch_warnings():  # ipympl 0.10's Toolbar passes its canvas on to traitlets
        warnings.filterwarnings("ignore", category=DeprecationWarning,
                                message=r"Passing unrecognized arguments to super\(Toolbar\)")
        FigureManager(canvas, 0)  # not registered with pyplot
    return canvas


class Explorer:
    """The pole/gain explorer (see the module docstring); build it with :func:`explorer`.

    Attributes
    ----------
    settings : ExplorerSettings
    sliders : dict of str to ipywidgets.FloatSlider
        ``zeta1, omega1, zeta2, omega2`` (pole mode, :func:`pole_sliders`), ``Kp1 .. Kd2``
        (gain mode, the system's ``gain_names``), ``tilt_deg``.
    mode : ipywidgets.ToggleButtons
        ``"poles"`` or ``"gains"``: which sliders drive the design.
    button : ipywidgets.Button
        Runs the present design on the rig (:meth:`run_on_rig`).
    readout : ipywidgets.HTML
    figure : matplotlib.figure.Figure
    result : ExplorerResult
        The latest update's result.
    measured : labkit.data.Recording or None
        The latest rig run, shown until a slider moves.
    widget : ipywidgets.Box
        What to display (displaying the explorer displays it).
    """

    def __init__(self, settings: ExplorerSettings, values: Mapping[str, Any], *,
                 canvas: str = "ipympl"):
        import ipywidgets as w
        from matplotlib.figure import Figure

        self.settings = settings
        self.measured = None
        self._measured_note = ""
        self._syncing = False
        self._limits: dict[str, tuple] = {}
        self._background = None
        self.full_draws = 0

        # each slider fills its column; the columns wrap below each other on a narrow page
        # (a 1024 px window with the file browser open) instead of cutting the readouts off
        slider = {"continuous_update": True, "readout_format": ".2f",
                  "style": {"description_width": "8.5em"},
                  "layout": w.Layout(width="auto", min_width="19em")}
        zeta_tip = ("damping ratio of the pair s^2 + 2 zeta omega_n s + omega_n^2; above 1 the "
                    "pair is two real poles, -omega_n (zeta -+ sqrt(zeta^2 - 1))")
        omega_tip = ("natural frequency of the pair, rad/s; with zeta > 1 the faster real pole "
                     "is at -omega_n (zeta + sqrt(zeta^2 - 1)), beyond omega_n")
        system = settings.system
        self._pole_names = pole_sliders(system)
        self._gain_names = system.gain_names
        self.sliders = {}
        for i in range(1, system.n_coordinates + 1):
            self.sliders[f"zeta{i}"] = w.FloatSlider(
                values[f"zeta{i}"], min=0.1, max=2.0, step=0.05, description=f"zeta{i}",
                tooltip=zeta_tip, **slider)
            self.sliders[f"omega{i}"] = w.FloatSlider(
                values[f"omega{i}"], min=1.0, max=60.0, step=0.5,
                description=f"omega{i} (rad/s)", tooltip=omega_tip, **slider)
        units = design._gain_units(system)
        for name in self._gain_names:
            k = float(values[name])
            span = _gain_span(k)
            self.sliders[name] = w.FloatSlider(
                k, min=-span, max=span, step=span / 400, description=f"{name} ({units[name]})",
                **(slider | {"readout_format": ".4f"}))  # the digits of the rig-gains line
        # degrees on the slider (0.05 deg steps: 5.75 deg is 0.1004 rad); the readout in rad
        self.sliders["tilt_deg"] = w.FloatSlider(
            values["tilt_deg"], min=0.5, max=60.0, step=0.05, description="tilt (deg)",
            tooltip="initial tilt from upright, degrees (the readout gives it in rad)", **slider)
        self.mode = w.ToggleButtons(options=[("pole pairs", "poles"), ("rig gains", "gains")],
                                    value=values.get("mode", "poles"),
                                    tooltips=["sliders zeta, omega drive the design",
                                              "sliders Kp1..Kd2 are the design"],
                                    style={"button_width": "7.5em"})
        self.button = w.Button(description="run on the rig", icon="play",
                               tooltip=f"capture {settings.t_final:g} s on {settings.rig_url}",
                               disabled=system is not SINGLE)  # the lab's rig is the single
        self.readout = w.HTML()

        self.figure = Figure(figsize=(9.6, 5.0), dpi=80)
        self._build_figure(canvas)
        for s in self.sliders.values():
            s.observe(self._on_change, names="value")
        self.mode.observe(self._on_change, names="value")
        self.button.on_click(self.run_on_rig)
        column = {"flex": "1 1 19em", "max_width": "26em", "margin": "0 0.5em 0 0"}
        poles_box = w.VBox([self.sliders[n] for n in self._pole_names],
                           layout=w.Layout(**column))
        gains_box = w.VBox([self.sliders[n] for n in self._gain_names],
                           layout=w.Layout(**column))
        controls = w.HBox([poles_box, gains_box,
                           w.VBox([self.sliders["tilt_deg"], self.mode, self.button],
                                  layout=w.Layout(**column))],
                          layout=w.Layout(flex_flow="row wrap", width="100%"))
        figure_widget = self.figure.canvas if canvas == "ipympl" else w.HTML()
        self.widget = w.VBox([controls, self.readout, figure_widget])
        self._mode_seen = self.mode.value
        self.result = self.update()

    # ------------------------------------------------------------------ figure
    def _build_figure(self, canvas_kind):
        fig = self.figure
        _canvas(fig, canvas_kind)
        gs = fig.add_gridspec(1, 2, width_ratios=[1.0, 1.55], left=0.08, right=0.98,
                              bottom=0.11, top=0.93, wspace=0.3)
        self._pole_ax = fig.add_subplot(gs[0])
        self._axes = plots.response_axes(fig, left=gs[1])
        system = self.settings.system
        A, _ = system.linearize(self.settings.p, system.balance, input="torque")
        ol = np.linalg.eigvals(A)  # open-loop poles, handout eq. (24)
        ol = ol[np.lexsort((ol.imag, ol.real))]
        self._open_loop = ol
        art = plots.pole_map(self._pole_ax, [], open_loop=ol,
                             bandwidth=self.settings.bandwidth, label="closed loop")
        self._poles_line = art["closed"]
        self._pole_ax.legend(loc="upper left", fontsize="small")
        empty = np.zeros(0)
        self._model = plots.closed_loop_response(self._axes, empty, empty, empty, empty,
                                                 u_max=self.settings.u_max, label="model",
                                                 color=plots.MODEL_COLOR)
        self._meas = plots.closed_loop_response(self._axes, empty, empty, empty, empty,
                                                label="rig", ls="--", lw=1.1, color="k",
                                                alpha=0.7)
        plots.response_legend(self._axes)
        bw = self.settings.bandwidth
        self._offscale = self._pole_ax.text(
            0.02, 0.04, f"<- |s| = {bw:g} rad/s circle: off scale",
            transform=self._pole_ax.transAxes, fontsize="small", color="0.35", visible=False)
        self._axes[2].set_xlim(0.0, self.settings.t_final)
        u = self.settings.u_max
        self._axes[2].set_ylim(-1.3 * u, 1.3 * u)
        self._animated = [self._poles_line, *self._model.values(), *self._meas.values()]
        for a in self._animated:
            a.set_animated(True)
        fig.canvas.mpl_connect("draw_event", self._on_draw)

    def _on_draw(self, event):
        # after any full draw (ours, or one the browser asks for): new background, lines on top
        canvas = self.figure.canvas
        self._background = canvas.copy_from_bbox(self.figure.bbox)
        self.full_draws += 1
        for a in self._animated:
            a.axes.draw_artist(a)

    def _set_limits(self) -> bool:
        """Snap the axis limits to the data; True if any changed (a full draw is needed)."""
        ev = self.result.evaluation
        arm = [0.01]
        pend = [0.01]
        pole_r = [float(np.max(np.abs(self._open_loop)))]
        if ev is not None:
            arm.append(_peak(self._model["arm"].get_ydata()))
            pend.append(_peak(self._model["pendulum"].get_ydata()))
            pole_r.append(float(np.max(np.abs(ev.poles))))
        if self.measured is not None:
            arm.append(_peak(self._meas["arm"].get_ydata()))
            pend.append(_peak(self._meas["pendulum"].get_ydata()))
        old = self._limits
        a = _snap(1.1 * max(arm), old.get("arm", (0, 0))[1])
        b = _snap(1.1 * max(pend), old.get("pendulum", (0, 0))[1])
        r = _snap(1.15 * max(pole_r), -old.get("poles", (0,))[0])
        right = max(0.4 * r, _nice(1.3 * float(np.max(self._open_loop.real))))
        want = {"arm": (-a, a), "pendulum": (-b, b), "poles": (-r, right, -0.8 * r, 0.8 * r)}
        changed = want != self._limits
        if changed:
            self._offscale.set_visible(r < self.settings.bandwidth)
            self._axes[0].set_ylim(*want["arm"])
            self._axes[1].set_ylim(*want["pendulum"])
            self._pole_ax.set_xlim(*want["poles"][:2])
            self._pole_ax.set_ylim(*want["poles"][2:])
            self._limits = want
        return changed

    def _redraw(self):
        canvas = self.figure.canvas
        if self._set_limits() or self._background is None:
            from matplotlib.backends.backend_agg import FigureCanvasAgg

            FigureCanvasAgg.draw(canvas)  # Agg only; _on_draw adds the lines
        else:
            canvas.restore_region(self._background)
            for a in self._animated:
                a.axes.draw_artist(a)
        if hasattr(canvas, "frame_ready"):
            # ipympl: the Agg buffer holds the new frame; ask the browser to fetch it (it asks
            # back when it has shown the previous image, so frames never overtake each other)
            canvas.frame_ready = True
            canvas.draw_idle()

    # --------------------------------------------------------------- callbacks
    def values(self) -> dict[str, Any]:
        """The present slider values (the input of :func:`explorer_update`)."""
        out = {name: float(s.value) for name, s in self.sliders.items()}
        out["mode"] = self.mode.value
        return out

    def _on_change(self, change):
        if self._syncing:
            return
        try:
            self.update()
        except Exception as exc:  # an observe callback's error is lost in the log console
            self._show_failure(exc)

    def _show_failure(self, exc: Exception):
        """Show why an update failed in the readout and clear the lines (never raises)."""
        msg = f"{type(exc).__name__}: {exc}"
        try:
            self.result = ExplorerResult(self.values(), None, None, msg)
        except Exception:  # pragma: no cover - values() reads plain slider floats
            pass
        self.readout.value = ("<b>no design:</b> <span style='color:#b00'>"
                              f"{html.escape(msg)}</span>")
        try:
            for line in (*self._model.values(), *self._meas.values(), self._poles_line):
                line.set_data([], [])
            self.measured = None
            self._redraw()
        except Exception:  # pragma: no cover - keep the readout even if drawing fails
            pass

    def update(self) -> ExplorerResult:
        """Recompute from the slider values and redraw (what every slider move calls)."""
        values = self.values()
        previous = getattr(self, "result", None)
        result = explorer_update(self.settings, values)
        self.result = result
        pole_mode = values["mode"] == "poles"
        switched = values["mode"] != self._mode_seen
        note = ""
        if switched and pole_mode and previous is not None and previous.gains is not None \
                and result.gains is not None and not _same_gains(previous.gains, result.gains):
            typed = ", ".join(f"{k} = {fmt(v, 4)}" for k, v in previous.gains.items())
            note = (f"back in pole mode: the gains typed in gain mode ({typed}) were replaced "
                    "by the pole design; switch to 'rig gains' and type them again to use them")
        for name in self._pole_names:
            self.sliders[name].disabled = not pole_mode
        for name in self._gain_names:
            self.sliders[name].disabled = pole_mode
        if pole_mode and result.gains is not None:
            self._sync_gains(result.gains)
        elif not pole_mode and self._mode_seen == "poles":
            self._respan_gains()  # entering gain mode: ranges around the present gains
        self._mode_seen = values["mode"]
        keep = (self.measured is not None and previous is not None and switched
                and previous.gains is not None and result.gains is not None
                and _same_gains(previous.gains, result.gains)
                and previous.tilt == result.tilt)
        if not keep:  # the overlay belongs to the design it was measured with
            self.measured = None
            for line in self._meas.values():
                line.set_data([], [])
        ev = result.evaluation
        if ev is not None:
            res = ev.response
            fall = ev.runs["fall_time"].iloc[0]  # a fallen run is drawn up to the fall only
            k = res.t.size if math.isnan(fall) else int(np.searchsorted(res.t, fall)) + 1
            t, dev = res.t[:k], ev.deviation()[0, :k]
            system = ev.system
            arm = dev[:, system.arm] if system.arm is not None else np.full(t.shape, np.nan)
            self._model["arm"].set_data(t, arm)
            self._model["pendulum"].set_data(t, dev[:, system.tilt])
            self._model["voltage"].set_data(t, res.u[0, :k])
            self._poles_line.set_data(ev.poles.real, ev.poles.imag)
        else:
            for line in (*self._model.values(), self._poles_line):
                line.set_data([], [])
        self.readout.value = readout_html(result, measured_note=note or (
            self._measured_note if self.measured is not None else ""))
        self._redraw()
        return result

    def _sync_gains(self, gains):
        self._syncing = True
        try:
            for name, k in gains.items():
                s = self.sliders[name]
                span = max(abs(s.min), abs(s.max))
                if abs(k) > span:  # widen the range first, or the slider would clip the value
                    span = 2.0 * abs(k)
                    s.min, s.max = -span, span
                # the browser snaps a slider's value to its step: in pole mode (greyed, set
                # from the design) a fine step shows the gain the rig-gains line gives, to
                # the digit a student types; entering gain mode sets the coarse step again
                s.step = span * 1e-7
                s.value = k
        finally:
            self._syncing = False

    def _respan_gains(self):
        """Each gain slider to +-4 |k| around 0 with 400 steps (a visit to fast poles in pole
        mode widened the ranges, which would leave the slow design's gains a few steps)."""
        self._syncing = True
        try:
            for name in self._gain_names:
                s = self.sliders[name]
                span = _gain_span(float(s.value))
                if span < s.max:  # shrinking: min first keeps min <= max at every step
                    s.min, s.max = -span, span
                else:
                    s.max, s.min = span, -span
                s.step = span / 400
        finally:
            self._syncing = False

    def run_on_rig(self, button=None):
        """Run the present design on the rig and overlay the measured response.

        Returns
        -------
        labkit.data.Recording or None
            None (and a message in the readout) when there is no design or the rig fails.
        """
        result = self.result
        if result.gains is None:
            self.readout.value = readout_html(result, measured_note="no design to run")
            return None
        if self.settings.system is not SINGLE:
            self.readout.value = readout_html(
                result, measured_note=f"the lab's rig is the single pendulum, not the "
                f"{self.settings.system.name}")
            return None
        try:
            rec = run_on_rig(self.settings.rig_url, result.gains, result.tilt,
                             self.settings.t_final)
        except Exception as exc:  # shown to the student: a button's error is otherwise lost
            self.readout.value = readout_html(
                result, measured_note=f"the rig run failed: {type(exc).__name__}: {exc}")
            return None
        f = rec.frame
        t = f["t"].to_numpy()
        self._meas["arm"].set_data(t, f["theta1"].to_numpy())
        self._meas["pendulum"].set_data(t, _wrap(f["theta2"].to_numpy() - np.pi))
        self._meas["voltage"].set_data(t, f["u"].to_numpy())
        self.measured = rec
        self._measured_note = (f"dashed: measured on {rec.meta.get('rig')} (max |phi| "
                               f"{np.max(np.abs(_wrap(f['theta2'].to_numpy() - np.pi))):.3f} rad)")
        self.readout.value = readout_html(result, measured_note=self._measured_note)
        self._redraw()
        return rec

    def _repr_mimebundle_(self, **kwargs):
        return self.widget._repr_mimebundle_(**kwargs)


def explorer(p: PendulumParams, *, rig_url: str = "sim://", zeta=(0.7, 0.9),
             omega=(6.0, 12.0), tilt_deg: float = 5.0, t_final: float = 5.0,
             rate: float = design.RIG_RATE, u_max: float = design.RIG_U_MAX,
             bandwidth: float = design.RIG_BANDWIDTH, canvas: str = "ipympl",
             system: System = SINGLE) -> Explorer:
    """The pole/gain explorer for the parameters ``p`` (display the result in a cell).

    Parameters
    ----------
    p : PendulumParams
        The model to design on (identified parameters).
    rig_url : str, optional
        The rig of the "run on the rig" button (default the nominal simulated rig; use the
        class rig's or your own, e.g. ``"sim://?student=class-rig"``).
    zeta, omega : pair of float, optional
        Starting damping ratios and natural frequencies (rad/s) of the two pole pairs.
    tilt_deg : float, optional
        Starting initial tilt, degrees.
    t_final : float, optional
        Length of the response, s.
    rate, u_max, bandwidth : float, optional
        Limits for :func:`labkit.closedloop.evaluate` (Hz, V, rad/s).
    canvas : {"ipympl", "agg"}, optional
        ``"ipympl"`` in notebooks (default), ``"agg"`` headless (no widget display of the
        figure; tests and benchmarks).
    system : labkit.systems.System, optional
        The system to design for (default the single pendulum); ``zeta`` and ``omega`` then
        need one entry per coordinate.

    Returns
    -------
    Explorer

    Examples
    --------
    >>> from labkit import example_params
    >>> ex = explorer(example_params(), canvas="agg")
    >>> ex.sliders["omega2"].value = 14.0          # a slider move recomputes everything
    >>> round(ex.result.evaluation.omega_n.max(), 6)
    14.0
    """
    settings = ExplorerSettings(p=p, t_final=t_final, rate=rate, u_max=u_max,
                                bandwidth=bandwidth, rig_url=rig_url, system=system)
    values = default_values(p, zeta=zeta, omega=omega, tilt_deg=tilt_deg, system=system)
    return Explorer(settings, values, canvas=canvas)

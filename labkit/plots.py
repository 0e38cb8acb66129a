"""The standard figures of the lab (no numerics of their own).

Every function draws on Matplotlib axes it is given (``ax`` or a sequence of axes) and returns
the artists it made, so a caller can update them in place (the slider explorer in
:mod:`labkit.widgets` does) or restyle them. One job: show results. Nothing here computes one:
the numbers come from :mod:`labkit.fitting`, :mod:`labkit.design`, :mod:`labkit.closedloop`,
:mod:`labkit.verify` and :mod:`labkit.simulate`, and a figure only shows them; the design
figures read which state is the arm and which the pendulum from the result's system
(:class:`labkit.systems.System`). Nothing here calls ``pyplot``: build figures with
``matplotlib.figure.Figure`` or ``plt.subplots`` in the notebook, so one module never changes
another's backend (docs/sources.md).

Units on every axis label: rad, rad/s, s, V, 1/s.
"""

from __future__ import annotations

__all__: list[str] = []


# ============================================================================ design figures
# (labkit.design results; the slider explorer of labkit.widgets updates these artists in place)

__all__ += [
    "pole_map",
    "response_axes",
    "closed_loop_response",
    "response_legend",
    "evaluation_response",
    "region_of_attraction",
    "robustness_poles",
]

#: Colours of the response traces (arm, pendulum, voltage) and of the saturation band.
DESIGN_COLORS = {"arm": "C0", "pendulum": "C3", "voltage": "C2", "saturation": "0.92"}
#: One colour for a model's traces on all three axes when it is compared with a measurement
#: (one legend entry then means the same on every panel).
MODEL_COLOR = "C0"


def pole_map(ax, poles, *, open_loop=None, bandwidth=None, label="closed loop"):
    """Closed-loop poles (x) and, optionally, open-loop poles (o) in the complex plane.

    Parameters
    ----------
    ax : matplotlib Axes
    poles : array_like of complex
        Closed-loop poles, 1/s (e.g. :attr:`labkit.closedloop.Evaluation.poles`).
    open_loop : array_like of complex, optional
        Open-loop poles, 1/s (handout eq. (24)-(25), :func:`labkit.model.open_loop_poles`).
    bandwidth : float, optional
        Draw the half circle ``|s| = bandwidth`` (rad/s) in the left half plane: poles outside
        it are faster than the rig can follow (:data:`labkit.design.RIG_BANDWIDTH`). With
        axis limits inside it the circle is off scale: say so (the explorer does).
    label : str, optional
        Legend label of the closed-loop poles.

    Returns
    -------
    dict
        ``closed`` (Line2D of markers), ``open`` (Line2D or None), ``bandwidth`` (Line2D or None).
    """
    import numpy as np

    poles = np.asarray(poles, dtype=complex)
    out = {"open": None, "bandwidth": None}
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.axvline(0.0, color="0.6", lw=0.8)
    if bandwidth is not None:
        th = np.linspace(np.pi / 2, 3 * np.pi / 2, 91)
        (out["bandwidth"],) = ax.plot(bandwidth * np.cos(th), bandwidth * np.sin(th), ls=":",
                                      color="0.4", lw=1.0, label=f"|s| = {bandwidth:g} rad/s")
    if open_loop is not None:
        ol = np.asarray(open_loop, dtype=complex)
        (out["open"],) = ax.plot(ol.real, ol.imag, "o", mfc="none", mec="k", ms=7,
                                 label="open loop")
    (out["closed"],) = ax.plot(poles.real, poles.imag, "x", color="C1", ms=9, mew=2, label=label)
    ax.set_xlabel("Re s (1/s)")
    ax.set_ylabel("Im s (1/s)")
    ax.set_title("poles")
    return out


def response_axes(fig, *, left=None):
    """Three stacked axes sharing time for :func:`closed_loop_response` (arm, pendulum, voltage).

    Parameters
    ----------
    fig : matplotlib Figure
    left : matplotlib SubplotSpec, optional
        Where to put them (default: the whole figure).

    Returns
    -------
    list of Axes
    """
    spec = left if left is not None else fig.add_gridspec(1, 1)[0]
    gs = spec.subgridspec(3, 1, hspace=0.08)
    axes = [fig.add_subplot(gs[0])]
    axes += [fig.add_subplot(gs[i], sharex=axes[0]) for i in (1, 2)]
    for ax in axes[:2]:
        ax.tick_params(labelbottom=False)
    return axes


def closed_loop_response(axes, t, theta1, phi, u, *, u_max=None, label=None, **line_kw):
    """Arm angle, pendulum tilt and voltage of one balancing run on three axes.

    Parameters
    ----------
    axes : sequence of 3 Axes
        From :func:`response_axes`.
    t : array_like
        Time, s.
    theta1, phi : array_like
        Arm angle and pendulum tilt from upright ``theta2 - pi`` (wrapped), rad.
    u : array_like
        Voltage, V (applied or demanded).
    u_max : float, optional
        Shade the band ``|u| <= u_max`` (the amplifier's range, V) and label the axes; give it
        on the first call for a set of axes only.
    label : str, optional
        Legend label of the three lines.
    **line_kw
        Passed to ``Axes.plot`` (e.g. ``ls="--"`` for measured data).

    Returns
    -------
    dict
        ``arm``, ``pendulum``, ``voltage``: the Line2D objects (update them with ``set_data``).
    """
    ax1, ax2, ax3 = axes
    kw = {"lw": 1.4} | line_kw
    color = kw.pop("color", None)
    (arm,) = ax1.plot(t, theta1, color=color or DESIGN_COLORS["arm"], label=label, **kw)
    (pend,) = ax2.plot(t, phi, color=color or DESIGN_COLORS["pendulum"], label=label, **kw)
    (volt,) = ax3.plot(t, u, color=color or DESIGN_COLORS["voltage"], label=label, **kw)
    if u_max is not None:
        ax3.axhspan(-u_max, u_max, color=DESIGN_COLORS["saturation"], zorder=0,
                    label=f"+-{u_max:g} V")
        for ax, name in ((ax1, "arm theta1 (rad)"), (ax2, "pendulum phi (rad)"),
                         (ax3, "voltage u (V)")):
            ax.set_ylabel(name)
            ax.axhline(0.0, color="0.6", lw=0.8)
        ax3.set_xlabel("t (s)")
    return {"arm": arm, "pendulum": pend, "voltage": volt}


def response_legend(axes, **legend_kw):
    """One legend for a set of :func:`response_axes`, above the top axes (off the traces).

    Give the lines one colour per data set (e.g. :data:`MODEL_COLOR` for the model, black for
    the rig) so that the entries hold on every panel.

    Parameters
    ----------
    axes : sequence of 3 Axes
    **legend_kw
        Passed to ``Axes.legend``.

    Returns
    -------
    matplotlib.legend.Legend
    """
    kw = {"loc": "lower right", "bbox_to_anchor": (1.0, 1.0), "ncol": 3, "fontsize": "small",
          "frameon": False, "borderaxespad": 0.1} | legend_kw
    return axes[0].legend(**kw)


def evaluation_response(axes, evaluation, *, demand=False):
    """Every run of a :class:`labkit.closedloop.Evaluation` (one per initial tilt).

    The arm and the tilted angle are the evaluated system's (``system.arm``, ``system.tilt``;
    theta1 and phi = theta2 - pi for the single pendulum).

    A run that falls (``fall_time`` in :attr:`~labkit.closedloop.Evaluation.runs`) is drawn up to
    the fall only, with a dotted vertical line there: afterwards the arm runs off by hundreds
    of radians and the demand grows without meaning, which would flatten the other runs.

    Parameters
    ----------
    axes : sequence of 3 Axes
    evaluation : labkit.closedloop.Evaluation
    demand : bool, optional
        Plot the voltage the controller asks for (saturation ignored) instead of the applied
        one (default False).

    Returns
    -------
    list of dict
        The lines of :func:`closed_loop_response`, one dict per tilt.
    """
    import numpy as np

    res = evaluation.response
    system = evaluation.system  # which state is the arm and which is tilted
    dev = evaluation.deviation()
    out = []
    for i, (tilt, run) in enumerate(evaluation.runs.iterrows()):
        fall = run.get("fall_time", np.nan)
        keep = slice(None) if np.isnan(fall) else res.t <= fall
        label = f"phi0 = {tilt:.3g} rad"
        if not np.isnan(fall):
            label += f", falls at {fall:.2f} s"
        phi = dev[i, :, system.tilt]
        arm = dev[i, :, system.arm] if system.arm is not None else np.full(res.t.shape, np.nan)
        u = evaluation.u_demand[i] if demand else res.u[i]
        lines = closed_loop_response(
            axes, res.t[keep], arm[keep], phi[keep], u[keep],
            u_max=evaluation.u_max if i == 0 else None, label=label, color=f"C{i}",
        )
        if not np.isnan(fall):
            lines["fall"] = [ax.axvline(fall, color=f"C{i}", ls=":", lw=1.2) for ax in axes]
        out.append(lines)
    axes[0].legend(loc="upper right", fontsize="small")
    return out


def region_of_attraction(ax, roa, *, index=0):
    """The recovered initial states of a region-of-attraction map, over its first two axes.

    The horizontal axis is the map's first state (``roa.axes[0]``: the single pendulum's tilt
    ``theta2 - pi`` by default), the vertical its second (its rate; the double pendulum's
    ``theta3`` for ``grid={"theta2": ..., "theta3": ...}``), labelled with the system's state
    names and units (:meth:`labkit.closedloop.RegionOfAttraction.label`).

    Parameters
    ----------
    ax : matplotlib Axes
    roa : labkit.closedloop.RegionOfAttraction
        A map over at least two states.
    index : int or tuple of int, optional
        Which values of the further axes to show (default the first of each; the single
        pendulum's default map: the first initial arm angle).

    Returns
    -------
    dict
        ``mesh`` (the QuadMesh), ``max_tilt`` (the segment ``-max_tilt .. +max_tilt`` along
        the scan's direction, a one-element list; empty when the direction leaves the two
        axes shown or a further axis shown is not at 0, where that from-rest figure does not
        hold).

    Raises
    ------
    ValueError
        A map over one state, or an ``index`` that does not fit its further axes.
    """
    import numpy as np
    from matplotlib.colors import ListedColormap

    axes = roa.axes
    if len(axes) < 2:
        raise ValueError(f"the map varies only {axes[0]}: a picture needs two axes (give "
                         "region_of_attraction a grid of two states)")
    extra = axes[2:]
    sizes = [roa.values(name).size for name in extra]
    idx = (index,) if isinstance(index, int | np.integer) else tuple(index)
    if not extra and index == 0:
        idx = ()
    if len(idx) != len(extra) or not all(
            isinstance(k, int | np.integer) and not isinstance(k, bool) and 0 <= k < n
            for k, n in zip(idx, sizes, strict=False)):
        further = ", ".join(f"{e}: 0..{n - 1}" for e, n in zip(extra, sizes, strict=True))
        raise ValueError(f"index must give one position per further axis of the map "
                         f"({further or 'it has none: leave index out'}), got {index!r}")
    # recovered has the axes reversed: (..., axes[1], axes[0])
    rec = roa.recovered[tuple(reversed(idx)) + (slice(None), slice(None))]
    x, y = axes[0], axes[1]
    mesh = ax.pcolormesh(roa.values(x), roa.values(y), rec.astype(float), shading="nearest",
                         cmap=ListedColormap(["#f2c6c2", "#b9dfb3"]), vmin=0, vmax=1)
    lines = []
    d = roa.direction
    at_rest = all(roa.values(name)[k] == 0.0 for name, k in zip(extra, idx, strict=True))
    if set(d) <= {x, y} and at_rest:  # the scan is from rest, every other state at 0
        m = roa.max_tilt
        dx, dy = d.get(x, 0.0) * m, d.get(y, 0.0) * m
        lines = ax.plot([-dx, dx], [-dy, dy], color="k", lw=1.5, marker="|", ms=14, mew=1.5,
                        label=f"largest recovered tilt from rest: +-{m:.3f} rad")
        ax.legend(loc="lower left", fontsize="small")
    ax.set_xlabel(f"initial {roa.label(x)}")
    ax.set_ylabel(f"initial {roa.label(y)}")
    rest = ", ".join(f"initial {roa.label(name)}: {roa.values(name)[k]:.3g}"
                     for name, k in zip(extra, idx, strict=True))
    ax.set_title("recovered (green)" + (f", {rest}" if rest else ""))
    return {"mesh": mesh, "max_tilt": lines}


def robustness_poles(ax, rob, *, max_points=2000):
    """Closed-loop poles of a Monte Carlo run (:func:`labkit.closedloop.robustness`) as a cloud.

    Parameters
    ----------
    ax : matplotlib Axes
    rob : labkit.closedloop.Robustness
    max_points : int, optional
        At most this many draws are drawn (the first ones).

    Returns
    -------
    dict
        ``draws`` (Line2D of dots), ``nominal`` (Line2D of crosses).
    """
    poles = rob.poles[:max_points].ravel()
    (dots,) = ax.plot(poles.real, poles.imag, ".", color="C0", alpha=0.15, ms=3,
                      label=f"{len(rob.poles)} draws")
    (nom,) = ax.plot(rob.nominal_poles.real, rob.nominal_poles.imag, "x", color="C1", ms=9,
                     mew=2, label="nominal")
    ax.axvline(0.0, color="0.6", lw=0.8)
    ax.set_xlabel("Re s (1/s)")
    ax.set_ylabel("Im s (1/s)")
    ax.legend(loc="best", fontsize="small")
    return {"draws": dots, "nominal": nom}


# ------------------------------------------------------------- system identification (issue 5)


def oscillation_fit(ax, t, y, fit, *, label: str = "data", unit: str = "rad", every: int = 1,
                    legend: str | None = "upper right"):
    """A recorded decay against its fitted second-order response (handout eq. (21)).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Where to draw.
    t, y : array_like
        Sample times (s) and the recorded signal (``unit``).
    fit : labkit.fitting.OscillationFit
        The fit of ``y``; its curve is :meth:`~labkit.fitting.OscillationFit.evaluate`.
    label : str, optional
        Legend label of the data.
    unit : str, optional
        Unit of ``y`` for the axis label.
    every : int, optional
        Plot every ``every``-th sample as a dot (the fit is drawn at every sample).
    legend : str or None, optional
        Legend location (matplotlib ``loc``), or None for no legend (e.g. in a grid of panels
        that shares one figure legend; the fitted numbers are then in the line's label).

    Returns
    -------
    list of matplotlib artists
        The data markers and the fitted line.
    """
    import numpy as np

    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    dots = ax.plot(t[::every], y[::every], ".", ms=2, color="0.45", label=label)
    line = ax.plot(t, fit.evaluate(t), "-", lw=1.2, color="C3",
                   label=f"fit: omega_d = {fit.omega_d.n:.3f} rad/s, sigma = {fit.sigma.n:.3f} 1/s")
    ax.set_xlabel("t (s)")
    ax.set_ylabel(f"angle ({unit})")
    if legend is not None:
        ax.legend(loc=legend, fontsize="small")
    return dots + line


def identification_lines(axes, ident):
    """The two straight-line forms of the arm identification (handout eq. (19), (22)).

    ``Kp1 / omega_n^2 = (l1^2 / Km)(m1 + m0_eq)`` and ``1 / (2 sigma) = (l1^2 / b1)(m1 +
    m0_eq)`` against the added mass moved to the arm tip, ``m0_eq = m0 r0^2 / l1^2``: both
    lines cross zero at ``m0_eq = -m1``. Points with their standard errors, the weighted
    lines of :class:`labkit.fitting.ArmIdentification` extended to that crossing.

    Parameters
    ----------
    axes : sequence of two matplotlib.axes.Axes
        Frequency line, damping line.
    ident : labkit.fitting.ArmIdentification

    Returns
    -------
    list of matplotlib artists
    """
    import numpy as np

    pts = ident.points
    artists = []
    specs = (
        (ident.frequency_line, "Kp_over_omega2", "Kp1 / omega_n^2 (V s^2/rad)", "l1^2/Km",
         "frequencies"),
        (ident.damping_line, "inv_2sigma", "1 / (2 sigma) (s)", "l1^2/b1", "decay rates"),
    )
    for ax, (line, col, ylabel, slope_name, source) in zip(axes, specs, strict=True):
        for kp, group in pts.groupby("Kp1"):
            artists.append(ax.errorbar(group["m0_eq"], group[col], yerr=group[f"{col}_err"],
                                       fmt="o", ms=4, capsize=2, label=f"Kp1 = {kp:g} V/rad"))
        x0 = line.x_intercept.n
        xs = np.array([min(x0, 0.0), float(pts["m0_eq"].max()) * 1.05])
        artists += ax.plot(xs, line.slope.n * xs + line.intercept.n, "-", color="0.3", lw=1,
                           label=f"line: slope {slope_name}, crosses 0 at {x0:.4f} kg\n"
                                 f"(-m1 from the {source} alone)")
        artists.append(ax.axhline(0.0, color="0.7", lw=0.8))
        artists.append(ax.axvline(0.0, color="0.7", lw=0.8))
        ax.set_xlabel("m0 r0^2 / l1^2 (kg)")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize="small", loc="upper left")
    return artists


def decay_envelope(axes, turning_points, *, unit: str = "rad"):
    """Turning-point amplitudes of a free decay on a linear and on a logarithmic scale.

    Viscous friction alone gives a straight line on the logarithmic scale (exponential
    envelope, eq. (21)); Coulomb friction alone a straight line on the linear scale (a fixed
    loss per half swing). Curvature on both says: both kinds.

    Parameters
    ----------
    axes : sequence of two matplotlib.axes.Axes
        Linear scale, logarithmic scale.
    turning_points : pandas.DataFrame
        Columns ``t`` (s) and ``amplitude`` (``unit``), e.g.
        :attr:`labkit.fitting.PendulumDamping.turning_points`.
    unit : str, optional
        Unit to draw the amplitudes in: ``"rad"`` (as given) or ``"deg"`` (converted).

    Returns
    -------
    list of matplotlib artists
    """
    import numpy as np
    from matplotlib import ticker

    if unit not in ("rad", "deg"):
        raise ValueError(f"decay_envelope: unit must be 'rad' or 'deg', got {unit!r}")
    amp = turning_points["amplitude"].to_numpy(dtype=float)
    if unit == "deg":
        amp = np.degrees(amp)
    artists = []
    for ax, scale in zip(axes, ("linear", "log"), strict=True):
        artists += ax.plot(turning_points["t"], amp, "o-", ms=3, lw=0.8)
        ax.set_yscale(scale)
        if scale == "log":  # label 1-9 of each decade: a span under one decade gets many labels
            ax.yaxis.set_major_locator(ticker.LogLocator(subs=np.arange(1.0, 10.0)))
            ax.yaxis.set_major_formatter(ticker.FormatStrFormatter("%g"))
            ax.yaxis.set_minor_formatter(ticker.NullFormatter())
        ax.set_xlabel("t (s)")
        ax.set_ylabel(f"amplitude ({unit}), {scale} scale")
    return artists


__all__ += ["oscillation_fit", "identification_lines", "decay_envelope"]


# ------------------------------------------------------------- model verification (issue 6)

#: Styles of the traces of a model-verification overlay.
VERIFICATION_STYLES = {
    "measured": {"color": "0.35", "lw": 0, "marker": ".", "ms": 1.5},
    "linear": {"color": "C0", "lw": 1.2, "ls": "--"},
    "nonlinear": {"color": "C3", "lw": 1.2},
}


def prediction_overlay(axes, recording, predictions, *, channels=("theta1", "theta2"),
                       title=None, xlabel="last", legend="upper right", measured_label=None):
    """A recording against its predictions (handout section 2.2), one axes per channel.

    Parameters
    ----------
    axes : sequence of matplotlib.axes.Axes
        One per channel.
    recording : labkit.data.Recording
        The measurement, drawn as dots.
    predictions : dict of str to pandas.DataFrame
        Label to prediction at the recording's time stamps
        (:func:`labkit.verify.predict_recording`); labels ``"linear"`` and ``"nonlinear"``
        get the styles of :data:`VERIFICATION_STYLES`, others the next colours.
    channels : sequence of str, optional
        Columns to show (default the two angles).
    title : str, optional
        Title of the first axes, or of every axes when they are one row of a grid
        (``xlabel`` not ``"last"``).
    xlabel : {"last", "all", None}, optional
        Which axes get the time label: the last (a column of panels), all (one row of a grid
        whose panels are side by side: pass ``None`` for rows other than the bottom one).
    legend : str or None, optional
        Legend location (matplotlib ``loc``; ``"outside"`` puts it right of the axes), or None
        (e.g. one figure legend for a grid). On the first axes only, unless ``measured_label``
        makes the labels differ between them.
    measured_label : dict of str to str, optional
        Legend label of the measured dots per channel (default ``"measured"``), e.g.
        ``{"theta2_dot": "from the angle (numerical derivative)"}`` for a rate that was not
        measured.

    Returns
    -------
    list of matplotlib artists
    """
    units = {"theta1": "rad", "theta2": "rad", "theta1_dot": "rad/s", "theta2_dot": "rad/s",
             "u": "V"}
    if xlabel not in ("last", "all", None):
        raise ValueError("prediction_overlay: xlabel must be 'last', 'all' or None, "
                         f"got {xlabel!r}")
    measured_label = measured_label or {}
    frame = recording.frame
    artists = []
    for ax, ch in zip(axes, channels, strict=True):
        artists += ax.plot(frame["t"], frame[ch], label=measured_label.get(ch, "measured"),
                           **VERIFICATION_STYLES["measured"])
        for i, (label, pred) in enumerate(predictions.items()):
            style = VERIFICATION_STYLES.get(label, {"color": f"C{i + 4}", "lw": 1.0})
            artists += ax.plot(pred["t"], pred[ch], label=label, **style)
        ax.set_ylabel(f"{ch} ({units.get(ch, '')})")
        if xlabel == "all":
            ax.set_xlabel("t (s)")
        if title is not None and (xlabel != "last" or ax is axes[0]):
            ax.set_title(title, fontsize="medium")
    if xlabel == "last":
        axes[-1].set_xlabel("t (s)")
    if legend is not None:
        where = ({"loc": "upper left", "bbox_to_anchor": (1.01, 1.0)} if legend == "outside"
                 else {"loc": legend})
        for ax in axes:  # each axes its own legend when the measured labels differ
            ax.legend(fontsize="small", markerscale=6, **where)
            if not measured_label:
                break
    return artists


def fit_versus_angle(ax, angles, fits, *, threshold=None, channel="theta2", legend="lower left"):
    """Prediction fit (NRMSE %) against the initial angle: where a model stops being valid.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    angles : array_like
        Initial pendulum angles, rad.
    fits : dict of str to array_like
        Label to fit percentages (:func:`labkit.fitting.fit_percent`), one per angle.
    threshold : float, optional
        Draw a horizontal line at this fit, %.
    channel : str, optional
        Name of the channel the fits are of, for the axis label.
    legend : str or None, optional
        Legend location (matplotlib ``loc``; ``"outside"`` puts it right of the axes), or None.

    Returns
    -------
    list of matplotlib artists
    """
    artists = []
    for i, (label, f) in enumerate(fits.items()):
        style = VERIFICATION_STYLES.get(label, {"color": f"C{i + 4}", "lw": 1.2})
        style = {k: v for k, v in style.items() if k not in ("ms", "marker")}
        artists += ax.plot(angles, f, marker="o", ms=4, label=label, **style)
    if threshold is not None:
        artists.append(ax.axhline(threshold, color="0.5", lw=0.8, ls=":",
                                  label=f"{threshold:g} % fit"))
    ax.set_xlabel("initial pendulum angle theta2(0) (rad)")
    ax.set_ylabel(f"fit of {channel} (NRMSE %)")
    if legend == "outside":
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    elif legend is not None:
        ax.legend(loc=legend, fontsize="small")
    return artists


__all__ += ["prediction_overlay", "fit_versus_angle", "VERIFICATION_STYLES"]


__all__ += ["animation_html"]


def animation_html(anim, **kwargs) -> str:
    """A matplotlib animation as self-contained HTML/JavaScript for a notebook cell.

    ``anim.to_jshtml(**kwargs)`` (frames embedded as PNG) without the stylesheet link that
    matplotlib adds for its buttons' icons: it points at a CDN, which a lab without internet
    access cannot reach (the page then logs a failed request). JupyterLab ships the same icon
    font, so the buttons keep their icons there; in an exported report they show as plain
    buttons.

    Parameters
    ----------
    anim : matplotlib.animation.Animation
    **kwargs
        Passed to ``to_jshtml`` (``fps``, ``embed_frames``, ``default_mode``).

    Returns
    -------
    str
    """
    import re

    html = anim.to_jshtml(**kwargs)
    return re.sub(r"<link[^>]*https?://[^>]*>\s*", "", html)

"""Insert notebook 03's closing section, "a controller from position alone" (issue 14).

Usage::

    python tools/nb03_position_section.py solutions/03_controller_design.ipynb

The cells (markdown, code, an exercise on the observer poles with its self-check and hidden
test) go right before the cell with id ``summary``; the notebook's
``metadata.labkit.answer_names`` gets the exercise's entry. The section uses only ``p``,
``ident`` and ``U_MAX`` from the notebook above it and imports what else it needs, so it can
follow any version of the notebook that defines those. Idempotent: it refuses a notebook
that already has any of its cell ids. Execute the notebook afterwards to store the outputs.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import nbformat

ANCHOR = "summary"
EXERCISE = "pos-observer-poles"  # grade_id of the solution cell


def _md(cell_id: str, text: str):
    cell = nbformat.v4.new_markdown_cell(text.strip("\n"))
    cell.id = cell_id
    return cell


def _code(cell_id: str, text: str, nbgrader: dict | None = None):
    cell = nbformat.v4.new_code_cell(text.strip("\n"))
    cell.id = cell_id
    if nbgrader is not None:
        cell.metadata["nbgrader"] = {"schema_version": 3, "task": False, **nbgrader}
    return cell


def section_cells() -> list:
    """The section's cells, in order."""
    return [
        _md("md-position", r"""
## A controller from position alone

The handout's aside (section 2): "A slightly more complicated problem is to design a controller
based on position information alone." The rig measures only the two angles (its encoders); the
rates in eq. (17) are estimates. Two ways to get them:

1. **A filtered derivative**, what the rig's computer does: each rate is the derivative seen
   through a first-order low-pass, $\hat{\dot\theta} = \frac{\omega_c s}{s + \omega_c}\,\theta$,
   at $\omega_c = 50$ rad/s (Quanser's QUBE-Servo 2 examples; `labkit/rig/computer.py` runs it,
   discretized by Tustin's rule). The lower $\omega_c$, the less encoder noise and the later
   the rate.
2. **An observer** (Luenberger, 1964): a copy of the linear model running on the rig's
   computer, driven by the same voltage and corrected by the measured angles,
   $$\hat{\mathbf x}[k+1] = \Phi\,\hat{\mathbf x}[k] + \Gamma\,u[k]
     + \mathbf L\,(\mathbf y[k] - \mathbf C\,\hat{\mathbf x}[k]),
     \qquad u[k] = -\mathbf K\,\hat{\mathbf x}[k],$$
   with $\mathbf y = [\theta_1, \phi]$ the measured angles, $\mathbf C$ the first two rows of
   the identity, and $\Phi, \Gamma$ the model with the voltage held over one 2 ms sample
   (zero-order hold). The estimation error $\mathbf e = \mathbf x - \hat{\mathbf x}$ obeys
   $\mathbf e[k+1] = (\Phi - \mathbf L\mathbf C)\,\mathbf e[k]$: $\mathbf L$ places the
   observer's poles, by pole placement on the dual pair $(\Phi^T, \mathbf C^T)$, as
   $\mathbf K$ placed the controller's. Without saturation the closed loop has the
   controller's poles and the observer's (the separation principle).

Both are compared below with ideal state feedback, for the moderate design (damping ratios 0.7
and 0.9 at 6 and 12 rad/s), recomputed here on the voltage model.
"""),
        _code("pos-design", r"""
import math  # the section names what it uses (the notebook's first cell imports the same)

import matplotlib.pyplot as plt
import numpy as np

from labkit import checks, design, model, plots
from labkit.report import fmt_poles

A_pos, B_pos = model.linearize(p, "up", input="voltage")  # eq. (15)-(16) with B_u = Km B
pos_poles = design.poles_from_specs([0.7, 0.9], [6.0, 12.0])  # 1/s, the moderate design
K_pos = design.place(A_pos, B_pos, pos_poles)[0]  # V/rad, V s/rad, eq. (26)-(29)
print("controller poles:", fmt_poles(pos_poles, 2))
"""),
        _md("md-pos-exercise", r"""
### Exercise: observer poles

Choose four observer poles `my_observer_poles` (in 1/s; complex ones in conjugate pairs, none
more than twice: two measured angles allow no more) for the controller above. The usual rule
(Franklin, Powell & Workman, *Digital Control of Dynamic Systems*, ch. 8): the estimate should
settle before the controller acts on it, so every observer pole at least **twice as fast**
($|\mathrm{Re}\,s|$) as the controller's slowest pole; and no pole beyond about **10 times**
the controller's fastest, where the observer trusts each encoder step more than its model and
passes the noise on to the voltage. The model here has no noise, so the check holds you to
that window; then it runs your observer with the controller on the nonlinear model, with the
rig's rate and clamp, from a tilt of 0.1 rad.
"""),
        _code(EXERCISE, r"""
my_observer_poles = ...  # four observer poles, 1/s
### BEGIN SOLUTION
my_observer_poles = 3.0 * pos_poles  # the controller's pattern, three times as fast
### END SOLUTION
""", {"grade": False, "grade_id": EXERCISE, "locked": False, "solution": True}),
        _code("pos-observer-check", r"""
# the check designs its own controller on ident.params: a reassigned p or pos_poles cannot
# fool it
print(checks.observer_poles(my_observer_poles, ident.params,
                            design.poles_from_specs([0.7, 0.9], [6.0, 12.0]), u_max=U_MAX))
""", {"grade": False, "grade_id": "pos-observer-selfcheck", "locked": True,
      "solution": False}),
        _code("pos-observer-graded", r"""
# graded: one point for poles in the window, one for balancing the identified model of these data
### BEGIN HIDDEN TESTS
def _pos_points(poles):
    ctrl = design.poles_from_specs([0.7, 0.9], [6.0, 12.0])
    try:
        arr = np.asarray(poles, dtype=complex).ravel()
        assert arr.size == 4 and np.all(np.isfinite(arr)) and np.all(arr.real < 0)
    except Exception:  # not four stable poles: no point
        return 0
    window = int(np.min(-arr.real) >= 2.0 * np.min(-ctrl.real)
                 and np.max(np.abs(arr)) <= 10.0 * np.max(np.abs(ctrl)))
    try:
        A_g, B_g = model.linearize(ident.params, "up", input="voltage")
        obs = design.observer_compensator(ident.params, design.place(A_g, B_g, ctrl), arr,
                                          input="voltage")
        run = design.evaluate(ident.params, obs, tilts=[0.1], u_max=U_MAX).runs.iloc[0]
        balances = int(bool(run["stabilized"]))
    except Exception:  # poles that cannot be placed: no point for the run
        balances = 0
    return window + balances


pos_points = _pos_points(my_observer_poles)
pos_points
### END HIDDEN TESTS
""", {"grade": True, "grade_id": "pos-observer-check", "locked": True, "points": 2,
      "solution": False}),
        _md("md-pos-roa", r"""
### The cost in the region of attraction

`design.observer_compensator` builds the observer of the exercise, the same equations done
carefully: on the zero-order-hold model, with the *applied* (clamped) voltage fed into the
estimate so that it stays right while the amplifier saturates. `design.filtered_derivative`
writes the rig's filtered derivative as the same kind of compensator (one state per angle),
and `design.region_of_attraction` runs each one, compiled, from a grid of initial states as in
the region-of-attraction section above (a coarser grid here): ideal state feedback, the
filtered derivative at the rig's 50 rad/s and at 20 and 10 rad/s, observers at 2, 5 and 10
times the controller's poles, and yours once the check says [ok].
"""),
        _code("pos-roa", r"""
pos_grid = dict(phi=np.linspace(-1.4, 1.4, 15), phi_dot=np.linspace(-12.0, 12.0, 11),
                t_final=3.0, tilt_resolution=0.02, u_max=U_MAX)
position = {"state feedback (ideal)": design.state_feedback(K_pos, input="voltage")}
for wc in (50.0, 20.0, 10.0):  # rad/s
    position[f"filtered derivative {wc:g} rad/s"] = design.filtered_derivative(
        K_pos, input="voltage", wc=wc)
for factor in (2.0, 5.0, 10.0):
    position[f"observer, {factor:g} x controller poles"] = design.observer_compensator(
        p, K_pos, factor * pos_poles, input="voltage")
if checks.answered(checks.observer_poles, my_observer_poles, ident.params, pos_poles,
                   u_max=U_MAX):
    position["observer, your poles"] = design.observer_compensator(
        p, K_pos, my_observer_poles, input="voltage")
roa_pos = {name: design.region_of_attraction(p, c, **pos_grid) for name, c in position.items()}
ideal = roa_pos["state feedback (ideal)"]
print(f"{'rates from':<34}{'max tilt':>9}{'grid':>7}{'of ideal':>10}")
for name, r in roa_pos.items():
    print(f"{name:<34}{math.degrees(r.max_tilt):>5.0f} deg{100 * r.fraction:>5.0f} %"
          f"{100 * r.fraction / ideal.fraction:>8.0f} %")
print("max tilt: largest recovered tilt from rest; grid: share of the")
print("initial states (phi0, phi_dot0) recovered")
slow, rig = roa_pos["filtered derivative 10 rad/s"], roa_pos["filtered derivative 50 rad/s"]
assert slow.fraction < rig.fraction  # a slower filter costs part of the region
assert (roa_pos["observer, 10 x controller poles"].fraction
        > roa_pos["observer, 2 x controller poles"].fraction)  # a slow observer costs more
"""),
        _code("pos-figure", r"""
shown = ["state feedback (ideal)", "filtered derivative 50 rad/s",
         "filtered derivative 10 rad/s", "observer, 5 x controller poles"]
fig, axes = plt.subplots(1, 4, figsize=(13, 3.8), layout="constrained", sharey=True)
for i, (ax, name) in enumerate(zip(axes, shown, strict=True)):
    plots.region_of_attraction(ax, roa_pos[name])
    ax.set_title(name, fontsize="medium")
    ax.get_legend().remove()
    if i:
        ax.set_ylabel("")
fig.suptitle("recovered initial states (green); black: the largest tilt recovered from rest")
plt.show()
"""),
        _md("md-pos-cost", r"""
**What measuring positions alone costs.** From rest both estimators start right (the angles
are measured and the rates are zero), so for the filtered derivative the largest tilt from
rest hardly moves. The cost is in states that start *moving*: the estimate begins at zero
rate and needs about $1/\omega_c$ to catch up (20 ms at 50 rad/s, 100 ms at 10 rad/s) with a
pendulum whose fall grows as $e^{\lambda t}$, doubling in $\ln 2/\lambda$ (about 60 ms on the
class rig), so the recovered share of the grid shrinks as $\omega_c$ goes down; the rig's
50 rad/s keeps most of it. The observer trades the filter's lag for its model: it predicts
with the linearization, which is wrong far from upright (the $\cos\phi$ and
$\sin\phi/\phi$ factors of eq. (9)-(11)), so a slow observer loses most of the map, from rest
too; moving its poles left makes it trust the measured angles more, and it approaches the
filtered derivative and state feedback. Nothing in this noise-free model stops you from going
further left. On the rig every encoder step (3 mrad) is multiplied by $\mathbf L$ (or by
$\omega_c$ in the filter) on its way to the voltage: that, not this map, sets how fast an
observer or how high a cut-off is worth having. For the report: the table, the figure, and
which estimator you would run on the rig, and why.
"""),
    ]


SECTION_IDS: tuple[str, ...] = tuple(c.id for c in section_cells())


def insert(path: Path) -> int:
    """Insert the section into the notebook at ``path`` (in place); returns the cell count."""
    nb = nbformat.read(path, as_version=4)
    ids = [c.get("id") for c in nb.cells]
    present = sorted(set(SECTION_IDS) & set(ids))
    if present:
        raise SystemExit(f"{path}: the section is already there (cells {', '.join(present)}); "
                         "nothing changed")
    if ANCHOR not in ids:
        raise SystemExit(f"{path}: no cell with id {ANCHOR!r} to insert the section before")
    at = ids.index(ANCHOR)
    nb.cells[at:at] = section_cells()
    labkit_meta = nb.metadata.setdefault("labkit", {})
    labkit_meta.setdefault("answer_names", {})[EXERCISE] = ["my_observer_poles"]
    nbformat.validate(nb)
    nbformat.write(nb, path)
    return len(nb.cells)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("notebook", type=Path, help="path of notebook 03 (the solution)")
    args = parser.parse_args(argv)
    n = insert(args.notebook)
    print(f"{args.notebook}: inserted {len(SECTION_IDS)} cells before {ANCHOR!r} ({n} cells)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

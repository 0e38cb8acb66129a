"""The double pendulum on labkit's engine against python-control on the same closed loop.

- 10 s of the up-up closed loop at 500 Hz (the default LQR gain of
  :mod:`labkit.systems.double_design`, from both links tilted by 2.5 degrees, the second relative
  to the first as well) with :func:`labkit.closedloop.run` (``system=DOUBLE``: the engine and
  the compiled plant of :func:`labkit.systems.double.plant`), against
  ``control.input_output_response`` of the same loop as an ``nlsys`` with continuous state
  feedback, its solver tolerance the loosest that reaches 1e-6 rad of a tight ``solve_ivp``
  reference (:func:`benchmarks._util.control_baseline`, as bench_simulate). Target: labkit at
  least 20x faster.
- A 50 x 50 region-of-attraction map over the two initial tilts (3 s each,
  :func:`labkit.closedloop.region_of_attraction` with ``grid={"theta2": ..., "theta3": ...}``)
  against the same runs with python-control; python-control is timed on 10 of the 2500 runs
  and scaled (all 2500 take minutes). labkit's time includes its max-tilt scan (a few dozen
  more runs) that python-control's does not: the ratio is conservative. Target: labkit at
  least 20x faster.

Both are ratios measured in the same run on the same machine.
"""

from __future__ import annotations

import math

import control
import numpy as np

from benchmarks._util import best_time, control_baseline, report
from labkit import closedloop
from labkit.params import example_double_params
from labkit.systems import double, double_design
from labkit.systems.double import DOUBLE

RATE = 500.0


def main() -> bool:
    p = example_double_params()
    K = double_design.lqr(p).K[0]
    fb = double.feedback(K)
    tilt = math.radians(2.5)
    x0 = double_design.tilted_state(tilt, tilt)
    ok = True

    def closed_loop(t, x, u, params):
        return double.dynamics(p, x, p.Km * fb(t, x))

    base = control_baseline(closed_loop, x0, 10.0, RATE, n_angles=3, name="double loop")

    def run():
        return closedloop.run(p, fb, x0, 10.0, u_max=None, system=DOUBLE)

    run()  # compile / load the cache
    t_lab = best_time(run, repeat=7)
    report("double: 10 s closed loop @ 500 Hz (ms)", t_lab * 1e3, "info", True)
    ok &= report("double: speed-up vs control.input_output_response (x)",
                 base.seconds / t_lab, ">= 20", base.seconds / t_lab >= 20)

    grid = np.radians(np.linspace(-6.0, 6.0, 50))

    def roa(phi2, phi3):
        return closedloop.region_of_attraction(p, fb, grid={"theta2": phi2, "theta3": phi3},
                                               t_final=3.0, system=DOUBLE)

    roa(grid[:2], grid[:1])  # compile / load the cache
    t_roa = best_time(lambda: roa(grid, grid), repeat=2)
    result = roa(grid, grid)
    T3 = np.arange(int(3 * RATE) + 1) / RATE
    starts = [double_design.tilted_state(a, b) for a in grid[::5] for b in grid[:1]]

    def clamped(t, x, u, params):  # the ROA runs are clamped at the sim rig's 10 V
        return double.dynamics(p, x, p.Km * np.clip(fb(t, x), -10.0, 10.0))

    sys_clamped = control.nlsys(clamped, None, inputs=0, outputs=6, states=6, name="clamped")

    def ctl_batch():
        for s in starts:
            control.input_output_response(sys_clamped, T3, 0, X0=s,
                                          solve_ivp_kwargs=base.solve_ivp_kwargs)

    t_ctl_roa = best_time(ctl_batch, repeat=1) / len(starts) * grid.size**2
    print(f"      python-control, 2500 runs (from {len(starts)}): {t_ctl_roa:.1f} s")
    report("double: ROA 50x50, 3 s each (s)", t_roa, "info", True,
           f"({result.fraction:.0%} of the grid balanced)")
    ok &= report("double: ROA speed-up vs python-control (x)", t_ctl_roa / t_roa, ">= 20",
                 t_ctl_roa / t_roa >= 20)
    return bool(ok)


if __name__ == "__main__":
    main()

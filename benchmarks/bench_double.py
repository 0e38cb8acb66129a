"""The double pendulum on labkit's engine against python-control on the same closed loop.

- 10 s of the up-up closed loop at 500 Hz (the default LQR gain of
  :mod:`labkit.systems.double_design`, from both links tilted by 2.5 degrees, the second relative
  to the first as well) with :func:`labkit.simulate.simulate_plant` and the compiled plant of
  :func:`labkit.systems.double.plant`, against ``control.input_output_response`` of the same
  loop as an ``nlsys`` with continuous state feedback, its solver tolerance the loosest that
  reaches 1e-6 rad of a tight ``solve_ivp`` reference. Target: labkit at least 20x faster.
- A 50 x 50 region-of-attraction batch over the two initial tilts (3 s each,
  :func:`labkit.systems.double_design.region_of_attraction`) against the same runs with
  python-control; python-control is timed on 10 of the 2500 runs and scaled (all 2500 take
  minutes). Target: labkit at least 20x faster.

Both are ratios measured in the same run on the same machine.
"""

from __future__ import annotations

import math

import control
import numpy as np
from scipy.integrate import solve_ivp

from benchmarks._util import best_time, report
from labkit.params import example_double_params
from labkit.systems import double, double_design

RATE = 500.0


def main() -> bool:
    p = example_double_params()
    K = double_design.lqr(p).K[0]
    fb = double.feedback(K)
    plant = double.plant(p)
    tilt = math.radians(2.5)
    x0 = double_design.tilted_state(tilt, tilt)
    ok = True

    def closed_loop(t, x, u, params):
        return double.dynamics(p, x, p.Km * fb(t, x))

    sys = control.nlsys(closed_loop, None, inputs=0, outputs=6, states=6, name="double loop")
    T = np.arange(int(10 * RATE) + 1) / RATE
    ref = solve_ivp(lambda t, x: closed_loop(t, x, None, None), (0, 10), x0, method="DOP853",
                    rtol=1e-12, atol=1e-13, t_eval=T).y
    for rtol in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8):
        kw = {"rtol": rtol, "atol": rtol * 1e-2}
        resp = control.input_output_response(sys, T, 0, X0=x0, solve_ivp_kwargs=kw)
        err = float(np.abs(resp.states - ref)[:3].max())
        if err <= 1e-6:
            break
    t_ctl = best_time(lambda: control.input_output_response(sys, T, 0, X0=x0,
                                                            solve_ivp_kwargs=kw), repeat=3)
    print(f"      control.input_output_response: {t_ctl * 1e3:.1f} ms at rtol {rtol:g} "
          f"(error {err:.1e} rad)")
    double_design.run(plant, fb, x0, 10.0, u_max=None)  # compile / load the cache
    t_lab = best_time(lambda: double_design.run(plant, fb, x0, 10.0, u_max=None), repeat=7)
    report("double: 10 s closed loop @ 500 Hz (ms)", t_lab * 1e3, "info", True)
    ok &= report("double: speed-up vs control.input_output_response (x)", t_ctl / t_lab, ">= 20",
                 t_ctl / t_lab >= 20)

    grid = np.radians(np.linspace(-6.0, 6.0, 50))
    double_design.region_of_attraction(plant, fb, phi2=grid[:2], phi3=grid[:1], t_final=3.0)
    t_roa = best_time(lambda: double_design.region_of_attraction(
        plant, fb, phi2=grid, phi3=grid, t_final=3.0), repeat=2)
    roa = double_design.region_of_attraction(plant, fb, phi2=grid, phi3=grid, t_final=3.0)
    T3 = T[: int(3 * RATE) + 1]
    starts = [double_design.tilted_state(a, b) for a in grid[::5] for b in grid[:1]]

    def clamped(t, x, u, params):  # the ROA runs are clamped at the sim rig's 10 V
        return double.dynamics(p, x, p.Km * np.clip(fb(t, x), -10.0, 10.0))

    sys_clamped = control.nlsys(clamped, None, inputs=0, outputs=6, states=6, name="clamped")

    def ctl_batch():
        for s in starts:
            control.input_output_response(sys_clamped, T3, 0, X0=s, solve_ivp_kwargs=kw)

    t_ctl_roa = best_time(ctl_batch, repeat=1) / len(starts) * grid.size**2
    print(f"      python-control, 2500 runs (from {len(starts)}): {t_ctl_roa:.1f} s")
    report("double: ROA 50x50, 3 s each (s)", t_roa, "info", True,
           f"({roa.fraction:.0%} of the grid balanced)")
    ok &= report("double: ROA speed-up vs python-control (x)", t_ctl_roa / t_roa, ">= 20",
                 t_ctl_roa / t_roa >= 20)
    return bool(ok)


if __name__ == "__main__":
    main()

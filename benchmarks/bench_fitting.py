"""Monte Carlo accuracy of :func:`labkit.fitting.fit_damped_oscillation` against the Cramer-Rao
bound, with the logarithmic decrement alongside (docs/sources.md).

Simulated decays ``A exp(-sigma t) cos(omega_d t + phase) + offset`` plus white Gaussian noise at
three levels, quantized like a 4096 counts/rev encoder. For each level:

* the scatter (standard deviation over trials) of the fitted ``omega_d`` and ``sigma`` must be
  within 1.2x the Cramer-Rao bound, computed from the Fisher information ``J^T J / s^2`` at the
  true parameters (same model, same samples);
* the mean reported standard error must be within 20 % of the observed scatter;
* the log decrement's scatter and bias are printed beside it (no target: it is the by-hand
  method, biased low in damping once the late peaks sink into the noise);
* the check that refuses noise (in-band SNR, issue 11) costs at most a quarter of a fit.

The targets are ratios measured in this run, not times; the whole module runs in about 10-20 s.
"""

from __future__ import annotations

import math
import time

import numpy as np

from benchmarks._util import best_time, report
from labkit.fitting import (
    FitError,
    damped_oscillation_jacobian,
    fit_damped_oscillation,
    log_decrement,
)
from labkit.fitting.oscillation import _adequacy, _fit_core

# truth: an arm oscillation like the simulated rig's (about 1.2 Hz, zeta about 0.04)
OMEGA, SIGMA, AMP, PHASE, OFFSET = 2 * math.pi * 1.2, 0.3, 0.5, 0.3, 0.02
RATE, DURATION = 200.0, 8.0
NOISES = (0.002, 0.01, 0.03)  # rad
TRIALS = 500
QUANTUM = 2 * math.pi / 4096  # rad per count


def crb(t: np.ndarray, noise: float) -> tuple[float, float]:
    """Cramer-Rao standard deviations of (omega_d, sigma) for white noise of std ``noise``."""
    t_ref = 0.5 * (t[0] + t[-1])
    a_ref = AMP * math.exp(-SIGMA * t_ref)
    ph = PHASE + OMEGA * t_ref  # phase at t_ref
    p = (OMEGA, SIGMA, a_ref * math.cos(ph), -a_ref * math.sin(ph), OFFSET)
    J = damped_oscillation_jacobian(p, t - t_ref)
    cov = noise**2 * np.linalg.inv(J.T @ J)
    return math.sqrt(cov[0, 0]), math.sqrt(cov[1, 1])


def main() -> bool:
    rng = np.random.default_rng(20260914)
    t = np.arange(0.0, DURATION, 1.0 / RATE)
    clean = AMP * np.exp(-SIGMA * t) * np.cos(OMEGA * t + PHASE) + OFFSET
    ok = True
    t_start = time.perf_counter()
    for noise in NOISES:
        ys = clean + rng.normal(0.0, noise, (TRIALS, t.size))
        # quantization adds variance q^2/12: part of the noise the bound must use
        ys = np.round(ys / QUANTUM) * QUANTUM
        eff_noise = math.sqrt(noise**2 + QUANTUM**2 / 12)
        est = np.full((TRIALS, 4), np.nan)
        ld = np.full((TRIALS, 2), np.nan)
        for i, y in enumerate(ys):
            fit = fit_damped_oscillation(t, y)
            est[i] = fit.omega_d.n, fit.sigma.n, fit.omega_d.s, fit.sigma.s
            try:
                d = log_decrement(t, y)
                ld[i] = d.omega_d, d.sigma
            except FitError:
                pass
        crb_w, crb_s = crb(t, eff_noise)
        sd_w, sd_s = est[:, 0].std(ddof=1), est[:, 1].std(ddof=1)
        se_w, se_s = est[:, 2].mean(), est[:, 3].mean()
        tag = f"noise {noise:g} rad"
        ok &= report(
            f"scatter/CRB omega_d ({tag})",
            sd_w / crb_w,
            "<= 1.2",
            sd_w / crb_w <= 1.2,
            f"sd {sd_w:.3g} rad/s, CRB {crb_w:.3g}",
        )
        ok &= report(
            f"scatter/CRB sigma ({tag})",
            sd_s / crb_s,
            "<= 1.2",
            sd_s / crb_s <= 1.2,
            f"sd {sd_s:.3g} 1/s, CRB {crb_s:.3g}",
        )
        ok &= report(
            f"reported SE/scatter omega_d ({tag})",
            se_w / sd_w,
            "0.8..1.2",
            0.8 <= se_w / sd_w <= 1.2,
        )
        ok &= report(
            f"reported SE/scatter sigma ({tag})", se_s / sd_s, "0.8..1.2", 0.8 <= se_s / sd_s <= 1.2
        )
        bias_fit = (est[:, 1].mean() - SIGMA) / SIGMA
        good = np.isfinite(ld[:, 1])
        ld_sd = ld[good, 1].std(ddof=1) if good.sum() > 1 else math.nan
        ld_bias = (ld[good, 1].mean() - SIGMA) / SIGMA if good.any() else math.nan
        print(
            f"      sigma: fit bias {100 * bias_fit:+.2f} %, sd {sd_s:.3g} 1/s | log decrement "
            f"bias {100 * ld_bias:+.1f} %, sd {ld_sd:.3g} 1/s ({ld_sd / crb_s:.1f}x CRB), "
            f"omega_d sd {ld[good, 0].std(ddof=1):.3g} rad/s ({good.sum()}/{TRIALS} usable)"
        )
    elapsed = time.perf_counter() - t_start
    # the refusal of noise (issue 11) must stay a small part of a fit's cost: the in-band SNR
    # against the fit itself, both timed in this run
    y = np.round((clean + rng.normal(0.0, NOISES[0], t.size)) / QUANTUM) * QUANTUM
    fit_time = best_time(lambda: fit_damped_oscillation(t, y))
    p, _, _, t_ref = _fit_core(t, y)
    check_time = best_time(lambda: _adequacy(t, y, p, t_ref))
    ok &= report(
        "noise check / fit time",
        check_time / fit_time,
        "<= 0.25",
        check_time / fit_time <= 0.25,
        f"check {1e3 * check_time:.2f} ms, fit {1e3 * fit_time:.2f} ms ({t.size} samples)",
    )
    ok &= report(
        "Monte Carlo wall time (s)",
        elapsed,
        "<= 60",
        elapsed <= 60.0,
        f"{len(NOISES) * TRIALS} fits + log decrements",
    )
    return ok


if __name__ == "__main__":
    main()

"""No fit of noise accepted, every real decay accepted (issue 11), Monte-Carlo, seeded.

Noise: white, random walks, filtered noise (100- and 30-sample moving averages). Real decays:
the bundled simulated-rig recordings (arm oscillations, the free swing, the verification runs
notebook 02 fits) and synthetic decays with quantization. The fast tests run 100 records of
each noise kind; the ``slow`` ones the issue's 1000.
"""

import math

import numpy as np
import pytest

from labkit import datasets, fitting
from labkit.fitting import FitError

N_SAMPLES = 500
DT = 0.002  # s


def noise_records(kind: str, count: int, seed: int) -> np.ndarray:
    """``count`` noise records of ``N_SAMPLES`` samples, shape (count, N_SAMPLES)."""
    rng = np.random.default_rng(seed)
    if kind == "white":
        return rng.standard_normal((count, N_SAMPLES))
    if kind == "random_walk":
        return np.cumsum(rng.standard_normal((count, N_SAMPLES)), axis=1)
    if kind.startswith("moving_average_"):
        k = int(kind.rsplit("_", 1)[1])
        w = rng.standard_normal((count, N_SAMPLES + k - 1))
        c = np.cumsum(np.pad(w, ((0, 0), (1, 0))), axis=1)
        return (c[:, k:] - c[:, :-k]) / k
    raise AssertionError(kind)


KINDS = ("white", "random_walk", "moving_average_100", "moving_average_30")


def accepted(t, records, fit=fitting.fit_damped_oscillation) -> list:
    out = []
    for y in records:
        try:
            out.append(fit(t, y))
        except FitError:
            pass
    return out


@pytest.mark.parametrize("kind", KINDS)
def test_no_fit_of_noise_is_accepted(kind):
    t = np.arange(N_SAMPLES) * DT
    hits = accepted(t, noise_records(kind, 100, seed=11))
    assert hits == [], f"{kind}: {len(hits)} fits accepted, e.g. {hits[0]}"


@pytest.mark.parametrize("kind", KINDS)
def test_no_log_decrement_of_noise_is_accepted(kind):
    t = np.arange(N_SAMPLES) * DT
    assert accepted(t, noise_records(kind, 40, seed=12), fitting.log_decrement) == []


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_no_fit_of_noise_in_1000_tries(kind):
    t = np.arange(N_SAMPLES) * DT
    hits = accepted(t, noise_records(kind, 1000, seed=2026))
    assert hits == [], f"{kind}: {len(hits)} of 1000 accepted"


def bundled_decays():
    """(label, t, y) of every bundled record that is one decaying mode."""
    out = []
    for rec in datasets.load_group("identification"):
        out.append((f"arm Kp1={rec.meta['Kp1']} m0={rec.meta.get('m0')} "
                    f"trial {rec.meta['trial']}", rec.t, rec.frame["theta1"].to_numpy()))
    swing = datasets.load_group("free_swing")[0]
    out.append(("free swing", swing.t, swing.frame["theta2"].to_numpy()))
    for name, channel in (("small-swing", "theta2"), ("large-swing", "theta2"),
                          ("Kp1-2_arm-displaced", "theta1"), ("Kp1-4_both-displaced", "theta1")):
        rec = datasets.load(f"free_response_{name}_trial01.csv")
        keep = rec.t >= 0.5  # as notebook 02 fits them
        out.append((name, rec.t[keep], rec.frame[channel].to_numpy()[keep]))
    return out


def test_every_bundled_decay_is_accepted():
    for label, t, y in bundled_decays():
        fit = fitting.fit_damped_oscillation(t, y)
        assert fit.band_snr >= fitting.oscillation.required_band_snr(fit.cycles), label
        assert 0.9 < fit.explained <= 1.0, label


def test_synthetic_quantized_decays_are_accepted():
    rng = np.random.default_rng(5)
    q = 2 * math.pi / 2048
    t = np.arange(1500) * 0.002
    for _ in range(40):
        w, s, a = rng.uniform(4, 15), rng.uniform(0.05, 1.0), rng.uniform(0.05, 0.8)
        y = a * np.exp(-s * t) * np.cos(w * t + rng.uniform(-3, 3)) + rng.normal(0, q / 4, t.size)
        fit = fitting.fit_damped_oscillation(t, q * np.round(y / q))
        assert fit.omega_d.n == pytest.approx(w, rel=0.01)

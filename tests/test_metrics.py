"""Fit metrics of verification (labkit.verify, handout 2.2) and their old import path."""

import numpy as np
import pytest

from labkit import fitting, verify
from labkit.fitting import FitError


def test_metrics_live_in_verify_and_keep_their_fitting_names():
    for name in ("fit_percent", "peak_error", "prediction_metrics", "compare_modes", "_pair",
                 "_CHANNEL_UNITS"):
        assert getattr(fitting, name) is getattr(verify, name)
    from labkit.fitting import compare_modes, fit_percent  # noqa: F401
    assert "fit_percent" in dir(fitting)
    with pytest.raises(AttributeError):
        fitting.no_such_name  # noqa: B018


def test_fit_percent_values():
    y = np.sin(np.linspace(0, 6, 200))
    assert verify.fit_percent(y, y) == 100.0
    assert verify.fit_percent(y, np.full_like(y, y.mean())) == pytest.approx(0.0, abs=1e-12)
    assert verify.fit_percent(y, y + 0.1 * np.std(y) * np.sqrt(y.size) / np.linalg.norm(
        np.ones_like(y))) < 100.0
    assert verify.peak_error(y, y - 0.25) == pytest.approx(0.25)
    with pytest.raises(FitError, match="constant measured signal"):
        verify.fit_percent(np.ones(5), np.ones(5))
    with pytest.raises(FitError, match="same length"):
        verify.peak_error(np.ones(5), np.ones(4))

"""labkit.live: the clamp a notebook judges its designs against (one answer with labkit.rig)."""

from __future__ import annotations

import pytest

from labkit import live
from labkit.rig import active_clamp, open_rig


def test_voltage_limit_of_a_url_and_of_an_open_rig_agree_with_the_rig():
    assert live.voltage_limit("sim://") == 10.0
    assert live.voltage_limit("sim://?student=jdoe&u_max=5") == 5.0
    with open_rig("sim://?u_max=7.5") as rig:
        assert live.voltage_limit(rig) == active_clamp(rig) == 7.5


def test_voltage_limit_says_what_to_pass_for_a_real_rig():
    with pytest.raises(ValueError, match="give an open rig for a serial:// URL"):
        live.voltage_limit("serial:///dev/ttyACM0")
    with pytest.raises(ValueError, match="cannot tell the voltage limit"):
        live.voltage_limit(42)

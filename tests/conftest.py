"""Test-suite configuration shared by every test module."""

from hypothesis import HealthCheck, settings

# Property-based tests are deterministic (the same examples on every run and machine, so a
# red CI run can be reproduced), write no example database into the checkout, and have no
# per-example deadline (CI runs on a loaded 2-core machine; speed lives in benchmarks/).
settings.register_profile(
    "labkit",
    derandomize=True,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile("labkit")


# The firmware emulator's fixtures (tests/_emu.py): started per test, every process killed.
import pytest  # noqa: E402


@pytest.fixture
def procs():
    """Processes a test starts (emulators, host scripts); killed when it ends."""
    started = []
    yield started
    for p in started:
        p.kill()


@pytest.fixture
def emulator(procs):
    """``emulator(*args)`` starts ``python -m labkit.rig.emulator *args`` (:class:`_emu.
    Emulator`), killed when the test ends."""
    from _emu import Emulator

    def start(*args):
        emu = Emulator(*args)
        procs.append(emu)
        return emu
    return start

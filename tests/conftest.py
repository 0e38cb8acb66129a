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

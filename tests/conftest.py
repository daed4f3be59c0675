"""Shared fixtures and the test-suite budget settings."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, settings

from foundation.config import default_sim_rig

# Property-based tests stay bounded: the whole suite must run in minutes on a 2-core machine.
settings.register_profile("ctc", max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("ctc")


@pytest.fixture
def sim_rig():
    """A fresh copy of the embedded default simulated rig config."""
    return default_sim_rig()


def pytest_collection_modifyitems(items):
    """Every test gets its tier (``unit`` or ``integration``, see ``tests/tiers.py``)."""
    from tiers import assign_tier

    for item in items:
        assign_tier(item)

"""Shared fixtures."""

from __future__ import annotations

import pytest

from ctc.config import default_sim_rig


@pytest.fixture
def sim_rig():
    """A fresh copy of the embedded default simulated rig config."""
    return default_sim_rig()

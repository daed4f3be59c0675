"""The forcing self-checks pass on the simulated rig and are skipped on a real one."""

from __future__ import annotations

from ctc.selfcheck import CHECKS
from ctc.selfcheck_forcing import FORCING_CHECKS, check_daq, check_fgen


def test_registered():
    assert all(check in CHECKS for check in FORCING_CHECKS)


def test_checks_pass_on_the_simulated_rig(sim_rig, tmp_path):
    for check in (check_fgen, check_daq):
        result = check(sim_rig, tmp_path)
        assert result.ok, result.detail


def test_skipped_on_a_real_rig(sim_rig, tmp_path):
    real = sim_rig.model_copy(update={"sim": None})
    assert all(check(real, tmp_path).detail == "skipped on a real rig" for check in FORCING_CHECKS)

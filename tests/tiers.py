"""The test tiers, assigned by module: ``pytest -m unit`` is the quick loop, ``-m integration`` the rest.

Integration tests run several parts together (the simulated rig served on real endpoints, the sequencer
on it, a whole pipeline, a reconstruction of a phantom, the ``ctc`` command in a subprocess) or are the
suite's heaviest; everything else is a unit test. A new test module is a unit module unless it is listed
here; a single test can say ``@pytest.mark.integration`` (or ``unit``) itself (the few unit-module tests
that need the projector kernels do: their cold compile alone is a minute, the quick loop's budget is two).
"""

from __future__ import annotations

import pytest

INTEGRATION_MODULES = frozenset(
    {
        "test_acquire_cli",
        "test_acquisition_faults",
        "test_acquisition_sigkill",
        "test_algorithms",
        "test_calib_refraction_blur",
        "test_calib_repeatability",
        "test_calib_two_orientation",
        "test_calibrate_view",
        "test_cli",
        "test_cli_calib",
        "test_cli_flow",
        "test_demo",
        "test_interlocks",
        "test_live_view",
        "test_phantom_study",
        "test_pipeline",
        "test_pipeline_preprocess",
        "test_pipeline_self_calibration",
        "test_polynomial_reconstruction",
        "test_projector",  # the projector kernels' numba compile (a minute cold) and 64^3 adjoint checks
        "test_projector_accuracy",
        "test_projector_closed_form",
        "test_preprocess_reconstruction",
        "test_self_calibration",
        "test_sequencer_flat",
        "test_sequencer_properties",
        "test_sim_flame",
        "test_sim_truth_q",
        "test_sim_views",
        "test_sim_wiring",
        # arriving with the branches developed beside this one (end to end by their nature)
        "test_flame_faults",
        "test_flame_sigkill",
        "test_readme_commands",
        "test_reconstruction_accuracy",
        "test_rig_live_check",
        "test_run_integrity",
    }
)
TIERS = ("unit", "integration")


def assign_tier(item: pytest.Item) -> None:
    """Mark ``item`` ``unit`` or ``integration`` from its module, unless it carries a tier already.

    ``slow`` tests get no tier: the command line's ``-m unit`` replaces the default ``-m 'not slow'``,
    and the slow cases must stay out of both loops.
    """
    if item.get_closest_marker("slow") or any(item.get_closest_marker(tier) for tier in TIERS):
        return
    module = item.module.__name__.rpartition(".")[2] if item.module is not None else ""
    item.add_marker("integration" if module in INTEGRATION_MODULES else "unit")

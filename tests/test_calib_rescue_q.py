"""A 15-view reconstruction with the rescued +-70 degree views against the 13 inner views.

Slow (about 40 s of CPU: 24 plate renders, 15 flame renders through the refracted cameras, two MART
runs): run with ``-m slow``. The numbers are in docs/calibration-diagnostics.md.
"""

import pytest

from benchmarks.bench_calib_rescue import run


@pytest.mark.slow
def test_rescued_views_do_not_lower_q():
    result = run()
    assert result["q15"] >= result["q13"]
    assert all(v < 0.3 for v in result["wide_accuracy_px"].values())

"""``ctc --help`` starts fast: building the parser loads none of the heavy libraries.

``ctc X --help`` builds the same parser (every command module's ``register``) before it prints, so one
run of ``ctc --help`` under ``python -X importtime`` covers every command's help.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
HEAVY = ("numba", "cv2", "scipy", "dask", "distributed", "matplotlib")


def test_ctc_help_imports_no_heavy_library():
    result = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "ctc", "--help"],
        cwd=REPO, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-2000:]
    assert "tune-forcing" in result.stdout and "process" in result.stdout
    imported = {m.group(1) for m in re.finditer(r"^import time:.*\|\s+([\w.]+)$", result.stderr, re.M)}
    assert "ctc.cli.main" in imported  # the importtime report was read
    heavy = sorted(name for name in imported if name.split(".")[0] in HEAVY)
    assert heavy == [], f"ctc --help imports {heavy}"

"""Calibration diagnostics (issue 11): repositioning, refraction, blur / depth of field, two-orientation
calibration. See docs/calibration-diagnostics.md."""
